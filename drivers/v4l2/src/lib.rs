//! [`V4l2Source`]: a V4L2 capture device (webcam, HDMI grabber, `vivid`) as a fovea
//! [`FrameSource`], through the `v4l` crate.
//!
//! Open by path (`/dev/video0`) or stable name (`/dev/v4l/by-id/...`, a symlink); negotiate the
//! pixel format (YUYV, MJPEG, RGB24, BGR24, GREY: the configured one, or the first the device
//! offers in [`SourceFormat::preference`] order) and the frame size and rate, and report what
//! the device actually chose; stream with mmap buffers; carry the driver's sequence number and
//! CLOCK_MONOTONIC timestamp of each buffer. Wrapped in a
//! [`SoftSensor`](fovea_drivers::soft::SoftSensor), each frame becomes the FFoV (downsampled by
//! the SIMD resizer) and the ROI (cropped at full resolution), written into shared memory.
//!
//! **Hardware crop.** The selection API ([`selection`]) is probed at open
//! ([`V4l2Source::crop_bounds`]). Where the device crops and scales (`VIDIOC_S_SELECTION`
//! crop, with the compose rectangle filling the buffer), [`FrameSource::enable_windowing`]
//! sets the capture format to the readout size and the sensor reads each frame as two
//! readouts: the whole field of view scaled down by the device (FFoV), then the ROI window
//! (`CROP_HARDWARE`). One capture stream serves both, so a window must reach exactly the next
//! buffer the device fills: in this mode the driver keeps **one buffer queued at a time** and
//! sets the window while none is queued (the first capture after `VIDIOC_STREAMON` takes every
//! other buffer back). A device that latches a new crop only some frames later would break
//! that; use `crop = "software"` for it. Otherwise the ROI is cropped in software from whole
//! frames (`CROP_SOFTWARE`). At open the crop and compose rectangles are reset to the
//! device's defaults, so a crop left behind by an earlier program never shrinks the field of
//! view.

pub mod selection;

use std::path::{Path, PathBuf};
use std::time::Duration;

use fovea_drivers::soft::{Captured, FrameSource, FrameStore, SourceFormat, SourceInfo};
use fovea_drivers::{ErrorKind, PixelFormat, PixelRect, SensorError};
use v4l::buffer::Type;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture as _;

const DRIVER: &str = "v4l2";
/// `V4L2_BUF_FLAG_ERROR`: the driver says the buffer's data may be damaged.
const BUF_FLAG_ERROR: u32 = 0x0040;

/// What to open and ask for.
#[derive(Debug, Clone, PartialEq)]
pub struct V4l2Settings {
    /// Device node or a symlink to one.
    pub device: PathBuf,
    /// Frame size to ask for (the device may choose another; the chosen one is reported).
    pub width: u32,
    /// Frame height to ask for.
    pub height: u32,
    /// Frame rate to ask for.
    pub fps: f64,
    /// Device format; `None` = the first supported one in preference order.
    pub format: Option<SourceFormat>,
    /// Output format of the streams (decides the `auto` preference).
    pub output: PixelFormat,
    /// mmap buffers.
    pub buffers: u32,
    /// How long a capture waits for a frame.
    pub timeout: Duration,
}

/// Classifies an OS error of a V4L2 call.
pub fn kind_of(e: &std::io::Error) -> ErrorKind {
    if e.kind() == std::io::ErrorKind::TimedOut {
        return ErrorKind::Timeout;
    }
    match e.raw_os_error() {
        // ENODEV (unplugged), ENOENT (no such node), ENXIO.
        Some(19 | 2 | 6) => ErrorKind::Disconnected,
        Some(13 | 1) => ErrorKind::Permission,
        Some(16) => ErrorKind::Busy,
        Some(4 | 11) => ErrorKind::Timeout,
        _ => ErrorKind::Other,
    }
}

fn err(what: impl std::fmt::Display, e: &std::io::Error) -> SensorError {
    SensorError::device(DRIVER, kind_of(e), format!("{what}: {e}"))
}

/// Picks the device format: `wanted` if the device offers it, else the first of
/// [`SourceFormat::preference`] it offers.
///
/// # Errors
/// A message listing what the device offers when nothing fits.
pub fn choose_format(
    offered: &[[u8; 4]],
    wanted: Option<SourceFormat>,
    output: PixelFormat,
) -> Result<SourceFormat, String> {
    let list = || {
        offered
            .iter()
            .map(|c| String::from_utf8_lossy(c).into_owned())
            .collect::<Vec<_>>()
            .join(", ")
    };
    match wanted {
        Some(f) if offered.contains(&f.fourcc()) => Ok(f),
        Some(f) => Err(format!("the device does not offer {} (it offers {})", f.name(), list())),
        None => SourceFormat::preference(output)
            .into_iter()
            .find(|f| offered.contains(&f.fourcc()))
            .ok_or_else(|| {
                format!(
                    "the device offers none of YUYV, MJPG, RGB3, BGR3, GREY (it offers {})",
                    list()
                )
            }),
    }
}

/// Hardware windowing in use.
#[derive(Debug, Clone)]
struct Windowing {
    /// The readout (capture format) size.
    out: (u32, u32),
    /// The window last asked for and the one the device applied.
    last: Option<(PixelRect, PixelRect)>,
    /// Crop sizes the device was seen to scale to the whole readout (the compose rectangle
    /// depends on the crop's size, not its place: checked once per size, not per readout).
    scaled: Vec<(u32, u32)>,
}

/// What negotiation found.
struct Negotiated {
    device: v4l::Device,
    info: SourceInfo,
    stride: usize,
    crop_bounds: Result<selection::Rect, String>,
}

/// An open V4L2 capture device.
pub struct V4l2Source {
    settings: V4l2Settings,
    device: v4l::Device,
    stream: Option<Stream<'static>>,
    info: SourceInfo,
    stride: usize,
    /// The selection API's crop bounds, or why the device has none.
    crop_bounds: Result<selection::Rect, String>,
    windowing: Option<Windowing>,
}

fn rect_of(r: PixelRect) -> selection::Rect {
    selection::Rect {
        left: i32::try_from(r.x).unwrap_or(i32::MAX),
        top: i32::try_from(r.y).unwrap_or(i32::MAX),
        width: r.width,
        height: r.height,
    }
}

fn pixel_rect(r: selection::Rect) -> PixelRect {
    PixelRect::new(
        u32::try_from(r.left).unwrap_or(0),
        u32::try_from(r.top).unwrap_or(0),
        r.width,
        r.height,
    )
}

fn show(r: selection::Rect) -> String {
    format!("{}x{}+{}+{}", r.width, r.height, r.left, r.top)
}

impl std::fmt::Debug for V4l2Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Source")
            .field("info", &self.info)
            .field("stride", &self.stride)
            .finish_non_exhaustive()
    }
}

impl V4l2Source {
    /// Opens the device and negotiates format, size and rate.
    ///
    /// # Errors
    /// Kind `Disconnected` when the node is missing, `Permission` when it cannot be opened,
    /// `Other` when it is no capture device or offers no usable format.
    pub fn open(settings: V4l2Settings) -> Result<Self, SensorError> {
        let n = Self::negotiate(&settings)?;
        Ok(Self {
            settings,
            device: n.device,
            stream: None,
            info: n.info,
            stride: n.stride,
            crop_bounds: n.crop_bounds,
            windowing: None,
        })
    }

    fn negotiate(s: &V4l2Settings) -> Result<Negotiated, SensorError> {
        let path = &s.device;
        let device = v4l::Device::with_path(path)
            .map_err(|e| err(format!("opening {}", path.display()), &e))?;
        let caps = device.query_caps().map_err(|e| err("VIDIOC_QUERYCAP", &e))?;
        let flags = caps.capabilities;
        if !flags.contains(v4l::capability::Flags::VIDEO_CAPTURE)
            || !flags.contains(v4l::capability::Flags::STREAMING)
        {
            return Err(SensorError::device(
                DRIVER,
                ErrorKind::Other,
                format!(
                    "{} ({}) is not a streaming video capture device",
                    path.display(),
                    caps.card
                ),
            ));
        }
        let offered: Vec<[u8; 4]> = device
            .enum_formats()
            .map_err(|e| err("VIDIOC_ENUM_FMT", &e))?
            .into_iter()
            .map(|d| d.fourcc.repr)
            .collect();
        let format = choose_format(&offered, s.format, s.output).map_err(|m| {
            SensorError::device(DRIVER, ErrorKind::Other, format!("{}: {m}", path.display()))
        })?;
        let fd = device.handle().fd();
        // Whole frames: undo any crop an earlier program left (hardware windowing sets its own).
        let crop_bounds = selection::get(fd, selection::Target::CropBounds)
            .map_err(|e| format!("VIDIOC_G_SELECTION(CROP_BOUNDS) says {e}"));
        if crop_bounds.is_ok()
            && let Ok(default) = selection::get(fd, selection::Target::CropDefault)
        {
            selection::set_crop(fd, default)
                .map_err(|e| err("VIDIOC_S_SELECTION(CROP) to the default", &e))?;
        }
        let mut want = device.format().map_err(|e| err("VIDIOC_G_FMT", &e))?;
        want.width = s.width;
        want.height = s.height;
        want.fourcc = v4l::FourCC::new(&format.fourcc());
        // Let the driver choose the line length for the new size.
        want.stride = 0;
        want.size = 0;
        let got = device.set_format(&want).map_err(|e| err("VIDIOC_S_FMT", &e))?;
        let got_format = SourceFormat::from_fourcc(got.fourcc.repr).ok_or_else(|| {
            SensorError::device(
                DRIVER,
                ErrorKind::Other,
                format!("asked for {} but the device chose {}", format.name(), got.fourcc),
            )
        })?;
        // Frame rate: not every device takes VIDIOC_S_PARM (HDMI inputs follow their timings).
        let fps = s.fps.round().max(1.0) as u32;
        let _ = device.set_params(&v4l::video::capture::Parameters::with_fps(fps));
        let actual_fps = match device.params() {
            Ok(p) if p.interval.numerator > 0 && p.interval.denominator > 0 => {
                f64::from(p.interval.denominator) / f64::from(p.interval.numerator)
            }
            _ => s.fps,
        };
        let whole = selection::Rect { left: 0, top: 0, width: got.width, height: got.height };
        if let Ok(compose) = selection::get(fd, selection::Target::Compose)
            && compose != whole
        {
            let c = selection::set(fd, selection::Target::Compose, whole)
                .map_err(|e| err("VIDIOC_S_SELECTION(COMPOSE) to the whole frame", &e))?;
            if c != whole {
                return Err(SensorError::device(
                    DRIVER,
                    ErrorKind::Other,
                    format!("the device composes whole frames into {} of {}", show(c), show(whole)),
                ));
            }
        }
        let canonical = std::fs::canonicalize(path).unwrap_or_else(|_| path.clone());
        tracing::info!(
            device = %path.display(),
            node = %canonical.display(),
            card = %caps.card,
            driver = %caps.driver,
            bus = %caps.bus,
            asked = %format!("{} {}x{} @ {} fps", s.format.map_or("auto", SourceFormat::name), s.width, s.height, s.fps),
            negotiated = %format!("{} {}x{} @ {actual_fps:.2} fps, {} bytes/line", got.fourcc, got.width, got.height, got.stride),
            hardware_crop = %crop_bounds.as_ref().map_or_else(|e| format!("not supported ({e})"), |r| format!("bounds {}", show(*r))),
            "V4L2 device negotiated"
        );
        let info = SourceInfo {
            driver: DRIVER,
            model: format!("{} ({})", caps.card, caps.driver),
            serial: caps.bus,
            width: got.width,
            height: got.height,
            fps: actual_fps,
            format: got_format,
        };
        Ok(Negotiated { device, info, stride: got.stride as usize, crop_bounds })
    }

    /// Takes over a fresh negotiation's device and findings.
    fn adopt(&mut self, n: Negotiated) {
        self.device = n.device;
        self.info = n.info;
        self.stride = n.stride;
        self.crop_bounds = n.crop_bounds;
    }

    /// The selection API's crop bounds, where the device supports hardware cropping.
    pub fn crop_bounds(&self) -> Option<selection::Rect> {
        self.crop_bounds.as_ref().ok().copied()
    }

    /// Hardware windowing at readout size `out` on the negotiated device.
    fn apply_windowing(&mut self, out: (u32, u32)) -> Result<(), String> {
        let bounds = self.crop_bounds.clone()?;
        let (w, h) = (self.info.width, self.info.height);
        let whole = selection::Rect { left: 0, top: 0, width: w, height: h };
        if bounds != whole {
            return Err(format!("the crop bounds {} are not the {w}x{h} frame", show(bounds)));
        }
        let fd = self.device.handle().fd();
        let mut want = self.device.format().map_err(|e| format!("VIDIOC_G_FMT says {e}"))?;
        let fourcc = want.fourcc;
        want.width = out.0;
        want.height = out.1;
        want.stride = 0;
        want.size = 0;
        let got = self
            .device
            .set_format(&want)
            .map_err(|e| format!("VIDIOC_S_FMT {}x{} says {e}", out.0, out.1))?;
        if (got.width, got.height) != out || got.fourcc != fourcc {
            return Err(format!(
                "asked for {fourcc} {}x{}, the device chose {} {}x{}",
                out.0, out.1, got.fourcc, got.width, got.height
            ));
        }
        let buffer = selection::Rect { left: 0, top: 0, width: out.0, height: out.1 };
        let compose = selection::get(fd, selection::Target::Compose)
            .map_err(|e| format!("VIDIOC_G_SELECTION(COMPOSE) says {e} (no scaler)"))?;
        if compose != buffer {
            selection::set(fd, selection::Target::Compose, buffer)
                .map_err(|e| format!("VIDIOC_S_SELECTION(COMPOSE) says {e}"))?;
        }
        self.stride = got.stride as usize;
        self.windowing = Some(Windowing { out, last: None, scaled: Vec::new() });
        // Both kinds of window a frame needs: the whole field of view, and an ROI.
        let full = PixelRect::new(0, 0, w, h);
        let roi = PixelRect::centred_at(f64::from(w) / 2.0, f64::from(h) / 2.0, out.0, out.1, w, h);
        for window in [roi, full] {
            self.set_window(window).map_err(|e| e.to_string())?;
        }
        tracing::info!(
            readout = %format!("{} {}x{}, {} bytes/line", got.fourcc, out.0, out.1, got.stride),
            "V4L2 hardware windowing: the device crops and scales each readout"
        );
        Ok(())
    }

    /// The device path as configured.
    pub fn path(&self) -> &Path {
        &self.settings.device
    }
}

impl FrameSource for V4l2Source {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn start(&mut self) -> Result<(), SensorError> {
        let count = if self.windowing.is_some() { 2 } else { self.settings.buffers.max(2) };
        let mut stream = Stream::with_buffers(&self.device, Type::VideoCapture, count)
            .map_err(|e| err("VIDIOC_REQBUFS / mmap", &e))?;
        stream.set_timeout(self.settings.timeout);
        if self.windowing.is_some() {
            // One buffer in flight: the first `next` queues every buffer and starts streaming;
            // take the others back too, so that from here on each `next` queues exactly one
            // buffer, after its window was set. The frames read here are not used.
            let fd = self.device.handle().fd();
            let allocated =
                selection::mmap_buffer_count(fd).map_err(|e| err("VIDIOC_QUERYBUF", &e))?;
            stream.next().map_err(|e| err("VIDIOC_DQBUF (starting)", &e))?;
            for _ in 1..allocated {
                CaptureStream::dequeue(&mut stream)
                    .map_err(|e| err("VIDIOC_DQBUF (starting)", &e))?;
            }
            tracing::debug!(buffers = allocated, "V4L2 streaming with one buffer in flight");
        }
        self.stream = Some(stream);
        Ok(())
    }

    fn stop(&mut self) -> Result<(), SensorError> {
        // Dropping the stream stops it (VIDIOC_STREAMOFF) and unmaps the buffers.
        self.stream = None;
        Ok(())
    }

    fn capture(&mut self, store: &mut FrameStore) -> Result<Captured, SensorError> {
        let stream = self
            .stream
            .as_mut()
            .ok_or_else(|| SensorError::device(DRIVER, ErrorKind::Other, "capture before start"))?;
        let (data, meta) = stream.next().map_err(|e| err("VIDIOC_DQBUF", &e))?;
        let sequence = u64::from(meta.sequence);
        let ts = meta.timestamp;
        let timestamp_ns =
            (ts.sec as u64).saturating_mul(1_000_000_000).saturating_add((ts.usec as u64) * 1000);
        if meta.flags.bits() & BUF_FLAG_ERROR != 0 {
            return Err(SensorError::device(
                DRIVER,
                ErrorKind::Protocol,
                format!("buffer {sequence} flagged as damaged by the driver"),
            ));
        }
        let used = (meta.bytesused as usize).min(data.len());
        let bytes = if used == 0 { data } else { &data[..used] };
        let (w, h) = self.windowing.as_ref().map_or((self.info.width, self.info.height), |w| w.out);
        tracing::trace!(
            sequence,
            timestamp_ns,
            dequeued_ns = fovea_drivers::clock::monotonic_ns(),
            bytes = bytes.len(),
            "V4L2 buffer"
        );
        store.load(bytes, w, h, self.stride, self.info.format).map_err(|e| {
            SensorError::device(DRIVER, ErrorKind::Protocol, format!("frame {sequence}: {e}"))
        })?;
        Ok(Captured { sequence, timestamp_ns })
    }

    fn reconnect(&mut self) -> Result<(), SensorError> {
        self.stream = None;
        let n = Self::negotiate(&self.settings)?;
        let (w, h) = (n.info.width, n.info.height);
        if (w, h) != (self.info.width, self.info.height) {
            return Err(SensorError::device(
                DRIVER,
                ErrorKind::Other,
                format!(
                    "the device came back with {w}x{h} instead of {}x{}",
                    self.info.width, self.info.height
                ),
            ));
        }
        self.adopt(n);
        if let Some(w) = self.windowing.take() {
            self.apply_windowing(w.out).map_err(|m| {
                SensorError::device(
                    DRIVER,
                    ErrorKind::Other,
                    format!("the device came back without hardware windowing: {m}"),
                )
            })?;
        }
        self.start()
    }

    fn enable_windowing(&mut self, out: (u32, u32)) -> Result<(), String> {
        let Err(why) = self.apply_windowing(out) else {
            return Ok(());
        };
        // Back to whole frames (a fresh negotiation resets crop, compose and format).
        self.windowing = None;
        let n = Self::negotiate(&self.settings)
            .map_err(|e| format!("{why}; restoring whole frames: {e}"))?;
        self.adopt(n);
        Err(why)
    }

    fn disable_windowing(&mut self) -> Result<(), SensorError> {
        if self.windowing.take().is_some() {
            let n = Self::negotiate(&self.settings)?;
            self.adopt(n);
        }
        Ok(())
    }

    fn set_window(&mut self, window: PixelRect) -> Result<PixelRect, SensorError> {
        let fd = self.device.handle().fd();
        let Some(w) = self.windowing.as_mut() else {
            return Err(SensorError::device(
                DRIVER,
                ErrorKind::Other,
                "set_window without hardware windowing",
            ));
        };
        if let Some((asked, applied)) = w.last
            && asked == window
        {
            return Ok(applied);
        }
        let got = selection::set_crop(fd, rect_of(window))
            .map_err(|e| err(format!("VIDIOC_S_SELECTION(CROP) {window:?}"), &e))?;
        let size = (got.width, got.height);
        if !w.scaled.contains(&size) {
            let compose = selection::get(fd, selection::Target::Compose)
                .map_err(|e| err("VIDIOC_G_SELECTION(COMPOSE)", &e))?;
            let buffer = selection::Rect { left: 0, top: 0, width: w.out.0, height: w.out.1 };
            if compose != buffer {
                return Err(SensorError::device(
                    DRIVER,
                    ErrorKind::Other,
                    format!(
                        "the device puts the {} crop into {} of the {}x{} readout: its scaler cannot fill the readout from that window",
                        show(got),
                        show(compose),
                        w.out.0,
                        w.out.1
                    ),
                ));
            }
            w.scaled.push(size);
        }
        let applied = pixel_rect(got);
        w.last = Some((window, applied));
        Ok(applied)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_choice_follows_config_then_preference() {
        let vivid = [*b"YUYV", *b"GREY", *b"RGB3", *b"MJPG"];
        assert_eq!(choose_format(&vivid, None, PixelFormat::Rgb24), Ok(SourceFormat::Rgb24));
        assert_eq!(choose_format(&vivid, None, PixelFormat::Grey8), Ok(SourceFormat::Grey));
        assert_eq!(
            choose_format(&vivid, Some(SourceFormat::Mjpeg), PixelFormat::Rgb24),
            Ok(SourceFormat::Mjpeg)
        );
        let webcam = [*b"MJPG", *b"YUYV"];
        assert_eq!(choose_format(&webcam, None, PixelFormat::Rgb24), Ok(SourceFormat::Yuyv));
        let e = choose_format(&webcam, Some(SourceFormat::Bgr24), PixelFormat::Rgb24).unwrap_err();
        assert!(e.contains("MJPG, YUYV"), "{e}");
        assert!(choose_format(&[*b"NV12"], None, PixelFormat::Rgb24).is_err());
    }

    #[test]
    fn a_missing_node_is_disconnected_and_a_non_camera_is_refused() {
        let settings = |device: &str| V4l2Settings {
            device: device.into(),
            width: 640,
            height: 480,
            fps: 30.0,
            format: None,
            output: PixelFormat::Rgb24,
            buffers: 4,
            timeout: Duration::from_millis(100),
        };
        let e = V4l2Source::open(settings("/dev/video-that-does-not-exist")).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Disconnected, "{e}");
        let e = V4l2Source::open(settings("/dev/null")).unwrap_err();
        assert_ne!(e.kind(), ErrorKind::Disconnected, "{e}");
    }
}
