//! Zero-copy regression guard: after warm-up, the daemon (capture, policy, stats threads) and a
//! client receiving both streams make no payload-sized heap allocation per frame.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use fovea_daemon::{DaemonConfig, RecordingNotifier, Shutdown};
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::Domain;

/// The one place in the tests with `unsafe`: a global allocator that counts.
#[allow(unsafe_code)]
mod counting_allocator {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::sync::atomic::{AtomicU64, Ordering};

    /// Allocations of at least this many bytes are "payload-sized" (the smallest frame here is
    /// 388,800 bytes; a copy of a third of a frame is still caught).
    pub const LARGE: usize = 64 * 1024;

    pub static COUNT: AtomicU64 = AtomicU64::new(0);
    pub static BYTES: AtomicU64 = AtomicU64::new(0);
    pub static LARGE_COUNT: AtomicU64 = AtomicU64::new(0);
    pub static LARGEST: AtomicU64 = AtomicU64::new(0);

    thread_local! {
        /// This thread's allocations (a const-initialised cell: reading it never allocates).
        pub static MINE: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
    }

    pub struct Counting;

    fn record(size: usize) {
        MINE.with(|m| m.set(m.get() + 1));
        COUNT.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(size as u64, Ordering::Relaxed);
        LARGEST.fetch_max(size as u64, Ordering::Relaxed);
        if size >= LARGE {
            LARGE_COUNT.fetch_add(1, Ordering::Relaxed);
        }
    }

    // SAFETY: every method forwards to the system allocator with the caller's arguments
    // unchanged; the counters are atomics and never allocate.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            record(layout.size());
            // SAFETY: same contract as ours, forwarded.
            unsafe { System.alloc(layout) }
        }
        unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
            record(layout.size());
            // SAFETY: same contract as ours, forwarded.
            unsafe { System.alloc_zeroed(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: same contract as ours, forwarded.
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            record(new_size);
            // SAFETY: same contract as ours, forwarded.
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }
}

#[global_allocator]
static ALLOCATOR: counting_allocator::Counting = counting_allocator::Counting;

fn snapshot() -> (u64, u64, u64) {
    use counting_allocator::*;
    (
        COUNT.load(Ordering::Relaxed),
        BYTES.load(Ordering::Relaxed),
        LARGE_COUNT.load(Ordering::Relaxed),
    )
}

/// The two tests run one after the other: the daemon's counts are process-wide.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// This thread's allocations so far.
fn mine() -> u64 {
    counting_allocator::MINE.with(std::cell::Cell::get)
}

/// The policy thread's loop, `fovea_perception::Planner`, allocates nothing per frame once
/// warm: a mock scene's FFoV frames through the detector first (outside the count), then the
/// planner fed frame by frame (tracker update, the policy's hooks, a plan every `T_a` frames)
/// for `largest`, `follow` and the learned policy (its ROI crops included), counted on this
/// thread alone.
#[test]
fn the_planner_allocates_nothing_per_frame_after_warm_up() {
    use fovea_perception::detector::{DetectorConfig, FrameFormat, FrameView, YoloDetector};
    use fovea_perception::learned::{
        Decode, LearnedPolicy, RoiEncoder, SetTransformerNet, crop_resized, roi_align,
        roi_align_len,
    };
    use fovea_perception::policy::{Policy, PolicyChoice, Salience};
    use fovea_perception::{Cadence, Detection, FrameInput, Planner, RoiInput, TrackerConfig};

    let models = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models");
    let read = |p: &str| std::fs::read(models.join(p)).unwrap();
    let mut det = YoloDetector::new(
        &read("detector/fovea-yolo11n-det-480x288.onnx"),
        DetectorConfig::default(),
    )
    .unwrap();
    let scene = fovea_system_tests::default_scene();
    let (sw, sh, fw, fh) = (1920u32, 1080u32, 480u32, 270u32);
    let frames = 160u64;
    let _serial = SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    // (detections, their RoIAlign features)
    let mut inputs: Vec<(Vec<Detection>, Vec<f32>)> = Vec::new();
    for n in 0..frames {
        let all = fovea_scene::PixelRect::new(0, 0, sw, sh);
        let ffov = fovea_system_tests::render_rgb(&scene, n, all, fw, fh);
        let view = FrameView {
            data: &ffov,
            width: fw,
            height: fh,
            stride: fw as usize * 3,
            format: FrameFormat::Rgb24,
        };
        let mut d = Vec::new();
        det.detect(&view, &mut d).unwrap();
        let map = det.feature_map().unwrap();
        let k = roi_align_len(map.channels);
        let mut f = vec![0.0; k * d.len()];
        for (i, x) in d.iter().enumerate() {
            roi_align(&map, &x.bbox, &mut f[i * k..(i + 1) * k]);
        }
        inputs.push((d, f));
    }
    let g = fovea_perception::policy::PlanGeometry {
        sensor_width: sw,
        sensor_height: sh,
        roi_width: 480,
        roi_height: 270,
        track_to_sensor: 4.0,
    };
    let target =
        inputs[0].0.iter().find(|d| d.class == 1).map(|d| d.bbox.scaled(4.0, 4.0)).unwrap();
    let learned = || {
        let net = SetTransformerNet::new(&read("policy/fovea-policy-tracking.onnx"), 1).unwrap();
        let enc = RoiEncoder::new(&read("policy/fovea-mobilenetv3-small-roi96.onnx"), 1).unwrap();
        let mut p = LearnedPolicy::new(net, Decode::Argmax).with_encoder(enc);
        p.set_condition_box(Some(target));
        Box::new(p) as Box<dyn Policy + Send>
    };
    let policies: Vec<(&str, Box<dyn Policy + Send>)> = vec![
        ("largest", PolicyChoice::Salient(Salience::Largest).build()),
        ("follow", PolicyChoice::Follow { initial: target }.build()),
        ("learned", learned()),
    ];
    let warm = 80usize;
    for (name, policy) in policies {
        let mut planner = Planner::new(
            policy,
            TrackerConfig::default(),
            g,
            Cadence { horizon: 16, replan_interval: 8 },
        );
        let mut window = g.centre();
        // Allocations after warm-up: tracker and policy hooks; ROI crops; plans.
        let (mut observing, mut cropping, mut planning) = (0u64, 0u64, 0u64);
        let mut plans = 0;
        for (n, (d, f)) in inputs.iter().enumerate() {
            // The ROI frame, as the sensor would read it (rendered outside the count).
            let rect = fovea_scene::PixelRect::new(window.x, window.y, window.width, window.height);
            let pixels =
                fovea_system_tests::render_rgb(&scene, n as u64, rect, window.width, window.height);
            let view = FrameView {
                data: &pixels,
                width: window.width,
                height: window.height,
                stride: window.width as usize * 3,
                format: FrameFormat::Rgb24,
            };
            let before = mine();
            let frame =
                FrameInput { sequence: n as u64, detections: d, features: f, condition: None };
            planner.observe(&frame);
            let a1 = mine();
            let roi = RoiInput { sequence: n as u64, window, scale: (1.0, 1.0) };
            planner
                .observe_roi(&roi, &mut |b, size, input| crop_resized(&view, b, size, input))
                .unwrap();
            let a2 = mine();
            if let Some(p) = planner.plan(None) {
                window = p[0].window;
                plans += 1;
            }
            if n >= warm {
                observing += a1 - before;
                cropping += a2 - a1;
                planning += mine() - a2;
            }
            drop(pixels);
        }
        let per = |v: u64| v as f64 / (inputs.len() - warm) as f64;
        eprintln!(
            "{name}: allocations per frame after {warm} frames: {:.2} observing, {:.2} reading ROI crops, {:.2} planning ({plans} plans)",
            per(observing),
            per(cropping),
            per(planning)
        );
        assert!(plans >= 20, "{name}: {plans} plans");
        assert_eq!(observing, 0, "{name}: the tracker or the policy's observe hook allocates");
        if name != "learned" {
            assert_eq!(cropping + planning, 0, "{name}: planning allocates");
        }
        // The learned policy's networks run in tract, which allocates each operator's output
        // on every run (MobileNetV3-Small per crop, the Set Transformer per plan): counted
        // above, not held to zero.
    }
}

#[test]
fn no_payload_sized_allocation_per_frame_after_warm_up() {
    let _serial = SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let domain = Domain::new();
    let text = format!("[services]\niceoryx2-config = \"{}\"\n", domain.iceoryx2_config.display());
    let config = DaemonConfig::parse(&text, "zero_copy.toml", domain.dir.path()).unwrap();
    let sensor = fovea_daemon::open_sensor(&config).unwrap();
    let shutdown = Shutdown::new();
    let stop = shutdown.clone();
    let cfg = config.clone();
    let daemon = std::thread::spawn(move || {
        fovea_daemon::run_with(&cfg, sensor, Box::new(RecordingNotifier::default()), stop)
    });

    let shm = Shm::new("zero_copy_client", &domain.shm_config()).unwrap();
    let camera = CameraName::new("mock0").unwrap();
    let open = |topic| {
        let start = Instant::now();
        loop {
            match shm.frame_subscriber(&camera, topic) {
                Ok(s) => return s,
                Err(_) if start.elapsed() < Duration::from_secs(20) => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Err(e) => panic!("{e}"),
            }
        }
    };
    let ffov = open(Topic::Ffov);
    let roi = open(Topic::Roi);
    let mut received = 0u64;
    let mut checksum = 0u64;
    let mut receive = |until: u64| {
        let deadline = Instant::now() + Duration::from_secs(30);
        while received < until {
            assert!(Instant::now() < deadline, "frames stopped arriving");
            if let Some(frame) = roi.next(Duration::from_millis(200)).unwrap() {
                // Touch the pixels where they are, in shared memory.
                checksum = checksum
                    .wrapping_add(frame.pixels().iter().step_by(4096).map(|&b| u64::from(b)).sum());
                received += 1;
            }
            while let Some(f) = ffov.try_next().unwrap() {
                checksum = checksum.wrapping_add(u64::from(f.pixels()[0]));
            }
        }
    };

    receive(30); // warm-up: services, segments, connections, first plans
    let (count0, bytes0, large0) = snapshot();
    let frames = 90;
    receive(30 + frames);
    let (count1, bytes1, large1) = snapshot();

    shutdown.request();
    daemon.join().unwrap().unwrap();

    let per_frame_allocs = (count1 - count0) as f64 / frames as f64;
    let per_frame_bytes = (bytes1 - bytes0) as f64 / frames as f64;
    eprintln!(
        "over {frames} frames: {per_frame_allocs:.2} allocations and {per_frame_bytes:.0} bytes per frame, {} of at least {} bytes (checksum {checksum})",
        large1 - large0,
        counting_allocator::LARGE
    );
    assert_eq!(large1 - large0, 0, "payload-sized allocations in the frame path");
    // Far below one frame (388,800 bytes): what remains is per-plan bookkeeping and logging.
    assert!(per_frame_bytes < 4096.0, "{per_frame_bytes} bytes allocated per frame");
}
