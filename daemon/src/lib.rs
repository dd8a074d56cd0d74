//! `fovead`, the fovea edge daemon, as a library: [`run`] is the whole daemon; the binary only
//! parses arguments, sets up logging and signals, and calls it.
//!
//! # Threads
//! - **capture** ([`capture`]): owns the sensor and the FFoV/ROI publishers; the driver writes
//!   each frame into a loaned sample, the thread fills the header, sends and notifies; it applies
//!   plans from the policy thread and reconnects when the sensor disappears.
//! - **policy** ([`policy`]): subscribes to the FFoV stream like any client, replans every `T_a`
//!   frames, sends plans to the capture thread (crossbeam) and publishes them.
//! - **supervisor** (the caller of [`run`]): dead-node cleanup, stats publishing and the live
//!   stats line, `sd_notify` readiness, status and watchdog.
//!
//! Only this crate knows about configuration files, signals, systemd and exit codes.

pub mod capture;
pub mod config;
pub mod health;
pub mod inference;
pub mod notify;
pub mod policy;
pub mod shared;
pub mod shutdown;
pub mod supervisor;

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use fovea_drivers::clock::monotonic_ns;
use fovea_drivers::replay::{ReplaySettings, ReplaySource};
use fovea_drivers::soft::SoftSensor;
use fovea_drivers::usb::{DeviceSettings, MockUsbDevice, UsbSensor, UsbSensorOptions};
use fovea_drivers::{Sensor, SensorError};
use fovea_shm::{Qos, Shm, ShmConfig, ShmError};

pub use config::{ConfigError, DaemonConfig};
pub use notify::{Notifier, RecordingNotifier, SdNotifier};
pub use shutdown::Shutdown;

use crate::capture::CaptureStage;
use crate::config::{DriverConfig, PolicyKind};
use crate::inference::InferenceStage;
use crate::policy::{PolicyStage, SceneOracle};
use crate::shared::{Shared, Stage};

/// How often the supervisor removes the nodes of processes that died attached.
const DEAD_NODE_SWEEP: Duration = Duration::from_secs(5);

/// Why the daemon stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The sensor could not be opened or configured.
    #[error("opening the {driver} sensor: {source}")]
    Sensor {
        /// Driver.
        driver: String,
        /// Cause.
        source: SensorError,
    },
    /// The sensor's size contradicts the configuration.
    #[error("{0}")]
    SensorMismatch(String),
    /// Shared memory failed.
    #[error(transparent)]
    Shm(#[from] ShmError),
    /// A stage stopped with an error.
    #[error("{stage} stage failed: {reason}")]
    Stage {
        /// Stage name.
        stage: &'static str,
        /// Cause.
        reason: String,
    },
    /// The mock scene settings are invalid.
    #[error("mock sensor: {0}")]
    Scene(#[from] fovea_scene::SceneError),
    /// No first frame arrived in time.
    #[error("no frame within {0:?} of start-up")]
    NoFirstFrame(Duration),
    /// A model file that the configuration names cannot be read, or is not the model its key
    /// needs: a configuration error, which `fovead` reports as one and exits 2 for
    /// ([`DaemonError::as_config_error`]).
    #[error("{path} (key `{key}`): {reason}")]
    Model {
        /// The configuration key that names the file.
        key: &'static str,
        /// The model file.
        path: String,
        /// Why.
        reason: String,
    },
}

impl DaemonError {
    /// This error as an error of the configuration file `file`, when it is one (a model that
    /// the file names is missing, corrupt or of the wrong kind), so that it is reported like
    /// any other bad key.
    pub fn as_config_error(&self, file: &str) -> Option<ConfigError> {
        match self {
            Self::Model { key, path, reason } => Some(ConfigError {
                file: file.to_owned(),
                key: Some((*key).to_owned()),
                reason: format!("{path}: {reason}"),
            }),
            _ => None,
        }
    }
}

fn model_error(key: &'static str, path: &std::path::Path, reason: String) -> DaemonError {
    DaemonError::Model { key, path: path.display().to_string(), reason }
}

fn read_model(key: &'static str, path: &std::path::Path) -> Result<Vec<u8>, DaemonError> {
    std::fs::read(path).map_err(|e| model_error(key, path, format!("cannot read: {e}")))
}

/// Loads the configured saliency detector (key `detector.model`).
fn load_detector(
    d: &config::DetectorSettings,
) -> Result<fovea_perception::detector::YoloDetector, DaemonError> {
    const KEY: &str = "detector.model";
    let bytes = read_model(KEY, &d.model)?;
    let variant = match d.config.variant {
        fovea_perception::detector::YoloVariant::Detect => "detect",
        fovea_perception::detector::YoloVariant::Obb => "obb",
    };
    fovea_perception::detector::YoloDetector::new(&bytes, d.config).map_err(|e| {
        model_error(KEY, &d.model, format!("not a usable YOLO-11n {variant} export: {e}"))
    })
}

/// Checks that the learned policy can be fed by the detector: its object tokens carry
/// RoIAlign features of the detector's `p3` map, so the map's size must be the one the policy
/// was trained on.
fn check_learned_features(
    l: &config::LearnedSettings,
    parts: &fovea_perception::learned::LearnedPolicy,
    detector: &fovea_perception::detector::ModelFacts,
    detector_path: &std::path::Path,
) -> Result<(), DaemonError> {
    let want = parts.shape().global_dim;
    let reason = match detector.feature_channels {
        Some(c) if fovea_perception::learned::roi_align_len(c) == want => return Ok(()),
        Some(c) => format!(
            "expects {want}-d detector features; the p3 map of {} gives {} ({c} channels)",
            detector_path.display(),
            fovea_perception::learned::roi_align_len(c)
        ),
        None => format!(
            "expects {want}-d detector features; {} has no p3 output (export it with train/detector/export.py)",
            detector_path.display()
        ),
    };
    Err(model_error("policy.learned-model", &l.model, reason))
}

/// Loads every model the configuration names, exactly as start-up does, and checks that they
/// fit together: what `fovead --check-config` runs. Returns one line per model.
///
/// # Errors
/// [`ConfigError`] of the configuration's file, naming the key and the model file.
pub fn check_models(config: &DaemonConfig) -> Result<Vec<String>, ConfigError> {
    load_models(config).map_err(|e| {
        e.as_config_error(&config.source).unwrap_or_else(|| ConfigError {
            file: config.source.clone(),
            key: None,
            reason: e.to_string(),
        })
    })
}

fn load_models(config: &DaemonConfig) -> Result<Vec<String>, DaemonError> {
    let mut lines = Vec::new();
    let detector = match &config.detector {
        Some(d) => {
            let f = load_detector(d)?.facts();
            lines.push(format!(
                "detector {}: {}x{} input, {} classes, {:.2} M parameters, {:.2} GFLOPs",
                d.model.display(),
                f.input_width,
                f.input_height,
                f.classes,
                f.parameters as f64 / 1e6,
                f.gflops
            ));
            Some((d, f))
        }
        None => None,
    };
    if let PolicyKind::Learned(l) = &config.policy.kind {
        let parts = load_learned(l)?;
        if let Some((d, f)) = &detector {
            check_learned_features(l, &parts, f, &d.model)?;
        }
        let shape = parts.shape();
        lines.push(format!(
            "learned policy {} with ROI encoder {}: {} objects, {} frames of history, {} planned",
            l.model.display(),
            l.encoder.display(),
            shape.max_objects,
            shape.history,
            shape.horizon
        ));
    }
    Ok(lines)
}

/// Loads the learned policy's two networks (one thread each: they run on the policy thread),
/// conditioned on the configured box.
fn load_learned(
    l: &config::LearnedSettings,
) -> Result<fovea_perception::learned::LearnedPolicy, DaemonError> {
    use fovea_perception::learned::{Decode, LearnedPolicy, RoiEncoder, SetTransformerNet};
    const MODEL: &str = "policy.learned-model";
    const ENCODER: &str = "policy.roi-encoder";
    let net = SetTransformerNet::new(&read_model(MODEL, &l.model)?, 1).map_err(|e| {
        model_error(MODEL, &l.model, format!("not a usable Set Transformer policy: {e}"))
    })?;
    let encoder = RoiEncoder::new(&read_model(ENCODER, &l.encoder)?, 1)
        .map_err(|e| model_error(ENCODER, &l.encoder, format!("not a usable ROI encoder: {e}")))?;
    let shape = net.shape();
    if shape.roi_dim != encoder.dim() {
        return Err(model_error(
            MODEL,
            &l.model,
            format!(
                "expects {}-d ROI features; the encoder {} gives {}",
                shape.roi_dim,
                l.encoder.display(),
                encoder.dim()
            ),
        ));
    }
    let (nf, ef) = (net.facts(), encoder.facts());
    tracing::info!(
        model = %l.model.display(),
        encoder = %l.encoder.display(),
        objects = shape.max_objects,
        history = shape.history,
        horizon = shape.horizon,
        parameters = nf.parameters + ef.parameters,
        conditioned = l.condition.is_some(),
        "learned policy loaded"
    );
    let decode = match l.decode {
        config::LearnedDecode::Argmax => Decode::Argmax,
        config::LearnedDecode::Sample { seed } => Decode::Sample { seed },
    };
    let mut policy = LearnedPolicy::new(net, decode).with_encoder(encoder);
    policy.set_condition_box(l.condition.map(|b| {
        fovea_perception::BBox::from_xywh(b[0] as f32, b[1] as f32, b[2] as f32, b[3] as f32)
    }));
    Ok(policy)
}

/// Opens the configured sensor (the built-in mock device, or a USB device through libusb).
///
/// # Errors
/// [`DaemonError::Sensor`] when the device is missing or refuses, [`DaemonError::Scene`] for
/// invalid mock settings.
pub fn open_sensor(cfg: &DaemonConfig) -> Result<Box<dyn Sensor + Send>, DaemonError> {
    let options =
        UsbSensorOptions { control_timeout: cfg.control_timeout, frame_timeout: cfg.frame_timeout };
    match &cfg.driver {
        DriverConfig::Mock { scene, pacing, faults, .. } => {
            let mut settings = DeviceSettings::new(scene.clone());
            settings.pacing = *pacing;
            settings.max_fps = cfg.streams.fps.max(60.0);
            if faults.any() {
                tracing::warn!(?faults, "the mock sensor injects faults ([sensor.mock.faults])");
            }
            let device = MockUsbDevice::with_faults(settings, *faults)?;
            let sensor = UsbSensor::open(device, options)
                .map_err(|source| DaemonError::Sensor { driver: "mock".into(), source })?;
            Ok(Box::new(sensor))
        }
        DriverConfig::Usb { vid, pid, serial } => open_usb(*vid, *pid, serial.clone(), options),
        DriverConfig::V4l2 { device, size, format, buffers, crop } => {
            let settings = fovea_driver_v4l2::V4l2Settings {
                device: device.clone(),
                width: size.0,
                height: size.1,
                fps: cfg.streams.fps,
                format: *format,
                output: cfg.streams.format,
                buffers: *buffers,
                timeout: cfg.frame_timeout,
            };
            let driver = format!("v4l2 {}", device.display());
            let source = fovea_driver_v4l2::V4l2Source::open(settings)
                .map_err(|source| DaemonError::Sensor { driver, source })?;
            Ok(Box::new(SoftSensor::with_crop(source, *crop)))
        }
        DriverConfig::Replay { path, pacing, fps, looping } => {
            let settings = ReplaySettings {
                path: path.clone(),
                // An image folder has no rate of its own: [sensor] fps gives it.
                fps: fps.or_else(|| path.is_dir().then_some(cfg.streams.fps)),
                pacing: *pacing,
                looping: *looping,
            };
            let source = ReplaySource::open(settings).map_err(|source| DaemonError::Sensor {
                driver: format!("replay {}", path.display()),
                source,
            })?;
            Ok(Box::new(SoftSensor::new(source)))
        }
    }
}

#[cfg(feature = "usb")]
fn open_usb(
    vid: u16,
    pid: u16,
    serial: Option<String>,
    options: UsbSensorOptions,
) -> Result<Box<dyn Sensor + Send>, DaemonError> {
    let selector = fovea_driver_usb::UsbSelector { vid, pid, serial };
    let driver = format!("usb {selector}");
    let transport = fovea_driver_usb::RusbTransport::open(selector)
        .map_err(|e| DaemonError::Sensor { driver: driver.clone(), source: e.into() })?;
    let sensor = UsbSensor::open(transport, options)
        .map_err(|source| DaemonError::Sensor { driver, source })?;
    Ok(Box::new(sensor))
}

#[cfg(not(feature = "usb"))]
fn open_usb(
    vid: u16,
    pid: u16,
    _serial: Option<String>,
    _options: UsbSensorOptions,
) -> Result<Box<dyn Sensor + Send>, DaemonError> {
    Err(DaemonError::Sensor {
        driver: format!("usb {vid:04x}:{pid:04x}"),
        source: SensorError::Invalid("this fovead was built without the `usb` feature".into()),
    })
}

/// Runs the daemon until `shutdown` is requested: opens the configured sensor and reports to
/// systemd through `$NOTIFY_SOCKET`.
///
/// # Errors
/// [`DaemonError`] when start-up fails or a stage fails for good.
pub fn run(config: &DaemonConfig, shutdown: Shutdown) -> Result<(), DaemonError> {
    let sensor = open_sensor(config)?;
    run_with(config, sensor, Box::new(SdNotifier::from_env()), shutdown)
}

/// [`run`] with the sensor and notifier supplied by the caller (tests, other front-ends).
///
/// # Errors
/// As [`run`].
pub fn run_with(
    config: &DaemonConfig,
    mut sensor: Box<dyn Sensor + Send>,
    mut notifier: Box<dyn Notifier>,
    shutdown: Shutdown,
) -> Result<(), DaemonError> {
    let started = monotonic_ns();
    let shm_config = ShmConfig { iceoryx2_config: config.iceoryx2_config.clone() };

    let shm_dir = std::path::Path::new(fovea_shm::ownership::SHM_DIR);
    if fovea_shm::ownership::writable_by_everyone(shm_dir) {
        tracing::warn!(
            "{} is shared with every local user: another user can stop fovead and its clients from starting (iceoryx2 0.10's node counter there is world-writable); under systemd, fovead.service gives the daemon and its clients a private one (systemd/README.md)",
            shm_dir.display()
        );
    }
    // Resources of daemons and clients that died without cleaning up.
    let iox_config = shm_config.load()?;
    let removed = fovea_shm::admin::cleanup_dead_nodes(&iox_config)?;
    if removed > 0 {
        tracing::info!(removed, "cleaned up dead iceoryx2 nodes");
    }

    let info = sensor.info().clone();
    if let Some((w, h)) = config.sensor_size
        && (w, h) != (info.width, info.height)
    {
        return Err(DaemonError::SensorMismatch(format!(
            "{}: sensor.width/height say {w}x{h} but the device reports {}x{}",
            config.source, info.width, info.height
        )));
    }
    let wanted = config.streams.resolve(info.width, info.height);
    let streams = sensor
        .configure(&wanted)
        .map_err(|source| DaemonError::Sensor { driver: info.driver.to_owned(), source })?;
    if streams != wanted {
        tracing::warn!(?wanted, applied = ?streams, "the sensor applied a different stream configuration");
    }
    tracing::info!(
        driver = info.driver,
        model = %info.model,
        serial = %info.serial,
        device_format = %info.device_format.map_or_else(|| streams.format.name().to_owned(), |f| String::from_utf8_lossy(&f).trim_end().to_owned()),
        sensor = %format!("{}x{}", info.width, info.height),
        ffov = %format!("{}x{}", streams.ffov_width, streams.ffov_height),
        roi = %format!("{}x{} -> {}x{}", streams.roi_width, streams.roi_height, streams.roi_output_width, streams.roi_output_height),
        format = streams.format.name(),
        fps = streams.fps,
        budget = config::resolved_budget(&streams, info.width, info.height),
        "sensor configured"
    );
    if fovea_shm::uninit::POISONED {
        tracing::info!(
            poison = format!("{:#04x}", fovea_shm::uninit::POISON),
            "debug build: every frame loan is poisoned before the driver writes it"
        );
    }

    let detector = match &config.detector {
        Some(d) => {
            let det = load_detector(d)?;
            let f = det.facts();
            tracing::info!(
                model = %d.model.display(),
                input = %format!("{}x{}", f.input_width, f.input_height),
                classes = f.classes,
                parameters = f.parameters,
                gflops = format!("{:.2}", f.gflops),
                "detector loaded"
            );
            Some(det)
        }
        None => None,
    };
    let oracle = match (&config.policy.kind, &config.driver) {
        (PolicyKind::Oracle { target }, DriverConfig::Mock { scene, .. }) => {
            Some(SceneOracle::new(scene.clone(), *target)?)
        }
        _ => None,
    };

    let chosen: Box<dyn fovea_perception::policy::Policy + Send> =
        match (&config.policy.kind, policy::make_policy(&config.policy, streams.fps)) {
            (_, Some(p)) => p,
            (PolicyKind::Learned(l), None) => {
                let parts = load_learned(l)?;
                if let (Some(det), Some(d)) = (&detector, &config.detector) {
                    check_learned_features(l, &parts, &det.facts(), &d.model)?;
                }
                Box::new(parts)
            }
            (other, None) => {
                return Err(DaemonError::Stage {
                    stage: "policy",
                    reason: format!("no planner for {other:?}"),
                });
            }
        };
    let features = chosen.wants_features();
    let condition = chosen.condition_box();
    let geometry = fovea_perception::policy::PlanGeometry {
        sensor_width: info.width,
        sensor_height: info.height,
        roi_width: streams.roi_width,
        roi_height: streams.roi_height,
        track_to_sensor: info.width as f32 / streams.ffov_width as f32,
    };
    let max_targets = info.max_schedule_len.min(fovea_shm::MAX_PLAN_ENTRIES);
    let horizon = config.policy.horizon.min(max_targets as u32).max(1);
    if horizon < config.policy.horizon {
        tracing::warn!(
            configured = config.policy.horizon,
            used = horizon,
            "the sensor takes shorter plans than policy.horizon"
        );
    }
    let planner = fovea_perception::Planner::new(
        chosen,
        config.tracker,
        geometry,
        fovea_perception::Cadence { horizon, replan_interval: config.policy.replan_interval },
    );

    let shared = Arc::new(Shared::new());
    let sequence_base = capture::sequence_base(shared.run_id, streams.roi_period);
    tracing::info!(
        run_id = shared.run_id,
        first_sequence = sequence_base,
        "run identity (sequences continue above every earlier run's)"
    );
    shared.set_running(Stage::Inference, detector.is_some());
    // The mock is the USB host code over an in-process device: name it as configured.
    let driver_name = match config.driver {
        DriverConfig::Mock { .. } => "mock",
        _ => info.driver,
    };
    let _ = shared.identity.set((
        fovea_shm::wire::Stats::driver_field(driver_name),
        info.device_format.unwrap_or([0; 4]),
    ));
    // Waiting for plans between frames helps where a frame's ROI is fixed when it is
    // captured; a sensor that reads each ROI on demand takes the latest plan anyway, and its
    // device paces the reads.
    let frame_period = match &config.driver {
        _ if sensor.reads_roi_on_demand() => None,
        DriverConfig::Mock { pacing: fovea_drivers::usb::Pacing::FreeRunning, .. } => None,
        _ => Some(Duration::from_secs_f64(1.0 / streams.fps)),
    };
    let lock_step = matches!(config.driver, DriverConfig::Mock { lock_step: true, .. });
    // The policy stage runs whenever there is an ROI to plan or a detector to track.
    let policy_runs = config.streams.mode.plans() || detector.is_some();
    let (plan_tx, plan_rx) = crossbeam_channel::bounded(4);
    let (det_tx, det_rx) = crossbeam_channel::bounded(8);
    let capture = CaptureStage {
        camera: config.camera.clone(),
        camera_id: config.camera_id,
        shm: shm_config.clone(),
        max_subscribers: config.max_subscribers,
        // At most one stage reads the FFoV (inference, or the policy as its frame clock); the
        // learned policy reads the ROI.
        own_subscribers: [1, usize::from(matches!(config.policy.kind, PolicyKind::Learned(_)))],
        sensor,
        streams,
        plans: plan_rx,
        frame_period,
        lock_step: lock_step && policy_runs,
        health: config.health,
        sequence_base,
        shared: Arc::clone(&shared),
        shutdown: shutdown.clone(),
    };
    let policy = PolicyStage {
        camera: config.camera.clone(),
        camera_id: config.camera_id,
        shm: shm_config.clone(),
        max_subscribers: config.max_subscribers,
        plan: config.streams.mode.plans(),
        lock_step,
        planner,
        detections: detector.is_some().then_some(det_rx),
        oracle,
        plans: plan_tx,
        shared: Arc::clone(&shared),
        shutdown: shutdown.clone(),
    };
    let spawn_err = |stage: &'static str| {
        move |e: std::io::Error| DaemonError::Stage {
            stage,
            reason: format!("cannot spawn thread: {e}"),
        }
    };
    let s1 = Arc::clone(&shared);
    let capture_thread = std::thread::Builder::new()
        .name("capture".into())
        .spawn(move || {
            if let Err(e) = capture.run() {
                s1.set_fatal(format!("capture: {e}"));
            }
        })
        .map_err(spawn_err("capture"))?;
    let s2 = Arc::clone(&shared);
    // The policy thread plans the ROI and tracks the detections; a baseline without an ROI
    // and without a detector leaves it nothing to do.
    shared.set_running(Stage::Policy, policy_runs);
    let policy_thread = if policy_runs {
        Some(
            std::thread::Builder::new()
                .name("policy".into())
                .spawn(move || {
                    if let Err(e) = policy.run() {
                        s2.set_fatal(format!("policy: {e}"));
                    }
                })
                .map_err(spawn_err("policy"))?,
        )
    } else {
        drop(policy);
        None
    };
    let inference_thread = match detector {
        Some(detector) => {
            let stage = InferenceStage {
                camera: config.camera.clone(),
                camera_id: config.camera_id,
                shm: shm_config.clone(),
                max_subscribers: config.max_subscribers,
                detector,
                results: det_tx,
                features,
                condition,
                shared: Arc::clone(&shared),
                shutdown: shutdown.clone(),
            };
            let s3 = Arc::clone(&shared);
            Some(
                std::thread::Builder::new()
                    .name("inference".into())
                    .spawn(move || {
                        if let Err(e) = stage.run() {
                            s3.set_fatal(format!("inference: {e}"));
                        }
                    })
                    .map_err(spawn_err("inference"))?,
            )
        }
        None => None,
    };

    let result =
        supervise(config, &shm_config, &iox_config, &shared, notifier.as_mut(), &shutdown, started);

    shutdown.request();
    notifier.stopping();
    let threads = [
        ("capture", Some(capture_thread)),
        ("policy", policy_thread),
        ("inference", inference_thread),
    ];
    for (name, t) in threads.into_iter().filter_map(|(n, t)| t.map(|t| (n, t))) {
        if t.join().is_err() {
            tracing::error!(thread = name, "thread panicked");
        }
    }
    // The run's totals, once every stage has stopped (nothing counts any more).
    let totals = supervisor::make_stats(
        &shared,
        config.camera_id,
        monotonic_ns(),
        started,
        &mut supervisor::RateState::default(),
        (0, 0),
        (0, 0),
    );
    tracing::info!(
        frames_ffov = totals.frames[0],
        frames_roi = totals.frames[1],
        dropped = totals.dropped,
        corrupt = totals.corrupt,
        timeouts = totals.timeouts,
        reconnects = totals.reconnects,
        plans = totals.plans,
        plans_refused = totals.plans_refused,
        run_id = totals.run_id,
        "stopped: run totals"
    );
    if let Some(reason) = shared.fatal() {
        return Err(DaemonError::Stage { stage: "daemon", reason });
    }
    result
}

/// The supervisor loop: readiness, stats, status, watchdog and the dead-node sweep, until
/// shutdown or a fatal error.
fn supervise(
    config: &DaemonConfig,
    shm_config: &ShmConfig,
    iox_config: &fovea_shm::admin::Config,
    shared: &Shared,
    notifier: &mut dyn Notifier,
    shutdown: &Shutdown,
    started: u64,
) -> Result<(), DaemonError> {
    let shm = Shm::new(fovea_shm::admin::DAEMON_STATS_NODE, shm_config)?;
    let stats_pub = shm.stats_publisher(&config.camera, Qos::stats(config.max_subscribers))?;
    let watchdog_every = notifier.watchdog_timeout().map(|t| t / 2);
    match watchdog_every {
        Some(every) => {
            tracing::info!(every_ms = every.as_millis() as u64, "systemd watchdog enabled")
        }
        None => tracing::debug!("no systemd watchdog"),
    }
    let tick = Duration::from_millis(50);
    let first_frame_deadline = Duration::from_secs(30);
    let mut ready = false;
    let mut next_stats = started + config.stats_interval.as_nanos() as u64;
    let mut next_watchdog = started;
    let mut rates = supervisor::RateState::default();
    let mut scratch = Vec::with_capacity(4096);
    let mut was_hung = false;
    let mut was_failing = false;
    let mut next_sweep = started + DEAD_NODE_SWEEP.as_nanos() as u64;
    while !shutdown.is_requested() {
        std::thread::sleep(tick);
        let now = monotonic_ns();
        if now >= next_sweep {
            // Clients killed while attached keep their subscriber slots (and the frames they
            // held) until someone removes their nodes: the daemon does, every few seconds.
            next_sweep = now + DEAD_NODE_SWEEP.as_nanos() as u64;
            match fovea_shm::admin::cleanup_dead_nodes(iox_config) {
                Ok(0) => {}
                Ok(removed) => tracing::info!(removed, "cleaned up dead iceoryx2 nodes"),
                Err(e) => tracing::warn!(error = %e, "dead-node sweep failed"),
            }
        }
        if shared.fatal().is_some() {
            return Ok(()); // reported by the caller
        }
        if !ready {
            if shared.first_frame.load(Ordering::Relaxed) {
                ready = true;
                notifier.ready();
                notifier.status(&format!("{}: streaming", config.camera));
                tracing::info!(
                    after_ms = (now - started) / 1_000_000,
                    "ready: first frame published"
                );
            } else if Duration::from_nanos(now - started) > first_frame_deadline {
                return Err(DaemonError::NoFirstFrame(first_frame_deadline));
            }
        }
        let hung = supervisor::hung_stages(shared, now, started, config.stage_timeout);
        if !hung.is_empty() && !was_hung {
            let names: Vec<&str> = hung.iter().map(|s| s.name()).collect();
            tracing::error!(stages = ?names, "stage hung: withholding the watchdog");
        }
        was_hung = !hung.is_empty();
        let failing = supervisor::failing(shared, config.health.failure_limit);
        if failing.is_some() != was_failing {
            match failing {
                Some(n) => tracing::error!(
                    failed_reads = n,
                    limit = config.health.failure_limit,
                    "the sensor fails every frame read: withholding the watchdog (systemd restarts the daemon)"
                ),
                None => tracing::info!("frame reads succeed again: the watchdog is fed"),
            }
        }
        was_failing = failing.is_some();
        if let Some(every) = watchdog_every
            && ready
            && hung.is_empty()
            && failing.is_none()
            && now >= next_watchdog
        {
            notifier.watchdog();
            next_watchdog = now + every.as_nanos() as u64;
        }
        if now >= next_stats {
            next_stats = now + config.stats_interval.as_nanos() as u64;
            let latency = shared.take_latency(&mut scratch);
            let inference = shared.take_inference(&mut scratch);
            let stats = supervisor::make_stats(
                shared,
                config.camera_id,
                now,
                started,
                &mut rates,
                latency,
                inference,
            );
            stats_pub.publish(&stats)?;
            let line = supervisor::status_line(config.camera.as_str(), &stats, &hung, failing);
            if ready {
                notifier.status(&line);
            }
            if config.print_stats {
                tracing::info!("{line}");
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn driver_and_wire_flags_agree() {
        use fovea_drivers::flags as d;
        use fovea_shm::wire::frame_flags as w;
        assert_eq!(
            [d::ROI_HELD, d::ROI_DEFAULT, d::RECONNECTED, d::CROP_HARDWARE, d::CROP_SOFTWARE],
            [w::ROI_HELD, w::ROI_DEFAULT, w::RECONNECTED, w::CROP_HARDWARE, w::CROP_SOFTWARE]
        );
    }
}
