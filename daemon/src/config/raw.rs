//! The file as written: one struct per section, serde enums for every closed set of names, and
//! the documented defaults (`configs/README.md`). Unknown keys and unknown names are refused by
//! serde, which names the key and lists the accepted values.

use std::path::PathBuf;

use fovea_scene::{CameraMotion, SceneConfig, SceneKind};
use serde::Deserialize;

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub(super) struct RawConfig {
    #[serde(default)]
    pub camera: RawCamera,
    #[serde(default)]
    pub sensor: RawSensor,
    #[serde(default)]
    pub streams: RawStreams,
    #[serde(default)]
    pub detector: RawDetector,
    #[serde(default)]
    pub tracker: RawTracker,
    #[serde(default)]
    pub policy: RawPolicy,
    #[serde(default)]
    pub services: RawServices,
    #[serde(default)]
    pub stats: RawStats,
    #[serde(default)]
    pub watchdog: RawWatchdog,
    #[serde(default)]
    pub logging: RawLogging,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawCamera {
    pub name: String,
    pub id: u32,
}

impl Default for RawCamera {
    fn default() -> Self {
        Self { name: "mock0".into(), id: 0 }
    }
}

/// `sensor.driver`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Driver {
    Mock,
    Usb,
    V4l2,
    Replay,
}

/// `sensor.pixel-format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Format {
    Rgb24,
    Grey8,
}

impl From<Format> for fovea_drivers::PixelFormat {
    fn from(f: Format) -> Self {
        match f {
            Format::Rgb24 => Self::Rgb24,
            Format::Grey8 => Self::Grey8,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawSensor {
    pub driver: Driver,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub fps: f64,
    pub pixel_format: Format,
    pub frame_timeout_ms: u64,
    pub control_timeout_ms: u64,
    #[serde(default)]
    pub mock: RawMock,
    #[serde(default)]
    pub usb: RawUsb,
    #[serde(default)]
    pub v4l2: RawV4l2,
    #[serde(default)]
    pub replay: RawReplay,
}

impl Default for RawSensor {
    fn default() -> Self {
        Self {
            driver: Driver::Mock,
            width: None,
            height: None,
            fps: 30.0,
            pixel_format: Format::Rgb24,
            frame_timeout_ms: 500,
            control_timeout_ms: 500,
            mock: RawMock::default(),
            usb: RawUsb::default(),
            v4l2: RawV4l2::default(),
            replay: RawReplay::default(),
        }
    }
}

/// `sensor.v4l2.format`: what to ask the device for (`auto`: the best it offers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum V4l2Format {
    Auto,
    Yuyv,
    Mjpeg,
    Rgb24,
    Bgr24,
    Grey,
}

impl V4l2Format {
    pub fn source_format(self) -> Option<fovea_drivers::soft::SourceFormat> {
        use fovea_drivers::soft::SourceFormat;
        match self {
            Self::Auto => None,
            Self::Yuyv => Some(SourceFormat::Yuyv),
            Self::Mjpeg => Some(SourceFormat::Mjpeg),
            Self::Rgb24 => Some(SourceFormat::Rgb24),
            Self::Bgr24 => Some(SourceFormat::Bgr24),
            Self::Grey => Some(SourceFormat::Grey),
        }
    }
}

/// `sensor.v4l2.crop`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Crop {
    Auto,
    Software,
    Hardware,
}

impl From<Crop> for fovea_drivers::soft::CropMode {
    fn from(c: Crop) -> Self {
        match c {
            Crop::Auto => Self::Auto,
            Crop::Software => Self::Software,
            Crop::Hardware => Self::Hardware,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawV4l2 {
    pub device: PathBuf,
    pub format: V4l2Format,
    pub buffers: u32,
    pub crop: Crop,
}

impl Default for RawV4l2 {
    fn default() -> Self {
        Self {
            device: "/dev/video0".into(),
            format: V4l2Format::Auto,
            buffers: 4,
            crop: Crop::Auto,
        }
    }
}

/// `sensor.replay.pacing`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum ReplayPacing {
    Realtime,
    LockStep,
}

impl From<ReplayPacing> for fovea_drivers::replay::ReplayPacing {
    fn from(p: ReplayPacing) -> Self {
        match p {
            ReplayPacing::Realtime => Self::Realtime,
            ReplayPacing::LockStep => Self::LockStep,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawReplay {
    pub path: Option<PathBuf>,
    pub pacing: ReplayPacing,
    pub fps: Option<f64>,
    #[serde(rename = "loop")]
    pub looping: bool,
}

impl Default for RawReplay {
    fn default() -> Self {
        Self { path: None, pacing: ReplayPacing::Realtime, fps: None, looping: false }
    }
}

/// `sensor.mock.pacing`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum MockPacing {
    Realtime,
    FreeRunning,
    LockStep,
}

impl From<MockPacing> for fovea_drivers::usb::Pacing {
    fn from(p: MockPacing) -> Self {
        match p {
            MockPacing::Realtime => Self::Realtime,
            MockPacing::FreeRunning | MockPacing::LockStep => Self::FreeRunning,
        }
    }
}

/// `sensor.mock.scene`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Scene {
    Soccer,
    Road,
}

impl From<Scene> for SceneKind {
    fn from(s: Scene) -> Self {
        match s {
            Scene::Soccer => Self::Soccer,
            Scene::Road => Self::Road,
        }
    }
}

impl From<SceneKind> for Scene {
    fn from(s: SceneKind) -> Self {
        match s {
            SceneKind::Soccer => Self::Soccer,
            SceneKind::Road => Self::Road,
        }
    }
}

/// `sensor.mock.camera`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Camera {
    Static,
    Broadcast,
}

impl From<Camera> for CameraMotion {
    fn from(c: Camera) -> Self {
        match c {
            Camera::Static => Self::Static,
            Camera::Broadcast => Self::Broadcast,
        }
    }
}

impl From<CameraMotion> for Camera {
    fn from(c: CameraMotion) -> Self {
        match c {
            CameraMotion::Static => Self::Static,
            CameraMotion::Broadcast => Self::Broadcast,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawMock {
    pub seed: u64,
    pub scene: Scene,
    pub camera: Camera,
    pub players: u32,
    pub referees: u32,
    pub ball: bool,
    pub text_patches: u32,
    pub pacing: MockPacing,
    #[serde(default)]
    pub faults: RawFaults,
}

/// `[sensor.mock.faults]`: chances per frame (`stall`: per plan request).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawFaults {
    pub seed: u64,
    pub timeout: f64,
    pub truncated: f64,
    pub corrupt_crc: f64,
    pub wrong_magic: f64,
    pub unplug: f64,
    pub unplug_ms: u64,
    pub stall: f64,
    pub after_frames: u64,
}

impl Default for RawFaults {
    /// The mock's own defaults (no faults).
    fn default() -> Self {
        let f = fovea_drivers::usb::FaultRates::default();
        Self {
            seed: f.seed,
            timeout: f.timeout,
            truncated: f.truncated,
            corrupt_crc: f.corrupt_crc,
            wrong_magic: f.wrong_magic,
            unplug: f.unplug,
            unplug_ms: f.unplug_duration.as_millis() as u64,
            stall: f.stall,
            after_frames: f.after_frames,
        }
    }
}

impl Default for RawMock {
    fn default() -> Self {
        let s = SceneConfig::default();
        Self {
            seed: s.seed,
            scene: s.kind.into(),
            camera: s.camera.into(),
            players: s.players,
            referees: s.referees,
            ball: s.ball,
            text_patches: s.text_patches,
            pacing: MockPacing::Realtime,
            faults: RawFaults::default(),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawUsb {
    pub vid: u32,
    pub pid: u32,
    pub serial: Option<String>,
}

impl Default for RawUsb {
    fn default() -> Self {
        Self {
            vid: u32::from(fovea_drivers::usb::protocol::DEFAULT_VID),
            pid: u32::from(fovea_drivers::usb::protocol::DEFAULT_PID),
            serial: None,
        }
    }
}

/// `streams.mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Mode {
    Foveated,
    Spatial,
    Temporal,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawStreams {
    pub mode: Mode,
    pub ffov_scale: f64,
    pub roi_fraction: f64,
    pub roi_scale: f64,
    pub temporal_period: u32,
    pub pixel_budget: Option<f64>,
}

impl Default for RawStreams {
    fn default() -> Self {
        Self {
            mode: Mode::Foveated,
            ffov_scale: 0.25,
            roi_fraction: 1.0 / 16.0,
            roi_scale: 1.0,
            temporal_period: 8,
            pixel_budget: None,
        }
    }
}

/// `detector.variant`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Variant {
    Detect,
    Obb,
}

impl From<Variant> for fovea_perception::detector::YoloVariant {
    fn from(v: Variant) -> Self {
        match v {
            Variant::Detect => Self::Detect,
            Variant::Obb => Self::Obb,
        }
    }
}

/// `detector.nms`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Nms {
    ClassAware,
    ClassAgnostic,
}

impl From<Nms> for fovea_perception::NmsMode {
    fn from(n: Nms) -> Self {
        match n {
            Nms::ClassAware => Self::ClassAware,
            Nms::ClassAgnostic => Self::ClassAgnostic,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawDetector {
    pub model: Option<PathBuf>,
    pub variant: Variant,
    pub confidence: f32,
    pub nms_iou: f32,
    pub nms: Nms,
    pub max_detections: u32,
    pub threads: u32,
}

impl Default for RawDetector {
    fn default() -> Self {
        Self {
            model: None,
            variant: Variant::Detect,
            confidence: 0.25,
            nms_iou: 0.7,
            nms: Nms::ClassAware,
            max_detections: 100,
            threads: 1,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawTracker {
    pub min_iou: f32,
    pub same_class_first: bool,
    pub max_age: u32,
    pub min_hits: u32,
    pub process_noise: f32,
    pub measurement_noise: f32,
}

impl Default for RawTracker {
    fn default() -> Self {
        let t = fovea_perception::TrackerConfig::default();
        Self {
            min_iou: t.min_iou,
            same_class_first: t.same_class_first,
            max_age: t.max_age,
            min_hits: t.min_hits,
            process_noise: t.kalman.process_noise,
            measurement_noise: t.kalman.measurement_noise,
        }
    }
}

/// `policy.kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Kind {
    Fixed,
    Scripted,
    Largest,
    Confident,
    Saccade,
    Follow,
    Oracle,
    Learned,
}

/// `policy.learned-decode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Decode {
    Argmax,
    Sample,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawPolicy {
    pub kind: Kind,
    pub history: u32,
    pub horizon: u32,
    pub replan_interval: u32,
    pub centre: [f64; 2],
    pub path: Vec<[f64; 2]>,
    pub path_period_s: f64,
    pub follow_box: Option<[f64; 4]>,
    pub saccade_classes: Vec<u32>,
    pub saccade_dwell: u32,
    /// `ball`, `referee` or `player:<id>` (an open set: parsed by hand).
    pub oracle_target: String,
    pub learned_model: Option<PathBuf>,
    pub roi_encoder: PathBuf,
    pub learned_decode: Decode,
    pub learned_seed: u64,
}

impl Default for RawPolicy {
    fn default() -> Self {
        Self {
            kind: Kind::Scripted,
            history: 4,
            horizon: 16,
            replan_interval: 8,
            centre: [0.5, 0.5],
            path: vec![[0.2, 0.3], [0.8, 0.3], [0.8, 0.7], [0.2, 0.7]],
            path_period_s: 8.0,
            follow_box: None,
            saccade_classes: vec![3],
            saccade_dwell: 2,
            oracle_target: "ball".into(),
            learned_model: None,
            roi_encoder: PathBuf::from("../models/policy/fovea-mobilenetv3-small-roi96.onnx"),
            learned_decode: Decode::Argmax,
            learned_seed: 0,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawServices {
    pub max_subscribers: u32,
    pub iceoryx2_config: Option<PathBuf>,
}

impl Default for RawServices {
    fn default() -> Self {
        Self { max_subscribers: 8, iceoryx2_config: None }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawStats {
    pub interval_ms: u64,
    pub print: bool,
}

impl Default for RawStats {
    fn default() -> Self {
        Self { interval_ms: 1000, print: true }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawWatchdog {
    pub stage_timeout_ms: u64,
    pub degraded_ratio: f64,
    pub failure_limit: u64,
}

impl Default for RawWatchdog {
    fn default() -> Self {
        Self { stage_timeout_ms: 2000, degraded_ratio: 0.25, failure_limit: 90 }
    }
}

/// `logging.format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum LogFormatName {
    Auto,
    Text,
    Plain,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case", default)]
pub(super) struct RawLogging {
    /// A `tracing` filter directive (an open set: checked by parsing it).
    pub level: String,
    pub format: LogFormatName,
}

impl Default for RawLogging {
    fn default() -> Self {
        Self { level: "info".into(), format: LogFormatName::Auto }
    }
}
