//! The dual-stream sensor seam: what every camera driver (mock USB, real USB, V4L2, replay)
//! offers the daemon.
//!
//! A foveated sensor produces, for each frame sequence, one low-resolution full field of view
//! (FFoV) and one full-resolution region of interest (ROI). Where the ROI goes is scheduled ahead
//! of time by frame sequence ([`RoiSchedule`]). Frames are written by the driver straight into
//! memory the caller provides through a [`FrameSink`] (in the daemon: loaned shared-memory
//! samples), so no driver needs a frame buffer of its own on the host side.

use fovea_scene::PixelRect;

use crate::error::{ErrorKind, SensorError};

/// Which of the two streams a frame belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StreamKind {
    /// The downsampled full field of view.
    Ffov,
    /// The region of interest, at (or near) full resolution.
    Roi,
}

impl StreamKind {
    /// Both streams, in the order a sensor sends them for one sequence.
    pub const ALL: [StreamKind; 2] = [StreamKind::Ffov, StreamKind::Roi];

    /// Lower-case name, as used in service names.
    pub const fn name(self) -> &'static str {
        match self {
            StreamKind::Ffov => "ffov",
            StreamKind::Roi => "roi",
        }
    }
}

/// Pixel format of a stream's frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// Packed 8-bit red, green, blue (V4L2 `RGB3`).
    Rgb24,
    /// 8-bit luma (V4L2 `GREY`).
    Grey8,
}

impl PixelFormat {
    /// Every format, in protocol-code order.
    pub const ALL: [PixelFormat; 2] = [PixelFormat::Rgb24, PixelFormat::Grey8];

    /// Bytes per pixel.
    pub const fn bytes_per_pixel(self) -> u32 {
        match self {
            PixelFormat::Rgb24 => 3,
            PixelFormat::Grey8 => 1,
        }
    }

    /// The V4L2 FourCC code, little-endian (`b"RGB3"` → `0x3342_4752`).
    pub const fn fourcc(self) -> u32 {
        u32::from_le_bytes(match self {
            PixelFormat::Rgb24 => *b"RGB3",
            PixelFormat::Grey8 => *b"GREY",
        })
    }

    /// The format with a FourCC code, if known.
    pub fn from_fourcc(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.fourcc() == code)
    }

    /// Configuration-file name.
    pub const fn name(self) -> &'static str {
        match self {
            PixelFormat::Rgb24 => "rgb24",
            PixelFormat::Grey8 => "grey8",
        }
    }

    /// The format with a configuration-file name, if known.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The scene renderer's layout for this format.
    pub const fn layout(self) -> fovea_scene::Layout {
        match self {
            PixelFormat::Rgb24 => fovea_scene::Layout::Rgb24,
            PixelFormat::Grey8 => fovea_scene::Layout::Grey8,
        }
    }
}

/// What a sensor is and can do, as it reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorInfo {
    /// Driver name, e.g. `"usb"`.
    pub driver: &'static str,
    /// Model string reported by the device.
    pub model: String,
    /// Serial number reported by the device.
    pub serial: String,
    /// Full sensor width in pixels.
    pub width: u32,
    /// Full sensor height in pixels.
    pub height: u32,
    /// Highest frame rate the sensor supports.
    pub max_fps: f64,
    /// Pixel formats the sensor can deliver.
    pub formats: Vec<PixelFormat>,
    /// Most entries one [`RoiSchedule`] may carry.
    pub max_schedule_len: usize,
    /// The FourCC the device delivers, where it differs from the output formats (a V4L2
    /// camera's negotiated `YUYV`, `MJPG`, ...; `None` for fovea USB sensors, which send the
    /// output format itself).
    pub device_format: Option<[u8; 4]>,
}

/// Requested (or, as returned by [`Sensor::configure`], applied) stream configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamConfig {
    /// FFoV output width (the whole sensor, downsampled).
    pub ffov_width: u32,
    /// FFoV output height.
    pub ffov_height: u32,
    /// ROI window width in sensor pixels.
    pub roi_width: u32,
    /// ROI window height in sensor pixels.
    pub roi_height: u32,
    /// ROI output width (equal to `roi_width` at full resolution).
    pub roi_output_width: u32,
    /// ROI output height.
    pub roi_output_height: u32,
    /// Pixel format of both streams.
    pub format: PixelFormat,
    /// Frame rate.
    pub fps: f64,
    /// The ROI is read only every this many frames (0 and 1: every frame).
    pub roi_period: u32,
}

impl StreamConfig {
    /// Whether `stream` is on (a stream of size zero is off).
    pub const fn enabled(&self, stream: StreamKind) -> bool {
        let (w, _) = self.output_size(stream);
        w != 0
    }

    /// Whether the sensor reads the ROI in frame `sequence` (the device's sequence).
    pub fn roi_in(&self, sequence: u64) -> bool {
        self.enabled(StreamKind::Roi)
            && (self.roi_period <= 1 || sequence.is_multiple_of(u64::from(self.roi_period)))
    }

    /// Bytes of one frame of `stream` (rows are packed: stride = width × bytes per pixel).
    pub fn frame_len(&self, stream: StreamKind) -> usize {
        let (w, h) = self.output_size(stream);
        w as usize * h as usize * self.format.bytes_per_pixel() as usize
    }

    /// Output size of `stream`.
    pub const fn output_size(&self, stream: StreamKind) -> (u32, u32) {
        match stream {
            StreamKind::Ffov => (self.ffov_width, self.ffov_height),
            StreamKind::Roi => (self.roi_output_width, self.roi_output_height),
        }
    }
}

/// One entry of a schedule: the ROI to read out in frame `sequence`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoiTarget {
    /// Frame sequence the rectangle applies to.
    pub sequence: u64,
    /// ROI window in sensor pixels.
    pub rect: PixelRect,
}

/// An ROI plan as the driver applies it: one rectangle per future frame.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RoiSchedule {
    /// Plan identifier, echoed in every frame it commands (never 0; 0 means "no plan").
    pub plan_id: u64,
    /// Sequence of the frame the plan was computed from.
    pub source_sequence: u64,
    /// Targets, strictly increasing in sequence.
    pub targets: Vec<RoiTarget>,
}

/// Frame flags (bit set in [`FrameMeta::flags`]).
pub mod flags {
    /// No plan entry named this frame; the previous ROI was held.
    pub const ROI_HELD: u32 = 1 << 0;
    /// No plan entry has named a frame yet (since the streams were configured): the ROI is the
    /// sensor's default (centre).
    pub const ROI_DEFAULT: u32 = 1 << 1;
    /// The first frame after the driver (re)connected to the device.
    pub const RECONNECTED: u32 = 1 << 2;
    /// The ROI was cropped by the sensor/driver hardware (selection API, sensor windowing).
    pub const CROP_HARDWARE: u32 = 1 << 3;
    /// The ROI was cropped in software from a full-resolution frame.
    pub const CROP_SOFTWARE: u32 = 1 << 4;
}

/// What a driver knows about a frame it has just written into a sink.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMeta {
    /// Stream.
    pub stream: StreamKind,
    /// Frame sequence (monotonic across reconnects; both streams of a frame share it).
    pub sequence: u64,
    /// Capture time, CLOCK_MONOTONIC nanoseconds of the host.
    pub timestamp_ns: u64,
    /// Sensor window actually read out, in sensor pixels (the whole sensor for the FFoV).
    pub window: PixelRect,
    /// Output width.
    pub width: u32,
    /// Output height.
    pub height: u32,
    /// Bytes per row.
    pub stride: u32,
    /// Pixel format.
    pub format: PixelFormat,
    /// Plan that commanded this window (0: none).
    pub plan_id: u64,
    /// Sequence of the frame that plan was computed from (0 when `plan_id` is 0).
    pub plan_source_sequence: u64,
    /// [`flags`] bits.
    pub flags: u32,
    /// The device's own sequence number, before reconnect remapping.
    pub driver_sequence: u64,
}

/// Checks a plan against the applied configuration and the sensor
/// ([`crate::schedule::validate_plan`]: id not 0, at most `info.max_schedule_len` targets,
/// strictly increasing sequences, every rectangle of the configured ROI size and inside the
/// sensor).
///
/// # Errors
/// [`SensorError::Invalid`] naming the first problem.
pub fn validate_schedule(
    plan: &RoiSchedule,
    cfg: &StreamConfig,
    info: &SensorInfo,
) -> Result<(), SensorError> {
    let limits = crate::schedule::PlanLimits {
        roi: (cfg.roi_width, cfg.roi_height),
        sensor: (info.width, info.height),
        max_targets: info.max_schedule_len,
    };
    crate::schedule::validate_plan(plan.plan_id, &plan.targets, &limits)
        .map_err(|e| SensorError::Invalid(e.to_string()))
}

/// Why a sink could not provide a buffer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SinkError {
    /// The sink has no room for a frame of this size.
    #[error("sink cannot hold a {len}-byte {stream:?} frame: {reason}")]
    Unavailable {
        /// Stream.
        stream: StreamKind,
        /// Requested length.
        len: usize,
        /// Why.
        reason: String,
    },
}

impl SinkError {
    /// Classification (always [`ErrorKind::Other`]: the host, not the device, failed).
    pub const fn kind(&self) -> ErrorKind {
        ErrorKind::Other
    }
}

/// Where a driver writes frame pixels. The daemon's sink hands out loaned shared-memory
/// samples; tests use [`VecSink`].
pub trait FrameSink {
    /// A writable buffer of exactly `len` bytes for the next frame of `stream`. Asking again
    /// before the frame completes discards the earlier buffer. Its contents are unspecified
    /// (the daemon's loans are not zeroed: an earlier frame's bytes, or poison in debug
    /// builds): a driver writes **every byte** of a frame it completes.
    ///
    /// # Errors
    /// [`SinkError`] when no buffer of that size can be provided.
    fn frame_buffer(&mut self, stream: StreamKind, len: usize) -> Result<&mut [u8], SinkError>;
}

/// A sink that owns one growable buffer per stream (allocated once, reused).
#[derive(Debug, Default, Clone)]
pub struct VecSink {
    /// Last FFoV frame.
    pub ffov: Vec<u8>,
    /// Last ROI frame.
    pub roi: Vec<u8>,
}

impl VecSink {
    /// The buffer of `stream`.
    pub fn get(&self, stream: StreamKind) -> &[u8] {
        match stream {
            StreamKind::Ffov => &self.ffov,
            StreamKind::Roi => &self.roi,
        }
    }
}

impl FrameSink for VecSink {
    fn frame_buffer(&mut self, stream: StreamKind, len: usize) -> Result<&mut [u8], SinkError> {
        let buf = match stream {
            StreamKind::Ffov => &mut self.ffov,
            StreamKind::Roi => &mut self.roi,
        };
        buf.resize(len, 0);
        Ok(buf.as_mut_slice())
    }
}

/// Driver-side counters, cumulative since the driver was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SensorCounters {
    /// Frames delivered.
    pub frames: u64,
    /// Frames the device reported or the host inferred as dropped (sequence gaps).
    pub dropped: u64,
    /// Frames discarded because they arrived damaged (bad header, CRC, truncated, oversize).
    pub corrupt: u64,
    /// Reads that timed out.
    pub timeouts: u64,
    /// Successful reconnections after a disconnect.
    pub reconnects: u64,
    /// Schedules sent to the device.
    pub schedules: u64,
    /// Plans that did not take effect: refused (invalid, or the device stalled or rejected
    /// the request), or lost when re-sent after a reconnect.
    pub plans_refused: u64,
}

/// A dual-stream foveated sensor.
///
/// Lifecycle: [`configure`](Sensor::configure) → [`start`](Sensor::start) →
/// [`read_frame`](Sensor::read_frame) in a loop, with [`schedule`](Sensor::schedule) whenever a
/// new plan is ready → [`stop`](Sensor::stop). After an error of kind
/// [`ErrorKind::Disconnected`], call [`reconnect`](Sensor::reconnect) until it succeeds; the
/// configuration, the latest schedule and the streaming state are restored by it.
pub trait Sensor {
    /// What the sensor reported when it was opened.
    fn info(&self) -> &SensorInfo;

    /// Asks for a stream configuration and returns the one actually applied.
    ///
    /// # Errors
    /// [`SensorError`] if the device refuses it or the link fails.
    fn configure(&mut self, wanted: &StreamConfig) -> Result<StreamConfig, SensorError>;

    /// Starts streaming.
    ///
    /// # Errors
    /// [`SensorError`] if not configured or the link fails.
    fn start(&mut self) -> Result<(), SensorError>;

    /// Stops streaming.
    ///
    /// # Errors
    /// [`SensorError`] if the link fails.
    fn stop(&mut self) -> Result<(), SensorError>;

    /// Sends a plan; the device applies each target at its frame sequence. A newer plan
    /// replaces every not-yet-applied target of older plans from its first target on.
    ///
    /// # Errors
    /// [`SensorError`] if the plan is malformed (too long, not increasing, outside the sensor)
    /// or the link fails.
    fn schedule(&mut self, plan: &RoiSchedule) -> Result<(), SensorError>;

    /// Reads the next frame of either stream into `sink` and describes it.
    ///
    /// # Errors
    /// [`SensorError`]; kind [`ErrorKind::Protocol`] means one damaged frame was skipped and
    /// reading may go on, [`ErrorKind::Timeout`] that no frame came in time,
    /// [`ErrorKind::Disconnected`] that [`reconnect`](Sensor::reconnect) is needed.
    fn read_frame(&mut self, sink: &mut dyn FrameSink) -> Result<FrameMeta, SensorError>;

    /// Re-opens the device after a disconnect and restores configuration, schedule and
    /// streaming state.
    ///
    /// # Errors
    /// [`SensorError`] of kind [`ErrorKind::Disconnected`] while the device is still absent.
    fn reconnect(&mut self) -> Result<(), SensorError>;

    /// Cumulative counters.
    fn counters(&self) -> SensorCounters;

    /// Whether each ROI is read out only when [`read_frame`](Sensor::read_frame) asks for it
    /// (a V4L2 device cropping in hardware): a plan scheduled before that call still commands
    /// it, so the caller need not wait for plans between frames. `false` (the default): the
    /// ROI of a frame is fixed when the frame is captured.
    fn reads_roi_on_demand(&self) -> bool {
        false
    }
}

impl<S: Sensor + ?Sized> Sensor for Box<S> {
    fn info(&self) -> &SensorInfo {
        (**self).info()
    }
    fn configure(&mut self, wanted: &StreamConfig) -> Result<StreamConfig, SensorError> {
        (**self).configure(wanted)
    }
    fn start(&mut self) -> Result<(), SensorError> {
        (**self).start()
    }
    fn stop(&mut self) -> Result<(), SensorError> {
        (**self).stop()
    }
    fn schedule(&mut self, plan: &RoiSchedule) -> Result<(), SensorError> {
        (**self).schedule(plan)
    }
    fn read_frame(&mut self, sink: &mut dyn FrameSink) -> Result<FrameMeta, SensorError> {
        (**self).read_frame(sink)
    }
    fn reconnect(&mut self) -> Result<(), SensorError> {
        (**self).reconnect()
    }
    fn counters(&self) -> SensorCounters {
        (**self).counters()
    }
    fn reads_roi_on_demand(&self) -> bool {
        (**self).reads_roi_on_demand()
    }
}
