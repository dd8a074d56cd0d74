//! Training data for the learned policy: scenes run in lock-step through the real saliency
//! pipeline (detector, tracker, token builder, ROI encoder), with the supervision targets of
//! [`crate::learned`] computed from the ground truth at every sampled planning step.
//!
//! The ROI that is actually acquired while the data are generated (and so which objects get
//! ROI features, and which text counts as read) comes from a behaviour policy: at each replan,
//! with probability `explore` the ROI follows one live track chosen at random for the whole
//! horizon, otherwise it follows the supervision targets themselves (the teacher). The scenes
//! are drawn from `seed` and never coincide with the evaluation's scenes (those use small
//! hand-picked seeds; these are 64-bit hashes).

use std::cell::RefCell;
use std::collections::HashSet;
use std::rc::Rc;

use fovea_perception::detector::YoloDetector;
use fovea_perception::learned::{
    LearnedError, PolicyInputs, RoiEncoder, TokenBatch, TokenShape, roi_align_len,
};
use fovea_perception::planner::CropFn;
use fovea_perception::policy::{PlanContext, PlanGeometry, PlannedWindow, Policy, Window};
use fovea_perception::{BBox, Cadence, FrameInput, Planner, RoiInput, Track, TrackerConfig};
use fovea_scene::{
    CameraMotion, GroundTruth, ObjectClass, PixelRect, Scene, SceneConfig, SceneKind,
};

use crate::learned::{
    OwnedFeatureMap, SaliencyFrame, condition_features, detection_features, own_slot, patches_read,
    render_crop, targets,
};
use crate::sim::{SensorLink, Truth, bbox_of, foveated_geometry, frame_view, render};
use crate::source::Source;

/// Which objective the data supervise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolicyTask {
    /// Keep a conditioned target (ball, referee or a player) in the ROI.
    Tracking,
    /// Capture text patches not read yet.
    Text,
}

/// What to generate.
#[derive(Debug, Clone)]
pub struct PolicyDataSpec {
    /// Objective.
    pub task: PolicyTask,
    /// Seed of the whole set.
    pub seed: u64,
    /// Sensor size.
    pub sensor: [u32; 2],
    /// Frames per second.
    pub fps: f64,
    /// Frames per scene.
    pub frames: u32,
    /// Pixel budgets; each scene uses one, drawn from the seed.
    pub budgets: Vec<f64>,
    /// T_o.
    pub history: u32,
    /// T_p.
    pub horizon: u32,
    /// T_a.
    pub replan_interval: u32,
    /// Frames from a plan's source frame to the first frame it commands.
    pub control_delay: u32,
    /// A sample every this many frames.
    pub sample_every: u32,
    /// Probability that a replan of the behaviour policy explores (random track).
    pub explore: f64,
    /// Legibility threshold (the evaluation's).
    pub text_min_height_px: f32,
    /// Object slots.
    pub max_objects: usize,
}

/// One planning step: the tokens, and per planned frame a target distribution over the slots
/// and whether that frame is supervised.
#[derive(Debug, Clone)]
pub struct PolicySample {
    /// Model inputs.
    pub tokens: TokenBatch,
    /// `T_p × N`.
    pub target: Vec<f32>,
    /// `T_p`.
    pub target_mask: Vec<f32>,
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A seeded generator of uniform numbers in `[0, 1)`.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = splitmix(self.0);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        ((self.next() * n as f64) as usize).min(n.saturating_sub(1))
    }
}

/// Scene settings, first frame and budget of training scene `index`.
///
/// The scenes are of the kinds the policy meets (the evaluation's and the daemon's mock
/// sensor's), drawn from the seed, never the evaluation's own seeds:
/// - tracking: soccer, three in four through the broadcast camera (pans and zooms, objects
///   leave and enter the view; every scene of `eval/scenes/default.toml`), one in four from the
///   static camera (the daemon's default mock scene); 12–22 players, 4–8 boards;
/// - text: three in four drives down a street (4–8 pedestrians, 5–8 signs, as the
///   evaluation's road scenes), one in four the boards of a soccer match (the daemon's scene).
///
/// Until 2026-12-24 every scene was a static-camera soccer match, for both tasks: neither of
/// the evaluation's kinds (`docs/policy.md`, "Training scenes").
pub fn scene_of(spec: &PolicyDataSpec, index: u64) -> (SceneConfig, u64, f64) {
    let h = |k: u64| splitmix(spec.seed ^ splitmix(index.wrapping_mul(977).wrapping_add(k)));
    let road = spec.task == PolicyTask::Text && h(6) % 4 != 0;
    let broadcast = spec.task == PolicyTask::Tracking && h(6) % 4 != 0;
    let cfg = SceneConfig {
        seed: h(1),
        sensor_width: spec.sensor[0],
        sensor_height: spec.sensor[1],
        fps: spec.fps,
        kind: if road { SceneKind::Road } else { SceneKind::Soccer },
        camera: if broadcast { CameraMotion::Broadcast } else { CameraMotion::Static },
        players: if road { 4 + (h(2) % 5) as u32 } else { 12 + 2 * (h(2) % 6) as u32 },
        referees: u32::from(!road),
        ball: !road,
        text_patches: if road { 5 + (h(3) % 4) as u32 } else { 4 + (h(3) % 5) as u32 },
    };
    let budget = spec.budgets[(h(4) % spec.budgets.len().max(1) as u64) as usize];
    (cfg, h(5) % 20_000, budget)
}

/// The conditioned target of a tracking scene: a class among ball, referee and player (those
/// present), then an object of it, from the scene's frame 0.
fn pick_target(first: &[GroundTruth], sw: u32, sh: u32, rng: &mut Rng) -> Option<u32> {
    let on_sensor = |g: &&GroundTruth| {
        let b = bbox_of(g);
        b.x1 >= 0.0 && b.y1 >= 0.0 && b.x2 <= sw as f32 && b.y2 <= sh as f32
    };
    let classes: Vec<ObjectClass> = [ObjectClass::Ball, ObjectClass::Referee, ObjectClass::Player]
        .into_iter()
        .filter(|c| first.iter().filter(on_sensor).any(|g| g.class == *c))
        .collect();
    if classes.is_empty() {
        return None;
    }
    let class = classes[rng.below(classes.len())];
    let of: Vec<&GroundTruth> =
        first.iter().filter(on_sensor).filter(|g| g.class == class).collect();
    Some(of[rng.below(of.len())].id)
}

/// The samples of one training scene.
#[derive(Debug, Clone, Default)]
pub struct SceneSamples {
    /// The planning steps kept, in frame order.
    pub samples: Vec<PolicySample>,
    /// Sampled steps left out because the condition box named another track than the
    /// target's own (`docs/policy.md`, "Supervision").
    pub misnamed: usize,
}

/// The behaviour policy of the training data, driven by the [`Planner`] like any policy: it
/// reads what the learned policy reads ([`PolicyInputs`]: the same token builder fed through
/// the same hooks), builds the same tokens, and plans the teacher's or an exploring choice.
struct Behaviour<'a> {
    inputs: PolicyInputs,
    spec: &'a PolicyDataSpec,
    truth: &'a Truth,
    start: u64,
    target: Option<u32>,
    read: Rc<RefCell<HashSet<u32>>>,
    rng: Rng,
    tokens: TokenBatch,
    target_v: Vec<f32>,
    mask_v: Vec<f32>,
    samples: Vec<PolicySample>,
    misnamed: usize,
    /// The step of the last sample (a replan at the same frame uses it: the tokens and
    /// targets are those of the frame).
    sampled: Option<(u64, Step)>,
}

/// One planning step's view of the tracks: the slots' track ids, each slot's windows for the
/// horizon, the target's own slot, and the track the condition box names.
struct Step {
    ids: Vec<u64>,
    windows: Vec<Vec<Window>>,
    own: Option<usize>,
    named: Option<u64>,
}

impl Behaviour<'_> {
    /// Tokens and supervision targets at frame `seq` from `tracks`.
    fn step(&mut self, seq: u64, tracks: &[Track], g: &PlanGeometry) -> Step {
        let image =
            (g.sensor_width as f32 / g.track_to_sensor, g.sensor_height as f32 / g.track_to_sensor);
        let n = (seq - self.start) as usize;
        let builder = self.inputs.builder_mut();
        let named = builder.follow_condition(tracks, image);
        builder.build(seq, tracks, image, &mut self.tokens);
        let slots: Vec<&Track> =
            self.tokens.ids.iter().filter_map(|id| tracks.iter().find(|t| t.id == *id)).collect();
        let windows: Vec<Vec<Window>> = slots
            .iter()
            .map(|t| {
                (1..=self.spec.horizon)
                    .map(|k| {
                        let (cx, cy) = g.to_sensor(&t.predicted(k)).centre();
                        g.window_at(cx, cy)
                    })
                    .collect()
            })
            .collect();
        let boxes: Vec<_> = slots.iter().map(|t| g.to_sensor(&t.bbox())).collect();
        let own = own_slot(self.truth, n, &boxes, self.target);
        targets(
            self.truth,
            n,
            &windows,
            self.target,
            own,
            &self.read.borrow(),
            self.spec.text_min_height_px,
            self.spec.max_objects,
            &mut self.target_v,
            &mut self.mask_v,
        );
        Step { ids: slots.iter().map(|t| t.id).collect(), windows, own, named }
    }

    /// Keeps the sample of frame `seq`, unless it teaches nothing.
    fn sample(&mut self, seq: u64, tracks: &[Track], g: &PlanGeometry) {
        let step = self.step(seq, tracks, g);
        let step = &self.sampled.insert((seq, step)).1;
        if step.ids.is_empty() {
            return;
        }
        // The condition box names another track than the target's own: no input says which
        // object the target is, so the step teaches nothing learnable (for look-alike
        // players, only to ignore the box). It is left out of the data; the behaviour policy
        // still acts on it.
        if step.own.is_some_and(|i| Some(step.ids[i]) != step.named) {
            self.misnamed += 1;
        } else if self.mask_v.iter().any(|m| *m > 0.0) {
            self.samples.push(PolicySample {
                tokens: self.tokens.clone(),
                target: self.target_v.clone(),
                target_mask: self.mask_v.clone(),
            });
        }
    }
}

impl Policy for Behaviour<'_> {
    fn name(&self) -> &'static str {
        "behaviour"
    }
    fn code(&self) -> u32 {
        0
    }
    fn start(&mut self, condition: Option<&[f32]>, geometry: &PlanGeometry) {
        self.inputs.start(condition, geometry);
    }
    fn condition_box(&self) -> Option<BBox> {
        self.inputs.condition_box()
    }
    fn wants_features(&self) -> bool {
        true
    }
    fn observe(&mut self, sequence: u64, tracks: &[Track], frame: &FrameInput<'_>) {
        self.inputs.observe(sequence, tracks, frame);
    }
    fn wants_roi(&self) -> bool {
        self.inputs.wants_roi()
    }
    fn observe_roi(
        &mut self,
        sequence: u64,
        id: u64,
        rect: &BBox,
        crop: &mut CropFn<'_>,
    ) -> Result<(), LearnedError> {
        self.inputs.observe_roi(sequence, id, rect, crop)
    }
    /// With probability `explore` one live track chosen at random for the whole horizon,
    /// otherwise the supervision targets themselves (the teacher).
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
        out.clear();
        let step = match self.sampled.take() {
            Some((seq, step)) if seq == ctx.source_sequence => step,
            _ => self.step(ctx.source_sequence, ctx.tracks, &ctx.geometry),
        };
        if step.ids.is_empty() {
            return;
        }
        let explore = self.rng.next() < self.spec.explore;
        let random = self.rng.below(step.ids.len());
        let n = self.spec.max_objects;
        let mut previous = random;
        for k in 0..self.spec.horizon as usize {
            let slot = if explore {
                random
            } else {
                let row = &self.target_v[k * n..k * n + step.ids.len()];
                row.iter().position(|v| *v > 0.0).unwrap_or(previous)
            };
            previous = slot;
            out.push(PlannedWindow {
                sequence: ctx.source_sequence + 1 + k as u64,
                window: step.windows[slot][k],
                object_id: step.ids[slot],
                score: 1.0,
            });
        }
    }
}

/// Runs training scene `index` and returns its samples, and the encoder (which the scene's
/// behaviour policy held).
///
/// # Errors
/// A message when the scene cannot be built or a network fails.
pub fn scene_samples(
    spec: &PolicyDataSpec,
    index: u64,
    detector: &mut YoloDetector,
    encoder: RoiEncoder,
) -> Result<(SceneSamples, RoiEncoder), String> {
    let (cfg, start, budget) = scene_of(spec, index);
    let (sw, sh) = (spec.sensor[0], spec.sensor[1]);
    let scene = Source::Scene(Scene::new(cfg).map_err(|e| format!("scene {index}: {e}"))?.into());
    let n_frames = spec.frames as usize;
    let truth = Truth::of(&scene, start, n_frames);
    let (g, fw, fh) = foveated_geometry(sw, sh, budget);
    let mut rng = Rng(splitmix(spec.seed ^ index.wrapping_mul(0x5851_f42d_4c95_7f2d)));
    let target = match spec.task {
        PolicyTask::Tracking => match pick_target(&truth.frames[0], sw, sh, &mut rng) {
            Some(id) => Some(id),
            None => return Ok((SceneSamples::default(), encoder)),
        },
        PolicyTask::Text => None,
    };

    let mut buf = Vec::new();
    let mut first_map = OwnedFeatureMap::default();
    let mut saliency = Vec::with_capacity(n_frames);
    for n in 0..n_frames {
        render(&scene, start + n as u64, PixelRect::new(0, 0, sw, sh), fw, fh, &mut buf);
        let mut frame = SaliencyFrame::default();
        detector
            .detect(&frame_view(&buf, fw, fh), &mut frame.detections)
            .map_err(|e| format!("detector: {e}"))?;
        let map = detector.feature_map().ok_or("the detector exports no stride-8 feature map")?;
        detection_features(&map, &frame.detections, &mut frame.global);
        if n == 0 {
            first_map = OwnedFeatureMap::of(&map);
        }
        saliency.push(frame);
    }
    let channels = first_map.channels;
    let shape = TokenShape {
        max_objects: spec.max_objects,
        history: spec.history as usize,
        horizon: spec.horizon as usize,
        roi_dim: encoder.dim(),
        global_dim: roi_align_len(channels),
    };
    let mut inputs = PolicyInputs::new(shape).with_encoder(encoder);
    let initial = target.and_then(|id| truth.find(0, id));
    inputs.set_condition_box(initial);
    let condition = condition_features(&first_map, initial, &g);
    let read: Rc<RefCell<HashSet<u32>>> = Rc::new(RefCell::new(HashSet::new()));
    let behaviour = Behaviour {
        inputs,
        spec,
        truth: &truth,
        start,
        target,
        read: Rc::clone(&read),
        rng,
        tokens: TokenBatch::default(),
        target_v: Vec::new(),
        mask_v: Vec::new(),
        samples: Vec::new(),
        misnamed: 0,
        sampled: None,
    };
    let mut planner = Planner::new(
        behaviour,
        TrackerConfig { history: spec.history as usize, ..TrackerConfig::default() },
        g,
        Cadence { horizon: spec.horizon, replan_interval: spec.replan_interval },
    );
    let mut link = SensorLink::new(&g, spec.control_delay, usize::MAX);
    let mut roi_buf = Vec::new();
    for (n, frame) in saliency.iter().enumerate() {
        let seq = start + n as u64;
        let current = link.read(seq);
        read.borrow_mut().extend(patches_read(&truth, n, &current, spec.text_min_height_px));
        planner.observe(&FrameInput {
            sequence: seq,
            detections: &frame.detections,
            features: &frame.global,
            condition: if n == 0 { condition.as_deref() } else { None },
        });
        let roi = RoiInput { sequence: seq, window: current, scale: (1.0, 1.0) };
        let mut crop = |rect: &BBox, size: usize, input: &mut [f32]| {
            render_crop(&scene, seq, &current, rect, size, input, &mut roi_buf);
        };
        planner.observe_roi(&roi, &mut crop).map_err(|e| format!("ROI encoder: {e}"))?;
        if n % spec.sample_every as usize == 0 {
            let (b, tracks) = planner.parts_mut();
            b.sample(seq, tracks, &g);
        }
        if let Some(plan) = planner.plan(None) {
            link.send(seq, plan).map_err(|e| format!("plan of frame {seq}: {e}"))?;
        }
    }
    let b = planner.into_policy();
    let encoder = b.inputs.into_encoder().ok_or("the encoder went missing")?;
    Ok((SceneSamples { samples: b.samples, misnamed: b.misnamed }, encoder))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(task: PolicyTask) -> PolicyDataSpec {
        PolicyDataSpec {
            task,
            seed: 2029,
            sensor: [1920, 1080],
            fps: 30.0,
            frames: 240,
            budgets: vec![0.25, 0.125, 0.0625],
            history: 4,
            horizon: 16,
            replan_interval: 8,
            control_delay: 4,
            sample_every: 2,
            explore: 0.25,
            text_min_height_px: 12.0,
            max_objects: 25,
        }
    }

    #[test]
    fn training_scenes_are_of_the_kinds_the_policy_meets() {
        let n = 400;
        let tracking: Vec<SceneConfig> =
            (0..n).map(|i| scene_of(&spec(PolicyTask::Tracking), i).0).collect();
        assert!(tracking.iter().all(|c| c.kind == SceneKind::Soccer && c.ball && c.referees == 1));
        assert!(tracking.iter().all(|c| (12..=22).contains(&c.players) && c.players % 2 == 0));
        let broadcast = tracking.iter().filter(|c| c.camera == CameraMotion::Broadcast).count();
        assert!((270..=330).contains(&broadcast), "{broadcast} of {n} broadcast");
        let text: Vec<SceneConfig> =
            (0..n).map(|i| scene_of(&spec(PolicyTask::Text), i).0).collect();
        let road = text.iter().filter(|c| c.kind == SceneKind::Road).count();
        assert!((270..=330).contains(&road), "{road} of {n} road");
        assert!(text.iter().all(|c| c.kind == SceneKind::Soccer || !c.ball));
        // Drawn from the seed: the same index gives the same scene.
        assert_eq!(scene_of(&spec(PolicyTask::Text), 7), scene_of(&spec(PolicyTask::Text), 7));
    }
}
