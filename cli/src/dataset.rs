//! `fovea dataset detector`: training data for the saliency detector, rendered by the
//! project's own scenes at FFoV resolution, in the Ultralytics YOLO layout.
//!
//! Every image is one whole-field FFoV frame of one scene (settings and frame time drawn from
//! `--seed`, so the set is reproducible and no two images share a scene and time): a soccer
//! match seen by the broadcast camera (45 %) or the static wide camera (20 %), or a drive down
//! a street (35 %). Three images in five are at the default FFoV scale (`--scale`), the others
//! at one of `--extra-scales` (the FFoV of the evaluation's other pixel budgets). Labels are the
//! scene's ground truth: class indices 0 ball, 1 player, 2 referee, 3 text (`detect`), or text
//! only, as its oriented box (`obb`).
//!
//! A box smaller than `--min-box` pixels on a side is grown to that size around its centre. At
//! 0.25× a broadcast ball is about 2.5 px across; Ultralytics' assigner gives a ground-truth box
//! positives only at stride-8 anchor points inside it, and a 2.5-px box usually holds none, so
//! the ball was never learned (the previous model's ball recall: 0.0). Any 8×8 box holds one.

use std::io::Write as _;
use std::path::Path;

use anyhow::{Context as _, bail};
use fovea_scene::{
    CameraMotion, GroundTruth, ImageMut, ObjectClass, PixelRect, Scene, SceneConfig, SceneKind,
};

use crate::image::write_png;

/// Label flavour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LabelKind {
    /// Axis-aligned boxes of all four classes.
    Detect,
    /// Oriented boxes (four corners) of the text only, one class.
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
    /// The default FFoV scale (three images in five).
    pub scale: f64,
    /// Other FFoV scales (the rest, in turn).
    pub extra_scales: Vec<f64>,
    /// Smallest box side in image pixels; smaller boxes are grown to it.
    pub min_box: f32,
    /// Label flavour.
    pub kind: LabelKind,
}

/// A box is kept when at least this fraction of it is inside the image.
const MIN_VISIBLE: f32 = 0.4;
/// Text whose board is less than this many image pixels high is not labelled: a speck the
/// detector cannot tell from a window.
const MIN_TEXT_HEIGHT: f32 = 4.0;

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The FFoV scale of image `index`.
pub fn image_scale(spec: &DatasetSpec, index: u64) -> f64 {
    let h = splitmix(spec.seed ^ splitmix(index.wrapping_mul(53).wrapping_add(7)));
    if spec.extra_scales.is_empty() || h % 5 < 3 {
        spec.scale
    } else {
        spec.extra_scales[((h >> 8) % spec.extra_scales.len() as u64) as usize]
    }
}

/// The kind of scene a hash draws for the rendered training images (detector images and
/// encoder crops): broadcast soccer, static soccer and road, 9 : 4 : 7.
pub fn scene_kind(hash: u64) -> (SceneKind, CameraMotion) {
    match hash % 20 {
        0..=8 => (SceneKind::Soccer, CameraMotion::Broadcast),
        9..=12 => (SceneKind::Soccer, CameraMotion::Static),
        _ => (SceneKind::Road, CameraMotion::Static),
    }
}

/// The scene settings and frame of image `index`.
pub fn image_scene(spec: &DatasetSpec, index: u64) -> (SceneConfig, u64) {
    let h = |k: u64| splitmix(spec.seed ^ splitmix(index.wrapping_mul(31).wrapping_add(k)));
    let (kind, camera) = scene_kind(h(7));
    let cfg = match kind {
        SceneKind::Soccer => SceneConfig {
            seed: h(1),
            sensor_width: spec.sensor.0,
            sensor_height: spec.sensor.1,
            fps: 30.0,
            kind,
            camera,
            players: 6 + (h(2) % 17) as u32,
            // A referee and, in most images, the two assistants.
            referees: 1 + (h(3) % 3) as u32,
            ball: h(4) % 10 != 0,
            text_patches: 2 + (h(5) % 7) as u32,
        },
        SceneKind::Road => SceneConfig {
            seed: h(1),
            sensor_width: spec.sensor.0,
            sensor_height: spec.sensor.1,
            fps: 30.0,
            kind,
            camera,
            players: (h(2) % 9) as u32,
            referees: 0,
            ball: false,
            text_patches: 4 + (h(5) % 7) as u32,
        },
    };
    (cfg, h(6) % 100_000)
}

/// Label lines for `gt` in an image of the sensor window `window` (normalised coordinates),
/// `scale` image pixels per sensor pixel.
pub fn label_lines(
    gt: &[GroundTruth],
    window: PixelRect,
    scale: f32,
    min_box: f32,
    kind: LabelKind,
) -> Vec<String> {
    let (sw, sh) = (window.width as f32, window.height as f32);
    let mut out = Vec::new();
    for g in gt {
        if kind == LabelKind::Obb && g.class != ObjectClass::Text {
            continue;
        }
        if g.class == ObjectClass::Text && g.bbox.h * scale < MIN_TEXT_HEIGHT {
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
            LabelKind::Detect => {
                // Grown to the smallest learnable size around the visible part's centre.
                let m = min_box / scale;
                let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
                let (w, h) = ((x1 - x0).max(m).min(sw), (y1 - y0).max(m).min(sh));
                let cx = cx.clamp(w / 2.0, sw - w / 2.0);
                let cy = cy.clamp(h / 2.0, sh - h / 2.0);
                out.push(format!(
                    "{} {:.6} {:.6} {:.6} {:.6}",
                    g.class.index(),
                    cx / sw,
                    cy / sh,
                    w / sw,
                    h / sh
                ));
            }
            LabelKind::Obb => {
                let Some(t) = g.text else { continue };
                let mut line = String::from("0");
                for [x, y] in t.quad {
                    let nx = ((x - window.x as f32) / sw).clamp(0.0, 1.0);
                    let ny = ((y - window.y as f32) / sh).clamp(0.0, 1.0);
                    line.push_str(&format!(" {nx:.6} {ny:.6}"));
                }
                out.push(line);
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
    if let Some(s) =
        std::iter::once(&spec.scale).chain(&spec.extra_scales).find(|s| !(**s > 0.0 && **s <= 1.0))
    {
        bail!("FFoV scale {s} is not in (0, 1]");
    }
    let mut pixels = Vec::new();
    let mut gt = Vec::new();
    let total = u64::from(spec.train + spec.val);
    let mut labels_written = [0usize; 4];
    for split in ["train", "val"] {
        std::fs::create_dir_all(out.join("images").join(split))?;
        std::fs::create_dir_all(out.join("labels").join(split))?;
    }
    let (sw, sh) = spec.sensor;
    for index in 0..total {
        let split = if index < u64::from(spec.train) { "train" } else { "val" };
        let (cfg, seq) = image_scene(spec, index);
        let scale = image_scale(spec, index);
        let (w, h) = (
            ((f64::from(sw) * scale).round() as u32).max(1),
            ((f64::from(sh) * scale).round() as u32).max(1),
        );
        pixels.resize((w * h * 3) as usize, 0);
        let scene = Scene::new(cfg).context("scene settings")?;
        let mut img = ImageMut::rgb24(&mut pixels, w, h);
        let window = PixelRect::new(0, 0, sw, sh);
        scene.render(seq, window, &mut img)?;
        scene.ground_truth(seq, &mut gt);
        let name = format!("{index:06}");
        write_png(&out.join("images").join(split).join(format!("{name}.png")), w, h, 3, &pixels)?;
        let lines = label_lines(&gt, window, w as f32 / sw as f32, spec.min_box, spec.kind);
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
            "# fovea {kind:?} data set: {train} train + {val} val whole-field FFoV frames of a {sw}x{sh} sensor (soccer broadcast/static, road), 3 in 5 at {scale}x, the rest at {extra:?}; boxes at least {min}px; seed {seed}\npath: {path}\ntrain: images/train\nval: images/val\n{names}",
            kind = spec.kind,
            train = spec.train,
            val = spec.val,
            scale = spec.scale,
            extra = spec.extra_scales,
            min = spec.min_box,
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
    println!("wrote {total} images to {}: labels {counts}", out.display());
    Ok(())
}

/// What `fovea dataset footage` writes: fine-tuning data for the saliency detector from
/// recorded footage and its detections.
#[derive(Debug, Clone)]
pub struct FootageSpec<'a> {
    /// Folder of the footage's PNG frames.
    pub frames: &'a Path,
    /// Its detections (MOTChallenge text; boxes labelled as class 1, people).
    pub detections: &'a Path,
    /// First and last frame used, counted from 1 as MOTChallenge counts.
    pub first: u64,
    /// See `first`.
    pub last: u64,
    /// FFoV scales: every training frame is written at each, validation frames at the first.
    pub scales: Vec<f64>,
    /// Every this many frames is a validation frame.
    pub val_every: u64,
    /// Smallest box side in image pixels.
    pub min_box: f32,
}

/// Writes a YOLO data set from footage: each frame box-filtered to FFoV scale (as the replay
/// sensor's FFoV), its detections as labels of class 1 (the detector's people class).
pub fn footage(spec: &FootageSpec<'_>, out: &Path) -> anyhow::Result<()> {
    if spec.first == 0 || spec.last < spec.first || spec.val_every < 2 || spec.scales.is_empty() {
        bail!("need 1 <= --first <= --last, --val-every >= 2 and at least one scale");
    }
    let video = crate::footage::load(
        spec.frames,
        spec.detections,
        spec.first - 1,
        spec.last - spec.first + 1,
    )?;
    let source = fovea_eval::Source::Video(&video);
    let (sw, sh) = (video.width, video.height);
    for split in ["train", "val"] {
        std::fs::create_dir_all(out.join("images").join(split))?;
        std::fs::create_dir_all(out.join("labels").join(split))?;
    }
    let (mut images, mut boxes) = ([0usize; 2], 0usize);
    let mut gt = Vec::new();
    let mut pixels = Vec::new();
    for f in spec.first..=spec.last {
        let seq = f - 1;
        let val = f % spec.val_every == 0;
        let split = if val { "val" } else { "train" };
        source.ground_truth(seq, &mut gt);
        for (k, &scale) in spec.scales.iter().enumerate() {
            if val && k > 0 {
                break;
            }
            let (w, h) = (
                ((f64::from(sw) * scale).round() as u32).max(1),
                ((f64::from(sh) * scale).round() as u32).max(1),
            );
            pixels.resize((w * h * 3) as usize, 0);
            let mut img = ImageMut::rgb24(&mut pixels, w, h);
            source.render(seq, PixelRect::new(0, 0, sw, sh), &mut img);
            let name = format!("{f:06}-{k}");
            write_png(
                &out.join("images").join(split).join(format!("{name}.png")),
                w,
                h,
                3,
                &pixels,
            )?;
            let lines = label_lines(
                &gt,
                PixelRect::new(0, 0, sw, sh),
                w as f32 / sw as f32,
                spec.min_box,
                LabelKind::Detect,
            );
            boxes += lines.len();
            let mut file =
                std::fs::File::create(out.join("labels").join(split).join(format!("{name}.txt")))?;
            for l in lines {
                writeln!(file, "{l}")?;
            }
            images[usize::from(val)] += 1;
        }
    }
    std::fs::write(
        out.join("data.yaml"),
        format!(
            "# fovea footage data set: frames {}..{} of {} ({sw}x{sh}) at FFoV scales {:?}, every {}th frame for validation; labels: its detections as class 1\npath: {}\ntrain: images/train\nval: images/val\nnames:\n  0: ball\n  1: player\n  2: referee\n  3: text\n",
            spec.first,
            spec.last,
            spec.frames.display(),
            spec.scales,
            spec.val_every,
            std::fs::canonicalize(out)?.display(),
        ),
    )?;
    println!(
        "wrote {} train + {} val images, {boxes} boxes, to {}",
        images[0],
        images[1],
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> DatasetSpec {
        DatasetSpec {
            train: 10,
            val: 2,
            seed: 5,
            sensor: (1920, 1080),
            scale: 0.25,
            extra_scales: vec![0.125, 0.354],
            min_box: 8.0,
            kind: LabelKind::Detect,
        }
    }

    #[test]
    fn labels_are_normalised_clipped_and_grown_to_the_smallest_learnable_box() {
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
            // A 2-px ball: grown to 8 px (at scale 1).
            GroundTruth {
                id: 200,
                class: ObjectClass::Ball,
                bbox: fovea_scene::BoxF { x: 50.0, y: 20.0, w: 2.0, h: 2.0 },
                text: None,
            },
        ];
        let w = PixelRect::new(0, 0, 200, 100);
        let lines = label_lines(&gt, w, 1.0, 8.0, LabelKind::Detect);
        assert_eq!(
            lines,
            vec!["1 0.550000 0.750000 0.100000 0.500000", "0 0.255000 0.210000 0.040000 0.080000"]
        );
        assert!(label_lines(&gt, w, 1.0, 8.0, LabelKind::Obb).is_empty());
        // At 0.25x, 8 image pixels are 32 sensor pixels.
        let lines = label_lines(&gt[2..], w, 0.25, 8.0, LabelKind::Detect);
        assert_eq!(lines, vec!["0 0.255000 0.210000 0.160000 0.320000"]);
    }

    #[test]
    fn images_get_distinct_scenes_of_every_kind_and_scale() {
        let s = spec();
        let a = image_scene(&s, 0);
        let b = image_scene(&s, 1);
        assert_ne!(a.0.seed, b.0.seed);
        assert_eq!(image_scene(&s, 0), a);
        let (mut road, mut broadcast, mut default_scale) = (0, 0, 0);
        for i in 0..400 {
            let (c, _) = image_scene(&s, i);
            road += usize::from(c.kind == SceneKind::Road);
            broadcast += usize::from(c.camera == CameraMotion::Broadcast);
            default_scale += usize::from(image_scale(&s, i) == 0.25);
        }
        assert!((100..180).contains(&road), "{road}");
        assert!((140..220).contains(&broadcast), "{broadcast}");
        assert!((200..280).contains(&default_scale), "{default_scale}");
    }
}
