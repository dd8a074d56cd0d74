//! fovead on the mock sensor and the fovea CLI as separate processes: rising sequences whose
//! every gap the daemon counted as a lost sensor frame (none lost by the client), applied ROIs
//! equal to the plans, pixels equal to the renderer's.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;

use fovea_scene::PixelRect;
use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain, default_scene, read_png, render_rgb};
use serde_json::Value;

fn u(v: &Value, k: &str) -> u64 {
    v[k].as_u64().unwrap_or_else(|| panic!("{k} missing in {v}"))
}

fn window(v: &Value) -> PixelRect {
    PixelRect::new(
        u(v, "roi_x") as u32,
        u(v, "roi_y") as u32,
        u(v, "roi_width") as u32,
        u(v, "roi_height") as u32,
    )
}

fn check_pixels(dir: &Path, h: &Value) {
    let scene = default_scene();
    let (w, ht, ch, px) = read_png(&dir.join(h["file"].as_str().unwrap()));
    assert_eq!((w, ht, ch), (u(h, "width") as u32, u(h, "height") as u32, 3));
    let expect = render_rgb(&scene, u(h, "driver_sequence"), window(h), w, ht);
    assert!(px == expect, "pixels of {} differ from the renderer's", h["file"]);
}

#[test]
fn daemon_and_client_processes_stream_the_planned_rendered_frames() {
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));

    // A client in another process records 90 frames of each stream.
    let out = domain.dir.path().join("rec");
    let rec = domain.fovea(&[
        "record",
        "--frames",
        "90",
        "--out",
        out.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert!(rec.status.success(), "fovea record failed: {}", String::from_utf8_lossy(&rec.stderr));
    let headers: Vec<Value> =
        serde_json::from_slice(&std::fs::read(out.join("headers.json")).unwrap()).unwrap();
    let plans: Vec<Value> =
        serde_json::from_slice(&std::fs::read(out.join("plans.json")).unwrap()).unwrap();
    let plans: HashMap<u64, &Value> = plans.iter().map(|p| (u(p, "plan_id"), p)).collect();

    let rec_log = String::from_utf8_lossy(&rec.stderr);
    assert!(!rec_log.contains("PNG writing fell behind"), "the recorder dropped frames: {rec_log}");
    // Sequences rise; a gap is a sensor frame the daemon lost (a late frame on a loaded
    // machine), which it must count (checked against its stats below). The client loses none.
    let mut missing = [0u64; 2];
    for (stream, missed) in ["ffov", "roi"].into_iter().zip(missing.iter_mut()) {
        let frames: Vec<&Value> = headers.iter().filter(|h| h["stream"] == stream).collect();
        assert_eq!(frames.len(), 90, "{stream}");
        for pair in frames.windows(2) {
            let (a, b) = (u(pair[0], "sequence"), u(pair[1], "sequence"));
            assert!(b > a, "{stream}: sequence {a} then {b}");
            *missed += b - a - 1;
        }
        for h in &frames {
            assert_eq!((u(h, "sensor_width"), u(h, "sensor_height")), (1920, 1080));
            assert_eq!((u(h, "width"), u(h, "height")), (480, 270));
            assert_eq!(h["pixel_format"], "RGB3");
            assert!(u(h, "receive_timestamp_ns") >= u(h, "capture_timestamp_ns"));
            check_pixels(&out, h);
        }
    }
    let ffov_windows: Vec<PixelRect> =
        headers.iter().filter(|h| h["stream"] == "ffov").map(window).collect();
    assert!(ffov_windows.iter().all(|w| *w == PixelRect::new(0, 0, 1920, 1080)));

    // Every ROI frame was read out where the plan that commanded it said.
    let mut checked = 0;
    let mut distinct_windows = std::collections::HashSet::new();
    for h in headers.iter().filter(|h| h["stream"] == "roi") {
        let plan_id = u(h, "plan_id");
        if plan_id == 0 {
            continue; // before the first plan: the sensor's default ROI
        }
        let plan = plans
            .get(&plan_id)
            .unwrap_or_else(|| panic!("plan {plan_id} of frame {} not recorded", h["sequence"]));
        assert_eq!(u(h, "plan_source_sequence"), u(plan, "source_sequence"));
        let seq = u(h, "sequence");
        let entry = plan["entries"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| u(e, "target_sequence") == seq)
            .unwrap_or_else(|| panic!("plan {plan_id} has no entry for frame {seq}"));
        let planned = PixelRect::new(
            u(entry, "x") as u32,
            u(entry, "y") as u32,
            u(entry, "width") as u32,
            u(entry, "height") as u32,
        );
        assert_eq!(window(h), planned, "frame {seq}");
        assert!(seq > u(plan, "source_sequence"), "a plan commands only later frames");
        distinct_windows.insert(planned);
        checked += 1;
    }
    assert!(checked >= 85, "only {checked} ROI frames carried a plan");
    assert!(distinct_windows.len() > 10, "the scripted ROI should move");

    // The other client commands, against the same running daemon.
    let list = domain.fovea(&["list", "--json"]);
    assert!(list.status.success(), "{}", String::from_utf8_lossy(&list.stderr));
    let rows: Vec<Value> = serde_json::from_slice(&list.stdout).unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["service"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["fovea/mock0/ffov", "fovea/mock0/plan", "fovea/mock0/roi", "fovea/mock0/stats"]
    );
    assert!(rows.iter().all(|r| u(r, "publishers") == 1));
    assert_eq!(rows[0]["header_type"], "fovea.FrameHeader.v1");

    let stat = domain.fovea(&["stat", "--duration", "2", "--json"]);
    assert!(stat.status.success(), "{}", String::from_utf8_lossy(&stat.stderr));
    let last: Value =
        serde_json::from_str(String::from_utf8_lossy(&stat.stdout).lines().last().unwrap())
            .unwrap();
    for s in last["streams"].as_array().unwrap() {
        assert!(u(s, "frames") >= 40, "{s}");
        assert!(s["latency_p99_ms"].as_f64().unwrap() < 1000.0, "{s}");
    }
    assert!(u(&last["streams"][1], "control_delay_max_frames") >= 1);
    assert_eq!(last["daemon"]["state"], "streaming");
    let d = &last["daemon"];
    let lost = u(d, "dropped") + u(d, "corrupt") + u(d, "timeouts");
    assert!(
        missing[0] <= lost && missing[1] <= lost && missing[0] < 45,
        "sequences missing from the recording (FFoV {}, ROI {}) that the daemon did not count as lost ({lost}): {d}",
        missing[0],
        missing[1]
    );

    let snap = domain.dir.path().join("snap");
    let s = domain.fovea(&["snapshot", "--out", snap.to_str().unwrap()]);
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let doc: Value =
        serde_json::from_slice(&std::fs::read(snap.join("snapshot.json")).unwrap()).unwrap();
    let pair = doc["frames"].as_array().unwrap();
    assert_eq!(u(&pair[0], "sequence"), u(&pair[1], "sequence"));
    check_pixels(&snap, &pair[1]);
    let (w, h, ch, _) = read_png(&snap.join("ffov.png"));
    assert_eq!((w, h, ch), (480, 270, 3));

    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "fovead exit {status}:\n{log}");
    assert!(log.contains("stopped"), "{log}");
    assert!(!log.contains("ERROR"), "{log}");
}
