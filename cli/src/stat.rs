//! `fovea stat`: per-stream rate, drops and latency as this client sees them, plus the
//! daemon's own statistics.

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use fovea_shm::{CameraName, FrameSubscriber, Listens, Shm, ShmError, Stats, Topic, wait_any};
use serde::Serialize;

use crate::common::{now_ns, open_frames, percentiles, stopped};

#[derive(Debug, Default)]
struct StreamWindow {
    frames: u64,
    total: u64,
    gaps: u64,
    last_seq: Option<u64>,
    latencies: Vec<u64>,
    /// Control delay of each plan first seen in this window.
    delays: Vec<u64>,
    /// Recent plan ids already counted.
    plans_seen: std::collections::VecDeque<u64>,
}

impl StreamWindow {
    /// Control delay of a plan: frames from the frame it was computed from to the first frame
    /// it commanded. Counted once per plan, at its first frame.
    fn plan_delay(&mut self, h: &fovea_shm::FrameHeader) -> Option<u64> {
        if h.plan_id == 0 || self.plans_seen.contains(&h.plan_id) {
            return None;
        }
        if self.plans_seen.len() == 64 {
            self.plans_seen.pop_front();
        }
        self.plans_seen.push_back(h.plan_id);
        h.control_delay_frames()
    }

    fn add(&mut self, seq: u64, latency_ns: u64, delay: Option<u64>) {
        if let Some(last) = self.last_seq
            && seq > last + 1
        {
            self.gaps += seq - last - 1;
        }
        self.last_seq = Some(seq.max(self.last_seq.unwrap_or(0)));
        self.frames += 1;
        self.total += 1;
        self.latencies.push(latency_ns);
        if let Some(d) = delay {
            self.delays.push(d);
        }
    }
}

#[derive(Debug, Serialize)]
struct StreamReport {
    stream: &'static str,
    fps: f64,
    frames: u64,
    drops: u64,
    latency_p50_ms: Option<f64>,
    latency_p99_ms: Option<f64>,
    control_delay_p50_frames: Option<u64>,
    control_delay_max_frames: Option<u64>,
}

#[derive(Debug, Serialize)]
struct Report {
    camera: String,
    elapsed_s: f64,
    streams: Vec<StreamReport>,
    /// Where the latest ROI frame was cropped (`hardware`, `software`; `None`: not said).
    roi_crop: Option<&'static str>,
    /// Whether the daemon's process lives: `running`, `gone` (it died or stopped; the numbers
    /// below are its last), `restarted` (a new process since the last report).
    presence: &'static str,
    /// Daemon processes seen to start after the first, since this client started.
    restarts: u64,
    daemon: Option<DaemonReport>,
    /// A `fovea-bridge` of this camera on this host (`None`: none runs).
    bridge: Option<BridgeReport>,
}

/// What a `fovea-bridge` on this host carried since it started (`fovea.BridgeStats.v1`).
#[derive(Debug, serde::Serialize)]
struct BridgeReport {
    /// `to zenoh` (the camera host) or `to shared memory` (a remote host).
    direction: &'static str,
    streams: Vec<BridgeStreamReport>,
}

#[derive(Debug, serde::Serialize)]
struct BridgeStreamReport {
    stream: &'static str,
    samples: u64,
    megabytes: f64,
    skipped: u64,
    refused: u64,
    /// Mean JPEG encoding time per frame (`None`: sent raw).
    jpeg_ms: Option<f64>,
}

fn bridge_report(b: &fovea_shm::wire::BridgeStats) -> BridgeReport {
    use fovea_shm::wire::{BRIDGE_STREAMS, bridge_direction};
    BridgeReport {
        direction: if b.direction == bridge_direction::TO_SHM {
            "to shared memory"
        } else {
            "to zenoh"
        },
        streams: BRIDGE_STREAMS
            .iter()
            .zip(&b.streams)
            .filter(|(_, s)| s.samples + s.refused + s.skipped > 0)
            .map(|(&stream, s)| BridgeStreamReport {
                stream,
                samples: s.samples,
                megabytes: s.bytes as f64 / 1e6,
                skipped: s.skipped,
                refused: s.refused,
                jpeg_ms: (s.encode_ns > 0 && s.samples > 0)
                    .then(|| s.encode_ns as f64 / 1e6 / s.samples as f64),
            })
            .collect(),
    }
}

/// The daemon's process as this client last saw it, checked every [`PRESENCE_EVERY`].
#[derive(Debug, Default)]
struct Presence {
    pid: Option<i32>,
    gone: bool,
    restarts: u64,
    /// A restart not yet reported.
    restarted: bool,
    /// Checks in a row that found no live daemon node.
    missing: u32,
}

const PRESENCE_EVERY: Duration = Duration::from_millis(200);
/// Checks in a row without a live daemon node before it counts as gone: one listing that
/// misses the node is not a dead daemon (a report on presence cuts the statistics window).
const GONE_AFTER: u32 = 2;

/// What one look at the daemon's node found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Seen {
    /// Alive, with this process id.
    Alive(Option<i32>),
    /// Not readable by this user: nothing known either way.
    Unknown,
    /// Dead (killed: its node is still there) or removed (stopped).
    Absent,
}

impl Presence {
    /// Looks at the daemon's node; true when what is known changed (gone, back, restarted).
    fn check(&mut self, shm: &Shm, camera: &CameraName) -> bool {
        use fovea_shm::admin::{Liveness, daemon_node};
        let Ok(node) = daemon_node(shm.config(), camera) else { return false };
        self.observe(match node {
            Some(n) if n.liveness == Liveness::Alive => Seen::Alive(n.pid),
            Some(n) if n.liveness == Liveness::Unknown => Seen::Unknown,
            _ => Seen::Absent,
        })
    }

    /// Takes one look's result; true when what is known changed.
    fn observe(&mut self, seen: Seen) -> bool {
        match seen {
            Seen::Alive(pid) => {
                self.missing = 0;
                let restarted = self.pid.is_some() && pid != self.pid;
                let changed = self.gone || restarted;
                if restarted {
                    self.restarts += 1;
                    self.restarted = true;
                }
                self.pid = pid;
                self.gone = false;
                changed
            }
            Seen::Unknown => false,
            Seen::Absent => {
                self.missing = self.missing.saturating_add(1);
                if self.missing < GONE_AFTER || self.gone {
                    return false;
                }
                self.gone = true;
                true
            }
        }
    }

    fn name(&mut self) -> &'static str {
        if self.gone {
            "gone"
        } else if std::mem::take(&mut self.restarted) {
            "restarted"
        } else {
            "running"
        }
    }
}

#[derive(Debug, Serialize)]
struct DaemonReport {
    state: &'static str,
    last_sequence: u64,
    fps: [f32; 2],
    /// Driver in use (`mock`, `usb`, `v4l2`, `replay`; empty: unknown).
    driver: String,
    /// FourCC the device delivers (`None`: the streams' own format).
    device_format: Option<String>,
    dropped: u64,
    corrupt: u64,
    timeouts: u64,
    reconnects: u64,
    plans: u64,
    /// Plans the sensor refused.
    plans_refused: u32,
    /// The daemon run (its start time, CLOCK_REALTIME ns): a new value after every restart.
    run_id: u64,
    publish_latency_p50_ms: f64,
    publish_latency_p99_ms: f64,
    detector_p50_ms: Option<f64>,
    detector_p99_ms: Option<f64>,
    detected_frames: u64,
}

fn report(name: &'static str, w: &mut StreamWindow, secs: f64) -> StreamReport {
    let lat = percentiles(&mut w.latencies);
    let max_delay = w.delays.iter().copied().max();
    let delay = percentiles(&mut w.delays);
    let r = StreamReport {
        stream: name,
        fps: w.frames as f64 / secs,
        frames: w.total,
        drops: w.gaps,
        latency_p50_ms: lat.map(|l| l.0 as f64 / 1e6),
        latency_p99_ms: lat.map(|l| l.1 as f64 / 1e6),
        control_delay_p50_frames: delay.map(|d| d.0),
        control_delay_max_frames: max_delay,
    };
    w.frames = 0;
    w.latencies.clear();
    w.delays.clear();
    r
}

/// Where an ROI frame was cropped, from its header flags.
fn crop_path(flags: u32) -> Option<&'static str> {
    use fovea_shm::wire::frame_flags as f;
    if flags & f::CROP_HARDWARE != 0 {
        Some("hardware")
    } else if flags & f::CROP_SOFTWARE != 0 {
        Some("software")
    } else {
        None
    }
}

/// Runs `fovea stat`.
pub fn run(
    shm: &Shm,
    camera: &CameraName,
    interval: Duration,
    duration: Option<Duration>,
    json: bool,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    // A frame service with every subscriber slot taken (idle clients) leaves the daemon's own
    // statistics, whose service keeps slots for operators (fovea_shm::OPERATOR_SLOTS).
    let frames = |topic: Topic, wait: Duration| -> anyhow::Result<Option<FrameSubscriber>> {
        match open_frames(shm, camera, topic, wait) {
            Ok(s) => Ok(Some(s)),
            Err(e) if matches!(e.downcast_ref::<ShmError>(), Some(ShmError::Full { .. })) => {
                eprintln!("fovea stat: {e}; showing the daemon's statistics without this stream");
                Ok(None)
            }
            Err(e) => Err(e),
        }
    };
    // A stream the daemon does not serve (the spatial baseline has no ROI, the temporal one no
    // FFoV) is left out once the other one is there; with neither, the daemon is not there.
    let ffov = frames(Topic::Ffov, Duration::from_secs(5));
    let wait_roi = if matches!(ffov, Ok(Some(_))) {
        Duration::from_millis(500)
    } else {
        Duration::from_secs(5)
    };
    let roi = frames(Topic::Roi, wait_roi);
    let off = |r: anyhow::Result<Option<FrameSubscriber>>, other_ok: bool, name: &str| match r {
        Err(e)
            if other_ok
                && matches!(e.downcast_ref::<ShmError>(), Some(ShmError::NotFound { .. })) =>
        {
            eprintln!(
                "fovea stat: the daemon serves no {name} stream (its streams.mode); showing the other"
            );
            Ok(None)
        }
        r => r,
    };
    let (ffov_ok, roi_ok) = (matches!(ffov, Ok(Some(_))), matches!(roi, Ok(Some(_))));
    let subs = [off(ffov, roi_ok, "FFoV")?, off(roi, ffov_ok, "ROI")?];
    let stats = shm.stats_subscriber(camera)?;
    // A bridge may start later: looked for again at every report.
    let mut bridge_sub = shm.bridge_stats_subscriber(camera).ok();
    let mut bridge: Option<fovea_shm::wire::BridgeStats> = None;
    let start = Instant::now();
    let mut windows = [StreamWindow::default(), StreamWindow::default()];
    let mut daemon: Option<Stats> = None;
    let mut roi_crop = None;
    let mut window_start = Instant::now();
    let mut presence = Presence::default();
    presence.check(shm, camera);
    let mut next_presence = Instant::now() + PRESENCE_EVERY;
    // Woken by the stats or any open stream; every open stream is drained after each wake.
    let mut sources: Vec<&dyn Listens> = vec![&stats];
    sources.extend(subs.iter().flatten().map(|s| s as &dyn Listens));
    loop {
        wait_any(&sources, Duration::from_millis(100))?;
        let now = now_ns();
        for (i, sub) in subs.iter().enumerate() {
            let Some(sub) = sub else { continue };
            while let Some(frame) = sub.try_next()? {
                let h = frame.header();
                if i == 1 {
                    roi_crop = crop_path(h.flags).or(roi_crop);
                }
                let delay = windows[i].plan_delay(h);
                windows[i].add(h.sequence, now.saturating_sub(h.capture_timestamp_ns), delay);
            }
        }
        while let Some(s) = stats.try_next()? {
            daemon = Some(s);
        }
        if let Some(b) = &bridge_sub {
            while let Some(s) = b.try_next()? {
                bridge = Some(s);
            }
        }
        let done = stopped(stop) || duration.is_some_and(|d| start.elapsed() >= d);
        // A daemon that died (or came back) is reported at once, not at the next interval.
        let mut changed = false;
        if Instant::now() >= next_presence {
            next_presence = Instant::now() + PRESENCE_EVERY;
            changed = presence.check(shm, camera);
        }
        if window_start.elapsed() >= interval || done || changed {
            let secs = window_start.elapsed().as_secs_f64().max(1e-9);
            if bridge_sub.is_none() {
                bridge_sub = shm.bridge_stats_subscriber(camera).ok();
            }
            window_start = Instant::now();
            let r = Report {
                camera: camera.to_string(),
                elapsed_s: start.elapsed().as_secs_f64(),
                streams: ["ffov", "roi"]
                    .into_iter()
                    .zip(windows.iter_mut())
                    .zip(&subs)
                    .filter(|(_, sub)| sub.is_some())
                    .map(|((name, w), _)| report(name, w, secs))
                    .collect(),
                roi_crop,
                restarts: presence.restarts,
                presence: presence.name(),
                daemon: daemon.map(|s| DaemonReport {
                    state: if presence.gone {
                        "gone"
                    } else {
                        fovea_shm::wire::daemon_state::name(s.state)
                    },
                    driver: s.driver_name(),
                    device_format: s.device_format_name(),
                    last_sequence: s.last_sequence,
                    fps: s.fps,
                    dropped: s.dropped,
                    corrupt: s.corrupt,
                    timeouts: s.timeouts,
                    reconnects: s.reconnects,
                    plans: s.plans,
                    plans_refused: s.plans_refused,
                    run_id: s.run_id,
                    publish_latency_p50_ms: s.publish_latency_p50_ns as f64 / 1e6,
                    publish_latency_p99_ms: s.publish_latency_p99_ns as f64 / 1e6,
                    detector_p50_ms: (s.detected_frames > 0)
                        .then(|| s.inference_p50_ns as f64 / 1e6),
                    detector_p99_ms: (s.detected_frames > 0)
                        .then(|| s.inference_p99_ns as f64 / 1e6),
                    detected_frames: s.detected_frames,
                }),
                bridge: bridge.as_ref().map(bridge_report),
            };
            print_report(&r, json)?;
        }
        if done {
            return Ok(());
        }
    }
}

fn print_report(r: &Report, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(r)?);
        return Ok(());
    }
    let ms = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2} ms"));
    match r.presence {
        "gone" => println!(
            "{} @ {:.1} s: DAEMON GONE (its process died or stopped; its last numbers below)",
            r.camera, r.elapsed_s
        ),
        "restarted" => println!(
            "{} @ {:.1} s: daemon RESTARTED ({} restart(s) seen)",
            r.camera, r.elapsed_s, r.restarts
        ),
        _ => println!("{} @ {:.1} s", r.camera, r.elapsed_s),
    }
    println!(
        "  {:<6} {:>7} {:>8} {:>7} {:>12} {:>12} {:>16}",
        "stream", "fps", "frames", "drops", "latency p50", "latency p99", "control delay"
    );
    for s in &r.streams {
        let delay = match (s.control_delay_p50_frames, s.control_delay_max_frames) {
            (Some(p50), Some(max)) => format!("{p50} (max {max}) fr"),
            _ => "-".into(),
        };
        println!(
            "  {:<6} {:>7.1} {:>8} {:>7} {:>12} {:>12} {:>16}",
            s.stream,
            s.fps,
            s.frames,
            s.drops,
            ms(s.latency_p50_ms),
            ms(s.latency_p99_ms),
            delay
        );
    }
    match &r.daemon {
        Some(d) => println!(
            "  daemon: {} | driver {} format {} crop {} | seq {} | dropped {} corrupt {} timeouts {} reconnects {} | plans {} refused {} | capture->publish p50 {:.2} ms p99 {:.2} ms",
            d.state,
            if d.driver.is_empty() { "?" } else { &d.driver },
            d.device_format.as_deref().unwrap_or("as streamed"),
            r.roi_crop.unwrap_or("?"),
            d.last_sequence,
            d.dropped,
            d.corrupt,
            d.timeouts,
            d.reconnects,
            d.plans,
            d.plans_refused,
            d.publish_latency_p50_ms,
            d.publish_latency_p99_ms
        ),
        None => println!("  daemon: no statistics yet"),
    }
    match &r.daemon {
        Some(DaemonReport {
            detector_p50_ms: Some(p50),
            detector_p99_ms: Some(p99),
            detected_frames,
            ..
        }) => println!(
            "  inference: detector p50 {p50:.1} ms p99 {p99:.1} ms ({detected_frames} FFoV frames so far); control delay is per plan, above"
        ),
        Some(_) => println!("  inference: no detector configured"),
        None => {}
    }
    if let Some(b) = &r.bridge {
        let parts: Vec<String> = b
            .streams
            .iter()
            .map(|s| {
                let mut p = format!("{} {} ({:.1} MB", s.stream, s.samples, s.megabytes);
                if s.skipped > 0 {
                    p.push_str(&format!(", {} skipped", s.skipped));
                }
                if s.refused > 0 {
                    p.push_str(&format!(", {} refused", s.refused));
                }
                if let Some(ms) = s.jpeg_ms {
                    p.push_str(&format!(", JPEG {ms:.2} ms"));
                }
                p.push(')');
                p
            })
            .collect();
        println!("  bridge {}: {}", b.direction, parts.join(", "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_look_without_the_daemon_is_not_gone() {
        let mut p = Presence::default();
        assert!(!p.observe(Seen::Alive(Some(7))));
        // A single listing that misses the node changes nothing.
        assert!(!p.observe(Seen::Absent));
        assert!(!p.observe(Seen::Alive(Some(7))));
        assert!(!p.gone);
        // Two in a row: gone, reported once.
        assert!(!p.observe(Seen::Absent));
        assert!(p.observe(Seen::Absent));
        assert!(!p.observe(Seen::Absent));
        assert_eq!(p.name(), "gone");
        // Back with another process: a change, and a restart.
        assert!(p.observe(Seen::Alive(Some(8))));
        assert_eq!((p.restarts, p.name()), (1, "restarted"));
        assert!(!p.observe(Seen::Unknown));
        assert_eq!(p.name(), "running");
    }

    #[test]
    fn control_delay_is_counted_once_per_plan_at_its_first_frame() {
        let mut w = StreamWindow::default();
        let h = |seq, plan_id, src| fovea_shm::FrameHeader {
            sequence: seq,
            plan_id,
            plan_source_sequence: src,
            ..Default::default()
        };
        assert_eq!(w.plan_delay(&h(10, 1, 9)), Some(1));
        assert_eq!(w.plan_delay(&h(11, 1, 9)), None);
        assert_eq!(w.plan_delay(&h(19, 2, 17)), Some(2));
        assert_eq!(w.plan_delay(&h(20, 0, 0)), None);
    }

    #[test]
    fn gaps_count_missing_sequences() {
        let mut w = StreamWindow::default();
        for s in [1, 2, 5, 6, 6, 9] {
            w.add(s, 10, None);
        }
        assert_eq!(w.gaps, 4);
        let r = report("roi", &mut w, 1.0);
        assert_eq!((r.frames, r.drops, r.fps), (6, 4, 6.0));
    }
}
