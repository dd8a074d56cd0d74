//! `fovea-bridge --ros2` (issue 16, item 4): the frames as ROS 2 `sensor_msgs/msg/Image` and
//! each ROI frame's window as `sensor_msgs/msg/RegionOfInterest`, the way rmw_zenoh publishes
//! them. A Python subscriber that shares no code with fovea (`tests/tools/ros2_check.py`:
//! `eclipse-zenoh` receives, `rosbags` decodes the CDR and recomputes the type hashes, zenoh's
//! own deserialiser reads the attachments) decodes every sample; this test compares each field
//! with the frames the daemon published in shared memory. Loopback only.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::collections::HashMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fovea_shm::wire::{FrameHeader, STREAM_FFOV, STREAM_ROI};
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain, bin, python_tools, subscribe};
use serde_json::Value;

const SAMPLES: usize = 30;
const FFOV: &str = "/fovea/mock0/ffov/image_raw";
const ROI: &str = "/fovea/mock0/roi/image_raw";
const WINDOW: &str = "/fovea/mock0/roi/window";

/// CLOCK_MONOTONIC nanoseconds, the clock of every frame header.
fn monotonic_ns() -> i128 {
    i128::from(fovea_drivers::clock::monotonic_ns())
}

/// CLOCK_REALTIME nanoseconds, the clock of ROS 2 stamps.
fn realtime_ns() -> i128 {
    let since_epoch = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap();
    since_epoch.as_nanos() as i128
}

#[test]
fn ros2_images_and_windows_decode_independently_and_match_the_daemons_frames() {
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    let python = python_tools();

    // Every frame the daemon publishes from now on, by stream and pixel checksum.
    let shm = Shm::new("ros2_test", &domain.shm_config()).unwrap();
    let cam = CameraName::new("mock0").unwrap();
    let start = Instant::now();
    let ffov = subscribe("ffov", start, || shm.frame_subscriber(&cam, Topic::Ffov));
    let roi = subscribe("roi", start, || shm.frame_subscriber(&cam, Topic::Roi));

    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    drop(listener);
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut cmd = Command::new(bin("fovea-bridge"));
    cmd.args(["--camera", "mock0", "--listen", &endpoint, "--ros2", "--report", "1"])
        .arg("--iceoryx2-config")
        .arg(&domain.iceoryx2_config);
    let mut bridge = Daemon::from_command(cmd);
    bridge.wait_for("ROS 2 publisher", Duration::from_secs(30));

    let out = domain.dir.path().join("ros2.json");
    let mut check = Command::new(&python)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tools/ros2_check.py"))
        .args(["--connect", &endpoint, "--domain", "0", "--samples", &SAMPLES.to_string()])
        .args(["--topics", &format!("{FFOV},{ROI},{WINDOW}"), "--timeout", "60"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut seen: HashMap<(u32, u32), Vec<FrameHeader>> = HashMap::new();
    let offset = realtime_ns() - monotonic_ns();
    let status = loop {
        for sub in [&ffov, &roi] {
            while let Some(f) = sub.try_next().unwrap() {
                let (h, px) = f.parts();
                seen.entry((h.stream, crc32fast::hash(px))).or_default().push(*h);
            }
        }
        if let Some(s) = check.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "ros2_check.py still running");
        std::thread::sleep(Duration::from_millis(5));
    };
    let py_out = check.wait_with_output().unwrap();
    let py_log = format!(
        "{}{}",
        String::from_utf8_lossy(&py_out.stdout),
        String::from_utf8_lossy(&py_out.stderr)
    );
    assert!(status.success(), "ros2_check.py: {py_log}\nbridge: {}", bridge.log());
    let report: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let (status, log) = bridge.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
    assert_eq!(report["unexpected"].as_array().unwrap().len(), 0, "{}", report["unexpected"]);

    let rows = |topic: &str| -> Vec<Value> { report["topics"][topic].as_array().unwrap().clone() };
    let mut gids = Vec::new();
    for topic in [FFOV, ROI, WINDOW] {
        let rows = rows(topic);
        assert_eq!(rows.len(), SAMPLES, "{topic}");
        let mut last_seq = 0;
        for r in &rows {
            assert_eq!(r["hash_matches"], true, "{topic}: the key's type hash is not rosbags' {r}");
            assert_eq!(r["encapsulation"], "00010000", "{topic}: {r}");
            assert_eq!(r["reserialized_equal"], true, "{topic}: rosbags writes other bytes: {r}");
            let a = &r["attachment"];
            assert_eq!(a["len"], 33, "{topic}: {r}");
            let seq = a["sequence"].as_i64().unwrap();
            assert!(seq > last_seq, "{topic}: sequence {seq} after {last_seq}");
            last_seq = seq;
            let sent = a["timestamp_ns"].as_i64().unwrap() as i128;
            assert!((realtime_ns() - sent).abs() < 120_000_000_000, "{topic}: sent at {sent}");
            gids.push((topic, a["gid"].as_str().unwrap().to_owned()));
        }
    }
    gids.dedup();
    assert_eq!(gids.len(), 3, "one GID per publisher, all different: {gids:?}");
    assert_eq!(gids.iter().map(|g| &g.1).collect::<std::collections::HashSet<_>>().len(), 3);

    // Each image is a frame the daemon published, field by field.
    let mut roi_by_seq = HashMap::new();
    for (topic, stream) in [(FFOV, STREAM_FFOV), (ROI, STREAM_ROI)] {
        for r in rows(topic) {
            let crc = r["data_crc32"].as_u64().unwrap() as u32;
            let h = seen
                .get(&(stream, crc))
                .and_then(|v| v.first())
                .unwrap_or_else(|| panic!("{topic}: an image that is no frame of the daemon: {r}"));
            assert_eq!(r["width"], h.width, "{topic}");
            assert_eq!(r["height"], h.height, "{topic}");
            assert_eq!(r["step"], h.stride, "{topic}");
            assert_eq!(r["data_len"], u64::from(h.stride * h.height), "{topic}");
            assert_eq!(r["encoding"], "rgb8", "{topic}");
            assert_eq!(r["is_bigendian"], 0, "{topic}");
            assert_eq!(r["frame_id"], "mock0", "{topic}");
            let stamp = r["sec"].as_i64().unwrap() as i128 * 1_000_000_000
                + r["nanosec"].as_i64().unwrap() as i128;
            // The stamp is the capture time on CLOCK_REALTIME.
            let err = stamp - (h.capture_timestamp_ns as i128 + offset);
            assert!(err.abs() < 50_000_000, "{topic}: stamp off by {err} ns");
            if stream == STREAM_ROI {
                roi_by_seq.insert(r["attachment"]["sequence"].as_i64().unwrap(), *h);
            }
        }
    }
    // Window n belongs to ROI image n (both publishers count from 1, once per ROI frame).
    let mut paired = 0;
    for w in rows(WINDOW) {
        let Some(h) = roi_by_seq.get(&w["attachment"]["sequence"].as_i64().unwrap()) else {
            continue;
        };
        paired += 1;
        assert_eq!(w["x_offset"], h.roi.x, "{w}");
        assert_eq!(w["y_offset"], h.roi.y, "{w}");
        assert_eq!(w["width"], h.roi.width, "{w}");
        assert_eq!(w["height"], h.roi.height, "{w}");
        assert_eq!(w["do_rectify"], false, "{w}");
    }
    // All but the first or last (the subscription may start between a window and its image)
    // and one more a busy machine may drop (congestion control Drop).
    assert!(paired + 2 >= SAMPLES, "only {paired} of {SAMPLES} windows matched an ROI image");

    // The graph: the node and its four publishers as liveliness tokens.
    let tokens: Vec<String> = report["tokens"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap().to_owned())
        .collect();
    let node: Vec<&String> = tokens.iter().filter(|t| t.contains("/NN/")).collect();
    assert_eq!(node.len(), 1, "{tokens:?}");
    assert!(node[0].ends_with("/0/0/NN/%/%fovea/fovea_bridge_mock0"), "{tokens:?}");
    for (topic, ty) in [
        ("%fovea%mock0%ffov%image_raw", "sensor_msgs::msg::dds_::Image_"),
        ("%fovea%mock0%roi%image_raw", "sensor_msgs::msg::dds_::Image_"),
        ("%fovea%mock0%composite%image_raw", "sensor_msgs::msg::dds_::Image_"),
        ("%fovea%mock0%roi%window", "sensor_msgs::msg::dds_::RegionOfInterest_"),
    ] {
        let want = format!("/MP/%/%fovea/fovea_bridge_mock0/{topic}/{ty}/RIHS01_");
        assert!(tokens.iter().any(|t| t.contains(&want)), "no {want} in {tokens:?}");
    }
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}
