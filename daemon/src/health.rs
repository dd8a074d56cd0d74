//! Whether the sensor is healthy, from the outcome of each frame read: the `degraded` state
//! and the failure count that stops the watchdog. Pure: the capture thread feeds it outcomes.

use crate::config::{HEALTH_WINDOW, Health};

/// The last [`HEALTH_WINDOW`] frame reads and the current run of failures.
#[derive(Debug, Clone)]
pub struct HealthTracker {
    /// Bit i set: the read i reads ago failed.
    window: u32,
    consecutive: u64,
    degraded: bool,
    /// Failures in the window at which the state degrades.
    enter: u32,
    /// Failures in the window under which it is healthy again.
    leave: u32,
}

impl HealthTracker {
    /// A tracker for `health` that has seen no read yet (healthy).
    pub fn new(health: Health) -> Self {
        let enter = ((health.degraded_ratio * f64::from(HEALTH_WINDOW)).ceil() as u32)
            .clamp(1, HEALTH_WINDOW);
        Self { window: 0, consecutive: 0, degraded: false, enter, leave: enter.div_ceil(2) }
    }

    /// Records one read; returns whether the state is degraded after it.
    pub fn record(&mut self, ok: bool) -> bool {
        const _: () = assert!(HEALTH_WINDOW == u32::BITS);
        self.window = (self.window << 1) | u32::from(!ok);
        self.consecutive = if ok { 0 } else { self.consecutive + 1 };
        let failed = self.window.count_ones();
        if !self.degraded && failed >= self.enter {
            self.degraded = true;
        } else if self.degraded && failed < self.leave {
            self.degraded = false;
        }
        self.degraded
    }

    /// Whether the state is degraded.
    pub fn degraded(&self) -> bool {
        self.degraded
    }

    /// Reads that failed in a row, up to the last one.
    pub fn consecutive_failures(&self) -> u64 {
        self.consecutive
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracker(ratio: f64) -> HealthTracker {
        HealthTracker::new(Health { degraded_ratio: ratio, failure_limit: 10 })
    }

    #[test]
    fn degrades_at_the_ratio_and_recovers_under_half_of_it() {
        let mut t = tracker(0.25); // 8 of 32 in, under 4 of 32 out
        for _ in 0..7 {
            assert!(!t.record(false));
        }
        assert_eq!(t.consecutive_failures(), 7);
        assert!(t.record(false), "8 failures of the last 32 degrade");
        assert!(t.record(true));
        assert_eq!(t.consecutive_failures(), 0);
        // The 8 failures leave the window one by one: still degraded while 4 or more remain.
        for _ in 0..(32 - 9 + 4) {
            assert!(t.record(true));
        }
        assert!(!t.record(true), "3 failures left in the window: healthy again");
    }

    #[test]
    fn scattered_failures_below_the_ratio_never_degrade() {
        let mut t = tracker(0.25);
        for i in 0..1000 {
            // one in five fails: 6 or 7 of 32
            assert!(!t.record(i % 5 != 0), "read {i}");
        }
    }

    #[test]
    fn every_read_failing_degrades_and_counts_up() {
        let mut t = tracker(1.0);
        for i in 1..=31 {
            assert!(!t.record(false), "read {i}");
        }
        assert!(t.record(false));
        assert_eq!(t.consecutive_failures(), 32);
        assert!(t.degraded());
    }
}
