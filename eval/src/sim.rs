//! One scene at one budget, every method and task, frame by frame in lock-step.
//!
//! Acquisition is simulated exactly as the mock sensor reads out: the scene is rendered for the
//! sensor window and scale a method reads, so the pixels a method "acquires" are the pixels it
//! would get. The saliency pipeline (detector on the FFoV, tracker, policy, plans applied after
//! the control delay) runs per method; the downstream tracker then follows the task's target
//! with the detector run on the best pixels acquired around its predicted position, and is
//! scored against ground truth. Nothing here knows which method is being scored beyond the
//! acquisition and the policy it selects.

use std::cell::RefCell;
use std::collections::{BTreeMap, HashSet};
use std::rc::Rc;

use fovea_perception::detector::{FrameFormat, FrameView, YoloDetector};
use fovea_perception::kalman::{BoxKalman, KalmanConfig};
use fovea_perception::policy::{
    FixedPolicy, FollowPolicy, Oracle, OraclePolicy, PlanContext, PlanGeometry, PlannedWindow,
    Policy, SaccadePolicy, Salience, SalientPolicy, Window,
};
use fovea_perception::{BBox, Tracker, TrackerConfig};
use fovea_scene::{GroundTruth, ImageMut, Layout, ObjectClass, PixelRect, Scene, SceneConfig};
use serde::Serialize;

use crate::learned::{
    LearnedModels, OwnedFeatureMap, SaliencyFrame, condition, detection_features, observe,
};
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
    /// Mean IoU of the downstream tracker's box with the ground truth (tracking tasks).
    pub iou: Option<f64>,
    /// Fraction of frames with the target wholly inside full-resolution pixels.
    pub target_in_roi: f64,
    /// Text patches read / seen (text task).
    pub text_recall: Option<f64>,
    /// Text patches read.
    pub text_read: usize,
    /// Text patches that appeared whole.
    pub text_total: usize,
    /// Pixels actually read per frame, as a fraction of the sensor (averaged over frames).
    pub pixels_read: f64,
    /// Frames scored.
    pub frames: usize,
}

/// The models of an evaluation: the two detectors, saliency (FFoV) and downstream (crops
/// around the target), and the learned policy's networks when `learned` is evaluated.
pub struct Detectors<'a> {
    /// Runs on the whole FFoV.
    pub saliency: &'a mut YoloDetector,
    /// Runs on crops of the acquired pixels around the target's predicted position.
    pub downstream: &'a mut YoloDetector,
    /// The learned policy (required when the spec lists `learned`).
    pub learned: Option<&'a mut LearnedModels>,
}

/// Progress callback: `(what finished)`.
pub type Progress<'a> = &'a mut dyn FnMut(&str);

/// The per-frame acquisition of a method.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Acquired {
    /// The whole sensor at full resolution.
    full: bool,
    /// An ROI window at full resolution.
    roi: Option<Window>,
    /// The whole sensor at this scale.
    ffov_scale: Option<f64>,
}

/// Ground truth of a scene, frame by frame (computed once).
pub(crate) struct Truth {
    pub(crate) frames: Vec<Vec<GroundTruth>>,
}

impl Truth {
    /// The ground truth of frames `start .. start + n` of `scene`.
    pub(crate) fn of(scene: &Scene, start: u64, n: usize) -> Self {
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
    scene: &Scene,
    seq: u64,
    window: PixelRect,
    out_w: u32,
    out_h: u32,
    buf: &mut Vec<u8>,
) {
    buf.resize((out_w * out_h * 3) as usize, 0);
    let mut img = ImageMut {
        data: buf,
        width: out_w,
        height: out_h,
        stride: out_w as usize * 3,
        layout: Layout::Rgb24,
    };
    // The windows are built inside the sensor; a failure would be a bug in this module.
    if let Err(e) = scene.render(seq, window, &mut img) {
        debug_assert!(false, "render {window:?}: {e}");
        buf.fill(0);
    }
}

pub(crate) fn frame_view(buf: &[u8], w: u32, h: u32) -> FrameView<'_> {
    FrameView { data: buf, width: w, height: h, stride: w as usize * 3, format: FrameFormat::Rgb24 }
}

/// The downstream tracker's target for a tracking task.
pub(crate) fn target_of(task: Task, scene: &SceneSpec, truth: &Truth) -> Option<(u32, u32)> {
    let first = &truth.frames[0];
    match task {
        Task::Ball => first.iter().find(|g| g.class == ObjectClass::Ball).map(|g| (g.id, BALL)),
        Task::Referee => {
            first.iter().find(|g| g.class == ObjectClass::Referee).map(|g| (g.id, REFEREE))
        }
        Task::Player => {
            let players: Vec<&GroundTruth> =
                first.iter().filter(|g| g.class == ObjectClass::Player).collect();
            if players.is_empty() {
                return None;
            }
            let pick =
                (scene.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 33) as usize % players.len();
            Some((players[pick].id, PLAYER))
        }
        Task::Text => None,
    }
}

/// Simulates one scene at one budget for every requested method and task.
///
/// # Panics
/// Never on valid input; the scene settings were validated when the spec was parsed.
pub fn run_scene_budget(
    spec: &EvalSpec,
    scene_spec: &SceneSpec,
    budget: f64,
    det: &mut Detectors<'_>,
    progress: Progress<'_>,
) -> Vec<RunResult> {
    let (sw, sh) = (spec.sensor[0], spec.sensor[1]);
    let scene = match Scene::new(SceneConfig {
        seed: scene_spec.seed,
        sensor_width: sw,
        sensor_height: sh,
        fps: spec.fps,
        players: scene_spec.players,
        referees: scene_spec.referees,
        ball: true,
        text_patches: scene_spec.text_patches,
    }) {
        Ok(s) => s,
        Err(_) => return Vec::new(),
    };
    let n_frames = spec.frames as usize;
    let start = scene_spec.start_frame;
    let truth = Truth::of(&scene, start, n_frames);

    // The foveated acquisition's FFoV and its saliency detections, shared by every policy.
    let (geometry, fw, fh) = foveated_geometry(sw, sh, budget);
    let need_saliency = spec.methods.iter().any(|m| m.is_foveated());
    let need_features = spec.methods.contains(&Method::Learned) && det.learned.is_some();
    let mut saliency: Vec<SaliencyFrame> = Vec::new();
    let mut first_map = OwnedFeatureMap::default();
    if need_saliency {
        let mut buf = Vec::new();
        for n in 0..n_frames {
            render(&scene, start + n as u64, PixelRect::new(0, 0, sw, sh), fw, fh, &mut buf);
            let mut frame = SaliencyFrame::default();
            if det.saliency.detect(&frame_view(&buf, fw, fh), &mut frame.detections).is_err() {
                frame.detections.clear();
            }
            if need_features && let Some(map) = det.saliency.feature_map() {
                detection_features(&map, &frame.detections, &mut frame.global);
                if n == 0 {
                    first_map = OwnedFeatureMap::of(&map);
                }
            }
            saliency.push(frame);
        }
        progress(&format!(
            "scene {} budget {budget}: saliency on {n_frames} FFoV frames",
            scene_spec.seed
        ));
    }

    let mut results = Vec::new();
    for &method in &spec.methods {
        for &task in &spec.tasks {
            if method == Method::Follow && task == Task::Text {
                continue; // nothing to condition on
            }
            if method == Method::Full && budget != spec.budgets[0] {
                // The reference ignores the budget: run at the first budget only and copied
                // to the others by `replicate_full`.
                continue;
            }
            let target = target_of(task, scene_spec, &truth);
            if method == Method::Learned && det.learned.is_none() {
                continue; // refused up front by the caller; nothing to score without models
            }
            let windows = if method.is_foveated() {
                let learned = if method == Method::Learned {
                    det.learned.as_deref_mut().map(|m| LearnedRun {
                        models: m,
                        scene: &scene,
                        first_map: &first_map,
                    })
                } else {
                    None
                };
                Some(schedule(
                    spec, method, task, target, &geometry, &saliency, &truth, start, learned,
                ))
            } else {
                None
            };
            let acquired: Vec<Acquired> = (0..n_frames)
                .map(|n| match method {
                    Method::Full => Acquired { full: true, roi: None, ffov_scale: None },
                    Method::Spatial => {
                        Acquired { full: false, roi: None, ffov_scale: Some(budget.sqrt()) }
                    }
                    Method::Temporal => Acquired {
                        full: (n as u64).is_multiple_of(temporal_period(budget)),
                        roi: None,
                        ffov_scale: None,
                    },
                    _ => Acquired {
                        full: false,
                        roi: windows.as_ref().map(|w| w[n]),
                        ffov_scale: Some(f64::from(fw) / f64::from(sw)),
                    },
                })
                .collect();
            let pixels_read = acquired
                .iter()
                .map(|a| {
                    let px = f64::from(sw) * f64::from(sh);
                    let mut v = if a.full { 1.0 } else { 0.0 };
                    if let Some(s) = a.ffov_scale {
                        v += (f64::from(sw) * s).round() * (f64::from(sh) * s).round() / px;
                    }
                    if let Some(w) = a.roi {
                        v += f64::from(w.width) * f64::from(w.height) / px;
                    }
                    v
                })
                .sum::<f64>()
                / n_frames as f64;
            let mut r = RunResult {
                seed: scene_spec.seed,
                budget,
                method,
                task,
                iou: None,
                target_in_roi: 0.0,
                text_recall: None,
                text_read: 0,
                text_total: 0,
                pixels_read,
                frames: n_frames,
            };
            match (task, target) {
                (Task::Text, _) => score_text(spec, &truth, &acquired, &mut r),
                (_, Some((id, class))) => {
                    score_tracking(
                        spec,
                        &scene,
                        &truth,
                        start,
                        &acquired,
                        id,
                        class,
                        det.downstream,
                        &mut r,
                    );
                }
                (_, None) => {}
            }
            progress(&format!(
                "scene {} budget {budget}: {} on {}",
                scene_spec.seed,
                method.name(),
                task.name()
            ));
            results.push(r);
        }
    }
    results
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
    scene: &'a Scene,
    first_map: &'a OwnedFeatureMap,
}

/// The ROI window of every frame for a foveated method: the saliency pipeline in lock-step.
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
    mut learned: Option<LearnedRun<'_>>,
) -> Vec<Window> {
    let n_frames = saliency.len();
    let mut tracker =
        Tracker::new(TrackerConfig { history: spec.history as usize, ..TrackerConfig::default() });
    let initial = target.and_then(|(id, _)| truth.find(0, id));
    let read: Rc<RefCell<HashSet<u32>>> = Rc::new(RefCell::new(HashSet::new()));
    let mut heuristic: Box<dyn Policy> = match method {
        Method::Largest => Box::new(SalientPolicy::new(Salience::Largest)),
        Method::Confident => Box::new(SalientPolicy::new(Salience::Confident)),
        Method::Saccade => Box::new(SaccadePolicy::new(vec![TEXT], 2)),
        Method::Follow => Box::new(FollowPolicy::new(initial.unwrap_or_else(|| g.centre().bbox()))),
        Method::Oracle if task == Task::Text => {
            Box::new(TextOracle::new(truth, start, *g, Rc::clone(&read)))
        }
        Method::Oracle => Box::new(OraclePolicy),
        _ => Box::new(FixedPolicy::default()),
    };
    if let Some(run) = learned.as_mut() {
        let m = &mut *run.models;
        let p = if task == Task::Text { &mut m.text } else { &mut m.tracking };
        p.reset();
        let cond = if task == Task::Text { None } else { initial };
        condition(p.builder_mut(), run.first_map, cond, g);
    }
    let mut roi_buf = Vec::new();
    let oracle = target.map(|(id, _)| TargetOracle { truth, start, id });
    let mut planned: BTreeMap<u64, Window> = BTreeMap::new();
    let mut out: Vec<PlannedWindow> = Vec::new();
    let mut current = g.centre();
    let mut windows = Vec::with_capacity(n_frames);
    for (n, frame) in saliency.iter().enumerate() {
        let seq = start + n as u64;
        // The window of this frame was decided by plans made before it.
        if let Some(w) = planned.remove(&seq) {
            current = w;
        }
        planned.retain(|s, _| *s > seq);
        windows.push(current);
        tracker.update(seq, &frame.detections);
        if let Some(run) = learned.as_mut() {
            let m = &mut *run.models;
            let p = if task == Task::Text { &mut m.text } else { &mut m.tracking };
            if let Err(e) = observe(
                p.builder_mut(),
                &mut m.encoder,
                run.scene,
                seq,
                tracker.tracks(),
                frame,
                &current,
                g,
                &mut roi_buf,
            ) {
                m.errors.push(format!("ROI encoder at frame {seq}: {e}"));
            }
        }
        if n % spec.replan_interval as usize == 0 {
            let ctx = PlanContext {
                source_sequence: seq,
                horizon: spec.horizon,
                geometry: *g,
                tracks: tracker.tracks(),
                oracle: oracle.as_ref().map(|o| o as &dyn Oracle),
            };
            match learned.as_mut() {
                Some(run) => {
                    let m = &mut *run.models;
                    let p = if task == Task::Text { &mut m.text } else { &mut m.tracking };
                    p.plan(&ctx, &mut out);
                    if let Some(e) = p.last_error() {
                        m.errors.push(format!("policy at frame {seq}: {e}"));
                    }
                }
                None => heuristic.plan(&ctx, &mut out),
            }
            // Receding horizon: the new plan replaces everything from the first frame it can
            // still command (control delay) on.
            let first = seq + u64::from(spec.control_delay);
            planned.retain(|s, _| *s < first);
            for p in out.iter().filter(|p| p.sequence >= first) {
                planned.insert(p.sequence, p.window);
            }
        }
        if method == Method::Oracle && task == Task::Text {
            // The text oracle learns what was read from the acquisitions themselves.
            note_read(&mut read.borrow_mut(), truth, n, &current, spec.text_min_height_px);
        }
    }
    windows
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

fn visible_fraction(b: &BBox, sw: u32, sh: u32) -> f32 {
    let c = BBox::new(b.x1.max(0.0), b.y1.max(0.0), b.x2.min(sw as f32), b.y2.min(sh as f32));
    if b.area() <= 0.0 { 0.0 } else { c.area() / b.area() }
}

/// Where the downstream detector looks in frame `n`: the crop window in sensor pixels and the
/// scale (acquired pixels per sensor pixel) it was acquired at, or nothing (no pixels).
fn crop_source(
    a: &Acquired,
    p: &BBox,
    sw: u32,
    sh: u32,
    cw: u32,
    ch: u32,
) -> Option<(PixelRect, u32, u32)> {
    let (cx, cy) = p.centre();
    let within = |region: PixelRect, scale: f64| {
        // Crop of at most cw × ch acquired pixels, centred on the prediction, inside `region`.
        let rw = ((f64::from(cw) / scale).round() as u32).min(region.width).max(1);
        let rh = ((f64::from(ch) / scale).round() as u32).min(region.height).max(1);
        let x = (f64::from(cx) - f64::from(rw) / 2.0)
            .round()
            .clamp(f64::from(region.x), f64::from(region.x + region.width - rw))
            as u32;
        let y = (f64::from(cy) - f64::from(rh) / 2.0)
            .round()
            .clamp(f64::from(region.y), f64::from(region.y + region.height - rh))
            as u32;
        let ow = ((f64::from(rw) * scale).round() as u32).clamp(1, cw);
        let oh = ((f64::from(rh) * scale).round() as u32).clamp(1, ch);
        (PixelRect::new(x, y, rw, rh), ow, oh)
    };
    let sensor = PixelRect::new(0, 0, sw, sh);
    if a.full {
        return Some(within(sensor, 1.0));
    }
    if let Some(w) = a.roi {
        let wb = w.bbox();
        let inside = {
            let c = BBox::new(p.x1.max(wb.x1), p.y1.max(wb.y1), p.x2.min(wb.x2), p.y2.min(wb.y2));
            if p.area() <= 0.0 { 0.0 } else { c.area() / p.area() }
        };
        if inside >= 0.5 {
            return Some(within(PixelRect::new(w.x, w.y, w.width, w.height), 1.0));
        }
    }
    a.ffov_scale.map(|s| within(sensor, s))
}

#[allow(clippy::too_many_arguments)]
fn score_tracking(
    spec: &EvalSpec,
    scene: &Scene,
    truth: &Truth,
    start: u64,
    acquired: &[Acquired],
    id: u32,
    class: u32,
    downstream: &mut YoloDetector,
    r: &mut RunResult,
) {
    let (sw, sh) = (spec.sensor[0], spec.sensor[1]);
    let facts = downstream.facts();
    let (cw, ch) = (facts.input_width, facts.input_height);
    let Some(first) = truth.find(0, id) else { return };
    let mut kf = BoxKalman::new(&first, &KalmanConfig::default());
    let mut buf = Vec::new();
    let mut dets = Vec::new();
    let (mut iou_sum, mut scored, mut in_roi) = (0.0f64, 0usize, 0usize);
    for (n, a) in acquired.iter().enumerate().skip(1) {
        let gt = truth.find(n, id);
        if let (Some(g), Some(w)) = (gt, a.roi)
            && g.is_inside(&w.bbox(), 0.0)
        {
            in_roi += 1;
        } else if gt.is_some() && a.full {
            in_roi += 1;
        }
        kf.predict();
        let p = kf.bbox();
        if let Some((window, ow, oh)) = crop_source(a, &p, sw, sh, cw, ch) {
            render(scene, start + n as u64, window, ow, oh, &mut buf);
            if downstream.detect(&frame_view(&buf, ow, oh), &mut dets).is_err() {
                dets.clear();
            }
            let (sx, sy) = (window.width as f32 / ow as f32, window.height as f32 / oh as f32);
            let best = dets
                .iter()
                .filter(|d| d.class == class)
                .map(|d| {
                    let b = BBox::new(
                        window.x as f32 + d.bbox.x1 * sx,
                        window.y as f32 + d.bbox.y1 * sy,
                        window.x as f32 + d.bbox.x2 * sx,
                        window.y as f32 + d.bbox.y2 * sy,
                    );
                    (b, b.iou(&p))
                })
                .max_by(|x, y| x.1.total_cmp(&y.1));
            let gate = 1.5 * p.width().max(p.height());
            let matched = best.filter(|(b, iou)| {
                let (bx, by) = b.centre();
                let (px, py) = p.centre();
                *iou >= 0.1 || (bx - px).hypot(by - py) <= gate
            });
            if let Some((b, _)) = matched {
                kf.update(&b);
            }
        }
        if let Some(g) = gt
            && visible_fraction(&g, sw, sh) >= 0.5
        {
            iou_sum += f64::from(kf.bbox().iou(&g));
            scored += 1;
        }
    }
    r.iou = (scored > 0).then(|| iou_sum / scored as f64);
    r.target_in_roi = in_roi as f64 / (acquired.len() - 1).max(1) as f64;
}

fn score_text(spec: &EvalSpec, truth: &Truth, acquired: &[Acquired], r: &mut RunResult) {
    let (sw, sh) = (spec.sensor[0] as f32, spec.sensor[1] as f32);
    let sensor = BBox::new(0.0, 0.0, sw, sh);
    let mut seen = HashSet::new();
    let mut read = HashSet::new();
    let mut frames_with_text_in_roi = 0usize;
    for (n, a) in acquired.iter().enumerate() {
        let mut any_in_roi = false;
        for g in truth.frames[n].iter().filter(|g| g.class == ObjectClass::Text) {
            let b = bbox_of(g);
            if !b.is_inside(&sensor, 0.0) {
                continue;
            }
            seen.insert(g.id);
            let h = g.text.map_or(0, |t| t.char_height_px) as f32;
            let mut legible = false;
            if a.full && h >= spec.text_min_height_px {
                legible = true;
            }
            if let Some(w) = a.roi
                && b.is_inside(&w.bbox(), 0.0)
            {
                any_in_roi = true;
                legible |= h >= spec.text_min_height_px;
            }
            if let Some(s) = a.ffov_scale {
                legible |= h * s as f32 >= spec.text_min_height_px;
            }
            if legible {
                read.insert(g.id);
            }
        }
        if any_in_roi || a.full {
            frames_with_text_in_roi += 1;
        }
    }
    r.text_total = seen.len();
    r.text_read = read.len();
    r.text_recall = (!seen.is_empty()).then(|| read.len() as f64 / seen.len() as f64);
    r.target_in_roi = frames_with_text_in_roi as f64 / acquired.len().max(1) as f64;
}
