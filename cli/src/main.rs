//! `fovea`: inspect and record fovead's shared-memory streams.

mod common;
mod composite;
mod dataset;
mod eval;
mod footage;
mod image;
mod list;
mod npy;
mod policy_data;
mod record;
mod scene;
mod snapshot;
mod stat;
mod track;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use fovea_shm::{Shm, ShmConfig};

#[derive(Debug, Parser)]
#[command(
    name = "fovea",
    version,
    about = "Client for fovead's shared-memory streams (iceoryx2 0.10.0)"
)]
struct Args {
    /// iceoryx2 config file (root path, prefix); must match the daemon's. Default: iceoryx2's
    /// own lookup. Also $FOVEA_IOX2_CONFIG.
    #[arg(long, global = true, env = "FOVEA_IOX2_CONFIG", value_name = "FILE")]
    iceoryx2_config: Option<PathBuf>,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Streams (services), their types, publishers and subscribers.
    List {
        /// JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Per stream: fps, drops, capture-to-receipt latency p50/p99, control delay.
    Stat {
        /// Camera name (default: the only one running).
        #[arg(long)]
        camera: Option<String>,
        /// Seconds between reports.
        #[arg(long, default_value_t = 1.0)]
        interval: f64,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
        /// One JSON object per report.
        #[arg(long)]
        json: bool,
    },
    /// The composite stream: each FFoV upsampled with the ROI of its sequence pasted at its
    /// window, published as fovea/<camera>/composite for consumers of one image per frame.
    Composite {
        /// Camera name (default: the only one running).
        #[arg(long)]
        camera: Option<String>,
        /// Composite width (with --height; default: the sensor at the ROI's scale, at most
        /// 3840 on the longer side).
        #[arg(long, requires = "height")]
        width: Option<u32>,
        /// Composite height.
        #[arg(long, requires = "width")]
        height: Option<u32>,
        /// Subscribers the composite service takes.
        #[arg(long, default_value_t = 8)]
        max_subscribers: usize,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
        /// Seconds to wait for the daemon's streams.
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
    },
    /// The FFoV with the applied ROI drawn, and the ROI crop, as PNG.
    Snapshot {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Camera name (default: the only one running).
        #[arg(long)]
        camera: Option<String>,
        /// Seconds to wait for frames.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
    /// A PNG sequence of both streams plus the headers (CSV or JSON) and plans.
    Record {
        /// Frames per stream.
        #[arg(long)]
        frames: u64,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Camera name (default: the only one running).
        #[arg(long)]
        camera: Option<String>,
        /// Header file format.
        #[arg(long, value_enum, default_value_t = record::HeaderFormat::Csv)]
        format: record::HeaderFormat,
        /// Seconds without frames before giving up.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
    /// The tracker on a MOTChallenge detection file (`frame,id,x,y,w,h,conf,...`).
    Track {
        /// Detections (MOT text format).
        #[arg(long)]
        det: PathBuf,
        /// Output tracks (MOT text format).
        #[arg(long)]
        out: PathBuf,
        /// SORT's published settings (IoU 0.3, max age 1, min hits 3) instead of the paper's.
        #[arg(long)]
        sort: bool,
        /// Smallest IoU for a match (default 0.1, or 0.3 with --sort).
        #[arg(long)]
        min_iou: Option<f32>,
        /// Frames a track survives unmatched (default 30, or 1 with --sort).
        #[arg(long)]
        max_age: Option<u32>,
        /// Matches before a track is reported (default 3).
        #[arg(long)]
        min_hits: Option<u32>,
        /// Kalman process noise: std. dev. per frame, fraction of the box height (default 0.001).
        #[arg(long)]
        process_noise: Option<f32>,
        /// Kalman measurement noise: std. dev., fraction of the box height (default 0.01).
        #[arg(long)]
        measurement_noise: Option<f32>,
    },
    /// The evaluation harness: every policy and baseline on the scenes of a file, at every
    /// pixel budget, scored against ground truth (no daemon needed).
    Eval {
        /// Scenes, budgets, methods and tasks (TOML).
        #[arg(long, default_value = "eval/scenes/default.toml")]
        scenes: PathBuf,
        /// Saliency detector (ONNX) run on the FFoV.
        #[arg(long, default_value = "models/detector/fovea-yolo11n-det-480x288.onnx")]
        detector: PathBuf,
        /// The downstream text reader's detection model (PP-OCRv4, ONNX).
        #[arg(long, default_value = "models/ocr/ch_PP-OCRv4_det_infer.onnx")]
        ocr_det: PathBuf,
        /// The downstream text reader's recognition model (PP-OCRv4, ONNX).
        #[arg(long, default_value = "models/ocr/ch_PP-OCRv4_rec_infer.onnx")]
        ocr_rec: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "eval-out")]
        out: PathBuf,
        /// ROI encoder of the learned policy (ONNX).
        #[arg(long, default_value = "models/policy/fovea-mobilenetv3-small-roi96.onnx")]
        roi_encoder: PathBuf,
        /// Learned policy for the tracking tasks (ONNX).
        #[arg(long, default_value = "models/policy/fovea-policy-tracking.onnx")]
        policy_tracking: PathBuf,
        /// Learned policy for reading text (ONNX).
        #[arg(long, default_value = "models/policy/fovea-policy-text.onnx")]
        policy_text: PathBuf,
        /// How the tracking policy's logits become windows: the most likely object per frame,
        /// or a sample of each frame's softmax (seeded per run, so runs repeat).
        #[arg(long, value_enum, default_value_t = DecodeArg::Argmax)]
        decode_tracking: DecodeArg,
        /// The same for the text policy. Sampling by default: on the development scenes
        /// (`eval/scenes/dev.toml`, road) it read more words than the argmax at 1/8 and 1/16
        /// (`docs/evaluation.md`, issue 14).
        #[arg(long, value_enum, default_value_t = DecodeArg::Sample)]
        decode_text: DecodeArg,
        /// Worker threads.
        #[arg(long, default_value_t = 2)]
        jobs: usize,
    },
    /// Training data rendered by the scene (no daemon needed).
    #[command(subcommand)]
    Dataset(DatasetCommand),
    /// Frames of a procedural scene as PNG files with their ground truth (`truth.json`).
    Scene {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// `soccer` or `road`.
        #[arg(long, default_value = "soccer")]
        kind: String,
        /// Soccer camera: `static` or `broadcast`.
        #[arg(long, default_value = "static")]
        camera: String,
        /// Scene seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// First frame.
        #[arg(long, default_value_t = 0)]
        start: u64,
        /// Frames to write.
        #[arg(long, default_value_t = 30)]
        frames: u64,
        /// Output pixels per sensor pixel.
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
        /// Sensor width.
        #[arg(long, default_value_t = 1920)]
        width: u32,
        /// Sensor height.
        #[arg(long, default_value_t = 1080)]
        height: u32,
        /// Soccer: players; road: pedestrians.
        #[arg(long)]
        players: Option<u32>,
        /// Soccer: boards; road: signs per 60 m.
        #[arg(long)]
        text_patches: Option<u32>,
        /// Worker threads (default: one per core).
        #[arg(long)]
        jobs: Option<usize>,
    },
}

#[derive(Debug, Subcommand)]
enum DatasetCommand {
    /// FFoV frames with YOLO labels (ball, player, referee, text) for the saliency detector.
    Detector {
        /// Output folder (images/, labels/, data.yaml).
        #[arg(long)]
        out: PathBuf,
        /// Training images.
        #[arg(long, default_value_t = 800)]
        train: u32,
        /// Validation images.
        #[arg(long, default_value_t = 200)]
        val: u32,
        /// Seed of the data set.
        #[arg(long, default_value_t = 2026)]
        seed: u64,
        /// Sensor width.
        #[arg(long, default_value_t = 1920)]
        width: u32,
        /// Sensor height.
        #[arg(long, default_value_t = 1080)]
        height: u32,
        /// The default FFoV scale (three images in five).
        #[arg(long, default_value_t = 0.25)]
        scale: f64,
        /// Other FFoV scales, for the rest of the images (the FFoV at the evaluation's other
        /// pixel budgets: 1/4, 1/16, 1/32).
        #[arg(long, value_delimiter = ',', default_value = "0.3536,0.1768,0.125")]
        extra_scales: Vec<f64>,
        /// Smallest box side in image pixels (smaller boxes are grown around their centre; 8 is
        /// the detector's finest stride).
        #[arg(long, default_value_t = 8.0)]
        min_box: f32,
        /// `detect` (four classes) or `obb` (text only, oriented boxes).
        #[arg(long, value_enum, default_value_t = dataset::LabelKind::Detect)]
        labels: dataset::LabelKind,
    },
    /// Fine-tuning data for the saliency detector from recorded footage: frames at FFoV scale,
    /// their detections (MOTChallenge text) as labels of the people class.
    Footage {
        /// Output folder (images/, labels/, data.yaml).
        #[arg(long)]
        out: PathBuf,
        /// Folder of the footage's PNG frames.
        #[arg(long)]
        frames: PathBuf,
        /// Detections (MOTChallenge text).
        #[arg(long)]
        det: PathBuf,
        /// First frame used (from 1).
        #[arg(long, default_value_t = 1)]
        first: u64,
        /// Last frame used.
        #[arg(long)]
        last: u64,
        /// FFoV scales (every training frame at each; validation frames at the first).
        #[arg(long, value_delimiter = ',', default_value = "0.25,0.3536,0.1768")]
        scales: Vec<f64>,
        /// Every this many frames is a validation frame.
        #[arg(long, default_value_t = 5)]
        val_every: u64,
        /// Smallest box side in image pixels.
        #[arg(long, default_value_t = 8.0)]
        min_box: f32,
    },
    /// Object crops (`crops.npy`, `labels.npy`) cut out of full-resolution ROI windows, for
    /// training the learned policy's ROI encoder.
    Crops {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Crops.
        #[arg(long, default_value_t = 6000)]
        count: u32,
        /// Crop side in pixels (the encoder's input).
        #[arg(long, default_value_t = 96)]
        size: usize,
        /// Seed.
        #[arg(long, default_value_t = 2028)]
        seed: u64,
    },
    /// Token inputs and supervision targets (`.npy`) of the learned policy, from scenes run in
    /// lock-step through the detector, tracker and ROI encoder (`docs/policy.md`).
    Policy {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// `tracking` (keep the conditioned target in the ROI) or `text` (read unread text).
        #[arg(long, value_enum)]
        task: PolicyTaskArg,
        /// Scenes.
        #[arg(long, default_value_t = 40)]
        scenes: u32,
        /// Frames per scene.
        #[arg(long, default_value_t = 240)]
        frames: u32,
        /// A sample every this many frames.
        #[arg(long, default_value_t = 4)]
        sample_every: u32,
        /// Probability that the behaviour policy explores at a replan.
        #[arg(long, default_value_t = 0.5)]
        explore: f64,
        /// Seed (training scenes are drawn from it).
        #[arg(long, default_value_t = 2029)]
        seed: u64,
        /// Saliency detector (ONNX).
        #[arg(long, default_value = "models/detector/fovea-yolo11n-det-480x288.onnx")]
        detector: PathBuf,
        /// ROI encoder (ONNX).
        #[arg(long, default_value = "models/policy/fovea-mobilenetv3-small-roi96.onnx")]
        roi_encoder: PathBuf,
        /// Worker threads.
        #[arg(long, default_value_t = 2)]
        jobs: usize,
    },
}

/// `fovea dataset policy --task`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum PolicyTaskArg {
    /// Conditioned target tracking.
    Tracking,
    /// Text reading.
    Text,
}

/// `fovea eval --decode-tracking / --decode-text`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum DecodeArg {
    /// The most likely object per frame.
    Argmax,
    /// A sample of each frame's softmax (seed 1 at the start of every run).
    Sample,
}

impl DecodeArg {
    fn decode(self) -> fovea_perception::learned::Decode {
        match self {
            Self::Argmax => fovea_perception::learned::Decode::Argmax,
            Self::Sample => fovea_perception::learned::Decode::Sample { seed: 1 },
        }
    }
}

/// Offline commands (dataset, track) return before shared memory is opened.
fn unreachable_offline() -> anyhow::Result<()> {
    anyhow::bail!("internal: offline commands are handled before opening shared memory")
}

fn seconds(v: f64, what: &str) -> anyhow::Result<Duration> {
    Duration::try_from_secs_f64(v)
        .map_err(|_| anyhow::anyhow!("{what} must be a non-negative number of seconds, got {v}"))
}

fn main() -> ExitCode {
    let args = Args::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("FOVEA_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("error")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fovea: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let stop = common::stop_flag()?;
    if let Command::Dataset(DatasetCommand::Detector {
        out,
        train,
        val,
        seed,
        width,
        height,
        scale,
        extra_scales,
        min_box,
        labels,
    }) = &args.command
    {
        let spec = dataset::DatasetSpec {
            train: *train,
            val: *val,
            seed: *seed,
            sensor: (*width, *height),
            scale: *scale,
            extra_scales: extra_scales.clone(),
            min_box: *min_box,
            kind: *labels,
        };
        return dataset::run(&spec, out);
    }
    if let Command::Dataset(DatasetCommand::Footage {
        out,
        frames,
        det,
        first,
        last,
        scales,
        val_every,
        min_box,
    }) = &args.command
    {
        let spec = dataset::FootageSpec {
            frames,
            detections: det,
            first: *first,
            last: *last,
            scales: scales.clone(),
            val_every: *val_every,
            min_box: *min_box,
        };
        return dataset::footage(&spec, out);
    }
    if let Command::Dataset(DatasetCommand::Crops { out, count, size, seed }) = &args.command {
        return policy_data::crops(out, *count, *size, *seed, (480, 270));
    }
    if let Command::Dataset(DatasetCommand::Policy {
        out,
        task,
        scenes,
        frames,
        sample_every,
        explore,
        seed,
        detector,
        roi_encoder,
        jobs,
    }) = &args.command
    {
        if *frames < 2 || *sample_every == 0 || !(0.0..=1.0).contains(explore) {
            anyhow::bail!("need --frames >= 2, --sample-every >= 1 and --explore in [0, 1]");
        }
        let spec = fovea_eval::dataset::PolicyDataSpec {
            task: match task {
                PolicyTaskArg::Tracking => fovea_eval::dataset::PolicyTask::Tracking,
                PolicyTaskArg::Text => fovea_eval::dataset::PolicyTask::Text,
            },
            seed: *seed,
            sensor: [1920, 1080],
            fps: 30.0,
            frames: *frames,
            budgets: vec![0.25, 0.125, 0.0625],
            history: 4,
            horizon: 16,
            replan_interval: 8,
            control_delay: 4,
            sample_every: *sample_every,
            explore: *explore,
            text_min_height_px: 12.0,
            max_objects: 25,
        };
        let a = policy_data::PolicyArgs {
            out,
            scenes: *scenes,
            detector,
            encoder: roi_encoder,
            jobs: *jobs,
        };
        return policy_data::policy(&spec, &a, &stop);
    }
    if let Command::Track {
        det,
        out,
        sort,
        min_iou,
        max_age,
        min_hits,
        process_noise,
        measurement_noise,
    } = &args.command
    {
        let mut cfg = if *sort {
            fovea_perception::TrackerConfig::sort()
        } else {
            fovea_perception::TrackerConfig::default()
        };
        if let Some(v) = min_iou {
            cfg.min_iou = *v;
        }
        if let Some(v) = max_age {
            cfg.max_age = *v;
        }
        if let Some(v) = min_hits {
            cfg.min_hits = *v;
        }
        if let Some(v) = process_noise {
            cfg.kalman.process_noise = *v;
        }
        if let Some(v) = measurement_noise {
            cfg.kalman.measurement_noise = *v;
        }
        if !(0.0..=1.0).contains(&cfg.min_iou)
            || cfg.kalman.process_noise <= 0.0
            || cfg.kalman.measurement_noise <= 0.0
        {
            anyhow::bail!("--min-iou must be in [0, 1] and the noise levels positive");
        }
        track::run(det, out, cfg)?;
        return Ok(());
    }
    if let Command::Scene {
        out,
        kind,
        camera,
        seed,
        start,
        frames,
        scale,
        width,
        height,
        players,
        text_patches,
        jobs,
    } = &args.command
    {
        let kind = fovea_scene::SceneKind::from_name(kind)
            .ok_or_else(|| anyhow::anyhow!("--kind: unknown scene {kind:?}; use soccer or road"))?;
        let camera = fovea_scene::CameraMotion::from_name(camera).ok_or_else(|| {
            anyhow::anyhow!("--camera: unknown camera {camera:?}; use static or broadcast")
        })?;
        let d = fovea_scene::SceneConfig::default();
        let config = fovea_scene::SceneConfig {
            seed: *seed,
            sensor_width: *width,
            sensor_height: *height,
            kind,
            camera,
            players: players.unwrap_or(if kind == fovea_scene::SceneKind::Road {
                6
            } else {
                d.players
            }),
            text_patches: text_patches.unwrap_or(d.text_patches),
            ..d
        };
        return scene::run(&scene::SceneArgs {
            config,
            start: *start,
            frames: *frames,
            scale: *scale,
            out,
            jobs: jobs.unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
            }),
        });
    }
    if let Command::Eval {
        scenes,
        detector,
        ocr_det,
        ocr_rec,
        out,
        jobs,
        roi_encoder,
        policy_tracking,
        policy_text,
        decode_tracking,
        decode_text,
    } = &args.command
    {
        let a = eval::EvalArgs {
            scenes,
            detector,
            ocr: (ocr_det, ocr_rec),
            out,
            jobs: *jobs,
            learned: eval::LearnedPaths {
                encoder: roi_encoder,
                tracking: policy_tracking,
                text: policy_text,
                decode: (decode_tracking.decode(), decode_text.decode()),
            },
        };
        return eval::run(&a, &stop);
    }
    let shm = Shm::new("fovea_cli", &ShmConfig { iceoryx2_config: args.iceoryx2_config })?;
    match args.command {
        Command::List { json } => list::run(&shm, json),
        Command::Stat { camera, interval, duration, json } => {
            let camera = common::resolve_camera(&shm, camera.as_deref())?;
            let duration = duration.map(|d| seconds(d, "--duration")).transpose()?;
            stat::run(
                &shm,
                &camera,
                seconds(interval, "--interval")?.max(Duration::from_millis(100)),
                duration,
                json,
                &stop,
            )
        }
        Command::Composite { camera, width, height, max_subscribers, duration, timeout } => {
            let camera = common::resolve_camera(&shm, camera.as_deref())?;
            let size = match (width, height) {
                (Some(w), Some(h)) if w > 0 && h > 0 && w <= 16384 && h <= 12288 => Some((w, h)),
                (None, None) => None,
                _ => {
                    anyhow::bail!("--width and --height: 1..=16384 and 1..=12288, both or neither")
                }
            };
            anyhow::ensure!(
                (1..=64).contains(&max_subscribers),
                "--max-subscribers: 1..=64, got {max_subscribers}"
            );
            let options = composite::Options {
                size,
                max_subscribers,
                duration: duration.map(|d| seconds(d, "--duration")).transpose()?,
                timeout: seconds(timeout, "--timeout")?,
            };
            composite::run(&shm, &camera, &options, &stop)
        }
        Command::Snapshot { out, camera, timeout } => {
            let camera = common::resolve_camera(&shm, camera.as_deref())?;
            snapshot::run(&shm, &camera, &out, seconds(timeout, "--timeout")?, &stop)
        }
        Command::Record { frames, out, camera, format, timeout } => {
            let camera = common::resolve_camera(&shm, camera.as_deref())?;
            record::run(&shm, &camera, frames, &out, format, seconds(timeout, "--timeout")?, &stop)
        }
        Command::Dataset(_)
        | Command::Track { .. }
        | Command::Eval { .. }
        | Command::Scene { .. } => unreachable_offline(),
    }
}
