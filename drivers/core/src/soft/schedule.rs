//! The host-side ROI schedule of a software-foveated sensor: which window the ROI of each
//! frame sequence reads, with the same receding-horizon rules as the USB device
//! (`DeviceCore`): a newer plan replaces every entry from its first target on, and an entry
//! whose frame has already been produced is late (counted, never shifted onto a later frame).

use std::collections::VecDeque;

use fovea_scene::PixelRect;

use crate::sensor::{RoiSchedule, flags};

/// Most entries kept (older ones beyond it are dropped first).
const MAX_ENTRIES: usize = 1024;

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

/// Pending ROI windows by frame sequence.
#[derive(Debug, Clone, Default)]
pub struct RoiScheduler {
    entries: VecDeque<Entry>,
    current: Option<Entry>,
    default_rect: PixelRect,
    late: u64,
}

impl RoiScheduler {
    /// Forgets every plan; the ROI is `default_rect` until a plan names a frame.
    pub fn reset(&mut self, default_rect: PixelRect) {
        self.entries.clear();
        self.current = None;
        self.default_rect = default_rect;
    }

    /// Entries that arrived after their frame, cumulative.
    pub const fn late_entries(&self) -> u64 {
        self.late
    }

    /// Applies a validated plan; frames before `first_open` are already produced.
    pub fn apply(&mut self, plan: &RoiSchedule, first_open: u64) {
        let Some(first) = plan.targets.first().map(|t| t.sequence) else { return };
        self.entries.retain(|e| e.sequence < first);
        for t in &plan.targets {
            if t.sequence < first_open {
                self.late += 1;
                continue;
            }
            if self.entries.len() == MAX_ENTRIES {
                self.entries.pop_front();
            }
            self.entries.push_back(Entry {
                sequence: t.sequence,
                rect: t.rect,
                plan_id: plan.plan_id,
                source: plan.source_sequence,
            });
        }
        if self.current.is_none() && self.entries.is_empty() {
            // A plan seen: even if every entry was late, the ROI is no longer the default.
            self.current =
                Some(Entry { sequence: 0, rect: self.default_rect, plan_id: 0, source: 0 });
        }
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
        s.apply(&plan(1, 0, &[1, 2, 3], 20), 1);
        let a = s.take(1);
        assert_eq!((a.rect.x, a.plan_id, a.source, a.flags), (20, 1, 0, 0));
        // Frame 3 comes before 2 is read: 2 is late, 3 applies.
        assert_eq!(s.take(3).rect.x, 20);
        assert_eq!(s.late_entries(), 1);
        // Nothing for 4: held.
        assert_eq!(s.take(4).flags, flags::ROI_HELD);
        // A newer plan replaces from its first target on; targets already past are late.
        s.apply(&plan(2, 4, &[5, 6], 30), 6);
        assert_eq!(s.late_entries(), 2);
        let a = s.take(6);
        assert_eq!((a.rect.x, a.plan_id, a.source), (30, 2, 4));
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
                            s.apply(&RoiSchedule { plan_id, source_sequence: source, targets }, next);
                            if let Some(&first) = seqs.first() {
                                pending.retain(|&k, _| k < first);
                                for q in seqs {
                                    if q < next {
                                        late += 1;
                                    } else {
                                        pending.insert(q, (x, plan_id, source));
                                    }
                                }
                                if held.is_none() && pending.is_empty() {
                                    held = Some((default.x, 0, 0));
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
