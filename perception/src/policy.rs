//! Scanpath policies: where the ROI goes over the next `T_p` frames.
//!
//! Every policy implements [`Policy`]: given the tracks (in FFoV pixels) and the geometry, it
//! produces one window per future frame, a rectangle of the configured ROI size (1/16 of the
//! field of view, aspect kept) centred on the chosen object's predicted position and clamped to
//! the sensor. Pure: the plan depends only on what is passed in.

use std::collections::HashSet;

use crate::geometry::BBox;
use crate::tracker::Track;

/// Sensor and ROI geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanGeometry {
    /// Sensor width, pixels.
    pub sensor_width: u32,
    /// Sensor height, pixels.
    pub sensor_height: u32,
    /// ROI window width, sensor pixels.
    pub roi_width: u32,
    /// ROI window height, sensor pixels.
    pub roi_height: u32,
    /// Sensor pixels per pixel of the image the tracks are in (4 for a 0.25× FFoV).
    pub track_to_sensor: f32,
}

/// An ROI window in sensor pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Window {
    /// Left.
    pub x: u32,
    /// Top.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

impl Window {
    /// As a box.
    pub fn bbox(&self) -> BBox {
        BBox::from_xywh(self.x as f32, self.y as f32, self.width as f32, self.height as f32)
    }
}

impl PlanGeometry {
    /// The ROI window centred on `(cx, cy)` (sensor pixels), clamped to the sensor.
    pub fn window_at(&self, cx: f32, cy: f32) -> Window {
        let w = self.roi_width.min(self.sensor_width);
        let h = self.roi_height.min(self.sensor_height);
        let x = (cx - w as f32 / 2.0).round().clamp(0.0, (self.sensor_width - w) as f32) as u32;
        let y = (cy - h as f32 / 2.0).round().clamp(0.0, (self.sensor_height - h) as f32) as u32;
        Window { x, y, width: w, height: h }
    }

    /// The window centred on the sensor.
    pub fn centre(&self) -> Window {
        self.window_at(self.sensor_width as f32 / 2.0, self.sensor_height as f32 / 2.0)
    }

    /// A box in track pixels, in sensor pixels.
    pub fn to_sensor(&self, b: &BBox) -> BBox {
        b.scaled(self.track_to_sensor, self.track_to_sensor)
    }
}

/// One planned frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedWindow {
    /// Frame sequence.
    pub sequence: u64,
    /// Window.
    pub window: Window,
    /// Track the window follows (0: none).
    pub object_id: u64,
    /// Confidence of that choice (the track's score), 0 when not applicable.
    pub score: f32,
}

/// What a policy sees when it plans.
#[derive(Clone, Copy)]
pub struct PlanContext<'a> {
    /// The frame the plan is computed from (the newest frame whose detections are in `tracks`).
    pub source_sequence: u64,
    /// Frames to plan (T_p).
    pub horizon: u32,
    /// Geometry.
    pub geometry: PlanGeometry,
    /// Live tracks (updated at `source_sequence`), in the pixels of the detector's image.
    pub tracks: &'a [Track],
    /// The ground truth, for the oracle (mock sensor only).
    pub oracle: Option<&'a dyn Oracle>,
}

impl std::fmt::Debug for PlanContext<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlanContext")
            .field("source_sequence", &self.source_sequence)
            .field("horizon", &self.horizon)
            .field("tracks", &self.tracks.len())
            .field("oracle", &self.oracle.is_some())
            .finish()
    }
}

/// Where an object really is (only the simulator knows).
pub trait Oracle {
    /// The box (sensor pixels) of the policy's target in frame `sequence`, if visible.
    fn target_box(&self, sequence: u64) -> Option<BBox>;
}

/// A scanpath policy.
pub trait Policy {
    /// Short name (`fixed`, `largest`, ...).
    fn name(&self) -> &'static str;

    /// Code written into published plans (`RoiPlan::policy`).
    fn code(&self) -> u32;

    /// Fills `out` with one window for each of the `ctx.horizon` frames after
    /// `ctx.source_sequence`.
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>);

    /// A new stream begins (the [`Planner`](crate::planner::Planner)'s first frame):
    /// `condition` holds the RoIAlign features at [`condition_box`](Self::condition_box) in
    /// that frame, when the caller could compute them.
    fn start(&mut self, condition: Option<&[f32]>, geometry: &PlanGeometry) {
        let _ = (condition, geometry);
    }

    /// Where (sensor pixels) the caller should compute RoIAlign features of the first frame
    /// for [`start`](Self::start): the conditioning target's initial box, if any.
    fn condition_box(&self) -> Option<BBox> {
        None
    }

    /// Whether the policy reads the detections' RoIAlign features
    /// ([`FrameInput::features`](crate::planner::FrameInput)).
    fn wants_features(&self) -> bool {
        false
    }

    /// One frame, after the tracker was updated with its detections.
    fn observe(&mut self, sequence: u64, tracks: &[Track], frame: &crate::planner::FrameInput<'_>) {
        let _ = (sequence, tracks, frame);
    }

    /// Whether the policy reads crops of the objects inside the ROI.
    fn wants_roi(&self) -> bool {
        false
    }

    /// Track `id` lies wholly inside the ROI of frame `sequence` at `rect` (ROI image pixels):
    /// read its crop through `crop`.
    ///
    /// # Errors
    /// The policy's encoder failed.
    fn observe_roi(
        &mut self,
        sequence: u64,
        id: u64,
        rect: &BBox,
        crop: &mut crate::planner::CropFn<'_>,
    ) -> Result<(), crate::learned::LearnedError> {
        let _ = (sequence, id, rect, crop);
        Ok(())
    }

    /// Why the last plan fell back (the learned policy holds the centre when its network
    /// fails), if it did.
    fn last_failure(&self) -> Option<String> {
        None
    }
}

macro_rules! forward_policy {
    () => {
        fn name(&self) -> &'static str {
            (**self).name()
        }
        fn code(&self) -> u32 {
            (**self).code()
        }
        fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
            (**self).plan(ctx, out)
        }
        fn start(&mut self, condition: Option<&[f32]>, geometry: &PlanGeometry) {
            (**self).start(condition, geometry)
        }
        fn condition_box(&self) -> Option<BBox> {
            (**self).condition_box()
        }
        fn wants_features(&self) -> bool {
            (**self).wants_features()
        }
        fn observe(
            &mut self,
            sequence: u64,
            tracks: &[Track],
            frame: &crate::planner::FrameInput<'_>,
        ) {
            (**self).observe(sequence, tracks, frame)
        }
        fn wants_roi(&self) -> bool {
            (**self).wants_roi()
        }
        fn observe_roi(
            &mut self,
            sequence: u64,
            id: u64,
            rect: &BBox,
            crop: &mut crate::planner::CropFn<'_>,
        ) -> Result<(), crate::learned::LearnedError> {
            (**self).observe_roi(sequence, id, rect, crop)
        }
        fn last_failure(&self) -> Option<String> {
            (**self).last_failure()
        }
    };
}

impl<P: Policy + ?Sized> Policy for Box<P> {
    forward_policy!();
}

impl<P: Policy + ?Sized> Policy for &mut P {
    forward_policy!();
}

/// The heuristic policies by name and settings: what the daemon's configuration and the
/// evaluation's methods both build their policy from (the learned policy needs its networks
/// and is built by [`crate::learned::LearnedPolicy::new`]; the evaluation's text oracle reads
/// the scene's ground truth and lives there).
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyChoice {
    /// [`FixedPolicy`] at a centre (fractions of the sensor).
    Fixed {
        /// Centre.
        centre: (f64, f64),
    },
    /// [`ScriptedPolicy`].
    Scripted {
        /// Waypoints, fractions of the sensor.
        path: Vec<(f64, f64)>,
        /// Seconds per loop.
        period_s: f64,
        /// Frame rate.
        fps: f64,
    },
    /// [`SalientPolicy`] by area or confidence.
    Salient(Salience),
    /// [`SaccadePolicy`] over these classes.
    Saccade {
        /// Classes visited.
        classes: Vec<u32>,
        /// Frames spent on each.
        dwell: u32,
    },
    /// [`FollowPolicy`] from an initial box (sensor pixels).
    Follow {
        /// Initial box.
        initial: BBox,
    },
    /// [`OraclePolicy`].
    Oracle,
}

impl PolicyChoice {
    /// The policy.
    pub fn build(&self) -> Box<dyn Policy + Send> {
        match self {
            Self::Fixed { centre } => Box::new(FixedPolicy { centre: *centre }),
            Self::Scripted { path, period_s, fps } => {
                Box::new(ScriptedPolicy { path: path.clone(), period_s: *period_s, fps: *fps })
            }
            Self::Salient(by) => Box::new(SalientPolicy::new(*by)),
            Self::Saccade { classes, dwell } => {
                Box::new(SaccadePolicy::new(classes.clone(), *dwell))
            }
            Self::Follow { initial } => Box::new(FollowPolicy::new(*initial)),
            Self::Oracle => Box::new(OraclePolicy),
        }
    }
}

/// Policy codes in published plans.
pub mod code {
    /// [`super::FixedPolicy`].
    pub const FIXED: u32 = 1;
    /// Scripted path (the daemon's demo policy).
    pub const SCRIPTED: u32 = 2;
    /// [`super::SalientPolicy`] by area.
    pub const LARGEST: u32 = 3;
    /// [`super::SalientPolicy`] by confidence.
    pub const CONFIDENT: u32 = 4;
    /// [`super::SaccadePolicy`].
    pub const SACCADE: u32 = 5;
    /// [`super::FollowPolicy`].
    pub const FOLLOW: u32 = 6;
    /// [`super::OraclePolicy`].
    pub const ORACLE: u32 = 7;
    /// [`crate::learned::LearnedPolicy`].
    pub const LEARNED: u32 = 8;
}

/// Windows following `track` for the horizon, from its predicted positions.
fn follow_track(ctx: &PlanContext<'_>, track: &Track, out: &mut Vec<PlannedWindow>) {
    for k in 1..=u64::from(ctx.horizon) {
        let seq = ctx.source_sequence + k;
        // The track was last updated at the source frame (or coasted to it).
        let b = ctx.geometry.to_sensor(&track.predicted(k as u32));
        let (cx, cy) = b.centre();
        out.push(PlannedWindow {
            sequence: seq,
            window: ctx.geometry.window_at(cx, cy),
            object_id: track.id,
            score: track.score,
        });
    }
}

fn hold(ctx: &PlanContext<'_>, window: Window, out: &mut Vec<PlannedWindow>) {
    for k in 1..=u64::from(ctx.horizon) {
        out.push(PlannedWindow {
            sequence: ctx.source_sequence + k,
            window,
            object_id: 0,
            score: 0.0,
        });
    }
}

/// Tracks worth looking at: matched within the last few frames.
fn live<'a>(ctx: &PlanContext<'a>) -> impl Iterator<Item = &'a Track> {
    ctx.tracks.iter().filter(|t| t.time_since_update <= 2)
}

/// The track that continues a followed target: of `candidates` (of `class`, when known), the
/// one whose box (`frame_box`) overlaps `reference` most, ties broken by centre distance.
/// `FollowPolicy` and the learned policy's conditioning share it.
pub(crate) fn continuing_track<'a>(
    candidates: impl Iterator<Item = &'a Track>,
    reference: &BBox,
    class: Option<u32>,
    frame_box: impl Fn(&Track) -> BBox,
) -> Option<&'a Track> {
    let distance = |b: &BBox| {
        let ((ax, ay), (bx, by)) = (b.centre(), reference.centre());
        (ax - bx).hypot(ay - by)
    };
    candidates.filter(|t| class.is_none_or(|c| t.class == c)).max_by(|a, b| {
        let (ba, bb) = (frame_box(a), frame_box(b));
        ba.iou(reference)
            .total_cmp(&bb.iou(reference))
            .then(distance(&bb).total_cmp(&distance(&ba)))
    })
}

/// The ROI stays at one point of the field of view (the centre by default).
#[derive(Debug, Clone)]
pub struct FixedPolicy {
    /// Centre as fractions of the sensor width and height.
    pub centre: (f64, f64),
}

impl Default for FixedPolicy {
    fn default() -> Self {
        Self { centre: (0.5, 0.5) }
    }
}

impl Policy for FixedPolicy {
    fn name(&self) -> &'static str {
        "fixed"
    }
    fn code(&self) -> u32 {
        code::FIXED
    }
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
        out.clear();
        let g = ctx.geometry;
        let w = g.window_at(
            (self.centre.0 * f64::from(g.sensor_width)) as f32,
            (self.centre.1 * f64::from(g.sensor_height)) as f32,
        );
        hold(ctx, w, out);
    }
}

/// The ROI follows a closed polyline at constant speed, one loop per period (a demonstration
/// and calibration path; it ignores the scene).
#[derive(Debug, Clone)]
pub struct ScriptedPolicy {
    /// Waypoints, fractions of the sensor.
    pub path: Vec<(f64, f64)>,
    /// Seconds per loop.
    pub period_s: f64,
    /// Frame rate: frame `n` is at `n / fps` seconds.
    pub fps: f64,
}

impl ScriptedPolicy {
    /// Position (fractions of the sensor) at time `t` seconds.
    pub fn position(&self, t: f64) -> (f64, f64) {
        let n = self.path.len();
        if n == 0 {
            return (0.5, 0.5);
        }
        if n == 1 {
            return self.path[0];
        }
        let phase = (t / self.period_s).rem_euclid(1.0) * n as f64;
        let i = (phase.floor() as usize).min(n - 1);
        let f = phase - i as f64;
        let (a, b) = (self.path[i], self.path[(i + 1) % n]);
        (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f)
    }
}

impl Policy for ScriptedPolicy {
    fn name(&self) -> &'static str {
        "scripted"
    }
    fn code(&self) -> u32 {
        code::SCRIPTED
    }
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
        out.clear();
        let g = ctx.geometry;
        for k in 1..=u64::from(ctx.horizon) {
            let seq = ctx.source_sequence + k;
            let (u, v) = self.position(seq as f64 / self.fps);
            let window = g.window_at(
                (u * f64::from(g.sensor_width)) as f32,
                (v * f64::from(g.sensor_height)) as f32,
            );
            out.push(PlannedWindow { sequence: seq, window, object_id: 0, score: 0.0 });
        }
    }
}

/// What makes an object the most salient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Salience {
    /// Largest box.
    Largest,
    /// Highest detector confidence.
    Confident,
}

/// Follows the most salient object (largest or most confident), switching only when another
/// object is clearly more salient (by `switch_margin`), so the ROI does not flicker.
#[derive(Debug, Clone)]
pub struct SalientPolicy {
    by: Salience,
    current: Option<u64>,
    /// A challenger must beat the current target by this factor.
    pub switch_margin: f32,
}

impl SalientPolicy {
    /// A policy ranking by `by`.
    pub fn new(by: Salience) -> Self {
        Self { by, current: None, switch_margin: 1.2 }
    }
}

impl Policy for SalientPolicy {
    fn name(&self) -> &'static str {
        match self.by {
            Salience::Largest => "largest",
            Salience::Confident => "confident",
        }
    }
    fn code(&self) -> u32 {
        match self.by {
            Salience::Largest => code::LARGEST,
            Salience::Confident => code::CONFIDENT,
        }
    }
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
        out.clear();
        let value = |t: &Track| match self.by {
            Salience::Largest => t.bbox().area(),
            Salience::Confident => t.score,
        };
        let best = live(ctx).max_by(|a, b| value(a).total_cmp(&value(b)).then(b.id.cmp(&a.id)));
        let current = self.current.and_then(|id| live(ctx).find(|t| t.id == id));
        let chosen = match (current, best) {
            (Some(c), Some(b)) if value(b) <= value(c) * self.switch_margin => Some(c),
            (_, b) => b,
        };
        match chosen {
            Some(t) => {
                self.current = Some(t.id);
                follow_track(ctx, t, out);
            }
            None => {
                self.current = None;
                hold(ctx, ctx.geometry.centre(), out);
            }
        }
    }
}

/// Round-robin saccades over objects of the chosen classes that have not been captured yet
/// (text to read): each gets `dwell` frames, then the ROI jumps to the next. An object counts
/// as captured once its dwell has started before a later replan. When every candidate has
/// been captured, captured ones are revisited in the same order.
#[derive(Debug, Clone)]
pub struct SaccadePolicy {
    classes: Vec<u32>,
    dwell: u32,
    captured: HashSet<u64>,
    /// `(track id, first frame)` of the slots of the last plan.
    slots: Vec<(u64, u64)>,
}

impl SaccadePolicy {
    /// Saccades over tracks of `classes`, `dwell` frames each (at least 1).
    pub fn new(classes: Vec<u32>, dwell: u32) -> Self {
        Self { classes, dwell: dwell.max(1), captured: HashSet::new(), slots: Vec::new() }
    }

    /// Ids considered captured so far.
    pub fn captured(&self) -> &HashSet<u64> {
        &self.captured
    }
}

impl Policy for SaccadePolicy {
    fn name(&self) -> &'static str {
        "saccade"
    }
    fn code(&self) -> u32 {
        code::SACCADE
    }
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
        out.clear();
        // Slots of the previous plan that have started by now were executed.
        for &(id, start) in &self.slots {
            if start <= ctx.source_sequence {
                self.captured.insert(id);
            }
        }
        let mut candidates: Vec<&Track> = live(ctx)
            .filter(|t| self.classes.is_empty() || self.classes.contains(&t.class))
            .collect();
        if candidates.is_empty() {
            self.slots.clear();
            hold(ctx, ctx.geometry.centre(), out);
            return;
        }
        // Uncaptured first (oldest track first: it was waiting longest), then captured ones.
        candidates.sort_by_key(|t| (self.captured.contains(&t.id), t.first_frame, t.id));
        self.slots.clear();
        let mut k = 1u64;
        let mut i = 0usize;
        while k <= u64::from(ctx.horizon) {
            let t = candidates[i % candidates.len()];
            self.slots.push((t.id, ctx.source_sequence + k));
            for _ in 0..self.dwell {
                if k > u64::from(ctx.horizon) {
                    break;
                }
                let b = ctx.geometry.to_sensor(&t.predicted(k as u32));
                let (cx, cy) = b.centre();
                out.push(PlannedWindow {
                    sequence: ctx.source_sequence + k,
                    window: ctx.geometry.window_at(cx, cy),
                    object_id: t.id,
                    score: t.score,
                });
                k += 1;
            }
            i += 1;
        }
    }
}

/// Follows one conditioned target, given by an initial box (sensor pixels): the track that
/// overlaps it best (or, failing that, the nearest), then that track by id; when it is lost,
/// the track of the same class nearest its last known position.
#[derive(Debug, Clone)]
pub struct FollowPolicy {
    initial: BBox,
    target: Option<u64>,
    last: Option<(BBox, u32)>,
}

impl FollowPolicy {
    /// Follows the object at `initial` (sensor pixels).
    pub fn new(initial: BBox) -> Self {
        Self { initial, target: None, last: None }
    }

    /// The followed track id, once acquired.
    pub fn target(&self) -> Option<u64> {
        self.target
    }
}

impl Policy for FollowPolicy {
    fn name(&self) -> &'static str {
        "follow"
    }
    fn code(&self) -> u32 {
        code::FOLLOW
    }
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
        out.clear();
        let g = ctx.geometry;
        let mut track = self.target.and_then(|id| ctx.tracks.iter().find(|t| t.id == id));
        if track.is_none() {
            let (reference, class) = match self.last {
                Some((b, c)) => (b, Some(c)),
                None => (self.initial, None),
            };
            track = continuing_track(live(ctx), &reference, class, |t| g.to_sensor(&t.bbox()));
        }
        match track {
            Some(t) => {
                self.target = Some(t.id);
                self.last = Some((g.to_sensor(&t.bbox()), t.class));
                follow_track(ctx, t, out);
            }
            None => {
                self.target = None;
                let b = self.last.map_or(self.initial, |l| l.0);
                let (cx, cy) = b.centre();
                hold(ctx, g.window_at(cx, cy), out);
            }
        }
    }
}

/// Knows where the target will be (mock sensor only): windows centred on its true positions.
/// The upper bound a policy could reach with perfect detection and prediction.
#[derive(Debug, Clone, Default)]
pub struct OraclePolicy;

impl Policy for OraclePolicy {
    fn name(&self) -> &'static str {
        "oracle"
    }
    fn code(&self) -> u32 {
        code::ORACLE
    }
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
        out.clear();
        let mut last = ctx.geometry.centre();
        for k in 1..=u64::from(ctx.horizon) {
            let seq = ctx.source_sequence + k;
            if let Some(b) = ctx.oracle.and_then(|o| o.target_box(seq)) {
                let (cx, cy) = b.centre();
                last = ctx.geometry.window_at(cx, cy);
            }
            out.push(PlannedWindow { sequence: seq, window: last, object_id: 0, score: 1.0 });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detection::Detection;
    use crate::tracker::{Tracker, TrackerConfig};

    const G: PlanGeometry = PlanGeometry {
        sensor_width: 1920,
        sensor_height: 1080,
        roi_width: 480,
        roi_height: 270,
        track_to_sensor: 4.0,
    };

    /// Tracks from detections moving right by `v` FFoV pixels per frame.
    fn tracker(objects: &[(f32, f32, f32, f32, u32, f32)], frames: u64) -> Tracker {
        let mut t = Tracker::new(TrackerConfig { min_hits: 1, ..TrackerConfig::default() });
        for f in 0..frames {
            let dets: Vec<Detection> = objects
                .iter()
                .map(|&(x, y, size, v, class, score)| {
                    Detection::new(BBox::from_xywh(x + v * f as f32, y, size, size), class, score)
                })
                .collect();
            t.update(f, &dets);
        }
        t
    }

    fn ctx<'a>(t: &'a Tracker, source: u64) -> PlanContext<'a> {
        PlanContext {
            source_sequence: source,
            horizon: 16,
            geometry: G,
            tracks: t.tracks(),
            oracle: None,
        }
    }

    #[test]
    fn windows_are_clamped_and_sized() {
        assert_eq!(G.window_at(0.0, 0.0), Window { x: 0, y: 0, width: 480, height: 270 });
        assert_eq!(
            G.window_at(5000.0, 5000.0),
            Window { x: 1440, y: 810, width: 480, height: 270 }
        );
        assert_eq!(G.centre(), Window { x: 720, y: 405, width: 480, height: 270 });
    }

    #[test]
    fn fixed_holds_the_centre() {
        let t = tracker(&[], 1);
        let mut out = Vec::new();
        FixedPolicy::default().plan(&ctx(&t, 10), &mut out);
        assert_eq!(out.len(), 16);
        assert_eq!((out[0].sequence, out[15].sequence), (11, 26));
        assert!(out.iter().all(|p| p.window == G.centre()));
    }

    #[test]
    fn salient_follows_the_largest_and_leads_it() {
        let t = tracker(&[(100.0, 100.0, 8.0, 2.0, 1, 0.9), (300.0, 150.0, 20.0, 0.0, 1, 0.5)], 10);
        let mut p = SalientPolicy::new(Salience::Largest);
        let mut out = Vec::new();
        p.plan(&ctx(&t, 9), &mut out);
        assert!(out.iter().all(|w| w.object_id == 2));
        let mut p = SalientPolicy::new(Salience::Confident);
        p.plan(&ctx(&t, 9), &mut out);
        assert!(out.iter().all(|w| w.object_id == 1));
        // The moving object's windows move with its predicted position (2 px/frame ×4 = 8).
        let dx = out[15].window.x as f32 - out[0].window.x as f32;
        assert!((dx - 15.0 * 8.0).abs() < 6.0, "{dx}");
    }

    #[test]
    fn saccade_visits_each_text_once_before_revisiting() {
        let t = tracker(
            &[
                (10.0, 10.0, 8.0, 0.0, 3, 0.9),
                (100.0, 10.0, 8.0, 0.0, 3, 0.9),
                (300.0, 200.0, 8.0, 0.0, 1, 0.9),
            ],
            5,
        );
        let mut p = SaccadePolicy::new(vec![3], 4);
        let mut out = Vec::new();
        p.plan(&ctx(&t, 4), &mut out);
        let ids: Vec<u64> = out.iter().map(|w| w.object_id).collect();
        assert_eq!(&ids[..8], &[1, 1, 1, 1, 2, 2, 2, 2], "only text, 4 frames each");
        assert!(!ids.contains(&3));
        // Both slots have started by frame 4 + 8: both captured at the next replan.
        p.plan(&ctx(&t, 12), &mut out);
        assert_eq!(p.captured().len(), 2);
    }

    #[test]
    fn follow_keeps_its_target_and_reacquires_it() {
        let t = tracker(&[(10.0, 10.0, 8.0, 1.0, 2, 0.9), (100.0, 100.0, 8.0, 0.0, 1, 0.9)], 5);
        // Initial box around the second object, in sensor pixels.
        let mut p = FollowPolicy::new(BBox::from_xywh(400.0, 400.0, 32.0, 32.0));
        let mut out = Vec::new();
        p.plan(&ctx(&t, 4), &mut out);
        assert_eq!(p.target(), Some(2));
        let (cx, cy) = out[0].window.bbox().centre();
        assert!((cx - 416.0).abs() < 2.0 && (cy - 416.0).abs() < 2.0);
        // The target's track disappears; a new one of the same class near its position takes over.
        let t2 = tracker(&[(101.0, 100.0, 8.0, 0.0, 1, 0.9)], 3);
        p.plan(&ctx(&t2, 2), &mut out);
        assert!(out.iter().all(|w| w.object_id == t2.tracks()[0].id));
    }

    #[test]
    fn scripted_path_loops_and_stays_on_the_sensor() {
        let mut p = ScriptedPolicy {
            path: vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)],
            period_s: 4.0,
            fps: 30.0,
        };
        assert_eq!(p.position(0.0), (0.0, 0.0));
        assert_eq!(p.position(1.5), (1.0, 0.5));
        let t = tracker(&[], 1);
        let mut c = ctx(&t, 0);
        c.horizon = 200;
        let mut out = Vec::new();
        p.plan(&c, &mut out);
        assert_eq!(out.len(), 200);
        assert!(out.windows(2).all(|w| w[1].sequence == w[0].sequence + 1));
        assert_ne!(out[0].window, out[60].window);
    }

    struct Truth;

    impl Oracle for Truth {
        fn target_box(&self, sequence: u64) -> Option<BBox> {
            Some(BBox::from_xywh(100.0 + sequence as f32, 500.0, 10.0, 10.0))
        }
    }

    #[test]
    fn oracle_centres_on_the_truth() {
        let t = tracker(&[], 1);
        let mut c = ctx(&t, 100);
        c.oracle = Some(&Truth);
        let mut out = Vec::new();
        OraclePolicy.plan(&c, &mut out);
        assert_eq!(out[0].window, G.window_at(206.0, 505.0));
    }
}
