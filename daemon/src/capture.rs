//! The capture stage: the sensor writes each frame straight into a loaned shared-memory sample,
//! the thread fills in the header and sends it.
//!
//! Per frame: one loan per stream (not zeroed: `fovea_shm::uninit`), the driver's write of
//! every byte into it (for USB, the kernel's copy out of its transfer buffer), a header of 192
//! bytes, send, notify. No frame buffer of the daemon's own exists.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use crossbeam_channel::Receiver;
use fovea_drivers::clock::monotonic_ns;
use fovea_drivers::{
    ErrorKind, FrameMeta, FrameSink, RoiSchedule, Sensor, SensorError, SinkError, StreamConfig,
    StreamKind,
};
use fovea_shm::wire::{STREAM_FFOV, STREAM_ROI, daemon_state};
use fovea_shm::{
    CameraName, FrameLoan, FramePublisher, Qos, Shm, ShmConfig, ShmError, Topic, WireRect,
};

use crate::config::Health;
use crate::health::HealthTracker;
use crate::shared::{Shared, Stage};
use crate::shutdown::Shutdown;

/// Why the capture stage stopped.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// Shared memory failed.
    #[error(transparent)]
    Shm(#[from] ShmError),
    /// The sensor failed in a way reconnecting does not fix.
    #[error("sensor: {0}")]
    Sensor(#[from] SensorError),
}

/// A [`FrameSink`] that hands out loaned samples of the frame publishers (a stream that is
/// off has none).
struct ShmSink<'p> {
    ffov: Option<&'p FramePublisher>,
    roi: Option<&'p FramePublisher>,
    pending: Option<(StreamKind, FrameLoan<'p>)>,
}

impl FrameSink for ShmSink<'_> {
    fn frame_buffer(&mut self, stream: StreamKind, len: usize) -> Result<&mut [u8], SinkError> {
        // A loan left over from a failed read goes back to the pool here.
        self.pending = None;
        let publisher = match stream {
            StreamKind::Ffov => self.ffov,
            StreamKind::Roi => self.roi,
        }
        .ok_or_else(|| SinkError::Unavailable {
            stream,
            len,
            reason: "the stream is off".into(),
        })?;
        let loan = publisher.loan(len).map_err(|e| SinkError::Unavailable {
            stream,
            len,
            reason: e.to_string(),
        })?;
        let (_, loan) = self.pending.insert((stream, loan));
        Ok(loan.payload_mut())
    }
}

/// Everything the capture thread needs.
pub struct CaptureStage {
    /// Camera.
    pub camera: CameraName,
    /// Camera id.
    pub camera_id: u32,
    /// iceoryx2 configuration.
    pub shm: ShmConfig,
    /// Client subscribers per service.
    pub max_subscribers: usize,
    /// Subscribers the daemon's own stages take of the FFoV and the ROI service, on top of
    /// `max_subscribers` (the inference or the policy thread on the FFoV, the learned policy
    /// on the ROI).
    pub own_subscribers: [usize; 2],
    /// The sensor, opened and configured.
    pub sensor: Box<dyn Sensor + Send>,
    /// The applied stream configuration.
    pub streams: StreamConfig,
    /// Plans from the policy thread.
    pub plans: Receiver<RoiSchedule>,
    /// The frame period when the sensor reads out in real time (`None`: free-running). Between
    /// frames the thread then waits for plans until shortly before the next frame is due, so a
    /// plan that arrives during the wait still commands that frame.
    pub frame_period: Option<Duration>,
    /// Lock-step (`sensor.mock.pacing = "lock-step"`, with a policy stage): read the next
    /// frame only once the policy stage has finished the last one ([`Shared::policy_done`]).
    pub lock_step: bool,
    /// When failing reads make the state `degraded`.
    pub health: Health,
    /// Added to the sensor's sequences in everything the daemon publishes (and taken off the
    /// plans it passes to the sensor): [`sequence_base`] of this run, so that sequences never
    /// repeat across restarts.
    pub sequence_base: u64,
    /// Shared state.
    pub shared: Arc<Shared>,
    /// Stop.
    pub shutdown: Shutdown,
}

impl CaptureStage {
    /// Streams until shutdown, reconnecting when the sensor disappears.
    ///
    /// # Errors
    /// [`CaptureError`] when shared memory fails or the sensor fails unrecoverably.
    pub fn run(mut self) -> Result<(), CaptureError> {
        let shm = Shm::new("fovead_capture", &self.shm)?;
        let qos = |own: usize| Qos::frames(self.max_subscribers + own);
        let publisher = |topic, stream, qos| -> Result<Option<FramePublisher>, ShmError> {
            if !self.streams.enabled(stream) {
                return Ok(None);
            }
            shm.frame_publisher(&self.camera, topic, qos, self.streams.frame_len(stream)).map(Some)
        };
        let ffov = publisher(Topic::Ffov, StreamKind::Ffov, qos(self.own_subscribers[0]))?;
        let roi = publisher(Topic::Roi, StreamKind::Roi, qos(self.own_subscribers[1]))?;
        tracing::info!(
            ffov = ffov.as_ref().map_or("(off)", |p| p.name()),
            roi = roi.as_ref().map_or("(off)", |p| p.name()),
            ffov_bytes = ffov.as_ref().map_or(0, |p| p.max_len()),
            roi_bytes = roi.as_ref().map_or(0, |p| p.max_len()),
            roi_period = self.streams.roi_period.max(1),
            chunks_per_publisher = qos(self.own_subscribers[0]).chunks(1),
            "frame services up"
        );
        self.sensor.start()?;
        self.shared.state.store(daemon_state::STREAMING, Ordering::Relaxed);
        let result = self.stream(ffov.as_ref(), roi.as_ref());
        self.shared.state.store(daemon_state::STOPPING, Ordering::Relaxed);
        if let Err(e) = self.sensor.stop() {
            tracing::debug!(error = %e, "stopping the sensor failed");
        }
        result
    }

    fn stream(
        &mut self,
        ffov: Option<&FramePublisher>,
        roi: Option<&FramePublisher>,
    ) -> Result<(), CaptureError> {
        let (w, h) = (self.sensor.info().width, self.sensor.info().height);
        let sensor_px = f64::from(w) * f64::from(h);
        let mut sink = ShmSink { ffov, roi, pending: None };
        let mut consecutive_other = 0u32;
        let mut health = HealthTracker::new(self.health);
        // When the next sensor frame is due (set after the last stream of a frame).
        let mut next_due: Option<u64> = None;
        // Lock-step: the policy stage must be done with this host sequence first.
        let mut await_policy: Option<u64> = None;
        while !self.shutdown.is_requested() {
            self.shared.beat(Stage::Capture, monotonic_ns());
            if let (Some(due), Some(period)) = (next_due.take(), self.frame_period) {
                self.wait_for_plans(due.saturating_sub(plan_margin(period)));
            }
            if let Some(done) = await_policy {
                if !self.policy_done(done, &[ffov, roi])? {
                    continue;
                }
                await_policy = None;
            }
            while let Ok(plan) = self.plans.try_recv() {
                if !self.apply(&plan) {
                    break;
                }
            }
            match self.sensor.read_frame(&mut sink) {
                Ok(meta) => {
                    consecutive_other = 0;
                    self.record_read(&mut health, true);
                    let last_of_frame = meta.stream == StreamKind::Roi
                        || !self.streams.roi_in(meta.driver_sequence);
                    if self.lock_step && last_of_frame {
                        await_policy = Some(meta.sequence + self.sequence_base + 1);
                    }
                    if let Some(period) = self.frame_period.filter(|_| last_of_frame) {
                        next_due = Some(meta.timestamp_ns + period.as_nanos() as u64);
                    }
                    let Some((stream, mut loan)) = sink.pending.take() else {
                        tracing::error!("driver returned a frame without writing one");
                        continue;
                    };
                    debug_assert_eq!(stream, meta.stream);
                    let i = stream_index(meta.stream);
                    let header = loan.header_mut();
                    fill_header(header, &meta, &self.camera, self.camera_id, w, h, sensor_px);
                    header.sequence += self.sequence_base;
                    if header.plan_id != 0 {
                        header.plan_source_sequence += self.sequence_base;
                    }
                    header.run_id = self.shared.run_id;
                    // This thread is the only one that counts published frames.
                    header.publish_index = self.shared.frames[i].load(Ordering::Relaxed) + 1;
                    let delivered = loan.send()?;
                    let now = monotonic_ns();
                    self.shared.frames[i].fetch_add(1, Ordering::Relaxed);
                    self.shared
                        .last_sequence
                        .store(meta.sequence + self.sequence_base, Ordering::Relaxed);
                    if delivered == 0 {
                        self.shared.undelivered.fetch_add(1, Ordering::Relaxed);
                    }
                    self.shared.record_latency(now.saturating_sub(meta.timestamp_ns));
                    self.shared.first_frame.store(true, Ordering::Relaxed);
                    tracing::trace!(
                        seq = meta.sequence + self.sequence_base,
                        stream = meta.stream.name(),
                        delivered,
                        "frame"
                    );
                }
                Err(e) => match e.kind() {
                    ErrorKind::Timeout | ErrorKind::Protocol => {
                        self.record_read(&mut health, false);
                        tracing::debug!(error = %e, "frame lost");
                    }
                    ErrorKind::Disconnected => {
                        self.reconnect(&e);
                        self.set_state(&health);
                    }
                    _ => {
                        self.record_read(&mut health, false);
                        consecutive_other += 1;
                        tracing::warn!(error = %e, "reading a frame failed");
                        if consecutive_other >= 50 {
                            return Err(e.into());
                        }
                        std::thread::sleep(Duration::from_millis(10));
                    }
                },
            }
            self.shared.mirror(&self.sensor.counters());
        }
        Ok(())
    }

    /// Lock-step: waits (up to 100 ms, then the caller beats and asks again) until the policy
    /// stage has finished every frame before host sequence `done`. Meanwhile the publishers
    /// update their connections, so that a stage that subscribes late gets the newest frame
    /// from the history.
    fn policy_done(
        &self,
        done: u64,
        publishers: &[Option<&FramePublisher>],
    ) -> Result<bool, CaptureError> {
        let until = monotonic_ns() + 100_000_000;
        while !self.shutdown.is_requested() && monotonic_ns() < until {
            if self.shared.policy_done.load(Ordering::Acquire) >= done {
                return Ok(true);
            }
            for p in publishers.iter().flatten() {
                p.update_connections()?;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        Ok(false)
    }

    /// Counts one frame read in the health window and updates the state.
    fn record_read(&self, health: &mut HealthTracker, ok: bool) {
        let was = health.degraded();
        let now = health.record(ok);
        self.shared.consecutive_failures.store(health.consecutive_failures(), Ordering::Relaxed);
        if now != was {
            if now {
                tracing::warn!("many frame reads fail: state degraded");
            } else {
                tracing::info!("frame reads recovered: state streaming");
            }
            self.set_state(health);
        }
    }

    fn set_state(&self, health: &HealthTracker) {
        let state =
            if health.degraded() { daemon_state::DEGRADED } else { daemon_state::STREAMING };
        self.shared.state.store(state, Ordering::Relaxed);
    }

    /// Sends `plan` to the sensor; false when the sensor is gone.
    fn apply(&mut self, plan: &RoiSchedule) -> bool {
        let plan = to_sensor(plan, self.sequence_base);
        match self.sensor.schedule(&plan) {
            Ok(()) => true,
            Err(e) => {
                if e.kind() == ErrorKind::Disconnected {
                    return false;
                }
                tracing::warn!(plan_id = plan.plan_id, error = %e, "the sensor refused a plan");
                true
            }
        }
    }

    /// Applies plans as they arrive until `deadline` (CLOCK_MONOTONIC ns).
    fn wait_for_plans(&mut self, deadline: u64) {
        loop {
            let now = monotonic_ns();
            if now >= deadline || self.shutdown.is_requested() {
                return;
            }
            match self.plans.recv_timeout(Duration::from_nanos(deadline - now)) {
                Ok(plan) => {
                    if !self.apply(&plan) {
                        return;
                    }
                }
                Err(_) => return,
            }
        }
    }

    /// Retries until the sensor is back or shutdown; services stay up meanwhile.
    fn reconnect(&mut self, cause: &SensorError) {
        tracing::warn!(error = %cause, "sensor disconnected; reconnecting");
        self.shared.state.store(daemon_state::RECONNECTING, Ordering::Relaxed);
        let started = monotonic_ns();
        let mut delay = Duration::from_millis(20);
        let mut attempts = 0u32;
        // While the sensor stays away, say why every 10 s (the first time after 1 s), so that
        // an outage that does not end shows what the driver sees.
        let mut next_report = started + 1_000_000_000;
        while !self.shutdown.is_requested() {
            let now = monotonic_ns();
            self.shared.beat(Stage::Capture, now);
            attempts += 1;
            match self.sensor.reconnect() {
                Ok(()) => {
                    let ms = (monotonic_ns() - started) / 1_000_000;
                    tracing::info!(attempts, outage_ms = ms, "sensor reconnected");
                    self.shared.state.store(daemon_state::STREAMING, Ordering::Relaxed);
                    return;
                }
                Err(e) if e.kind() == ErrorKind::Disconnected => {
                    if now >= next_report {
                        let s = (now - started) / 1_000_000_000;
                        tracing::info!(attempts, error = %e, "sensor still absent after {s} s");
                        next_report = now + 10_000_000_000;
                    }
                }
                Err(e) => tracing::warn!(error = %e, "reconnect attempt failed"),
            }
            std::thread::sleep(delay);
            delay = (delay * 2).min(Duration::from_millis(250));
        }
    }
}

/// The first sequence of a run that starts at `run_id` (CLOCK_REALTIME ns): the wall clock in
/// units of 100 µs, rounded up to a multiple of the ROI period (so that a published sequence
/// and the sensor's are alike modulo the period). Sequences advance by at most `fps` ≤ 1000 a
/// second (across reconnects too: an outage skips as many sequences as frame periods passed),
/// the base by 10 000, so a later run starts above every sequence an earlier one published,
/// as long as the wall clock does not step back between them.
pub fn sequence_base(run_id: u64, roi_period: u32) -> u64 {
    (run_id / 100_000).next_multiple_of(u64::from(roi_period.max(1)))
}

/// `plan` in the sensor's sequences: targets before the base (which the daemon never
/// published) vanish.
fn to_sensor(plan: &RoiSchedule, base: u64) -> RoiSchedule {
    RoiSchedule {
        plan_id: plan.plan_id,
        source_sequence: plan.source_sequence.saturating_sub(base),
        targets: plan
            .targets
            .iter()
            .filter_map(|t| {
                Some(fovea_drivers::RoiTarget {
                    sequence: t.sequence.checked_sub(base)?,
                    rect: t.rect,
                })
            })
            .collect(),
    }
}

/// How long before a frame is due the capture thread stops waiting for plans and asks for it:
/// a tenth of the period, 1–5 ms (time for the schedule request to reach the sensor).
fn plan_margin(period: Duration) -> u64 {
    (period.as_nanos() as u64 / 10).clamp(1_000_000, 5_000_000)
}

fn stream_index(s: StreamKind) -> usize {
    match s {
        StreamKind::Ffov => 0,
        StreamKind::Roi => 1,
    }
}

fn fill_header(
    h: &mut fovea_shm::FrameHeader,
    meta: &FrameMeta,
    camera: &CameraName,
    camera_id: u32,
    sensor_width: u32,
    sensor_height: u32,
    sensor_px: f64,
) {
    h.set_camera(camera.as_str());
    h.camera_id = camera_id;
    h.stream = match meta.stream {
        StreamKind::Ffov => STREAM_FFOV,
        StreamKind::Roi => STREAM_ROI,
    };
    h.sequence = meta.sequence;
    h.capture_timestamp_ns = meta.timestamp_ns;
    h.sensor_width = sensor_width;
    h.sensor_height = sensor_height;
    h.roi = WireRect {
        x: meta.window.x,
        y: meta.window.y,
        width: meta.window.width,
        height: meta.window.height,
    };
    h.width = meta.width;
    h.height = meta.height;
    h.stride = meta.stride;
    h.pixel_format = meta.format.fourcc();
    h.scale =
        if meta.window.width == 0 { 0.0 } else { meta.width as f32 / meta.window.width as f32 };
    h.budget_fraction = (f64::from(meta.width) * f64::from(meta.height) / sensor_px) as f32;
    h.plan_id = meta.plan_id;
    h.plan_source_sequence = meta.plan_source_sequence;
    h.driver_sequence = meta.driver_sequence;
    h.flags = meta.flags;
    h.publish_timestamp_ns = monotonic_ns();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_later_run_starts_above_everything_an_earlier_one_published() {
        let start = 1_797_600_000_000_000_000u64; // CLOCK_REALTIME ns, December 2026
        for period in [0, 1, 3, 8, 255] {
            let base = sequence_base(start, period);
            assert_eq!(base % u64::from(period.max(1)), 0);
            // The fastest run (1000 fps) for 10 s, restarted 50 ms after it ended.
            let last = base + 10 * 1000;
            let next = sequence_base(start + 10_050_000_000, period);
            assert!(next > last, "period {period}: {next} <= {last}");
        }
    }

    #[test]
    fn plans_go_to_the_sensor_in_its_own_sequences() {
        let rect = fovea_drivers::PixelRect::new(0, 0, 8, 8);
        let t = |sequence| fovea_drivers::RoiTarget { sequence, rect };
        let plan = RoiSchedule {
            plan_id: 3,
            source_sequence: 1005,
            targets: vec![t(999), t(1000), t(1010)],
        };
        let s = to_sensor(&plan, 1000);
        assert_eq!((s.plan_id, s.source_sequence), (3, 5));
        assert_eq!(s.targets, vec![t(0), t(10)]);
    }
}
