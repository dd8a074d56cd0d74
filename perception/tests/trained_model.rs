//! The committed, trained saliency models (`models/detector/`) on frames the renderer makes for
//! scenes that were not in the training set: the detector finds the objects where the ground
//! truth says they are, with the right class, in the FFoV (broadcast and static soccer, road);
//! the OBB variant finds the text. The detector is trained on, and run on, the FFoV only: the
//! downstream perception that reads full-resolution pixels is the correlation tracker and the
//! text reader, not this model.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::PathBuf;

use fovea_perception::detector::{
    DetectorConfig, FrameFormat, FrameView, YoloDetector, YoloVariant,
};
use fovea_perception::{BBox, Detection, NmsMode};
use fovea_scene::{
    CameraMotion, GroundTruth, ImageMut, ObjectClass, PixelRect, Scene, SceneConfig, SceneKind,
};

fn model(name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/detector").join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A scene seed the training set never used (its scenes have 64-bit hashed seeds): a
/// broadcast-camera soccer scene, a static one, or a drive down a street.
fn held_out_scene(seed: u64, kind: SceneKind, camera: CameraMotion) -> Scene {
    Scene::new(SceneConfig {
        seed,
        kind,
        camera,
        players: 12,
        text_patches: 6,
        ..SceneConfig::default()
    })
    .unwrap()
}

const BROADCAST: (SceneKind, CameraMotion) = (SceneKind::Soccer, CameraMotion::Broadcast);
const STATIC: (SceneKind, CameraMotion) = (SceneKind::Soccer, CameraMotion::Static);
const ROAD: (SceneKind, CameraMotion) = (SceneKind::Road, CameraMotion::Static);

/// Held-out frames: (seed, frame, kind and camera).
const FRAMES: [(u64, u64, (SceneKind, CameraMotion)); 12] = [
    (7, 0, BROADCAST),
    (7, 150, BROADCAST),
    (11, 90, BROADCAST),
    (13, 240, BROADCAST),
    (17, 77, BROADCAST),
    (19, 200, BROADCAST),
    (23, 40, BROADCAST),
    (29, 120, STATIC),
    (31, 300, STATIC),
    (37, 60, ROAD),
    (41, 150, ROAD),
    (43, 220, ROAD),
];

/// The smallest box side of the training labels (`fovea dataset detector --min-box 12`): a
/// 3-pixel ball is labelled, and counted found, as a 12-pixel box around its centre.
const MIN_BOX: f32 = 12.0;
/// Text boards lower than this (image pixels) are not labelled (`cli/src/dataset.rs`).
const MIN_TEXT_HEIGHT: f32 = 4.0;

fn render(scene: &Scene, seq: u64, window: PixelRect, w: u32, h: u32) -> Vec<u8> {
    let mut buf = vec![0u8; (w * h * 3) as usize];
    let mut img = ImageMut::rgb24(&mut buf, w, h);
    scene.render(seq, window, &mut img).unwrap();
    buf
}

/// A 480 × 270 RGB frame.
fn view(px: &[u8]) -> FrameView<'_> {
    FrameView { data: px, width: 480, height: 270, stride: 480 * 3, format: FrameFormat::Rgb24 }
}

/// Ground truth of `window`, in the output pixels of a `w × h` rendering, of objects wholly
/// inside the window.
fn truth_in(gt: &[GroundTruth], window: PixelRect, w: u32, h: u32) -> Vec<(ObjectClass, BBox)> {
    let (sx, sy) = (w as f32 / window.width as f32, h as f32 / window.height as f32);
    gt.iter()
        .filter_map(|g| {
            let b = BBox::from_xywh(
                (g.bbox.x - window.x as f32) * sx,
                (g.bbox.y - window.y as f32) * sy,
                g.bbox.w * sx,
                g.bbox.h * sy,
            );
            let inside = b.x1 >= 0.0 && b.y1 >= 0.0 && b.x2 <= w as f32 && b.y2 <= h as f32;
            // As the training labels: a board under 4 pixels high is not text to the model.
            if g.class == ObjectClass::Text && b.height() < MIN_TEXT_HEIGHT {
                return None;
            }
            let (cx, cy) = b.centre();
            let grown = BBox::from_cxcywh(cx, cy, b.width().max(MIN_BOX), b.height().max(MIN_BOX));
            inside.then_some((g.class, grown))
        })
        .collect()
}

#[derive(Default, Debug)]
struct Counts {
    truths: [u32; 4],
    found: [u32; 4],
    detections: u32,
    correct: u32,
}

impl Counts {
    fn add(&mut self, truth: &[(ObjectClass, BBox)], dets: &[Detection]) {
        for (c, b) in truth {
            self.truths[*c as usize] += 1;
            if dets.iter().any(|d| d.class == *c as u32 && d.bbox.iou(b) >= 0.5) {
                self.found[*c as usize] += 1;
            }
        }
        for d in dets {
            self.detections += 1;
            if truth.iter().any(|(c, b)| d.class == *c as u32 && d.bbox.iou(b) >= 0.5) {
                self.correct += 1;
            }
        }
    }
    fn recall(&self, c: ObjectClass) -> f64 {
        f64::from(self.found[c as usize]) / f64::from(self.truths[c as usize].max(1))
    }
    fn precision(&self) -> f64 {
        f64::from(self.correct) / f64::from(self.detections.max(1))
    }
}

fn detector(name: &str, variant: YoloVariant) -> YoloDetector {
    let cfg = DetectorConfig {
        variant,
        confidence: 0.25,
        nms_iou: 0.5,
        nms: NmsMode::ClassAware,
        ..DetectorConfig::default()
    };
    YoloDetector::new(&model(name), cfg).unwrap()
}

/// The detector on the held-out 480 × 270 FFoV frames (a 1920 × 1080 sensor at 0.25×).
fn ffov_counts(det: &mut YoloDetector) -> Counts {
    let facts = det.facts();
    let mut counts = Counts::default();
    let mut out = Vec::new();
    let mut gt = Vec::new();
    let sensor = PixelRect::new(0, 0, 1920, 1080);
    for (seed, seq, (kind, camera)) in FRAMES {
        let scene = held_out_scene(seed, kind, camera);
        let px = render(&scene, seq, sensor, 480, 270);
        let view = view(&px);
        det.detect(&view, &mut out).unwrap();
        scene.ground_truth(seq, &mut gt);
        counts.add(&truth_in(&gt, sensor, 480, 270), &out);
        // The stride-8 feature map of this frame comes with it.
        let fm = det.feature_map().expect("the export carries p3");
        let (h, w) = (facts.input_height as usize / 8, facts.input_width as usize / 8);
        assert_eq!((fm.height, fm.width), (h, w));
        assert_eq!(fm.data.len(), fm.channels * fm.height * fm.width);
        assert!(fm.data.iter().all(|v| v.is_finite()));
    }
    counts
}

#[test]
fn the_saliency_model_finds_players_and_text_in_held_out_ffov_frames() {
    let mut det = detector("fovea-yolo11n-det-480x288.onnx", YoloVariant::Detect);
    let facts = det.facts();
    assert_eq!((facts.input_width, facts.input_height, facts.classes), (480, 288, 4));
    let counts = ffov_counts(&mut det);
    eprintln!("{counts:?}");
    // Regression guards below what the committed model does (models/detector/README.md,
    // 2026-12-17): at the daemon's confidence 0.25, 84/84 players, 9/9 referees, 11/13 text
    // boards, 104 of 110 detections right. It never finds the ball (2-3 px at 0.25x: 0/9),
    // the one target of the issue it misses, so the ball is reported, not asserted.
    assert!(counts.recall(ObjectClass::Player) >= 0.9, "player recall {counts:?}");
    assert!(counts.recall(ObjectClass::Referee) >= 0.7, "referee recall {counts:?}");
    assert!(counts.recall(ObjectClass::Text) >= 0.7, "text recall {counts:?}");
    assert!(counts.precision() >= 0.9, "precision {counts:?}");
}

#[test]
fn two_threads_give_the_outputs_of_one_bit_for_bit() {
    // `graph::Workers`: each run handed whole to a pool worker, tract's matrix products split
    // over the pool from there. The split never changes a value's summation order.
    let on = |threads| {
        let cfg = DetectorConfig { confidence: 0.25, threads, ..DetectorConfig::default() };
        YoloDetector::new(&model("fovea-yolo11n-det-480x288.onnx"), cfg).unwrap()
    };
    let (mut one, mut two) = (on(1), on(2));
    let sensor = PixelRect::new(0, 0, 1920, 1080);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for &(seed, seq, (kind, camera)) in &FRAMES[..4] {
        let px = render(&held_out_scene(seed, kind, camera), seq, sensor, 480, 270);
        one.detect(&view(&px), &mut a).unwrap();
        two.detect(&view(&px), &mut b).unwrap();
        let (ra, rb) = (one.raw_output().unwrap(), two.raw_output().unwrap());
        assert_eq!(ra.len(), rb.len());
        assert!(
            ra.iter().zip(rb).all(|(x, y)| x.to_bits() == y.to_bits()),
            "seed {seed}, frame {seq}: the outputs differ"
        );
        let fa = one.feature_map().unwrap().data.to_vec();
        assert_eq!(fa, two.feature_map().unwrap().data, "seed {seed}, frame {seq}: p3 differs");
        assert_eq!(a, b, "seed {seed}, frame {seq}");
    }
}

#[test]
fn the_stride_4_model_runs_through_tract_and_finds_the_ball_the_committed_one_misses() {
    // models/detector/fovea-yolo11n-det-p2-480x288.onnx: four detection levels (strides 4, 8,
    // 16, 32: 11475 anchors at 480x288) through the same decoder, and the same p3 map.
    let mut det = detector("fovea-yolo11n-det-p2-480x288.onnx", YoloVariant::Detect);
    let facts = det.facts();
    assert_eq!((facts.input_width, facts.input_height, facts.classes), (480, 288, 4));
    let p2 = ffov_counts(&mut det);
    let committed =
        ffov_counts(&mut detector("fovea-yolo11n-det-480x288.onnx", YoloVariant::Detect));
    eprintln!("stride-4 model: {p2:?}\ncommitted model: {committed:?}");
    assert!(
        p2.recall(ObjectClass::Ball) > committed.recall(ObjectClass::Ball),
        "ball: {p2:?} vs {committed:?}"
    );
    // Regression guards below what the file does on these frames at the daemon's confidence
    // 0.25 (2026-12-18): 7/9 balls (the committed model 0/9), 84/84 players, 9/9 referees,
    // 11/13 text boards, 112 of 119 detections right.
    assert!(p2.recall(ObjectClass::Ball) >= 0.5, "ball recall {p2:?}");
    assert!(p2.recall(ObjectClass::Player) >= 0.9, "player recall {p2:?}");
    assert!(p2.recall(ObjectClass::Referee) >= 0.7, "referee recall {p2:?}");
    assert!(p2.precision() >= 0.9, "precision {p2:?}");
}

#[test]
fn the_model_fine_tuned_at_256_finds_more_than_the_480_model_exported_at_256() {
    // configs/low-latency.toml's detector, and the same size exported from the 480 weights.
    let mut tuned = detector("fovea-yolo11n-det-ft256-256x160.onnx", YoloVariant::Detect);
    let facts = tuned.facts();
    assert_eq!((facts.input_width, facts.input_height, facts.classes), (256, 160, 4));
    let tuned = ffov_counts(&mut tuned);
    let exported =
        ffov_counts(&mut detector("fovea-yolo11n-det-256x160.onnx", YoloVariant::Detect));
    eprintln!("fine-tuned at 256: {tuned:?}\n480 weights at 256: {exported:?}");
    for class in [ObjectClass::Player, ObjectClass::Text] {
        assert!(
            tuned.recall(class) >= exported.recall(class),
            "{class:?}: {tuned:?} vs {exported:?}"
        );
    }
    // Regression guards below what the committed models do (2026-12-17): fine-tuned, 83/84
    // players, 9/13 text boards, 102 of 109 detections right; the 480 weights at 256, 64/84,
    // 3/13 and 70 of 86.
    assert!(tuned.recall(ObjectClass::Player) >= 0.75, "player recall {tuned:?}");
    assert!(tuned.recall(ObjectClass::Text) >= 0.55, "text recall {tuned:?}");
    assert!(tuned.precision() >= 0.8, "precision {tuned:?}");
}

#[test]
fn the_obb_variant_runs_through_tract_and_decodes_oriented_boxes() {
    // The OBB export (text as oriented boxes): one class, the angle channel, the stride-8 map.
    let mut det = YoloDetector::new(
        &model("fovea-yolo11n-obb-text-480x288.onnx"),
        DetectorConfig {
            variant: YoloVariant::Obb,
            confidence: 0.01,
            nms_iou: 0.5,
            nms: NmsMode::ClassAgnostic,
            ..DetectorConfig::default()
        },
    )
    .unwrap();
    let facts = det.facts();
    assert_eq!((facts.input_width, facts.input_height, facts.classes), (480, 288, 1));
    let sensor = PixelRect::new(0, 0, 1920, 1080);
    let mut out: Vec<Detection> = Vec::new();
    let mut gt = Vec::new();
    let (mut texts, mut found, mut confident, mut correct) = (0, 0, 0, 0);
    for (seed, seq, (kind, camera)) in FRAMES {
        let scene = held_out_scene(seed, kind, camera);
        let px = render(&scene, seq, sensor, 480, 270);
        det.detect(&view(&px), &mut out).unwrap();
        let fm = det.feature_map().expect("the export carries p3");
        assert_eq!((fm.height, fm.width), (36, 60));
        for d in &out {
            assert_eq!(d.class, 0);
            assert!(d.angle.is_finite() && d.obb_size.0 > 0.0 && d.obb_size.1 > 0.0, "{d:?}");
            // The tracked box is the oriented box's axis-aligned hull, inside the frame.
            assert!(
                d.bbox.x1 >= 0.0 && d.bbox.y1 >= 0.0 && d.bbox.x2 <= 480.0 && d.bbox.y2 <= 270.0
            );
        }
        scene.ground_truth(seq, &mut gt);
        let truth: Vec<BBox> = truth_in(&gt, sensor, 480, 270)
            .into_iter()
            .filter(|(c, _)| *c == ObjectClass::Text)
            .map(|(_, b)| b)
            .collect();
        let strong: Vec<&Detection> = out.iter().filter(|d| d.score >= 0.25).collect();
        texts += truth.len();
        found += truth.iter().filter(|t| strong.iter().any(|d| d.bbox.iou(t) >= 0.5)).count();
        confident += strong.len();
        correct += strong.iter().filter(|d| truth.iter().any(|t| d.bbox.iou(t) >= 0.5)).count();
    }
    eprintln!(
        "OBB at confidence 0.25: {found}/{texts} text patches, {correct} of {confident} boxes correct"
    );
    // Regression guards below what the committed model does (2026-12-17): 11/13 text
    // boards, 12 of 15 boxes correct (the detect model: 11/13 at 480).
    assert!(found * 10 >= texts * 7, "{found}/{texts} text patches");
    assert!(correct * 10 >= confident * 7, "{correct} of {confident} boxes correct");
}
