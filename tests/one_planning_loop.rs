//! The daemon and the evaluation plan through one loop: one scene through `fovead` (in
//! process, the mock sensor in lock-step: every frame through every stage, a plan made from
//! frame n commanding frame n + 1 on) and through `fovea eval`'s simulation (control delay 1),
//! for `largest`, `follow` and `learned`, must give the same plans entry by entry and the same
//! ROI window in every frame.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::PathBuf;
use std::time::{Duration, Instant};

use fovea_daemon::{DaemonConfig, RecordingNotifier, Shutdown};
use fovea_eval::{
    EvalSpec, LearnedModels, Method, Models, Source, Task, method_plans, scene_config,
};
use fovea_perception::NmsMode;
use fovea_perception::detector::{DetectorConfig, YoloDetector};
use fovea_perception::learned::{Decode, LearnedPolicy, RoiEncoder, SetTransformerNet};
use fovea_perception::policy::Window;
use fovea_scene::Scene;
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::Domain;

const FRAMES: u32 = 40;

fn models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models")
}

const DETECTOR: &str = "detector/fovea-yolo11n-det-480x288.onnx";
const ENCODER: &str = "policy/fovea-mobilenetv3-small-roi96.onnx";
const TRACKING: &str = "policy/fovea-policy-tracking.onnx";

fn spec() -> EvalSpec {
    EvalSpec::parse(&format!(
        "frames = {FRAMES}\nbudgets = [0.125]\nmethods = [\"largest\", \"follow\", \"learned\"]\n\
         tasks = [\"player\"]\nhorizon = 16\nreplan-interval = 8\ncontrol-delay = 1\n\
         [[scene]]\nseed = 7\ncamera = \"broadcast\"\nplayers = 14\nreferees = 1\ntext-patches = 6\n"
    ))
    .unwrap()
}

/// One plan as (source frame, [(target frame, window)]).
type Plan = (u64, Vec<(u64, Window)>);

/// What the evaluation's simulation plans, and its target.
fn simulated(spec: &EvalSpec, method: Method) -> (Vec<Plan>, Vec<Window>, u32) {
    let scene_spec = &spec.scenes[0];
    let scene = Source::Scene(Scene::new(scene_config(spec, scene_spec)).unwrap().into());
    let cfg = DetectorConfig {
        confidence: spec.confidence,
        nms_iou: 0.5,
        nms: NmsMode::ClassAware,
        ..DetectorConfig::default()
    };
    let mut saliency =
        YoloDetector::new(&std::fs::read(models().join(DETECTOR)).unwrap(), cfg).unwrap();
    let learned_policy = || {
        let net = SetTransformerNet::new(&std::fs::read(models().join(TRACKING)).unwrap(), 1);
        let enc = RoiEncoder::new(&std::fs::read(models().join(ENCODER)).unwrap(), 1).unwrap();
        LearnedPolicy::new(net.unwrap(), Decode::Argmax).with_encoder(enc)
    };
    let mut learned =
        LearnedModels { tracking: learned_policy(), text: learned_policy(), errors: Vec::new() };
    let mut models = Models {
        saliency: &mut saliency,
        reader: None,
        learned: (method == Method::Learned).then_some(&mut learned),
        errors: Vec::new(),
    };
    let out = method_plans(spec, scene_spec, &scene, 0.125, method, Task::Player, &mut models)
        .expect("the method plans");
    assert!(learned.errors.is_empty(), "{:?}", learned.errors);
    let plans = out
        .plans
        .iter()
        .map(|p| {
            let entries = p
                .targets
                .iter()
                .map(|t| {
                    let r = t.rect;
                    (t.sequence, Window { x: r.x, y: r.y, width: r.width, height: r.height })
                })
                .collect();
            (p.source_sequence, entries)
        })
        .collect();
    (plans, out.windows, out.target.expect("a player target"))
}

/// The box of object `id` in frame 0 (sensor pixels), as `[x, y, w, h]`: what the evaluation
/// conditions `follow` and `learned` on.
fn target_box(spec: &EvalSpec, id: u32) -> [f32; 4] {
    let scene = Scene::new(scene_config(spec, &spec.scenes[0])).unwrap();
    let mut gt = Vec::new();
    scene.ground_truth(0, &mut gt);
    let b = gt.iter().find(|g| g.id == id).unwrap().bbox;
    [b.x, b.y, b.w, b.h]
}

/// What the daemon plans on the same scene, in lock-step, conditioned on object `target`.
fn daemon(spec: &EvalSpec, method: Method, target: u32) -> (Vec<Plan>, Vec<Window>) {
    let b = target_box(spec, target);
    let boxed = format!("follow-box = [{}, {}, {}, {}]", b[0], b[1], b[2], b[3]);
    let policy = match method {
        Method::Largest => "kind = \"largest\"".to_owned(),
        Method::Follow => format!("kind = \"follow\"\n{boxed}"),
        Method::Learned => format!(
            "kind = \"learned\"\nlearned-model = \"{}\"\nroi-encoder = \"{}\"\nlearned-decode = \"argmax\"\n{boxed}",
            models().join(TRACKING).display(),
            models().join(ENCODER).display()
        ),
        other => panic!("{other:?}"),
    };
    let domain = Domain::new();
    let body = format!(
        "[camera]\nname = \"mock0\"\n\
         [sensor]\ndriver = \"mock\"\nwidth = 1920\nheight = 1080\nfps = 30.0\npixel-format = \"rgb24\"\n\
         [sensor.mock]\nseed = 7\nscene = \"soccer\"\ncamera = \"broadcast\"\nplayers = 14\nreferees = 1\n\
         ball = true\ntext-patches = 6\npacing = \"lock-step\"\n\
         [streams]\nffov-scale = 0.25\nroi-fraction = 0.0625\nroi-scale = 1.0\n\
         [policy]\n{policy}\nhistory = {}\nhorizon = {}\nreplan-interval = {}\n\
         [detector]\nmodel = \"{}\"\nconfidence = {}\nnms-iou = 0.5\nnms = \"class-aware\"\nthreads = 1\n\
         [stats]\nprint = false\n",
        spec.history,
        spec.horizon,
        spec.replan_interval,
        models().join(DETECTOR).display(),
        spec.confidence,
    );
    let path = domain.daemon_config(&body);
    let text = std::fs::read_to_string(&path).unwrap();
    let config = DaemonConfig::parse(&text, "lock_step.toml", domain.dir.path()).unwrap();
    let sensor = fovea_daemon::open_sensor(&config).unwrap();
    let shutdown = Shutdown::new();
    let stop = shutdown.clone();
    let cfg = config.clone();
    let run = std::thread::spawn(move || {
        fovea_daemon::run_with(&cfg, sensor, Box::new(RecordingNotifier::default()), stop)
    });

    let shm = Shm::new("lock_step_client", &domain.shm_config()).unwrap();
    let camera = CameraName::new("mock0").unwrap();
    let start = Instant::now();
    let (roi, plans_sub) = loop {
        match (shm.frame_subscriber(&camera, Topic::Roi), shm.plan_subscriber(&camera)) {
            (Ok(r), Ok(p)) => break (r, p),
            _ if start.elapsed() < Duration::from_secs(30) => {
                std::thread::sleep(Duration::from_millis(10));
            }
            (r, p) => panic!("services did not come up: {:?} {:?}", r.err(), p.err()),
        }
    };
    // Host sequence - scene frame, from the frame headers.
    let mut offset: Option<u64> = None;
    let mut windows: Vec<Option<Window>> = vec![None; FRAMES as usize];
    let mut raw_plans = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(300);
    while windows.iter().any(Option::is_none) {
        assert!(Instant::now() < deadline, "frames stopped arriving: {windows:?}");
        if let Some(f) = roi.next(Duration::from_millis(50)).unwrap() {
            let h = f.header();
            offset.get_or_insert(h.sequence - h.driver_sequence);
            if let Some(w) = windows.get_mut(h.driver_sequence as usize) {
                let r = h.roi;
                *w = Some(Window { x: r.x, y: r.y, width: r.width, height: r.height });
            }
        }
        while let Some(p) = plans_sub.try_next().unwrap() {
            raw_plans.push(p);
        }
    }
    shutdown.request();
    run.join().unwrap().unwrap();
    let offset = offset.unwrap();
    let plans = raw_plans
        .iter()
        .filter(|p| p.source_sequence - offset < u64::from(FRAMES))
        .map(|p| {
            let entries = p.entries[..p.count as usize]
                .iter()
                .map(|e| {
                    let r = e.rect;
                    (
                        e.target_sequence - offset,
                        Window { x: r.x, y: r.y, width: r.width, height: r.height },
                    )
                })
                .collect();
            (p.source_sequence - offset, entries)
        })
        .collect();
    (plans, windows.into_iter().map(Option::unwrap).collect())
}

#[test]
fn the_daemon_in_lock_step_plans_exactly_as_the_evaluation() {
    let spec = spec();
    for method in [Method::Largest, Method::Follow, Method::Learned] {
        let (sim_plans, sim_windows, target) = simulated(&spec, method);
        let (daemon_plans, daemon_windows) = daemon(&spec, method, target);
        let sources: Vec<u64> = sim_plans.iter().map(|p| p.0).collect();
        eprintln!(
            "{}: {} plans from frames {sources:?}, {} ROI windows",
            method.name(),
            sim_plans.len(),
            sim_windows.len(),
        );
        assert_eq!(sources, (0..FRAMES as u64).step_by(8).collect::<Vec<_>>(), "{method:?}");
        assert_eq!(daemon_plans.len(), sim_plans.len(), "{method:?}: plans");
        for (d, s) in daemon_plans.iter().zip(&sim_plans) {
            assert_eq!(d, s, "{method:?}: the plan from frame {}", s.0);
        }
        assert_eq!(daemon_windows, sim_windows, "{method:?}: ROI windows");
        // The plans move the ROI: a test of a still ROI would prove little.
        let moved = sim_windows.windows(2).filter(|w| w[0] != w[1]).count();
        assert!(moved >= 10, "{method:?}: the ROI moved only {moved} times");
    }
}
