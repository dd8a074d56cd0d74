//! The policy stage: tracking and receding-horizon ROI planning.
//!
//! With a detector, the stage takes each detection result from the inference thread (in frame
//! order; frames the detector skipped are predicted through), updates the tracker, publishes
//! the tracks, and every `T_a` frames asks the configured [`Policy`] for the windows of the next
//! `T_p` frames from the latest `T_o` frames of tracks. Without a detector (fixed and scripted
//! policies) it follows the FFoV stream for the frame clock. Each plan goes to the capture
//! thread (which sends it to the sensor) and to clients (`fovea/<camera>/plan`).

use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError};
use fovea_drivers::clock::monotonic_ns;
use fovea_drivers::{PixelRect, RoiSchedule, RoiTarget};
use fovea_perception::learned::{LearnedPolicy, RoiEncoder, crop_resized, objects_in_window};
use fovea_perception::policy::{
    FixedPolicy, FollowPolicy, Oracle, OraclePolicy, PlanContext, PlanGeometry, PlannedWindow,
    Policy, SaccadePolicy, Salience, SalientPolicy, ScriptedPolicy,
};
use fovea_perception::{BBox, Detection, Tracker, TrackerConfig};
use fovea_scene::{ObjectClass, Scene, SceneConfig};
use fovea_shm::{CameraName, Qos, Shm, ShmConfig, ShmError, Topic, TracksMsg, WireRect, WireTrack};

use crate::config::{OracleTarget, PolicyConfig, PolicyKind};
use crate::shared::{Shared, Stage, frame_subscriber_when_ready, frame_view};
use crate::shutdown::Shutdown;

/// One FFoV frame's detections, from the inference thread.
#[derive(Debug, Clone)]
pub struct DetectedFrame {
    /// Host sequence of the frame.
    pub sequence: u64,
    /// The driver's sequence of the same frame.
    pub driver_sequence: u64,
    /// Detections in FFoV pixels.
    pub detections: Vec<Detection>,
    /// RoIAlign features of each detection (learned policy only; empty otherwise).
    pub global: Vec<f32>,
}

/// What plans: a heuristic policy, or the learned one with its ROI encoder (which the stage
/// feeds every frame).
pub enum Planner {
    /// Any [`Policy`] that needs nothing but the tracks.
    Heuristic(Box<dyn Policy + Send>),
    /// The learned policy.
    Learned(Box<LearnedParts>),
}

/// The learned policy's networks.
pub struct LearnedParts {
    /// The Set Transformer policy (and its token builder).
    pub policy: LearnedPolicy,
    /// MobileNetV3-Small on object crops out of the ROI stream.
    pub encoder: RoiEncoder,
    /// The conditioning target's initial box (sensor pixels), set from the first frame's map.
    pub condition: Option<BBox>,
}

impl Planner {
    fn policy(&mut self) -> &mut dyn Policy {
        match self {
            Planner::Heuristic(p) => p.as_mut(),
            Planner::Learned(l) => &mut l.policy,
        }
    }
}

/// The ground truth of the mock scene, for the oracle policy.
pub struct SceneOracle {
    scene: Scene,
    target: OracleTarget,
    id: Option<u32>,
    /// Host sequence − driver sequence (the scene is indexed by the driver's).
    pub offset: i64,
    scratch: std::cell::RefCell<Vec<fovea_scene::GroundTruth>>,
}

impl SceneOracle {
    /// The oracle over `scene`.
    ///
    /// # Errors
    /// The scene settings are invalid.
    pub fn new(scene: SceneConfig, target: OracleTarget) -> Result<Self, fovea_scene::SceneError> {
        Ok(Self {
            scene: Scene::new(scene)?,
            target,
            id: None,
            offset: 0,
            scratch: std::cell::RefCell::new(Vec::new()),
        })
    }
}

impl Oracle for SceneOracle {
    fn target_box(&self, sequence: u64) -> Option<BBox> {
        let device = u64::try_from(sequence as i64 - self.offset).ok()?;
        let mut gt = self.scratch.borrow_mut();
        self.scene.ground_truth(device, &mut gt);
        let g = match (self.id, self.target) {
            (Some(id), _) | (None, OracleTarget::Object(id)) => gt.iter().find(|g| g.id == id),
            (None, OracleTarget::Ball) => gt.iter().find(|g| g.class == ObjectClass::Ball),
            (None, OracleTarget::Referee) => gt.iter().find(|g| g.class == ObjectClass::Referee),
        }?;
        Some(BBox::from_xywh(g.bbox.x, g.bbox.y, g.bbox.w, g.bbox.h))
    }
}

/// The configured heuristic policy (`None` for `learned`, whose networks [`LearnedParts`]
/// holds).
pub fn make_policy(cfg: &PolicyConfig, fps: f64) -> Option<Box<dyn Policy + Send>> {
    Some(match &cfg.kind {
        PolicyKind::Fixed { centre } => Box::new(FixedPolicy { centre: *centre }),
        PolicyKind::Scripted { path, period_s } => {
            Box::new(ScriptedPolicy { path: path.clone(), period_s: *period_s, fps })
        }
        PolicyKind::Largest => Box::new(SalientPolicy::new(Salience::Largest)),
        PolicyKind::Confident => Box::new(SalientPolicy::new(Salience::Confident)),
        PolicyKind::Saccade { classes, dwell } => {
            Box::new(SaccadePolicy::new(classes.clone(), *dwell))
        }
        PolicyKind::Follow { initial } => Box::new(FollowPolicy::new(BBox::from_xywh(
            initial[0] as f32,
            initial[1] as f32,
            initial[2] as f32,
            initial[3] as f32,
        ))),
        PolicyKind::Oracle { .. } => Box::new(OraclePolicy),
        PolicyKind::Learned(_) => return None,
    })
}

/// Everything the policy thread needs.
pub struct PolicyStage {
    /// Camera.
    pub camera: CameraName,
    /// Camera id.
    pub camera_id: u32,
    /// iceoryx2 configuration.
    pub shm: ShmConfig,
    /// Subscribers per service.
    pub max_subscribers: usize,
    /// Horizon settings.
    pub config: PolicyConfig,
    /// Geometry (`track_to_sensor` converts detector pixels to sensor pixels).
    pub geometry: PlanGeometry,
    /// Most targets the sensor takes per plan.
    pub max_targets: usize,
    /// Whether there is an ROI to plan (not in the spatial baseline).
    pub plan: bool,
    /// The policy.
    pub policy: Planner,
    /// Detections from the inference thread (`None`: no detector; follow the FFoV stream).
    pub detections: Option<Receiver<DetectedFrame>>,
    /// Tracker settings.
    pub tracker: TrackerConfig,
    /// Ground truth for the oracle policy.
    pub oracle: Option<SceneOracle>,
    /// Plans to the capture thread.
    pub plans: Sender<RoiSchedule>,
    /// Shared state.
    pub shared: Arc<Shared>,
    /// Stop.
    pub shutdown: Shutdown,
}

impl PolicyStage {
    /// Runs until shutdown.
    ///
    /// # Errors
    /// [`ShmError`] when the services cannot be opened or used.
    pub fn run(mut self) -> Result<(), ShmError> {
        let shm = Shm::new("fovead_policy", &self.shm)?;
        let plan_pub = shm.plan_publisher(&self.camera, Qos::plans(self.max_subscribers))?;
        let tracks_pub = match self.detections {
            Some(_) => {
                Some(shm.tracks_publisher(&self.camera, Qos::perception(self.max_subscribers))?)
            }
            None => None,
        };
        // The capture thread creates the frame streams; `None`: shutdown came first.
        let when_ready = |topic| {
            frame_subscriber_when_ready(
                &shm,
                &self.camera,
                topic,
                &self.shared,
                Stage::Policy,
                &self.shutdown,
            )
        };
        // Without a detector, the FFoV stream is the frame clock.
        let ffov = if self.detections.is_none() {
            let Some(s) = when_ready(Topic::Ffov)? else { return Ok(()) };
            Some(s)
        } else {
            None
        };
        let horizon = self.config.horizon.min(self.max_targets as u32).max(1);
        if horizon < self.config.horizon {
            tracing::warn!(
                configured = self.config.horizon,
                used = horizon,
                "the sensor takes shorter plans than policy.horizon"
            );
        }
        // The learned policy reads crops of tracked objects out of the ROI stream.
        let roi = match self.policy {
            Planner::Learned(_) => {
                let Some(s) = when_ready(Topic::Roi)? else { return Ok(()) };
                Some(s)
            }
            Planner::Heuristic(_) => None,
        };
        let mut crop_errors = 0u64;
        let mut conditioned = false;
        let mut tracker = Tracker::new(self.tracker);
        let mut planned: Vec<PlannedWindow> = Vec::with_capacity(horizon as usize);
        let mut next_plan_at: Option<u64> = None;
        let mut plan_id = 0u64;
        while !self.shutdown.is_requested() {
            self.shared.beat(Stage::Policy, monotonic_ns());
            plan_pub.update_connections()?;
            let seq = match (&self.detections, &ffov) {
                (Some(rx), _) => {
                    let first = match rx.recv_timeout(Duration::from_millis(100)) {
                        Ok(f) => f,
                        Err(RecvTimeoutError::Timeout) => continue,
                        Err(RecvTimeoutError::Disconnected) => break,
                    };
                    let mut last = first.sequence;
                    for f in std::iter::once(first).chain(rx.try_iter()) {
                        tracker.update(f.sequence, &f.detections);
                        if let Planner::Learned(l) = &mut self.policy {
                            if !conditioned {
                                conditioned = true;
                                condition_from(l, &f, &self.geometry);
                            }
                            l.policy.builder_mut().observe_detections(
                                f.sequence,
                                tracker.tracks(),
                                &f.detections,
                                &f.global,
                            );
                        }
                        if let Some(o) = self.oracle.as_mut() {
                            o.offset = f.sequence as i64 - f.driver_sequence as i64;
                        }
                        last = f.sequence;
                    }
                    if let (Planner::Learned(l), Some(sub)) = (&mut self.policy, &roi)
                        && let Some((frame, _)) = sub.latest(Duration::ZERO)?
                        && let Err(e) = observe_roi(l, &frame, &tracker, last, &self.geometry)
                    {
                        crop_errors += 1;
                        if crop_errors == 1 || crop_errors.is_power_of_two() {
                            tracing::warn!(error = %e, count = crop_errors, "ROI encoder failed");
                        }
                    }
                    if let Some(p) = &tracks_pub {
                        publish_tracks(
                            p,
                            &tracker,
                            last,
                            self.camera_id,
                            self.geometry.track_to_sensor,
                        )?;
                    }
                    last
                }
                (None, Some(sub)) => {
                    let Some((frame, _)) = sub.latest(Duration::from_millis(100))? else {
                        continue;
                    };
                    let h = frame.header();
                    if let Some(o) = self.oracle.as_mut() {
                        o.offset = h.sequence as i64 - h.driver_sequence as i64;
                    }
                    h.sequence
                }
                (None, None) => break,
            };
            if !self.plan || next_plan_at.is_some_and(|n| seq < n) {
                continue;
            }
            next_plan_at = Some(seq + u64::from(self.config.replan_interval));
            let ctx = PlanContext {
                source_sequence: seq,
                horizon,
                geometry: self.geometry,
                tracks: tracker.tracks(),
                oracle: self.oracle.as_ref().map(|o| o as &dyn Oracle),
            };
            self.policy.policy().plan(&ctx, &mut planned);
            if let Planner::Learned(l) = &self.policy
                && let Some(e) = l.policy.last_error()
            {
                tracing::warn!(error = %e, "learned policy failed; the plan holds the centre");
            }
            if planned.is_empty() {
                continue;
            }
            plan_id += 1;
            let targets = planned
                .iter()
                .map(|p| RoiTarget {
                    sequence: p.sequence,
                    rect: PixelRect::new(p.window.x, p.window.y, p.window.width, p.window.height),
                })
                .collect();
            match self.plans.try_send(RoiSchedule { plan_id, source_sequence: seq, targets }) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    tracing::warn!(plan_id, "capture thread is behind; plan dropped");
                    continue;
                }
                Err(TrySendError::Disconnected(_)) => break,
            }
            let code = self.policy.policy().code();
            let camera_id = self.camera_id;
            plan_pub.publish_with(|p| {
                p.plan_id = plan_id;
                p.source_sequence = seq;
                p.created_timestamp_ns = monotonic_ns();
                p.camera_id = camera_id;
                p.policy = code;
                p.count = planned.len().min(fovea_shm::MAX_PLAN_ENTRIES) as u32;
                for (e, t) in p.entries.iter_mut().zip(&planned) {
                    e.target_sequence = t.sequence;
                    e.rect = WireRect {
                        x: t.window.x,
                        y: t.window.y,
                        width: t.window.width,
                        height: t.window.height,
                    };
                    e.object_id = u32::try_from(t.object_id).unwrap_or(u32::MAX);
                    e.score = t.score;
                }
            })?;
            self.shared.plans.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            tracing::trace!(plan_id, source = seq, "plan published");
        }
        Ok(())
    }
}

/// Sets the learned policy's conditioning token from the first detected frame (its RoIAlign
/// features at the configured initial box); without a box the policy is unconditioned.
fn condition_from(l: &mut LearnedParts, f: &DetectedFrame, g: &PlanGeometry) {
    let image =
        (g.sensor_width as f32 / g.track_to_sensor, g.sensor_height as f32 / g.track_to_sensor);
    let Some(b) = l.condition else {
        l.policy.builder_mut().set_condition(None, image);
        return;
    };
    let s = 1.0 / g.track_to_sensor;
    let fb = b.scaled(s, s);
    // The box's features: the detection that overlaps it best (the inference thread computed
    // RoIAlign for every detection); none overlapping: zeros, the box alone conditions.
    let n = l.policy.shape().global_dim;
    let best = f
        .detections
        .iter()
        .enumerate()
        .map(|(i, d)| (i, d.bbox.iou(&fb)))
        .filter(|(_, iou)| *iou > 0.0)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i);
    let zeros = vec![0.0; n];
    let features = match best {
        Some(i) if f.global.len() >= (i + 1) * n => &f.global[i * n..(i + 1) * n],
        _ => &zeros[..],
    };
    l.policy.builder_mut().set_condition(Some((features, fb)), image);
}

/// Feeds the ROI encoder's features of every track wholly inside `frame`'s ROI window (the
/// tracks predicted from their latest update at `last` to the ROI frame's sequence).
fn observe_roi(
    l: &mut LearnedParts,
    frame: &fovea_shm::Frame,
    tracker: &Tracker,
    last: u64,
    g: &PlanGeometry,
) -> Result<(), String> {
    let (h, pixels) = frame.parts();
    let r = h.roi;
    if r.width == 0 || r.height == 0 || h.sequence < last {
        return Ok(());
    }
    let Some(view) = frame_view(h, pixels) else {
        return Ok(());
    };
    let window =
        fovea_perception::policy::Window { x: r.x, y: r.y, width: r.width, height: r.height };
    let (sx, sy) = (h.width as f32 / r.width as f32, h.height as f32 / r.height as f32);
    let ahead = u32::try_from(h.sequence - last).unwrap_or(u32::MAX);
    let inside: Vec<(u64, BBox)> =
        objects_in_window(tracker.tracks(), &window, g.track_to_sensor, ahead)
            .map(|(t, b)| (t.id, b.scaled(sx, sy)))
            .collect();
    let size = l.encoder.size();
    for (id, rect) in inside {
        let features = l
            .encoder
            .run(|input| crop_resized(&view, &rect, size, input))
            .map_err(|e| e.to_string())?;
        l.policy.builder_mut().observe_roi(h.sequence, id, features);
    }
    Ok(())
}

fn publish_tracks(
    publisher: &fovea_shm::MessagePublisher<TracksMsg>,
    tracker: &Tracker,
    sequence: u64,
    camera_id: u32,
    to_sensor: f32,
) -> Result<(), ShmError> {
    let min_hits = tracker.config().min_hits;
    publisher
        .publish_with(|m| {
            m.sequence = sequence;
            m.camera_id = camera_id;
            let mut n = 0;
            for t in
                tracker.tracks().iter().filter(|t| t.hits >= min_hits).take(fovea_shm::MAX_TRACKS)
            {
                let b = t.bbox().scaled(to_sensor, to_sensor);
                let (vx, vy) = t.velocity();
                m.tracks[n] = WireTrack {
                    id: t.id,
                    x1: b.x1,
                    y1: b.y1,
                    x2: b.x2,
                    y2: b.y2,
                    vx: vx * to_sensor,
                    vy: vy * to_sensor,
                    score: t.score,
                    class: t.class,
                    hits: t.hits,
                    frames_since_update: t.time_since_update,
                };
                n += 1;
            }
            m.count = n as u32;
        })
        .map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PolicyConfig;

    #[test]
    fn oracle_follows_the_ground_truth_in_driver_sequences() {
        let mut o = SceneOracle::new(SceneConfig::default(), OracleTarget::Ball).unwrap();
        let mut gt = Vec::new();
        Scene::new(SceneConfig::default()).unwrap().ground_truth(40, &mut gt);
        let ball = gt.iter().find(|g| g.class == ObjectClass::Ball).unwrap().bbox;
        o.offset = 100; // host 140 is driver 40
        let b = o.target_box(140).unwrap();
        assert!((b.x1 - ball.x).abs() < 1e-3 && (b.y1 - ball.y).abs() < 1e-3);
        assert!(o.target_box(50).is_none());
    }

    #[test]
    fn every_kind_makes_a_policy() {
        for kind in [
            PolicyKind::Fixed { centre: (0.5, 0.5) },
            PolicyKind::Scripted { path: vec![(0.1, 0.1)], period_s: 1.0 },
            PolicyKind::Largest,
            PolicyKind::Confident,
            PolicyKind::Saccade { classes: vec![3], dwell: 2 },
            PolicyKind::Follow { initial: [1.0, 2.0, 3.0, 4.0] },
            PolicyKind::Oracle { target: OracleTarget::Ball },
        ] {
            let p = make_policy(
                &PolicyConfig { kind, history: 4, horizon: 16, replan_interval: 8 },
                30.0,
            )
            .unwrap();
            assert!(!p.name().is_empty());
        }
    }
}
