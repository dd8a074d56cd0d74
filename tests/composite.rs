//! `fovea composite` against the running daemon: every composite frame carries the ROI of its
//! sequence pixel for pixel at its window, the upsampled FFoV elsewhere, and a header that says
//! what it is (issue 16, item 5).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fovea_scene::PixelRect;
use fovea_shm::wire::{STREAM_COMPOSITE, frame_flags};
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain, bin, default_scene, render_rgb, subscribe};

#[test]
fn composites_carry_the_roi_at_its_window_over_the_upsampled_ffov() {
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    let composite = Command::new(bin("fovea"))
        .args(["composite", "--camera", "mock0", "--duration", "3"])
        .env("FOVEA_IOX2_CONFIG", &domain.iceoryx2_config)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let shm = Shm::new("composite_check", &domain.shm_config()).unwrap();
    let camera = CameraName::new("mock0").unwrap();
    let start = Instant::now();
    let sub = subscribe("composite", start, || shm.frame_subscriber(&camera, Topic::Composite));
    let scene = default_scene();
    let (mut checked, mut last_seq, mut last_index) = (0, 0, 0);
    while checked < 12 && start.elapsed() < Duration::from_secs(20) {
        let Some(f) = sub.next(Duration::from_millis(200)).unwrap() else { continue };
        let (h, px) = f.parts();
        assert_eq!(h.stream, STREAM_COMPOSITE);
        assert_ne!(h.flags & frame_flags::COMPOSITE, 0, "{h:?}");
        // The default size: the sensor at the ROI's scale (1: full resolution).
        assert_eq!((h.width, h.height, h.stride), (1920, 1080, 1920 * 3));
        assert!(h.sequence > last_seq && h.publish_index > last_index, "{h:?}");
        assert!(h.run_id > 0);
        (last_seq, last_index) = (h.sequence, h.publish_index);
        if h.flags & frame_flags::COMPOSITE_NO_ROI != 0 {
            continue;
        }
        assert!((h.budget_fraction - 0.125).abs() < 1e-3, "FFoV + ROI: {}", h.budget_fraction);
        let w = PixelRect::new(h.roi.x, h.roi.y, h.roi.width, h.roi.height);
        assert_eq!((w.width, w.height), (480, 270));
        // Inside the window: the ROI of that sequence, exactly the renderer's pixels.
        let roi = render_rgb(&scene, h.driver_sequence, w, w.width, w.height);
        for r in 0..w.height as usize {
            let at = (w.y as usize + r) * h.stride as usize + w.x as usize * 3;
            let row = w.width as usize * 3;
            assert!(
                px[at..at + row] == roi[r * row..(r + 1) * row],
                "composite {}: ROI row {r} differs",
                h.sequence
            );
        }
        // Outside: the FFoV (480x270 of the whole sensor) upsampled 4x; each composite pixel
        // is close to the FFoV pixel it falls in.
        let ffov =
            render_rgb(&scene, h.driver_sequence, PixelRect::new(0, 0, 1920, 1080), 480, 270);
        let (mut sum, mut n) = (0u64, 0u64);
        for y in (0..1080usize).step_by(7) {
            for x in (0..1920usize).step_by(5) {
                let inside = (w.x as usize..(w.x + w.width) as usize).contains(&x)
                    && (w.y as usize..(w.y + w.height) as usize).contains(&y);
                if inside {
                    continue;
                }
                for c in 0..3 {
                    let got = px[y * 1920 * 3 + x * 3 + c];
                    let src = ffov[(y / 4) * 480 * 3 + (x / 4) * 3 + c];
                    sum += u64::from(got.abs_diff(src));
                    n += 1;
                }
            }
        }
        let mean = sum as f64 / n as f64;
        println!("composite {}: window {w:?}, mean difference to the FFoV {mean:.2}", h.sequence);
        assert!(mean < 6.0, "composite {}: mean difference to the FFoV {mean:.2}", h.sequence);
        checked += 1;
    }
    assert!(checked >= 12, "only {checked} composites with an ROI");
    // It stops by itself after its --duration, with a last report.
    let out = composite.wait_with_output().unwrap();
    assert!(out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("fovea/mock0/composite"), "{stderr}");
    // Its own count: nearly every FFoV found its ROI (each frame of the default mode has one).
    let last = stderr.lines().rev().find(|l| l.contains(" published (")).unwrap_or_default();
    let num = |after: &str| -> u64 {
        let i = last.find(after).map_or(0, |i| i + after.len());
        last[i..].chars().take_while(char::is_ascii_digit).collect::<String>().parse().unwrap_or(0)
    };
    let (published, without) = (num("composite: "), num("published ("));
    assert!(published >= 12 && without * 10 <= published, "{last}");
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}
