//! `fovea-bridge` over a real network stack (issue 16, items 1 and 3): two network namespaces
//! joined by a veth pair, made by this test and removed after it. In the first, the daemon and
//! the camera-side bridge; in the second, the remote bridge (`--to-shm`) republishing into a
//! shared-memory domain of its own. The test reads both domains: every frame that arrives on the
//! far side has the daemon's header and pixels, bit for bit, sequences only increase, and the
//! daemon's statistics arrive too. Only the namespaces' own addresses are used.
//!
//! Needs root (network namespaces), as the README's test command runs.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::collections::HashMap;
use std::process::Command;
use std::time::{Duration, Instant};

use fovea_shm::wire::{FrameHeader, STREAM_FFOV, STREAM_ROI};
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain, bin, subscribe};

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().expect("ip (Debian's iproute2)");
    assert!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Two network namespaces and the veth pair between them; removed on drop.
struct Link {
    a: String,
    b: String,
}

impl Link {
    fn new() -> Self {
        static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let id = (std::process::id() % 10_000) * 10 + n;
        let l = Self { a: format!("fovea-a-{id}"), b: format!("fovea-b-{id}") };
        let (va, vb) = (format!("fva{id}"), format!("fvb{id}"));
        ip(&["netns", "add", &l.a]);
        ip(&["netns", "add", &l.b]);
        ip(&[
            "link", "add", &va, "netns", &l.a, "type", "veth", "peer", "name", &vb, "netns", &l.b,
        ]);
        for (ns, dev, addr) in [(&l.a, &va, "10.231.7.1/24"), (&l.b, &vb, "10.231.7.2/24")] {
            ip(&["-n", ns, "addr", "add", addr, "dev", dev]);
            ip(&["-n", ns, "link", "set", dev, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        l
    }

    /// `argv` inside namespace `ns`.
    fn command(ns: &str, argv: &[&str]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).args(argv);
        c
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        for ns in [&self.a, &self.b] {
            Command::new("ip").args(["netns", "del", ns]).output().ok();
        }
    }
}

fn bridge(ns: &str, domain: &Domain, extra: &[&str]) -> Daemon {
    let fovea_bridge = bin("fovea-bridge");
    let config = domain.iceoryx2_config.to_str().unwrap().to_owned();
    let mut argv =
        vec![fovea_bridge.to_str().unwrap(), "--iceoryx2-config", &config, "--report", "1"];
    argv.extend_from_slice(extra);
    Daemon::from_command(Link::command(ns, &argv))
}

/// The PSNR every JPEG frame must reach at `--jpeg 85` (lowest measured over 60 frames of the
/// default mock scene: 27.9 dB; its boards and lines are sharp).
const JPEG_PSNR_FLOOR_DB: f64 = 26.0;

fn psnr(a: &[u8], b: &[u8], h: &FrameHeader) -> f64 {
    let row = h.width as usize * if h.pixel_format == u32::from_le_bytes(*b"GREY") { 1 } else { 3 };
    let mut se = 0.0f64;
    let mut n = 0usize;
    for (ra, rb) in a.chunks(h.stride as usize).zip(b.chunks(h.stride as usize)) {
        for (x, y) in ra[..row].iter().zip(&rb[..row]) {
            se += (f64::from(*x) - f64::from(*y)).powi(2);
        }
        n += row;
    }
    if se == 0.0 { f64::INFINITY } else { 10.0 * (255.0f64.powi(2) * n as f64 / se).log10() }
}

#[test]
fn frames_cross_the_link_bit_for_bit_with_their_headers() {
    across_the_link(None);
}

#[test]
fn jpeg_frames_cross_the_link_above_the_psnr_floor_with_their_headers() {
    across_the_link(Some(85));
}

fn across_the_link(jpeg: Option<u8>) {
    assert_eq!(
        fovea_shm::ownership::current_uid(),
        Some(0),
        "this test makes network namespaces: run the test command as root (the README's does)"
    );
    let link = Link::new();
    let (here, there) = (Domain::new(), Domain::new());
    let config = here.daemon_config(DEFAULT_BODY);
    let mut daemon = Daemon::from_command(Link::command(
        &link.a,
        &[bin("fovead").to_str().unwrap(), "--config", config.to_str().unwrap()],
    ));
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    let quality = jpeg.map(|q| q.to_string());
    let mut send_args = vec!["--listen", "tcp/10.231.7.1:7447"];
    if let Some(q) = &quality {
        send_args.extend(["--jpeg", q.as_str()]);
    }
    let mut sender = bridge(&link.a, &here, &send_args);
    let mut receiver = bridge(&link.b, &there, &["--to-shm", "--connect", "tcp/10.231.7.1:7447"]);
    sender.wait_for("subscribed to fovea/mock0/roi", Duration::from_secs(20));
    // `fovea composite` on the camera host: its stream crosses like the daemon's (raw run).
    let composite = jpeg.is_none().then(|| {
        std::process::Command::new(bin("fovea"))
            .args([
                "composite",
                "--camera",
                "mock0",
                "--duration",
                "8",
                "--width",
                "640",
                "--height",
                "360",
            ])
            .env("FOVEA_IOX2_CONFIG", &here.iceoryx2_config)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    });

    let camera = CameraName::new("mock0").unwrap();
    let shm_here = Shm::new("bridge_check_here", &here.shm_config()).unwrap();
    let shm_there = Shm::new("bridge_check_there", &there.shm_config()).unwrap();
    let start = Instant::now();
    let local = [Topic::Ffov, Topic::Roi].map(|t| shm_here.frame_subscriber(&camera, t).unwrap());
    let remote = [Topic::Ffov, Topic::Roi]
        .map(|t| subscribe("remote frames", start, || shm_there.frame_subscriber(&camera, t)));
    let remote_stats = subscribe("remote stats", start, || shm_there.stats_subscriber(&camera));

    // What the daemon published, by (stream, sequence); what arrived, compared against it.
    let mut sent: HashMap<(u32, u64), (FrameHeader, Vec<u8>)> = HashMap::new();
    let mut matched = [0usize; 2];
    let mut last = [0u64; 2];
    let mut pending: Vec<(FrameHeader, Vec<u8>)> = Vec::new();
    let mut min_psnr = f64::INFINITY;
    while matched.iter().any(|&m| m < 30) && start.elapsed() < Duration::from_secs(40) {
        let sources: Vec<&dyn fovea_shm::Listens> =
            local.iter().chain(remote.iter()).map(|s| s as &dyn fovea_shm::Listens).collect();
        fovea_shm::wait_any(&sources, Duration::from_millis(100)).unwrap();
        for s in &local {
            while let Some(f) = s.try_next().unwrap() {
                let (h, px) = f.parts();
                sent.insert((h.stream, h.sequence), (*h, px.to_vec()));
            }
        }
        for (i, s) in remote.iter().enumerate() {
            while let Some(f) = s.try_next().unwrap() {
                let (h, px) = f.parts();
                assert!(h.sequence > last[i], "remote sequence {} after {}", h.sequence, last[i]);
                last[i] = h.sequence;
                pending.push((*h, px.to_vec()));
            }
        }
        pending.retain(|(h, px)| match sent.get(&(h.stream, h.sequence)) {
            Some((sh, spx)) => {
                assert_eq!(h, sh, "header changed on the way");
                match jpeg {
                    None => assert!(px == spx, "pixels of {} {} changed", h.stream, h.sequence),
                    Some(_) => {
                        let db = psnr(px, spx, h);
                        min_psnr = min_psnr.min(db);
                        assert!(db > JPEG_PSNR_FLOOR_DB, "frame {} at {db:.1} dB", h.sequence);
                    }
                }
                matched[usize::from(h.stream == STREAM_ROI)] += 1;
                false
            }
            // Arrived before this test read it locally (or the local read lost it).
            None => h.sequence + 30 > last[usize::from(h.stream == STREAM_ROI)],
        });
        sent.retain(|&(_, seq), _| seq + 120 > last[0].max(last[1]));
    }
    assert!(matched.iter().all(|&m| m >= 30), "matched {matched:?} frames (ffov, roi)");
    println!("matched {matched:?} frames (ffov, roi), lowest PSNR {min_psnr:.1} dB");
    assert_eq!((STREAM_FFOV, STREAM_ROI), (1, 2));
    let stats = remote_stats.next(Duration::from_secs(5)).unwrap().expect("the daemon's stats");
    // The operator's tool works on the far side unchanged.
    let out = there.fovea(&["stat", "--camera", "mock0", "--duration", "1.5", "--json"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "remote fovea stat: {}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    for st in report["streams"].as_array().unwrap() {
        assert!(st["frames"].as_u64().unwrap() > 5, "remote fovea stat: {stdout}");
    }
    assert_eq!(report["daemon"]["state"], "streaming", "{stdout}");
    // ... and shows the remote bridge's own counters (fovea.BridgeStats.v1).
    assert_eq!(report["bridge"]["direction"], "to shared memory", "{stdout}");
    let carried = report["bridge"]["streams"].as_array().unwrap();
    let ffov = carried.iter().find(|s| s["stream"] == "ffov").expect("ffov in the bridge stats");
    assert!(ffov["samples"].as_u64().unwrap() > 30 && ffov["megabytes"].as_f64().unwrap() > 1.0);
    if let Some(mut composite) = composite {
        sender.wait_for("subscribed to fovea/mock0/composite", Duration::from_secs(20));
        let there_composite = subscribe("remote composite", start, || {
            shm_there.frame_subscriber(&camera, Topic::Composite)
        });
        let here_composite = shm_here.frame_subscriber(&camera, Topic::Composite).unwrap();
        // Both sides' composites by sequence (each side's queue keeps the latest two), then
        // every sequence seen on both sides must be the same bytes.
        let (mut mine, mut theirs): (HashMap<u64, Vec<u8>>, HashMap<u64, Vec<u8>>) =
            (HashMap::new(), HashMap::new());
        let until = Instant::now() + Duration::from_secs(3);
        while Instant::now() < until {
            fovea_shm::wait_any(&[&here_composite, &there_composite], Duration::from_millis(50))
                .unwrap();
            while let Some(f) = here_composite.try_next().unwrap() {
                mine.insert(f.header().sequence, f.pixels().to_vec());
            }
            while let Some(f) = there_composite.try_next().unwrap() {
                assert_eq!(f.header().stream, fovea_shm::wire::STREAM_COMPOSITE);
                theirs.insert(f.header().sequence, f.pixels().to_vec());
            }
        }
        let common: Vec<u64> = theirs.keys().filter(|k| mine.contains_key(k)).copied().collect();
        for seq in &common {
            assert!(mine[seq] == theirs[seq], "composite {seq} changed on the way");
        }
        assert!(
            common.len() >= 5,
            "{} composites seen on both sides ({} here, {} there)",
            common.len(),
            mine.len(),
            theirs.len()
        );
        composite.kill().ok();
        composite.wait().ok();
    }
    let run_id = sent.values().next().expect("frames seen here").0.run_id;
    assert!(stats.frames[0] > 0 && stats.run_id == run_id, "{stats:?}");

    for p in [&mut receiver, &mut sender] {
        p.signal("TERM");
        assert!(p.wait(Duration::from_secs(10)).success(), "{}", p.log());
    }
    let log = receiver.log();
    assert!(log.contains("republishing frames"), "{log}");
    for l in sender.log().lines().filter(|l| l.contains("to zenoh (final)")) {
        println!("{l}");
    }
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}
