//! `[camera]` and `[sensor]`: which driver produces frames, and the sensor's size.

use std::path::{Path, PathBuf};
use std::time::Duration;

use fovea_drivers::PixelFormat;
use fovea_scene::{MAX_SENSOR_HEIGHT, MAX_SENSOR_WIDTH, SceneConfig};

use fovea_drivers::usb::FaultRates;

use super::raw::{Driver, RawFaults, RawMock, RawReplay, RawSensor, RawV4l2};
use super::{ConfigError, in_int_range, in_range, resolve_path};

/// Which driver produces frames.
#[derive(Debug, Clone, PartialEq)]
pub enum DriverConfig {
    /// The built-in mock sensor: the in-process mock USB device behind the real USB host code.
    Mock {
        /// The scene it renders (its size is the sensor size).
        scene: SceneConfig,
        /// Realtime or free-running.
        pacing: fovea_drivers::usb::Pacing,
        /// `pacing = "lock-step"`: the device free-runs and the capture thread reads frame
        /// `n + 1` only once the policy stage has finished frame `n` (its detections, its ROI,
        /// its plan sent), so every frame goes through every stage and a plan made from frame
        /// `n` commands frame `n + 1` on: runs replay exactly, as the evaluation's simulation
        /// with a control delay of 1.
        lock_step: bool,
        /// Faults the mock device injects on its own (`[sensor.mock.faults]`; all zero: none).
        faults: FaultRates,
    },
    /// A real USB sensor speaking the fovea protocol, through libusb.
    Usb {
        /// Vendor id.
        vid: u16,
        /// Product id.
        pid: u16,
        /// Serial number to pick one of several.
        serial: Option<String>,
    },
    /// A V4L2 capture device (webcam, grabber), foveated in software.
    V4l2 {
        /// Device node or `/dev/v4l/by-id/...` link.
        device: PathBuf,
        /// Frame size to ask for.
        size: (u32, u32),
        /// Device format (`None`: auto).
        format: Option<fovea_drivers::soft::SourceFormat>,
        /// mmap buffers.
        buffers: u32,
        /// Where the ROI is cropped.
        crop: fovea_drivers::soft::CropMode,
    },
    /// Recorded footage (image folder or Y4M file), foveated in software.
    Replay {
        /// Footage path (absolute, or resolved against the config file's folder).
        path: PathBuf,
        /// Pacing.
        pacing: fovea_drivers::replay::ReplayPacing,
        /// Frame rate override.
        fps: Option<f64>,
        /// Start again after the last frame.
        looping: bool,
    },
}

/// The validated `[sensor]` section.
pub(super) struct Sensor {
    pub driver: DriverConfig,
    /// Known in advance (mock, or USB with `width`/`height`); `None`: the device decides.
    pub size: Option<(u32, u32)>,
    pub format: PixelFormat,
    pub fps: f64,
    pub frame_timeout: Duration,
    pub control_timeout: Duration,
}

pub(super) fn sensor(s: &RawSensor, file: &str, base: &Path) -> Result<Sensor, ConfigError> {
    in_range(file, "sensor.fps", s.fps, 0.0, 1000.0)?;
    let frame_timeout = timeout(file, "sensor.frame-timeout-ms", s.frame_timeout_ms)?;
    let control_timeout = timeout(file, "sensor.control-timeout-ms", s.control_timeout_ms)?;
    let size = size(s, file)?;
    // The [sensor.usb] ids are checked even when another driver is selected.
    let (vid, pid) =
        (usb_id(file, "sensor.usb.vid", s.usb.vid)?, usb_id(file, "sensor.usb.pid", s.usb.pid)?);
    let driver = match s.driver {
        Driver::Mock => mock(&s.mock, size.unwrap_or((1920, 1080)), s.fps, file)?,
        Driver::Usb => DriverConfig::Usb { vid, pid, serial: s.usb.serial.clone() },
        Driver::V4l2 => v4l2(&s.v4l2, size.unwrap_or((640, 480)), file)?,
        Driver::Replay => replay(&s.replay, file, base)?,
    };
    let size = match driver {
        DriverConfig::Mock { ref scene, .. } => Some((scene.sensor_width, scene.sensor_height)),
        // The device or the footage decides; the streams are resolved against what it reports.
        DriverConfig::V4l2 { .. } | DriverConfig::Replay { .. } => None,
        DriverConfig::Usb { .. } => size,
    };
    Ok(Sensor {
        driver,
        size,
        format: s.pixel_format.into(),
        fps: s.fps,
        frame_timeout,
        control_timeout,
    })
}

fn timeout(file: &str, key: &str, ms: u64) -> Result<Duration, ConfigError> {
    in_int_range(file, key, ms, 10, 60_000, " ms")?;
    Ok(Duration::from_millis(ms))
}

fn usb_id(file: &str, key: &str, v: u32) -> Result<u16, ConfigError> {
    u16::try_from(v)
        .map_err(|_| ConfigError::key(file, key, format!("must be 0..=0xffff, got {v:#x}")))
}

/// `sensor.width` and `sensor.height`: both or neither.
fn size(s: &RawSensor, file: &str) -> Result<Option<(u32, u32)>, ConfigError> {
    match (s.width, s.height) {
        (Some(w), Some(h)) => {
            in_int_range(file, "sensor.width", w, 1, MAX_SENSOR_WIDTH.into(), "")?;
            in_int_range(file, "sensor.height", h, 1, MAX_SENSOR_HEIGHT.into(), "")?;
            Ok(Some((w, h)))
        }
        (None, None) => Ok(None),
        (Some(_), None) => {
            Err(ConfigError::key(file, "sensor.height", "missing (sensor.width is set)"))
        }
        (None, Some(_)) => {
            Err(ConfigError::key(file, "sensor.width", "missing (sensor.height is set)"))
        }
    }
}

fn mock(
    m: &RawMock,
    (w, h): (u32, u32),
    fps: f64,
    file: &str,
) -> Result<DriverConfig, ConfigError> {
    let scene = SceneConfig {
        seed: m.seed,
        sensor_width: w,
        sensor_height: h,
        fps,
        kind: m.scene.into(),
        camera: m.camera.into(),
        players: m.players,
        referees: m.referees,
        ball: m.ball,
        text_patches: m.text_patches,
    };
    fovea_scene::Scene::new(scene.clone())
        .map_err(|e| ConfigError::key(file, "sensor.mock", e.to_string()))?;
    Ok(DriverConfig::Mock {
        scene,
        pacing: m.pacing.into(),
        lock_step: m.pacing == super::raw::MockPacing::LockStep,
        faults: faults(&m.faults, file)?,
    })
}

/// A probability: 0 to 1, both included.
pub(super) fn chance(file: &str, key: &str, v: f64) -> Result<(), ConfigError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(ConfigError::key(file, key, format!("must be a chance in [0, 1], got {v}")))
    }
}

/// `[sensor.mock.faults]`: every rate a chance in 0..=1, the per-frame ones at most 1 together
/// (a frame gets at most one of them).
fn faults(f: &RawFaults, file: &str) -> Result<FaultRates, ConfigError> {
    let rates = [
        ("timeout", f.timeout),
        ("truncated", f.truncated),
        ("corrupt-crc", f.corrupt_crc),
        ("wrong-magic", f.wrong_magic),
        ("unplug", f.unplug),
        ("stall", f.stall),
    ];
    for (name, v) in rates {
        chance(file, &format!("sensor.mock.faults.{name}"), v)?;
    }
    in_int_range(file, "sensor.mock.faults.unplug-ms", f.unplug_ms, 10, 60_000, " ms")?;
    let out = FaultRates {
        seed: f.seed,
        timeout: f.timeout,
        truncated: f.truncated,
        corrupt_crc: f.corrupt_crc,
        wrong_magic: f.wrong_magic,
        unplug: f.unplug,
        unplug_duration: Duration::from_millis(f.unplug_ms),
        stall: f.stall,
        after_frames: f.after_frames,
    };
    if out.per_frame() > 1.0 + 1e-9 {
        return Err(ConfigError::key(
            file,
            "sensor.mock.faults",
            format!(
                "timeout + truncated + corrupt-crc + wrong-magic + unplug is {:.3}; a frame gets at most one of them, so they may add up to 1 at most",
                out.per_frame()
            ),
        ));
    }
    Ok(out)
}

fn v4l2(v: &RawV4l2, size: (u32, u32), file: &str) -> Result<DriverConfig, ConfigError> {
    in_int_range(file, "sensor.v4l2.buffers", v.buffers, 2, 32, "")?;
    Ok(DriverConfig::V4l2 {
        device: v.device.clone(),
        size,
        format: v.format.source_format(),
        buffers: v.buffers,
        crop: v.crop.into(),
    })
}

fn replay(r: &RawReplay, file: &str, base: &Path) -> Result<DriverConfig, ConfigError> {
    let path = r.path.as_ref().map(|p| resolve_path(base, p)).ok_or_else(|| {
        ConfigError::key(
            file,
            "sensor.replay.path",
            "missing (driver = \"replay\" needs footage: an image folder or a .y4m file)",
        )
    })?;
    if let Some(fps) = r.fps {
        in_range(file, "sensor.replay.fps", fps, 0.0, 1000.0)?;
    }
    Ok(DriverConfig::Replay { path, pacing: r.pacing.into(), fps: r.fps, looping: r.looping })
}
