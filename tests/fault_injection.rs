//! The daemon with the mock sensor's faults turned on from its configuration
//! (`[sensor.mock.faults]`), as an operator would run it:
//! - every fault at once, with a client that counts every frame: no damaged frame is
//!   published, the frames published are the frames received plus the ones the client can see
//!   it missed, the sequence gaps are the daemon's drops, and each of the daemon's counters
//!   equals what the mock device says it injected;
//! - a sensor that goes bad while running: the state becomes `degraded` and, after
//!   `watchdog.failure-limit` failed reads in a row, the watchdog is no longer fed.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::collections::BTreeSet;
use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

use fovea_scene::{PixelRect, Scene, SceneConfig};
use fovea_shm::wire::daemon_state;
use fovea_shm::{CameraName, FrameHeader, Shm, Topic};
use fovea_system_tests::{Daemon, Domain, render_rgb, subscribe};

/// The fault seed: `FOVEA_FAULT_SEED` overrides it, so that other draws can be checked.
fn seed() -> u64 {
    std::env::var("FOVEA_FAULT_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(11)
}

fn scene() -> Scene {
    Scene::new(SceneConfig { sensor_width: 640, sensor_height: 480, ..SceneConfig::default() })
        .unwrap()
}

/// `key=value` of the last log line containing `message`.
fn field(log: &str, message: &str, key: &str) -> u64 {
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains(message))
        .unwrap_or_else(|| panic!("no `{message}` line in the log:\n{log}"));
    let at = line.find(&format!("{key}=")).unwrap_or_else(|| panic!("no {key} in {line}"));
    line[at + key.len() + 1..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect::<String>()
        .parse()
        .unwrap_or_else(|e| panic!("{key} in {line}: {e}"))
}

/// What one client saw of one stream.
#[derive(Debug, Default)]
struct Seen {
    received: u64,
    first_index: Option<u64>,
    last_index: u64,
    /// Frames the client missed between two it received (jumps of `publish_index`).
    missed: u64,
    first_sequence: Option<u64>,
    last_sequence: Option<u64>,
    /// Sequence gaps between frames received one after the other (no frame missed by the
    /// client in between): frames the daemon never published.
    sequence_gaps: u64,
    run_ids: BTreeSet<u64>,
}

impl Seen {
    fn add(&mut self, h: &FrameHeader) {
        assert!(h.publish_index > 0, "publish_index not set: {h:?}");
        self.received += 1;
        self.run_ids.insert(h.run_id);
        if let Some(last_seq) = self.last_sequence {
            assert!(h.sequence > last_seq, "sequence {} after {last_seq}", h.sequence);
            assert!(h.publish_index > self.last_index, "publish_index went back: {h:?}");
            let missed = h.publish_index - self.last_index - 1;
            self.missed += missed;
            if missed == 0 {
                self.sequence_gaps += h.sequence - last_seq - 1;
            }
        } else {
            self.first_index = Some(h.publish_index);
            self.first_sequence = Some(h.sequence);
        }
        self.last_index = h.publish_index;
        self.last_sequence = Some(h.sequence);
    }
}

#[test]
fn every_fault_at_once_is_counted_and_no_damaged_frame_is_published() {
    let domain = Domain::new();
    let config = domain.daemon_config(&format!(
        r#"[camera]
name = "mock0"

[sensor]
driver = "mock"
width = 640
height = 480
# Long enough that no read times out unless the mock says so.
frame-timeout-ms = 3000

[sensor.mock.faults]
seed = {}
timeout = 0.03
truncated = 0.03
corrupt-crc = 0.03
wrong-magic = 0.03
unplug = 0.01
unplug-ms = 120
stall = 0.1

[watchdog]
stage-timeout-ms = 5000

[stats]
interval-ms = 200

[logging]
format = "plain"
"#,
        seed()
    ));
    let daemon = Daemon::spawn(&config, &[]);
    let shm = Shm::new("fault_client", &domain.shm_config()).unwrap();
    let camera = CameraName::new("mock0").unwrap();
    let start = Instant::now();
    let ffov = subscribe("ffov", start, || shm.frame_subscriber(&camera, Topic::Ffov));
    let roi = subscribe("roi", start, || shm.frame_subscriber(&camera, Topic::Roi));
    let stats = subscribe("stats", start, || shm.stats_subscriber(&camera));
    let scene = scene();
    let mut seen = [Seen::default(), Seen::default()];
    let mut states = BTreeSet::new();
    let receive = |seen: &mut [Seen; 2]| {
        for (i, sub) in [&ffov, &roi].into_iter().enumerate() {
            while let Some(f) = sub.try_next().unwrap() {
                let (h, px) = f.parts();
                let window = PixelRect::new(h.roi.x, h.roi.y, h.roi.width, h.roi.height);
                let expect = render_rgb(&scene, h.driver_sequence, window, h.width, h.height);
                assert!(
                    px == expect.as_slice(),
                    "a damaged {} frame was published: sequence {} (device {})",
                    ["FFoV", "ROI"][i],
                    h.sequence,
                    h.driver_sequence
                );
                seen[i].add(h);
            }
        }
    };
    // Until every kind of fault has shown in the daemon's counters (30 s at most).
    let mut enough = false;
    while start.elapsed() < Duration::from_secs(30) && !enough {
        fovea_shm::wait_any(&[&ffov, &roi, &stats], Duration::from_millis(50)).unwrap();
        receive(&mut seen);
        while let Some(s) = stats.try_next().unwrap() {
            states.insert(daemon_state::name(s.state));
            enough =
                s.corrupt >= 20 && s.timeouts >= 5 && s.reconnects >= 3 && s.plans_refused >= 3;
        }
    }
    assert!(enough, "not every fault showed within 30 s; states {states:?}\n{}", daemon.log());
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "exit {status}:\n{log}");
    // Frames already sent are still readable after the daemon left.
    receive(&mut seen);

    let totals = |key| field(&log, "stopped: run totals", key);
    let injected = |key| field(&log, "mock device: faults injected", key);
    println!("{seen:#?}\nstates {states:?}");
    for l in log.lines().filter(|l| l.contains("faults injected") || l.contains("run totals")) {
        println!("{l}");
    }
    // Each of the daemon's counters is exactly what the device injected.
    assert_eq!(totals("timeouts"), injected("timeouts"), "{log}");
    assert_eq!(
        totals("corrupt"),
        injected("truncated") + injected("corrupt_crc") + injected("wrong_magic"),
        "{log}"
    );
    // Every unplug was seen as a disconnect and reconnected, except one the stop may have cut
    // short.
    let disconnects = log.matches("sensor disconnected; reconnecting").count() as u64;
    assert_eq!(disconnects, injected("unplugs"), "{log}");
    let cut_short = log.rfind("sensor disconnected") > log.rfind("sensor reconnected");
    assert_eq!(totals("reconnects") + u64::from(cut_short), injected("unplugs"), "{log}");
    assert_eq!(totals("plans_refused"), injected("stalls"), "{log}");
    for kind in ["timeouts", "truncated", "corrupt_crc", "wrong_magic", "unplugs", "stalls"] {
        assert!(injected(kind) > 0, "no {kind} injected:\n{log}");
    }
    // Published = received + the drops the client counted (before its first frame and
    // between frames), for each stream; the client saw the last frame of each.
    for (s, key) in seen.iter().zip(["frames_ffov", "frames_roi"]) {
        let published = totals(key);
        assert_eq!(s.last_index, published, "{key}: the last frame did not arrive: {s:?}");
        assert_eq!(published, s.received + s.missed + (s.first_index.unwrap() - 1), "{key}: {s:?}");
        assert_eq!(s.run_ids.len(), 1, "one run, one id: {s:?}");
        assert_eq!(*s.run_ids.first().unwrap(), totals("run_id"));
    }
    // The FFoV's sequence gaps are the daemon's drops (from the run's first sequence, the
    // device's first frame: frames lost before the client's first one count too).
    let f = &seen[0];
    if f.missed == 0 {
        let first = field(&log, "run identity", "first_sequence");
        let before = f.first_sequence.unwrap() - first - (f.first_index.unwrap() - 1);
        assert_eq!(f.sequence_gaps + before, totals("dropped"), "{f:?}\n{log}");
    }
    assert!(totals("dropped") > 0);
    assert!(states.contains("streaming"), "{states:?}");
    assert!(states.contains("reconnecting") || totals("reconnects") > 0);
}

#[test]
fn a_sensor_that_goes_bad_degrades_the_state_and_then_starves_the_watchdog() {
    let domain = Domain::new();
    let socket_path = domain.dir.path().join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
    // 2 s of good frames, then every payload damaged.
    let config = domain.daemon_config(
        r#"[camera]
name = "mock0"

[sensor]
driver = "mock"
width = 640
height = 480

[sensor.mock.faults]
corrupt-crc = 1.0
after-frames = 60

[watchdog]
failure-limit = 30

[stats]
interval-ms = 200

[logging]
format = "plain"
"#,
    );
    let start = Instant::now();
    let daemon = Daemon::spawn(
        &config,
        &[("NOTIFY_SOCKET", socket_path.to_str().unwrap()), ("WATCHDOG_USEC", "1000000")],
    );
    let shm = Shm::new("degraded_client", &domain.shm_config()).unwrap();
    let camera = CameraName::new("mock0").unwrap();
    let stats = subscribe("stats", start, || shm.stats_subscriber(&camera));
    let mut messages: Vec<(Duration, String)> = Vec::new();
    let mut states = Vec::new();
    let mut buf = [0u8; 4096];
    while start.elapsed() < Duration::from_secs(9) {
        if let Ok(n) = socket.recv(&mut buf) {
            let m = String::from_utf8_lossy(&buf[..n]).trim_end().to_owned();
            messages.push((start.elapsed(), m));
        }
        while let Some(s) = stats.try_next().unwrap() {
            states.push(s.state);
        }
    }
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "exit {status}:\n{log}");
    let texts: Vec<&str> = messages.iter().map(|(_, m)| m.as_str()).collect();

    let ready = texts.iter().position(|m| *m == "READY=1").expect("READY=1");
    let pets: Vec<usize> =
        texts.iter().enumerate().filter(|(_, m)| **m == "WATCHDOG=1").map(|(i, _)| i).collect();
    assert!(pets.iter().any(|&i| i > ready), "the watchdog was fed while frames were good");
    let degraded = states.iter().position(|&s| s == daemon_state::DEGRADED);
    let degraded = degraded.unwrap_or_else(|| panic!("never degraded: {states:?}"));
    assert!(states[..degraded].contains(&daemon_state::STREAMING), "{states:?}");
    assert!(states[degraded..].iter().all(|&s| s == daemon_state::DEGRADED), "{states:?}");
    let failing = texts
        .iter()
        .position(|m| m.starts_with("STATUS=") && m.contains("FAILING"))
        .unwrap_or_else(|| panic!("no STATUS= with FAILING: {texts:?}"));
    assert!(texts[failing].contains("degraded"), "{}", texts[failing]);
    // Nothing fed the watchdog after it started failing (systemd would restart the daemon
    // one WatchdogSec later), and it was failing for a good while before the test ended.
    assert!(pets.iter().all(|&i| i < failing), "WATCHDOG=1 after FAILING: {texts:?}");
    assert!(
        messages[failing].0 < Duration::from_secs(7),
        "failing only at {:?}",
        messages[failing].0
    );
    assert!(log.contains("withholding the watchdog"), "{log}");
    assert!(log.contains("state degraded"), "{log}");
}
