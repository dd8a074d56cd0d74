//! The daemon's configuration: parsed strictly (unknown keys and unknown names are errors),
//! then validated into [`DaemonConfig`] with every size resolved. One module per section
//! group, each check a short function; every error names the file and the key.
//! `configs/README.md` documents every key.

mod detector;
mod policy;
mod raw;
mod sensor;
mod services;
mod streams;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use fovea_shm::CameraName;

pub use detector::DetectorSettings;
pub use policy::{LearnedDecode, LearnedSettings, OracleTarget, PolicyConfig, PolicyKind};
pub use sensor::DriverConfig;
pub use services::{HEALTH_WINDOW, Health, LogFormat};
pub use streams::{AcquisitionMode, StreamsConfig, resolved_budget};

use raw::RawConfig;

/// A configuration problem, naming the file, the key and the reason.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}: {}{reason}", key.as_ref().map(|k| format!("key `{k}`: ")).unwrap_or_default())]
pub struct ConfigError {
    /// The file (or `<string>`).
    pub file: String,
    /// Dotted key path, when the problem is with one key.
    pub key: Option<String>,
    /// What is wrong.
    pub reason: String,
}

impl ConfigError {
    fn key(file: &str, key: &str, reason: impl Into<String>) -> Self {
        Self { file: file.to_owned(), key: Some(key.to_owned()), reason: reason.into() }
    }
}

/// The daemon's validated configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonConfig {
    /// Where it came from.
    pub source: String,
    /// Camera name (service names are `fovea/<name>/…`).
    pub camera: CameraName,
    /// Camera id (in every header).
    pub camera_id: u32,
    /// Driver.
    pub driver: DriverConfig,
    /// Expected sensor size (`None`: whatever the device reports).
    pub sensor_size: Option<(u32, u32)>,
    /// Streams as requested from the sensor (sizes resolved for `sensor_size`, or resolved
    /// again at start-up for the size the device reports).
    pub streams: StreamsConfig,
    /// Frame and control timeouts.
    pub frame_timeout: std::time::Duration,
    /// Control transfer timeout.
    pub control_timeout: std::time::Duration,
    /// Policy.
    pub policy: PolicyConfig,
    /// Saliency detector (`None`: no detection; only the fixed and scripted policies work).
    pub detector: Option<DetectorSettings>,
    /// Tracker.
    pub tracker: fovea_perception::TrackerConfig,
    /// Most subscribers per service.
    pub max_subscribers: usize,
    /// iceoryx2 configuration file.
    pub iceoryx2_config: Option<PathBuf>,
    /// Statistics interval.
    pub stats_interval: std::time::Duration,
    /// Log a stats line every interval.
    pub print_stats: bool,
    /// A stage that has not reported for this long is considered hung.
    pub stage_timeout: std::time::Duration,
    /// When failing frame reads degrade the state and stop the watchdog.
    pub health: Health,
    /// `tracing` filter directive.
    pub log_level: String,
    /// Log format.
    pub log_format: LogFormat,
}

impl DaemonConfig {
    /// Reads and validates a configuration file. Relative paths inside it are taken relative
    /// to the file's folder.
    ///
    /// # Errors
    /// [`ConfigError`] naming the file, the key and the reason.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: file.clone(),
            key: None,
            reason: format!("cannot read: {e}"),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, &file, base)
    }

    /// Parses and validates configuration text; `file` names it in errors and `base` resolves
    /// relative paths.
    ///
    /// # Errors
    /// [`ConfigError`].
    pub fn parse(text: &str, file: &str, base: &Path) -> Result<Self, ConfigError> {
        let raw = parse_raw(text, file)?;
        validate(raw, file, base)
    }

    /// Defaults (the built-in mock sensor, 1920×1080 at 30 fps, budget 1/8).
    pub fn defaults() -> Self {
        // The defaults are valid by construction; a failure here is a programming error that
        // the unit tests catch.
        match validate(RawConfig::default(), "<defaults>", Path::new(".")) {
            Ok(c) => c,
            Err(e) => panic!("built-in defaults are invalid: {e}"),
        }
    }

    /// Switches the policy to following the object at `initial` (sensor pixels
    /// `[x, y, width, height]`), as `fovead --follow` does; with `kind = "learned"` the box
    /// becomes the learned policy's conditioning target instead.
    ///
    /// # Errors
    /// [`ConfigError`] when the box is degenerate or no detector is configured.
    pub fn follow(&mut self, initial: [f64; 4]) -> Result<(), ConfigError> {
        let file = self.source.clone();
        if !(initial.iter().all(|v| v.is_finite()) && initial[2] > 0.0 && initial[3] > 0.0) {
            return Err(ConfigError::key(
                &file,
                "--follow",
                format!("needs a positive width and height, got {initial:?}"),
            ));
        }
        if self.detector.is_none() || !self.streams.mode.plans() {
            return Err(ConfigError::key(
                &file,
                "--follow",
                "following needs detector.model and streams.mode = \"foveated\"",
            ));
        }
        // The learned policy keeps its network and takes the box as its conditioning token.
        match &mut self.policy.kind {
            PolicyKind::Learned(l) => l.condition = Some(initial),
            kind => *kind = PolicyKind::Follow { initial },
        }
        Ok(())
    }

    /// A one-line summary for logs and `--check-config`.
    pub fn summary(&self) -> String {
        let (w, h) = self.sensor_size.unwrap_or((0, 0));
        let s = self.streams.resolve(w.max(1), h.max(1));
        let driver = match &self.driver {
            DriverConfig::Mock { faults, .. } if faults.any() => format!(
                "mock injecting faults: per frame timeout {} truncated {} corrupt-crc {} wrong-magic {} unplug {} ({} ms), per plan stall {}, after {} frames, seed {}",
                faults.timeout,
                faults.truncated,
                faults.corrupt_crc,
                faults.wrong_magic,
                faults.unplug,
                faults.unplug_duration.as_millis(),
                faults.stall,
                faults.after_frames,
                faults.seed
            ),
            DriverConfig::Mock { .. } => "mock".to_owned(),
            DriverConfig::Usb { vid, pid, .. } => format!("usb {vid:04x}:{pid:04x}"),
            DriverConfig::V4l2 { device, .. } => format!("v4l2 {}", device.display()),
            DriverConfig::Replay { path, .. } => format!("replay {}", path.display()),
        };
        let size = match self.sensor_size {
            Some((w, h)) => format!("{w}x{h}"),
            None => "device-reported size".into(),
        };
        format!(
            "camera {} ({driver}, {size} @ {} fps): FFoV {}x{}, ROI {}x{} -> {}x{}, {}, pixel budget {:.4}",
            self.camera,
            self.streams.fps,
            s.ffov_width,
            s.ffov_height,
            s.roi_width,
            s.roi_height,
            s.roi_output_width,
            s.roi_output_height,
            self.streams.format.name(),
            // The sizes as rounded for this sensor, as the daemon logs it; the nominal budget
            // where the device decides the size.
            self.sensor_size
                .map_or_else(|| self.streams.pixel_budget(), |(w, h)| resolved_budget(&s, w, h))
        )
    }
}

fn parse_raw(text: &str, file: &str) -> Result<RawConfig, ConfigError> {
    let located = |e: &toml::de::Error| match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!(" (line {line}, column {col})")
        }
        None => String::new(),
    };
    let de = toml::de::Deserializer::parse(text).map_err(|e| ConfigError {
        file: file.to_owned(),
        key: duplicate_key(text, &e),
        reason: format!("{}{}", e.message(), located(&e)),
    })?;
    serde_path_to_error::deserialize::<_, RawConfig>(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.inner();
        ConfigError {
            file: file.to_owned(),
            key: (path != "." && !path.is_empty()).then_some(path),
            reason: format!("{}{}", inner.message(), located(inner)),
        }
    })
}

/// The dotted name of the key that a "duplicate key" error points at (toml's message leaves
/// it out): the key's own text, under the last table header above it.
fn duplicate_key(text: &str, e: &toml::de::Error) -> Option<String> {
    if !e.message().contains("duplicate") {
        return None;
    }
    let span = e.span()?;
    let at = text.get(span.clone())?.trim();
    let header = |l: &str| {
        let inner = l.trim().strip_prefix('[')?.trim_start_matches('[');
        Some(inner.split(']').next()?.trim().to_owned())
    };
    let line_start = text[..span.start].rfind('\n').map_or(0, |i| i + 1);
    // A table defined twice: the name is its header's.
    let line = text[line_start..].lines().next().unwrap_or("");
    if let Some(table) = header(line) {
        return Some(table);
    }
    let name = at.split('=').next()?.trim().trim_matches('"');
    if name.is_empty() {
        return None;
    }
    let table = text[..line_start].lines().rev().find_map(header);
    Some(match table {
        Some(t) if !t.is_empty() => format!("{t}.{name}"),
        _ => name.to_owned(),
    })
}

/// A whole number in `lo..=hi` (`unit` follows the range in the message, e.g. `" frames"`).
fn in_int_range(
    file: &str,
    key: &str,
    v: impl Into<u64>,
    lo: u64,
    hi: u64,
    unit: &str,
) -> Result<(), ConfigError> {
    let v = v.into();
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(ConfigError::key(file, key, format!("must be {lo}..={hi}{unit}, got {v}")))
    }
}

fn in_range(file: &str, key: &str, v: f64, lo_open: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > lo_open && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::key(file, key, format!("must be in ({lo_open}, {hi}], got {v}")))
    }
}

/// A path of the file: absolute, or relative to the file's folder.
fn resolve_path(base: &Path, p: &Path) -> PathBuf {
    if p.is_relative() { base.join(p) } else { p.to_path_buf() }
}

fn validate(raw: RawConfig, file: &str, base: &Path) -> Result<DaemonConfig, ConfigError> {
    let camera = CameraName::new(&raw.camera.name)
        .map_err(|e| ConfigError::key(file, "camera.name", e.to_string()))?;
    let sensor = sensor::sensor(&raw.sensor, file, base)?;
    let streams = streams::streams(&raw.streams, file, sensor.fps, sensor.format, sensor.size)?;
    let policy = policy::policy(&raw.policy, file, base, &sensor.driver)?;
    let detector = detector::detector(&raw.detector, file, base)?;
    if detector.is_some() && !streams.mode.has_ffov() {
        return Err(ConfigError::key(
            file,
            "detector.model",
            "the detector reads the FFoV, which streams.mode = \"temporal\" does not acquire",
        ));
    }
    if policy.kind.needs_detector() && detector.is_none() {
        return Err(ConfigError::key(
            file,
            "policy.kind",
            format!("{:?} plans from tracks: set detector.model", policy.kind.name()),
        ));
    }
    let tracker = detector::tracker(&raw.tracker, raw.policy.history, file)?;
    let services = services::services(&raw, file, base)?;
    Ok(DaemonConfig {
        source: file.to_owned(),
        camera,
        camera_id: raw.camera.id,
        driver: sensor.driver,
        sensor_size: sensor.size,
        streams,
        frame_timeout: sensor.frame_timeout,
        control_timeout: sensor.control_timeout,
        policy,
        detector,
        tracker,
        max_subscribers: services.max_subscribers,
        iceoryx2_config: services.iceoryx2_config,
        stats_interval: services.stats_interval,
        print_stats: services.print_stats,
        stage_timeout: services.stage_timeout,
        health: services.health,
        log_level: services.log_level,
        log_format: services.log_format,
    })
}
