//! The GObject side of `fovea-src`: properties, caps, and the push source's `create`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{LazyLock, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use gstreamer as gst;
use gstreamer::glib;
use gstreamer::prelude::*;
use gstreamer::subclass::prelude::*;
use gstreamer_base as gst_base;
use gstreamer_base::prelude::*;
use gstreamer_base::subclass::base_src::CreateSuccess;
use gstreamer_base::subclass::prelude::*;

use crate::{Reader, Settings, add_meta, monotonic_ns, start_reader, topic};

/// The element's state between `start` and `stop`.
#[derive(Default)]
struct State {
    reader: Option<Reader>,
    info: Option<gstreamer_video::VideoInfo>,
    pushed: u64,
    /// The latency answered to queries: the longest capture-to-push delay seen, with headroom.
    latency_ns: u64,
}

/// Latency reported before the first frame: a few frame periods of the default mode.
const INITIAL_LATENCY_NS: u64 = 100_000_000;

/// The `fovea-src` instance.
#[derive(Default)]
pub struct FoveaSrc {
    settings: Mutex<Settings>,
    state: Mutex<State>,
    unlocked: AtomicBool,
}

/// A poisoned lock still holds usable data here (plain values).
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

#[glib::object_subclass]
impl ObjectSubclass for FoveaSrc {
    const NAME: &'static str = "FoveaSrc";
    type Type = super::FoveaSrc;
    type ParentType = gst_base::PushSrc;
}

impl ObjectImpl for FoveaSrc {
    fn properties() -> &'static [glib::ParamSpec] {
        static PROPS: LazyLock<Vec<glib::ParamSpec>> = LazyLock::new(|| {
            vec![
                glib::ParamSpecString::builder("camera")
                    .nick("Camera")
                    .blurb("Camera name of the fovead that serves the stream")
                    .default_value(Some("mock0"))
                    .build(),
                glib::ParamSpecString::builder("stream")
                    .nick("Stream")
                    .blurb("ffov, roi or composite")
                    .default_value(Some("roi"))
                    .build(),
                glib::ParamSpecString::builder("iceoryx2-config")
                    .nick("iceoryx2 config")
                    .blurb("The daemon's iceoryx2 config file (default: $FOVEA_IOX2_CONFIG)")
                    .build(),
                glib::ParamSpecUInt::builder("timeout-ms")
                    .nick("Timeout")
                    .blurb("Fail after this many milliseconds without a frame")
                    .minimum(1)
                    .default_value(5000)
                    .build(),
            ]
        });
        PROPS.as_ref()
    }

    fn set_property(&self, _id: usize, value: &glib::Value, pspec: &glib::ParamSpec) {
        let mut s = lock(&self.settings);
        match pspec.name() {
            "camera" => {
                s.camera = value.get::<Option<String>>().ok().flatten().unwrap_or_default();
            }
            "stream" => {
                s.stream = value.get::<Option<String>>().ok().flatten().unwrap_or_default();
            }
            "iceoryx2-config" => s.iceoryx2_config = value.get::<Option<String>>().ok().flatten(),
            "timeout-ms" => s.timeout_ms = value.get().unwrap_or(5000),
            _ => {}
        }
    }

    fn property(&self, _id: usize, pspec: &glib::ParamSpec) -> glib::Value {
        let s = lock(&self.settings);
        match pspec.name() {
            "camera" => s.camera.to_value(),
            "stream" => s.stream.to_value(),
            "iceoryx2-config" => s.iceoryx2_config.to_value(),
            "timeout-ms" => s.timeout_ms.to_value(),
            _ => None::<String>.to_value(),
        }
    }

    fn constructed(&self) {
        self.parent_constructed();
        let obj = self.obj();
        obj.set_live(true);
        obj.set_format(gst::Format::Time);
        obj.set_do_timestamp(false);
    }
}

impl GstObjectImpl for FoveaSrc {}

impl ElementImpl for FoveaSrc {
    fn metadata() -> Option<&'static gst::subclass::ElementMetadata> {
        static META: LazyLock<gst::subclass::ElementMetadata> = LazyLock::new(|| {
            gst::subclass::ElementMetadata::new(
                "fovea source",
                "Source/Video",
                "Frames of a fovea camera's FFoV, ROI or composite stream from shared memory, \
                 with the frame header as a FoveaFrameMeta",
                "fovea",
            )
        });
        Some(&*META)
    }

    fn pad_templates() -> &'static [gst::PadTemplate] {
        static TEMPLATES: LazyLock<Vec<gst::PadTemplate>> = LazyLock::new(|| {
            let caps = gstreamer_video::VideoCapsBuilder::new()
                .format_list([
                    gstreamer_video::VideoFormat::Rgb,
                    gstreamer_video::VideoFormat::Gray8,
                ])
                .build();
            gst::PadTemplate::new("src", gst::PadDirection::Src, gst::PadPresence::Always, &caps)
                .map(|t| vec![t])
                .unwrap_or_default()
        });
        TEMPLATES.as_ref()
    }
}

impl BaseSrcImpl for FoveaSrc {
    fn start(&self) -> Result<(), gst::ErrorMessage> {
        let settings = lock(&self.settings).clone();
        if topic(&settings.stream).is_none() {
            return Err(gst::error_msg!(
                gst::LibraryError::Settings,
                ["stream={:?}: ffov, roi or composite", settings.stream]
            ));
        }
        let reader = start_reader(&settings)
            .map_err(|e| gst::error_msg!(gst::ResourceError::OpenRead, ["fovea-src: {e}"]))?;
        *lock(&self.state) = State { reader: Some(reader), ..State::default() };
        gst::info!(gst::CAT_DEFAULT, imp = self, "reading {}/{}", settings.camera, settings.stream);
        Ok(())
    }

    fn stop(&self) -> Result<(), gst::ErrorMessage> {
        let state = std::mem::take(&mut *lock(&self.state));
        if let Some(r) = &state.reader {
            let dropped = r.dropped.load(Ordering::Relaxed);
            gst::info!(
                gst::CAT_DEFAULT,
                imp = self,
                "{} frames pushed, {dropped} dropped",
                state.pushed
            );
        }
        Ok(())
    }

    fn is_seekable(&self) -> bool {
        false
    }

    /// A live source: a buffer's time is its capture, already past when it is pushed, so the
    /// latency is what sinks must wait (else a sink that syncs drops every frame as late).
    fn query(&self, query: &mut gst::QueryRef) -> bool {
        if let gst::QueryViewMut::Latency(q) = query.view_mut() {
            let min = lock(&self.state).latency_ns.max(INITIAL_LATENCY_NS);
            q.set(true, gst::ClockTime::from_nseconds(min), gst::ClockTime::NONE);
            return true;
        }
        BaseSrcImplExt::parent_query(self, query)
    }

    fn unlock(&self) -> Result<(), gst::ErrorMessage> {
        self.unlocked.store(true, Ordering::Relaxed);
        Ok(())
    }

    fn unlock_stop(&self) -> Result<(), gst::ErrorMessage> {
        self.unlocked.store(false, Ordering::Relaxed);
        Ok(())
    }
}

/// The running time of a capture at CLOCK_MONOTONIC `capture_ns`: its time on the pipeline
/// clock minus the base time (None before the element has a clock).
fn running_time(obj: &super::FoveaSrc, capture_ns: u64) -> Option<i128> {
    let (clock, base) = (obj.clock()?, obj.base_time()?);
    let on_clock =
        i128::from(capture_ns) + i128::from(clock.time().nseconds()) - i128::from(monotonic_ns());
    Some(on_clock - i128::from(base.nseconds()))
}

impl PushSrcImpl for FoveaSrc {
    fn create(
        &self,
        _buffer: Option<&mut gst::BufferRef>,
    ) -> Result<CreateSuccess, gst::FlowError> {
        let timeout = Duration::from_millis(u64::from(lock(&self.settings).timeout_ms));
        let frames = match &lock(&self.state).reader {
            Some(r) => r.frames.clone(),
            None => return Err(gst::FlowError::Flushing),
        };
        let waited = Instant::now();
        let obj = self.obj();
        let (mut copied, pts) = loop {
            if self.unlocked.load(Ordering::Relaxed) {
                return Err(gst::FlowError::Flushing);
            }
            match frames.recv_timeout(Duration::from_millis(50)) {
                Ok(c) => match running_time(&obj, c.header.capture_timestamp_ns) {
                    // Captured before the pipeline started playing: not part of this stream.
                    Some(t) if t < 0 => {
                        if let Some(r) = &lock(&self.state).reader {
                            r.dropped.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    t => break (c, t.and_then(|t| u64::try_from(t).ok())),
                },
                Err(crossbeam_channel::RecvTimeoutError::Timeout) if waited.elapsed() < timeout => {
                }
                Err(e) => {
                    let why = lock(&self.state).reader.as_ref().and_then(|r| {
                        r.failed.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
                    });
                    match (e, why) {
                        (_, Some(why)) => gst::element_imp_error!(
                            self,
                            gst::ResourceError::Read,
                            ["reading the stream failed: {}", why]
                        ),
                        (crossbeam_channel::RecvTimeoutError::Timeout, None) => {
                            gst::element_imp_error!(
                                self,
                                gst::ResourceError::Read,
                                [
                                    "no frame for {:?} (is fovead running and serving this stream?)",
                                    timeout
                                ]
                            )
                        }
                        (crossbeam_channel::RecvTimeoutError::Disconnected, None) => {
                            gst::element_imp_error!(
                                self,
                                gst::ResourceError::Read,
                                ["the shared-memory reader stopped"]
                            )
                        }
                    }
                    return Err(gst::FlowError::Error);
                }
            }
        };
        let renegotiate = lock(&self.state).info.as_ref() != Some(&copied.info);
        if renegotiate {
            let caps = copied.info.to_caps().map_err(|_| gst::FlowError::NotNegotiated)?;
            self.obj().set_caps(&caps).map_err(|_| gst::FlowError::NotNegotiated)?;
            lock(&self.state).info = Some(copied.info.clone());
        }
        let h = copied.header;
        let b = copied.buffer.make_mut();
        b.set_offset(h.sequence);
        b.set_pts(pts.map(gst::ClockTime::from_nseconds));
        // A delay beyond the latency reported so far: report more (with a quarter of headroom).
        if let (Some(pts), Some(now)) = (pts, running_time(&obj, monotonic_ns())) {
            let delay = u64::try_from(now).unwrap_or(0).saturating_sub(pts);
            let mut st = lock(&self.state);
            if delay > st.latency_ns.max(INITIAL_LATENCY_NS) {
                st.latency_ns = delay + delay / 4;
                drop(st);
                let _ = obj.post_message(gst::message::Latency::builder().src(&*obj).build());
            }
        }
        add_meta(b, &h).map_err(|_| gst::FlowError::Error)?;
        lock(&self.state).pushed += 1;
        Ok(CreateSuccess::NewBuffer(copied.buffer))
    }
}
