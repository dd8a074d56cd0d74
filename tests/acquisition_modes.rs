//! The naive baselines as acquisition modes of the real daemon and sensor, at the default
//! budget of 1/8: spatial downsampling (only a larger FFoV) and temporal downsampling (the whole
//! sensor at full resolution every 8th frame).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::{Duration, Instant};

use fovea_scene::PixelRect;
use fovea_shm::{CameraName, Shm, ShmError, Topic};
use fovea_system_tests::{Daemon, Domain, default_scene, render_rgb};

fn frames(domain: &Domain, topic: Topic, n: usize) -> Vec<(fovea_shm::FrameHeader, Vec<u8>)> {
    let shm = Shm::new("modes_client", &domain.shm_config()).unwrap();
    let cam = CameraName::new("mock0").unwrap();
    let start = Instant::now();
    let sub = loop {
        match shm.frame_subscriber(&cam, topic) {
            Ok(s) => break s,
            Err(ShmError::NotFound { .. }) if start.elapsed() < Duration::from_secs(20) => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => panic!("{e}"),
        }
    };
    let mut out = Vec::new();
    while out.len() < n {
        assert!(start.elapsed() < Duration::from_secs(30), "frames stopped");
        if let Some(f) = sub.next(Duration::from_millis(200)).unwrap() {
            let (h, px) = f.parts();
            out.push((*h, px.to_vec()));
        }
    }
    out
}

#[test]
fn spatial_downsampling_reads_only_a_larger_ffov() {
    let domain = Domain::new();
    let config = domain.daemon_config(
        "[streams]\nmode = \"spatial\"\nffov-scale = 0.35355\npixel-budget = 0.125\n",
    );
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    let got = frames(&domain, Topic::Ffov, 5);
    let scene = default_scene();
    for (h, px) in &got {
        assert_eq!((h.width, h.height), (679, 382));
        assert!((h.budget_fraction - 0.125).abs() < 0.001, "{}", h.budget_fraction);
        let expect =
            render_rgb(&scene, h.driver_sequence, PixelRect::new(0, 0, 1920, 1080), 679, 382);
        assert!(*px == expect);
    }
    let shm = Shm::new("modes_probe", &domain.shm_config()).unwrap();
    assert!(matches!(
        shm.frame_subscriber(&CameraName::new("mock0").unwrap(), Topic::Roi),
        Err(ShmError::NotFound { .. })
    ));
    // The operator's view leaves the ROI out instead of failing on it.
    let out = domain.fovea(&["stat", "--camera", "mock0", "--duration", "1.5", "--json"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "fovea stat: {}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let streams = report["streams"].as_array().unwrap();
    assert_eq!(streams.len(), 1, "{stdout}");
    assert_eq!(streams[0]["stream"], "ffov");
    assert!(streams[0]["frames"].as_u64().unwrap() > 5, "{stdout}");
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}

#[test]
fn temporal_downsampling_reads_the_whole_sensor_every_kth_frame() {
    let domain = Domain::new();
    let config = domain.daemon_config(
        "[streams]\nmode = \"temporal\"\ntemporal-period = 8\npixel-budget = 0.125\n",
    );
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    let got = frames(&domain, Topic::Roi, 6);
    let scene = default_scene();
    // One full frame every 8 frames: each 8 after the last, or a multiple of 8 where full
    // frames between were lost (a 1080p frame takes the mock several frame periods to render
    // on this 2-core machine), every one of which the daemon must count (below).
    let steps: Vec<u64> = got.windows(2).map(|w| w[1].0.sequence - w[0].0.sequence).collect();
    assert!(steps.iter().all(|s| *s > 0 && s % 8 == 0), "full frames {steps:?} apart");
    let missing: u64 = steps.iter().map(|s| s / 8 - 1).sum();
    // A stats line (one a second) written after the last of these frames.
    std::thread::sleep(Duration::from_millis(1500));
    for (h, px) in &got {
        assert_eq!(h.sequence % 8, 0);
        assert_eq!((h.width, h.height, h.roi.width, h.roi.height), (1920, 1080, 1920, 1080));
        let expect =
            render_rgb(&scene, h.driver_sequence, PixelRect::new(0, 0, 1920, 1080), 1920, 1080);
        assert!(*px == expect);
    }
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
    assert!(!log.contains("ERROR"), "{log}");
    // The stats line's count of sensor frames lost (its last one, written at shutdown).
    let dropped: u64 = log
        .rsplit_once("| dropped ")
        .and_then(|(_, rest)| rest.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("no dropped count in the daemon's log:\n{log}"));
    assert!(missing <= dropped, "{missing} full frames missing, the daemon counted {dropped} lost");
}
