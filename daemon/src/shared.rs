//! State the stage threads share with the supervisor: counters, heartbeats, latencies.
//! Everything is atomics or a short mutex; nothing allocates per frame.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

use fovea_drivers::SensorCounters;

/// The stages the watchdog watches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Reads the sensor and publishes frames.
    Capture = 0,
    /// Plans ROIs.
    Policy = 1,
    /// Detects objects (only when a detector is configured).
    Inference = 2,
}

impl Stage {
    /// Every stage.
    pub const ALL: [Stage; 3] = [Stage::Capture, Stage::Policy, Stage::Inference];

    /// Name.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Capture => "capture",
            Stage::Policy => "policy",
            Stage::Inference => "inference",
        }
    }
}

/// Capture→publish latencies of the current interval (a fixed ring; older samples are
/// overwritten when more than its capacity arrive in one interval).
#[derive(Debug)]
pub struct LatencyWindow {
    samples: Box<[u64]>,
    len: usize,
    next: usize,
}

impl LatencyWindow {
    /// Capacity of one interval's window.
    const CAPACITY: usize = 4096;

    fn new() -> Self {
        Self { samples: vec![0; Self::CAPACITY].into_boxed_slice(), len: 0, next: 0 }
    }

    fn push(&mut self, v: u64) {
        self.samples[self.next] = v;
        self.next = (self.next + 1) % self.samples.len();
        self.len = (self.len + 1).min(self.samples.len());
    }

    /// `(p50, p99)` of the window, and clears it. `(0, 0)` when empty.
    pub fn take_percentiles(&mut self, scratch: &mut Vec<u64>) -> (u64, u64) {
        scratch.clear();
        scratch.extend_from_slice(&self.samples[..self.len]);
        self.len = 0;
        self.next = 0;
        percentiles(scratch)
    }
}

/// `(p50, p99)` of `v` (sorted in place), nearest-rank; `(0, 0)` when empty.
pub fn percentiles(v: &mut [u64]) -> (u64, u64) {
    if v.is_empty() {
        return (0, 0);
    }
    v.sort_unstable();
    let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    (rank(0.50), rank(0.99))
}

/// Daemon state shared by all threads.
#[derive(Debug)]
pub struct Shared {
    /// Frames published per stream `[ffov, roi]`.
    pub frames: [AtomicU64; 2],
    /// Last published sequence.
    pub last_sequence: AtomicU64,
    /// Samples sent while nobody subscribed.
    pub undelivered: AtomicU64,
    /// Plans published.
    pub plans: AtomicU64,
    /// Plans that did not take effect (the sensor's count).
    pub plans_refused: AtomicU64,
    /// Mirrors of the sensor's counters.
    pub dropped: AtomicU64,
    /// Damaged frames discarded.
    pub corrupt: AtomicU64,
    /// Timed-out reads.
    pub timeouts: AtomicU64,
    /// Reconnections.
    pub reconnects: AtomicU64,
    /// `fovea_shm::wire::daemon_state` code.
    pub state: AtomicU32,
    /// Set when the first frame has been published.
    pub first_frame: AtomicBool,
    /// FFoV frames the detector processed.
    pub detected_frames: AtomicU64,
    /// Driver name and device FourCC for the stats (set once the sensor is open).
    pub identity: std::sync::OnceLock<([u8; 8], [u8; 4])>,
    /// This run's identity: its start time, CLOCK_REALTIME ns (never 0).
    pub run_id: u64,
    /// Frame reads that failed in a row (damaged, timed out), up to the last one.
    pub consecutive_failures: AtomicU64,
    /// One past the host sequence of the newest frame the policy stage has finished (observed,
    /// planned, plan handed to the capture thread); the lock-step capture waits on it.
    pub policy_done: AtomicU64,
    /// Stages that run (the inference stage only with a detector).
    running: [AtomicBool; 3],
    heartbeats: [AtomicU64; 3],
    latency: Mutex<LatencyWindow>,
    inference: Mutex<LatencyWindow>,
    fatal: Mutex<Option<String>>,
}

impl Default for Shared {
    fn default() -> Self {
        Self::new()
    }
}

impl Shared {
    /// All zero, state "starting", a new run id.
    pub fn new() -> Self {
        Self {
            frames: [AtomicU64::new(0), AtomicU64::new(0)],
            last_sequence: AtomicU64::new(0),
            undelivered: AtomicU64::new(0),
            plans: AtomicU64::new(0),
            plans_refused: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            corrupt: AtomicU64::new(0),
            timeouts: AtomicU64::new(0),
            reconnects: AtomicU64::new(0),
            state: AtomicU32::new(fovea_shm::wire::daemon_state::STARTING),
            first_frame: AtomicBool::new(false),
            detected_frames: AtomicU64::new(0),
            identity: std::sync::OnceLock::new(),
            run_id: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(1, |d| d.as_nanos() as u64)
                .max(1),
            consecutive_failures: AtomicU64::new(0),
            policy_done: AtomicU64::new(0),
            running: [AtomicBool::new(true), AtomicBool::new(true), AtomicBool::new(false)],
            heartbeats: [AtomicU64::new(0), AtomicU64::new(0), AtomicU64::new(0)],
            latency: Mutex::new(LatencyWindow::new()),
            inference: Mutex::new(LatencyWindow::new()),
            fatal: Mutex::new(None),
        }
    }

    /// Records that `stage` is alive at `now_ns`.
    pub fn beat(&self, stage: Stage, now_ns: u64) {
        self.heartbeats[stage as usize].store(now_ns, Ordering::Relaxed);
    }

    /// Declares whether `stage` runs (stages that do not run are never hung).
    pub fn set_running(&self, stage: Stage, running: bool) {
        self.running[stage as usize].store(running, Ordering::Relaxed);
    }

    /// Whether `stage` runs.
    pub fn is_running(&self, stage: Stage) -> bool {
        self.running[stage as usize].load(Ordering::Relaxed)
    }

    /// Records one detector run.
    pub fn record_inference(&self, ns: u64) {
        self.detected_frames.fetch_add(1, Ordering::Relaxed);
        self.inference.lock().unwrap_or_else(std::sync::PoisonError::into_inner).push(ns);
    }

    /// `(p50, p99)` of the detector times since the last call.
    pub fn take_inference(&self, scratch: &mut Vec<u64>) -> (u64, u64) {
        self.inference
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take_percentiles(scratch)
    }

    /// Last heartbeat of `stage` (0: never).
    pub fn last_beat(&self, stage: Stage) -> u64 {
        self.heartbeats[stage as usize].load(Ordering::Relaxed)
    }

    /// Records one capture→publish latency.
    pub fn record_latency(&self, ns: u64) {
        self.latency.lock().unwrap_or_else(std::sync::PoisonError::into_inner).push(ns);
    }

    /// `(p50, p99)` of the latencies since the last call.
    pub fn take_latency(&self, scratch: &mut Vec<u64>) -> (u64, u64) {
        self.latency
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take_percentiles(scratch)
    }

    /// Copies the sensor's counters.
    pub fn mirror(&self, c: &SensorCounters) {
        self.dropped.store(c.dropped, Ordering::Relaxed);
        self.corrupt.store(c.corrupt, Ordering::Relaxed);
        self.timeouts.store(c.timeouts, Ordering::Relaxed);
        self.reconnects.store(c.reconnects, Ordering::Relaxed);
        self.plans_refused.store(c.plans_refused, Ordering::Relaxed);
    }

    /// A stage failed for good; the supervisor stops the daemon with this error.
    pub fn set_fatal(&self, reason: String) {
        let mut f = self.fatal.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if f.is_none() {
            *f = Some(reason);
        }
    }

    /// The first fatal error, if any.
    pub fn fatal(&self) -> Option<String> {
        self.fatal.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
    }
}

/// A frame in shared memory as the perception code reads it, in place: `None` when its pixel
/// format is one the detector and the ROI encoder cannot read (neither RGB24 nor GREY8).
pub fn frame_view<'a>(
    h: &fovea_shm::FrameHeader,
    pixels: &'a [u8],
) -> Option<fovea_perception::detector::FrameView<'a>> {
    use fovea_perception::detector::FrameFormat;
    let format = match h.pixel_format {
        x if x == u32::from_le_bytes(*b"RGB3") => FrameFormat::Rgb24,
        x if x == u32::from_le_bytes(*b"GREY") => FrameFormat::Grey8,
        _ => return None,
    };
    Some(fovea_perception::detector::FrameView {
        data: pixels,
        width: h.width,
        height: h.height,
        stride: h.stride as usize,
        format,
    })
}

/// Subscribes to `topic` of `camera` once the capture thread has created it, beating `stage`
/// while it waits; `None` when shutdown was requested first.
///
/// # Errors
/// Any [`fovea_shm::ShmError`] other than "not created yet".
pub fn frame_subscriber_when_ready(
    shm: &fovea_shm::Shm,
    camera: &fovea_shm::CameraName,
    topic: fovea_shm::Topic,
    shared: &Shared,
    stage: Stage,
    shutdown: &crate::shutdown::Shutdown,
) -> Result<Option<fovea_shm::FrameSubscriber>, fovea_shm::ShmError> {
    loop {
        match shm.frame_subscriber(camera, topic) {
            Ok(s) => return Ok(Some(s)),
            Err(fovea_shm::ShmError::NotFound { .. }) if !shutdown.is_requested() => {
                shared.beat(stage, fovea_drivers::clock::monotonic_ns());
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            Err(fovea_shm::ShmError::NotFound { .. }) => return Ok(None),
            Err(e) => return Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_nearest_rank() {
        let mut v: Vec<u64> = (1..=100).rev().collect();
        assert_eq!(percentiles(&mut v), (50, 99));
        assert_eq!(percentiles(&mut []), (0, 0));
        assert_eq!(percentiles(&mut [7]), (7, 7));
    }

    #[test]
    fn latency_window_overwrites_and_clears() {
        let s = Shared::new();
        for i in 0..5000 {
            s.record_latency(i);
        }
        let mut scratch = Vec::new();
        let (p50, p99) = s.take_latency(&mut scratch);
        assert_eq!(scratch.len(), 4096);
        assert!(p50 > 2000 && p99 > 4800, "{p50} {p99}");
        assert_eq!(s.take_latency(&mut scratch), (0, 0));
    }
}
