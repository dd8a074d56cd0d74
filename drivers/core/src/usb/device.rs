//! The device side of the fovea USB protocol, independent of how bytes reach the host.
//!
//! [`DeviceCore`] is a foveated sensor in software: it answers control requests, keeps the ROI
//! schedule, paces frames, renders them from the procedural [`Scene`] and lays out the bulk IN
//! transfers (header, then payload). The in-process [`MockUsbDevice`](super::MockUsbDevice) and
//! the FunctionFS gadget both drive this one implementation.

use fovea_scene::{ImageMut, PixelRect, Renderer, Scene, SceneConfig, SceneError};

use super::protocol::{
    DeviceInfo, DeviceStatus, FrameHeader, PlanMessage, ProtocolError, Request, StreamSetup,
    format_code,
};
use crate::schedule::{PlanLimits, RoiScheduler, validate_plan};
use crate::sensor::{PixelFormat, StreamKind, flags};

/// How the device paces frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// Frame `n` is captured at `start + n / fps`; frames the host does not fetch in time are
    /// dropped, as a real sensor with a small FIFO does.
    Realtime,
    /// A frame is produced as soon as the host asks (benchmarks, lock-step tests).
    FreeRunning,
}

/// Settings of a software device.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceSettings {
    /// The scene (and with it the sensor size) the device renders.
    pub scene: SceneConfig,
    /// Highest frame rate accepted.
    pub max_fps: f64,
    /// Model string.
    pub model: String,
    /// Serial number.
    pub serial: String,
    /// Pacing.
    pub pacing: Pacing,
    /// Frames the device buffers before it drops (realtime pacing).
    pub fifo_frames: u64,
}

impl DeviceSettings {
    /// A device rendering `scene`, 60 fps maximum, realtime pacing.
    pub fn new(scene: SceneConfig) -> Self {
        Self {
            scene,
            max_fps: 60.0,
            model: "fovea mock sensor".into(),
            serial: "MOCK-0001".into(),
            pacing: Pacing::Realtime,
            fifo_frames: 2,
        }
    }
}

/// Why the device refused a control request (on the wire: a STALL).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeviceError {
    /// Unknown `bRequest`.
    #[error("unknown request 0x{0:02x}")]
    UnknownRequest(u8),
    /// The request's data did not decode.
    #[error("malformed request: {0}")]
    Malformed(#[from] ProtocolError),
    /// The request is well-formed but not acceptable now or for this sensor.
    #[error("refused: {0}")]
    Refused(String),
}

/// What the device has ready on the bulk IN endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// A transfer is ready: read it with [`DeviceCore::pending`].
    Ready,
    /// The next frame is captured at this CLOCK_MONOTONIC time (ns).
    WaitUntil(u64),
    /// Not streaming: nothing will come.
    Idle,
}

/// Which part of a frame the current transfer is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransferKind {
    /// The 64-byte [`FrameHeader`].
    Header,
    /// The pixel payload.
    Payload,
}

/// The device side of the emulated sensor (the software model of its firmware).
#[derive(Debug)]
pub struct DeviceCore {
    /// The scene, rendered with a still camera's background drawn once.
    renderer: Renderer,
    settings: DeviceSettings,
    setup: Option<StreamSetup>,
    streaming: bool,
    epoch_ns: u64,
    /// Device sequence of the frame being (or next to be) sent.
    sequence: u64,
    /// Stream of the next frame to produce within `sequence`.
    next_stream: StreamKind,
    frame_timestamp_ns: u64,
    /// The ROI windows by sequence (the default window: the configured centre).
    schedule: RoiScheduler,
    payload: Vec<u8>,
    header: [u8; FrameHeader::LEN],
    /// Length of the current frame's payload (kept apart from the header bytes, which fault
    /// injection may alter).
    payload_len: usize,
    /// Current transfer and how many of its bytes were sent.
    current: Option<(TransferKind, usize)>,
    status: DeviceStatus,
}

impl DeviceCore {
    /// A device in its power-on state (not configured, not streaming).
    ///
    /// # Errors
    /// [`SceneError`] when the scene settings are invalid.
    pub fn new(settings: DeviceSettings) -> Result<Self, SceneError> {
        let scene = Scene::new(settings.scene.clone())?;
        let (w, h) = (settings.scene.sensor_width, settings.scene.sensor_height);
        let mut schedule = RoiScheduler::with_capacity(2 * PlanMessage::MAX_ENTRIES);
        schedule.reset(PixelRect::centred_at(
            f64::from(w) / 2.0,
            f64::from(h) / 2.0,
            w / 4,
            h / 4,
            w,
            h,
        ));
        Ok(Self {
            // Large read-outs (a 200 MP sensor's) are rendered on every core; the default
            // sizes stay on the calling thread.
            renderer: Renderer::new(scene)
                .with_threads(std::thread::available_parallelism().map_or(1, usize::from)),
            settings,
            setup: None,
            streaming: false,
            epoch_ns: 0,
            sequence: 0,
            next_stream: StreamKind::Ffov,
            frame_timestamp_ns: 0,
            schedule,
            payload: Vec::new(),
            header: [0; FrameHeader::LEN],
            payload_len: 0,
            current: None,
            status: DeviceStatus::default(),
        })
    }

    /// Back to the power-on state (a replug); the frame buffer's memory is kept.
    pub fn reset(&mut self) {
        let (w, h) = (self.sensor_width(), self.sensor_height());
        self.setup = None;
        self.streaming = false;
        self.sequence = 0;
        self.next_stream = StreamKind::Ffov;
        // A fresh schedule: its late count starts again with the status counters.
        self.schedule = RoiScheduler::with_capacity(2 * PlanMessage::MAX_ENTRIES);
        self.schedule.reset(PixelRect::centred_at(
            f64::from(w) / 2.0,
            f64::from(h) / 2.0,
            w / 4,
            h / 4,
            w,
            h,
        ));
        self.current = None;
        self.status = DeviceStatus::default();
    }

    /// The scene being rendered (for tests that check pixels).
    pub fn scene(&self) -> &Scene {
        self.renderer.scene()
    }

    fn sensor_width(&self) -> u32 {
        self.settings.scene.sensor_width
    }

    fn sensor_height(&self) -> u32 {
        self.settings.scene.sensor_height
    }

    /// The `GET_INFO` reply.
    pub fn info(&self) -> DeviceInfo {
        let (w, h) = (self.sensor_width(), self.sensor_height());
        DeviceInfo {
            sensor_width: w,
            sensor_height: h,
            max_fps_milli: (self.settings.max_fps * 1000.0).round() as u32,
            formats: PixelFormat::ALL.iter().fold(0, |m, f| m | 1 << (format_code(*f) - 1)),
            max_plan_entries: PlanMessage::MAX_ENTRIES as u16,
            // The largest frame: the whole sensor, RGB.
            max_payload: u32::try_from(u64::from(w) * u64::from(h) * 3).unwrap_or(u32::MAX),
            model: self.settings.model.clone(),
            serial: self.settings.serial.clone(),
        }
    }

    /// Answers an IN control request into `buf`; returns the bytes written.
    ///
    /// # Errors
    /// [`DeviceError`] (a STALL) for unknown or OUT-only requests, or when nothing is configured.
    pub fn control_in(
        &mut self,
        request: u8,
        buf: &mut [u8],
        now_ns: u64,
    ) -> Result<usize, DeviceError> {
        let mut reply = [0u8; DeviceInfo::LEN];
        let bytes: &[u8] = match Request::from_code(request) {
            Some(Request::GetInfo) => {
                reply = self.info().encode();
                &reply
            }
            Some(Request::GetStreams) => {
                let setup = self
                    .setup
                    .ok_or_else(|| DeviceError::Refused("streams not configured".into()))?;
                reply[..StreamSetup::LEN].copy_from_slice(&setup.encode());
                &reply[..StreamSetup::LEN]
            }
            Some(Request::GetStatus) => {
                let mut s = self.status;
                s.streaming = self.streaming;
                s.next_sequence = self.sequence;
                s.device_time_ns = now_ns;
                reply[..DeviceStatus::LEN].copy_from_slice(&s.encode());
                &reply[..DeviceStatus::LEN]
            }
            Some(_) => return Err(DeviceError::Refused(format!("request 0x{request:02x} is OUT"))),
            None => return Err(DeviceError::UnknownRequest(request)),
        };
        let n = bytes.len().min(buf.len());
        buf[..n].copy_from_slice(&bytes[..n]);
        Ok(n)
    }

    /// Handles an OUT control request.
    ///
    /// # Errors
    /// [`DeviceError`] (a STALL) for unknown requests, malformed data, or a setup or plan this
    /// sensor cannot apply.
    pub fn control_out(
        &mut self,
        request: u8,
        data: &[u8],
        now_ns: u64,
    ) -> Result<(), DeviceError> {
        match Request::from_code(request) {
            Some(Request::SetStreams) => {
                let s = StreamSetup::decode(data)?;
                self.apply_setup(s)
            }
            Some(Request::SetPlan) => {
                let plan = PlanMessage::decode(data)?;
                self.apply_plan(&plan)
            }
            Some(Request::Start) => {
                if self.setup.is_none() {
                    return Err(DeviceError::Refused("start before SET_STREAMS".into()));
                }
                if !self.streaming {
                    self.streaming = true;
                    self.next_stream = StreamKind::Ffov;
                    self.current = None;
                    self.epoch_ns = now_ns.saturating_sub(self.sequence * self.period_ns());
                }
                Ok(())
            }
            Some(Request::Stop) => {
                self.streaming = false;
                self.current = None;
                self.next_stream = StreamKind::Ffov;
                Ok(())
            }
            Some(_) => Err(DeviceError::Refused(format!("request 0x{request:02x} is IN"))),
            None => Err(DeviceError::UnknownRequest(request)),
        }
    }

    fn apply_setup(&mut self, s: StreamSetup) -> Result<(), DeviceError> {
        let (w, h) = (self.sensor_width(), self.sensor_height());
        if self.streaming {
            return Err(DeviceError::Refused("cannot reconfigure while streaming".into()));
        }
        if s.ffov_width > w || s.ffov_height > h {
            return Err(DeviceError::Refused(format!(
                "FFoV {}x{} is larger than the {w}x{h} sensor",
                s.ffov_width, s.ffov_height
            )));
        }
        if s.roi_width > w || s.roi_height > h {
            return Err(DeviceError::Refused(format!(
                "ROI {}x{} is larger than the {w}x{h} sensor",
                s.roi_width, s.roi_height
            )));
        }
        if s.roi_output_width > s.roi_width || s.roi_output_height > s.roi_height {
            return Err(DeviceError::Refused(
                "the ROI output cannot be larger than its window".into(),
            ));
        }
        if f64::from(s.fps_milli) > self.settings.max_fps * 1000.0 + 0.5 {
            return Err(DeviceError::Refused(format!(
                "{} fps exceeds the maximum {}",
                f64::from(s.fps_milli) / 1000.0,
                self.settings.max_fps
            )));
        }
        for (ow, oh) in [(s.ffov_width, s.ffov_height), (s.roi_output_width, s.roi_output_height)] {
            if ow > u32::from(u16::MAX) || oh > u32::from(u16::MAX) {
                return Err(DeviceError::Refused("output size exceeds 65535".into()));
            }
        }
        let largest = [(s.ffov_width, s.ffov_height), (s.roi_output_width, s.roi_output_height)]
            .iter()
            .map(|&(a, b)| a as usize * b as usize * s.format.bytes_per_pixel() as usize)
            .max()
            .unwrap_or(0);
        self.payload.resize(largest, 0);
        // Keep the current ROI's centre, at the new size.
        let current = self.schedule.window();
        let (cx, cy) = (
            f64::from(current.x) + f64::from(current.width) / 2.0,
            f64::from(current.y) + f64::from(current.height) / 2.0,
        );
        let default = if s.roi_enabled() {
            PixelRect::centred_at(cx, cy, s.roi_width, s.roi_height, w, h)
        } else {
            current
        };
        self.schedule.reset(default);
        self.setup = Some(s);
        Ok(())
    }

    fn apply_plan(&mut self, plan: &PlanMessage) -> Result<(), DeviceError> {
        let setup =
            self.setup.ok_or_else(|| DeviceError::Refused("plan before SET_STREAMS".into()))?;
        let limits = PlanLimits {
            roi: (setup.roi_width, setup.roi_height),
            sensor: (self.sensor_width(), self.sensor_height()),
            max_targets: PlanMessage::MAX_ENTRIES,
        };
        validate_plan(plan.plan_id, &plan.targets, &limits)
            .map_err(|e| DeviceError::Refused(e.to_string()))?;
        // The ROI of `sequence` is still to come unless it has already been produced.
        let roi_in_flight = self.next_stream == StreamKind::Roi && self.current.is_some();
        let first_open = if roi_in_flight { self.sequence + 1 } else { self.sequence };
        self.schedule.apply(plan.plan_id, plan.source_sequence, &plan.targets, first_open);
        Ok(())
    }

    fn period_ns(&self) -> u64 {
        let fps = self.setup.map_or(30.0, |s| f64::from(s.fps_milli) / 1000.0);
        (1e9 / fps).round() as u64
    }

    /// Whether streaming.
    pub fn streaming(&self) -> bool {
        self.streaming
    }

    /// Counters as `GET_STATUS` would report them.
    pub fn status(&self) -> DeviceStatus {
        DeviceStatus {
            streaming: self.streaming,
            next_sequence: self.sequence,
            late_entries: self.schedule.late_entries(),
            ..self.status
        }
    }

    /// Moves past streams that are off or have no frame in this sequence (an ROI only every
    /// `roi_period` frames).
    fn skip_empty(&mut self) {
        let Some(setup) = self.setup else { return };
        // Each sequence takes two steps; a period of at most 255 frames bounds the search.
        for _ in 0..2 * 256 + 2 {
            let wanted = match self.next_stream {
                StreamKind::Ffov => setup.ffov_enabled(),
                StreamKind::Roi => setup.roi_in(self.sequence),
            };
            if wanted {
                return;
            }
            match self.next_stream {
                StreamKind::Ffov => self.next_stream = StreamKind::Roi,
                StreamKind::Roi => {
                    self.next_stream = StreamKind::Ffov;
                    self.sequence += 1;
                }
            }
        }
    }

    /// Whether the next stream to produce is the first of its sequence.
    fn starts_sequence(&self) -> bool {
        self.next_stream == StreamKind::Ffov || self.setup.is_some_and(|s| !s.ffov_enabled())
    }

    /// Prepares the next bulk IN transfer if one is due at `now_ns`.
    pub fn poll(&mut self, now_ns: u64) -> Poll {
        if !self.streaming {
            return Poll::Idle;
        }
        if self.current.is_some() {
            return Poll::Ready;
        }
        self.skip_empty();
        if self.starts_sequence() {
            if self.settings.pacing == Pacing::Realtime {
                let period = self.period_ns();
                let due_at = self.epoch_ns + self.sequence * period;
                if now_ns < due_at {
                    return Poll::WaitUntil(due_at);
                }
                // The newest frame already captured; older ones beyond the FIFO are lost.
                let newest = (now_ns - self.epoch_ns) / period;
                if newest > self.sequence + self.settings.fifo_frames {
                    let skip_to = newest - self.settings.fifo_frames;
                    self.status.dropped += skip_to - self.sequence;
                    self.sequence = skip_to;
                    self.next_stream = StreamKind::Ffov;
                    self.skip_empty();
                    // Skipping may have landed on a sequence that is not due yet.
                    let due_at = self.epoch_ns + self.sequence * period;
                    if now_ns < due_at {
                        return Poll::WaitUntil(due_at);
                    }
                }
                self.frame_timestamp_ns = self.epoch_ns + self.sequence * period;
            } else {
                self.frame_timestamp_ns = now_ns;
            }
        }
        self.produce(self.next_stream);
        Poll::Ready
    }

    /// Renders the frame of `stream` for the current sequence and lays out its header.
    fn produce(&mut self, stream: StreamKind) {
        let Some(setup) = self.setup else { return };
        let (w, h) = (self.sensor_width(), self.sensor_height());
        let mut frame_flags = 0u16;
        let (window, out_w, out_h, plan_id) = match stream {
            StreamKind::Ffov => {
                (PixelRect::new(0, 0, w, h), setup.ffov_width, setup.ffov_height, 0)
            }
            StreamKind::Roi => {
                // Entries for frames already gone are late; the entry for this frame applies.
                let applied = self.schedule.take(self.sequence);
                frame_flags |= applied.flags as u16;
                frame_flags |= flags::CROP_HARDWARE as u16;
                (applied.rect, setup.roi_output_width, setup.roi_output_height, applied.plan_id)
            }
        };
        let bpp = setup.format.bytes_per_pixel();
        let len = (out_w * out_h * bpp) as usize;
        let mut image = ImageMut {
            data: &mut self.payload[..len],
            width: out_w,
            height: out_h,
            stride: (out_w * bpp) as usize,
            layout: setup.format.layout(),
        };
        if let Err(e) = self.renderer.render(self.sequence, window, &mut image) {
            // Cannot happen for a validated setup and schedule; send a black frame rather
            // than nothing, and say so.
            tracing::error!(error = %e, "device: render failed");
            self.payload[..len].fill(0);
        }
        let header = FrameHeader {
            stream,
            format: setup.format,
            flags: frame_flags,
            payload_len: len as u32,
            sequence: self.sequence,
            timestamp_ns: self.frame_timestamp_ns,
            window,
            width: out_w as u16,
            height: out_h as u16,
            stride: out_w * bpp,
            plan_id,
            payload_crc32: super::protocol::payload_crc32(&self.payload[..len]),
        };
        self.payload_len = len;
        match header.encode() {
            Ok(b) => self.header = b,
            Err(e) => {
                tracing::error!(error = %e, "device: header does not encode");
                return;
            }
        }
        self.current = Some((TransferKind::Header, 0));
    }

    /// Kind of the current transfer and bytes already sent, if any.
    pub fn current(&self) -> Option<(TransferKind, usize)> {
        self.current
    }

    /// The unsent bytes of the current transfer (empty when there is none).
    pub fn pending(&self) -> &[u8] {
        match self.current {
            Some((TransferKind::Header, sent)) => &self.header[sent..],
            Some((TransferKind::Payload, sent)) => &self.payload[sent..self.payload_len()],
            None => &[],
        }
    }

    /// The current transfer's unsent bytes, writable (fault injection).
    pub fn pending_mut(&mut self) -> &mut [u8] {
        let len = self.payload_len();
        match self.current {
            Some((TransferKind::Header, sent)) => &mut self.header[sent..],
            Some((TransferKind::Payload, sent)) => &mut self.payload[sent..len],
            None => &mut [],
        }
    }

    fn payload_len(&self) -> usize {
        self.payload_len
    }

    /// Marks `n` bytes of the current transfer sent; `end` ends the transfer there even if
    /// bytes remain (a short transfer). Returns whether the transfer is complete.
    pub fn consume(&mut self, n: usize, end: bool) -> bool {
        let Some((kind, sent)) = self.current else { return true };
        let total = match kind {
            TransferKind::Header => FrameHeader::LEN,
            TransferKind::Payload => self.payload_len(),
        };
        let sent = (sent + n).min(total);
        if sent < total && !end {
            self.current = Some((kind, sent));
            return false;
        }
        match kind {
            TransferKind::Header => self.current = Some((TransferKind::Payload, 0)),
            TransferKind::Payload => {
                self.current = None;
                self.status.frames_sent += 1;
                match self.next_stream {
                    StreamKind::Ffov => self.next_stream = StreamKind::Roi,
                    StreamKind::Roi => {
                        self.next_stream = StreamKind::Ffov;
                        self.sequence += 1;
                    }
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> StreamSetup {
        StreamSetup {
            ffov_width: 480,
            ffov_height: 270,
            roi_width: 480,
            roi_height: 270,
            roi_output_width: 480,
            roi_output_height: 270,
            fps_milli: 30_000,
            format: PixelFormat::Rgb24,
            roi_period: 0,
        }
    }

    fn device(pacing: Pacing) -> DeviceCore {
        let mut s = DeviceSettings::new(SceneConfig::default());
        s.pacing = pacing;
        DeviceCore::new(s).unwrap()
    }

    /// Reads whole transfers: returns (header, payload) of the next frame.
    fn next_frame(d: &mut DeviceCore, now: u64) -> (FrameHeader, Vec<u8>) {
        assert_eq!(d.poll(now), Poll::Ready);
        let h = FrameHeader::decode(d.pending(), 1 << 24).unwrap();
        assert!(d.consume(FrameHeader::LEN, false));
        let payload = d.pending().to_vec();
        assert!(d.consume(payload.len(), false));
        (h, payload)
    }

    #[test]
    fn refuses_streaming_before_setup_and_bad_setups() {
        let mut d = device(Pacing::FreeRunning);
        assert!(d.control_out(Request::Start as u8, &[], 0).is_err());
        let mut big = setup();
        big.roi_width = 4000;
        assert!(d.control_out(Request::SetStreams as u8, &big.encode(), 0).is_err());
        let mut fast = setup();
        fast.fps_milli = 1_000_000;
        assert!(d.control_out(Request::SetStreams as u8, &fast.encode(), 0).is_err());
        assert!(matches!(d.control_out(0x55, &[], 0), Err(DeviceError::UnknownRequest(0x55))));
        assert!(matches!(
            d.control_out(Request::SetStreams as u8, &[1, 2, 3], 0),
            Err(DeviceError::Malformed(_))
        ));
    }

    #[test]
    fn frames_alternate_ffov_roi_and_match_the_renderer() {
        let mut d = device(Pacing::FreeRunning);
        d.control_out(Request::SetStreams as u8, &setup().encode(), 0).unwrap();
        d.control_out(Request::Start as u8, &[], 0).unwrap();
        let scene = Scene::new(SceneConfig::default()).unwrap();
        for seq in 0..3 {
            for stream in StreamKind::ALL {
                let (h, payload) = next_frame(&mut d, 1000);
                assert_eq!((h.stream, h.sequence), (stream, seq));
                h.check_payload(&payload).unwrap();
                let mut expect = vec![0u8; payload.len()];
                let mut img = ImageMut {
                    data: &mut expect,
                    width: 480,
                    height: 270,
                    stride: 1440,
                    layout: fovea_scene::Layout::Rgb24,
                };
                scene.render(seq, h.window, &mut img).unwrap();
                assert_eq!(payload, expect);
            }
        }
    }

    #[test]
    fn plans_apply_by_sequence_hold_and_count_late_entries() {
        let mut d = device(Pacing::FreeRunning);
        d.control_out(Request::SetStreams as u8, &setup().encode(), 0).unwrap();
        d.control_out(Request::Start as u8, &[], 0).unwrap();
        let (_, _) = next_frame(&mut d, 0); // FFoV 0
        let (h, _) = next_frame(&mut d, 0); // ROI 0: default
        assert_eq!(h.flags as u32 & flags::ROI_DEFAULT, flags::ROI_DEFAULT);
        let rect = |x| PixelRect::new(x, 10, 480, 270);
        let plan = PlanMessage {
            plan_id: 7,
            source_sequence: 0,
            targets: vec![
                crate::RoiTarget { sequence: 0, rect: rect(1) }, // late
                crate::RoiTarget { sequence: 1, rect: rect(2) },
                crate::RoiTarget { sequence: 3, rect: rect(3) },
            ],
        };
        let mut buf = vec![0u8; PlanMessage::MAX_LEN];
        let n = plan.encode_into(&mut buf).unwrap();
        d.control_out(Request::SetPlan as u8, &buf[..n], 0).unwrap();
        assert_eq!(d.status().late_entries, 1);
        let mut rois = Vec::new();
        for _ in 1..5 {
            next_frame(&mut d, 0);
            let (h, _) = next_frame(&mut d, 0);
            rois.push((h.sequence, h.window.x, h.plan_id, h.flags as u32 & flags::ROI_HELD != 0));
        }
        assert_eq!(
            rois,
            vec![(1, 2, 7, false), (2, 2, 7, true), (3, 3, 7, false), (4, 3, 7, true)]
        );
        // A wrongly sized rectangle is refused.
        let bad = PlanMessage {
            plan_id: 8,
            source_sequence: 4,
            targets: vec![crate::RoiTarget { sequence: 9, rect: PixelRect::new(0, 0, 10, 10) }],
        };
        let n = bad.encode_into(&mut buf).unwrap();
        assert!(matches!(
            d.control_out(Request::SetPlan as u8, &buf[..n], 0),
            Err(DeviceError::Refused(_))
        ));
    }

    #[test]
    fn realtime_pacing_waits_then_drops_beyond_the_fifo() {
        let mut d = device(Pacing::Realtime);
        d.control_out(Request::SetStreams as u8, &setup().encode(), 0).unwrap();
        let t0 = 1_000_000_000;
        d.control_out(Request::Start as u8, &[], t0).unwrap();
        let period = 33_333_333;
        let (h, _) = next_frame(&mut d, t0);
        assert_eq!((h.sequence, h.timestamp_ns), (0, t0));
        next_frame(&mut d, t0);
        assert_eq!(d.poll(t0 + 1), Poll::WaitUntil(t0 + period));
        // Ten frame periods later the device kept only its FIFO.
        let (h, _) = next_frame(&mut d, t0 + 10 * period + 5);
        assert_eq!(h.sequence, 8);
        assert_eq!(h.timestamp_ns, t0 + 8 * period);
        assert_eq!(d.status().dropped, 7);
    }

    #[test]
    fn streams_can_be_off_and_the_roi_periodic() {
        // Temporal downsampling: no FFoV, the whole sensor at full resolution every 4th frame.
        let mut d = device(Pacing::FreeRunning);
        let temporal = StreamSetup {
            ffov_width: 0,
            ffov_height: 0,
            roi_width: 1920,
            roi_height: 1080,
            roi_output_width: 1920,
            roi_output_height: 1080,
            fps_milli: 30_000,
            format: PixelFormat::Grey8,
            roi_period: 4,
        };
        d.control_out(Request::SetStreams as u8, &temporal.encode(), 0).unwrap();
        d.control_out(Request::Start as u8, &[], 0).unwrap();
        let seqs: Vec<(StreamKind, u64)> =
            (0..3).map(|_| next_frame(&mut d, 0)).map(|(h, _)| (h.stream, h.sequence)).collect();
        assert_eq!(seqs, vec![(StreamKind::Roi, 0), (StreamKind::Roi, 4), (StreamKind::Roi, 8)]);
        // Spatial downsampling: FFoV only.
        let mut d = device(Pacing::FreeRunning);
        let spatial = StreamSetup {
            ffov_width: 679,
            ffov_height: 382,
            roi_width: 0,
            roi_height: 0,
            roi_output_width: 0,
            roi_output_height: 0,
            roi_period: 0,
            ..setup()
        };
        d.control_out(Request::SetStreams as u8, &spatial.encode(), 0).unwrap();
        d.control_out(Request::Start as u8, &[], 0).unwrap();
        let seqs: Vec<(StreamKind, u64)> =
            (0..3).map(|_| next_frame(&mut d, 0)).map(|(h, _)| (h.stream, h.sequence)).collect();
        assert_eq!(seqs, vec![(StreamKind::Ffov, 0), (StreamKind::Ffov, 1), (StreamKind::Ffov, 2)]);
    }

    #[test]
    fn status_and_reset() {
        let mut d = device(Pacing::FreeRunning);
        d.control_out(Request::SetStreams as u8, &setup().encode(), 0).unwrap();
        d.control_out(Request::Start as u8, &[], 0).unwrap();
        next_frame(&mut d, 0);
        next_frame(&mut d, 0);
        let mut buf = [0u8; 64];
        let n = d.control_in(Request::GetStatus as u8, &mut buf, 55).unwrap();
        let s = DeviceStatus::decode(&buf[..n]).unwrap();
        assert!(s.streaming);
        assert_eq!((s.next_sequence, s.device_time_ns, s.frames_sent), (1, 55, 2));
        d.reset();
        assert!(!d.streaming());
        assert!(d.control_in(Request::GetStreams as u8, &mut buf, 0).is_err());
    }
}
