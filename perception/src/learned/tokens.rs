//! Object tokens for the learned policy: per-track memories of visual features over the last
//! `T_o` frames, and the fixed-shape arrays the Set Transformer takes (`docs/policy.md`).

use std::collections::{HashMap, VecDeque};

use crate::detection::Detection;
use crate::geometry::BBox;
use crate::tracker::Track;

/// Values per frame of a detection box: centre x, centre y, width, height (fractions of the
/// detector's image), 1 when detected in that frame (0: gap-filled or absent), and 1 when the
/// track is the one the conditioning token names (the tracker's identity of the target, as
/// [`TokenBuilder::follow_condition`] last found it; 0 without a condition).
pub const DET_DIM: usize = 6;
/// Values per frame of a motion-predicted box: centre x, centre y, width, height.
pub const MOTION_DIM: usize = 4;
/// Tracks not matched for more than this many frames get no token.
pub const MAX_TOKEN_GAP: u32 = 2;

/// The shapes the policy model was exported with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TokenShape {
    /// Object slots (25).
    pub max_objects: usize,
    /// Frames of history, T_o.
    pub history: usize,
    /// Frames planned, T_p.
    pub horizon: usize,
    /// ROI encoder features per frame (MobileNetV3-Small: 576), without the presence flag.
    pub roi_dim: usize,
    /// RoIAlign features per frame (64 channels × 2 × 2), without the presence flag.
    pub global_dim: usize,
}

impl TokenShape {
    /// `roi`: `N × T_o × (roi_dim + 1)`.
    pub fn roi_len(&self) -> usize {
        self.max_objects * self.history * (self.roi_dim + 1)
    }
    /// `global`: `N × T_o × (global_dim + 1)`.
    pub fn global_len(&self) -> usize {
        self.max_objects * self.history * (self.global_dim + 1)
    }
    /// `det`: `N × T_o × 5`.
    pub fn det_len(&self) -> usize {
        self.max_objects * self.history * DET_DIM
    }
    /// `motion`: `N × T_p × 4`.
    pub fn motion_len(&self) -> usize {
        self.max_objects * self.horizon * MOTION_DIM
    }
    /// `cond`: global features, box (4), flag (1).
    pub fn cond_len(&self) -> usize {
        self.global_dim + 5
    }
}

/// One planning step's model inputs (flat, row-major, batch of one) and the track in each slot.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TokenBatch {
    /// ROI encoder features per slot and frame, last value 1 where the object was in the ROI.
    pub roi: Vec<f32>,
    /// RoIAlign features per slot and frame, last value 1 where the object was detected.
    pub global: Vec<f32>,
    /// Detection (or gap-filled) boxes per slot and frame.
    pub det: Vec<f32>,
    /// Predicted boxes per slot for each of the next T_p frames.
    pub motion: Vec<f32>,
    /// 1 for a slot holding a track, 0 for padding.
    pub mask: Vec<f32>,
    /// The conditioning token's inputs (zeros and flag 0 when unconditioned).
    pub cond: Vec<f32>,
    /// Track id of each used slot, in slot order.
    pub ids: Vec<u64>,
}

#[derive(Debug, Clone, Default)]
struct FrameFeatures {
    frame: u64,
    roi: Option<Vec<f32>>,
    global: Option<Vec<f32>>,
}

/// Gives a forgotten frame's buffers back.
fn recycle(spare: &mut Vec<Vec<f32>>, f: FrameFeatures) {
    spare.extend(f.roi);
    spare.extend(f.global);
}

/// Remembers each track's visual features over the last `T_o` frames and builds tokens.
/// Pure: frames are numbers, features are passed in.
#[derive(Debug, Clone)]
pub struct TokenBuilder {
    shape: TokenShape,
    memory: HashMap<u64, VecDeque<FrameFeatures>>,
    /// Feature buffers and queues for new frames and tracks: made up front, and those of
    /// forgotten frames and tracks given back, so feeding the builder allocates nothing.
    spare_features: Vec<Vec<f32>>,
    spare_queues: Vec<VecDeque<FrameFeatures>>,
    cond: Vec<f32>,
    anchor: Option<Anchor>,
}

/// The conditioned target as the tracker keeps it: the track it was last found as, that
/// track's box and class (none before the first [`TokenBuilder::follow_condition`]).
#[derive(Debug, Clone, Copy)]
struct Anchor {
    track: Option<(u64, u32)>,
    reference: BBox,
}

fn normalised(b: &BBox, w: f32, h: f32) -> [f32; 4] {
    let (cx, cy) = b.centre();
    [cx / w, cy / h, b.width() / w, b.height() / h]
}

impl TokenBuilder {
    /// An empty builder for models of `shape`.
    pub fn new(shape: TokenShape) -> Self {
        // Room for 32 tracks' features over `T_o` frames and 64 tracks' queues up front, so
        // that a scene's busiest moment allocates nothing either.
        let dim = shape.roi_dim.max(shape.global_dim);
        Self {
            shape,
            memory: HashMap::with_capacity(64),
            spare_features: (0..2 * shape.history * 32).map(|_| Vec::with_capacity(dim)).collect(),
            spare_queues: (0..64).map(|_| VecDeque::with_capacity(shape.history + 1)).collect(),
            cond: vec![0.0; shape.cond_len()],
            anchor: None,
        }
    }

    /// Forgets every track and the condition (a new stream), keeping the buffers for reuse.
    pub fn forget(&mut self) {
        let (spare, queues) = (&mut self.spare_features, &mut self.spare_queues);
        for (_, mut q) in self.memory.drain() {
            for f in q.drain(..) {
                recycle(spare, f);
            }
            queues.push(q);
        }
        self.cond.fill(0.0);
        self.anchor = None;
    }

    /// The shapes.
    pub fn shape(&self) -> TokenShape {
        self.shape
    }

    /// Keeps `features` as track `id`'s ROI (`roi`) or RoIAlign features of `frame`, in a
    /// reused buffer.
    fn store(&mut self, id: u64, frame: u64, roi: bool, features: &[f32]) {
        let keep = self.shape.history as u64;
        let spare = &mut self.spare_features;
        let mut buf = spare.pop().unwrap_or_default();
        buf.clear();
        buf.extend_from_slice(features);
        let queues = &mut self.spare_queues;
        let q = self.memory.entry(id).or_insert_with(|| queues.pop().unwrap_or_default());
        // Observations may arrive out of order (the daemon sees an ROI frame before the
        // detections of an older frame): keep the queue sorted, one entry per frame, and only
        // the frames within `T_o` of the newest.
        let at = match q.binary_search_by_key(&frame, |f| f.frame) {
            Ok(i) => i,
            Err(i) => {
                q.insert(i, FrameFeatures { frame, ..FrameFeatures::default() });
                i
            }
        };
        let newest = q.back().map_or(frame, |f| f.frame);
        let stale = q.iter().take_while(|f| f.frame + keep <= newest).count().min(at);
        for f in q.drain(..stale) {
            recycle(spare, f);
        }
        let slot = &mut q[at - stale];
        let old = if roi { slot.roi.replace(buf) } else { slot.global.replace(buf) };
        spare.extend(old);
    }

    /// Records the RoIAlign features of the detections of `frame` for the tracks they were
    /// matched to (`tracks` just updated with `detections`; `global` holds `global_dim` values
    /// per detection, in detection order), and forgets tracks that are gone.
    pub fn observe_detections(
        &mut self,
        frame: u64,
        tracks: &[Track],
        detections: &[Detection],
        global: &[f32],
    ) {
        let g = self.shape.global_dim;
        let (spare, queues) = (&mut self.spare_features, &mut self.spare_queues);
        self.memory.retain(|id, q| {
            let live = tracks.iter().any(|t| t.id == *id);
            if !live {
                for f in q.drain(..) {
                    recycle(spare, f);
                }
                queues.push(std::mem::take(q));
            }
            live
        });
        for t in tracks.iter().filter(|t| t.time_since_update == 0) {
            let last = t.last_detection();
            let matched = detections.iter().position(|d| d.bbox == last).or_else(|| {
                detections
                    .iter()
                    .enumerate()
                    .map(|(i, d)| (i, d.bbox.iou(&last)))
                    .filter(|(_, iou)| *iou >= 0.5)
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(i, _)| i)
            });
            if let Some(i) = matched
                && global.len() >= (i + 1) * g
            {
                self.store(t.id, frame, false, &global[i * g..(i + 1) * g]);
            }
        }
    }

    /// Records the ROI encoder's features of track `id`'s crop in frame `frame`.
    pub fn observe_roi(&mut self, frame: u64, id: u64, features: &[f32]) {
        let r = self.shape.roi_dim;
        if features.len() >= r {
            self.store(id, frame, true, &features[..r]);
        }
    }

    /// Sets the conditioning token: the target's RoIAlign features at its initial location and
    /// its box (pixels of the detector's image of size `image`), or none.
    pub fn set_condition(&mut self, target: Option<(&[f32], BBox)>, image: (f32, f32)) {
        self.cond.fill(0.0);
        self.anchor = None;
        if let Some((features, b)) = target {
            let g = self.shape.global_dim;
            let n = features.len().min(g);
            self.cond[..n].copy_from_slice(&features[..n]);
            self.cond[g..g + 4].copy_from_slice(&normalised(&b, image.0, image.1));
            self.cond[g + 4] = 1.0;
            self.anchor = Some(Anchor { track: None, reference: b });
        }
    }

    /// Moves the conditioning token's box to where the tracker now has the target: the track
    /// it was found as before while that track is matched within [`MAX_TOKEN_GAP`] frames
    /// (the tracks that get tokens), else the one of those (of the same class) that overlaps
    /// its last box most, as the `follow` policy finds it (which keeps a coasting track longer). The features stay
    /// those of the initial location. Without a condition, or with no live track, nothing
    /// changes. Called before each [`build`](Self::build); returns the target's track id.
    pub fn follow_condition(&mut self, tracks: &[Track], image: (f32, f32)) -> Option<u64> {
        let anchor = self.anchor.as_mut()?;
        let live = || tracks.iter().filter(|t| t.time_since_update <= MAX_TOKEN_GAP);
        let found = anchor.track.and_then(|(id, _)| live().find(|t| t.id == id)).or_else(|| {
            crate::policy::continuing_track(
                live(),
                &anchor.reference,
                anchor.track.map(|(_, class)| class),
                Track::bbox,
            )
        })?;
        let b = found.bbox();
        anchor.track = Some((found.id, found.class));
        anchor.reference = b;
        let g = self.shape.global_dim;
        self.cond[g..g + 4].copy_from_slice(&normalised(&b, image.0, image.1));
        Some(found.id)
    }

    /// The tracks that get a slot at planning time, in slot order: matched within the last
    /// [`MAX_TOKEN_GAP`] frames, longest-tracked first (then by id), at most `max_objects`.
    pub fn slots<'a>(&self, tracks: &'a [Track]) -> Vec<&'a Track> {
        let mut live: Vec<&Track> =
            tracks.iter().filter(|t| t.time_since_update <= MAX_TOKEN_GAP).collect();
        live.sort_by(|a, b| b.hits.cmp(&a.hits).then(a.id.cmp(&b.id)));
        live.truncate(self.shape.max_objects);
        live
    }

    /// Fills `out` with the tokens of `tracks` at `frame` (the newest tracker update); boxes
    /// are normalised by `image` (the detector's image size in pixels).
    pub fn build(&self, frame: u64, tracks: &[Track], image: (f32, f32), out: &mut TokenBatch) {
        let s = self.shape;
        let (r1, g1) = (s.roi_dim + 1, s.global_dim + 1);
        out.roi.clear();
        out.roi.resize(s.roi_len(), 0.0);
        out.global.clear();
        out.global.resize(s.global_len(), 0.0);
        out.det.clear();
        out.det.resize(s.det_len(), 0.0);
        out.motion.clear();
        out.motion.resize(s.motion_len(), 0.0);
        out.mask.clear();
        out.mask.resize(s.max_objects, 0.0);
        out.cond.clone_from(&self.cond);
        out.ids.clear();
        let named = self.anchor.and_then(|a| a.track).map(|(id, _)| id);
        // A frame's place in the history: `frame` itself is always the newest (T_o - 1), also
        // at the start of a stream, while fewer than T_o frames exist.
        let place = |f: u64| -> Option<usize> {
            let age = usize::try_from(frame.checked_sub(f)?).ok()?;
            (age < s.history).then(|| s.history - 1 - age)
        };
        for (slot, t) in self.slots(tracks).into_iter().enumerate() {
            out.ids.push(t.id);
            out.mask[slot] = 1.0;
            for h in t.history() {
                let Some(ti) = place(h.frame) else { continue };
                let o = (slot * s.history + ti) * DET_DIM;
                out.det[o..o + 4].copy_from_slice(&normalised(&h.bbox, image.0, image.1));
                out.det[o + 4] = if h.detected { 1.0 } else { 0.0 };
                out.det[o + 5] = if Some(t.id) == named { 1.0 } else { 0.0 };
            }
            if let Some(q) = self.memory.get(&t.id) {
                for f in q.iter() {
                    let Some(ti) = place(f.frame) else { continue };
                    if let Some(v) = &f.roi {
                        let o = (slot * s.history + ti) * r1;
                        out.roi[o..o + s.roi_dim].copy_from_slice(v);
                        out.roi[o + s.roi_dim] = 1.0;
                    }
                    if let Some(v) = &f.global {
                        let o = (slot * s.history + ti) * g1;
                        out.global[o..o + s.global_dim].copy_from_slice(v);
                        out.global[o + s.global_dim] = 1.0;
                    }
                }
            }
            for k in 0..s.horizon {
                let b = t.predicted(k as u32 + 1);
                let o = (slot * s.horizon + k) * MOTION_DIM;
                out.motion[o..o + 4].copy_from_slice(&normalised(&b, image.0, image.1));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracker::{Tracker, TrackerConfig};

    const SHAPE: TokenShape =
        TokenShape { max_objects: 3, history: 4, horizon: 2, roi_dim: 2, global_dim: 3 };

    #[test]
    fn a_stream_gives_the_same_tokens_whatever_its_first_sequence() {
        // The daemon's sequences start at a sensor's count, the evaluation's at 0: early in a
        // stream, with fewer than T_o frames seen, the newest frame is still the last place.
        let run = |offset: u64| {
            let mut tracker =
                Tracker::new(TrackerConfig { min_hits: 1, ..TrackerConfig::default() });
            let mut b = TokenBuilder::new(SHAPE);
            let mut batches = Vec::new();
            for f in 0..6u64 {
                let dets = vec![Detection::new(
                    BBox::from_xywh(10.0 + f as f32, 10.0, 10.0, 10.0),
                    1,
                    0.9,
                )];
                tracker.update(offset + f, &dets);
                b.observe_detections(offset + f, tracker.tracks(), &dets, &[f as f32, 1.0, 2.0]);
                b.observe_roi(offset + f, tracker.tracks()[0].id, &[7.0 + f as f32, 8.0]);
                let mut out = TokenBatch::default();
                b.build(offset + f, tracker.tracks(), (100.0, 100.0), &mut out);
                batches.push((out.roi, out.global, out.det, out.motion, out.mask));
            }
            batches
        };
        let (a, b) = (run(0), run(1_000_000));
        assert_eq!(a, b);
        // Frame 0: its features are in the newest place of slot 0, the older places are empty.
        let (_, global, det, _, _) = &a[0];
        let g1 = SHAPE.global_dim + 1;
        assert_eq!(&global[3 * g1..4 * g1], &[0.0, 1.0, 2.0, 1.0]);
        assert!(global[..3 * g1].iter().all(|v| *v == 0.0));
        assert!(det[..3 * DET_DIM].iter().all(|v| *v == 0.0));
        assert_eq!(det[3 * DET_DIM + 4], 1.0, "detected in the newest frame");
    }

    #[test]
    fn tokens_carry_features_boxes_and_masks() {
        let mut tracker = Tracker::new(TrackerConfig { min_hits: 1, ..TrackerConfig::default() });
        let mut b = TokenBuilder::new(SHAPE);
        for f in 0..6u64 {
            let dets = vec![
                Detection::new(BBox::from_xywh(10.0 + f as f32, 10.0, 10.0, 10.0), 1, 0.9),
                Detection::new(BBox::from_xywh(50.0, 50.0, 20.0, 10.0), 3, 0.8),
            ];
            tracker.update(f, &dets);
            let feats = [f as f32, 1.0, 2.0, 100.0 + f as f32, 1.0, 2.0];
            b.observe_detections(f, tracker.tracks(), &dets, &feats);
            if f == 4 {
                b.observe_roi(f, 2, &[7.0, 8.0]);
            }
        }
        let mut out = TokenBatch::default();
        b.build(5, tracker.tracks(), (100.0, 100.0), &mut out);
        assert_eq!(out.ids, vec![1, 2]);
        assert_eq!(out.mask, vec![1.0, 1.0, 0.0]);
        // Slot 0, frames 2..=5: global feature 0 is the frame number, flag 1.
        let g: Vec<f32> = (0..4).map(|t| out.global[t * 4]).collect();
        assert_eq!(g, vec![2.0, 3.0, 4.0, 5.0]);
        assert!((0..4).all(|t| out.global[t * 4 + 3] == 1.0));
        // ROI features only for track 2 at frame 4 (t = 2).
        let o = (4 + 2) * 3;
        assert_eq!(&out.roi[o..o + 3], &[7.0, 8.0, 1.0]);
        assert_eq!(out.roi.iter().filter(|v| **v == 1.0).count(), 1);
        // Detection box of slot 1 at the newest frame, normalised, detected.
        let o = (4 + 3) * DET_DIM;
        assert_eq!(&out.det[o..o + 6], &[0.6, 0.55, 0.2, 0.1, 1.0, 0.0], "no condition names it");
        // Padding slot is all zeros; no condition.
        assert!(out.det[2 * 4 * DET_DIM..].iter().all(|v| *v == 0.0));
        assert!(out.cond.iter().all(|v| *v == 0.0));
        b.set_condition(
            Some((&[1.0, 2.0, 3.0], BBox::from_xywh(0.0, 0.0, 10.0, 20.0))),
            (100.0, 100.0),
        );
        b.build(5, tracker.tracks(), (100.0, 100.0), &mut out);
        assert_eq!(out.cond, vec![1.0, 2.0, 3.0, 0.05, 0.1, 0.1, 0.2, 1.0]);
    }

    #[test]
    fn the_condition_box_follows_the_target_track_and_its_features_stay() {
        let mut tracker = Tracker::new(TrackerConfig { min_hits: 1, ..TrackerConfig::default() });
        let mut b = TokenBuilder::new(SHAPE);
        let image = (100.0, 100.0);
        assert_eq!(b.follow_condition(tracker.tracks(), image), None, "no condition: no target");
        // Two players of one class; the target starts at x = 10 and walks right, past where
        // the other one started (x = 40), while the other walks left.
        let dets = |f: u64| {
            let f = f as f32;
            vec![
                Detection::new(BBox::from_xywh(10.0 + 4.0 * f, 20.0, 10.0, 20.0), 1, 0.9),
                Detection::new(BBox::from_xywh(40.0 - 4.0 * f, 60.0, 10.0, 20.0), 1, 0.9),
            ]
        };
        b.set_condition(Some((&[1.0, 2.0, 3.0], BBox::from_xywh(10.0, 20.0, 10.0, 20.0))), image);
        let mut target = None;
        for f in 0..12u64 {
            tracker.update(f, &dets(f));
            target = b.follow_condition(tracker.tracks(), image);
        }
        let t = tracker.tracks().iter().find(|t| Some(t.id) == target).unwrap();
        let (cx, _) = t.bbox().centre();
        assert!((cx - (15.0 + 44.0)).abs() < 1.0, "the target track, now at x {cx}");
        let mut out = TokenBatch::default();
        b.build(11, tracker.tracks(), image, &mut out);
        assert_eq!(&out.cond[..3], &[1.0, 2.0, 3.0], "the initial features stay");
        assert!((out.cond[3] - cx / 100.0).abs() < 1e-6, "the box is the track's: {:?}", out.cond);
        assert_eq!(out.cond[7], 1.0);
        // The target's slot says so in every history frame; the other slot never does.
        let named = |out: &TokenBatch, slot: usize| -> Vec<f32> {
            (0..SHAPE.history).map(|t| out.det[(slot * SHAPE.history + t) * DET_DIM + 5]).collect()
        };
        let own = out.ids.iter().position(|id| Some(*id) == target).unwrap();
        assert_eq!(named(&out, own), vec![1.0; SHAPE.history]);
        assert_eq!(named(&out, 1 - own), vec![0.0; SHAPE.history]);
        // Unconditioned again: the box no longer moves, and no slot is named.
        b.set_condition(None, image);
        assert_eq!(b.follow_condition(tracker.tracks(), image), None);
        b.build(11, tracker.tracks(), image, &mut out);
        assert!((0..2).all(|slot| named(&out, slot) == vec![0.0; SHAPE.history]));
    }

    #[test]
    fn out_of_order_observations_keep_one_entry_per_frame_within_the_history() {
        let mut b = TokenBuilder::new(SHAPE);
        // An ROI frame (7) arrives before the detections of frames 5 and 6.
        b.observe_roi(7, 1, &[7.0, 7.0]);
        b.observe_roi(5, 1, &[5.0, 5.0]);
        b.observe_roi(6, 1, &[6.0, 6.0]);
        b.observe_roi(6, 1, &[6.5, 6.5]);
        let q = &b.memory[&1];
        let frames: Vec<u64> = q.iter().map(|f| f.frame).collect();
        assert_eq!(frames, vec![5, 6, 7]);
        assert_eq!(q[1].roi.as_deref(), Some(&[6.5, 6.5][..]));
        // Frame 9 pushes out everything older than 9 - T_o + 1 = 6.
        b.observe_roi(9, 1, &[9.0, 9.0]);
        let frames: Vec<u64> = b.memory[&1].iter().map(|f| f.frame).collect();
        assert_eq!(frames, vec![6, 7, 9]);
    }

    #[test]
    fn at_most_max_objects_longest_tracked_first() {
        let mut tracker = Tracker::new(TrackerConfig { min_hits: 1, ..TrackerConfig::default() });
        for f in 0..3u64 {
            let mut dets: Vec<Detection> = (0..3)
                .map(|i| Detection::new(BBox::from_xywh(i as f32 * 40.0, 0.0, 10.0, 10.0), 1, 0.9))
                .collect();
            if f == 2 {
                dets.push(Detection::new(BBox::from_xywh(200.0, 0.0, 10.0, 10.0), 1, 0.9));
            }
            tracker.update(f, &dets);
        }
        let b = TokenBuilder::new(SHAPE);
        let ids: Vec<u64> = b.slots(tracker.tracks()).iter().map(|t| t.id).collect();
        assert_eq!(ids, vec![1, 2, 3]);
    }
}
