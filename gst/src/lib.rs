//! `fovea-src`: a GStreamer source element that pushes one of a camera's fovea streams from
//! shared memory into a pipeline.
//!
//! ```sh
//! GST_PLUGIN_PATH=target/release gst-launch-1.0 fovea-src camera=mock0 stream=roi \
//!     ! videoconvert ! autovideosink
//! ```
//!
//! - **Properties**: `camera` (`mock0`), `stream` (`ffov`, `roi` or `composite`),
//!   `iceoryx2-config` (the daemon's iceoryx2 config file; default `$FOVEA_IOX2_CONFIG`, else
//!   iceoryx2's own lookup), `timeout-ms` (how long without a frame before the element fails:
//!   5000).
//! - **Caps**: `video/x-raw`, `RGB` or `GRAY8`, the frame's width and height, framerate 0/1
//!   (frames come when the sensor delivers them); renegotiated when a frame's size changes.
//! - **Timestamps**: a live source; each buffer's PTS is the frame's capture time (the header's
//!   CLOCK_MONOTONIC) on the pipeline's clock, minus the base time; the buffer offset is the
//!   frame's sequence.
//! - **Metadata**: every buffer carries a custom meta `FoveaFrameMeta` whose structure
//!   `fovea/frame` holds the header's fields (`sequence`, `stream`, `capture-timestamp-ns`,
//!   `publish-timestamp-ns`, `sensor-width`, `sensor-height`, `roi-x`, `roi-y`,
//!   `roi-width`, `roi-height`, `scale`, `budget-fraction`, `plan-id`,
//!   `plan-source-sequence`, `driver-sequence`, `flags`, `run-id`, `publish-index`).
//!
//! A reader thread owns the shared-memory subscriber (iceoryx2 ports stay on the thread that
//! made them) and copies each frame once, into the buffer GStreamer gets, with GStreamer's row
//! stride; the streaming thread takes the newest frames from a short queue (a pipeline that
//! falls behind loses frames, as a slow shared-memory client does, and they are counted).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use gstreamer as gst;
use gstreamer::glib;
use gstreamer::prelude::*;
use gstreamer_base as gst_base;

/// Name of the custom meta on every buffer.
pub const META_NAME: &str = "FoveaFrameMeta";
/// Name of the meta's structure.
pub const META_STRUCTURE: &str = "fovea/frame";

mod imp;

glib::wrapper! {
    /// The `fovea-src` element.
    pub struct FoveaSrc(ObjectSubclass<imp::FoveaSrc>)
        @extends gst_base::PushSrc, gst_base::BaseSrc, gst::Element, gst::Object;
}

/// Registers `fovea-src` and its meta with `plugin`.
///
/// # Errors
/// When GStreamer refuses the element type.
pub fn register(plugin: &gst::Plugin) -> Result<(), glib::BoolError> {
    if !gst::meta::CustomMeta::is_registered(META_NAME) {
        gst::meta::CustomMeta::register(META_NAME, &[]);
    }
    gst::Element::register(Some(plugin), "fovea-src", gst::Rank::NONE, FoveaSrc::static_type())
}

/// The entry points GStreamer's plugin loader calls (`gst_plugin_fovea_get_desc`, and
/// `plugin_register_static` for a program that links this crate), as `gst::plugin_define!`
/// generates them.
#[allow(missing_docs)]
pub mod plugin {
    use super::{gst, register};

    gst::plugin_define!(
        fovea,
        env!("CARGO_PKG_DESCRIPTION"),
        register,
        env!("CARGO_PKG_VERSION"),
        "Apache 2.0",
        "fovea",
        "fovea",
        "https://example.invalid/fovea"
    );
}

/// Frames a pipeline that falls behind may have waiting before older ones are dropped.
const QUEUE: usize = 4;

/// One frame, copied out of shared memory into a GStreamer buffer.
struct Copied {
    header: fovea_shm::FrameHeader,
    buffer: gst::Buffer,
    info: gstreamer_video::VideoInfo,
}

/// The reader thread and what it hands over.
struct Reader {
    frames: crossbeam_channel::Receiver<Copied>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    /// Why the reader thread stopped, when it stopped on an error.
    failed: Arc<std::sync::Mutex<Option<String>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Reader {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// What the element was configured with.
#[derive(Debug, Clone)]
struct Settings {
    camera: String,
    stream: String,
    iceoryx2_config: Option<String>,
    timeout_ms: u32,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            camera: "mock0".into(),
            stream: "roi".into(),
            iceoryx2_config: std::env::var("FOVEA_IOX2_CONFIG").ok(),
            timeout_ms: 5000,
        }
    }
}

/// The topic of a `stream` property value.
fn topic(stream: &str) -> Option<fovea_shm::Topic> {
    match stream {
        "ffov" => Some(fovea_shm::Topic::Ffov),
        "roi" => Some(fovea_shm::Topic::Roi),
        "composite" => Some(fovea_shm::Topic::Composite),
        _ => None,
    }
}

/// The GStreamer format of a fovea pixel format.
fn video_format(fourcc: u32) -> Option<gstreamer_video::VideoFormat> {
    match &fourcc.to_le_bytes() {
        b"RGB3" => Some(gstreamer_video::VideoFormat::Rgb),
        b"GREY" => Some(gstreamer_video::VideoFormat::Gray8),
        _ => None,
    }
}

/// Copies frame `h`/`px` into a new buffer laid out as `info` says (GStreamer's strides).
fn copy_frame(
    h: &fovea_shm::FrameHeader,
    px: &[u8],
) -> Result<(gst::Buffer, gstreamer_video::VideoInfo), String> {
    let format = video_format(h.pixel_format).ok_or_else(|| {
        format!("pixel format {:?} has no GStreamer format here", h.pixel_format.to_le_bytes())
    })?;
    let info = gstreamer_video::VideoInfo::builder(format, h.width, h.height)
        .fps(gst::Fraction::new(0, 1))
        .build()
        .map_err(|e| format!("{}x{} {format:?}: {e}", h.width, h.height))?;
    let row = info.comp_pstride(0) as usize * h.width as usize;
    let (src_stride, dst_stride) = (h.stride as usize, info.stride()[0] as usize);
    if px.len() < src_stride * h.height as usize || src_stride < row {
        return Err(format!(
            "{} pixel bytes for {}x{} at stride {src_stride}",
            px.len(),
            h.width,
            h.height
        ));
    }
    let mut buffer = gst::Buffer::with_size(info.size()).map_err(|e| e.to_string())?;
    {
        let b = buffer.get_mut().ok_or("a new buffer is not writable")?;
        let mut map = b.map_writable().map_err(|e| e.to_string())?;
        for (dst, src) in map.chunks_mut(dst_stride).zip(px.chunks(src_stride)) {
            dst[..row].copy_from_slice(&src[..row]);
        }
    }
    Ok((buffer, info))
}

/// Writes the header's fields into the buffer's `FoveaFrameMeta`.
fn add_meta(
    buffer: &mut gst::BufferRef,
    h: &fovea_shm::FrameHeader,
) -> Result<(), glib::BoolError> {
    let mut meta = gst::meta::CustomMeta::add(buffer, META_NAME)?;
    let s = meta.mut_structure();
    s.set_name(META_STRUCTURE);
    s.set("sequence", h.sequence);
    s.set("stream", h.stream);
    s.set("capture-timestamp-ns", h.capture_timestamp_ns);
    s.set("publish-timestamp-ns", h.publish_timestamp_ns);
    s.set("sensor-width", h.sensor_width);
    s.set("sensor-height", h.sensor_height);
    s.set("roi-x", h.roi.x);
    s.set("roi-y", h.roi.y);
    s.set("roi-width", h.roi.width);
    s.set("roi-height", h.roi.height);
    s.set("scale", h.scale);
    s.set("budget-fraction", h.budget_fraction);
    s.set("plan-id", h.plan_id);
    s.set("plan-source-sequence", h.plan_source_sequence);
    s.set("driver-sequence", h.driver_sequence);
    s.set("flags", h.flags);
    s.set("run-id", h.run_id);
    s.set("publish-index", h.publish_index);
    Ok(())
}

/// Starts the reader thread: it opens the stream (reporting the outcome before it returns)
/// and then copies every frame into the queue.
fn start_reader(settings: &Settings) -> Result<Reader, String> {
    let camera = fovea_shm::CameraName::new(&settings.camera).map_err(|e| e.to_string())?;
    let topic = topic(&settings.stream)
        .ok_or_else(|| format!("stream {:?}: ffov, roi or composite", settings.stream))?;
    let config =
        fovea_shm::ShmConfig { iceoryx2_config: settings.iceoryx2_config.clone().map(Into::into) };
    let (tx, rx) = crossbeam_channel::bounded::<Copied>(QUEUE);
    let (opened_tx, opened_rx) = crossbeam_channel::bounded::<Result<(), String>>(1);
    let stop = Arc::new(AtomicBool::new(false));
    let dropped = Arc::new(AtomicU64::new(0));
    let failed = Arc::new(std::sync::Mutex::new(None));
    let (stop2, dropped2, failed2) = (Arc::clone(&stop), Arc::clone(&dropped), Arc::clone(&failed));
    // The thread's own end of the queue: when the pipeline falls behind, it takes the oldest
    // frame out, so the queue holds the newest ones (latest wins, as for a shared-memory client).
    let oldest = rx.clone();
    let thread = std::thread::Builder::new()
        .name("fovea-src".into())
        .spawn(move || {
            let opened = fovea_shm::Shm::new("fovea_gst", &config)
                .and_then(|shm| shm.frame_subscriber(&camera, topic).map(|s| (shm, s)));
            let (_shm, sub) = match opened {
                Ok(o) => {
                    let _ = opened_tx.send(Ok(()));
                    o
                }
                Err(e) => {
                    let _ = opened_tx.send(Err(e.to_string()));
                    return;
                }
            };
            while !stop2.load(Ordering::Relaxed) {
                let frame = match sub.next(Duration::from_millis(100)) {
                    Ok(Some(f)) => f,
                    Ok(None) => continue,
                    Err(e) => {
                        let mut f =
                            failed2.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                        *f = Some(e.to_string());
                        break;
                    }
                };
                let (h, px) = frame.parts();
                let Ok((buffer, info)) = copy_frame(h, px) else {
                    dropped2.fetch_add(1, Ordering::Relaxed);
                    continue;
                };
                let copied = Copied { header: *h, buffer, info };
                drop(frame);
                match tx.try_send(copied) {
                    Ok(()) => {}
                    Err(crossbeam_channel::TrySendError::Full(copied)) => {
                        dropped2.fetch_add(1, Ordering::Relaxed);
                        let _ = oldest.try_recv();
                        let _ = tx.try_send(copied);
                    }
                    Err(crossbeam_channel::TrySendError::Disconnected(_)) => break,
                }
            }
        })
        .map_err(|e| format!("starting the reader thread: {e}"))?;
    let reader = Reader { frames: rx, stop, dropped, failed, thread: Some(thread) };
    match opened_rx.recv_timeout(Duration::from_secs(10)) {
        Ok(Ok(())) => Ok(reader),
        Ok(Err(e)) => Err(e),
        Err(_) => Err("the shared-memory stream did not open within 10 s".into()),
    }
}

/// CLOCK_MONOTONIC nanoseconds, the clock of the frame headers.
fn monotonic_ns() -> u64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(w: u32, h: u32, fourcc: &[u8; 4], stride: u32) -> fovea_shm::FrameHeader {
        fovea_shm::FrameHeader {
            width: w,
            height: h,
            stride,
            pixel_format: u32::from_le_bytes(*fourcc),
            ..fovea_shm::FrameHeader::default()
        }
    }

    #[test]
    fn rows_are_copied_to_gstreamers_stride() {
        gst::init().unwrap();
        // 3 RGB pixels a row: 9 bytes, 10 in shared memory, 12 in GStreamer's layout.
        let px: Vec<u8> = (0..20).collect();
        let (buffer, info) = copy_frame(&header(3, 2, b"RGB3", 10), &px).unwrap();
        assert_eq!(info.stride()[0], 12);
        let map = buffer.map_readable().unwrap();
        assert_eq!(&map[..9], &px[..9]);
        assert_eq!(&map[12..21], &px[10..19]);
    }

    #[test]
    fn formats_streams_and_short_frames() {
        gst::init().unwrap();
        assert_eq!(
            video_format(u32::from_le_bytes(*b"GREY")),
            Some(gstreamer_video::VideoFormat::Gray8)
        );
        assert!(copy_frame(&header(2, 2, b"YUYV", 4), &[0; 8]).is_err());
        assert!(copy_frame(&header(4, 2, b"RGB3", 12), &[0; 20]).is_err());
        assert_eq!(topic("composite"), Some(fovea_shm::Topic::Composite));
        assert_eq!(topic("full"), None);
    }
}
