//! `fovea dataset crops` (object crops for the ROI encoder) and `fovea dataset policy` (token
//! inputs and supervision for the Set Transformer), written as `.npy` files.

use std::io::BufWriter;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{Context as _, bail};
use fovea_eval::dataset::{PolicyDataSpec, PolicySample, SceneSamples, scene_samples};
use fovea_perception::BBox;
use fovea_perception::NmsMode;
use fovea_perception::detector::{DetectorConfig, FrameFormat, FrameView, YoloDetector};
use fovea_perception::learned::{DET_DIM, MOTION_DIM, RoiEncoder, crop_resized};
use fovea_scene::{ImageMut, ObjectClass, PixelRect, Scene, SceneConfig, SceneKind};
use half::f16;

use crate::npy;

fn save<T: npy::Element>(
    dir: &Path,
    name: &str,
    shape: &[usize],
    data: &[T],
) -> anyhow::Result<()> {
    let path = dir.join(name);
    let f = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = BufWriter::new(f);
    npy::write(&mut w, shape, data).with_context(|| format!("writing {}", path.display()))?;
    std::io::Write::flush(&mut w)?;
    Ok(())
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Writes `crops.npy` (`M × 3 × S × S`, u8) and `labels.npy` (`M`, u8 class index 0 ball,
/// 1 player, 2 referee, 3 text): objects cropped out of a full-resolution ROI-sized window
/// around them, exactly as the daemon crops them out of the ROI stream.
pub fn crops(
    out: &Path,
    count: u32,
    size: usize,
    seed: u64,
    roi: (u32, u32),
) -> anyhow::Result<()> {
    if count == 0 || size < 16 {
        bail!("need --count >= 1 and --size >= 16");
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (sw, sh) = (1920u32, 1080u32);
    let mut pixels = Vec::new();
    let mut gt = Vec::new();
    let mut data: Vec<u8> = Vec::with_capacity(count as usize * 3 * size * size);
    let mut labels = Vec::with_capacity(count as usize);
    let mut crop = vec![0.0f32; 3 * size * size];
    let mut per_class = [0usize; 4];
    let mut i = 0u64;
    while labels.len() < count as usize {
        i += 1;
        let h = |k: u64| splitmix(seed ^ splitmix(i.wrapping_mul(131).wrapping_add(k)));
        // The scene kinds the policy meets, in the detector images' shares.
        let (kind, camera) = crate::dataset::scene_kind(h(8));
        let road = kind == SceneKind::Road;
        let scene = Scene::new(SceneConfig {
            seed: h(1),
            sensor_width: sw,
            sensor_height: sh,
            fps: 30.0,
            kind,
            camera,
            players: if road { 4 + (h(2) % 5) as u32 } else { 8 + (h(2) % 15) as u32 },
            referees: u32::from(!road),
            ball: !road,
            text_patches: 3 + (h(3) % 6) as u32,
        })?;
        let seq = h(4) % 50_000;
        scene.ground_truth(seq, &mut gt);
        // Balance the classes: ask for the rarest class first.
        let want = (0..4).min_by_key(|c| per_class[*c]).unwrap_or(0);
        let pool: Vec<_> = gt
            .iter()
            .filter(|g| g.class.index() as usize == want)
            .filter(|g| g.bbox.w >= 3.0 && g.bbox.h >= 3.0)
            .filter(|g| g.bbox.w < roi.0 as f32 && g.bbox.h < roi.1 as f32)
            .filter(|g| {
                g.bbox.x >= 0.0
                    && g.bbox.y >= 0.0
                    && g.bbox.x + g.bbox.w <= sw as f32
                    && g.bbox.y + g.bbox.h <= sh as f32
            })
            .collect();
        if pool.is_empty() {
            continue;
        }
        let g = pool[(h(5) % pool.len() as u64) as usize];
        // An ROI window holding the object, at a random offset.
        let (rw, rh) = roi;
        let r = |k: u64| (h(k) >> 11) as f32 / (1u64 << 53) as f32;
        let x0 = (g.bbox.x + g.bbox.w - rw as f32).max(0.0);
        let x1 = g.bbox.x.min((sw - rw) as f32);
        let y0 = (g.bbox.y + g.bbox.h - rh as f32).max(0.0);
        let y1 = g.bbox.y.min((sh - rh) as f32);
        let wx = (x0 + (x1 - x0).max(0.0) * r(6)).floor() as u32;
        let wy = (y0 + (y1 - y0).max(0.0) * r(7)).floor() as u32;
        pixels.resize((rw * rh * 3) as usize, 0);
        let mut img = ImageMut::rgb24(&mut pixels, rw, rh);
        scene.render(seq, PixelRect::new(wx, wy, rw, rh), &mut img)?;
        let view = FrameView {
            data: &pixels,
            width: rw,
            height: rh,
            stride: rw as usize * 3,
            format: FrameFormat::Rgb24,
        };
        let rect = BBox::from_xywh(g.bbox.x - wx as f32, g.bbox.y - wy as f32, g.bbox.w, g.bbox.h);
        crop_resized(&view, &rect, size, &mut crop);
        data.extend(crop.iter().map(|v| v.round().clamp(0.0, 255.0) as u8));
        labels.push(g.class.index() as u8);
        per_class[want] += 1;
        if labels.len() % 500 == 0 {
            eprintln!("crops: {}/{count}", labels.len());
        }
    }
    save(out, "crops.npy", &[labels.len(), 3, size, size], &data)?;
    save(out, "labels.npy", &[labels.len()], &labels)?;
    let names = [ObjectClass::Ball, ObjectClass::Player, ObjectClass::Referee, ObjectClass::Text];
    println!(
        "wrote {} crops ({size}x{size}) to {}: {}",
        labels.len(),
        out.display(),
        names
            .iter()
            .zip(per_class)
            .map(|(n, c)| format!("{n:?} {c}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// Files and knobs of `fovea dataset policy`.
pub struct PolicyArgs<'a> {
    /// Output folder.
    pub out: &'a Path,
    /// Scenes to run.
    pub scenes: u32,
    /// Saliency detector.
    pub detector: &'a Path,
    /// ROI encoder.
    pub encoder: &'a Path,
    /// Worker threads.
    pub jobs: usize,
}

/// Runs `fovea dataset policy`.
pub fn policy(
    spec: &PolicyDataSpec,
    args: &PolicyArgs<'_>,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    if args.scenes == 0 {
        bail!("--scenes must be at least 1");
    }
    let det_bytes = std::fs::read(args.detector)
        .with_context(|| format!("reading {}", args.detector.display()))?;
    let enc_bytes = std::fs::read(args.encoder)
        .with_context(|| format!("reading {}", args.encoder.display()))?;
    let load = || -> anyhow::Result<(YoloDetector, RoiEncoder)> {
        let cfg = DetectorConfig {
            confidence: 0.25,
            nms_iou: 0.5,
            nms: NmsMode::ClassAware,
            ..DetectorConfig::default()
        };
        Ok((
            YoloDetector::new(&det_bytes, cfg).context("detector")?,
            RoiEncoder::new(&enc_bytes, 1).context("ROI encoder")?,
        ))
    };
    load()?;
    std::fs::create_dir_all(args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let next = AtomicU64::new(0);
    let done = AtomicU64::new(0);
    let results: Mutex<Vec<(u64, SceneSamples)>> = Mutex::new(Vec::new());
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let started = Instant::now();
    eprintln!(
        "fovea dataset policy: {} scenes x {} frames, {:?}, {} threads",
        args.scenes, spec.frames, spec.task, args.jobs
    );
    std::thread::scope(|s| {
        for _ in 0..args.jobs.max(1) {
            s.spawn(|| {
                let (mut det, mut enc) = match load() {
                    Ok(m) => m,
                    Err(e) => {
                        crate::common::lock(&errors).push(format!("{e:#}"));
                        return;
                    }
                };
                loop {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= u64::from(args.scenes) {
                        return;
                    }
                    match scene_samples(spec, i, &mut det, enc) {
                        Ok((v, back)) => {
                            enc = back;
                            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                            eprintln!(
                                "dataset policy: scene {d}/{} ({} samples, {} misnamed left out), {:.0} s",
                                args.scenes,
                                v.samples.len(),
                                v.misnamed,
                                started.elapsed().as_secs_f64()
                            );
                            crate::common::lock(&results).push((i, v));
                        }
                        Err(e) => {
                            crate::common::lock(&errors).push(format!("scene {i}: {e}"));
                            return;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = errors.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner).first()
    {
        bail!("{e}");
    }
    if stop.load(Ordering::Relaxed) {
        bail!("interrupted; nothing written");
    }
    let mut results = results.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
    results.sort_by_key(|r| r.0);
    let misnamed: usize = results.iter().map(|(_, r)| r.misnamed).sum();
    let samples: Vec<(u64, PolicySample)> =
        results.into_iter().flat_map(|(i, v)| v.samples.into_iter().map(move |s| (i, s))).collect();
    let Some((_, first)) = samples.first() else {
        bail!("no samples: every scene lacked a supervised step")
    };
    let n = spec.max_objects;
    let (to, tp) = (spec.history as usize, spec.horizon as usize);
    let r1 = first.tokens.roi.len() / (n * to);
    let g1 = first.tokens.global.len() / (n * to);
    let c = first.tokens.cond.len();
    let m = samples.len();
    let cat = |f: &dyn Fn(&PolicySample) -> &Vec<f32>| -> Vec<f32> {
        samples.iter().flat_map(|(_, s)| f(s).iter().copied()).collect()
    };
    let cat16 = |f: &dyn Fn(&PolicySample) -> &Vec<f32>| -> Vec<f16> {
        samples.iter().flat_map(|(_, s)| f(s).iter().map(|v| f16::from_f32(*v))).collect()
    };
    save(args.out, "roi.npy", &[m, n, to, r1], &cat16(&|s| &s.tokens.roi))?;
    save(args.out, "global.npy", &[m, n, to, g1], &cat16(&|s| &s.tokens.global))?;
    save(args.out, "det.npy", &[m, n, to, DET_DIM], &cat(&|s| &s.tokens.det))?;
    save(args.out, "motion.npy", &[m, n, tp, MOTION_DIM], &cat(&|s| &s.tokens.motion))?;
    save(args.out, "mask.npy", &[m, n], &cat(&|s| &s.tokens.mask))?;
    save(args.out, "cond.npy", &[m, c], &cat(&|s| &s.tokens.cond))?;
    save(args.out, "target.npy", &[m, tp, n], &cat(&|s| &s.target))?;
    save(args.out, "target_mask.npy", &[m, tp], &cat(&|s| &s.target_mask))?;
    let scene_ids: Vec<f32> = samples.iter().map(|(i, _)| *i as f32).collect();
    save(args.out, "scene.npy", &[m], &scene_ids)?;
    let supervised: f32 = samples.iter().map(|(_, s)| s.target_mask.iter().sum::<f32>()).sum();
    let meta = serde_json::json!({
        "task": format!("{:?}", spec.task).to_lowercase(),
        "samples": m,
        "scenes": args.scenes,
        "frames_per_scene": spec.frames,
        "seed": spec.seed,
        "budgets": spec.budgets,
        "history": to, "horizon": tp, "max_objects": n,
        "replan_interval": spec.replan_interval, "control_delay": spec.control_delay,
        "sample_every": spec.sample_every, "explore": spec.explore,
        "roi_dim": r1 - 1, "global_dim": g1 - 1, "cond_dim": c,
        "supervised_frames": supervised,
        "misnamed_left_out": misnamed,
        "detector": args.detector.display().to_string(),
        "encoder": args.encoder.display().to_string(),
        "seconds": started.elapsed().as_secs_f64(),
    });
    std::fs::write(args.out.join("meta.json"), serde_json::to_string_pretty(&meta)?)?;
    println!(
        "wrote {m} samples ({supervised:.0} supervised frames; {misnamed} misnamed steps left out) from {} scenes to {} in {:.0} s",
        args.scenes,
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
