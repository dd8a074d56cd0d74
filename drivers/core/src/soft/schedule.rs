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
}
