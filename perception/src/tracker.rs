//! Multi-object tracking: Hungarian association on IoU (same class first), a constant-velocity
//! Kalman filter per track, birth and death rules, gap-filled histories and motion prediction.
//!
//! Pure: frames are numbers passed in; no clock, no I/O. With `min_iou = 0.3`, `max_age = 1`,
//! `min_hits = 3` and one class it behaves like SORT (Bewley et al. 2016); the daemon's
//! defaults are the paper's (`min_iou = 0.1`, same-class pairs first).

use std::collections::VecDeque;

use crate::detection::Detection;
use crate::geometry::BBox;
use crate::hungarian::Hungarian;
use crate::kalman::{BoxKalman, KalmanConfig};

/// Tracker settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Smallest IoU between a track's predicted box and a detection for them to match.
    pub min_iou: f32,
    /// Match same-class pairs first, then the rest regardless of class.
    pub same_class_first: bool,
    /// Frames a track survives without a matched detection.
    pub max_age: u32,
    /// Consecutive matches before a track is reported (tracks are also reported during the
    /// first `min_hits` frames of the sequence, as SORT does).
    pub min_hits: u32,
    /// Frames of gap-filled history kept per track (T_o).
    pub history: usize,
    /// Kalman filter noise.
    pub kalman: KalmanConfig,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            min_iou: 0.1,
            same_class_first: true,
            max_age: 30,
            min_hits: 3,
            history: 4,
            kalman: KalmanConfig::default(),
        }
    }
}

impl TrackerConfig {
    /// SORT's published settings: IoU 0.3, max age 1, min hits 3.
    pub fn sort() -> Self {
        Self { min_iou: 0.3, max_age: 1, min_hits: 3, ..Self::default() }
    }
}

/// One frame of a track's history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistoryEntry {
    /// Frame.
    pub frame: u64,
    /// The detection's box, or the Kalman prediction where the detector missed (gap filling).
    pub bbox: BBox,
    /// Whether `bbox` is a detection (`false`: gap-filled).
    pub detected: bool,
    /// Detection confidence (0 when gap-filled).
    pub score: f32,
}

/// A tracked object.
#[derive(Debug, Clone)]
pub struct Track {
    /// Id, unique within the tracker, never reused.
    pub id: u64,
    /// The class most of its matched detections had (ties: the latest), so that a detector
    /// that now and then calls a referee a player does not flip the track.
    pub class: u32,
    /// Score of the last matched detection.
    pub score: f32,
    kf: BoxKalman,
    /// Matched detections in all.
    pub hits: u32,
    /// Consecutive frames with a match.
    pub hit_streak: u32,
    /// Frames since the last match (0: matched in the latest frame).
    pub time_since_update: u32,
    /// Frame of the track's first detection.
    pub first_frame: u64,
    last_detection: BBox,
    history: VecDeque<HistoryEntry>,
    /// Matched detections per class: `(class, count)`, a handful of entries at most.
    class_votes: Vec<(u32, u32)>,
}

impl Track {
    /// Counts a matched detection of `class` and updates [`Track::class`] to the majority.
    fn vote(&mut self, class: u32) {
        match self.class_votes.iter_mut().find(|(c, _)| *c == class) {
            Some(v) => v.1 += 1,
            None => self.class_votes.push((class, 1)),
        }
        let latest = self.class_votes.iter().find(|(c, _)| *c == class).map_or(0, |v| v.1);
        let best = self.class_votes.iter().map(|v| v.1).max().unwrap_or(0);
        if latest >= best {
            self.class = class;
        } else if let Some(&(c, _)) = self.class_votes.iter().find(|v| v.1 == best) {
            self.class = c;
        }
    }
}

impl Track {
    /// The filtered box now.
    pub fn bbox(&self) -> BBox {
        self.kf.bbox()
    }

    /// The box of the last matched detection.
    pub fn last_detection(&self) -> BBox {
        self.last_detection
    }

    /// The predicted box `steps` frames after the latest update.
    pub fn predicted(&self, steps: u32) -> BBox {
        self.kf.predicted(steps)
    }

    /// Centre velocity in pixels per frame.
    pub fn velocity(&self) -> (f32, f32) {
        self.kf.velocity()
    }

    /// The last `history` frames, oldest first, gap-filled.
    pub fn history(&self) -> impl Iterator<Item = &HistoryEntry> {
        self.history.iter()
    }
}

/// The tracker.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    tracks: Vec<Track>,
    next_id: u64,
    frames_seen: u64,
    last_frame: Option<u64>,
    hungarian: Hungarian,
    cost: Vec<f64>,
    assignment: Vec<Option<usize>>,
    det_matched: Vec<bool>,
    trk_matched: Vec<bool>,
    rows: Vec<usize>,
    cols: Vec<usize>,
    /// Buffers for new tracks: 64 made up front, and those of dead tracks given back, so
    /// that births allocate nothing while fewer than 64 tracks live.
    spare: Vec<TrackBuffers>,
}

/// A track's heap buffers: its history and its class votes.
type TrackBuffers = (VecDeque<HistoryEntry>, Vec<(u32, u32)>);

/// Cost of an infeasible pair (IoU below the threshold or another class in the first stage).
const INFEASIBLE: f64 = 1e6;

impl Tracker {
    /// An empty tracker.
    pub fn new(cfg: TrackerConfig) -> Self {
        Self {
            cfg,
            tracks: Vec::with_capacity(64),
            next_id: 1,
            frames_seen: 0,
            last_frame: None,
            hungarian: Hungarian::with_capacity(64),
            cost: Vec::with_capacity(64 * 64),
            assignment: Vec::with_capacity(64),
            det_matched: Vec::with_capacity(64),
            trk_matched: Vec::with_capacity(64),
            rows: Vec::with_capacity(64),
            cols: Vec::with_capacity(64),
            spare: (0..64)
                .map(|_| (VecDeque::with_capacity(cfg.history.max(1)), Vec::with_capacity(4)))
                .collect(),
        }
    }

    /// Settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// Every live track (confirmed or not).
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// Tracks to report after the latest update: matched in that frame and either confirmed
    /// (`hit_streak >= min_hits`) or within the first `min_hits` frames (SORT's rule).
    pub fn reported(&self) -> impl Iterator<Item = &Track> {
        let early = self.frames_seen <= u64::from(self.cfg.min_hits);
        self.tracks.iter().filter(move |t| {
            t.time_since_update == 0 && (t.hit_streak >= self.cfg.min_hits || early)
        })
    }

    /// Tracks that have been confirmed at some point and are alive (for planning: includes
    /// coasting tracks whose detections were missed recently).
    pub fn confirmed(&self) -> impl Iterator<Item = &Track> {
        self.tracks.iter().filter(move |t| t.hits >= self.cfg.min_hits)
    }

    /// Processes the detections of `frame` (frames must increase; skipped frames are predicted
    /// through). Allocates nothing once its buffers have grown to the scene's size.
    pub fn update(&mut self, frame: u64, detections: &[Detection]) {
        let steps = match self.last_frame {
            Some(last) if frame > last => frame - last,
            Some(_) => 0,
            None => 1,
        };
        self.last_frame = Some(frame);
        self.frames_seen += 1;

        for t in &mut self.tracks {
            for s in 0..steps {
                t.kf.predict();
                if t.time_since_update > 0 {
                    t.hit_streak = 0;
                }
                t.time_since_update += 1;
                if s + 1 < steps {
                    push_history(
                        &mut t.history,
                        self.cfg.history,
                        HistoryEntry {
                            frame: frame - steps + s + 1,
                            bbox: t.kf.bbox(),
                            detected: false,
                            score: 0.0,
                        },
                    );
                }
            }
        }

        self.det_matched.clear();
        self.det_matched.resize(detections.len(), false);
        self.trk_matched.clear();
        self.trk_matched.resize(self.tracks.len(), false);
        if self.cfg.same_class_first {
            self.associate(detections, true);
        }
        self.associate(detections, false);

        for (ti, t) in self.tracks.iter_mut().enumerate() {
            if !self.trk_matched[ti] {
                push_history(
                    &mut t.history,
                    self.cfg.history,
                    HistoryEntry { frame, bbox: t.kf.bbox(), detected: false, score: 0.0 },
                );
            }
        }
        for (di, d) in detections.iter().enumerate() {
            if self.det_matched[di] {
                continue;
            }
            let (mut history, mut class_votes) = self.spare.pop().unwrap_or_else(|| {
                (VecDeque::with_capacity(self.cfg.history.max(1)), Vec::with_capacity(4))
            });
            history.clear();
            class_votes.clear();
            class_votes.push((d.class, 1));
            push_history(
                &mut history,
                self.cfg.history,
                HistoryEntry { frame, bbox: d.bbox, detected: true, score: d.score },
            );
            self.tracks.push(Track {
                id: self.next_id,
                class: d.class,
                score: d.score,
                kf: BoxKalman::new(&d.bbox, &self.cfg.kalman),
                hits: 1,
                hit_streak: 1,
                time_since_update: 0,
                first_frame: frame,
                last_detection: d.bbox,
                history,
                class_votes,
            });
            self.next_id += 1;
        }
        let max_age = self.cfg.max_age;
        let mut i = 0;
        while i < self.tracks.len() {
            if self.tracks[i].time_since_update > max_age {
                let dead = self.tracks.remove(i);
                if self.spare.len() < self.spare.capacity() {
                    self.spare.push((dead.history, dead.class_votes));
                }
            } else {
                i += 1;
            }
        }
    }

    /// One Hungarian round between unmatched tracks and unmatched detections.
    fn associate(&mut self, detections: &[Detection], same_class_only: bool) {
        self.rows.clear();
        self.rows.extend((0..self.tracks.len()).filter(|&i| !self.trk_matched[i]));
        self.cols.clear();
        self.cols.extend((0..detections.len()).filter(|&j| !self.det_matched[j]));
        if self.rows.is_empty() || self.cols.is_empty() {
            return;
        }
        self.cost.clear();
        for &ti in &self.rows {
            let tb = self.tracks[ti].kf.bbox();
            let class = self.tracks[ti].class;
            for &dj in &self.cols {
                let d = &detections[dj];
                let iou = tb.iou(&d.bbox);
                let feasible = iou >= self.cfg.min_iou && (!same_class_only || d.class == class);
                self.cost.push(if feasible { 1.0 - f64::from(iou) } else { INFEASIBLE });
            }
        }
        let (nr, nc) = (self.rows.len(), self.cols.len());
        self.hungarian.solve(&self.cost, nr, nc, &mut self.assignment);
        for (r, c) in self.assignment.iter().enumerate() {
            let Some(c) = *c else { continue };
            if self.cost[r * nc + c] >= INFEASIBLE {
                continue;
            }
            let (ti, dj) = (self.rows[r], self.cols[c]);
            let d = &detections[dj];
            let t = &mut self.tracks[ti];
            t.kf.update(&d.bbox);
            t.time_since_update = 0;
            t.hits += 1;
            t.hit_streak += 1;
            t.vote(d.class);
            t.score = d.score;
            t.last_detection = d.bbox;
            let frame = self.last_frame.unwrap_or(0);
            push_history(
                &mut t.history,
                self.cfg.history,
                HistoryEntry { frame, bbox: d.bbox, detected: true, score: d.score },
            );
            self.trk_matched[ti] = true;
            self.det_matched[dj] = true;
        }
    }
}

fn push_history(h: &mut VecDeque<HistoryEntry>, len: usize, e: HistoryEntry) {
    if len == 0 {
        return;
    }
    if h.len() == len {
        h.pop_front();
    }
    h.push_back(e);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(x: f32, y: f32, class: u32) -> Detection {
        Detection::new(BBox::from_xywh(x, y, 20.0, 40.0), class, 0.9)
    }

    #[test]
    fn keeps_identities_through_motion_and_a_missed_frame() {
        let mut t = Tracker::new(TrackerConfig { max_age: 3, ..TrackerConfig::default() });
        for f in 0..10u64 {
            let x = 5.0 * f as f32;
            let mut dets = vec![det(x, 0.0, 1), det(300.0 - x, 100.0, 1)];
            if f == 6 {
                dets.pop(); // the detector misses the second object once
            }
            t.update(f, &dets);
        }
        let ids: Vec<u64> = t.tracks().iter().map(|t| t.id).collect();
        assert_eq!(ids, vec![1, 2], "no identity switch, no duplicate");
        let second = &t.tracks()[1];
        let filled: Vec<(u64, bool)> = second.history().map(|h| (h.frame, h.detected)).collect();
        assert_eq!(filled, vec![(6, false), (7, true), (8, true), (9, true)]);
    }

    #[test]
    fn gap_filled_history_marks_missed_frames() {
        let mut t =
            Tracker::new(TrackerConfig { max_age: 5, history: 4, ..TrackerConfig::default() });
        for f in 0..8u64 {
            let dets =
                if f == 5 || f == 6 { vec![] } else { vec![det(10.0 + 2.0 * f as f32, 0.0, 0)] };
            t.update(f, &dets);
        }
        let h: Vec<(u64, bool)> = t.tracks()[0].history().map(|e| (e.frame, e.detected)).collect();
        assert_eq!(h, vec![(4, true), (5, false), (6, false), (7, true)]);
        // The filled boxes follow the motion.
        let filled = t.tracks()[0].history().nth(1).unwrap().bbox;
        assert!((filled.x1 - 20.0).abs() < 1.5, "{filled:?}");
    }

    #[test]
    fn a_track_keeps_its_majority_class_through_an_odd_detection() {
        let mut t = Tracker::new(TrackerConfig::default());
        for f in 0..5 {
            t.update(f, &[det(100.0 + f as f32, 100.0, 1)]);
        }
        // One detection of another class (no same-class candidate, so the second stage
        // matches it): the track stays class 1.
        t.update(5, &[det(105.0, 100.0, 2)]);
        assert_eq!(t.tracks().len(), 1);
        assert_eq!(t.tracks()[0].class, 1);
        // Once class 2 is the majority, the track follows it.
        for f in 6..12 {
            t.update(f, &[det(100.0 + f as f32, 100.0, 2)]);
        }
        assert_eq!(t.tracks()[0].class, 2);
    }

    #[test]
    fn same_class_pairs_win_over_a_better_overlap_of_another_class() {
        let mut t = Tracker::new(TrackerConfig::default());
        t.update(0, &[det(0.0, 0.0, 1), det(12.0, 0.0, 2)]);
        // Next frame: the class-2 object's detection overlaps track 1 better, but class comes first.
        t.update(1, &[det(11.0, 0.0, 2), det(2.0, 0.0, 1)]);
        let by_id: Vec<(u64, u32)> = t.tracks().iter().map(|t| (t.id, t.class)).collect();
        assert_eq!(by_id, vec![(1, 1), (2, 2)]);
        assert_eq!(t.tracks().len(), 2);
    }

    #[test]
    fn births_deaths_and_reporting_follow_sort() {
        let mut t = Tracker::new(TrackerConfig::sort());
        t.update(1, &[det(0.0, 0.0, 0)]);
        assert_eq!(t.reported().count(), 1, "reported during the first min_hits frames");
        for f in 2..6 {
            t.update(f, &[det(f as f32, 0.0, 0)]);
        }
        assert_eq!(t.reported().count(), 1);
        t.update(6, &[]);
        assert_eq!(t.reported().count(), 0, "not reported while unmatched");
        assert_eq!(t.tracks().len(), 1, "survives max_age = 1 frame");
        t.update(7, &[]);
        assert!(t.tracks().is_empty(), "dies after max_age");
        t.update(8, &[det(100.0, 0.0, 0)]);
        assert_eq!(t.tracks()[0].id, 2, "ids are never reused");
        assert_eq!(t.reported().count(), 0, "a new track after the start needs min_hits");
    }

    #[test]
    fn predictions_extrapolate_the_motion() {
        let mut t = Tracker::new(TrackerConfig::default());
        for f in 0..20u64 {
            t.update(f, &[det(4.0 * f as f32, 0.0, 0)]);
        }
        let p = t.tracks()[0].predicted(16);
        assert!((p.x1 - 4.0 * 35.0).abs() < 3.0, "{p:?}");
    }
}
