//! The one ROI schedule by frame sequence, used by every place that turns plans into windows:
//! the mock USB device (`DeviceCore`, which the FunctionFS gadget runs too), the software
//! sensor (`SoftSensor`) and the evaluation's simulation (`fovea_eval`).
//!
//! - [`validate_plan`] checks a plan against the configured ROI and the sensor; its
//!   [`PlanError`] messages are the only wording of a bad plan (the host's
//!   `SensorError::Invalid` and the device's `Refused` carry them).
//! - [`RoiScheduler`] applies plans by target sequence: a newer plan replaces every pending
//!   entry from its first target on (receding horizon), an entry for a frame already produced
//!   is late (counted, never shifted onto a later frame), a window applies only to the frame it
//!   names, and between named frames the last applied window is held.
//!
//! The frame flags: [`flags::ROI_DEFAULT`] while no entry has been applied since the last
//! reset (the window is the default one), [`flags::ROI_HELD`] on a frame no entry named after
//! one has been applied, neither on a frame an entry named.

use std::collections::VecDeque;

use fovea_scene::PixelRect;

use crate::sensor::{RoiSchedule, RoiTarget, flags};

/// Entries kept by [`RoiScheduler::default`] (older ones beyond it are dropped first).
pub const DEFAULT_CAPACITY: usize = 1024;

/// Why a plan is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// Plan id 0 means "no plan" in frame headers.
    #[error("plan id 0 is reserved")]
    ReservedId,
    /// More targets than the sensor takes.
    #[error("plan has {len} targets; this sensor takes at most {max}")]
    TooLong {
        /// Targets in the plan.
        len: usize,
        /// Most the sensor takes.
        max: usize,
    },
    /// Target sequences repeat or go back.
    #[error("plan targets must be strictly increasing")]
    NotIncreasing,
    /// A rectangle of another size than the configured ROI.
    #[error(
        "plan rectangle {width}x{height} differs from the configured ROI {roi_width}x{roi_height}"
    )]
    WrongSize {
        /// Rectangle width.
        width: u32,
        /// Rectangle height.
        height: u32,
        /// Configured ROI width.
        roi_width: u32,
        /// Configured ROI height.
        roi_height: u32,
    },
    /// A rectangle not wholly on the sensor.
    #[error("plan rectangle {0:?} leaves the sensor")]
    OffSensor(PixelRect),
}

/// What a plan is checked against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanLimits {
    /// The configured ROI window size, sensor pixels.
    pub roi: (u32, u32),
    /// The sensor size, pixels.
    pub sensor: (u32, u32),
    /// Most targets per plan.
    pub max_targets: usize,
}

/// Checks a plan: id not 0, at most `limits.max_targets` targets, strictly increasing
/// sequences, every rectangle of the configured ROI size and inside the sensor.
///
/// # Errors
/// The first problem found.
pub fn validate_plan(
    plan_id: u64,
    targets: &[RoiTarget],
    limits: &PlanLimits,
) -> Result<(), PlanError> {
    if plan_id == 0 {
        return Err(PlanError::ReservedId);
    }
    if targets.len() > limits.max_targets {
        return Err(PlanError::TooLong { len: targets.len(), max: limits.max_targets });
    }
    let mut prev: Option<u64> = None;
    for t in targets {
        if prev.is_some_and(|p| t.sequence <= p) {
            return Err(PlanError::NotIncreasing);
        }
        prev = Some(t.sequence);
        if (t.rect.width, t.rect.height) != limits.roi {
            return Err(PlanError::WrongSize {
                width: t.rect.width,
                height: t.rect.height,
                roi_width: limits.roi.0,
                roi_height: limits.roi.1,
            });
        }
        if !t.rect.fits_in(limits.sensor.0, limits.sensor.1) {
            return Err(PlanError::OffSensor(t.rect));
        }
    }
    Ok(())
}

/// The window applied to one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Applied {
    /// ROI window in sensor pixels.
    pub rect: PixelRect,
    /// Plan that commanded it (0: none).
    pub plan_id: u64,
    /// That plan's source sequence (0 with no plan).
    pub source: u64,
    /// [`flags::ROI_HELD`] or [`flags::ROI_DEFAULT`] when no entry named the frame.
    pub flags: u32,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    sequence: u64,
    rect: PixelRect,
    plan_id: u64,
    source: u64,
}

/// Pending ROI windows by frame sequence. Allocates only when created: at most `capacity`
/// entries are kept.
#[derive(Debug, Clone)]
pub struct RoiScheduler {
    entries: VecDeque<Entry>,
    capacity: usize,
    current: Option<Entry>,
    default_rect: PixelRect,
    late: u64,
}

impl Default for RoiScheduler {
    fn default() -> Self {
        Self::with_capacity(DEFAULT_CAPACITY)
    }
}

impl RoiScheduler {
    /// A scheduler keeping at most `capacity` pending entries (at least 1); the ROI is an
    /// empty rectangle at the origin until [`reset`](Self::reset) names the default.
    pub fn with_capacity(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            entries: VecDeque::with_capacity(capacity),
            capacity,
            current: None,
            default_rect: PixelRect::new(0, 0, 0, 0),
            late: 0,
        }
    }

    /// Forgets every plan; the ROI is `default_rect` until an entry names a frame. The late
    /// count is kept.
    pub fn reset(&mut self, default_rect: PixelRect) {
        self.entries.clear();
        self.current = None;
        self.default_rect = default_rect;
    }

    /// Entries that arrived after their frame, cumulative.
    pub const fn late_entries(&self) -> u64 {
        self.late
    }

    /// The window a frame that no entry names would get now: the last applied, or the
    /// default.
    pub fn window(&self) -> PixelRect {
        self.current.map_or(self.default_rect, |e| e.rect)
    }

    /// Applies a validated plan ([`validate_plan`]); frames before `first_open` are already
    /// produced, so their entries are late.
    pub fn apply(&mut self, plan_id: u64, source: u64, targets: &[RoiTarget], first_open: u64) {
        let Some(first) = targets.first().map(|t| t.sequence) else { return };
        self.entries.retain(|e| e.sequence < first);
        for t in targets {
            if t.sequence < first_open {
                self.late += 1;
                continue;
            }
            if self.entries.len() == self.capacity {
                self.entries.pop_front();
            }
            self.entries.push_back(Entry { sequence: t.sequence, rect: t.rect, plan_id, source });
        }
    }

    /// [`apply`](Self::apply) of a host-side plan.
    pub fn apply_schedule(&mut self, plan: &RoiSchedule, first_open: u64) {
        self.apply(plan.plan_id, plan.source_sequence, &plan.targets, first_open);
    }

    /// The window for frame `sequence` (entries for earlier frames are late and dropped).
    pub fn take(&mut self, sequence: u64) -> Applied {
        while self.entries.front().is_some_and(|e| e.sequence < sequence) {
            self.entries.pop_front();
            self.late += 1;
        }
        let named = self.entries.front().is_some_and(|e| e.sequence == sequence);
        if named {
            self.current = self.entries.pop_front();
        }
        match self.current {
            Some(e) => Applied {
                rect: e.rect,
                plan_id: e.plan_id,
                source: e.source,
                flags: if named { 0 } else { flags::ROI_HELD },
            },
            None => Applied {
                rect: self.default_rect,
                plan_id: 0,
                source: 0,
                flags: flags::ROI_DEFAULT,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::RoiTarget;

    fn plan(id: u64, source: u64, seqs: &[u64], x: u32) -> RoiSchedule {
        RoiSchedule {
            plan_id: id,
            source_sequence: source,
            targets: seqs
                .iter()
                .map(|&s| RoiTarget { sequence: s, rect: PixelRect::new(x, 0, 10, 10) })
                .collect(),
        }
    }

    #[test]
    fn windows_apply_by_sequence_and_late_entries_are_counted() {
        let mut s = RoiScheduler::default();
        s.reset(PixelRect::new(5, 5, 10, 10));
        assert_eq!(s.take(0).flags, flags::ROI_DEFAULT);
        s.apply_schedule(&plan(1, 0, &[1, 2, 3], 20), 1);
        let a = s.take(1);
        assert_eq!((a.rect.x, a.plan_id, a.source, a.flags), (20, 1, 0, 0));
        // Frame 3 comes before 2 is read: 2 is late, 3 applies.
        assert_eq!(s.take(3).rect.x, 20);
        assert_eq!(s.late_entries(), 1);
        // Nothing for 4: held.
        assert_eq!(s.take(4).flags, flags::ROI_HELD);
        // A newer plan replaces from its first target on; targets already past are late.
        s.apply_schedule(&plan(2, 4, &[5, 6], 30), 6);
        assert_eq!(s.late_entries(), 2);
        let a = s.take(6);
        assert_eq!((a.rect.x, a.plan_id, a.source), (30, 2, 4));
    }

    #[test]
    fn the_default_window_stays_until_an_entry_applies() {
        let mut s = RoiScheduler::default();
        s.reset(PixelRect::new(5, 5, 10, 10));
        // A plan whose entries were all late, then one naming only later frames: the window
        // is still the default one.
        s.apply_schedule(&plan(1, 0, &[0], 30), 1);
        s.apply_schedule(&plan(2, 0, &[4, 5], 20), 1);
        assert_eq!(s.late_entries(), 1);
        for seq in 1..4 {
            let a = s.take(seq);
            assert_eq!((a.rect.x, a.plan_id, a.flags), (5, 0, flags::ROI_DEFAULT));
        }
        assert_eq!((s.take(4).rect.x, s.window().x), (20, 20));
        assert_eq!(s.take(6).flags, flags::ROI_HELD);
        // A reset brings the default back.
        s.reset(PixelRect::new(7, 7, 10, 10));
        assert_eq!((s.take(7).rect.x, s.take(8).flags), (7, flags::ROI_DEFAULT));
    }

    #[test]
    fn capacity_drops_the_oldest_entries() {
        let mut s = RoiScheduler::with_capacity(2);
        s.reset(PixelRect::new(0, 0, 10, 10));
        s.apply_schedule(&plan(1, 0, &[1, 2, 3], 20), 1);
        assert_eq!(s.take(1).flags, flags::ROI_DEFAULT, "entry 1 was dropped for 3");
        assert_eq!(s.take(2).plan_id, 1);
    }

    #[test]
    fn bad_plans_are_named() {
        let limits = PlanLimits { roi: (10, 10), sensor: (100, 50), max_targets: 3 };
        let t = |sequence, x| RoiTarget { sequence, rect: PixelRect::new(x, 0, 10, 10) };
        assert_eq!(validate_plan(1, &[t(1, 0), t(2, 90)], &limits), Ok(()));
        assert_eq!(validate_plan(1, &[], &limits), Ok(()));
        let cases = [
            (validate_plan(0, &[t(1, 0)], &limits), "plan id 0 is reserved"),
            (
                validate_plan(1, &[t(1, 0), t(2, 0), t(3, 0), t(4, 0)], &limits),
                "plan has 4 targets; this sensor takes at most 3",
            ),
            (
                validate_plan(1, &[t(2, 0), t(2, 0)], &limits),
                "plan targets must be strictly increasing",
            ),
            (validate_plan(1, &[t(1, 91)], &limits), "leaves the sensor"),
            (
                validate_plan(
                    1,
                    &[RoiTarget { sequence: 1, rect: PixelRect::new(0, 0, 10, 12) }],
                    &limits,
                ),
                "plan rectangle 10x12 differs from the configured ROI 10x10",
            ),
        ];
        for (got, want) in cases {
            let e = got.expect_err(want).to_string();
            assert!(e.contains(want), "{e}");
        }
    }

    /// The scheduler against a plain model of its rules, over generated runs of plans and
    /// frames: a newer plan replaces every entry from its first target on, an entry arriving
    /// for a frame already produced is late, a window applies only to the frame it names, and
    /// between named frames the last window is held.
    mod properties {
        use std::collections::BTreeMap;

        use proptest::prelude::*;

        use super::*;

        #[derive(Debug, Clone)]
        enum Step {
            /// A plan whose targets start `ahead - back` frames from the next frame (in the
            /// past: late entries) and step on by `gaps`.
            Plan { back: u64, ahead: u64, gaps: Vec<u64>, x: u32 },
            /// The next frame, `skip` frames on (dropped frames).
            Frame { skip: u64 },
        }

        fn step() -> impl Strategy<Value = Step> {
            prop_oneof![
                (0u64..4, 0u64..4, proptest::collection::vec(1u64..4, 0..20), 0u32..1000)
                    .prop_map(|(back, ahead, gaps, x)| Step::Plan { back, ahead, gaps, x }),
                (0u64..3).prop_map(|skip| Step::Frame { skip }),
            ]
        }

        proptest! {
            #[test]
            fn the_scheduler_follows_its_rules(steps in proptest::collection::vec(step(), 1..80)) {
                let default = PixelRect::new(1, 1, 10, 10);
                let mut s = RoiScheduler::default();
                s.reset(default);
                // The model: pending windows by sequence, the held one, the late count.
                let mut pending: BTreeMap<u64, (u32, u64, u64)> = BTreeMap::new();
                let mut held: Option<(u32, u64, u64)> = None;
                let mut late = 0u64;
                let mut next = 0u64; // the next frame to be produced
                let mut plan_id = 0u64;
                for step in steps {
                    match step {
                        Step::Plan { back, ahead, gaps, x } => {
                            plan_id += 1;
                            let source = next.saturating_sub(1);
                            let mut seq = next.saturating_sub(back) + ahead;
                            let mut seqs = Vec::new();
                            for g in gaps {
                                seqs.push(seq);
                                seq += g;
                            }
                            let targets = seqs
                                .iter()
                                .map(|&sequence| crate::sensor::RoiTarget {
                                    sequence,
                                    rect: PixelRect::new(x, 0, 10, 10),
                                })
                                .collect();
                            s.apply_schedule(&RoiSchedule { plan_id, source_sequence: source, targets }, next);
                            if let Some(&first) = seqs.first() {
                                pending.retain(|&k, _| k < first);
                                for q in seqs {
                                    if q < next {
                                        late += 1;
                                    } else {
                                        pending.insert(q, (x, plan_id, source));
                                    }
                                }
                            }
                        }
                        Step::Frame { skip } => {
                            let seq = next + skip;
                            next = seq + 1;
                            let a = s.take(seq);
                            let earlier: Vec<u64> = pending.range(..seq).map(|(&k, _)| k).collect();
                            late += earlier.len() as u64;
                            for k in earlier {
                                pending.remove(&k);
                            }
                            let named = pending.remove(&seq);
                            if named.is_some() {
                                held = named;
                            }
                            match (named, held) {
                                (Some((x, id, src)), _) => {
                                    prop_assert_eq!((a.rect.x, a.plan_id, a.source, a.flags), (x, id, src, 0));
                                }
                                (None, Some((x, id, src))) => {
                                    prop_assert_eq!((a.rect.x, a.plan_id, a.source, a.flags), (x, id, src, flags::ROI_HELD));
                                }
                                (None, None) => {
                                    prop_assert_eq!((a.rect, a.plan_id, a.flags), (default, 0, flags::ROI_DEFAULT));
                                }
                            }
                        }
                    }
                    prop_assert_eq!(s.late_entries(), late);
                }
            }
        }
    }
}
