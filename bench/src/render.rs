//! `fovea-bench-render`: the procedural scene renderer's speed per output pixel, for the
//! images the daemon and the evaluation ask of it (the FFoV and the spatial baseline's frame
//! of the whole field, full-resolution windows), on the three kinds of scene. Prints one table
//! of medians over `--iterations` renders of different frames.
//!
//! ```sh
//! cargo run --release -p fovea_bench --bin fovea-bench-render -- --iterations 30
//! ```

use std::time::Instant;

use anyhow::bail;
use clap::Parser;
use fovea_scene::{CameraMotion, ImageMut, PixelRect, Scene, SceneConfig, SceneKind};

#[derive(Debug, Parser)]
#[command(about = "Times the scene renderer per output pixel (medians)")]
struct Args {
    /// Renders per case (frames 0, 7, 14, ... of the scene).
    #[arg(long, default_value_t = 30)]
    iterations: usize,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if args.iterations == 0 {
        bail!("--iterations must be at least 1");
    }
    let scenes = [
        ("soccer, static", SceneConfig::default()),
        (
            "soccer, broadcast",
            SceneConfig { seed: 1001, camera: CameraMotion::Broadcast, ..SceneConfig::default() },
        ),
        (
            "road",
            SceneConfig {
                seed: 2001,
                kind: SceneKind::Road,
                players: 6,
                text_patches: 5,
                ..SceneConfig::default()
            },
        ),
    ];
    let all = PixelRect::new(0, 0, 1920, 1080);
    let cases = [
        ("FFoV 1/8 (whole field at 0.25x)", all, (480u32, 270u32)),
        ("spatial 1/4 (whole field at 0.5x)", all, (960, 540)),
        ("full frame (1x)", all, (1920, 1080)),
        ("ROI 480x270 (1x)", PixelRect::new(720, 405, 480, 270), (480, 270)),
    ];
    println!("| scene | image | output pixels | median ms | ns / pixel | Mpixel/s |");
    println!("| --- | --- | ---: | ---: | ---: | ---: |");
    for (name, config) in scenes {
        let scene = Scene::new(config)?;
        for (what, window, (w, h)) in cases {
            let mut buf = vec![0u8; (w * h * 3) as usize];
            let mut times = Vec::with_capacity(args.iterations);
            for i in 0..args.iterations {
                let mut img = ImageMut::rgb24(&mut buf, w, h);
                let t = Instant::now();
                scene.render(7 * i as u64, window, &mut img)?;
                times.push(t.elapsed().as_secs_f64());
            }
            let s = median(&mut times);
            let px = f64::from(w) * f64::from(h);
            println!(
                "| {name} | {what} | {px:.0} | {:.2} | {:.1} | {:.1} |",
                s * 1e3,
                s * 1e9 / px,
                px / s / 1e6
            );
        }
    }
    Ok(())
}
