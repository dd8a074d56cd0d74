//! The planning loop, once: tracker update → feed the policy → a plan every `T_a` frames for
//! the next `T_p` → returned by target sequence. The daemon's policy thread, the evaluation's
//! simulation and the learned policy's training data all drive this one component; what they
//! differ in (where frames come from, how plans reach a sensor) stays with them.
//!
//! Pure: frames are numbers, pixels and features are passed in, and crops of the ROI are read
//! through a function the caller gives ([`CropFn`]), so the same code serves a shared-memory
//! sample and a rendered scene.
//!
//! Per frame the caller:
//! 1. [`Planner::observe`]s the frame's detections (with their RoIAlign features when the
//!    policy reads them, and, on the first frame, the features at the policy's condition box);
//! 2. [`Planner::observe_roi`]s the newest ROI window it has (the policy crops the tracks
//!    predicted wholly inside it);
//! 3. asks [`Planner::plan`], which plans when `T_a` frames have passed since the last plan.

use crate::detection::Detection;
use crate::geometry::BBox;
use crate::learned::{LearnedError, objects_in_window};
use crate::policy::{Oracle, PlanContext, PlanGeometry, PlannedWindow, Policy, Window};
use crate::tracker::{Track, Tracker, TrackerConfig};

/// How often and how far ahead the planner plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cadence {
    /// Frames each plan covers, `T_p`.
    pub horizon: u32,
    /// Frames between plans, `T_a` (at least 1).
    pub replan_interval: u32,
}

/// One frame's detections, as the policy sees them.
#[derive(Debug, Clone, Copy)]
pub struct FrameInput<'a> {
    /// Frame sequence.
    pub sequence: u64,
    /// Detections in the detector's image pixels.
    pub detections: &'a [Detection],
    /// RoIAlign features of each detection, `global_dim` each in detection order (empty when
    /// the policy reads none).
    pub features: &'a [f32],
    /// RoIAlign features at the policy's [`Policy::condition_box`] in this frame (only the
    /// first frame's are used).
    pub condition: Option<&'a [f32]>,
}

/// An ROI frame the policy may read crops from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoiInput {
    /// Frame sequence (at or after the newest observed detections).
    pub sequence: u64,
    /// The window it shows, sensor pixels.
    pub window: Window,
    /// ROI image pixels per sensor pixel, horizontally and vertically (1 at full resolution).
    pub scale: (f32, f32),
}

/// Fills a policy's crop input: `(box in the ROI image's pixels, side of the square input,
/// the input)`.
pub type CropFn<'a> = dyn FnMut(&BBox, usize, &mut [f32]) + 'a;

/// The planning loop over a policy `P` (any [`Policy`], boxed or borrowed).
#[derive(Debug)]
pub struct Planner<P> {
    policy: P,
    tracker: Tracker,
    geometry: PlanGeometry,
    cadence: Cadence,
    started: bool,
    last: Option<u64>,
    next_plan_at: Option<u64>,
    plan: Vec<PlannedWindow>,
    inside: Vec<(u64, BBox)>,
}

impl<P: Policy> Planner<P> {
    /// A planner for a new stream: no tracks, the first observed frame plans.
    pub fn new(
        policy: P,
        tracker: TrackerConfig,
        geometry: PlanGeometry,
        cadence: Cadence,
    ) -> Self {
        Self {
            policy,
            tracker: Tracker::new(tracker),
            geometry,
            cadence: Cadence { replan_interval: cadence.replan_interval.max(1), ..cadence },
            started: false,
            last: None,
            next_plan_at: None,
            plan: Vec::with_capacity(cadence.horizon as usize),
            inside: Vec::with_capacity(32),
        }
    }

    /// The policy.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// The policy, the loop done.
    pub fn into_policy(self) -> P {
        self.policy
    }

    /// The policy, to change it between frames.
    pub fn policy_mut(&mut self) -> &mut P {
        &mut self.policy
    }

    /// The tracker.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// The live tracks.
    pub fn tracks(&self) -> &[Track] {
        self.tracker.tracks()
    }

    /// The policy and the tracks at once.
    pub fn parts_mut(&mut self) -> (&mut P, &[Track]) {
        (&mut self.policy, self.tracker.tracks())
    }

    /// The geometry.
    pub fn geometry(&self) -> &PlanGeometry {
        &self.geometry
    }

    /// The cadence.
    pub fn cadence(&self) -> Cadence {
        self.cadence
    }

    /// The newest frame observed.
    pub fn last_sequence(&self) -> Option<u64> {
        self.last
    }

    /// Updates the tracker with one frame's detections (frames in between are predicted
    /// through) and feeds the frame to the policy. The first frame starts the policy
    /// ([`Policy::start`], with `frame.condition`).
    pub fn observe(&mut self, frame: &FrameInput<'_>) {
        if !self.started {
            self.started = true;
            self.policy.start(frame.condition, &self.geometry);
        }
        self.tracker.update(frame.sequence, frame.detections);
        self.policy.observe(frame.sequence, self.tracker.tracks(), frame);
        self.last = Some(self.last.map_or(frame.sequence, |l| l.max(frame.sequence)));
    }

    /// Gives the policy the tracks (predicted from the newest observed frame to the ROI
    /// frame's sequence) that lie wholly inside `roi`'s window, each read through `crop`.
    /// Returns how many were read; nothing when the policy reads no crops, before any frame,
    /// or for an ROI frame older than the newest observed one.
    ///
    /// # Errors
    /// The policy's, when its encoder fails (the other crops are still read).
    pub fn observe_roi(
        &mut self,
        roi: &RoiInput,
        crop: &mut CropFn<'_>,
    ) -> Result<usize, LearnedError> {
        let Some(last) = self.last else { return Ok(0) };
        if !self.policy.wants_roi() || roi.sequence < last || roi.window.width == 0 {
            return Ok(0);
        }
        let ahead = u32::try_from(roi.sequence - last).unwrap_or(u32::MAX);
        let (sx, sy) = roi.scale;
        self.inside.clear();
        self.inside.extend(
            objects_in_window(
                self.tracker.tracks(),
                &roi.window,
                self.geometry.track_to_sensor,
                ahead,
            )
            .map(|(t, b)| (t.id, b.scaled(sx, sy))),
        );
        let mut first_error = None;
        for (id, rect) in &self.inside {
            if let Err(e) = self.policy.observe_roi(roi.sequence, *id, rect, crop) {
                first_error.get_or_insert(e);
            }
        }
        match first_error {
            Some(e) => Err(e),
            None => Ok(self.inside.len()),
        }
    }

    /// The windows of the last plan (empty before the first).
    pub fn last_plan(&self) -> &[PlannedWindow] {
        &self.plan
    }

    /// Whether the newest observed frame is due a plan.
    pub fn plan_due(&self) -> bool {
        self.last.is_some_and(|s| self.next_plan_at.is_none_or(|n| s >= n))
    }

    /// When the newest observed frame is due a plan (the first frame, then `T_a` frames after
    /// the last plan's), plans the `T_p` frames after it; `None` otherwise, or when the policy
    /// planned nothing. `oracle`: the ground truth, for the oracle policy.
    pub fn plan(&mut self, oracle: Option<&dyn Oracle>) -> Option<&[PlannedWindow]> {
        if !self.plan_due() {
            return None;
        }
        let seq = self.last?;
        self.next_plan_at = Some(seq + u64::from(self.cadence.replan_interval));
        let ctx = PlanContext {
            source_sequence: seq,
            horizon: self.cadence.horizon,
            geometry: self.geometry,
            tracks: self.tracker.tracks(),
            oracle,
        };
        self.policy.plan(&ctx, &mut self.plan);
        (!self.plan.is_empty()).then_some(self.plan.as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::{Salience, SalientPolicy};

    fn geometry() -> PlanGeometry {
        PlanGeometry {
            sensor_width: 1920,
            sensor_height: 1080,
            roi_width: 480,
            roi_height: 270,
            track_to_sensor: 4.0,
        }
    }

    fn det(x: f32) -> Detection {
        Detection {
            bbox: BBox::new(x, 100.0, x + 20.0, 140.0),
            score: 0.9,
            class: 1,
            angle: 0.0,
            obb_size: (0.0, 0.0),
        }
    }

    #[test]
    fn plans_every_t_a_frames_for_the_next_t_p() {
        let cadence = Cadence { horizon: 16, replan_interval: 8 };
        let mut p = Planner::new(
            SalientPolicy::new(Salience::Largest),
            TrackerConfig::default(),
            geometry(),
            cadence,
        );
        let mut sources = Vec::new();
        for seq in 100..130u64 {
            let d = [det(100.0 + seq as f32)];
            p.observe(&FrameInput {
                sequence: seq,
                detections: &d,
                features: &[],
                condition: None,
            });
            if let Some(plan) = p.plan(None) {
                assert_eq!(plan.len(), 16);
                assert_eq!(plan[0].sequence, seq + 1);
                assert_eq!(plan[15].sequence, seq + 16);
                sources.push(seq);
            }
        }
        assert_eq!(sources, vec![100, 108, 116, 124]);
        // A skipped frame: the next plan comes at the first frame at or past its due one.
        for seq in [131u64, 135] {
            let d = [det(100.0 + seq as f32)];
            p.observe(&FrameInput {
                sequence: seq,
                detections: &d,
                features: &[],
                condition: None,
            });
            assert_eq!(p.plan(None).is_some(), seq == 135, "{seq}");
        }
    }

    #[test]
    fn a_policy_that_reads_no_crops_is_given_none() {
        let mut p = Planner::new(
            SalientPolicy::new(Salience::Largest),
            TrackerConfig::default(),
            geometry(),
            Cadence { horizon: 4, replan_interval: 2 },
        );
        let d = [det(100.0)];
        p.observe(&FrameInput { sequence: 0, detections: &d, features: &[], condition: None });
        let mut calls = 0;
        let roi = RoiInput { sequence: 0, window: geometry().centre(), scale: (1.0, 1.0) };
        let n = p.observe_roi(&roi, &mut |_, _, _| calls += 1).expect("no encoder");
        assert_eq!((n, calls), (0, 0));
    }
}
