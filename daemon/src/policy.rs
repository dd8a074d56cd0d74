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
use fovea_perception::learned::crop_resized;
use fovea_perception::policy::{Oracle, Policy, PolicyChoice, Salience};
use fovea_perception::{BBox, Detection, FrameInput, Planner, RoiInput, Tracker};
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
    /// RoIAlign features at the policy's condition box (learned policy with a condition, in
    /// the first frame sent only; empty otherwise). The planner uses the first frame's.
    pub condition: Vec<f32>,
}

/// The daemon's planner: the one planning loop of `fovea_perception` over the configured
/// policy.
pub type DaemonPlanner = Planner<Box<dyn Policy + Send>>;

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

/// The configured heuristic policy, as the evaluation builds its methods
/// ([`PolicyChoice`]); `None` for `learned`, whose networks the caller loads.
pub fn make_policy(cfg: &PolicyConfig, fps: f64) -> Option<Box<dyn Policy + Send>> {
    let choice = match &cfg.kind {
        PolicyKind::Fixed { centre } => PolicyChoice::Fixed { centre: *centre },
        PolicyKind::Scripted { path, period_s } => {
            PolicyChoice::Scripted { path: path.clone(), period_s: *period_s, fps }
        }
        PolicyKind::Largest => PolicyChoice::Salient(Salience::Largest),
        PolicyKind::Confident => PolicyChoice::Salient(Salience::Confident),
        PolicyKind::Saccade { classes, dwell } => {
            PolicyChoice::Saccade { classes: classes.clone(), dwell: *dwell }
        }
        PolicyKind::Follow { initial } => PolicyChoice::Follow {
            initial: BBox::from_xywh(
                initial[0] as f32,
                initial[1] as f32,
                initial[2] as f32,
                initial[3] as f32,
            ),
        },
        PolicyKind::Oracle { .. } => PolicyChoice::Oracle,
        PolicyKind::Learned(_) => return None,
    };
    Some(choice.build())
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
    /// Whether there is an ROI to plan (not in the spatial baseline).
    pub plan: bool,
    /// Lock-step (`sensor.mock.pacing = "lock-step"`): wait for each frame's ROI before
    /// reading crops, and say when a frame is done ([`Shared::policy_done`]), which the
    /// capture thread waits for.
    pub lock_step: bool,
    /// The planning loop over the configured policy (its horizon already fitted to the
    /// sensor's longest plan).
    pub planner: DaemonPlanner,
    /// Detections from the inference thread (`None`: no detector; follow the FFoV stream).
    pub detections: Option<Receiver<DetectedFrame>>,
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
        // A policy that reads crops of tracked objects (the learned one) reads them out of
        // the ROI stream.
        let roi = if self.planner.policy().wants_roi() && self.detections.is_some() {
            let Some(s) = when_ready(Topic::Roi)? else { return Ok(()) };
            Some(s)
        } else {
            None
        };
        let mut crop_errors = 0u64;
        let mut plan_id = 0u64;
        while !self.shutdown.is_requested() {
            self.shared.beat(Stage::Policy, monotonic_ns());
            plan_pub.update_connections()?;
            match (&self.detections, &ffov) {
                (Some(rx), _) => {
                    let first = match rx.recv_timeout(Duration::from_millis(100)) {
                        Ok(f) => f,
                        Err(RecvTimeoutError::Timeout) => continue,
                        Err(RecvTimeoutError::Disconnected) => break,
                    };
                    let mut last = first.sequence;
                    for f in std::iter::once(first).chain(rx.try_iter()) {
                        self.planner.observe(&FrameInput {
                            sequence: f.sequence,
                            detections: &f.detections,
                            features: &f.global,
                            condition: (!f.condition.is_empty()).then_some(&f.condition[..]),
                        });
                        if let Some(o) = self.oracle.as_mut() {
                            o.offset = f.sequence as i64 - f.driver_sequence as i64;
                        }
                        last = f.sequence;
                    }
                    // Lock-step: the ROI of this very frame (it is published just after its FFoV).
                    let wait =
                        if self.lock_step { Duration::from_millis(20) } else { Duration::ZERO };
                    if let Some(sub) = &roi
                        && let Some(frame) = newest_roi(sub, last, wait, self.lock_step)?
                        && let Err(e) = observe_roi(&mut self.planner, &frame)
                    {
                        crop_errors += 1;
                        if crop_errors == 1 || crop_errors.is_power_of_two() {
                            tracing::warn!(error = %e, count = crop_errors, "ROI encoder failed");
                        }
                    }
                    if let Some(p) = &tracks_pub {
                        let to_sensor = self.planner.geometry().track_to_sensor;
                        publish_tracks(p, self.planner.tracker(), last, self.camera_id, to_sensor)?;
                    }
                }
                (None, Some(sub)) => {
                    let Some((frame, _)) = sub.latest(Duration::from_millis(100))? else {
                        continue;
                    };
                    let h = frame.header();
                    if let Some(o) = self.oracle.as_mut() {
                        o.offset = h.sequence as i64 - h.driver_sequence as i64;
                    }
                    // No detector: the frame only moves the clock (and the tracker, empty).
                    self.planner.observe(&FrameInput {
                        sequence: h.sequence,
                        detections: &[],
                        features: &[],
                        condition: None,
                    });
                }
                (None, None) => break,
            }
            let Some(seq) = self.planner.last_sequence() else { continue };
            // Whatever follows (a plan, or none), this frame is done once it is handed over.
            let _done = Done { shared: &self.shared, next: seq + 1 };
            if !self.plan {
                continue;
            }
            let oracle = self.oracle.as_ref().map(|o| o as &dyn Oracle);
            let Some(planned) = self.planner.plan(oracle) else { continue };
            let targets = planned
                .iter()
                .map(|p| RoiTarget {
                    sequence: p.sequence,
                    rect: PixelRect::new(p.window.x, p.window.y, p.window.width, p.window.height),
                })
                .collect();
            plan_id += 1;
            let schedule = RoiSchedule { plan_id, source_sequence: seq, targets };
            match self.plans.try_send(schedule) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    tracing::warn!(plan_id, "capture thread is behind; plan dropped");
                    continue;
                }
                Err(TrySendError::Disconnected(_)) => break,
            }
            if let Some(e) = self.planner.policy().last_failure() {
                tracing::warn!(error = %e, "policy failed; the plan holds the centre");
            }
            let planned = self.planner.last_plan();
            let code = self.planner.policy().code();
            let camera_id = self.camera_id;
            plan_pub.publish_with(|p| {
                p.plan_id = plan_id;
                p.source_sequence = seq;
                p.created_timestamp_ns = monotonic_ns();
                p.camera_id = camera_id;
                p.policy = code;
                p.count = planned.len().min(fovea_shm::MAX_PLAN_ENTRIES) as u32;
                for (e, t) in p.entries.iter_mut().zip(planned) {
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

/// Marks the policy stage done with every frame before `next` when dropped (at the end of a
/// loop iteration, however it ends).
struct Done<'a> {
    shared: &'a Shared,
    next: u64,
}

impl Drop for Done<'_> {
    fn drop(&mut self) {
        self.shared.policy_done.fetch_max(self.next, std::sync::atomic::Ordering::Release);
    }
}

/// The newest ROI frame; in lock-step, the first one at or after sequence `at` (waiting up to
/// one second for it: a frame without an ROI, `roi-period` > 1, has none).
fn newest_roi(
    sub: &fovea_shm::FrameSubscriber,
    at: u64,
    wait: Duration,
    lock_step: bool,
) -> Result<Option<fovea_shm::Frame>, ShmError> {
    if !lock_step {
        return Ok(sub.latest(wait)?.map(|(f, _)| f));
    }
    let until = std::time::Instant::now() + Duration::from_secs(1);
    while std::time::Instant::now() < until {
        if let Some((f, _)) = sub.latest(wait)?
            && f.header().sequence >= at
        {
            return Ok(Some(f));
        }
    }
    Ok(None)
}

/// Gives the planner the newest ROI frame: each track predicted wholly inside its window is
/// cropped straight out of the sample into the policy's input.
fn observe_roi(planner: &mut DaemonPlanner, frame: &fovea_shm::Frame) -> Result<usize, String> {
    let (h, pixels) = frame.parts();
    let r = h.roi;
    if r.width == 0 || r.height == 0 {
        return Ok(0);
    }
    let Some(view) = frame_view(h, pixels) else {
        return Ok(0);
    };
    let roi = RoiInput {
        sequence: h.sequence,
        window: fovea_perception::policy::Window {
            x: r.x,
            y: r.y,
            width: r.width,
            height: r.height,
        },
        scale: (h.width as f32 / r.width as f32, h.height as f32 / r.height as f32),
    };
    planner
        .observe_roi(&roi, &mut |rect, size, input| crop_resized(&view, rect, size, input))
        .map_err(|e| e.to_string())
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
