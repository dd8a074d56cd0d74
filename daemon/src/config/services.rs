//! `[services]`, `[stats]`, `[watchdog]` and `[logging]`: how the daemon serves and reports.

use std::path::{Path, PathBuf};
use std::time::Duration;

use super::raw::{LogFormatName, RawConfig};
use super::{ConfigError, in_int_range, resolve_path};

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    /// `plain` under systemd (`JOURNAL_STREAM` set), `text` otherwise.
    Auto,
    /// Timestamps and colours.
    Text,
    /// No timestamps or colours (the journal adds its own).
    Plain,
}

/// The validated sections.
pub(super) struct Services {
    pub max_subscribers: usize,
    pub iceoryx2_config: Option<PathBuf>,
    pub stats_interval: Duration,
    pub print_stats: bool,
    pub stage_timeout: Duration,
    pub health: Health,
    pub log_level: String,
    pub log_format: LogFormat,
}

pub(super) fn services(raw: &RawConfig, file: &str, base: &Path) -> Result<Services, ConfigError> {
    let sv = &raw.services;
    in_int_range(file, "services.max-subscribers", sv.max_subscribers, 1, 64, "")?;
    let iceoryx2_config = sv.iceoryx2_config.as_ref().map(|p| resolve_path(base, p));
    if let Some(p) = &iceoryx2_config
        && !p.is_file()
    {
        return Err(ConfigError::key(
            file,
            "services.iceoryx2-config",
            format!("{} does not exist", p.display()),
        ));
    }
    in_int_range(file, "stats.interval-ms", raw.stats.interval_ms, 100, 60_000, "")?;
    let stage_timeout = stage_timeout(raw, file)?;
    let health = health(raw, file)?;
    if tracing_subscriber::EnvFilter::try_new(&raw.logging.level).is_err() {
        return Err(ConfigError::key(
            file,
            "logging.level",
            format!("not a valid filter: {:?}", raw.logging.level),
        ));
    }
    Ok(Services {
        max_subscribers: sv.max_subscribers as usize,
        iceoryx2_config,
        stats_interval: Duration::from_millis(raw.stats.interval_ms),
        print_stats: raw.stats.print,
        stage_timeout,
        health,
        log_level: raw.logging.level.clone(),
        log_format: match raw.logging.format {
            LogFormatName::Auto => LogFormat::Auto,
            LogFormatName::Text => LogFormat::Text,
            LogFormatName::Plain => LogFormat::Plain,
        },
    })
}

/// When failing frame reads make the daemon `degraded`, and when they stop the watchdog.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Health {
    /// `degraded` while at least this fraction of the last [`HEALTH_WINDOW`] frame reads
    /// failed; `streaming` again once fewer than half as many did.
    pub degraded_ratio: f64,
    /// After this many frame reads in a row failed, `WATCHDOG=1` is withheld (systemd then
    /// restarts the daemon); 0: never.
    pub failure_limit: u64,
}

/// Frame reads the `degraded` state looks back over.
pub const HEALTH_WINDOW: u32 = 32;

fn health(raw: &RawConfig, file: &str) -> Result<Health, ConfigError> {
    let w = &raw.watchdog;
    super::in_range(file, "watchdog.degraded-ratio", w.degraded_ratio, 0.0, 1.0)?;
    in_int_range(file, "watchdog.failure-limit", w.failure_limit, 0, 1_000_000, "")?;
    Ok(Health { degraded_ratio: w.degraded_ratio, failure_limit: w.failure_limit })
}

/// `watchdog.stage-timeout-ms`: longer than a healthy wait for a frame.
fn stage_timeout(raw: &RawConfig, file: &str) -> Result<Duration, ConfigError> {
    let ms = raw.watchdog.stage_timeout_ms;
    in_int_range(file, "watchdog.stage-timeout-ms", ms, 100, 600_000, "")?;
    if ms <= raw.sensor.frame_timeout_ms {
        return Err(ConfigError::key(
            file,
            "watchdog.stage-timeout-ms",
            format!(
                "must exceed sensor.frame-timeout-ms ({}), or a healthy wait for a frame looks like a hang",
                raw.sensor.frame_timeout_ms
            ),
        ));
    }
    Ok(Duration::from_millis(ms))
}
