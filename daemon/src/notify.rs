//! Service-manager notifications (`sd_notify`): the seam between the daemon and systemd.

use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What the daemon tells its service manager.
pub trait Notifier: Send {
    /// `READY=1`: start-up finished, frames are flowing.
    fn ready(&mut self);
    /// `STATUS=…`: one line of human-readable state.
    fn status(&mut self, status: &str);
    /// `WATCHDOG=1`: every stage is alive.
    fn watchdog(&mut self);
    /// `STOPPING=1`: shutting down.
    fn stopping(&mut self);
    /// How often the service manager expects `WATCHDOG=1` (`None`: no watchdog).
    fn watchdog_timeout(&self) -> Option<Duration>;
}

/// The real notifier: datagrams to `$NOTIFY_SOCKET` (a no-op when it is unset, so the same
/// binary runs outside systemd). The watchdog timeout comes from `$WATCHDOG_USEC`.
#[derive(Debug)]
pub struct SdNotifier {
    watchdog: Option<Duration>,
    warned: bool,
}

impl SdNotifier {
    /// Reads `$WATCHDOG_USEC` (and `$WATCHDOG_PID`, which must be this process when set), as
    /// `sd_watchdog_enabled(3)` does.
    pub fn from_env() -> Self {
        let watchdog = watchdog_from(
            std::env::var("WATCHDOG_USEC").ok().as_deref(),
            std::env::var("WATCHDOG_PID").ok().as_deref(),
            std::process::id(),
        );
        Self { watchdog, warned: false }
    }

    fn send(&mut self, state: &[sd_notify::NotifyState<'_>]) {
        if let Err(e) = sd_notify::notify(false, state)
            && !std::mem::replace(&mut self.warned, true)
        {
            tracing::warn!(error = %e, "sd_notify failed (further failures are not logged)");
        }
    }
}

impl Notifier for SdNotifier {
    fn ready(&mut self) {
        self.send(&[sd_notify::NotifyState::Ready]);
    }
    fn status(&mut self, status: &str) {
        self.send(&[sd_notify::NotifyState::Status(status)]);
    }
    fn watchdog(&mut self) {
        self.send(&[sd_notify::NotifyState::Watchdog]);
    }
    fn stopping(&mut self) {
        self.send(&[sd_notify::NotifyState::Stopping]);
    }
    fn watchdog_timeout(&self) -> Option<Duration> {
        self.watchdog
    }
}

/// The watchdog timeout from the values of `$WATCHDOG_USEC` and `$WATCHDOG_PID`: enabled when
/// the timeout is a positive integer and the pid is unset or ours.
pub fn watchdog_from(usec: Option<&str>, pid: Option<&str>, own_pid: u32) -> Option<Duration> {
    let usec: u64 = usec?.trim().parse().ok().filter(|&u| u > 0)?;
    match pid {
        None => Some(Duration::from_micros(usec)),
        Some(p) if p.trim().parse::<u32>().ok() == Some(own_pid) => {
            Some(Duration::from_micros(usec))
        }
        Some(_) => None,
    }
}

/// A notifier that records what it was told (tests).
#[derive(Debug, Clone, Default)]
pub struct RecordingNotifier {
    /// Messages in order, as `sd_notify` would send them (`READY=1`, `STATUS=…`).
    pub log: Arc<Mutex<Vec<String>>>,
    /// The watchdog timeout to report.
    pub watchdog: Option<Duration>,
}

impl RecordingNotifier {
    fn push(&self, s: String) {
        self.log.lock().unwrap_or_else(std::sync::PoisonError::into_inner).push(s);
    }

    /// A copy of the messages so far.
    pub fn messages(&self) -> Vec<String> {
        self.log.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
    }
}

impl Notifier for RecordingNotifier {
    fn ready(&mut self) {
        self.push("READY=1".into());
    }
    fn status(&mut self, status: &str) {
        self.push(format!("STATUS={status}"));
    }
    fn watchdog(&mut self) {
        self.push("WATCHDOG=1".into());
    }
    fn stopping(&mut self) {
        self.push("STOPPING=1".into());
    }
    fn watchdog_timeout(&self) -> Option<Duration> {
        self.watchdog
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watchdog_environment() {
        let s = Some(Duration::from_secs(5));
        assert_eq!(watchdog_from(Some("5000000"), None, 7), s);
        assert_eq!(watchdog_from(Some("5000000"), Some("7"), 7), s);
        assert_eq!(watchdog_from(Some("5000000"), Some("8"), 7), None);
        assert_eq!(watchdog_from(Some("0"), None, 7), None);
        assert_eq!(watchdog_from(Some("x"), None, 7), None);
        assert_eq!(watchdog_from(None, Some("7"), 7), None);
    }
}
