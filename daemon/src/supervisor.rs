//! The supervisor's decisions, kept pure so they are unit-tested without threads or clocks:
//! when to pet the watchdog, what the status line says, and the statistics message.

use std::sync::atomic::Ordering;
use std::time::Duration;

use fovea_shm::Stats;
use fovea_shm::wire::daemon_state;

use crate::shared::{Shared, Stage};

/// Stages that have not reported within `timeout` of `now_ns` (a stage that never reported
/// counts as hung once `timeout` has passed since `started_ns`).
pub fn hung_stages(shared: &Shared, now_ns: u64, started_ns: u64, timeout: Duration) -> Vec<Stage> {
    let t = timeout.as_nanos() as u64;
    Stage::ALL
        .into_iter()
        .filter(|&s| shared.is_running(s))
        .filter(|&s| {
            let last = shared.last_beat(s);

            let reference = if last == 0 { started_ns } else { last };
            now_ns.saturating_sub(reference) > t
        })
        .collect()
}

/// What the supervisor remembers between ticks to compute rates.
#[derive(Debug, Clone, Default)]
pub struct RateState {
    last_ns: u64,
    last_frames: [u64; 2],
}

/// Builds the statistics message for the interval ending at `now_ns`.
pub fn make_stats(
    shared: &Shared,
    camera_id: u32,
    now_ns: u64,
    started_ns: u64,
    rates: &mut RateState,
    latency: (u64, u64),
    inference: (u64, u64),
) -> Stats {
    let frames =
        [shared.frames[0].load(Ordering::Relaxed), shared.frames[1].load(Ordering::Relaxed)];
    let dt = now_ns.saturating_sub(if rates.last_ns == 0 { started_ns } else { rates.last_ns });
    let fps = |i: usize| {
        if dt == 0 { 0.0 } else { (frames[i] - rates.last_frames[i]) as f64 * 1e9 / dt as f64 }
    };
    let s = Stats {
        timestamp_ns: now_ns,
        uptime_ns: now_ns.saturating_sub(started_ns),
        camera_id,
        state: shared.state.load(Ordering::Relaxed),
        frames,
        fps: [fps(0) as f32, fps(1) as f32],
        dropped: shared.dropped.load(Ordering::Relaxed),
        corrupt: shared.corrupt.load(Ordering::Relaxed),
        timeouts: shared.timeouts.load(Ordering::Relaxed),
        reconnects: shared.reconnects.load(Ordering::Relaxed),
        plans: shared.plans.load(Ordering::Relaxed),
        last_sequence: shared.last_sequence.load(Ordering::Relaxed),
        publish_latency_p50_ns: latency.0,
        publish_latency_p99_ns: latency.1,
        undelivered: shared.undelivered.load(Ordering::Relaxed),
        inference_p50_ns: inference.0,
        inference_p99_ns: inference.1,
        detected_frames: shared.detected_frames.load(Ordering::Relaxed),
        driver: shared.identity.get().map_or([0; 8], |i| i.0),
        device_format: shared.identity.get().map_or([0; 4], |i| i.1),
        plans_refused: u32::try_from(shared.plans_refused.load(Ordering::Relaxed))
            .unwrap_or(u32::MAX),
        run_id: shared.run_id,
    };
    rates.last_ns = now_ns;
    rates.last_frames = frames;
    s
}

/// Whether the sensor has failed `limit` frame reads in a row (`limit` 0: never): then the
/// watchdog is withheld, as for a hung stage, so that systemd restarts the daemon.
pub fn failing(shared: &Shared, limit: u64) -> Option<u64> {
    let n = shared.consecutive_failures.load(Ordering::Relaxed);
    (limit > 0 && n >= limit).then_some(n)
}

/// The one-line status (`STATUS=` and the live stats log line).
pub fn status_line(camera: &str, s: &Stats, hung: &[Stage], failing: Option<u64>) -> String {
    let mut line = format!(
        "{camera}: {} | {}{} | ffov {:.1} fps, roi {:.1} fps | seq {} | dropped {} corrupt {} timeouts {} reconnects {} | plans {} | capture->publish p50 {:.2} ms p99 {:.2} ms",
        daemon_state::name(s.state),
        s.driver_name(),
        s.device_format_name().map(|f| format!(" {f}")).unwrap_or_default(),
        s.fps[0],
        s.fps[1],
        s.last_sequence,
        s.dropped,
        s.corrupt,
        s.timeouts,
        s.reconnects,
        s.plans,
        s.publish_latency_p50_ns as f64 / 1e6,
        s.publish_latency_p99_ns as f64 / 1e6,
    );
    if s.detected_frames > 0 {
        line.push_str(&format!(
            " | detector p50 {:.1} ms p99 {:.1} ms",
            s.inference_p50_ns as f64 / 1e6,
            s.inference_p99_ns as f64 / 1e6
        ));
    }
    if s.plans_refused > 0 {
        line.push_str(&format!(" | plans refused {}", s.plans_refused));
    }
    if !hung.is_empty() {
        let names: Vec<&str> = hung.iter().map(|s| s.name()).collect();
        line.push_str(&format!(" | HUNG: {}", names.join(", ")));
    }
    if let Some(n) = failing {
        line.push_str(&format!(" | FAILING: {n} frame reads in a row"));
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_stale_stage_withholds_the_watchdog() {
        let s = Shared::new();
        s.set_running(Stage::Inference, true);
        let timeout = Duration::from_millis(100);

        // Nothing reported yet, but inside the grace period.
        assert!(hung_stages(&s, 50 * MS, 0, timeout).is_empty());
        assert_eq!(
            hung_stages(&s, 150 * MS, 0, timeout),
            vec![Stage::Capture, Stage::Policy, Stage::Inference]
        );
        s.beat(Stage::Capture, 140 * MS);
        s.beat(Stage::Policy, 140 * MS);
        s.beat(Stage::Inference, 140 * MS);
        assert!(hung_stages(&s, 150 * MS, 0, timeout).is_empty());
        s.beat(Stage::Capture, 300 * MS);
        s.beat(Stage::Inference, 300 * MS);
        assert_eq!(hung_stages(&s, 300 * MS, 0, timeout), vec![Stage::Policy]);
    }

    #[test]
    fn rates_over_the_interval() {
        let s = Shared::new();
        let mut r = RateState::default();
        s.frames[0].store(30, Ordering::Relaxed);
        s.frames[1].store(15, Ordering::Relaxed);
        let st = make_stats(&s, 7, 1000 * MS, 0, &mut r, (1, 2), (0, 0));
        assert_eq!((st.fps[0], st.fps[1], st.camera_id), (30.0, 15.0, 7));
        s.frames[0].store(90, Ordering::Relaxed);
        let st = make_stats(&s, 7, 3000 * MS, 0, &mut r, (0, 0), (0, 0));
        assert_eq!(st.fps[0], 30.0);
        assert_eq!(st.fps[1], 0.0);
        assert!(status_line("cam", &st, &[Stage::Policy], None).contains("HUNG: policy"));
        assert_eq!(st.run_id, s.run_id);
        assert!(st.run_id > 0);
    }

    #[test]
    fn failing_reads_withhold_only_past_the_limit() {
        let s = Shared::new();
        s.consecutive_failures.store(89, Ordering::Relaxed);
        assert_eq!(failing(&s, 90), None);
        s.consecutive_failures.store(90, Ordering::Relaxed);
        assert_eq!(failing(&s, 90), Some(90));
        assert_eq!(failing(&s, 0), None, "0 turns the limit off");
        let mut r = RateState::default();
        let st = make_stats(&s, 0, MS, 0, &mut r, (0, 0), (0, 0));
        assert!(status_line("cam", &st, &[], Some(90)).contains("FAILING: 90 frame reads"));
    }
}
