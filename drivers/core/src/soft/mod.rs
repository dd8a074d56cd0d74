//! Software foveation: a [`Sensor`] made from any source of full-resolution frames.
//!
//! An ordinary camera (V4L2) or a recording (replay) delivers whole frames. [`SoftSensor`]
//! turns each one into the two streams a foveated sensor produces: the FFoV, downsampled with
//! a box filter (the average over each output pixel's footprint, like sensor binning) by the
//! SIMD resizer `fast_image_resize`, and the ROI, cropped at full resolution from the window
//! the schedule names for that frame's sequence. Both are written straight into the caller's
//! [`FrameSink`] (in the daemon: loaned shared-memory samples). The one host copy is the
//! conversion of the source frame into the driver's reused [`FrameStore`] (YUYV/MJPEG/BGR →
//! RGB, or the plain copy of an RGB frame out of the kernel's buffer).
//!
//! **Hardware windowing.** A source that can read out one window of its field of view per
//! frame, scaled by the device to a fixed output size (a V4L2 device with the selection API's
//! crop and a scaler), lets [`SoftSensor`] crop in hardware instead ([`CropMode`]): each
//! fovea frame is then two consecutive device readouts, the whole field of view scaled down
//! to the FFoV size, then the ROI window at the ROI size (`CROP_HARDWARE` in its header). Both
//! readouts must have one size, since one capture format serves both; the device rate is
//! shared between them (30 readouts/s give 15 frames/s).

mod convert;

pub use crate::schedule::RoiScheduler;
pub use convert::{Chroma, ConvertError, FrameStore, SourceFormat, check_size};

use fast_image_resize as fir;
use fovea_scene::PixelRect;

use crate::error::{ErrorKind, SensorError};
use crate::sensor::{
    FrameMeta, FrameSink, PixelFormat, RoiSchedule, Sensor, SensorCounters, SensorInfo,
    StreamConfig, StreamKind, flags, validate_schedule,
};

/// What a frame source is.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceInfo {
    /// Driver name (`"v4l2"`, `"replay"`).
    pub driver: &'static str,
    /// Device card name or file path.
    pub model: String,
    /// Bus info or serial, if any.
    pub serial: String,
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Frame rate.
    pub fps: f64,
    /// The format the source delivers (the negotiated one, for a camera).
    pub format: SourceFormat,
}

/// One captured frame's identity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Captured {
    /// The source's own sequence number (V4L2 `sequence`, frame index of a file).
    pub sequence: u64,
    /// Capture time, CLOCK_MONOTONIC ns.
    pub timestamp_ns: u64,
}

/// Where the ROI is cropped (config `sensor.v4l2.crop`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CropMode {
    /// In hardware where the source and the stream geometry allow it, else in software.
    #[default]
    Auto,
    /// Always in software, from whole frames.
    Software,
    /// In hardware, or [`Sensor::configure`] fails saying why not.
    Hardware,
}

impl CropMode {
    /// Every mode.
    pub const ALL: [CropMode; 3] = [CropMode::Auto, CropMode::Software, CropMode::Hardware];

    /// Configuration-file name.
    pub const fn name(self) -> &'static str {
        match self {
            CropMode::Auto => "auto",
            CropMode::Software => "software",
            CropMode::Hardware => "hardware",
        }
    }

    /// The mode with a configuration-file name, if known.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// A source of full-resolution frames: a V4L2 device, a recording.
pub trait FrameSource {
    /// What the source is.
    fn info(&self) -> &SourceInfo;
    /// Starts delivering frames.
    ///
    /// # Errors
    /// [`SensorError`] when the device refuses.
    fn start(&mut self) -> Result<(), SensorError>;
    /// Stops delivering frames.
    ///
    /// # Errors
    /// [`SensorError`] when the device refuses.
    fn stop(&mut self) -> Result<(), SensorError>;
    /// Waits for the next frame and converts it into `store`.
    ///
    /// # Errors
    /// Kind `Timeout` when none came, `Protocol` for a damaged frame (skipped),
    /// `Disconnected` when the device is gone.
    fn capture(&mut self, store: &mut FrameStore) -> Result<Captured, SensorError>;
    /// Re-opens the device after a disconnect and resumes streaming (with windowing, if it
    /// was enabled).
    ///
    /// # Errors
    /// Kind `Disconnected` while the device is absent.
    fn reconnect(&mut self) -> Result<(), SensorError>;

    /// Switches to hardware windowing, before [`start`](FrameSource::start): from then on
    /// each capture reads the window last set by [`set_window`](FrameSource::set_window),
    /// scaled by the device to `out` (width, height), and the device must apply a window to
    /// exactly the next capture. `Err` says why the source cannot; it then still delivers
    /// whole frames.
    fn enable_windowing(&mut self, out: (u32, u32)) -> Result<(), String> {
        let _ = out;
        Err(format!("a {} source has no hardware windowing", self.info().driver))
    }

    /// Switches hardware windowing off again (whole frames), before `start`.
    ///
    /// # Errors
    /// [`SensorError`] when the device refuses its full-frame format back.
    fn disable_windowing(&mut self) -> Result<(), SensorError> {
        Ok(())
    }

    /// The window of the field of view the next capture reads (windowing enabled); returns
    /// the window the device applied (it may align it).
    ///
    /// # Errors
    /// Kind `Other` without windowing, or when the device cannot scale the window to the
    /// output size; the device's error otherwise.
    fn set_window(&mut self, window: PixelRect) -> Result<PixelRect, SensorError> {
        let _ = window;
        Err(SensorError::device(
            self.info().driver,
            ErrorKind::Other,
            "set_window without hardware windowing",
        ))
    }
}

/// A [`Sensor`] over a [`FrameSource`], foveating in software.
pub struct SoftSensor<S: FrameSource> {
    source: S,
    info: SensorInfo,
    config: Option<StreamConfig>,
    store: FrameStore,
    resizer: fir::Resizer,
    scheduler: RoiScheduler,
    counters: SensorCounters,
    sequence_offset: u64,
    last_device_sequence: Option<u64>,
    last_sequence: Option<u64>,
    /// The ROI still to be written for the frame in the store: (host sequence, timestamp,
    /// device sequence).
    roi_pending: Option<(u64, u64, u64)>,
    reconnected: bool,
    crop_mode: CropMode,
    /// Hardware windowing in use: the readout size of both streams.
    hardware: Option<(u32, u32)>,
    /// The device sequence of the last hardware readout.
    last_readout: Option<u64>,
    /// Why the ROI is cropped where it is (set by `configure`).
    crop_note: String,
}

impl<S: FrameSource> std::fmt::Debug for SoftSensor<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SoftSensor")
            .field("info", &self.info)
            .field("config", &self.config)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

fn sink_err(e: fir::ResizeError) -> SensorError {
    SensorError::Invalid(format!("resizing: {e}"))
}

/// The one readout size of both enabled streams, for hardware windowing (one capture format
/// serves both readouts).
fn readout_size(cfg: &StreamConfig) -> Result<(u32, u32), String> {
    let ffov = cfg.enabled(StreamKind::Ffov).then(|| cfg.output_size(StreamKind::Ffov));
    let roi = cfg.enabled(StreamKind::Roi).then(|| cfg.output_size(StreamKind::Roi));
    match (ffov, roi) {
        (Some(f), Some(r)) if f != r => Err(format!(
            "the FFoV ({}x{}) and the ROI ({}x{}) differ in size, and one capture format serves both readouts (ffov-scale 0.25 with roi-fraction 0.0625 and roi-scale 1 make them equal)",
            f.0, f.1, r.0, r.1
        )),
        (Some(size), _) | (None, Some(size)) => Ok(size),
        (None, None) => Err("no stream is enabled".to_owned()),
    }
}

fn pixel_type(format: PixelFormat) -> fir::PixelType {
    match format {
        PixelFormat::Rgb24 => fir::PixelType::U8x3,
        PixelFormat::Grey8 => fir::PixelType::U8,
    }
}

/// Writes `window` of the stored frame, scaled to `out_w × out_h`, into `sink`.
///
/// A free function, not a method of the generic [`SoftSensor`]: fast_image_resize's generic
/// resize is then compiled once, in this crate, instead of once per source type in every
/// crate that builds a `SoftSensor` (a test binary took 115 s to compile with it inlined).
fn write_window(
    store: &FrameStore,
    resizer: &mut fir::Resizer,
    stream: StreamKind,
    window: PixelRect,
    (out_w, out_h): (u32, u32),
    sink: &mut dyn FrameSink,
) -> Result<(), SensorError> {
    let format = store.format();
    let bpp = format.bytes_per_pixel() as usize;
    let len = out_w as usize * out_h as usize * bpp;
    let buf = sink.frame_buffer(stream, len)?;
    let (sw, sh) = (store.width(), store.height());
    let src = store.data();
    if (window.width, window.height) == (out_w, out_h) {
        // A crop at full resolution: row copies, straight into the sink.
        let row = out_w as usize * bpp;
        for (y, dst) in buf.chunks_exact_mut(row).enumerate() {
            let start = ((window.y as usize + y) * sw as usize + window.x as usize) * bpp;
            dst.copy_from_slice(&src[start..start + row]);
        }
        return Ok(());
    }
    let pt = pixel_type(format);
    let src_image = fir::images::ImageRef::new(sw, sh, src, pt)
        .map_err(|e| SensorError::Invalid(format!("frame store: {e}")))?;
    let mut dst_image = fir::images::Image::from_slice_u8(out_w, out_h, buf, pt)
        .map_err(|e| SensorError::Invalid(format!("sink buffer: {e}")))?;
    let options = fir::ResizeOptions::new()
        .resize_alg(fir::ResizeAlg::Convolution(fir::FilterType::Box))
        .crop(
            f64::from(window.x),
            f64::from(window.y),
            f64::from(window.width),
            f64::from(window.height),
        );
    resizer.resize(&src_image, &mut dst_image, &options).map_err(sink_err)
}

impl<S: FrameSource> SoftSensor<S> {
    /// Wraps `source`, cropping in hardware where it can ([`CropMode::Auto`]).
    pub fn new(source: S) -> Self {
        Self::with_crop(source, CropMode::Auto)
    }

    /// Wraps `source`, cropping as `crop_mode` says.
    pub fn with_crop(source: S, crop_mode: CropMode) -> Self {
        let si = source.info().clone();
        let info = SensorInfo {
            driver: si.driver,
            model: si.model,
            serial: si.serial,
            width: si.width,
            height: si.height,
            max_fps: si.fps,
            formats: vec![PixelFormat::Rgb24, PixelFormat::Grey8],
            max_schedule_len: 256,
            device_format: Some(si.format.fourcc()),
        };
        Self {
            source,
            info,
            config: None,
            store: FrameStore::new(PixelFormat::Rgb24),
            resizer: fir::Resizer::new(),
            scheduler: RoiScheduler::default(),
            counters: SensorCounters::default(),
            sequence_offset: 0,
            last_device_sequence: None,
            last_sequence: None,
            roi_pending: None,
            reconnected: false,
            crop_mode,
            hardware: None,
            last_readout: None,
            crop_note: String::new(),
        }
    }

    /// Whether the ROI is cropped in hardware (decided by `configure`).
    pub fn hardware_crop(&self) -> bool {
        self.hardware.is_some()
    }

    /// Where the ROI is cropped and why, in words (after `configure`).
    pub fn crop_note(&self) -> &str {
        &self.crop_note
    }

    /// The wrapped source.
    pub fn source(&self) -> &S {
        &self.source
    }

    /// The wrapped source, mutable.
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// Plan entries that arrived after their frame (cumulative).
    pub fn late_entries(&self) -> u64 {
        self.scheduler.late_entries()
    }

    /// Writes `window` of the stored frame, scaled to `out_w × out_h`, into `sink`.
    fn write_window(
        &mut self,
        stream: StreamKind,
        window: PixelRect,
        out: (u32, u32),
        sink: &mut dyn FrameSink,
    ) -> Result<(), SensorError> {
        write_window(&self.store, &mut self.resizer, stream, window, out, sink)
    }

    fn meta(
        &self,
        cfg: &StreamConfig,
        stream: StreamKind,
        (sequence, timestamp_ns, driver_sequence): (u64, u64, u64),
        window: PixelRect,
        plan: (u64, u64),
        frame_flags: u32,
    ) -> FrameMeta {
        let (width, height) = cfg.output_size(stream);
        FrameMeta {
            stream,
            sequence,
            timestamp_ns,
            window,
            width,
            height,
            stride: width * cfg.format.bytes_per_pixel(),
            format: cfg.format,
            plan_id: plan.0,
            plan_source_sequence: plan.1,
            flags: frame_flags,
            driver_sequence,
        }
    }

    fn write_roi(
        &mut self,
        cfg: &StreamConfig,
        frame: (u64, u64, u64),
        sink: &mut dyn FrameSink,
    ) -> Result<FrameMeta, SensorError> {
        let applied = self.scheduler.take(frame.0);
        let out = cfg.output_size(StreamKind::Roi);
        self.write_window(StreamKind::Roi, applied.rect, out, sink)?;
        self.counters.frames += 1;
        let f = applied.flags | flags::CROP_SOFTWARE | self.take_reconnected(cfg, StreamKind::Roi);
        Ok(self.meta(
            cfg,
            StreamKind::Roi,
            frame,
            applied.rect,
            (applied.plan_id, applied.source),
            f,
        ))
    }

    fn take_reconnected(&mut self, cfg: &StreamConfig, stream: StreamKind) -> u32 {
        let first_of_frame = stream == StreamKind::Ffov || !cfg.enabled(StreamKind::Ffov);
        if first_of_frame && std::mem::take(&mut self.reconnected) { flags::RECONNECTED } else { 0 }
    }

    /// Captures one frame (or readout) of `size` into the store, counting timeouts and
    /// damage.
    fn capture(&mut self, size: (u32, u32)) -> Result<Captured, SensorError> {
        let captured = match self.source.capture(&mut self.store) {
            Ok(c) => c,
            Err(e) => {
                match e.kind() {
                    ErrorKind::Timeout => self.counters.timeouts += 1,
                    ErrorKind::Protocol => self.counters.corrupt += 1,
                    _ => {}
                }
                return Err(e);
            }
        };
        if (self.store.width(), self.store.height()) != size {
            self.counters.corrupt += 1;
            return Err(SensorError::device(
                self.info.driver,
                ErrorKind::Protocol,
                format!(
                    "frame is {}x{}, the stream is {}x{}",
                    self.store.width(),
                    self.store.height(),
                    size.0,
                    size.1
                ),
            ));
        }
        Ok(captured)
    }

    /// One hardware readout of `window` (scaled by the device to `out`); returns it, the
    /// window the device applied and the device readouts lost since the previous one.
    fn readout(
        &mut self,
        window: PixelRect,
        out: (u32, u32),
    ) -> Result<(Captured, PixelRect, u64), SensorError> {
        let applied = self.source.set_window(window)?;
        let captured = self.capture(out)?;
        let lost = match self.last_readout {
            Some(last) if captured.sequence > last => captured.sequence - last - 1,
            _ => 0,
        };
        self.last_readout = Some(captured.sequence);
        Ok((captured, applied, lost))
    }

    /// The next stream of a frame cropped in hardware: the FFoV readout (the whole field of
    /// view), then the ROI readout (the window the schedule names for that frame).
    fn read_hardware(
        &mut self,
        cfg: &StreamConfig,
        out: (u32, u32),
        sink: &mut dyn FrameSink,
    ) -> Result<FrameMeta, SensorError> {
        let whole = PixelRect::new(0, 0, out.0, out.1);
        let next = self.last_sequence.map_or(0, |s| s + 1);
        let seq = match self.roi_pending.take() {
            Some((seq, _, _)) => Some(seq),
            None if !cfg.enabled(StreamKind::Ffov) => {
                // ROI only: a frame without an ROI reads nothing.
                let mut seq = next;
                while !cfg.roi_in(seq) {
                    seq += 1;
                }
                self.last_sequence = Some(seq);
                Some(seq)
            }
            None => None,
        };
        if let Some(seq) = seq {
            let planned = self.scheduler.take(seq);
            let (captured, window, _) = self.readout(planned.rect, out)?;
            self.write_window(StreamKind::Roi, whole, out, sink)?;
            self.counters.frames += 1;
            let f =
                planned.flags | flags::CROP_HARDWARE | self.take_reconnected(cfg, StreamKind::Roi);
            let frame = (seq, captured.timestamp_ns, captured.sequence);
            let plan = (planned.plan_id, planned.source);
            return Ok(self.meta(cfg, StreamKind::Roi, frame, window, plan, f));
        }
        let full = PixelRect::new(0, 0, self.info.width, self.info.height);
        let (captured, _, lost) = self.readout(full, out)?;
        // The readouts lost before this one would have been frames of two readouts each.
        let lost_frames = lost.div_ceil(2);
        self.counters.dropped += lost_frames;
        let seq = next + lost_frames;
        self.last_sequence = Some(seq);
        self.write_window(StreamKind::Ffov, whole, out, sink)?;
        self.counters.frames += 1;
        let frame = (seq, captured.timestamp_ns, captured.sequence);
        if cfg.roi_in(seq) {
            self.roi_pending = Some(frame);
        }
        let f = self.take_reconnected(cfg, StreamKind::Ffov);
        Ok(self.meta(cfg, StreamKind::Ffov, frame, full, (0, 0), f))
    }

    /// Host sequence of a device sequence, counting gaps as drops.
    fn host_sequence(&mut self, device: u64) -> u64 {
        if let (Some(last), Some(last_dev)) = (self.last_sequence, self.last_device_sequence)
            && device <= last_dev
        {
            // The device restarted its count (reconnect, stream restart): continue after
            // the last published sequence, never repeat it.
            self.sequence_offset = (last + 1).saturating_sub(device);
        }
        let seq = device + self.sequence_offset;
        if let Some(last) = self.last_sequence {
            self.counters.dropped += seq.saturating_sub(last).saturating_sub(1);
        }
        self.last_device_sequence = Some(device);
        self.last_sequence = Some(seq);
        seq
    }
}

impl<S: FrameSource> Sensor for SoftSensor<S> {
    fn info(&self) -> &SensorInfo {
        &self.info
    }

    fn configure(&mut self, wanted: &StreamConfig) -> Result<StreamConfig, SensorError> {
        let (w, h) = (self.info.width, self.info.height);
        if wanted.ffov_width > w || wanted.ffov_height > h {
            return Err(SensorError::Invalid(format!(
                "FFoV {}x{} is larger than the {w}x{h} frame",
                wanted.ffov_width, wanted.ffov_height
            )));
        }
        if wanted.enabled(StreamKind::Roi)
            && (wanted.roi_width > w
                || wanted.roi_height > h
                || wanted.roi_width == 0
                || wanted.roi_height == 0)
        {
            return Err(SensorError::Invalid(format!(
                "ROI {}x{} does not fit the {w}x{h} frame",
                wanted.roi_width, wanted.roi_height
            )));
        }
        let mut applied = *wanted;
        // The source sets the frame rate (a camera's negotiated interval, a file's rate).
        applied.fps = self.info.max_fps;
        self.store.set_format(wanted.format);
        self.scheduler.reset(PixelRect::centred_at(
            f64::from(w) / 2.0,
            f64::from(h) / 2.0,
            wanted.roi_width,
            wanted.roi_height,
            w,
            h,
        ));
        self.hardware = None;
        self.last_readout = None;
        let hardware = match self.crop_mode {
            CropMode::Software => Err("crop = \"software\"".to_owned()),
            CropMode::Auto | CropMode::Hardware => {
                readout_size(wanted).and_then(|out| self.source.enable_windowing(out).map(|()| out))
            }
        };
        match hardware {
            Ok(out) => {
                self.hardware = Some(out);
                if wanted.enabled(StreamKind::Ffov) && wanted.enabled(StreamKind::Roi) {
                    // Every ROI period of p frames takes p + 1 readouts.
                    let p = f64::from(wanted.roi_period.max(1));
                    applied.fps = self.info.max_fps * p / (p + 1.0);
                }
                self.crop_note = format!(
                    "hardware: the device crops each ROI window and scales the field of view, both to {}x{}, in consecutive readouts",
                    out.0, out.1
                );
            }
            Err(why) => {
                if self.crop_mode == CropMode::Hardware {
                    return Err(SensorError::Invalid(format!(
                        "crop = \"hardware\" is not possible: {why}"
                    )));
                }
                self.source.disable_windowing()?;
                self.crop_note = format!("software ({why})");
            }
        }
        tracing::info!(driver = self.info.driver, crop = %self.crop_note, "ROI crop path");
        self.config = Some(applied);
        Ok(applied)
    }

    fn start(&mut self) -> Result<(), SensorError> {
        if self.config.is_none() {
            return Err(SensorError::NotConfigured);
        }
        self.source.start()
    }

    fn stop(&mut self) -> Result<(), SensorError> {
        self.roi_pending = None;
        self.source.stop()
    }

    fn schedule(&mut self, plan: &RoiSchedule) -> Result<(), SensorError> {
        let cfg = self.config.ok_or(SensorError::NotConfigured)?;
        if let Err(e) = validate_schedule(plan, &cfg, &self.info) {
            self.counters.plans_refused += 1;
            return Err(e);
        }
        // The ROI of the frame in the store is still open unless already written.
        let first_open = match (self.roi_pending, self.last_sequence) {
            (Some((seq, _, _)), _) => seq,
            (None, Some(last)) => last + 1,
            (None, None) => 0,
        };
        self.scheduler.apply_schedule(plan, first_open);
        self.counters.schedules += 1;
        Ok(())
    }

    fn read_frame(&mut self, sink: &mut dyn FrameSink) -> Result<FrameMeta, SensorError> {
        let cfg = self.config.ok_or(SensorError::NotConfigured)?;
        if let Some(out) = self.hardware {
            return self.read_hardware(&cfg, out, sink);
        }
        if let Some(frame) = self.roi_pending.take() {
            return self.write_roi(&cfg, frame, sink);
        }
        loop {
            let captured = self.capture((self.info.width, self.info.height))?;
            let seq = self.host_sequence(captured.sequence);
            let frame = (seq, captured.timestamp_ns, captured.sequence);
            let roi = cfg.roi_in(seq);
            if cfg.enabled(StreamKind::Ffov) {
                let full = PixelRect::new(0, 0, self.info.width, self.info.height);
                self.write_window(StreamKind::Ffov, full, cfg.output_size(StreamKind::Ffov), sink)?;
                self.counters.frames += 1;
                if roi {
                    self.roi_pending = Some(frame);
                }
                let f = self.take_reconnected(&cfg, StreamKind::Ffov);
                return Ok(self.meta(&cfg, StreamKind::Ffov, frame, full, (0, 0), f));
            }
            if roi {
                return self.write_roi(&cfg, frame, sink);
            }
            // Neither stream reads this frame (ROI-only with a period): take the next one.
        }
    }

    fn reconnect(&mut self) -> Result<(), SensorError> {
        self.roi_pending = None;
        self.last_readout = None;
        self.source.reconnect()?;
        self.counters.reconnects += 1;
        self.reconnected = true;
        Ok(())
    }

    fn counters(&self) -> SensorCounters {
        self.counters
    }

    fn reads_roi_on_demand(&self) -> bool {
        self.hardware.is_some()
    }
}
