//! The policy-based daemon as shipped (`configs/default.toml`: the committed YOLO-11n model on
//! the FFoV, the tracker, the `largest` policy) in its own process, watched by a client over
//! shared memory: detections match the mock scene's ground truth, tracks keep their ids, plans
//! target tracked objects, ROI frames are read where their plan said, and the statistics and
//! `fovea stat` / `fovea snapshot` show the detector.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::time::{Duration, Instant};

use fovea_shm::{CameraName, DetectionsMsg, RoiPlan, Shm, Stats, Topic, TracksMsg};
use fovea_system_tests::{Daemon, Domain, default_scene, subscribe};

/// The training labels' smallest box side, 12 FFoV pixels, in sensor pixels (the mock's
/// 1920-wide sensor read into the default 480-wide FFoV).
const MIN_BOX_SENSOR: f32 = 12.0 * 1920.0 / 480.0;

/// The shipped default configuration, with this test's iceoryx2 domain and the model path
/// made absolute (the file is written elsewhere).
fn shipped_config(domain: &Domain) -> std::path::PathBuf {
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let text = std::fs::read_to_string(configs.join("default.toml")).unwrap();
    let model_line = text
        .lines()
        .find(|l| l.trim_start().starts_with("model"))
        .expect("configs/default.toml names a detector model");
    let rel = model_line.split('"').nth(1).unwrap();
    let model = configs.join(rel).canonicalize().unwrap();
    let body = text
        .replace(rel, &model.display().to_string())
        // The test appends its own [services] table.
        .replace("[services]\nmax-subscribers = 8\n", "")
        .replace("print = true", "print = false");
    domain.daemon_config(&body)
}

fn iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union <= 0.0 { 0.0 } else { inter / union }
}

#[test]
fn the_shipped_daemon_detects_tracks_and_plans_on_objects() {
    let domain = Domain::new();
    let config = shipped_config(&domain);
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(60));

    let shm = Shm::new("saliency_client", &domain.shm_config()).unwrap();
    let cam = CameraName::new("mock0").unwrap();
    let start = Instant::now();
    let dets = subscribe("detections", start, || shm.detections_subscriber(&cam));
    let tracks = subscribe("tracks", start, || shm.tracks_subscriber(&cam));
    let plans = subscribe("plans", start, || shm.plan_subscriber(&cam));
    let stats = subscribe("stats", start, || shm.stats_subscriber(&cam));
    let roi = subscribe("roi", start, || shm.frame_subscriber(&cam, Topic::Roi));

    let mut det_msgs: Vec<DetectionsMsg> = Vec::new();
    let mut track_msgs: Vec<TracksMsg> = Vec::new();
    let mut plan_msgs: BTreeMap<u64, RoiPlan> = BTreeMap::new();
    let mut last_stats: Option<Stats> = None;
    let mut roi_headers = Vec::new();
    let mut seq_offset: Option<i64> = None;
    while start.elapsed() < Duration::from_secs(8) {
        while let Some(m) = dets.next(Duration::ZERO).unwrap() {
            det_msgs.push(m);
        }
        while let Some(m) = tracks.next(Duration::ZERO).unwrap() {
            track_msgs.push(m);
        }
        while let Some(p) = plans.next(Duration::ZERO).unwrap() {
            plan_msgs.insert(p.plan_id, p);
        }
        while let Some(s) = stats.next(Duration::ZERO).unwrap() {
            last_stats = Some(s);
        }
        if let Some(f) = roi.next(Duration::from_millis(20)).unwrap() {
            let h = *f.header();
            seq_offset = Some(h.driver_sequence as i64 - h.sequence as i64);
            roi_headers.push(h);
        }
    }
    let offset = seq_offset.expect("ROI frames arrive");

    // Detections: sequences increase, boxes are where the scene's objects are.
    assert!(det_msgs.len() >= 10, "only {} detection messages in 8 s", det_msgs.len());
    assert!(det_msgs.windows(2).all(|w| w[1].sequence > w[0].sequence));
    let scene = default_scene();
    let mut gt = Vec::new();
    let (mut confident, mut matched, mut players, mut players_found) = (0, 0, 0, 0);
    for m in &det_msgs {
        assert!(m.inference_ns > 0);
        scene.ground_truth((m.sequence as i64 + offset) as u64, &mut gt);
        let boxes: Vec<(u32, [f32; 4])> = gt
            .iter()
            .map(|g| {
                let class = g.class as u32;
                // Grown around its centre as the training labels are (`--min-box 12` FFoV
                // pixels): the detector boxes a 3-pixel object as a 12-pixel one.
                let (cx, cy) = (g.bbox.x + g.bbox.w / 2.0, g.bbox.y + g.bbox.h / 2.0);
                let (w, h) = (g.bbox.w.max(MIN_BOX_SENSOR), g.bbox.h.max(MIN_BOX_SENSOR));
                (class, [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0])
            })
            .collect();
        let found: Vec<[f32; 4]> =
            m.detections[..m.count as usize].iter().map(|d| [d.x1, d.y1, d.x2, d.y2]).collect();
        for d in &m.detections[..m.count as usize] {
            if d.score >= 0.5 {
                confident += 1;
                let b = [d.x1, d.y1, d.x2, d.y2];
                if boxes.iter().any(|(_, g)| iou(b, *g) >= 0.5) {
                    matched += 1;
                }
            }
        }
        for (class, g) in &boxes {
            // Players fully on the sensor: the class the FFoV shows best.
            if *class == fovea_scene::ObjectClass::Player as u32
                && g[0] >= 0.0
                && g[1] >= 0.0
                && g[2] <= 1920.0
                && g[3] <= 1080.0
            {
                players += 1;
                if found.iter().any(|f| iou(*f, *g) >= 0.5) {
                    players_found += 1;
                }
            }
        }
    }
    assert!(confident > 0, "no confident detections");
    let precision = f64::from(matched) / f64::from(confident);
    let recall = f64::from(players_found) / f64::from(players.max(1));
    assert!(precision >= 0.8, "precision of confident detections {precision:.2}");
    assert!(recall >= 0.6, "player recall {recall:.2}");

    // Tracks: confirmed tracks persist over frames with the same id. A track's class is the
    // majority of its detections' classes, and this detector sometimes calls the referee a
    // player, so a class may still change, but rarely.
    assert!(!track_msgs.is_empty());
    let mut seen: HashMap<u64, (u32, usize)> = HashMap::new();
    let (mut observations, mut changes) = (0usize, 0usize);
    for m in &track_msgs {
        for t in &m.tracks[..m.count as usize] {
            let e = seen.entry(t.id).or_insert((t.class, 0));
            if e.0 != t.class {
                changes += 1;
                e.0 = t.class;
            }
            e.1 += 1;
            observations += 1;
        }
    }
    assert!(changes * 20 <= observations, "{changes} class changes in {observations}");
    assert!(seen.values().any(|(_, n)| *n >= 10), "no track lived 10 frames: {seen:?}");

    // Plans: by the largest-object policy, their windows on tracked objects.
    assert!(plan_msgs.len() >= 3, "{} plans", plan_msgs.len());
    let on_objects = plan_msgs
        .values()
        .filter(|p| p.policy == 3 && p.entries[0].object_id != 0)
        .filter(|p| seen.contains_key(&u64::from(p.entries[0].object_id)))
        .count();
    assert!(on_objects >= 2, "{on_objects} plans target a tracked object");
    for p in plan_msgs.values() {
        assert!(p.count >= 1 && p.count <= 16);
        for e in &p.entries[..p.count as usize] {
            assert!(e.target_sequence > p.source_sequence);
            assert_eq!((e.rect.width, e.rect.height), (480, 270));
        }
    }

    // ROI frames: each read where its plan said for that sequence.
    // A frame past the end of its plan (the next plan was late) holds the previous window.
    let mut checked = 0;
    for (i, h) in roi_headers.iter().enumerate() {
        if h.flags & fovea_shm::wire::frame_flags::ROI_HELD != 0 {
            if let Some(prev) = i.checked_sub(1).map(|j| &roi_headers[j])
                && prev.sequence + 1 == h.sequence
            {
                assert_eq!(h.roi, prev.roi, "held frame {} moved the ROI", h.sequence);
            }
            continue;
        }
        if let Some(p) = plan_msgs.get(&h.plan_id) {
            let e = p.entries[..p.count as usize]
                .iter()
                .find(|e| e.target_sequence == h.sequence)
                .expect("the frame's plan has an entry for it");
            assert_eq!(h.roi, e.rect, "frame {}", h.sequence);
            assert_eq!(h.plan_source_sequence, p.source_sequence);
            checked += 1;
        }
    }
    assert!(checked >= 10, "{checked} ROI frames checked against their plans");

    // Statistics carry the detector's time.
    let s = last_stats.expect("stats");
    assert!(s.inference_p50_ns > 0 && s.inference_p99_ns >= s.inference_p50_ns);
    assert!(s.detected_frames > 0);

    // The CLI shows them.
    let out = domain.fovea(&["stat", "--duration", "2.5"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("detector p50"), "{text}");
    assert!(text.contains("control delay"), "{text}");
    assert!(text.contains(" fr"), "a control delay in frames: {text}");
    let snap = tempfile::tempdir().unwrap();
    let out = domain.fovea(&["snapshot", "--out", snap.path().to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(snap.path().join("snapshot.json")).unwrap()).unwrap();
    assert!(!json["detections"].as_array().unwrap().is_empty(), "{json}");
    assert!(json["tracks"].is_array(), "{json}");
    // Everything drawn was computed from the frame it is drawn on.
    let seq = json["sequence"].as_u64().expect("snapshot.json names its sequence");
    for f in json["frames"].as_array().unwrap() {
        assert_eq!(f["sequence"].as_u64(), Some(seq), "{json}");
    }
    assert_eq!(json["detections_sequence"].as_u64(), Some(seq), "{json}");
    assert_eq!(json["tracks_sequence"].as_u64(), Some(seq), "{json}");
    // ... so the confident boxes lie on the scene's objects of that frame.
    scene.ground_truth((seq as i64 + offset) as u64, &mut gt);
    let (mut confident, mut on_object) = (0, 0);
    for d in json["detections"].as_array().unwrap() {
        if d["score"].as_f64().unwrap() < 0.5 {
            continue;
        }
        let b: Vec<f32> =
            d["box"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
        confident += 1;
        let hit = gt.iter().any(|g| {
            let (cx, cy) = (g.bbox.x + g.bbox.w / 2.0, g.bbox.y + g.bbox.h / 2.0);
            let (w, h) = (g.bbox.w.max(MIN_BOX_SENSOR), g.bbox.h.max(MIN_BOX_SENSOR));
            iou([b[0], b[1], b[2], b[3]], [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0])
                >= 0.5
        });
        on_object += usize::from(hit);
    }
    assert!(confident > 0, "{json}");
    assert!(
        on_object * 10 >= confident * 8,
        "{on_object} of {confident} confident snapshot boxes on an object of frame {seq}"
    );

    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}
