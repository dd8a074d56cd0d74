//! `fovea scene`: frames of a procedural scene as PNG files, with their ground truth, so that
//! the scenes can be looked at and fed to tools nobody here wrote (OpenCV's trackers in
//! `tests/downstream_tracker.rs`, a text recognizer).

use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::Context as _;
use fovea_scene::{ImageMut, PixelRect, Renderer, Scene, SceneConfig};
use serde_json::json;

use crate::image::write_png;

/// What to render.
#[derive(Debug, Clone)]
pub struct SceneArgs<'a> {
    /// Scene settings (sensor size included).
    pub config: SceneConfig,
    /// First frame.
    pub start: u64,
    /// Frames.
    pub frames: u64,
    /// Output pixels per sensor pixel (the whole sensor is rendered).
    pub scale: f64,
    /// Output folder.
    pub out: &'a Path,
    /// Worker threads rendering and writing frames (frames are independent; the files are
    /// the same whatever the number).
    pub jobs: usize,
}

/// Writes `NNNNNN.png` per frame and `truth.json` (every frame's objects: id, class, box in
/// sensor pixels, and for text its string, cap height and corners).
pub fn run(a: &SceneArgs<'_>) -> anyhow::Result<()> {
    let scene = Scene::new(a.config.clone()).context("scene settings")?;
    let (sw, sh) = (a.config.sensor_width, a.config.sensor_height);
    if !(a.scale > 0.0 && a.scale <= 1.0) {
        anyhow::bail!("--scale must be in (0, 1], got {}", a.scale);
    }
    let (w, h) = (
        ((f64::from(sw) * a.scale).round() as u32).max(1),
        ((f64::from(sh) * a.scale).round() as u32).max(1),
    );
    std::fs::create_dir_all(a.out).with_context(|| a.out.display().to_string())?;
    if a.jobs == 0 {
        anyhow::bail!("--jobs must be at least 1");
    }
    // Frame i goes to worker i mod jobs; progress counts frames written by all of them.
    let written = AtomicU64::new(0);
    let jobs = a.jobs.min(usize::try_from(a.frames).unwrap_or(usize::MAX)).max(1);
    std::thread::scope(|s| -> anyhow::Result<()> {
        let workers: Vec<_> = (0..jobs)
            .map(|k| {
                let (scene, written) = (&scene, &written);
                s.spawn(move || -> anyhow::Result<()> {
                    let mut pixels = vec![0u8; (w * h * 3) as usize];
                    // A worker's frames are a stream: a still camera's background is kept.
                    let mut renderer = Renderer::new(scene.clone());
                    for i in (k as u64..a.frames).step_by(jobs) {
                        let mut img = ImageMut::rgb24(&mut pixels, w, h);
                        renderer.render(a.start + i, PixelRect::new(0, 0, sw, sh), &mut img)?;
                        write_png(&a.out.join(format!("{i:06}.png")), w, h, 3, &pixels)?;
                        let n = written.fetch_add(1, Ordering::Relaxed) + 1;
                        if n % 50 == 0 || n == a.frames {
                            eprintln!("scene: {n}/{} frames", a.frames);
                        }
                    }
                    Ok(())
                })
            })
            .collect();
        for worker in workers {
            worker.join().map_err(|_| anyhow::anyhow!("a render worker panicked"))??;
        }
        Ok(())
    })?;
    let mut gt = Vec::new();
    let mut frames = Vec::new();
    for i in 0..a.frames {
        let seq = a.start + i;
        scene.ground_truth(seq, &mut gt);
        let objects: Vec<_> = gt
            .iter()
            .map(|g| {
                let mut o = json!({
                    "id": g.id,
                    "class": g.class.name(),
                    "box": [g.bbox.x, g.bbox.y, g.bbox.w, g.bbox.h],
                });
                if let Some(t) = g.text {
                    o["text"] = json!(t.as_str());
                    o["cap_px"] = json!(t.char_height_px);
                    o["quad"] = json!(t.quad);
                    o["blur_px"] = json!(t.blur_px);
                }
                o
            })
            .collect();
        frames.push(json!({ "sequence": seq, "objects": objects }));
    }
    let truth = json!({
        "sensor": [sw, sh],
        "image": [w, h],
        "scale": a.scale,
        "kind": a.config.kind.name(),
        "camera": a.config.camera.name(),
        "seed": a.config.seed,
        "fps": a.config.fps,
        "frames": frames,
    });
    let mut f = std::fs::File::create(a.out.join("truth.json"))?;
    writeln!(f, "{truth}")?;
    Ok(())
}
