//! The committed learned policy: (1) parity — the test vectors recorded through PyTorch at
//! export give the same logits through tract (max abs difference ≤ 1e-4), without PyTorch;
//! (2) the policy plans on a rendered scene through the real detector, tracker and ROI
//! encoder, following tracked objects.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::{Path, PathBuf};

use fovea_eval::{EvalSpec, LearnedModels, Method, Models, Source, run_scene_budget, scene_config};
use fovea_perception::NmsMode;
use fovea_perception::detector::{DetectorConfig, YoloDetector};
use fovea_perception::learned::npy::parse_f32;
use fovea_perception::learned::{
    Decode, LearnedPolicy, POLICY_INPUTS, RoiEncoder, SetTransformerNet, TokenBatch,
};

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

/// A float32, C-order `.npy` file: shape and values.
fn read_npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    parse_f32(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn parity(task: &str) {
    let onnx = std::fs::read(models().join(format!("policy/fovea-policy-{task}.onnx"))).unwrap();
    let mut net = SetTransformerNet::new(&onnx, 1).unwrap();
    let dir = models().join(format!("policy/parity/{task}"));
    let arrays: Vec<(Vec<usize>, Vec<f32>)> =
        POLICY_INPUTS.iter().map(|k| read_npy(&dir.join(format!("{k}.npy")))).collect();
    let (lshape, logits) = read_npy(&dir.join("logits.npy"));
    let count = lshape[0];
    assert!(count >= 1);
    let shape = net.shape();
    assert_eq!(lshape[1..], [shape.horizon, shape.max_objects]);
    let part = |i: usize, k: usize| {
        let (s, v) = &arrays[k];
        let per = s[1..].iter().product::<usize>();
        v[i * per..(i + 1) * per].to_vec()
    };
    let mut worst = 0.0f32;
    for i in 0..count {
        let tokens = TokenBatch {
            roi: part(i, 0),
            global: part(i, 1),
            det: part(i, 2),
            motion: part(i, 3),
            mask: part(i, 4),
            cond: part(i, 5),
            ids: Vec::new(),
        };
        let got = net.run(&tokens).unwrap();
        let per = shape.horizon * shape.max_objects;
        let want = &logits[i * per..(i + 1) * per];
        for (a, b) in got.iter().zip(want) {
            worst = worst.max((a - b).abs());
        }
        // The vectors are real samples: at least one slot is used, and padding is masked.
        assert!(tokens.mask.iter().any(|m| *m > 0.0));
    }
    eprintln!("{task}: {count} vectors, max |tract - PyTorch| = {worst:.2e}");
    assert!(worst <= 1e-4, "{task}: max abs difference {worst} > 1e-4");
}

#[test]
fn tracking_policy_logits_match_pytorch() {
    parity("tracking");
}

#[test]
fn text_policy_logits_match_pytorch() {
    parity("text");
}

/// The tracking policy of `configs/small-objects.toml`, trained on the stride-4 detector's
/// features.
#[test]
fn small_objects_tracking_policy_logits_match_pytorch() {
    parity("tracking-p2");
}

#[test]
fn roi_encoder_loads_and_gives_distinct_features_for_distinct_crops() {
    let onnx = std::fs::read(models().join("policy/fovea-mobilenetv3-small-roi96.onnx")).unwrap();
    let mut enc = RoiEncoder::new(&onnx, 1).unwrap();
    assert_eq!((enc.size(), enc.dim()), (96, 576));
    let a = enc.run(|x| x.fill(40.0)).unwrap().to_vec();
    let b = enc
        .run(|x| {
            for (i, v) in x.iter_mut().enumerate() {
                *v = ((i * 37) % 256) as f32;
            }
        })
        .unwrap()
        .to_vec();
    assert!(a.iter().all(|v| v.is_finite()));
    let diff: f32 = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum();
    assert!(diff > 1e-2, "features do not depend on the crop");
}

#[test]
fn learned_policy_plans_on_a_rendered_scene() {
    let det_bytes =
        std::fs::read(models().join("detector/fovea-yolo11n-det-480x288.onnx")).unwrap();
    let cfg = DetectorConfig {
        confidence: 0.25,
        nms_iou: 0.5,
        nms: NmsMode::ClassAware,
        ..DetectorConfig::default()
    };
    let mut sal = YoloDetector::new(&det_bytes, cfg).unwrap();
    let mut reader = fovea_system_tests::text_reader();
    let policy = |task: &str| {
        let onnx =
            std::fs::read(models().join(format!("policy/fovea-policy-{task}.onnx"))).unwrap();
        let encoder = RoiEncoder::new(
            &std::fs::read(models().join("policy/fovea-mobilenetv3-small-roi96.onnx")).unwrap(),
            1,
        )
        .unwrap();
        LearnedPolicy::new(SetTransformerNet::new(&onnx, 1).unwrap(), Decode::Argmax)
            .with_encoder(encoder)
    };
    let mut learned =
        LearnedModels { tracking: policy("tracking"), text: policy("text"), errors: Vec::new() };
    let spec = EvalSpec::parse(
        "frames = 40\nbudgets = [0.125]\nmethods = [\"learned\", \"fixed\"]\ntasks = [\"player\", \"text\"]\ncontrol-delay = 4\n[[scene]]\nseed = 101\ncamera = \"broadcast\"\n[[scene]]\nseed = 102\nkind = \"road\"\nplayers = 6\n",
    )
    .unwrap();
    let mut models = Models {
        saliency: &mut sal,
        reader: Some(&mut reader),
        learned: Some(&mut learned),
        errors: Vec::new(),
    };
    // The tracking policy on the soccer scene, then the text policy on the road (the text
    // policy's tokens are the last built).
    let source = |i: usize| {
        Source::Scene(fovea_scene::Scene::new(scene_config(&spec, &spec.scenes[i])).unwrap().into())
    };
    let (soccer, road) = (source(0), source(1));
    let mut results =
        run_scene_budget(&spec, &spec.scenes[0], &soccer, 0.125, &mut models, &mut |_| {});
    results.extend(run_scene_budget(
        &spec,
        &spec.scenes[1],
        &road,
        0.125,
        &mut models,
        &mut |_| {},
    ));
    assert!(models.errors.is_empty(), "{:?}", models.errors);
    assert!(learned.errors.is_empty(), "{:?}", learned.errors);
    let learned_runs: Vec<_> = results.iter().filter(|r| r.method == Method::Learned).collect();
    assert_eq!(learned_runs.len(), 2, "one run per task");
    for r in &learned_runs {
        // Same pixel budget as any foveated method.
        assert!((r.pixels_read - 0.125).abs() < 0.01, "{}", r.pixels_read);
    }
    // The plan follows tracked objects: the last tokens name tracks, and the probabilities of
    // each planned frame sum to one over them.
    let toks = learned.text.last_tokens();
    assert!(!toks.ids.is_empty(), "no object tokens were built");
    let p = learned.text.last_probabilities();
    let n = learned.text.shape().max_objects;
    for k in 0..learned.text.shape().horizon {
        let s: f32 = p[k * n..(k + 1) * n].iter().sum();
        assert!((s - 1.0).abs() < 1e-3, "frame {k}: {s}");
    }
}

/// `configs/learned.toml` with this test's domain, absolute model paths and `extra` policy keys.
fn learned_config(domain: &fovea_system_tests::Domain, model: &str, extra: &str) -> PathBuf {
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().unwrap();
    let text = std::fs::read_to_string(configs.join("learned.toml")).unwrap();
    let body = text
        .replace("fovea-policy-text.onnx", model)
        .replace("\"../models/", &format!("\"{}/models/", root.display()))
        .replace("learned-decode = \"argmax\"", &format!("learned-decode = \"argmax\"\n{extra}"))
        .replace("[services]\nmax-subscribers = 8\n", "")
        .replace("print = true", "print = false")
        // Every track published from its first hit: the plans may follow a track from its first
        // frames, and how many detector frames a track needs to reach 3 hits depends on how
        // loaded the machine is (under load up to a third of the entries named tracks not yet
        // published, 2026-12-17).
        .replace("min-hits = 3", "min-hits = 1");
    assert!(body.contains(model) && !body.contains("\"../models/"));
    assert!(body.contains("min-hits = 1"), "configs/learned.toml has no `min-hits = 3` to replace");
    domain.daemon_config(&body)
}

/// Runs the daemon for a few seconds and returns its plans and the track ids it published.
fn run_daemon(
    config: &Path,
    domain: &fovea_system_tests::Domain,
) -> (Vec<fovea_shm::RoiPlan>, std::collections::HashSet<u64>, String) {
    use std::time::{Duration, Instant};
    let mut daemon = fovea_system_tests::Daemon::spawn(config, &[]);
    daemon.wait_for("learned policy loaded", Duration::from_secs(60));
    daemon.wait_for("ready: first frame published", Duration::from_secs(60));
    let shm = fovea_shm::Shm::new("learned_client", &domain.shm_config()).unwrap();
    let cam = fovea_shm::CameraName::new("mock0").unwrap();
    let start = Instant::now();
    let open = |what: &str| -> (
        fovea_shm::MessageSubscriber<fovea_shm::RoiPlan>,
        fovea_shm::MessageSubscriber<fovea_shm::TracksMsg>,
    ) {
        loop {
            match (shm.plan_subscriber(&cam), shm.tracks_subscriber(&cam)) {
                (Ok(p), Ok(t)) => return (p, t),
                _ if start.elapsed() < Duration::from_secs(30) => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                _ => panic!("{what}: services did not appear"),
            }
        }
    };
    let (plans, tracks) = open("plans/tracks");
    let mut got = Vec::new();
    let mut ids = std::collections::HashSet::new();
    // The plans replayed to a late subscriber (history) were made from frames whose tracks this
    // client never saw: only plans from frames after its first tracks message count.
    let mut first_tracks: Option<u64> = None;
    while start.elapsed() < Duration::from_secs(10) {
        while let Some(p) = plans.next(Duration::ZERO).unwrap() {
            got.push(p);
        }
        while let Some(t) = tracks.next(Duration::from_millis(20)).unwrap() {
            first_tracks.get_or_insert(t.sequence);
            ids.extend(t.tracks[..t.count as usize].iter().map(|t| t.id));
        }
    }
    let first = first_tracks.expect("no tracks message in 10 s");
    got.retain(|p| p.source_sequence > first);
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
    (got, ids, log)
}

/// The log without terminal colour codes.
fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

#[test]
fn the_daemon_plans_with_the_learned_policies() {
    for (model, extra) in [
        ("fovea-policy-text.onnx", ""),
        // The tracking model, conditioned on a box around a player of the mock scene.
        ("fovea-policy-tracking.onnx", "follow-box = [900, 500, 60, 120]"),
    ] {
        let domain = fovea_system_tests::Domain::new();
        let config = learned_config(&domain, model, extra);
        let (plans, track_ids, log) = run_daemon(&config, &domain);
        assert!(plans.len() >= 5, "{model}: only {} plans in 10 s\n{log}", plans.len());
        assert!(plans.iter().all(|p| p.policy == fovea_perception::policy::code::LEARNED));
        assert!(!log.contains("learned policy failed"), "{log}");
        assert!(!log.contains("ROI encoder failed"), "{log}");
        // Once objects are tracked, the plans follow tracks the daemon published.
        let entries: Vec<_> =
            plans.iter().flat_map(|p| p.entries[..p.count as usize].iter()).collect();
        let on_objects = entries.iter().filter(|e| e.object_id != 0).count();
        assert!(
            on_objects * 2 >= entries.len(),
            "{model}: {on_objects} of {} entries on objects",
            entries.len()
        );
        // Every track is published (min-hits 1): an entry naming an unpublished id names no
        // tracked object. A track seen only between two tracks messages this client missed
        // (its queue is four deep) is not among them; at least 95 % must be.
        let published = entries
            .iter()
            .filter(|e| e.object_id != 0 && track_ids.contains(&u64::from(e.object_id)))
            .count();
        eprintln!(
            "{model}: {on_objects} of {} entries on objects, {published} on published tracks",
            entries.len()
        );
        assert!(
            published * 20 >= on_objects * 19,
            "{model}: only {published} of {on_objects} entries name a published track"
        );
        let plain = strip_ansi(&log);
        assert!(plain.contains(&format!("conditioned={}", !extra.is_empty())), "{plain}");
    }
}
