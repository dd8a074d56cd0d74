//! `fovea-bench-runtime`: the paper's runtime table (Table 2) for this machine.
//!
//! Per component: parameters, GFLOPs per call and the median time per call, with onnxruntime's
//! median on the same ONNX file, the same preprocessed input and the same thread count, the two
//! engines taking turns of a few calls (ratio tract / onnxruntime); for each detector, fovea's
//! graph passes (`fovea_perception::graph`) against tract's stock ones, run by run; then the
//! end-to-end control delay of the daemon at 30 fps (the mock sensor, the detector, the
//! tracker and a policy in their real threads).

use std::io::{BufRead as _, BufReader, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use clap::Parser;
use fovea_daemon::{DaemonConfig, RecordingNotifier, Shutdown};
use fovea_perception::detector::{
    DetectorConfig, FrameFormat, FrameView, ModelFacts, YoloDetector,
};
use fovea_perception::learned::npy::parse_f32;
use fovea_perception::learned::{
    Decode, LearnedPolicy, RoiEncoder, SetTransformerNet, TokenBatch, crop_resized,
};
use fovea_perception::policy::{
    FollowPolicy, PlanContext, PlanGeometry, Policy, SaccadePolicy, Salience, SalientPolicy,
};
use fovea_perception::{BBox, Detection, Tracker, TrackerConfig};
use fovea_scene::{ImageMut, Layout, PixelRect, Scene, SceneConfig};
use fovea_shm::{CameraName, Shm, Topic};

mod domain;

#[derive(Debug, Parser)]
#[command(
    name = "fovea-bench-runtime",
    about = "Per-component runtime (tract vs onnxruntime) and control delay"
)]
struct Args {
    /// Saliency detector ONNX files, comma-separated: each is timed and drives its own
    /// control-delay runs (the default FFoV model, and the smaller input of
    /// `configs/low-latency.toml`).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "models/detector/fovea-yolo11n-det-480x288.onnx,models/detector/fovea-yolo11n-det-ft256-256x160.onnx"
    )]
    detector: Vec<PathBuf>,
    /// Timed detector runs per engine and thread count.
    #[arg(long, default_value_t = 30)]
    iterations: usize,
    /// Thread counts to compare.
    #[arg(long, default_value = "1,2", value_delimiter = ',')]
    threads: Vec<usize>,
    /// Seconds of daemon run for the control delay (0: skip).
    #[arg(long, default_value_t = 12)]
    delay_seconds: u64,
    /// Detector thread counts (`[detector] threads`) for the control-delay runs.
    #[arg(long, default_value = "1,2", value_delimiter = ',')]
    delay_threads: Vec<usize>,
    /// Python with onnxruntime (default: a venv made under the build folder from
    /// bench/tools/requirements.txt).
    #[arg(long)]
    python: Option<PathBuf>,
    /// The learned policy's ROI encoder (ONNX; its row is skipped when the file is missing).
    #[arg(long, default_value = "models/policy/fovea-mobilenetv3-small-roi96.onnx")]
    roi_encoder: PathBuf,
    /// The learned policy (ONNX) and the folder of its recorded inputs (`parity/<task>`).
    #[arg(long, default_value = "models/policy/fovea-policy-tracking.onnx")]
    policy: PathBuf,
    /// Inputs for the policy timing (the first recorded test vector).
    #[arg(long, default_value = "models/policy/parity/tracking")]
    policy_inputs: PathBuf,
    /// Runs of the per-operator profiles (the first detector, and the ROI encoder), per thread
    /// count (0: skip).
    #[arg(long, default_value_t = 10)]
    profile_runs: usize,
}

/// One operator kind of a tract plan: how many nodes, milliseconds per run (all its nodes).
struct OpTime {
    op: String,
    nodes: usize,
    ms: f64,
}

/// Times every node of the detector's tract plan, built as `YoloDetector::new` builds it
/// (`fovea_perception::graph`'s passes, the same executor), over `runs` runs on a constant input after
/// two unmeasured ones; grouped by operator kind, slowest first.
fn profile_ops(model: &Path, threads: usize, runs: usize) -> anyhow::Result<(Vec<OpTime>, f64)> {
    use tract_onnx::prelude::*;
    use tract_onnx::tract_core::plan::eval;
    let bytes = std::fs::read(model).with_context(|| format!("reading {}", model.display()))?;
    let typed = tract_onnx::onnx().model_for_read(&mut &bytes[..])?.into_typed()?;
    let typed = fovea_perception::graph::optimize(fovea_perception::graph::declutter(typed)?)?;
    let workers = fovea_perception::graph::Workers::new(threads)?;
    let plan = fovea_perception::graph::runnable(typed, &workers)?;
    let shape: Vec<usize> = plan
        .model()
        .input_fact(0)?
        .shape
        .as_concrete()
        .context("the model's input shape is not static")?
        .to_vec();
    let input = Tensor::from(tract_ndarray::ArrayD::<f32>::from_elem(shape, 0.5)).into_tvalue();
    let mut state = plan.spawn()?;
    let mut per_node = vec![0.0f64; plan.model().nodes().len()];
    let mut total = 0.0f64;
    for run in 0..runs + 2 {
        let measured = run >= 2;
        let t0 = Instant::now();
        let per_node = &mut per_node;
        workers.run(|| {
            state.run_plan_with_eval(tvec![input.clone()], |ctx, op_state, node, inputs| {
                let t = Instant::now();
                let out = eval(ctx, op_state, node, inputs);
                if measured {
                    per_node[node.id] += t.elapsed().as_secs_f64();
                }
                out
            })
        })?;
        if measured {
            total += t0.elapsed().as_secs_f64();
        }
    }
    let mut by_op: Vec<OpTime> = Vec::new();
    for node in plan.model().nodes() {
        let op = node.op().name().to_string();
        let ms = per_node[node.id] * 1e3 / runs as f64;
        match by_op.iter_mut().find(|o| o.op == op) {
            Some(o) => {
                o.nodes += 1;
                o.ms += ms;
            }
            None => by_op.push(OpTime { op, nodes: 1, ms }),
        }
    }
    by_op.sort_by(|a, b| b.ms.total_cmp(&a.ms));
    Ok((by_op, total * 1e3 / runs as f64))
}

/// Prints the per-operator table of `model` (what `profile_ops` measures) for each thread
/// count, one column pair per count.
fn print_profile(what: &str, model: &Path, threads: &[usize], runs: usize) -> anyhow::Result<()> {
    println!(
        "\nwhere tract spends the {what}'s time (per operator kind, every node timed, mean of {runs} runs on a constant input; the per-node timing adds a little)\n"
    );
    let mut profiles = Vec::new();
    for &t in threads {
        eprintln!("profiling the {what}'s operators on {t} thread(s) ...");
        profiles.push((t, profile_ops(model, t, runs)?));
    }
    let head: Vec<String> =
        profiles.iter().map(|(t, _)| format!("{t} thread(s) ms | share")).collect();
    println!("| operator | nodes | {} |", head.join(" | "));
    println!("| --- | ---: |{}", " ---: | ---: |".repeat(profiles.len()));
    if let Some((_, (first, _))) = profiles.first() {
        for o in first {
            let cells: Vec<String> = profiles
                .iter()
                .map(|(_, (ops, total))| {
                    let ms = ops.iter().find(|x| x.op == o.op).map_or(0.0, |x| x.ms);
                    format!("{ms:.2} | {:.0} %", 100.0 * ms / total)
                })
                .collect();
            println!("| {} | {} | {} |", o.op, o.nodes, cells.join(" | "));
        }
    }
    let totals: Vec<String> =
        profiles.iter().map(|(_, (_, t))| format!("{t:.1} | 100 %")).collect();
    println!("| whole run | | {} |", totals.join(" | "));
    Ok(())
}

/// The file name of a model path, for the tables (the whole path when it has none).
fn file_name(model: &Path) -> String {
    model
        .file_name()
        .map_or_else(|| model.display().to_string(), |n| n.to_string_lossy().into_owned())
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn python(explicit: Option<PathBuf>) -> anyhow::Result<PathBuf> {
    if let Some(p) = explicit {
        return Ok(p);
    }
    let exe = std::env::current_exe()?;
    let target = exe.parent().and_then(Path::parent).context("build folder")?.to_path_buf();
    let venv = target.join("pyvenv-bench");
    let py = venv.join("bin/python");
    let reqs = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/requirements.txt");
    let ok = Command::new(&py)
        .args(["-c", "import onnxruntime"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("making {} (onnxruntime for the comparison) ...", venv.display());
        if !Command::new("python3").arg("-m").arg("venv").arg(&venv).status()?.success() {
            bail!("python3 -m venv failed");
        }
        if !Command::new(venv.join("bin/pip"))
            .args(["install", "--quiet", "-r"])
            .arg(&reqs)
            .status()?
            .success()
        {
            bail!("pip install -r {} failed", reqs.display());
        }
    }
    Ok(py)
}

struct EngineRow {
    threads: usize,
    tract_ms: f64,
    ort_ms: f64,
    tract_sum: f64,
    ort_sum: f64,
}

/// The detector through tract's stock passes and through fovea's (`fovea_perception::graph`),
/// one thread count, runs alternating on the same input.
struct PassesRow {
    threads: usize,
    stock_ms: f64,
    fovea_ms: f64,
    /// The largest absolute difference between the two plans' outputs, and the largest
    /// absolute output (for scale).
    max_diff: f32,
    max_abs: f32,
}

/// Builds the detector's plan both ways and times them alternately (`iterations` runs each
/// after two unmeasured ones), on the detector's own preprocessed `input`.
fn passes_ab(
    bytes: &[u8],
    threads: usize,
    iterations: usize,
    input: &[f32],
    shape: &[usize],
) -> anyhow::Result<PassesRow> {
    use tract_onnx::prelude::*;
    let typed = tract_onnx::onnx().model_for_read(&mut &bytes[..])?.into_typed()?;
    let stock = typed.clone().into_decluttered()?.into_optimized()?;
    let ours = fovea_perception::graph::optimize(fovea_perception::graph::declutter(typed)?)?;
    let workers = fovea_perception::graph::Workers::new(threads)?;
    let runnable = |m| fovea_perception::graph::runnable(m, &workers);
    let plans = [runnable(stock)?, runnable(ours)?];
    let mut states = plans.iter().map(|p| p.spawn()).collect::<TractResult<Vec<_>>>()?;
    let input = Tensor::from_shape(shape, input)?.into_tvalue();
    let mut times = [Vec::with_capacity(iterations), Vec::with_capacity(iterations)];
    let mut outputs: [Vec<f32>; 2] = [Vec::new(), Vec::new()];
    for run in 0..iterations + 2 {
        for (i, state) in states.iter_mut().enumerate() {
            let t = Instant::now();
            let out = workers.run(|| state.run(tvec![input.clone()]))?;
            if run >= 2 {
                times[i].push(t.elapsed().as_secs_f64() * 1e3);
            }
            if run == 0 {
                let t = out[0].clone().into_tensor();
                outputs[i] = t.try_as_plain_ram()?.as_slice::<f32>()?.to_vec();
            }
        }
    }
    let [a, b] = &outputs;
    let max_diff = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    let max_abs = a.iter().map(|x| x.abs()).fold(0.0f32, f32::max);
    let [mut stock_t, mut fovea_t] = times;
    Ok(PassesRow {
        threads,
        stock_ms: median(&mut stock_t),
        fovea_ms: median(&mut fovea_t),
        max_diff,
        max_abs,
    })
}

fn detector_rows(
    args: &Args,
    py: &Path,
    model: &Path,
    frame: &[u8],
) -> anyhow::Result<(Vec<EngineRow>, Vec<PassesRow>, ModelFacts)> {
    let bytes = std::fs::read(model).with_context(|| format!("reading {}", model.display()))?;
    let dir = tempfile::tempdir()?;
    let input_path = dir.path().join("input.f32");
    let mut rows = Vec::new();
    let mut passes = Vec::new();
    let mut facts = None;
    for &threads in &args.threads {
        let mut det =
            YoloDetector::new(&bytes, DetectorConfig { threads, ..DetectorConfig::default() })?;
        facts = Some(det.facts());
        let view = FrameView {
            data: frame,
            width: 480,
            height: 270,
            stride: 1440,
            format: FrameFormat::Rgb24,
        };
        let mut out = Vec::new();
        for _ in 0..3 {
            det.detect(&view, &mut out)?;
        }
        // onnxruntime gets the input tract's preprocessing made, and the two alternate.
        let input = det.input().context("detector input")?.to_vec();
        std::fs::write(
            &input_path,
            input.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(),
        )?;
        let mut ort = OrtServer::start(py, model, threads, &input_path)?;
        let (tract_ms, ort_ms) = alternate(args.iterations, &mut ort, || {
            det.detect(&view, &mut out)?;
            Ok(0.0)
        })?
        .medians();
        let ort_sum = ort.finish()?;
        let tract_sum: f64 =
            det.raw_output().map_or(0.0, |o| o.iter().map(|&v| f64::from(v)).sum());
        let f = det.facts();
        let shape = [1, 3, f.input_height as usize, f.input_width as usize];
        passes.push(passes_ab(&bytes, threads, args.iterations, &input, &shape)?);
        rows.push(EngineRow { threads, tract_ms, ort_ms, tract_sum, ort_sum });
    }
    Ok((rows, passes, facts.context("no thread count")?))
}

/// onnxruntime in a Python child (`tools/ort_bench.py --serve`) that runs the model once per
/// request, so that tract and onnxruntime can take turns in one run ([`alternate`]).
struct OrtServer {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    model: PathBuf,
}

impl OrtServer {
    /// Loads `model` with `threads` intra-op threads on `input` (a raw f32 file or a folder of
    /// `.npy`) and waits until it has run three times.
    fn start(py: &Path, model: &Path, threads: usize, input: &Path) -> anyhow::Result<Self> {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/ort_bench.py");
        let mut child = Command::new(py)
            .arg(&script)
            .arg("--serve")
            .arg(model)
            .arg(threads.to_string())
            .arg(input)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .with_context(|| format!("starting {} {}", py.display(), script.display()))?;
        let stdin = child.stdin.take().context("onnxruntime child without stdin")?;
        let stdout =
            BufReader::new(child.stdout.take().context("onnxruntime child without stdout")?);
        let mut server = Self { child, stdin, stdout, model: model.to_path_buf() };
        let ready = server.line()?;
        if ready != "ready" {
            bail!("onnxruntime for {} said {ready:?} instead of ready", model.display());
        }
        Ok(server)
    }

    fn line(&mut self) -> anyhow::Result<String> {
        let mut line = String::new();
        if self.stdout.read_line(&mut line)? == 0 {
            let status = self.child.wait()?;
            bail!("onnxruntime for {} exited ({status}); its error is above", self.model.display());
        }
        Ok(line.trim().to_owned())
    }

    fn request(&mut self, what: &str) -> anyhow::Result<f64> {
        writeln!(self.stdin, "{what}")?;
        self.stdin.flush()?;
        let line = self.line()?;
        line.parse().with_context(|| format!("onnxruntime answered {what:?} with {line:?}"))
    }

    /// One run; its milliseconds as onnxruntime's own clock measured them.
    fn run(&mut self) -> anyhow::Result<f64> {
        self.request("run")
    }

    /// The sum of the last run's output 0; ends the child.
    fn finish(mut self) -> anyhow::Result<f64> {
        let sum = self.request("sum")?;
        drop(self.stdin);
        self.child.wait()?;
        Ok(sum)
    }
}

/// Times of tract and onnxruntime, one per measured call.
struct Alternated {
    tract: Vec<f64>,
    ort: Vec<f64>,
    /// What tract's last call returned (an output checksum).
    tract_last: f64,
}

impl Alternated {
    fn medians(mut self) -> (f64, f64) {
        (median(&mut self.tract), median(&mut self.ort))
    }
}

/// Calls of each engine measured in a row before the other's turn (after one unmeasured call
/// that warms the caches again).
const BLOCK: usize = 5;

/// `iterations` measured calls of tract (`tract`) and of onnxruntime, in turns of [`BLOCK`]
/// calls each after 3 unmeasured tract calls: a drift of the machine's speed reaches both
/// engines alike, and neither is timed on caches the other has just filled (alternating call
/// by call made onnxruntime's ROI encoder 2× slower than in a block of its own).
fn alternate(
    iterations: usize,
    ort: &mut OrtServer,
    mut tract: impl FnMut() -> anyhow::Result<f64>,
) -> anyhow::Result<Alternated> {
    let mut out = Alternated {
        tract: Vec::with_capacity(iterations),
        ort: Vec::with_capacity(iterations),
        tract_last: 0.0,
    };
    for _ in 0..3 {
        out.tract_last = tract()?;
    }
    while out.tract.len() < iterations {
        let n = BLOCK.min(iterations - out.tract.len());
        out.tract_last = tract()?;
        for _ in 0..n {
            let t = Instant::now();
            out.tract_last = tract()?;
            out.tract.push(t.elapsed().as_secs_f64() * 1e3);
        }
        ort.run()?;
        for _ in 0..n {
            out.ort.push(ort.run()?);
        }
    }
    Ok(out)
}

/// One learned network: its facts and the timings per thread count.
struct NetRow {
    name: &'static str,
    parameters: u64,
    gflops: f64,
    paper_ms: &'static str,
    rows: Vec<EngineRow>,
}

/// The ROI encoder on one real crop (a player cut out of a full-resolution ROI) and the Set
/// Transformer on its first recorded test vector, tract and onnxruntime side by side.
fn learned_rows(args: &Args, py: &Path, scene: &Scene) -> anyhow::Result<Vec<NetRow>> {
    let mut out = Vec::new();
    let dir = tempfile::tempdir()?;
    if args.roi_encoder.is_file() {
        let bytes = std::fs::read(&args.roi_encoder)?;
        let mut roi = vec![0u8; 480 * 270 * 3];
        scene.render(
            60,
            PixelRect::new(720, 405, 480, 270),
            &mut ImageMut {
                data: &mut roi,
                width: 480,
                height: 270,
                stride: 1440,
                layout: Layout::Rgb24,
            },
        )?;
        let view = FrameView {
            data: &roi,
            width: 480,
            height: 270,
            stride: 1440,
            format: FrameFormat::Rgb24,
        };
        let mut gt = Vec::new();
        scene.ground_truth(60, &mut gt);
        let rect = gt
            .iter()
            .map(|g| BBox::from_xywh(g.bbox.x - 720.0, g.bbox.y - 405.0, g.bbox.w, g.bbox.h))
            .find(|b| b.is_inside(&BBox::new(0.0, 0.0, 480.0, 270.0), 0.0))
            .unwrap_or_else(|| BBox::from_xywh(200.0, 100.0, 40.0, 80.0));
        let mut rows = Vec::new();
        let mut facts = None;
        for &threads in &args.threads {
            let mut enc = RoiEncoder::new(&bytes, threads)?;
            facts = Some(enc.facts());
            let size = enc.size();
            let mut crop = vec![0.0f32; 3 * size * size];
            crop_resized(&view, &rect, size, &mut crop);
            let path = dir.path().join("crop.f32");
            std::fs::write(&path, crop.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())?;
            let mut ort = OrtServer::start(py, &args.roi_encoder, threads, &path)?;
            let times = alternate(args.iterations * 3, &mut ort, || {
                Ok(enc.run(|x| x.copy_from_slice(&crop))?.iter().map(|&v| f64::from(v)).sum())
            })?;
            let tract_sum = times.tract_last;
            let (tract_ms, ort_ms) = times.medians();
            let ort_sum = ort.finish()?;
            rows.push(EngineRow { threads, tract_ms, ort_ms, tract_sum, ort_sum });
        }
        let f = facts.context("no thread count")?;
        out.push(NetRow {
            name: "MobileNetV3-Small ROI encoder, one 96x96 crop",
            parameters: f.parameters,
            gflops: f.gflops,
            paper_ms: "6.2",
            rows,
        });
    } else {
        eprintln!("{} missing: no ROI encoder row", args.roi_encoder.display());
    }
    if args.policy.is_file() && args.policy_inputs.is_dir() {
        let bytes = std::fs::read(&args.policy)?;
        let load = |name: &str| -> anyhow::Result<Vec<f32>> {
            let p = args.policy_inputs.join(format!("{name}.npy"));
            let (shape, v) =
                parse_f32(&std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?)?;
            let per: usize = shape[1..].iter().product();
            Ok(v[..per].to_vec())
        };
        let tokens = TokenBatch {
            roi: load("roi")?,
            global: load("global")?,
            det: load("det")?,
            motion: load("motion")?,
            mask: load("mask")?,
            cond: load("cond")?,
            ids: Vec::new(),
        };
        let mut rows = Vec::new();
        let mut facts = None;
        for &threads in &args.threads {
            let mut net = SetTransformerNet::new(&bytes, threads)?;
            facts = Some(net.facts());
            let mut ort = OrtServer::start(py, &args.policy, threads, &args.policy_inputs)?;
            let times = alternate(args.iterations * 3, &mut ort, || {
                Ok(net.run(&tokens)?.iter().map(|&v| f64::from(v)).sum())
            })?;
            let tract_sum = times.tract_last;
            let (tract_ms, ort_ms) = times.medians();
            let ort_sum = ort.finish()?;
            rows.push(EngineRow { threads, tract_ms, ort_ms, tract_sum, ort_sum });
        }
        let f = facts.context("no thread count")?;
        out.push(NetRow {
            name: "Set Transformer policy, 25 object tokens, 16-frame logits",
            parameters: f.parameters,
            gflops: f.gflops,
            paper_ms: "3.0",
            rows,
        });
    } else {
        eprintln!("{} missing: no Set Transformer row", args.policy.display());
    }
    Ok(out)
}

/// 25 objects drifting across a 480×270 FFoV, with one missed detection in ten.
fn synthetic_detections(frame: u64) -> Vec<Detection> {
    (0..25u64)
        .filter(|i| !(frame + i).is_multiple_of(10))
        .map(|i| {
            let x = (20.0 + 17.0 * i as f32 + 0.7 * frame as f32 * ((i % 5) as f32 - 2.0))
                .rem_euclid(460.0);
            let y = 20.0 + 9.0 * i as f32;
            Detection::new(
                BBox::from_xywh(x, y, 6.0 + (i % 3) as f32 * 4.0, 16.0),
                (i % 4) as u32,
                0.9,
            )
        })
        .collect()
}

fn tracker_us(frames: u64) -> (f64, Tracker) {
    let dets: Vec<Vec<Detection>> = (0..frames).map(synthetic_detections).collect();
    let mut t = Tracker::new(TrackerConfig::default());
    for (f, d) in dets.iter().enumerate().take(30) {
        t.update(f as u64, d);
    }
    let mut times = Vec::new();
    for (f, d) in dets.iter().enumerate().skip(30) {
        let s = Instant::now();
        t.update(f as u64, d);
        times.push(s.elapsed().as_secs_f64() * 1e6);
    }
    (median(&mut times), t)
}

fn policy_us(policy: &mut dyn Policy, tracker: &Tracker) -> f64 {
    let g = PlanGeometry {
        sensor_width: 1920,
        sensor_height: 1080,
        roi_width: 480,
        roi_height: 270,
        track_to_sensor: 4.0,
    };
    let mut out = Vec::new();
    let mut times = Vec::new();
    for i in 0..2000u64 {
        let ctx = PlanContext {
            source_sequence: 1000 + i,
            horizon: 16,
            geometry: g,
            tracks: tracker.tracks(),
            oracle: None,
        };
        let s = Instant::now();
        policy.plan(&ctx, &mut out);
        times.push(s.elapsed().as_secs_f64() * 1e6);
    }
    median(&mut times)
}

/// Runs the daemon in process on the mock sensor with the detector and the `largest` policy;
/// returns each plan's control delay (frames from its source frame to the first frame it
/// commanded) and the detector's p50.
fn control_delays(model: &Path, seconds: u64, threads: usize) -> anyhow::Result<(Vec<u64>, f64)> {
    let domain = domain::private_domain("fbr")?;
    let (dir, iox) = (&domain.dir, &domain.config);
    let model = std::fs::canonicalize(model)?;
    let text = format!(
        "[detector]\nmodel = \"{}\"\nthreads = {threads}\n[policy]\nkind = \"largest\"\n[stats]\nprint = false\n[services]\niceoryx2-config = \"{}\"\n",
        model.display(),
        iox.display()
    );
    let config = DaemonConfig::parse(&text, "bench.toml", dir.path())?;
    let sensor = fovea_daemon::open_sensor(&config)?;
    let shutdown = Shutdown::new();
    let (cfg, stop) = (config.clone(), shutdown.clone());
    let daemon = std::thread::spawn(move || {
        fovea_daemon::run_with(&cfg, sensor, Box::new(RecordingNotifier::default()), stop)
    });
    let shm = Shm::new("bench_delay", &fovea_shm::ShmConfig::from_file(iox))?;
    let camera = CameraName::new("mock0")?;
    let start = Instant::now();
    let roi = loop {
        match shm.frame_subscriber(&camera, Topic::Roi) {
            Ok(s) => break s,
            Err(_) if start.elapsed() < Duration::from_secs(30) => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => return Err(e.into()),
        }
    };
    let stats = shm.stats_subscriber(&camera)?;
    let mut seen = std::collections::HashSet::new();
    let mut delays = Vec::new();
    let mut detector_p50 = 0.0;
    let until = Instant::now() + Duration::from_secs(seconds);
    while Instant::now() < until {
        if let Some(f) = roi.next(Duration::from_millis(100))? {
            let h = f.header();
            if h.plan_id != 0
                && seen.insert(h.plan_id)
                && let Some(d) = h.control_delay_frames()
            {
                delays.push(d);
            }
        }
        while let Some(s) = stats.try_next()? {
            if s.inference_p50_ns > 0 {
                detector_p50 = s.inference_p50_ns as f64 / 1e6;
            }
        }
    }
    shutdown.request();
    match daemon.join() {
        Ok(r) => r?,
        Err(_) => bail!("the daemon thread panicked"),
    }
    // The first plans are made while the pipeline warms up.
    if delays.len() > 4 {
        delays.drain(..2);
    }
    Ok((delays, detector_p50))
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let py = python(args.python.clone())?;
    let scene = Scene::new(SceneConfig::default())?;
    let mut frame = vec![0u8; 480 * 270 * 3];
    scene.render(
        60,
        PixelRect::new(0, 0, 1920, 1080),
        &mut ImageMut {
            data: &mut frame,
            width: 480,
            height: 270,
            stride: 1440,
            layout: Layout::Rgb24,
        },
    )?;
    let mut detectors = Vec::new();
    for model in &args.detector {
        eprintln!("timing the detector {} ...", model.display());
        let (rows, passes, facts) = detector_rows(&args, &py, model, &frame)?;
        detectors.push((model.clone(), rows, passes, facts));
    }
    eprintln!("timing the tracker and the policies ...");
    let (tracker_us, tracker) = tracker_us(2000);
    let live = tracker.tracks().len();
    let largest = policy_us(&mut SalientPolicy::new(Salience::Largest), &tracker);
    let saccade = policy_us(&mut SaccadePolicy::new(vec![3], 2), &tracker);
    let follow =
        policy_us(&mut FollowPolicy::new(BBox::from_xywh(400.0, 200.0, 40.0, 60.0)), &tracker);
    eprintln!("timing the learned policy's networks ...");
    let nets = learned_rows(&args, &py, &scene)?;
    // The whole learned plan (tokens from 25 tracks, the Set Transformer, decoding).
    let learned_plan = match std::fs::read(&args.policy) {
        Ok(bytes) => {
            let mut p = LearnedPolicy::new(SetTransformerNet::new(&bytes, 1)?, Decode::Argmax);
            Some(policy_us(&mut p, &tracker))
        }
        Err(_) => None,
    };

    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_owned())
        })
        .unwrap_or_default();
    println!(
        "fovea-bench-runtime on {cpu} ({} logical CPUs); medians",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!();
    println!(
        "| component | parameters | GFLOPs / call | threads | tract ms | onnxruntime ms | tract / onnxruntime | paper (i7-7700HQ) ms |"
    );
    println!("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for (model, rows, _, f) in &detectors {
        for r in rows {
            println!(
                "| YOLO-11n saliency detector `{}`, {}x{} input | {:.2}M | {:.2} | {} | {:.1} | {:.1} | {:.2}x | 55 |",
                file_name(model),
                f.input_width,
                f.input_height,
                f.parameters as f64 / 1e6,
                f.gflops,
                r.threads,
                r.tract_ms,
                r.ort_ms,
                r.tract_ms / r.ort_ms
            );
        }
    }
    println!(
        "| Kalman + Hungarian tracker update, 25 objects ({live} live tracks) | 0 | ~0 | 1 | {:.4} | – | – | 0.5 |",
        tracker_us / 1e3
    );
    println!(
        "| policy `largest`, 16-frame plan | 0 | ~0 | 1 | {:.4} | – | – | 3.0 (Set Transformer) |",
        largest / 1e3
    );
    println!("| policy `saccade`, 16-frame plan | 0 | ~0 | 1 | {:.4} | – | – | |", saccade / 1e3);
    println!("| policy `follow`, 16-frame plan | 0 | ~0 | 1 | {:.4} | – | – | |", follow / 1e3);
    for n in &nets {
        for r in &n.rows {
            println!(
                "| {} | {:.2}M | {:.3} | {} | {:.2} | {:.2} | {:.2}x | {} |",
                n.name,
                n.parameters as f64 / 1e6,
                n.gflops,
                r.threads,
                r.tract_ms,
                r.ort_ms,
                r.tract_ms / r.ort_ms,
                n.paper_ms
            );
        }
    }
    if let Some(us) = learned_plan {
        println!(
            "| policy `learned`, 16-frame plan (tokens of 25 tracks + Set Transformer + decoding) | – | – | 1 | {:.2} | – | – | 3.0 |",
            us / 1e3
        );
    }
    for (name, r) in nets.iter().flat_map(|n| n.rows.iter().map(move |r| (n.name, r))) {
        let rel = ((r.tract_sum - r.ort_sum) / r.ort_sum.abs().max(1e-9)).abs();
        println!(
            "\noutput check, {name} ({} threads): sum of output 0, tract {:.4e} vs onnxruntime {:.4e} (relative difference {rel:.1e})",
            r.threads, r.tract_sum, r.ort_sum
        );
    }
    for (model, rows, _, f) in &detectors {
        for r in rows {
            let rel = ((r.tract_sum - r.ort_sum) / r.ort_sum.abs().max(1e-9)).abs();
            println!(
                "\noutput check, detector `{}` {}x{} ({} threads): sum of output 0, tract {:.4e} vs onnxruntime {:.4e} (relative difference {rel:.1e})",
                file_name(model),
                f.input_width,
                f.input_height,
                r.threads,
                r.tract_sum,
                r.ort_sum
            );
        }
    }
    println!(
        "\nfovea's graph passes (`fovea_perception::graph`: no concat-then-einsum split, DFL max by halving) against tract's stock `into_decluttered().into_optimized()`: the same ONNX, input and threads, runs alternating, median of {} each\n",
        args.iterations
    );
    println!(
        "| detector (input) | threads | stock passes ms | fovea's passes ms | stock / fovea | max abs output difference (max abs output) |"
    );
    println!("| --- | ---: | ---: | ---: | ---: | ---: |");
    for (model, _, passes, f) in &detectors {
        for p in passes {
            println!(
                "| `{}` ({}x{}) | {} | {:.1} | {:.1} | {:.2}x | {:.1e} ({:.1e}) |",
                file_name(model),
                f.input_width,
                f.input_height,
                p.threads,
                p.stock_ms,
                p.fovea_ms,
                p.stock_ms / p.fovea_ms,
                p.max_diff,
                p.max_abs
            );
        }
    }
    println!("\ntracker update for 25 objects: {tracker_us:.1} µs (median of 1970 updates)");
    if args.profile_runs > 0
        && let Some((model, _, _, f)) = detectors.first()
    {
        let what = format!("{}x{} detector", f.input_width, f.input_height);
        print_profile(&what, model, &args.threads, args.profile_runs)?;
    }
    if args.profile_runs > 0 && args.roi_encoder.is_file() {
        // The encoder is the furthest from its target (1.5x of onnxruntime): its operators too.
        print_profile("ROI encoder", &args.roi_encoder, &args.threads, args.profile_runs)?;
    }
    if args.delay_seconds > 0 {
        println!(
            "\nend-to-end control delay at 30 fps (daemon with the mock sensor, detector, tracker, policy `largest`; frames from a plan's source frame to the first frame it commanded; paper: about 12.8 frames)\n"
        );
        println!(
            "| detector (input) | detector threads | plans | median frames | max frames | detector p50 in the daemon ms |"
        );
        println!("| --- | ---: | ---: | ---: | ---: | ---: |");
        for (model, _, _, f) in &detectors {
            let size = format!("`{}` ({}x{})", file_name(model), f.input_width, f.input_height);
            for &threads in &args.delay_threads {
                eprintln!(
                    "running the daemon for {} s (detector {size}, threads {threads}) for the control delay ...",
                    args.delay_seconds
                );
                let (mut d, det_ms) = control_delays(model, args.delay_seconds, threads)?;
                if d.is_empty() {
                    println!("| {size} | {threads} | 0 | – | – | {det_ms:.1} |");
                    continue;
                }
                d.sort_unstable();
                println!(
                    "| {size} | {threads} | {} | {} | {} | {det_ms:.1} |",
                    d.len(),
                    d[d.len() / 2],
                    d[d.len() - 1]
                );
            }
        }
    }
    Ok(())
}
