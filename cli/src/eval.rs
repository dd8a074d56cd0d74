//! `fovea eval`: the evaluation harness over a file of scenes, with a progress bar; writes
//! `results.json` (every per-scene run, and the means with their bootstrap intervals),
//! `tables.md` and `plot.svg`.

use std::io::Write as _;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context as _, bail};
use fovea_eval::report::{aggregate, markdown, svg};
use fovea_eval::{
    EvalSpec, Kind, LearnedModels, Method, Models, RunResult, Source, Task, Video, progress_steps,
    replicate_full, run_scene_budget, scene_config,
};
use fovea_perception::NmsMode;
use fovea_perception::detector::{DetectorConfig, YoloDetector};
use fovea_perception::learned::{Decode, LearnedPolicy, RoiEncoder, SetTransformerNet};
use fovea_perception::ocr::{OcrConfig, TextReader};
use fovea_scene::Scene;

/// Files and knobs of one evaluation.
pub struct EvalArgs<'a> {
    /// Scenes file.
    pub scenes: &'a Path,
    /// Saliency detector (FFoV).
    pub detector: &'a Path,
    /// The text reader's detection and recognition models (loaded when a scene has the text
    /// task; `scripts/fetch-ocr-models.sh` fetches them).
    pub ocr: (&'a Path, &'a Path),
    /// Output folder.
    pub out: &'a Path,
    /// Worker threads.
    pub jobs: usize,
    /// The learned policy's networks (loaded when the spec lists `learned`).
    pub learned: LearnedPaths<'a>,
}

/// Where the learned policy's networks are.
pub struct LearnedPaths<'a> {
    /// ROI encoder.
    pub encoder: &'a Path,
    /// Tracking policy.
    pub tracking: &'a Path,
    /// Text policy.
    pub text: &'a Path,
    /// How the tracking and the text policy's logits become windows.
    pub decode: (Decode, Decode),
}

struct LearnedBytes {
    encoder: Vec<u8>,
    tracking: Vec<u8>,
    text: Vec<u8>,
    decode: (Decode, Decode),
}

impl LearnedBytes {
    fn read(p: &LearnedPaths<'_>) -> anyhow::Result<Self> {
        let r = |path: &Path| {
            std::fs::read(path).with_context(|| {
                format!(
                    "reading {} (the spec lists `learned`; train it with `train/train.sh policy` or remove `learned` from the methods)",
                    path.display()
                )
            })
        };
        Ok(Self {
            encoder: r(p.encoder)?,
            tracking: r(p.tracking)?,
            text: r(p.text)?,
            decode: p.decode,
        })
    }

    fn load(&self) -> anyhow::Result<LearnedModels> {
        // Each policy reads its crops with an encoder of its own (the same network).
        let policy = |bytes: &[u8], what: &str, decode| -> anyhow::Result<LearnedPolicy> {
            let net = SetTransformerNet::new(bytes, 1).with_context(|| format!("{what} policy"))?;
            let encoder = RoiEncoder::new(&self.encoder, 1).context("ROI encoder")?;
            Ok(LearnedPolicy::new(net, decode).with_encoder(encoder))
        };
        Ok(LearnedModels {
            tracking: policy(&self.tracking, "tracking", self.decode.0)?,
            text: policy(&self.text, "text", self.decode.1)?,
            errors: Vec::new(),
        })
    }
}

fn load(bytes: &[u8], confidence: f32) -> anyhow::Result<YoloDetector> {
    let cfg = DetectorConfig {
        confidence,
        nms_iou: 0.5,
        nms: NmsMode::ClassAware,
        ..DetectorConfig::default()
    };
    Ok(YoloDetector::new(bytes, cfg)?)
}

fn reader(det: &[u8], rec: &[u8]) -> anyhow::Result<TextReader> {
    Ok(TextReader::new(det, rec, OcrConfig::default())?)
}

/// Runs `fovea eval`.
pub fn run(args: &EvalArgs<'_>, stop: &AtomicBool) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(args.scenes)
        .with_context(|| format!("reading {}", args.scenes.display()))?;
    let spec = EvalSpec::parse(&text).with_context(|| format!("{}", args.scenes.display()))?;
    let det_bytes = std::fs::read(args.detector)
        .with_context(|| format!("reading {}", args.detector.display()))?;
    // Fail early on a bad model, before any worker starts.
    load(&det_bytes, spec.confidence).context("saliency detector")?;
    let text = spec.scenes.iter().any(|s| spec.tasks_of(s).contains(&Task::Text));
    let ocr_bytes = if text {
        let r = |p: &Path| {
            std::fs::read(p).with_context(|| {
                format!(
                    "reading {} (fetch the text reader's models with scripts/fetch-ocr-models.sh)",
                    p.display()
                )
            })
        };
        let b = (r(args.ocr.0)?, r(args.ocr.1)?);
        reader(&b.0, &b.1).context("text reader")?;
        Some(b)
    } else {
        None
    };
    let learned_bytes = if spec.methods.contains(&Method::Learned) {
        let b = LearnedBytes::read(&args.learned)?;
        b.load()?;
        Some(b)
    } else {
        None
    };
    // Footage is loaded once, before the workers start (the evaluation itself reads no file).
    let base = args.scenes.parent().unwrap_or_else(|| Path::new("."));
    let mut videos: Vec<Option<Video>> = Vec::with_capacity(spec.scenes.len());
    for s in &spec.scenes {
        videos.push(match (s.kind, &s.video, &s.reference) {
            (Kind::Video, Some(v), Some(r)) => {
                eprintln!(
                    "fovea eval: loading footage {v} (frames {}..{})",
                    s.start_frame,
                    s.start_frame + u64::from(spec.frames)
                );
                let video = crate::footage::load(
                    &base.join(v),
                    &base.join(r),
                    s.start_frame,
                    u64::from(spec.frames),
                )
                .with_context(|| format!("scene {}", s.seed))?;
                Some(video)
            }
            _ => None,
        });
    }
    std::fs::create_dir_all(args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;

    let jobs: Vec<(usize, f64)> =
        (0..spec.scenes.len()).flat_map(|s| spec.budgets.iter().map(move |b| (s, *b))).collect();
    let total: usize = jobs.iter().map(|&(s, b)| progress_steps(&spec, &spec.scenes[s], b)).sum();
    let done = AtomicUsize::new(0);
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<RunResult>> = Mutex::new(Vec::new());
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let started = Instant::now();
    let progress = |what: &str| {
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        let frac = d as f64 / total as f64;
        let eta = started.elapsed().as_secs_f64() / frac * (1.0 - frac);
        let filled = (frac * 30.0) as usize;
        eprint!(
            "\r[{}{}] {:>3}% ETA {:>4.0} s  {:<60}",
            "#".repeat(filled),
            "-".repeat(30 - filled.min(30)),
            (frac * 100.0) as u32,
            eta,
            what.chars().take(60).collect::<String>()
        );
        std::io::stderr().flush().ok();
    };
    eprintln!(
        "fovea eval: {} scenes x {} budgets x {} methods, {} frames each, {} threads",
        spec.scenes.len(),
        spec.budgets.len(),
        spec.methods.len(),
        spec.frames,
        args.jobs
    );
    std::thread::scope(|s| {
        for _ in 0..args.jobs.max(1) {
            s.spawn(|| {
                let mut sal = match load(&det_bytes, spec.confidence) {
                    Ok(d) => d,
                    Err(e) => {
                        crate::common::lock(&errors).push(format!("{e:#}"));
                        return;
                    }
                };
                let mut ocr = match ocr_bytes.as_ref().map(|(d, r)| reader(d, r)).transpose() {
                    Ok(r) => r,
                    Err(e) => {
                        crate::common::lock(&errors).push(format!("text reader: {e:#}"));
                        return;
                    }
                };
                let mut learned = match learned_bytes.as_ref().map(LearnedBytes::load).transpose() {
                    Ok(l) => l,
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
                    let Some(&(scene, budget)) = jobs.get(i) else { return };
                    let mut report = |w: &str| progress(w);
                    let mut models = Models {
                        saliency: &mut sal,
                        reader: ocr.as_mut(),
                        learned: learned.as_mut(),
                        errors: Vec::new(),
                    };
                    let sc = &spec.scenes[scene];
                    let source = match &videos[scene] {
                        Some(v) => Source::Video(v),
                        None => match Scene::new(scene_config(&spec, sc)) {
                            Ok(s) => Source::Scene(s.into()),
                            Err(e) => {
                                crate::common::lock(&errors)
                                    .push(format!("scene {}: {e}", sc.seed));
                                return;
                            }
                        },
                    };
                    let r = run_scene_budget(&spec, sc, &source, budget, &mut models, &mut report);
                    if let Some(e) = models.errors.first() {
                        crate::common::lock(&errors).push(e.clone());
                        return;
                    }
                    if let Some(m) = learned.as_mut()
                        && let Some(e) = m.errors.drain(..).next()
                    {
                        crate::common::lock(&errors).push(format!("learned policy: {e}"));
                        return;
                    }
                    crate::common::lock(&results).extend(r);
                }
            });
        }
    });
    eprintln!();
    let errors = errors.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(e) = errors.first() {
        bail!("a worker failed: {e}");
    }
    if stop.load(Ordering::Relaxed) {
        bail!("interrupted; nothing written");
    }
    let mut results = results.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
    replicate_full(&spec, &mut results);
    results.sort_by(|a, b| {
        (a.seed, a.task, a.method)
            .cmp(&(b.seed, b.task, b.method))
            .then(a.budget.total_cmp(&b.budget))
    });
    let cells = aggregate(&results, spec.bootstrap);
    let methods = &spec.methods;
    let tasks: Vec<Task> =
        spec.tasks.iter().copied().filter(|t| results.iter().any(|r| r.task == *t)).collect();
    let md = markdown(&cells, &spec.budgets, methods, &tasks);
    let json = serde_json::json!({
        "spec": spec,
        "detector": args.detector.display().to_string(),
        "learned_decode": {
            "tracking": format!("{:?}", args.learned.decode.0),
            "text": format!("{:?}", args.learned.decode.1),
        },
        "downstream": {
            "tracker": "fovea_perception::sot::CorrelationTracker (KCF family, default settings)",
            "text_reader": [args.ocr.0.display().to_string(), args.ocr.1.display().to_string()],
        },
        "seconds": started.elapsed().as_secs_f64(),
        "means": cells,
        "runs": results,
    });
    std::fs::write(args.out.join("results.json"), serde_json::to_string_pretty(&json)?)?;
    std::fs::write(args.out.join("tables.md"), &md)?;
    std::fs::write(args.out.join("plot.svg"), svg(&cells, &spec.budgets, methods, &tasks))?;
    println!("{md}");
    println!(
        "{} runs in {:.0} s; results.json, tables.md and plot.svg in {}",
        results.len(),
        started.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}
