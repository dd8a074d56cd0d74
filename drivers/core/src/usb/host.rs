//! The host side of the fovea USB protocol: [`UsbSensor`], written once for every transport.

use std::time::Duration;

use fovea_scene::PixelRect;

use super::protocol::{
    BULK_IN_EP, DeviceInfo, DeviceStatus, FrameHeader, INTERFACE, PlanMessage, ProtocolError,
    REQUEST_TYPE_IN, REQUEST_TYPE_OUT, Request, StreamSetup,
};
use super::transport::{ControlSetup, UsbTransport};
use crate::clock::monotonic_ns;
use crate::error::{ErrorKind, SensorError};
use crate::sensor::{
    FrameMeta, FrameSink, RoiSchedule, RoiTarget, Sensor, SensorCounters, SensorInfo, StreamConfig,
    StreamKind, flags,
};

/// Timeouts of a [`UsbSensor`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UsbSensorOptions {
    /// Control transfers.
    pub control_timeout: Duration,
    /// Waiting for the next frame (header) and for its payload.
    pub frame_timeout: Duration,
}

impl Default for UsbSensorOptions {
    fn default() -> Self {
        Self {
            control_timeout: Duration::from_millis(500),
            frame_timeout: Duration::from_millis(500),
        }
    }
}

/// Plans remembered for mapping a frame's plan id back to its source sequence.
const PLAN_MEMORY: usize = 64;
/// Scratch size for discarding the rest of a damaged transfer.
const DRAIN_CHUNK: usize = 64 * 1024;

/// A foveated sensor on the far side of a [`UsbTransport`].
#[derive(Debug)]
pub struct UsbSensor<T: UsbTransport> {
    transport: T,
    options: UsbSensorOptions,
    info: SensorInfo,
    device_info: DeviceInfo,
    config: Option<StreamConfig>,
    streaming: bool,
    last_schedule: Option<RoiSchedule>,
    /// `(plan id, source sequence)` of recent plans, oldest overwritten first.
    plans: [(u64, u64); PLAN_MEMORY],
    next_plan_slot: usize,
    /// Host sequence = device sequence + `sequence_offset`.
    sequence_offset: u64,
    /// Host CLOCK_MONOTONIC = device clock + `clock_offset_ns`.
    clock_offset_ns: i64,
    /// The host sequence the next frame of the primary stream (the FFoV, or the ROI when
    /// there is no FFoV) should have; a frame beyond it counts the ones in between as dropped.
    next_primary: Option<u64>,
    last_sequence: Option<u64>,
    last_frame_ns: u64,
    reconnected: bool,
    header: [u8; FrameHeader::LEN],
    plan_buf: Vec<u8>,
    drain_buf: Vec<u8>,
    counters: SensorCounters,
}

fn control(request: Request, dir_in: bool) -> ControlSetup {
    ControlSetup {
        request_type: if dir_in { REQUEST_TYPE_IN } else { REQUEST_TYPE_OUT },
        request: request as u8,
        value: 0,
        index: u16::from(INTERFACE),
    }
}

impl<T: UsbTransport> UsbSensor<T> {
    /// Opens the sensor on `transport`: reads its device information.
    ///
    /// # Errors
    /// [`SensorError`] when the device does not answer or answers something that is not the
    /// fovea protocol.
    pub fn open(transport: T, options: UsbSensorOptions) -> Result<Self, SensorError> {
        let mut s = Self {
            transport,
            options,
            info: SensorInfo {
                driver: "usb",
                model: String::new(),
                serial: String::new(),
                width: 0,
                height: 0,
                max_fps: 0.0,
                formats: Vec::new(),
                max_schedule_len: 0,
                device_format: None,
            },
            device_info: DeviceInfo {
                sensor_width: 0,
                sensor_height: 0,
                max_fps_milli: 0,
                formats: 0,
                max_plan_entries: 0,
                max_payload: 0,
                model: String::new(),
                serial: String::new(),
            },
            config: None,
            streaming: false,
            last_schedule: None,
            plans: [(0, 0); PLAN_MEMORY],
            next_plan_slot: 0,
            sequence_offset: 0,
            clock_offset_ns: 0,
            next_primary: None,
            last_sequence: None,
            last_frame_ns: 0,
            reconnected: false,
            header: [0; FrameHeader::LEN],
            plan_buf: vec![0; PlanMessage::MAX_LEN],
            drain_buf: vec![0; DRAIN_CHUNK],
            counters: SensorCounters::default(),
        };
        s.read_info()?;
        tracing::info!(
            link = %s.transport.describe(),
            model = %s.info.model,
            serial = %s.info.serial,
            width = s.info.width,
            height = s.info.height,
            "USB sensor opened"
        );
        Ok(s)
    }

    /// The transport (for tests and diagnostics).
    pub fn transport(&self) -> &T {
        &self.transport
    }

    fn read_info(&mut self) -> Result<(), SensorError> {
        let mut buf = [0u8; DeviceInfo::LEN];
        let n = self.transport.control_in(
            control(Request::GetInfo, true),
            &mut buf,
            self.options.control_timeout,
        )?;
        let d = DeviceInfo::decode(&buf[..n])?;
        if self.info.width != 0
            && (d.sensor_width != self.info.width || d.sensor_height != self.info.height)
        {
            return Err(SensorError::Invalid(format!(
                "reconnected device is {}x{}, not the {}x{} sensor opened before",
                d.sensor_width, d.sensor_height, self.info.width, self.info.height
            )));
        }
        self.info = SensorInfo {
            driver: "usb",
            model: d.model.clone(),
            serial: d.serial.clone(),
            width: d.sensor_width,
            height: d.sensor_height,
            max_fps: f64::from(d.max_fps_milli) / 1000.0,
            formats: d.format_list(),
            max_schedule_len: usize::from(d.max_plan_entries).min(PlanMessage::MAX_ENTRIES),
            device_format: None,
        };
        self.device_info = d;
        Ok(())
    }

    fn status(&mut self) -> Result<DeviceStatus, SensorError> {
        let mut buf = [0u8; DeviceStatus::LEN];
        let n = self.transport.control_in(
            control(Request::GetStatus, true),
            &mut buf,
            self.options.control_timeout,
        )?;
        Ok(DeviceStatus::decode(&buf[..n])?)
    }

    /// Estimates the device-to-host clock offset from one status round trip.
    fn sync_clock(&mut self) -> Result<DeviceStatus, SensorError> {
        let t0 = monotonic_ns();
        let status = self.status()?;
        let t1 = monotonic_ns();
        let mid = t0 / 2 + t1 / 2;
        self.clock_offset_ns = mid as i64 - status.device_time_ns as i64;
        Ok(status)
    }

    fn send_setup(&mut self, wanted: &StreamConfig) -> Result<StreamConfig, SensorError> {
        let setup = StreamSetup {
            ffov_width: wanted.ffov_width,
            ffov_height: wanted.ffov_height,
            roi_width: wanted.roi_width,
            roi_height: wanted.roi_height,
            roi_output_width: wanted.roi_output_width,
            roi_output_height: wanted.roi_output_height,
            fps_milli: (wanted.fps * 1000.0).round() as u32,
            format: wanted.format,
            roi_period: u8::try_from(wanted.roi_period).map_err(|_| {
                SensorError::Invalid(format!("ROI period {} exceeds 255", wanted.roi_period))
            })?,
        };
        let t = self.options.control_timeout;
        self.transport.control_out(control(Request::SetStreams, false), &setup.encode(), t)?;
        let mut buf = [0u8; StreamSetup::LEN];
        let n = self.transport.control_in(control(Request::GetStreams, true), &mut buf, t)?;
        let got = StreamSetup::decode(&buf[..n])?;
        Ok(StreamConfig {
            ffov_width: got.ffov_width,
            ffov_height: got.ffov_height,
            roi_width: got.roi_width,
            roi_height: got.roi_height,
            roi_output_width: got.roi_output_width,
            roi_output_height: got.roi_output_height,
            format: got.format,
            fps: f64::from(got.fps_milli) / 1000.0,
            roi_period: u32::from(got.roi_period),
        })
    }

    fn send_schedule(&mut self, plan: &RoiSchedule) -> Result<(), SensorError> {
        // Host sequences to device sequences; targets from before the device's epoch vanish.
        let targets: Vec<RoiTarget> = plan
            .targets
            .iter()
            .filter(|t| t.sequence >= self.sequence_offset)
            .map(|t| RoiTarget { sequence: t.sequence - self.sequence_offset, rect: t.rect })
            .collect();
        let msg = PlanMessage {
            plan_id: plan.plan_id,
            source_sequence: plan.source_sequence.saturating_sub(self.sequence_offset),
            targets,
        };
        let n = msg.encode_into(&mut self.plan_buf)?;
        let t = self.options.control_timeout;
        self.transport.control_out(control(Request::SetPlan, false), &self.plan_buf[..n], t)?;
        Ok(())
    }

    /// Discards the rest of the current bulk transfer after a damaged header.
    fn drain(&mut self) {
        let t = Duration::from_millis(20);
        for _ in 0..4096 {
            match self.transport.bulk_in(BULK_IN_EP, &mut self.drain_buf, t) {
                Ok(n) if n == self.drain_buf.len() => continue,
                _ => return,
            }
        }
    }

    fn source_of(&self, plan_id: u64) -> Option<u64> {
        if plan_id == 0 {
            return None;
        }
        self.plans.iter().find(|(id, _)| *id == plan_id).map(|(_, src)| *src)
    }

    fn damaged(&mut self, e: ProtocolError, drain: bool) -> SensorError {
        self.counters.corrupt += 1;
        if drain {
            self.drain();
        }
        tracing::debug!(error = %e, "discarded a damaged frame");
        SensorError::Protocol(e)
    }

    fn validate_schedule(&self, plan: &RoiSchedule) -> Result<(), SensorError> {
        let cfg = self.config.ok_or(SensorError::NotConfigured)?;
        crate::sensor::validate_schedule(plan, &cfg, &self.info)
    }

    fn check_against_config(&self, h: &FrameHeader) -> Result<(), ProtocolError> {
        let Some(cfg) = self.config else { return Ok(()) };
        let (w, hgt) = cfg.output_size(h.stream);
        if !cfg.enabled(h.stream)
            || (u32::from(h.width), u32::from(h.height)) != (w, hgt)
            || h.format != cfg.format
        {
            return Err(ProtocolError::LengthMismatch {
                stream: h.stream,
                got: h.payload_len as usize,
                expected: cfg.frame_len(h.stream),
                width: u32::from(h.width),
                height: u32::from(h.height),
                format: h.format,
            });
        }
        let sensor = PixelRect::new(0, 0, self.info.width, self.info.height);
        if !h.window.fits_in(sensor.width, sensor.height) || h.window.is_empty() {
            return Err(ProtocolError::BadField {
                what: "frame window",
                value: u64::from(h.window.x) << 32 | u64::from(h.window.y),
            });
        }
        Ok(())
    }
}

impl<T: UsbTransport> Sensor for UsbSensor<T> {
    fn info(&self) -> &SensorInfo {
        &self.info
    }

    fn configure(&mut self, wanted: &StreamConfig) -> Result<StreamConfig, SensorError> {
        if !self.info.formats.contains(&wanted.format) {
            return Err(SensorError::Invalid(format!(
                "pixel format {} not offered by the sensor ({:?})",
                wanted.format.name(),
                self.info.formats.iter().map(|f| f.name()).collect::<Vec<_>>()
            )));
        }
        let applied = self.send_setup(wanted)?;
        self.config = Some(applied);
        Ok(applied)
    }

    fn start(&mut self) -> Result<(), SensorError> {
        if self.config.is_none() {
            return Err(SensorError::NotConfigured);
        }
        let t = self.options.control_timeout;
        self.transport.control_out(control(Request::Start, false), &[], t)?;
        let status = self.sync_clock()?;
        self.streaming = true;
        // Frames lost before the first one that arrives are drops too.
        if let Some(cfg) = self.config.filter(|_| self.next_primary.is_none()) {
            let first = if cfg.enabled(StreamKind::Ffov) {
                status.next_sequence
            } else {
                status.next_sequence.next_multiple_of(u64::from(cfg.roi_period.max(1)))
            };
            self.next_primary = Some(first + self.sequence_offset);
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), SensorError> {
        let t = self.options.control_timeout;
        self.streaming = false;
        self.transport.control_out(control(Request::Stop, false), &[], t)?;
        Ok(())
    }

    fn schedule(&mut self, plan: &RoiSchedule) -> Result<(), SensorError> {
        let result = self.validate_schedule(plan).and_then(|()| {
            self.plans[self.next_plan_slot] = (plan.plan_id, plan.source_sequence);
            self.next_plan_slot = (self.next_plan_slot + 1) % PLAN_MEMORY;
            self.last_schedule = Some(plan.clone());
            self.send_schedule(plan)
        });
        match result {
            Ok(()) => self.counters.schedules += 1,
            Err(_) => self.counters.plans_refused += 1,
        }
        result
    }

    fn read_frame(&mut self, sink: &mut dyn FrameSink) -> Result<FrameMeta, SensorError> {
        let cfg = self.config.ok_or(SensorError::NotConfigured)?;
        let t = self.options.frame_timeout;
        // A zero-length packet may end the previous transfer: skip it once.
        let mut n = 0;
        for _ in 0..2 {
            n = match self.transport.bulk_in(BULK_IN_EP, &mut self.header, t) {
                Ok(n) => n,
                Err(e) => {
                    if e.kind == ErrorKind::Timeout {
                        self.counters.timeouts += 1;
                    }
                    return Err(e.into());
                }
            };
            if n != 0 {
                break;
            }
        }
        if n != FrameHeader::LEN {
            let e =
                ProtocolError::Truncated { what: "frame header", got: n, need: FrameHeader::LEN };
            return Err(self.damaged(e, false));
        }
        let max = cfg.frame_len(StreamKind::Ffov).max(cfg.frame_len(StreamKind::Roi));
        let header = match FrameHeader::decode(&self.header, max) {
            Ok(h) => h,
            Err(e) => return Err(self.damaged(e, true)),
        };
        if let Err(e) = self.check_against_config(&header) {
            return Err(self.damaged(e, true));
        }
        let len = header.payload_len as usize;
        let got = {
            let buf = match sink.frame_buffer(header.stream, len) {
                Ok(b) => b,
                Err(e) => {
                    self.drain();
                    return Err(e.into());
                }
            };
            let got = match self.transport.bulk_in(BULK_IN_EP, buf, t) {
                Ok(n) => n,
                Err(e) => {
                    if e.kind == ErrorKind::Timeout {
                        self.counters.timeouts += 1;
                        self.counters.corrupt += 1;
                    }
                    return Err(e.into());
                }
            };
            if let Err(e) = header.check_payload(&buf[..got]) {
                self.counters.corrupt += 1;
                tracing::debug!(error = %e, "discarded a damaged frame");
                return Err(e.into());
            }
            got
        };
        debug_assert_eq!(got, len);

        let sequence = header.sequence + self.sequence_offset;
        // Drops are sequence gaps of the FFoV, or of the ROI when there is no FFoV.
        let primary =
            if cfg.enabled(StreamKind::Ffov) { StreamKind::Ffov } else { StreamKind::Roi };
        let step = if primary == StreamKind::Roi { u64::from(cfg.roi_period.max(1)) } else { 1 };
        if header.stream == primary {
            if let Some(next) = self.next_primary {
                self.counters.dropped += sequence.saturating_sub(next) / step;
            }
            self.next_primary = Some(sequence + step);
        }
        self.last_sequence = Some(sequence);
        let timestamp_ns =
            (header.timestamp_ns as i64).saturating_add(self.clock_offset_ns).max(0) as u64;
        self.last_frame_ns = timestamp_ns;
        self.counters.frames += 1;
        let mut frame_flags = u32::from(header.flags)
            & (flags::ROI_HELD | flags::ROI_DEFAULT | flags::CROP_HARDWARE | flags::CROP_SOFTWARE);
        if std::mem::take(&mut self.reconnected) {
            frame_flags |= flags::RECONNECTED;
        }
        let (plan_id, plan_source_sequence) = match self.source_of(header.plan_id) {
            Some(src) => (header.plan_id, src),
            None => (0, 0),
        };
        Ok(FrameMeta {
            stream: header.stream,
            sequence,
            timestamp_ns,
            window: header.window,
            width: u32::from(header.width),
            height: u32::from(header.height),
            stride: header.stride,
            format: header.format,
            plan_id,
            plan_source_sequence,
            flags: frame_flags,
            driver_sequence: header.sequence,
        })
    }

    fn reconnect(&mut self) -> Result<(), SensorError> {
        self.transport.reopen()?;
        self.read_info()?;
        if let Some(cfg) = self.config {
            let applied = self.send_setup(&cfg)?;
            if applied != cfg {
                tracing::warn!(
                    ?cfg,
                    ?applied,
                    "reconnected device applied a different configuration"
                );
            }
            self.config = Some(applied);
        }
        let status = self.sync_clock()?;
        // Keep host sequences increasing across the outage: skip as many as frame periods passed.
        let fps = self.config.map_or(30.0, |c| c.fps);
        let now = monotonic_ns();
        let missed = if self.last_frame_ns > 0 {
            (now.saturating_sub(self.last_frame_ns) as f64 * fps / 1e9) as u64
        } else {
            0
        };
        let expected = self.last_sequence.map_or(0, |s| s + 1 + missed);
        self.sequence_offset = expected.saturating_sub(status.next_sequence);
        if let Some(plan) = self.last_schedule.clone() {
            match self.send_schedule(&plan) {
                Ok(()) => {}
                Err(e) if e.kind() == ErrorKind::Disconnected => return Err(e),
                Err(e) => {
                    self.counters.plans_refused += 1;
                    tracing::warn!(error = %e, "could not restore the plan after reconnecting")
                }
            }
        }
        if self.streaming {
            let t = self.options.control_timeout;
            self.transport.control_out(control(Request::Start, false), &[], t)?;
            self.sync_clock()?;
        }
        self.reconnected = true;
        self.counters.reconnects += 1;
        tracing::info!(
            link = %self.transport.describe(),
            sequence_offset = self.sequence_offset,
            "USB sensor reconnected"
        );
        Ok(())
    }

    fn counters(&self) -> SensorCounters {
        self.counters
    }
}
