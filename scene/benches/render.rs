//! `cargo bench -p fovea_scene --bench render`: the renderer's cost per output pixel, for the
//! read-outs the daemon's mock sensor makes (the FFoV of the whole field, and an ROI at full
//! resolution that moves every frame) and those the evaluation makes, on every kind of scene
//! and on the 200 MP sensor. [`Scene::render_per_pixel`] (every pixel evaluated: the
//! renderer before issue 17, and the reference), [`Scene::render`] (one call, from column
//! tables) and [`Renderer`] (a still camera's background kept; on one thread and on all
//! cores) render the same frames, alternating call by call in one run, and their bytes are
//! compared. Prints one table of medians and means.
//!
//! ```sh
//! cargo bench -p fovea_scene --bench render -- --frames 30 [--only '200 MP']
//! ```
#![allow(clippy::unwrap_used)] // a bench fails loudly

use std::time::Instant;

use fovea_scene::{CameraMotion, ImageMut, PixelRect, Renderer, Scene, SceneConfig, SceneKind};

struct Case {
    name: &'static str,
    config: SceneConfig,
    /// Output size of the whole-field read-out.
    ffov: (u32, u32),
    /// Size of the full-resolution window.
    roi: (u32, u32),
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Times of one read-out by the three paths.
#[derive(Default)]
struct Times {
    scene: Vec<f64>,
    single: Vec<f64>,
    renderer: Vec<f64>,
    threaded: Vec<f64>,
}

fn main() {
    let mut frames = 30usize;
    let mut only = String::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--frames" => frames = args.next().and_then(|v| v.parse().ok()).unwrap_or(0),
            "--only" => only = args.next().unwrap_or_default(),
            "--bench" => {}
            other => {
                eprintln!(
                    "usage: render [--frames N] [--only SCENE-NAME-PART]   (unknown argument {other:?})"
                );
                std::process::exit(2);
            }
        }
    }
    if frames < 2 {
        eprintln!("--frames must be at least 2");
        std::process::exit(2);
    }
    let soccer = SceneConfig::default();
    let cases = [
        Case { name: "soccer, static", config: soccer.clone(), ffov: (480, 270), roi: (480, 270) },
        Case {
            name: "soccer, broadcast",
            config: SceneConfig { seed: 1001, camera: CameraMotion::Broadcast, ..soccer.clone() },
            ffov: (480, 270),
            roi: (480, 270),
        },
        Case {
            name: "road",
            config: SceneConfig {
                seed: 2001,
                kind: SceneKind::Road,
                players: 6,
                text_patches: 5,
                ..soccer.clone()
            },
            ffov: (480, 270),
            roi: (480, 270),
        },
        Case {
            name: "soccer, static, 200 MP",
            config: SceneConfig {
                sensor_width: 16384,
                sensor_height: 12288,
                fps: 15.0,
                ..soccer.clone()
            },
            ffov: (4096, 3072),
            roi: (4096, 3072),
        },
    ];
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    println!(
        "| scene | read-out | output pixels | per pixel (Scene::render_per_pixel) median ms | \
         Scene::render (one call, column tables) median ms | Renderer median ms | \
         Renderer mean ms | Renderer, {threads} threads, median ms | mean ms | ns / pixel \
         (render → Renderer, {threads} threads, medians) | Mpixel/s ({threads} threads, mean) | \
         speed-up ({threads} threads, medians) |"
    );
    println!("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for case in cases.iter().filter(|c| c.name.contains(only.as_str())) {
        let scene = Scene::new(case.config.clone()).unwrap();
        let mut renderer = Renderer::new(scene.clone());
        let mut threaded = Renderer::new(scene.clone()).with_threads(threads);
        let (sw, sh) = (case.config.sensor_width, case.config.sensor_height);
        let all = PixelRect::new(0, 0, sw, sh);
        let (mut ffov_t, mut roi_t) = (Times::default(), Times::default());
        let mut a = vec![0u8; (case.ffov.0 * case.ffov.1 * 3) as usize];
        let mut b = a.clone();
        for seq in 0..frames as u64 {
            // The ROI walks around the field by 2 % of the sensor's width a frame.
            let step = (sw / 50).max(1);
            let span_x = sw - case.roi.0;
            let span_y = sh - case.roi.1;
            let t = seq * u64::from(step);
            let x = (t % u64::from(2 * span_x)) as u32;
            let x = if x > span_x { 2 * span_x - x } else { x };
            let y = ((t / 3) % u64::from(span_y.max(1))) as u32;
            let roi = PixelRect::new(x, y, case.roi.0, case.roi.1);
            for (window, (w, h), times) in
                [(all, case.ffov, &mut ffov_t), (roi, case.roi, &mut roi_t)]
            {
                let len = (w * h * 3) as usize;
                a.resize(len, 0);
                b.resize(len, 0);
                let start = Instant::now();
                scene
                    .render_per_pixel(seq, window, &mut ImageMut::rgb24(&mut a[..len], w, h))
                    .unwrap();
                times.scene.push(start.elapsed().as_secs_f64());
                let start = Instant::now();
                scene.render(seq, window, &mut ImageMut::rgb24(&mut b[..len], w, h)).unwrap();
                times.single.push(start.elapsed().as_secs_f64());
                assert!(a[..len] == b[..len], "{}: frame {seq} {window:?} differs", case.name);
                let start = Instant::now();
                renderer.render(seq, window, &mut ImageMut::rgb24(&mut b[..len], w, h)).unwrap();
                times.renderer.push(start.elapsed().as_secs_f64());
                assert!(a[..len] == b[..len], "{}: frame {seq} {window:?} differs", case.name);
                let start = Instant::now();
                threaded.render(seq, window, &mut ImageMut::rgb24(&mut b[..len], w, h)).unwrap();
                times.threaded.push(start.elapsed().as_secs_f64());
                assert!(a[..len] == b[..len], "{}: frame {seq} {window:?} differs", case.name);
            }
        }
        for (what, (w, h), mut t) in
            [("FFoV (whole field)", case.ffov, ffov_t), ("ROI at 1x, moving", case.roi, roi_t)]
        {
            let px = f64::from(w) * f64::from(h);
            let ms = median(&mut t.scene);
            let single = median(&mut t.single);
            let (mr, mean_r) = (median(&mut t.renderer), mean(&t.renderer));
            let (mt, mean_t) = (median(&mut t.threaded), mean(&t.threaded));
            println!(
                "| {} | {what} {w}x{h} | {px:.0} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | \
                 {:.1} → {:.2} | {:.0} | {:.1}x |",
                case.name,
                ms * 1e3,
                single * 1e3,
                mr * 1e3,
                mean_r * 1e3,
                mt * 1e3,
                mean_t * 1e3,
                ms * 1e9 / px,
                mt * 1e9 / px,
                px / mean_t / 1e6,
                ms / mt
            );
        }
        eprintln!("{}: {} MB of background kept", case.name, renderer.stored_bytes() >> 20);
    }
}
