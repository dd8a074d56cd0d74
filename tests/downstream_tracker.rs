//! The downstream single-object tracker (`fovea_perception::sot`, a kernelized correlation
//! filter) against implementations nobody here wrote: OpenCV's `TrackerCSRT` and `TrackerKCF`
//! (opencv-contrib, default parameters) on the same full-resolution frames of broadcast-camera
//! soccer scenes (`fovea scene`), started from the same ground-truth box of the ball, the
//! referee and a player. Ours must be within 0.05 mean IoU of the better OpenCV tracker, or
//! better, for every class; and its IoU must fall as the frames' resolution falls (the same
//! scenes at 0.5× and 0.25×).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use fovea_perception::BBox;
use fovea_perception::detector::{FrameFormat, FrameView};
use fovea_perception::sot::{Acquired, CorrelationTracker, SotConfig};
use fovea_system_tests::{bin, python_tools, read_png};
use serde_json::Value;

/// Broadcast scenes and frames per scene.
const SEEDS: [u64; 3] = [31, 32, 33];
const FRAMES: u64 = 150;
const SENSOR: (f32, f32) = (1920.0, 1080.0);

struct Rendered {
    dir: PathBuf,
    truth: Value,
}

fn render(root: &Path, seed: u64, scale: f64) -> Rendered {
    let dir = root.join(format!("s{seed}-{scale}"));
    let out = Command::new(bin("fovea"))
        .args(["scene", "--kind", "soccer", "--camera", "broadcast", "--seed"])
        .arg(seed.to_string())
        .args(["--frames", &FRAMES.to_string(), "--scale", &scale.to_string(), "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "fovea scene: {}", String::from_utf8_lossy(&out.stderr));
    let truth =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    Rendered { dir, truth }
}

fn gt_box(o: &Value) -> BBox {
    let b: Vec<f32> =
        o["box"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
    BBox::from_xywh(b[0], b[1], b[2], b[3])
}

/// Per frame, the ground-truth box of object `id` if at least half of it is in view.
fn track_of(truth: &Value, id: u64) -> Vec<Option<BBox>> {
    truth["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let o =
                f["objects"].as_array().unwrap().iter().find(|o| o["id"].as_u64() == Some(id))?;
            let b = gt_box(o);
            let c = BBox::new(b.x1.max(0.0), b.y1.max(0.0), b.x2.min(SENSOR.0), b.y2.min(SENSOR.1));
            (c.area() >= 0.5 * b.area()).then_some(b)
        })
        .collect()
}

/// The targets of a scene: the ball, the referee and one player, each wholly in view in the
/// first frame.
fn targets(truth: &Value, seed: u64) -> Vec<(&'static str, u64, BBox)> {
    let first = truth["frames"][0]["objects"].as_array().unwrap();
    let whole = |o: &&Value| {
        let b = gt_box(o);
        b.x1 >= 0.0 && b.y1 >= 0.0 && b.x2 <= SENSOR.0 && b.y2 <= SENSOR.1
    };
    let mut out = Vec::new();
    for class in ["ball", "referee"] {
        if let Some(o) = first.iter().filter(whole).find(|o| o["class"] == class) {
            out.push((class, o["id"].as_u64().unwrap(), gt_box(o)));
        }
    }
    let players: Vec<&Value> =
        first.iter().filter(whole).filter(|o| o["class"] == "player").collect();
    let p = players[(seed as usize * 7) % players.len()];
    out.push(("player", p["id"].as_u64().unwrap(), gt_box(p)));
    out
}

fn mean_iou(boxes: &[Option<BBox>], truth: &[Option<BBox>]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (b, t) in boxes.iter().zip(truth).skip(1) {
        if let Some(t) = t {
            sum += b.map_or(0.0, |b| f64::from(b.iou(t)));
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// Our tracker on the frames of `r` (each the whole sensor at the frames' scale), one tracker
/// per start box, all fed each frame as it is decoded (a frame is decoded once).
fn ours(r: &Rendered, starts: &[BBox]) -> Vec<Vec<Option<BBox>>> {
    let mut trackers: Vec<CorrelationTracker> =
        starts.iter().map(|_| CorrelationTracker::new(SotConfig::default())).collect();
    let mut out = vec![Vec::new(); starts.len()];
    for k in 0..FRAMES {
        let (w, h, ch, px) = read_png(&r.dir.join(format!("{k:06}.png")));
        assert_eq!(ch, 3);
        let view = FrameView {
            data: &px,
            width: w,
            height: h,
            stride: w as usize * 3,
            format: FrameFormat::Rgb24,
        };
        let src = [Acquired { view, region: BBox::new(0.0, 0.0, SENSOR.0, SENSOR.1) }];
        for ((t, start), boxes) in trackers.iter_mut().zip(starts).zip(&mut out) {
            if k == 0 {
                t.init(&src, *start);
                boxes.push(Some(*start));
            } else {
                boxes.push(Some(t.update(&src).bbox));
            }
        }
    }
    out
}

/// Starts OpenCV's trackers on the frames of `r` (a Python process, which runs while our side
/// renders and tracks on the other core); [`opencv_result`] collects its output.
fn opencv(r: &Rendered, targets: &[(&str, u64, BBox)]) -> std::process::Child {
    let spec: Vec<Value> = targets
        .iter()
        .map(|(_, id, b)| serde_json::json!({"id": id, "box": [b.x1, b.y1, b.width(), b.height()]}))
        .collect();
    let path = r.dir.join("targets.json");
    std::fs::write(&path, serde_json::to_string(&spec).unwrap()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/opencv_sot.py");
    Command::new(python_tools())
        .arg(&script)
        .arg(&r.dir)
        .arg(&path)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

fn opencv_result(child: std::process::Child) -> Value {
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "opencv_sot.py: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn opencv_boxes(v: &Value, tracker: &str, id: u64) -> Vec<Option<BBox>> {
    v["trackers"][tracker][id.to_string()]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| {
            b.as_array().map(|b| {
                let f: Vec<f32> = b.iter().map(|x| x.as_f64().unwrap() as f32).collect();
                BBox::from_xywh(f[0], f[1], f[2], f[3])
            })
        })
        .collect()
}

#[test]
fn ours_is_as_good_as_opencv_at_full_resolution_and_worse_at_lower_resolution() {
    let root = tempfile::tempdir().unwrap();
    // class -> (ours, csrt, kcf) sums, and ours at 0.5× and 0.25×, over the targets.
    let mut per_class: BTreeMap<&str, [f64; 6]> = BTreeMap::new();
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let mut version = String::new();
    for seed in SEEDS {
        let full = render(root.path(), seed, 1.0);
        let tg = targets(&full.truth, seed);
        let cv = opencv(&full, &tg);
        let half = render(root.path(), seed, 0.5);
        let quarter = render(root.path(), seed, 0.25);
        let starts: Vec<BBox> = tg.iter().map(|(_, _, b)| *b).collect();
        let (at_full, at_half, at_quarter) =
            (ours(&full, &starts), ours(&half, &starts), ours(&quarter, &starts));
        let cv = opencv_result(cv);
        version = cv["opencv"].as_str().unwrap_or("?").to_string();
        for (i, (class, id, _)) in tg.iter().enumerate() {
            let truth = track_of(&full.truth, *id);
            let row = per_class.entry(class).or_default();
            let scores = [
                mean_iou(&at_full[i], &truth),
                mean_iou(&opencv_boxes(&cv, "csrt", *id), &truth),
                mean_iou(&opencv_boxes(&cv, "kcf", *id), &truth),
                mean_iou(&at_half[i], &truth),
                mean_iou(&at_quarter[i], &truth),
            ];
            eprintln!(
                "seed {seed} {class} {id}: ours {:.3}, CSRT {:.3}, KCF {:.3}; ours at 0.5x {:.3}, 0.25x {:.3}",
                scores[0], scores[1], scores[2], scores[3], scores[4]
            );
            for (r, s) in row.iter_mut().zip(scores) {
                *r += s;
            }
            *counts.entry(class).or_default() += 1;
        }
        std::fs::remove_dir_all(&full.dir).ok();
        std::fs::remove_dir_all(&half.dir).ok();
        std::fs::remove_dir_all(&quarter.dir).ok();
    }
    eprintln!(
        "mean IoU per class (OpenCV {version}): ours / CSRT / KCF at 1x; ours at 0.5x / 0.25x"
    );
    let mut resolution = [0.0f64; 3];
    for (class, sums) in &per_class {
        let n = counts[class] as f64;
        let m: Vec<f64> = sums.iter().map(|s| s / n).collect();
        eprintln!("{class}: {:.3} / {:.3} / {:.3}; {:.3} / {:.3}", m[0], m[1], m[2], m[3], m[4]);
        let best_cv = m[1].max(m[2]);
        assert!(
            m[0] >= best_cv - 0.05,
            "{class}: ours {:.3} is more than 0.05 below OpenCV's best {best_cv:.3}",
            m[0]
        );
        resolution[0] += m[0];
        resolution[1] += m[3];
        resolution[2] += m[4];
    }
    assert!(
        resolution[0] > resolution[1] && resolution[1] > resolution[2],
        "IoU must fall with resolution: {resolution:?} (sum over classes at 1x, 0.5x, 0.25x)"
    );
}
