//! `fovea dataset detector`: training data for the saliency detector, rendered by the
//! project's own scene at the FFoV resolution, in the Ultralytics YOLO layout.
//!
//! Every image is a window of one scene (settings and frame time drawn from `--seed`, so the
//! set is reproducible and no two images share a scene and time), rendered at the FFoV's output
//! size. Half the images are FFoV frames proper (the whole sensor at `--scale`); the other half
//! are windows at a random scale between `--scale` and 1 (full resolution), so the one detector
//! serves both as the saliency detector on the FFoV and as the downstream detector on the
//! full-resolution ROI. Labels are the scene's ground truth: class indices 0 ball, 1 player,
//! 2 referee, 3 text (`detect`), or text only as oriented boxes (`obb`).

use std::io::Write as _;
use std::path::Path;

use anyhow::{Context as _, bail};
use fovea_scene::{GroundTruth, ImageMut, Layout, ObjectClass, PixelRect, Scene, SceneConfig};

use crate::image::write_png;

/// Label flavour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LabelKind {
    /// Axis-aligned boxes of all four classes.
    Detect,
    /// Oriented boxes (four corners) of the text patches only, one class.
    Obb,
}

/// What to generate.
#[derive(Debug, Clone)]
pub struct DatasetSpec {
    /// Training images.
    pub train: u32,
    /// Validation images.
    pub val: u32,
    /// Seed of the whole set.
    pub seed: u64,
    /// Sensor size.
    pub sensor: (u32, u32),
    /// FFoV scale.
    pub scale: f64,
    /// Label flavour.
    pub kind: LabelKind,
}

/// A box is kept when at least this fraction of it is inside the image.
const MIN_VISIBLE: f32 = 0.4;

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The sensor window of image `index` (output size `w × h`): the whole sensor for even
/// indices, a random window at a random scale in `[spec.scale, 1]` for odd ones.
pub fn image_window(spec: &DatasetSpec, index: u64, w: u32, h: u32) -> PixelRect {
    let (sw, sh) = spec.sensor;
    if index.is_multiple_of(2) {
        return PixelRect::new(0, 0, sw, sh);
    }
    let r = |k: u64| {
        (splitmix(spec.seed ^ splitmix(index.wrapping_mul(131).wrapping_add(k))) >> 11) as f64
            / (1u64 << 53) as f64
    };
    let scale = spec.scale + (1.0 - spec.scale) * r(1);
    let ww = ((f64::from(w) / scale).round() as u32).clamp(1, sw);
    let wh = ((f64::from(h) / scale).round() as u32).clamp(1, sh);
    let x = (r(2) * f64::from(sw - ww)).round() as u32;
    let y = (r(3) * f64::from(sh - wh)).round() as u32;
    PixelRect::new(x, y, ww, wh)
}

/// The scene settings and frame of image `index`.
pub fn image_scene(spec: &DatasetSpec, index: u64) -> (SceneConfig, u64) {
    let h = |k: u64| splitmix(spec.seed ^ splitmix(index.wrapping_mul(31).wrapping_add(k)));
    let cfg = SceneConfig {
        seed: h(1),
        sensor_width: spec.sensor.0,
        sensor_height: spec.sensor.1,
        fps: 30.0,
        players: 6 + (h(2) % 17) as u32,
        referees: 1 + (h(3) % 2) as u32,
        ball: h(4) % 10 != 0,
        text_patches: 2 + (h(5) % 9) as u32,
    };
    (cfg, h(6) % 100_000)
}

/// Label lines for `gt` in an image of the sensor window `window` (normalised coordinates).
pub fn label_lines(gt: &[GroundTruth], window: PixelRect, kind: LabelKind) -> Vec<String> {
    let (sw, sh) = (window.width as f32, window.height as f32);
    let mut out = Vec::new();
    for g in gt {
        if kind == LabelKind::Obb && g.class != ObjectClass::Text {
            continue;
        }
        let mut b = g.bbox;
        b.x -= window.x as f32;
        b.y -= window.y as f32;
        let (x0, y0) = (b.x.max(0.0), b.y.max(0.0));
        let (x1, y1) = ((b.x + b.w).min(sw), (b.y + b.h).min(sh));
        if x1 <= x0 || y1 <= y0 {
            continue;
        }
        let visible = (x1 - x0) * (y1 - y0) / (b.w * b.h).max(1e-6);
        if visible < MIN_VISIBLE {
            continue;
        }
        match kind {
            LabelKind::Detect => out.push(format!(
                "{} {:.6} {:.6} {:.6} {:.6}",
                g.class.index(),
                (x0 + x1) / 2.0 / sw,
                (y0 + y1) / 2.0 / sh,
                (x1 - x0) / sw,
                (y1 - y0) / sh
            )),
            LabelKind::Obb => {
                let (a, b2, c, d) = (x0 / sw, y0 / sh, x1 / sw, y1 / sh);
                out.push(format!("0 {a:.6} {b2:.6} {c:.6} {b2:.6} {c:.6} {d:.6} {a:.6} {d:.6}"));
            }
        }
    }
    out
}

/// Writes `images/{train,val}/*.png`, `labels/{train,val}/*.txt` and `data.yaml` into `out`.
pub fn run(spec: &DatasetSpec, out: &Path) -> anyhow::Result<()> {
    if spec.train == 0 || spec.val == 0 {
        bail!("--train and --val must be at least 1");
    }
    let (w, h) = (
        (f64::from(spec.sensor.0) * spec.scale).round() as u32,
        (f64::from(spec.sensor.1) * spec.scale).round() as u32,
    );
    let mut pixels = vec![0u8; (w * h * 3) as usize];
    let mut gt = Vec::new();
    let total = u64::from(spec.train + spec.val);
    let mut labels_written = [0usize; 4];
    for split in ["train", "val"] {
        std::fs::create_dir_all(out.join("images").join(split))?;
        std::fs::create_dir_all(out.join("labels").join(split))?;
    }
    for index in 0..total {
        let split = if index < u64::from(spec.train) { "train" } else { "val" };
        let (cfg, seq) = image_scene(spec, index);
        let scene = Scene::new(cfg).context("scene settings")?;
        let mut img = ImageMut {
            data: &mut pixels,
            width: w,
            height: h,
            stride: w as usize * 3,
            layout: Layout::Rgb24,
        };
        let window = image_window(spec, index, w, h);
        scene.render(seq, window, &mut img)?;
        scene.ground_truth(seq, &mut gt);
        let name = format!("{index:06}");
        write_png(&out.join("images").join(split).join(format!("{name}.png")), w, h, 3, &pixels)?;
        let lines = label_lines(&gt, window, spec.kind);
        for l in &lines {
            if let Some(c) = l.split(' ').next().and_then(|c| c.parse::<usize>().ok()) {
                labels_written[c.min(3)] += 1;
            }
        }
        let mut f =
            std::fs::File::create(out.join("labels").join(split).join(format!("{name}.txt")))?;
        for l in lines {
            writeln!(f, "{l}")?;
        }
        if (index + 1) % 100 == 0 || index + 1 == total {
            eprintln!("dataset: {}/{total} images", index + 1);
        }
    }
    let names = match spec.kind {
        LabelKind::Detect => "names:\n  0: ball\n  1: player\n  2: referee\n  3: text\n",
        LabelKind::Obb => "names:\n  0: text\n",
    };
    std::fs::write(
        out.join("data.yaml"),
        format!(
            "# fovea {kind:?} data set: {train} train + {val} val images ({w}x{h}; half FFoV frames of a {sw}x{sh} sensor at {scale}x, half windows at {scale}x-1x), seed {seed}\npath: {path}\ntrain: images/train\nval: images/val\n{names}",
            kind = spec.kind,
            train = spec.train,
            val = spec.val,
            sw = spec.sensor.0,
            sh = spec.sensor.1,
            scale = spec.scale,
            seed = spec.seed,
            path = std::fs::canonicalize(out)?.display(),
        ),
    )?;
    let counts = match spec.kind {
        LabelKind::Detect => format!(
            "ball {}, player {}, referee {}, text {}",
            labels_written[0], labels_written[1], labels_written[2], labels_written[3]
        ),
        LabelKind::Obb => format!("text {}", labels_written[0]),
    };
    println!("wrote {total} images ({w}x{h}) to {}: labels {counts}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_normalised_and_clipped() {
        let gt = vec![
            GroundTruth {
                id: 1,
                class: ObjectClass::Player,
                bbox: fovea_scene::BoxF { x: 100.0, y: 50.0, w: 20.0, h: 60.0 },
                text: None,
            },
            // Mostly outside: dropped.
            GroundTruth {
                id: 2,
                class: ObjectClass::Player,
                bbox: fovea_scene::BoxF { x: -18.0, y: 50.0, w: 20.0, h: 60.0 },
                text: None,
            },
        ];
        let lines = label_lines(&gt, PixelRect::new(0, 0, 200, 100), LabelKind::Detect);
        assert_eq!(lines, vec!["1 0.550000 0.750000 0.100000 0.500000"]);
        assert!(label_lines(&gt, PixelRect::new(0, 0, 200, 100), LabelKind::Obb).is_empty());
        // In a window the box moves with it.
        let lines = label_lines(&gt, PixelRect::new(90, 40, 100, 100), LabelKind::Detect);
        assert_eq!(lines, vec!["1 0.200000 0.400000 0.200000 0.600000"]);
    }

    #[test]
    fn images_get_distinct_scenes() {
        let spec = DatasetSpec {
            train: 10,
            val: 2,
            seed: 5,
            sensor: (1920, 1080),
            scale: 0.25,
            kind: LabelKind::Detect,
        };
        let a = image_scene(&spec, 0);
        let b = image_scene(&spec, 1);
        assert_ne!(a.0.seed, b.0.seed);
        assert_eq!(image_scene(&spec, 0), a);
        assert_eq!(image_window(&spec, 0, 480, 270), PixelRect::new(0, 0, 1920, 1080));
        for i in (1..200).step_by(2) {
            let w = image_window(&spec, i, 480, 270);
            assert!(w.fits_in(1920, 1080) && w.width >= 480 && w.width <= 1920, "{w:?}");
        }
    }
}
