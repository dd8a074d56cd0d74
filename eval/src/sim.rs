//! One scene at one budget, every method and task, frame by frame in lock-step.
//!
//! Acquisition is simulated exactly as the mock sensor reads out: the scene is rendered for the
//! sensor window and scale a method reads, so the pixels a method "acquires" are the pixels it
//! would get. The saliency pipeline (detector on the FFoV, tracker, policy, plans applied after
//! the control delay) runs per method. Then real downstream perception runs on the acquired
//! pixels only: a correlation tracker ([`fovea_perception::sot`]) started from the target's
//! box in the first frame follows it through the ROI where the ROI holds its search window,
//! the low-resolution whole field (FFoV, or the spatial baseline's frame) elsewhere, full
//! frames where a method has them, and predicts where it has nothing; a text reader
//! ([`fovea_perception::ocr`], PP-OCRv4) reads each word from the best pixels acquired of it.
//! Both are scored against ground truth. Nothing here knows which method is being scored
//! beyond the acquisition and the policy it selects.

use std::cell::{OnceCell, RefCell};
use std::collections::{HashMap, HashSet, VecDeque};
use std::rc::Rc;

use fovea_drivers::{PlanLimits, RoiSchedule, RoiScheduler, RoiTarget, validate_plan};
use fovea_perception::detector::{FrameFormat, FrameView, YoloDetector};
use fovea_perception::ocr::{TextReader, edit_distance, text_inside};
use fovea_perception::policy::{
    Oracle, PlanContext, PlanGeometry, PlannedWindow, Policy, PolicyChoice, Salience, Window,
};
use fovea_perception::sot::{Acquired, CorrelationTracker, SotConfig};
use fovea_perception::{BBox, Cadence, FrameInput, Planner, RoiInput, TrackerConfig};
use fovea_scene::{GroundTruth, ImageMut, ObjectClass, PixelRect, SceneConfig};
use serde::Serialize;

use crate::learned::{
    LearnedModels, OwnedFeatureMap, SaliencyFrame, condition_features, detection_features,
    render_crop,
};
use crate::source::Source;
use crate::spec::{
    EvalSpec, Method, SceneSpec, Task, foveated_ffov_scale, foveated_roi_fraction, temporal_period,
};

/// Detector class indices (the training classes).
const BALL: u32 = 0;
const PLAYER: u32 = 1;
const REFEREE: u32 = 2;
const TEXT: u32 = 3;

/// One (scene, budget, method, task) result.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RunResult {
    /// Scene seed.
    pub seed: u64,
    /// Budget.
    pub budget: f64,
    /// Method.
    pub method: Method,
    /// Task.
    pub task: Task,
    /// The tracked object's id (tracking tasks).
    pub target: Option<u32>,
    /// Mean IoU of the downstream tracker's box with the ground truth over the frames after
    /// its start (`downstream_start`: the first frame past the control delay, aligned to the
    /// temporal baseline's full frames) where at least half of the target is in view
    /// (tracking tasks).
    pub iou: Option<f64>,
    /// Fraction of frames with the target wholly inside full-resolution pixels, after the
    /// downstream tracker's start (text: of all frames, with a scored word wholly inside them).
    pub target_in_roi: f64,
    /// Word recall: scored words read exactly (case-insensitive) in some frame, over the
    /// scored words (text task).
    pub text_recall: Option<f64>,
    /// Mean over the scored words of the best character accuracy reached (1 - edit distance /
    /// length, at least 0).
    pub char_accuracy: Option<f64>,
    /// Scored words read.
    pub text_read: usize,
    /// Scored words: whole in view with capitals of at least `text-scored-cap-px` and a motion
    /// blur of at most `text-scored-blur` capitals in some frame.
    pub text_total: usize,
    /// Reader runs this method needed (cache hits included).
    pub reads: usize,
    /// Pixels actually read per frame, as a fraction of the sensor (averaged over frames).
    pub pixels_read: f64,
    /// Frames scored.
    pub frames: usize,
}

impl RunResult {
    /// A run not yet scored: no IoU, no reading, nothing in the ROI.
    pub(crate) fn unscored(
        seed: u64,
        budget: f64,
        method: Method,
        task: Task,
        target: Option<u32>,
        pixels_read: f64,
        frames: usize,
    ) -> Self {
        Self {
            seed,
            budget,
            method,
            task,
            target,
            iou: None,
            target_in_roi: 0.0,
            text_recall: None,
            char_accuracy: None,
            text_read: 0,
            text_total: 0,
            reads: 0,
            pixels_read,
            frames,
        }
    }
}

/// The models of an evaluation: the saliency detector (on the FFoV), the downstream text
/// reader (when a scene has the text task) and the learned policy's networks (when the spec
/// lists `learned`).
pub struct Models<'a> {
    /// Runs on the whole FFoV.
    pub saliency: &'a mut YoloDetector,
    /// Reads the words (required for the text task).
    pub reader: Option<&'a mut TextReader>,
    /// The learned policy (required when the spec lists `learned`).
    pub learned: Option<&'a mut LearnedModels>,
    /// Errors met while evaluating (tract failures); the caller reports them.
    pub errors: Vec<String>,
}

/// Progress callback: `(what finished)`.
pub type Progress<'a> = &'a mut dyn FnMut(&str);

/// The per-frame acquisition of a method.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Acquisition {
    /// The whole sensor at full resolution.
    full: bool,
    /// An ROI window at full resolution.
    roi: Option<Window>,
    /// The whole sensor at this scale (the FFoV, or the spatial baseline's frame).
    whole_scale: Option<f64>,
}

/// One task of a method: the task, its target (object id and class) and what the method
/// acquired in every frame.
type TaskRun = (Task, Option<(u32, u32)>, Vec<Acquisition>);

/// Ground truth of a scene, frame by frame (computed once).
pub(crate) struct Truth {
    pub(crate) frames: Vec<Vec<GroundTruth>>,
}

impl Truth {
    /// The ground truth of frames `start .. start + n` of `scene`.
    pub(crate) fn of(scene: &Source<'_>, start: u64, n: usize) -> Self {
        Self {
            frames: (0..n as u64)
                .map(|i| {
                    let mut v = Vec::new();
                    scene.ground_truth(start + i, &mut v);
                    v
                })
                .collect(),
        }
    }

    pub(crate) fn find(&self, n: usize, id: u32) -> Option<BBox> {
        self.frames[n].iter().find(|g| g.id == id).map(bbox_of)
    }
}

pub(crate) fn bbox_of(g: &GroundTruth) -> BBox {
    BBox::from_xywh(g.bbox.x, g.bbox.y, g.bbox.w, g.bbox.h)
}

/// The foveated acquisition at `budget` on a `sw × sh` sensor: the plan geometry (ROI of
/// `budget / 2` of the field of view) and the FFoV size (scale `sqrt(budget / 2)`).
pub(crate) fn foveated_geometry(sw: u32, sh: u32, budget: f64) -> (PlanGeometry, u32, u32) {
    let fs = foveated_ffov_scale(budget);
    let (fw, fh) = (
        ((f64::from(sw) * fs).round() as u32).max(1),
        ((f64::from(sh) * fs).round() as u32).max(1),
    );
    let side = foveated_roi_fraction(budget).sqrt();
    let g = PlanGeometry {
        sensor_width: sw,
        sensor_height: sh,
        roi_width: ((f64::from(sw) * side).round() as u32).max(1),
        roi_height: ((f64::from(sh) * side).round() as u32).max(1),
        track_to_sensor: sw as f32 / fw as f32,
    };
    (g, fw, fh)
}

struct TargetOracle<'a> {
    truth: &'a Truth,
    start: u64,
    id: u32,
}

impl Oracle for TargetOracle<'_> {
    fn target_box(&self, sequence: u64) -> Option<BBox> {
        let n = sequence.checked_sub(self.start)? as usize;
        self.truth.frames.get(n).and_then(|_| self.truth.find(n, self.id))
    }
}

/// Renders `window` of the scene at `out_w × out_h` into `buf` (RGB).
pub(crate) fn render(
    scene: &Source<'_>,
    seq: u64,
    window: PixelRect,
    out_w: u32,
    out_h: u32,
    buf: &mut Vec<u8>,
) {
    buf.resize((out_w * out_h * 3) as usize, 0);
    let mut img = ImageMut::rgb24(buf, out_w, out_h);
    // The windows are built inside the sensor: a window outside it renders black.
    scene.render(seq, window, &mut img);
}

pub(crate) fn frame_view(buf: &[u8], w: u32, h: u32) -> FrameView<'_> {
    FrameView { data: buf, width: w, height: h, stride: w as usize * 3, format: FrameFormat::Rgb24 }
}

fn whole_in(b: &BBox, w: f32, h: f32) -> bool {
    b.x1 >= 0.0 && b.y1 >= 0.0 && b.x2 <= w && b.y2 <= h
}

/// The downstream tracker's targets for a tracking task: an object of the task's class wholly
/// in view in the first frame (the player chosen from the scene seed); for pedestrians of
/// footage, the `scene.targets` longest-lived of those wholly in view at the start.
pub(crate) fn targets_of(
    task: Task,
    scene: &SceneSpec,
    truth: &Truth,
    sensor: (u32, u32),
) -> Vec<(u32, u32)> {
    let (sw, sh) = (sensor.0 as f32, sensor.1 as f32);
    let first: Vec<&GroundTruth> =
        truth.frames[0].iter().filter(|g| whole_in(&bbox_of(g), sw, sh)).collect();
    match task {
        Task::Ball => first
            .iter()
            .find(|g| g.class == ObjectClass::Ball)
            .map(|g| (g.id, BALL))
            .into_iter()
            .collect(),
        Task::Referee => first
            .iter()
            .find(|g| g.class == ObjectClass::Referee)
            .map(|g| (g.id, REFEREE))
            .into_iter()
            .collect(),
        Task::Player => {
            let players: Vec<&&GroundTruth> =
                first.iter().filter(|g| g.class == ObjectClass::Player).collect();
            if players.is_empty() {
                return Vec::new();
            }
            let pick =
                (scene.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 33) as usize % players.len();
            vec![(players[pick].id, PLAYER)]
        }
        Task::Pedestrian => {
            let life =
                |id: u32| truth.frames.iter().filter(|f| f.iter().any(|g| g.id == id)).count();
            let mut people: Vec<(usize, u32)> = first
                .iter()
                .filter(|g| g.class == ObjectClass::Player)
                .map(|g| (life(g.id), g.id))
                .collect();
            people.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
            people.iter().take(scene.targets as usize).map(|&(_, id)| (id, PLAYER)).collect()
        }
        Task::Text => Vec::new(),
    }
}

/// The scene of a spec entry.
pub fn scene_config(spec: &EvalSpec, s: &SceneSpec) -> SceneConfig {
    SceneConfig {
        seed: s.seed,
        sensor_width: spec.sensor[0],
        sensor_height: spec.sensor[1],
        fps: spec.fps,
        kind: s.kind.scene_kind(),
        camera: s.camera.motion(),
        players: s.players,
        referees: s.referees,
        ball: true,
        text_patches: s.text_patches,
    }
}

/// Whole-field images of one scene at one scale, frame by frame, each rendered once per scene
/// and budget: the FFoV of the foveated methods (rendered by the saliency pass), or the
/// spatial baseline's downsampled frame (rendered when a run first reads it; every target's
/// run and the text run read the same pixels).
struct WholeField {
    width: u32,
    height: u32,
    frames: Vec<OnceCell<Vec<u8>>>,
}

impl WholeField {
    /// An empty field of `n_frames` frames of `width`×`height`.
    fn new(width: u32, height: u32, n_frames: usize) -> Self {
        Self { width, height, frames: (0..n_frames).map(|_| OnceCell::new()).collect() }
    }

    /// The spatial baseline's field: the whole sensor downsampled by `scale` per side.
    fn spatial(sensor: (u32, u32), scale: f64, n_frames: usize) -> Self {
        let size = |v: u32| ((f64::from(v) * scale).round() as u32).max(1);
        Self::new(size(sensor.0), size(sensor.1), n_frames)
    }

    /// Frame `n`, rendered from the scene the first time it is asked for.
    fn frame(&self, ctx: &Ctx<'_>, n: usize) -> Option<&[u8]> {
        let cell = self.frames.get(n)?;
        let data = cell.get_or_init(|| {
            let (sw, sh) = ctx.sensor;
            let mut buf = Vec::new();
            let all = PixelRect::new(0, 0, sw, sh);
            render(ctx.scene, ctx.start + n as u64, all, self.width, self.height, &mut buf);
            buf
        });
        Some(data.as_slice())
    }
}

/// The FFoV of every frame, rendered, and (with `detect`) the saliency detector's output on
/// it (with `features`, the detections' RoIAlign features and the first frame's map).
fn saliency_pass(
    scene: &Source<'_>,
    start: u64,
    n_frames: usize,
    (fw, fh): (u32, u32),
    models: &mut Models<'_>,
    detect: bool,
    features: bool,
) -> (Vec<SaliencyFrame>, WholeField, OwnedFeatureMap) {
    let (sw, sh) = scene.sensor();
    let mut saliency = Vec::with_capacity(n_frames);
    let mut ffov = WholeField::new(fw, fh, n_frames);
    let mut first_map = OwnedFeatureMap::default();
    for n in 0..n_frames {
        let mut buf = Vec::new();
        render(scene, start + n as u64, PixelRect::new(0, 0, sw, sh), fw, fh, &mut buf);
        let mut frame = SaliencyFrame::default();
        if detect
            && models.saliency.detect(&frame_view(&buf, fw, fh), &mut frame.detections).is_err()
        {
            frame.detections.clear();
        }
        if features && let Some(map) = models.saliency.feature_map() {
            detection_features(&map, &frame.detections, &mut frame.global);
            if n == 0 {
                first_map = OwnedFeatureMap::of(&map);
            }
        }
        saliency.push(frame);
        ffov.frames[n] = OnceCell::from(buf);
    }
    (saliency, ffov, first_map)
}

/// What a foveated method commanded in one scene at one budget.
#[derive(Debug, Clone, PartialEq)]
pub struct MethodPlans {
    /// The tracked object's id (tracking tasks).
    pub target: Option<u32>,
    /// Every plan it sent, in order (ids from 1; sequences are the scene's frame numbers).
    pub plans: Vec<RoiSchedule>,
    /// The ROI window the sensor read in each frame (from `start_frame`).
    pub windows: Vec<Window>,
}

/// The plans and ROI windows of `method` on `task` (and its first target) in one scene at one
/// budget: exactly the acquisition [`run_scene_budget`] scores, without the scoring. `None`
/// for a method that plans nothing (full, spatial, temporal), for `learned` without its
/// networks, and for a tracking task without a target.
pub fn method_plans(
    spec: &EvalSpec,
    scene_spec: &SceneSpec,
    scene: &Source<'_>,
    budget: f64,
    method: Method,
    task: Task,
    models: &mut Models<'_>,
) -> Option<MethodPlans> {
    if !method.is_foveated() || (method == Method::Learned && models.learned.is_none()) {
        return None;
    }
    let (sw, sh) = scene.sensor();
    let n_frames = spec.frames as usize;
    let start = scene_spec.start_frame;
    let truth = Truth::of(scene, start, n_frames);
    let target = if task.is_tracking() {
        Some(*targets_of(task, scene_spec, &truth, (sw, sh)).first()?)
    } else {
        None
    };
    let (geometry, fw, fh) = foveated_geometry(sw, sh, budget);
    let learned_run = method == Method::Learned;
    let (saliency, _, first_map) = saliency_pass(
        scene,
        start,
        n_frames,
        (fw, fh),
        models,
        method != Method::Oracle,
        learned_run,
    );
    let learned = LearnedRun::of(method, models, scene, &first_map);
    Some(schedule(spec, method, task, target, &geometry, &saliency, &truth, start, learned))
}

/// Simulates one scene at one budget for every requested method and task.
///
/// # Panics
/// Never on valid input; the scene settings were validated when the spec was parsed.
pub fn run_scene_budget(
    spec: &EvalSpec,
    scene_spec: &SceneSpec,
    scene: &Source<'_>,
    budget: f64,
    models: &mut Models<'_>,
    progress: Progress<'_>,
) -> Vec<RunResult> {
    let (sw, sh) = scene.sensor();
    let n_frames = spec.frames as usize;
    let start = scene_spec.start_frame;
    let truth = Truth::of(scene, start, n_frames);
    let tasks = spec.tasks_of(scene_spec);

    // The foveated acquisition's FFoV and its saliency detections, shared by every policy.
    let (geometry, fw, fh) = foveated_geometry(sw, sh, budget);
    let need_ffov = spec.methods.iter().any(|m| m.is_foveated());
    // The oracles plan from the ground truth alone: without another foveated method the
    // detector need not run (the FFoV is still rendered: it is what they acquire).
    let need_saliency = spec.methods.iter().any(|m| m.is_foveated() && *m != Method::Oracle);
    let need_features = spec.methods.contains(&Method::Learned) && models.learned.is_some();
    let (saliency, ffov, first_map) = if need_ffov {
        let pass =
            saliency_pass(scene, start, n_frames, (fw, fh), models, need_saliency, need_features);
        progress(&format!(
            "scene {} budget {budget}: {} on {n_frames} FFoV frames",
            scene_spec.seed,
            if need_saliency { "saliency" } else { "rendered" }
        ));
        pass
    } else {
        (Vec::new(), WholeField::new(fw, fh, n_frames), OwnedFeatureMap::default())
    };

    let ctx = Ctx { spec, scene, truth: &truth, start, sensor: (sw, sh) };
    let mut reads = ReadCache::default();
    let mut results = Vec::new();
    // The spatial baseline's whole field, shared by its runs of every task.
    let spatial = spec
        .methods
        .contains(&Method::Spatial)
        .then(|| WholeField::spatial((sw, sh), budget.sqrt(), n_frames));
    // Tracking runs are scored after every method's acquisition is known, target by target,
    // all methods in lock-step (`score_tracking`).
    let mut tracking: Vec<TrackingRun<'_>> = Vec::new();
    for &method in &spec.methods {
        if method == Method::Full && budget != spec.budgets[0] {
            // The reference ignores the budget: run at the first budget only and copied to
            // the others by `replicate_full`.
            continue;
        }
        if method == Method::Learned && models.learned.is_none() {
            continue; // refused up front by the caller; nothing to score without models
        }
        // Per task: the acquisition of every frame (a policy may plan differently per task).
        let mut runs: Vec<TaskRun> = Vec::new();
        let jobs: Vec<(Task, Option<(u32, u32)>)> = tasks
            .iter()
            .flat_map(|&task| {
                if task.is_tracking() {
                    // No such object wholly in view at the start: no run.
                    targets_of(task, scene_spec, &truth, (sw, sh))
                        .into_iter()
                        .map(|t| (task, Some(t)))
                        .collect::<Vec<_>>()
                } else {
                    vec![(task, None)]
                }
            })
            .collect();
        for &(task, target) in &jobs {
            if method == Method::Follow && task == Task::Text {
                continue; // nothing to condition on
            }
            let windows = if method.is_foveated() {
                let learned = LearnedRun::of(method, models, scene, &first_map);
                Some(
                    schedule(
                        spec, method, task, target, &geometry, &saliency, &truth, start, learned,
                    )
                    .windows,
                )
            } else {
                None
            };
            let acquired: Vec<Acquisition> = (0..n_frames)
                .map(|n| match method {
                    Method::Full => Acquisition { full: true, roi: None, whole_scale: None },
                    Method::Spatial => {
                        Acquisition { full: false, roi: None, whole_scale: Some(budget.sqrt()) }
                    }
                    Method::Temporal => Acquisition {
                        full: (n as u64).is_multiple_of(temporal_period(budget)),
                        roi: None,
                        whole_scale: None,
                    },
                    _ => Acquisition {
                        full: false,
                        roi: windows.as_ref().map(|w| w[n]),
                        whole_scale: Some(f64::from(fw) / f64::from(sw)),
                    },
                })
                .collect();
            runs.push((task, target, acquired));
        }
        let whole = if method.is_foveated() {
            Some(&ffov)
        } else if method == Method::Spatial {
            spatial.as_ref()
        } else {
            None
        };
        for (task, target, acquired) in runs {
            let mut r = RunResult::unscored(
                scene_spec.seed,
                budget,
                method,
                task,
                target.map(|t| t.0),
                pixels_read(&acquired, sw, sh),
                n_frames,
            );
            match (task, target) {
                (Task::Text, _) => match models.reader.as_deref_mut() {
                    Some(reader) => {
                        if let Err(e) =
                            score_text(&ctx, &acquired, whole, reader, &mut reads, &mut r)
                        {
                            models
                                .errors
                                .push(format!("text reader, scene {}: {e}", scene_spec.seed));
                        }
                    }
                    None => models.errors.push("the text task needs the text reader".into()),
                },
                (_, Some((id, _))) => {
                    tracking.push(TrackingRun { result: r, acquired, whole, id });
                    continue;
                }
                (_, None) => {}
            }
            results.push(r);
        }
        progress(&format!("scene {} budget {budget}: {}", scene_spec.seed, method.name()));
    }
    // Every tracking task's targets, each with all its methods at once.
    for &task in tasks.iter().filter(|t| t.is_tracking()) {
        let ids: Vec<u32> =
            targets_of(task, scene_spec, &truth, (sw, sh)).into_iter().map(|(id, _)| id).collect();
        let mut forked = 0;
        for id in ids {
            let (mut runs, rest): (Vec<_>, Vec<_>) =
                tracking.drain(..).partition(|t| t.result.task == task && t.id == id);
            tracking = rest;
            forked += score_tracking(&ctx, &mut runs, id);
            results.extend(runs.into_iter().map(|t| t.result));
        }
        progress(&format!(
            "scene {} budget {budget}: {} tracked ({forked} distinct trackers)",
            scene_spec.seed,
            task.name()
        ));
    }
    results.extend(tracking.into_iter().map(|t| t.result));
    results
}

/// The number of progress steps [`run_scene_budget`] reports for one scene at one budget:
/// the saliency pass (when a foveated method runs), each method's acquisition, and each
/// tracking task's lock-step scoring.
pub fn progress_steps(spec: &EvalSpec, scene: &SceneSpec, budget: f64) -> usize {
    let mut n = spec.methods.len();
    if spec.methods.contains(&Method::Full) && spec.budgets.first() != Some(&budget) {
        n -= 1;
    }
    let tracking = spec.tasks_of(scene).iter().filter(|t| t.is_tracking()).count();
    n + usize::from(spec.methods.iter().any(|m| m.is_foveated())) + tracking
}

fn pixels_read(acquired: &[Acquisition], sw: u32, sh: u32) -> f64 {
    let px = f64::from(sw) * f64::from(sh);
    acquired
        .iter()
        .map(|a| {
            let mut v = if a.full { 1.0 } else { 0.0 };
            if let Some(s) = a.whole_scale {
                v += (f64::from(sw) * s).round() * (f64::from(sh) * s).round() / px;
            }
            if let Some(w) = a.roi {
                v += f64::from(w.width) * f64::from(w.height) / px;
            }
            v
        })
        .sum::<f64>()
        / acquired.len().max(1) as f64
}

/// Copies each full-resolution result of the first budget to every other budget (the
/// reference reads the whole sensor whatever the budget, so it is simulated once per scene).
pub fn replicate_full(spec: &EvalSpec, results: &mut Vec<RunResult>) {
    let Some(&first) = spec.budgets.first() else { return };
    let full: Vec<RunResult> =
        results.iter().filter(|r| r.method == Method::Full && r.budget == first).cloned().collect();
    for &budget in &spec.budgets[1..] {
        results.extend(full.iter().map(|r| RunResult { budget, ..r.clone() }));
    }
}

/// What the learned method needs besides the tracks.
struct LearnedRun<'a> {
    models: &'a mut LearnedModels,
    scene: &'a Source<'a>,
    first_map: &'a OwnedFeatureMap,
}

impl<'a> LearnedRun<'a> {
    /// The learned method's networks and inputs; `None` for another method (or without the
    /// networks).
    fn of(
        method: Method,
        models: &'a mut Models<'_>,
        scene: &'a Source<'a>,
        first_map: &'a OwnedFeatureMap,
    ) -> Option<Self> {
        if method != Method::Learned {
            return None;
        }
        models.learned.as_deref_mut().map(|m| Self { models: m, scene, first_map })
    }
}

/// The policy of a foveated method (the learned one is built by the caller from its
/// networks); the same [`PolicyChoice`] the daemon builds its configured policy from.
fn heuristic_policy<'a>(
    method: Method,
    task: Task,
    initial: Option<BBox>,
    g: &PlanGeometry,
    truth: &Truth,
    start: u64,
    read: &Rc<RefCell<HashSet<u32>>>,
) -> Box<dyn Policy + 'a> {
    let choice = match method {
        Method::Largest => PolicyChoice::Salient(Salience::Largest),
        Method::Confident => PolicyChoice::Salient(Salience::Confident),
        Method::Saccade => PolicyChoice::Saccade { classes: vec![TEXT], dwell: 2 },
        Method::Follow => {
            PolicyChoice::Follow { initial: initial.unwrap_or_else(|| g.centre().bbox()) }
        }
        Method::Oracle if task == Task::Text => {
            return Box::new(TextOracle::new(truth, start, *g, Rc::clone(read)));
        }
        Method::Oracle => PolicyChoice::Oracle,
        _ => PolicyChoice::Fixed { centre: (0.5, 0.5) },
    };
    choice.build()
}

/// Plans on their way to the sensor: a plan made from frame `s` reaches it `delay` frames
/// later (the control delay), when the sensor is about to read frame `s + delay`, and the
/// sensor's schedule ([`RoiScheduler`], the mock device's and the software sensor's) applies
/// it there.
pub(crate) struct SensorLink {
    delay: u64,
    in_flight: VecDeque<(u64, RoiSchedule)>,
    schedule: RoiScheduler,
    limits: PlanLimits,
    next_id: u64,
}

impl SensorLink {
    /// A sensor of geometry `g` whose default ROI is the centred window.
    pub(crate) fn new(g: &PlanGeometry, control_delay: u32, max_targets: usize) -> Self {
        let mut schedule = RoiScheduler::default();
        schedule.reset(pixel_rect_of(&g.centre()));
        Self {
            delay: u64::from(control_delay),
            in_flight: VecDeque::new(),
            schedule,
            limits: PlanLimits {
                roi: (g.roi_width.min(g.sensor_width), g.roi_height.min(g.sensor_height)),
                sensor: (g.sensor_width, g.sensor_height),
                max_targets,
            },
            next_id: 0,
        }
    }

    /// Sends a plan made from frame `source`.
    ///
    /// # Errors
    /// The sensor would refuse it.
    pub(crate) fn send(
        &mut self,
        source: u64,
        plan: &[PlannedWindow],
    ) -> Result<RoiSchedule, fovea_drivers::PlanError> {
        let targets: Vec<RoiTarget> = plan
            .iter()
            .map(|p| RoiTarget { sequence: p.sequence, rect: pixel_rect_of(&p.window) })
            .collect();
        self.next_id += 1;
        validate_plan(self.next_id, &targets, &self.limits)?;
        let schedule = RoiSchedule { plan_id: self.next_id, source_sequence: source, targets };
        self.in_flight.push_back((source + self.delay, schedule.clone()));
        Ok(schedule)
    }

    /// The window the sensor reads in frame `seq` (plans that have arrived by then applied
    /// first).
    pub(crate) fn read(&mut self, seq: u64) -> Window {
        while self.in_flight.front().is_some_and(|(at, _)| *at <= seq) {
            if let Some((_, plan)) = self.in_flight.pop_front() {
                self.schedule.apply_schedule(&plan, seq);
            }
        }
        let r = self.schedule.take(seq).rect;
        Window { x: r.x, y: r.y, width: r.width, height: r.height }
    }
}

fn pixel_rect_of(w: &Window) -> PixelRect {
    PixelRect::new(w.x, w.y, w.width, w.height)
}

/// The ROI window of every frame for a foveated method: the saliency pipeline in lock-step,
/// through the planning loop the daemon runs ([`Planner`]) and the sensor's schedule.
#[allow(clippy::too_many_arguments)]
fn schedule(
    spec: &EvalSpec,
    method: Method,
    task: Task,
    target: Option<(u32, u32)>,
    g: &PlanGeometry,
    saliency: &[SaliencyFrame],
    truth: &Truth,
    start: u64,
    learned: Option<LearnedRun<'_>>,
) -> MethodPlans {
    let n_frames = saliency.len();
    let initial = target.and_then(|(id, _)| truth.find(0, id));
    let read: Rc<RefCell<HashSet<u32>>> = Rc::new(RefCell::new(HashSet::new()));
    let (policy, errors, scene, first_map): (Box<dyn Policy + '_>, _, _, _) = match learned {
        Some(run) => {
            let m = run.models;
            let p = if task == Task::Text { &mut m.text } else { &mut m.tracking };
            p.set_condition_box(if task == Task::Text { None } else { initial });
            (Box::new(p), Some(&mut m.errors), Some(run.scene), Some(run.first_map))
        }
        None => (heuristic_policy(method, task, initial, g, truth, start, &read), None, None, None),
    };
    let mut planner = Planner::new(
        policy,
        TrackerConfig { history: spec.history as usize, ..TrackerConfig::default() },
        *g,
        Cadence { horizon: spec.horizon, replan_interval: spec.replan_interval },
    );
    let mut errors = errors;
    let mut note = |e: String| {
        if let Some(errors) = errors.as_deref_mut() {
            errors.push(e);
        }
    };
    let condition =
        first_map.and_then(|m| condition_features(m, planner.policy().condition_box(), g));
    let oracle = target.map(|(id, _)| TargetOracle { truth, start, id });
    let mut link = SensorLink::new(g, spec.control_delay, usize::MAX);
    let mut roi_buf = Vec::new();
    let mut windows = Vec::with_capacity(n_frames);
    let mut plans = Vec::new();
    for (n, frame) in saliency.iter().enumerate() {
        let seq = start + n as u64;
        // The window of this frame was decided by plans that reached the sensor before it.
        let current = link.read(seq);
        windows.push(current);
        planner.observe(&FrameInput {
            sequence: seq,
            detections: &frame.detections,
            features: &frame.global,
            condition: if n == 0 { condition.as_deref() } else { None },
        });
        if let Some(scene) = scene {
            let roi = RoiInput { sequence: seq, window: current, scale: (1.0, 1.0) };
            let mut crop = |rect: &BBox, size: usize, input: &mut [f32]| {
                render_crop(scene, seq, &current, rect, size, input, &mut roi_buf);
            };
            if let Err(e) = planner.observe_roi(&roi, &mut crop) {
                note(format!("ROI encoder at frame {seq}: {e}"));
            }
        }
        if let Some(plan) = planner.plan(oracle.as_ref().map(|o| o as &dyn Oracle)) {
            match link.send(seq, plan) {
                Ok(sent) => plans.push(sent),
                Err(e) => note(format!("plan of frame {seq} refused: {e}")),
            }
            if let Some(e) = planner.policy().last_failure() {
                note(format!("policy at frame {seq}: {e}"));
            }
        }
        if method == Method::Oracle && task == Task::Text {
            // The text oracle learns what was read from the acquisitions themselves.
            note_read(&mut read.borrow_mut(), truth, n, &current, spec.text_min_height_px);
        }
    }
    MethodPlans { target: target.map(|t| t.0), plans, windows }
}

/// The ground-truth oracle for reading: visits the nearest visible unread text patch.
struct TextOracle {
    patches: Vec<Vec<(u32, BBox, u32)>>,
    start: u64,
    geometry: PlanGeometry,
    read: Rc<RefCell<HashSet<u32>>>,
}

impl TextOracle {
    fn new(
        truth: &Truth,
        start: u64,
        geometry: PlanGeometry,
        read: Rc<RefCell<HashSet<u32>>>,
    ) -> Self {
        let patches = truth
            .frames
            .iter()
            .map(|f| {
                f.iter()
                    .filter(|g| g.class == ObjectClass::Text)
                    .map(|g| (g.id, bbox_of(g), g.text.map_or(0, |t| t.char_height_px)))
                    .collect()
            })
            .collect();
        Self { patches, start, geometry, read }
    }
}

/// Marks the text patches of frame `n` that `window` acquired whole and legibly.
fn note_read(read: &mut HashSet<u32>, truth: &Truth, n: usize, window: &Window, min_height: f32) {
    let w = window.bbox();
    for g in truth.frames[n].iter().filter(|g| g.class == ObjectClass::Text) {
        let h = g.text.map_or(0, |t| t.char_height_px) as f32;
        if h >= min_height && bbox_of(g).is_inside(&w, 0.0) {
            read.insert(g.id);
        }
    }
}

impl Policy for TextOracle {
    fn name(&self) -> &'static str {
        "oracle"
    }
    fn code(&self) -> u32 {
        fovea_perception::policy::code::ORACLE
    }
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
        out.clear();
        let read = self.read.borrow();
        let mut k = 1u64;
        let mut pos = self.geometry.centre().bbox().centre();
        let mut queued: HashSet<u32> = HashSet::new();
        while k <= u64::from(ctx.horizon) {
            let seq = ctx.source_sequence + k;
            let n = (seq - self.start) as usize;
            let Some(frame) = self.patches.get(n) else { break };
            let next = frame
                .iter()
                .filter(|(id, b, _)| {
                    !read.contains(id)
                        && !queued.contains(id)
                        && b.x1 >= 0.0
                        && b.y1 >= 0.0
                        && b.x2 <= self.geometry.sensor_width as f32
                        && b.y2 <= self.geometry.sensor_height as f32
                })
                .min_by(|a, b| {
                    let d = |x: &BBox| {
                        let (cx, cy) = x.centre();
                        (cx - pos.0).hypot(cy - pos.1)
                    };
                    d(&a.1).total_cmp(&d(&b.1))
                });
            let Some(&(id, _, _)) = next else {
                out.push(PlannedWindow {
                    sequence: seq,
                    window: self.geometry.window_at(pos.0, pos.1),
                    object_id: 0,
                    score: 0.0,
                });
                k += 1;
                continue;
            };
            queued.insert(id);
            for _ in 0..2 {
                if k > u64::from(ctx.horizon) {
                    break;
                }
                let seq = ctx.source_sequence + k;
                let n = (seq - self.start) as usize;
                if let Some(b) =
                    self.patches.get(n).and_then(|f| f.iter().find(|p| p.0 == id)).map(|p| p.1)
                {
                    pos = b.centre();
                }
                out.push(PlannedWindow {
                    sequence: seq,
                    window: self.geometry.window_at(pos.0, pos.1),
                    object_id: u64::from(id),
                    score: 1.0,
                });
                k += 1;
            }
        }
    }
}

/// What every scorer of a scene needs.
struct Ctx<'a> {
    spec: &'a EvalSpec,
    scene: &'a Source<'a>,
    truth: &'a Truth,
    start: u64,
    sensor: (u32, u32),
}

/// The whole sensor rectangle as a box.
fn sensor_box(ctx: &Ctx<'_>) -> BBox {
    BBox::new(0.0, 0.0, ctx.sensor.0 as f32, ctx.sensor.1 as f32)
}

/// The whole-pixel rectangle covering `b ∩ window` (sensor pixels), if not empty.
fn pixel_rect(b: &BBox, window: &BBox) -> Option<PixelRect> {
    let x0 = b.x1.max(window.x1).floor().max(0.0);
    let y0 = b.y1.max(window.y1).floor().max(0.0);
    let x1 = b.x2.min(window.x2).ceil();
    let y1 = b.y2.min(window.y2).ceil();
    (x1 > x0 && y1 > y0)
        .then(|| PixelRect::new(x0 as u32, y0 as u32, (x1 - x0) as u32, (y1 - y0) as u32))
}

fn rect_box(r: &PixelRect) -> BBox {
    BBox::from_xywh(r.x as f32, r.y as f32, r.width as f32, r.height as f32)
}

/// Scratch of one frame's acquired pixels for a region: the full-resolution part (ROI or full
/// frame) rendered for the region only, and the whole-field image.
#[derive(Default)]
struct RegionPixels {
    sharp: Vec<u8>,
    sharp_rect: Option<PixelRect>,
}

impl RegionPixels {
    /// Renders the full-resolution pixels `a` acquired of `region` in frame `n`.
    fn fill(&mut self, ctx: &Ctx<'_>, n: usize, a: &Acquisition, region: &BBox) {
        self.sharp_rect = sharp_rect(ctx, a, region);
        if let Some(r) = self.sharp_rect {
            render(ctx.scene, ctx.start + n as u64, r, r.width, r.height, &mut self.sharp);
        }
    }

    /// The images to give the tracker, in order of preference.
    fn sources<'a>(
        &'a self,
        ctx: &Ctx<'_>,
        whole: Option<(&'a [u8], u32, u32)>,
    ) -> Vec<Acquired<'a>> {
        let mut out = Vec::with_capacity(2);
        if let Some(r) = self.sharp_rect {
            out.push(Acquired {
                view: frame_view(&self.sharp, r.width, r.height),
                region: rect_box(&r),
            });
        }
        if let Some((data, w, h)) = whole {
            out.push(Acquired { view: frame_view(data, w, h), region: sensor_box(ctx) });
        }
        out
    }
}

/// The part of `region` that `a` acquired at full resolution (in its ROI, or in a full frame).
fn sharp_rect(ctx: &Ctx<'_>, a: &Acquisition, region: &BBox) -> Option<PixelRect> {
    let area = if let Some(w) = a.roi {
        Some(w.bbox())
    } else if a.full {
        Some(sensor_box(ctx))
    } else {
        None
    };
    area.and_then(|w| pixel_rect(region, &w))
}

/// The whole-field image a method acquired in frame `n` (its FFoV, or the spatial baseline's
/// downsampled frame), if it acquired one.
fn whole_image<'a>(
    ctx: &Ctx<'_>,
    n: usize,
    a: &Acquisition,
    field: Option<&'a WholeField>,
) -> Option<(&'a [u8], u32, u32)> {
    a.whole_scale?;
    let f = field?;
    f.frame(ctx, n).map(|d| (d, f.width, f.height))
}

fn visible_fraction(b: &BBox, sw: u32, sh: u32) -> f32 {
    let c = BBox::new(b.x1.max(0.0), b.y1.max(0.0), b.x2.min(sw as f32), b.y2.min(sh as f32));
    if b.area() <= 0.0 { 0.0 } else { c.area() / b.area() }
}

/// One method's run on one tracking target, waiting for [`score_tracking`].
struct TrackingRun<'a> {
    result: RunResult,
    acquired: Vec<Acquisition>,
    /// The whole-field images the method acquired (its FFoV, or the spatial frame).
    whole: Option<&'a WholeField>,
    id: u32,
}

/// What a tracker is given of a frame: the full-resolution rectangle of its search region
/// and which whole-field image (by address: one image per field and frame).
#[derive(PartialEq)]
struct PixelsKey {
    sharp: Option<PixelRect>,
    whole: Option<*const u8>,
}

/// Methods whose trackers have been given the same pixels in every frame so far, and their
/// (one) tracker.
struct Group {
    tracker: CorrelationTracker,
    members: Vec<usize>,
}

/// The downstream tracker on target `id`, frame by frame, for each of `runs` through what its
/// method acquired; returns how many distinct trackers it ran.
///
/// Each method's result is that of a tracker of its own: the tracker is pure, so methods
/// that gave it the same pixels (the same full-resolution part of its search region and the
/// same whole-field image) in every frame so far have equal trackers. They share one, and a
/// group splits, its tracker cloned, at the first frame where their pixels differ.
fn score_tracking(ctx: &Ctx<'_>, runs: &mut [TrackingRun<'_>], id: u32) -> usize {
    let (sw, sh) = ctx.sensor;
    if runs.is_empty() {
        return 0;
    }
    let n_frames = runs.iter().map(|r| r.acquired.len()).min().unwrap_or(0);
    let step = downstream_step(ctx.spec);
    let Some(s0) = downstream_start(ctx.truth, id, ctx.sensor, ctx.spec.control_delay, step) else {
        return 0;
    };
    let Some(first) = ctx.truth.find(s0, id) else { return 0 };
    let mut groups = vec![Group {
        tracker: CorrelationTracker::new(SotConfig::default()),
        members: (0..runs.len()).collect(),
    }];
    let mut trackers = 1;
    // Per run: IoU sum, frames scored, frames with the target in full-resolution pixels.
    let mut acc = vec![(0.0f64, 0usize, 0usize); runs.len()];
    let mut px = RegionPixels::default();
    for n in s0..n_frames {
        let gt = ctx.truth.find(n, id);
        let mut next = Vec::with_capacity(groups.len());
        for group in groups {
            let region = if n == s0 {
                group.tracker.init_region(first)
            } else {
                group.tracker.search_region()
            };
            let mut parts: Vec<(PixelsKey, Vec<usize>)> = Vec::new();
            for &m in &group.members {
                let a = &runs[m].acquired[n];
                let key = PixelsKey {
                    sharp: sharp_rect(ctx, a, &region),
                    whole: whole_image(ctx, n, a, runs[m].whole).map(|(d, _, _)| d.as_ptr()),
                };
                match parts.iter_mut().find(|(k, _)| *k == key) {
                    Some((_, v)) => v.push(m),
                    None => parts.push((key, vec![m])),
                }
            }
            trackers += parts.len() - 1;
            // A copy of the tracker for every part but the last, which takes it.
            let mut copies: Vec<CorrelationTracker> =
                (1..parts.len()).map(|_| group.tracker.clone()).collect();
            copies.push(group.tracker);
            for ((_, members), mut t) in parts.into_iter().zip(copies) {
                let lead = &runs[members[0]];
                let a = &lead.acquired[n];
                px.fill(ctx, n, a, &region);
                let whole = whole_image(ctx, n, a, lead.whole);
                let sources = px.sources(ctx, whole);
                if n == s0 {
                    t.init(&sources, first);
                } else {
                    let step = t.update(&sources);
                    if let Some(g) = gt {
                        let seen = visible_fraction(&g, sw, sh) >= 0.5;
                        let iou = f64::from(step.bbox.iou(&g));
                        for &m in &members {
                            let a = &runs[m].acquired[n];
                            let sharp = match a.roi {
                                Some(w) => g.is_inside(&w.bbox(), 0.0),
                                None => a.full,
                            };
                            acc[m].2 += usize::from(sharp);
                            if seen {
                                acc[m].0 += iou;
                                acc[m].1 += 1;
                            }
                        }
                    }
                }
                next.push(Group { tracker: t, members });
            }
        }
        groups = next;
    }
    for (run, (iou_sum, scored, in_roi)) in runs.iter_mut().zip(acc) {
        run.result.iou = (scored > 0).then(|| iou_sum / scored as f64);
        run.result.target_in_roi =
            in_roi as f64 / run.acquired.len().saturating_sub(s0 + 1).max(1) as f64;
    }
    trackers
}

/// Frames between the possible starts of the downstream tracker: the least common multiple
/// of the temporal baseline's periods at the spec's budgets, so that every start frame is a
/// full frame of the temporal baseline at every budget (and the full-resolution reference,
/// simulated once for all budgets, starts where every budget's methods start).
fn downstream_step(spec: &EvalSpec) -> usize {
    fn gcd(a: u64, b: u64) -> u64 {
        if b == 0 { a } else { gcd(b, a % b) }
    }
    let lcm = spec.budgets.iter().map(|&b| temporal_period(b)).fold(1u64, |acc, p| {
        let l = acc / gcd(acc, p) * p;
        // A spec with periods that share no factor (budgets 1/3, 1/5, 1/7 ...) would push the
        // start out of the run: beyond 64 frames the start is only delay-aligned.
        if l > 64 { acc } else { l }
    });
    lcm as usize
}

/// The frame at which the downstream tracker of target `id` starts from its true box: the
/// first multiple of `step` at or after `control_delay` at which at least half of the target
/// is in view. No earlier: before the first plan can take effect (the control delay) the
/// foveated methods' ROI is the sensor's default window, which no policy chose, and a template
/// learnt there from the coarse FFoV is a handicap of the instrument, not of a policy (with
/// the tracker started at frame 0, the ground-truth oracle, whose ROI holds the target in every
/// later frame, scored below spatial downsampling at 1/16). `None` when the target is never in
/// view at such a frame (the target is then not scored).
pub(crate) fn downstream_start(
    truth: &Truth,
    id: u32,
    (sw, sh): (u32, u32),
    control_delay: u32,
    step: usize,
) -> Option<usize> {
    let step = step.max(1);
    let first = (control_delay as usize).div_ceil(step) * step;
    (first..truth.frames.len().saturating_sub(1))
        .step_by(step)
        .find(|&n| truth.find(n, id).is_some_and(|b| visible_fraction(&b, sw, sh) >= 0.5))
}

/// One reading of one word: what was read and how close it came.
#[derive(Debug, Clone, PartialEq)]
struct ReadOutcome {
    exact: bool,
    char_accuracy: f64,
}

/// Readings shared by the methods of one scene and budget: the same pixels of the same word
/// in the same frame give the same reading, whichever method acquired them.
#[derive(Default)]
struct ReadCache {
    map: HashMap<(usize, u32, u32, PixelRect), ReadOutcome>,
}

/// Reads the words of every frame from the best pixels `acquired` holds of each: the ROI at
/// full resolution when the word is wholly inside it, else a full frame, else the whole-field
/// image at its own scale; a word counts as read once the reader's string for it equals the
/// ground truth (case-insensitive).
///
/// # Errors
/// The reader's error (tract).
fn score_text(
    ctx: &Ctx<'_>,
    acquired: &[Acquisition],
    field: Option<&WholeField>,
    reader: &mut TextReader,
    cache: &mut ReadCache,
    r: &mut RunResult,
) -> Result<(), fovea_perception::ocr::OcrError> {
    let spec = ctx.spec;
    let (sw, sh) = (ctx.sensor.0 as f32, ctx.sensor.1 as f32);
    // The scored words: whole in view with readable capitals in some frame.
    let mut scored: HashSet<u32> = HashSet::new();
    for f in &ctx.truth.frames {
        for g in f.iter().filter(|g| g.class == ObjectClass::Text) {
            let Some(t) = g.text else { continue };
            let cap = t.char_height_px as f32;
            if cap >= spec.text_scored_cap_px
                && t.blur_px <= spec.text_scored_blur * cap
                && whole_in(&bbox_of(g), sw, sh)
            {
                scored.insert(g.id);
            }
        }
    }
    let mut read: HashSet<u32> = HashSet::new();
    let mut best: HashMap<u32, f64> = HashMap::new();
    let mut frames_with_text = 0usize;
    let mut crop = Vec::new();
    for (n, a) in acquired.iter().enumerate() {
        let seq = ctx.start + n as u64;
        let mut any_sharp = false;
        for g in ctx.truth.frames[n].iter().filter(|g| g.class == ObjectClass::Text) {
            let Some(label) = g.text else { continue };
            let b = bbox_of(g);
            if !scored.contains(&g.id) || !whole_in(&b, sw, sh) {
                continue;
            }
            // The best pixels acquired of this word, and their scale.
            let sharp_area = match a.roi {
                Some(w) if b.is_inside(&w.bbox(), 0.0) => Some(w.bbox()),
                _ if a.full => Some(sensor_box(ctx)),
                _ => None,
            };
            any_sharp |= sharp_area.is_some();
            if read.contains(&g.id) {
                continue;
            }
            let scale =
                if sharp_area.is_some() { 1.0 } else { a.whole_scale.unwrap_or(0.0) as f32 };
            if scale <= 0.0 || label.char_height_px as f32 * scale < spec.reader_min_cap_px {
                continue; // no pixels of it, or too few for any reading
            }
            let margin = (0.25 * b.height()).max(4.0);
            let padded = BBox::new(b.x1 - margin, b.y1 - margin, b.x2 + margin, b.y2 + margin);
            let (rect, key_scale) = match sharp_area {
                Some(area) => match pixel_rect(&padded, &area) {
                    Some(rect) => (rect, 10_000),
                    None => continue,
                },
                None => {
                    // The crop of the whole-field image, in its own pixels.
                    let s = scale;
                    let fb = BBox::new(padded.x1 * s, padded.y1 * s, padded.x2 * s, padded.y2 * s);
                    let limit = BBox::new(0.0, 0.0, (sw * s).round(), (sh * s).round());
                    match pixel_rect(&fb, &limit) {
                        Some(rect) => (rect, (s * 10_000.0).round() as u32),
                        None => continue,
                    }
                }
            };
            r.reads += 1;
            let key = (n, g.id, key_scale, rect);
            let outcome = if let Some(o) = cache.map.get(&key) {
                o.clone()
            } else {
                let (view_w, view_h) = (rect.width, rect.height);
                if sharp_area.is_some() {
                    render(ctx.scene, seq, rect, rect.width, rect.height, &mut crop);
                } else {
                    // Rendered once per frame and budget, only where a word needs it.
                    let Some((data, w, _)) = whole_image(ctx, n, a, field) else { continue };
                    crop.clear();
                    for y in rect.y..rect.y + rect.height {
                        let o = (y as usize * w as usize + rect.x as usize) * 3;
                        crop.extend_from_slice(&data[o..o + rect.width as usize * 3]);
                    }
                }
                let lines = reader.read(&frame_view(&crop, view_w, view_h))?;
                // The lines on this word's board (others in the crop are neighbours').
                let q =
                    label.quad.map(|[x, y]| [x * scale - rect.x as f32, y * scale - rect.y as f32]);
                let text = text_inside(&lines, &q);
                let truth = label.as_str();
                let (got, want) = (text.to_lowercase(), truth.to_lowercase());
                let d = edit_distance(&got, &want) as f64;
                let o = ReadOutcome {
                    exact: got == want,
                    char_accuracy: (1.0 - d / want.chars().count().max(1) as f64).max(0.0),
                };
                cache.map.insert(key, o.clone());
                o
            };
            let e = best.entry(g.id).or_insert(0.0);
            *e = e.max(outcome.char_accuracy);
            if outcome.exact {
                read.insert(g.id);
            }
        }
        frames_with_text += usize::from(any_sharp);
    }
    r.text_total = scored.len();
    r.text_read = read.len();
    r.text_recall = (!scored.is_empty()).then(|| read.len() as f64 / scored.len() as f64);
    r.char_accuracy = (!scored.is_empty()).then(|| {
        // Summed in id order: a HashSet's order changes from run to run, and with it the
        // last bits of a float sum.
        let mut ids: Vec<u32> = scored.iter().copied().collect();
        ids.sort_unstable();
        ids.iter().map(|id| best.get(id).copied().unwrap_or(0.0)).sum::<f64>() / ids.len() as f64
    });
    r.target_in_roi = frames_with_text as f64 / acquired.len().max(1) as f64;
    Ok(())
}

#[cfg(test)]
mod tests {
    use fovea_scene::Scene;

    use super::*;

    const SPEC: &str = r#"
frames = 40
budgets = [0.125]
methods = ["oracle", "fixed"]
tasks = ["player"]

[[scene]]
seed = 7
camera = "broadcast"
"#;

    fn run<'a>(
        acquired: Vec<Acquisition>,
        whole: Option<&'a WholeField>,
        id: u32,
    ) -> TrackingRun<'a> {
        TrackingRun {
            result: RunResult::unscored(
                7,
                0.125,
                Method::Fixed,
                Task::Player,
                Some(id),
                0.0,
                acquired.len(),
            ),
            acquired,
            whole,
            id,
        }
    }

    /// `SPEC`'s scene, its ground truth and its player target.
    fn player_scene() -> (EvalSpec, Source<'static>, Truth, u32) {
        let spec = EvalSpec::parse(SPEC).expect("spec");
        let scene_spec = &spec.scenes[0];
        let scene =
            Source::Scene(Scene::new(scene_config(&spec, scene_spec)).expect("scene").into());
        let truth = Truth::of(&scene, 0, spec.frames as usize);
        let (id, _) = targets_of(Task::Player, scene_spec, &truth, scene.sensor())[0];
        (spec, scene, truth, id)
    }

    #[test]
    fn methods_tracked_in_lock_step_score_as_each_alone() {
        let (spec, scene, truth, id) = player_scene();
        let (sw, sh) = scene.sensor();
        let n = spec.frames as usize;
        let ctx = Ctx { spec: &spec, scene: &scene, truth: &truth, start: 0, sensor: (sw, sh) };
        let (g, fw, fh) = foveated_geometry(sw, sh, 0.125);
        let ffov = WholeField::new(fw, fh, n);
        let scale = Some(f64::from(fw) / f64::from(sw));
        let on_target = |k: usize| {
            let b = truth.find(k, id).unwrap_or_else(|| g.centre().bbox());
            let (cx, cy) = b.centre();
            g.window_at(cx, cy)
        };
        let roi = |w: Window| Acquisition { full: false, roi: Some(w), whole_scale: scale };
        // The target in the ROI; a fixed ROI (twice: they must share a tracker); the ROI on
        // the target for 12 frames and then fixed (shares with the first, then splits); a full
        // frame every fourth frame and nothing between.
        let follow: Vec<Acquisition> = (0..n).map(|k| roi(on_target(k))).collect();
        let fixed: Vec<Acquisition> = (0..n).map(|_| roi(g.centre())).collect();
        let switch: Vec<Acquisition> =
            (0..n).map(|k| roi(if k < 12 { on_target(k) } else { g.centre() })).collect();
        let temporal: Vec<Acquisition> = (0..n)
            .map(|k| Acquisition { full: k % 4 == 0, roi: None, whole_scale: None })
            .collect();
        let all = [
            (follow, Some(&ffov)),
            (fixed.clone(), Some(&ffov)),
            (fixed, Some(&ffov)),
            (switch, Some(&ffov)),
            (temporal, None),
        ];
        let mut together: Vec<TrackingRun<'_>> =
            all.iter().map(|(a, w)| run(a.clone(), *w, id)).collect();
        let trackers = score_tracking(&ctx, &mut together, id);
        assert!(trackers < together.len(), "{trackers} trackers for {} runs", together.len());
        for (t, (a, w)) in together.iter().zip(&all) {
            let mut alone = [run(a.clone(), *w, id)];
            assert_eq!(score_tracking(&ctx, &mut alone, id), 1);
            assert!(t.result.iou.is_some());
            assert_eq!(t.result.iou, alone[0].result.iou);
            assert_eq!(t.result.target_in_roi, alone[0].result.target_in_roi);
        }
        // The copies of one acquisition score the same; different acquisitions do not.
        assert_eq!(together[1].result.iou, together[2].result.iou);
        assert_ne!(together[0].result.target_in_roi, together[1].result.target_in_roi);
    }

    #[test]
    fn the_downstream_tracker_starts_where_every_method_has_its_own_pixels() {
        let (spec, scene, truth, id) = player_scene();
        let (sw, sh) = scene.sensor();
        let n = spec.frames as usize;
        let ctx = Ctx { spec: &spec, scene: &scene, truth: &truth, start: 0, sensor: (sw, sh) };
        // After the control delay, on a full frame of the temporal baseline at every budget.
        assert_eq!(downstream_step(&spec), 8);
        let mut multi = spec.clone();
        multi.budgets = vec![0.25, 0.125, 0.0625, 0.03125];
        assert_eq!(downstream_step(&multi), 32);
        assert_eq!(downstream_start(&truth, id, (sw, sh), 4, 8), Some(8));
        assert_eq!(downstream_start(&truth, id, (sw, sh), 0, 8), Some(0));
        assert_eq!(downstream_start(&truth, id, (sw, sh), 9, 8), Some(16));
        assert_eq!(downstream_start(&truth, 9999, (sw, sh), 4, 8), None);
        // An ROI that holds the target from the first commanded frame on gives the tracker
        // the pixels of a full frame wherever it looks: it scores as full resolution. (With
        // the tracker started at frame 0, from the default window's coarse FFoV, it did not.)
        let (g, fw, fh) = foveated_geometry(sw, sh, 0.125);
        let ffov = WholeField::new(fw, fh, n);
        let scale = Some(f64::from(fw) / f64::from(sw));
        let held: Vec<Acquisition> = (0..n)
            .map(|k| {
                let w = if k < spec.control_delay as usize {
                    g.centre()
                } else {
                    let (cx, cy) = truth.find(k, id).expect("in view").centre();
                    g.window_at(cx, cy)
                };
                Acquisition { full: false, roi: Some(w), whole_scale: scale }
            })
            .collect();
        let full: Vec<Acquisition> =
            (0..n).map(|_| Acquisition { full: true, roi: None, whole_scale: None }).collect();
        let mut runs = vec![run(held, Some(&ffov), id), run(full, None, id)];
        score_tracking(&ctx, &mut runs, id);
        let (a, b) = (runs[0].result.iou.expect("scored"), runs[1].result.iou.expect("scored"));
        assert!(b > 0.5, "full resolution lost the player: {b}");
        // Equal but for float rounding (the ROI's pixels are rendered for the search region).
        assert!((a - b).abs() < 1e-4, "ROI on the target {a}, full frames {b}");
        assert_eq!(runs[0].result.target_in_roi, 1.0);
    }
}
