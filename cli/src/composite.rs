//! `fovea composite`: the paper's composite stream (seed, B.1: the FFoV upsampled, the
//! high-resolution ROI overlaid at its location) for consumers that take one image per frame.
//! A shared-memory client of the daemon, not a daemon thread: it subscribes to the FFoV and
//! the ROI, composes each sequence and publishes `fovea/<camera>/composite` (frames with a
//! `FrameHeader` whose flags carry `COMPOSITE`; `docs/wire-format.md`).

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use fast_image_resize as fir;
use fovea_shm::wire::{STREAM_COMPOSITE, frame_flags};
use fovea_shm::{CameraName, FrameHeader, FramePublisher, Qos, Shm, Topic, WireRect, wait_any};

use crate::common::{now_ns, open_frames, stopped};

/// The longest side of the default composite: a 200 MP sensor's composite at full size would
/// be 600 MB a frame.
pub const DEFAULT_MAX_SIDE: u32 = 3840;

/// The composite's size when none is given: the sensor at the ROI's scale (so that the ROI is
/// pasted pixel for pixel), made smaller to fit [`DEFAULT_MAX_SIDE`].
pub fn default_size(sensor: (u32, u32), roi_scale: f32) -> (u32, u32) {
    let scale = f64::from(roi_scale.clamp(0.0, 1.0))
        .min(f64::from(DEFAULT_MAX_SIDE) / f64::from(sensor.0.max(sensor.1).max(1)));
    let side = |v: u32| ((f64::from(v) * scale).round() as u32).max(1);
    (side(sensor.0), side(sensor.1))
}

/// Where a sensor window lands in a composite of `out` pixels over a sensor of `sensor`
/// pixels: `(x, y, width, height)`, edges rounded to the nearest pixel.
pub fn target_rect(window: WireRect, sensor: (u32, u32), out: (u32, u32)) -> (u32, u32, u32, u32) {
    let map = |v: u32, s: u32, o: u32| -> u32 {
        ((u64::from(v) * u64::from(o) + u64::from(s) / 2) / u64::from(s.max(1))) as u32
    };
    let x0 = map(window.x, sensor.0, out.0).min(out.0);
    let y0 = map(window.y, sensor.1, out.1).min(out.1);
    let x1 = map(window.x + window.width, sensor.0, out.0).min(out.0);
    let y1 = map(window.y + window.height, sensor.1, out.1).min(out.1);
    (x0, y0, x1.saturating_sub(x0), y1.saturating_sub(y0))
}

/// A frame as the composer reads it.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// Pixels, `height` rows of `stride` bytes.
    pub pixels: &'a [u8],
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Bytes per row.
    pub stride: usize,
}

/// Composes frames into one reused buffer: the FFoV upsampled (bilinear), the ROI pasted.
pub struct Composer {
    out: (u32, u32),
    bpp: usize,
    pixel_type: fir::PixelType,
    buf: Vec<u8>,
    scratch: Vec<u8>,
    resizer: fir::Resizer,
}

impl Composer {
    /// A composer of `out` pixels of `bpp` bytes (3: RGB24, 1: GREY8).
    ///
    /// # Errors
    /// Other pixel sizes.
    pub fn new(out: (u32, u32), bpp: usize) -> anyhow::Result<Self> {
        let pixel_type = match bpp {
            3 => fir::PixelType::U8x3,
            1 => fir::PixelType::U8,
            _ => anyhow::bail!(
                "fovea composite reads RGB24 and GREY8 frames, not {bpp} bytes a pixel"
            ),
        };
        Ok(Self {
            out,
            bpp,
            pixel_type,
            buf: vec![0; out.0 as usize * out.1 as usize * bpp],
            scratch: Vec::new(),
            resizer: fir::Resizer::new(),
        })
    }

    /// The composite so far.
    pub fn pixels(&self) -> &[u8] {
        &self.buf
    }

    /// Size.
    pub fn size(&self) -> (u32, u32) {
        self.out
    }

    /// Bytes per row.
    pub fn stride(&self) -> usize {
        self.out.0 as usize * self.bpp
    }

    fn packed<'a>(&'a mut self, v: View<'a>) -> &'a [u8] {
        let row = v.width as usize * self.bpp;
        if v.stride == row {
            return &v.pixels[..row * v.height as usize];
        }
        self.scratch.clear();
        for r in v.pixels.chunks(v.stride).take(v.height as usize) {
            self.scratch.extend_from_slice(&r[..row]);
        }
        &self.scratch
    }

    /// Upsamples the FFoV over the whole composite.
    ///
    /// # Errors
    /// A frame whose size does not match its pixels.
    pub fn set_ffov(&mut self, ffov: View<'_>) -> anyhow::Result<()> {
        let (w, h, pt) = (ffov.width, ffov.height, self.pixel_type);
        let out = self.out;
        let mut resizer = std::mem::take(&mut self.resizer);
        let mut buf = std::mem::take(&mut self.buf);
        let result = (|| -> anyhow::Result<()> {
            let src = fir::images::ImageRef::new(w, h, self.packed(ffov), pt)?;
            let mut dst = fir::images::Image::from_slice_u8(out.0, out.1, &mut buf, pt)?;
            let options = fir::ResizeOptions::new()
                .resize_alg(fir::ResizeAlg::Convolution(fir::FilterType::Bilinear));
            resizer.resize(&src, &mut dst, &options)?;
            Ok(())
        })();
        self.resizer = resizer;
        self.buf = buf;
        result
    }

    /// Pastes the ROI at `rect` (composite pixels): row copies when it has that size (pixel
    /// for pixel), resampled (bilinear) otherwise.
    ///
    /// # Errors
    /// A frame whose size does not match its pixels.
    pub fn paste_roi(&mut self, roi: View<'_>, rect: (u32, u32, u32, u32)) -> anyhow::Result<()> {
        let (x, y, w, h) = rect;
        if w == 0 || h == 0 {
            return Ok(());
        }
        let stride = self.stride();
        let bpp = self.bpp;
        let row = w as usize * bpp;
        if (roi.width, roi.height) == (w, h) {
            for (r, src) in roi.pixels.chunks(roi.stride).take(h as usize).enumerate() {
                let at = (y as usize + r) * stride + x as usize * bpp;
                self.buf[at..at + row].copy_from_slice(&src[..row]);
            }
            return Ok(());
        }
        let pt = self.pixel_type;
        let mut resized = vec![0u8; row * h as usize];
        let mut resizer = std::mem::take(&mut self.resizer);
        let result = (|| -> anyhow::Result<()> {
            let src = fir::images::ImageRef::new(roi.width, roi.height, self.packed(roi), pt)?;
            let mut dst = fir::images::Image::from_slice_u8(w, h, &mut resized, pt)?;
            let options = fir::ResizeOptions::new()
                .resize_alg(fir::ResizeAlg::Convolution(fir::FilterType::Bilinear));
            resizer.resize(&src, &mut dst, &options)?;
            Ok(())
        })();
        self.resizer = resizer;
        result?;
        for (r, src) in resized.chunks_exact(row).enumerate() {
            let at = (y as usize + r) * stride + x as usize * bpp;
            self.buf[at..at + row].copy_from_slice(src);
        }
        Ok(())
    }
}

/// The composite's header: the FFoV's, with the composite's size and stream, and the ROI's
/// window, plan and flags when one was pasted.
pub fn composite_header(
    ffov: &FrameHeader,
    roi: Option<&FrameHeader>,
    (width, height): (u32, u32),
    stride: usize,
    publish_index: u64,
) -> FrameHeader {
    let mut h = *ffov;
    h.stream = STREAM_COMPOSITE;
    h.width = width;
    h.height = height;
    h.stride = stride as u32;
    h.scale = width as f32 / ffov.sensor_width.max(1) as f32;
    match roi {
        Some(r) => {
            h.roi = r.roi;
            h.plan_id = r.plan_id;
            h.plan_source_sequence = r.plan_source_sequence;
            h.flags = r.flags | frame_flags::COMPOSITE;
            h.budget_fraction = ffov.budget_fraction + r.budget_fraction;
        }
        None => {
            h.roi = WireRect::default();
            h.plan_id = 0;
            h.plan_source_sequence = 0;
            h.flags = frame_flags::COMPOSITE | frame_flags::COMPOSITE_NO_ROI;
        }
    }
    h.publish_index = publish_index;
    h
}

/// What `run` counted.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    published: u64,
    without_roi: u64,
    unmatched_roi: u64,
}

/// Options of `fovea composite`.
#[derive(Debug, Clone)]
pub struct Options {
    /// Composite size (`None`: [`default_size`]).
    pub size: Option<(u32, u32)>,
    /// Subscribers the composite service takes.
    pub max_subscribers: usize,
    /// Stop after this long (`None`: until Ctrl-C).
    pub duration: Option<Duration>,
    /// How long to wait for the daemon's streams.
    pub timeout: Duration,
}

/// A received ROI kept until its FFoV arrives (the daemon sends the FFoV of a sequence first,
/// but the two services are read one after the other).
struct KeptRoi {
    header: FrameHeader,
    pixels: Vec<u8>,
}

/// ROIs that arrived before their FFoV, kept for it: a few frames' worth, for when the
/// composite falls behind for a moment and both queues hold several frames.
const KEPT_ROIS: usize = 4;

/// Runs `fovea composite` until `stop`, the duration, or the daemon's streams fail.
///
/// # Errors
/// The daemon's streams cannot be opened, or the composite service cannot be created.
pub fn run(shm: &Shm, camera: &CameraName, o: &Options, stop: &AtomicBool) -> anyhow::Result<()> {
    let ffov = open_frames(shm, camera, Topic::Ffov, o.timeout)
        .context("fovea composite needs the FFoV stream (streams.mode foveated or spatial)")?;
    let roi = match shm.frame_subscriber(camera, Topic::Roi) {
        Ok(s) => Some(s),
        Err(fovea_shm::ShmError::NotFound { .. }) => None,
        Err(e) => return Err(e.into()),
    };
    // The first FFoV frame gives the sensor, the pixel format and the ROI's scale.
    let start = Instant::now();
    let first = loop {
        if let Some(f) = ffov.next(Duration::from_millis(100))? {
            break *f.header();
        }
        anyhow::ensure!(start.elapsed() < o.timeout, "no FFoV frame within {:?}", o.timeout);
        anyhow::ensure!(!stopped(stop), "stopped");
    };
    let bpp = match fovea_drivers::PixelFormat::from_fourcc(first.pixel_format) {
        Some(f) => f.bytes_per_pixel() as usize,
        None => anyhow::bail!("unknown pixel format {:#x}", first.pixel_format),
    };
    let sensor = (first.sensor_width, first.sensor_height);
    let roi_scale = match &roi {
        Some(r) => r.next(Duration::from_secs(1))?.map_or(1.0, |f| f.header().scale),
        None => 1.0,
    };
    let size = o.size.unwrap_or_else(|| default_size(sensor, roi_scale));
    let mut composer = Composer::new(size, bpp)?;
    let publisher: FramePublisher = shm.frame_publisher(
        camera,
        Topic::Composite,
        Qos::frames(o.max_subscribers),
        composer.pixels().len(),
    )?;
    eprintln!(
        "fovea composite: {} -> {} ({}x{}, FFoV upsampled bilinear, ROI pasted at its window)",
        fovea_shm::service_name(camera, Topic::Ffov),
        publisher.name(),
        size.0,
        size.1
    );
    let mut counts = Counts::default();
    let mut pending: Option<FrameHeader> = None;
    let mut kept: std::collections::VecDeque<KeptRoi> = std::collections::VecDeque::new();
    let mut next_report = Instant::now() + Duration::from_secs(1);
    let mut sources: Vec<&dyn fovea_shm::Listens> = vec![&ffov];
    if let Some(r) = &roi {
        sources.push(r);
    }
    let publish = |composer: &Composer,
                   ffov: &FrameHeader,
                   roi: Option<&FrameHeader>,
                   counts: &mut Counts|
     -> anyhow::Result<()> {
        let mut loan = publisher.loan(composer.pixels().len())?;
        loan.payload_mut().copy_from_slice(composer.pixels());
        let h = loan.header_mut();
        *h = composite_header(ffov, roi, composer.size(), composer.stride(), counts.published + 1);
        h.publish_timestamp_ns = now_ns();
        loan.send()?;
        counts.published += 1;
        counts.without_roi += u64::from(roi.is_none());
        Ok(())
    };
    loop {
        wait_any(&sources, Duration::from_millis(100))?;
        // ROIs first: one may complete the pending FFoV.
        let take_rois = |composer: &mut Composer,
                         pending: &mut Option<FrameHeader>,
                         kept: &mut std::collections::VecDeque<KeptRoi>,
                         counts: &mut Counts|
         -> anyhow::Result<()> {
            let Some(roi) = &roi else { return Ok(()) };
            while let Some(r) = roi.try_next()? {
                let (h, px) = r.parts();
                match pending {
                    Some(p) if p.sequence == h.sequence => {
                        let view = View {
                            pixels: px,
                            width: h.width,
                            height: h.height,
                            stride: h.stride as usize,
                        };
                        composer.paste_roi(view, target_rect(h.roi, sensor, size))?;
                        publish(composer, p, Some(h), counts)?;
                        *pending = None;
                    }
                    Some(p) if h.sequence < p.sequence => counts.unmatched_roi += 1,
                    _ => {
                        // Ahead of the FFoV read so far: keep it for its FFoV.
                        if kept.len() == KEPT_ROIS {
                            kept.pop_front();
                            counts.unmatched_roi += 1;
                        }
                        kept.push_back(KeptRoi { header: *h, pixels: px.to_vec() });
                    }
                }
            }
            Ok(())
        };
        take_rois(&mut composer, &mut pending, &mut kept, &mut counts)?;
        while let Some(f) = ffov.try_next()? {
            let (h, px) = f.parts();
            // FFoVs queued behind each other: the pending one's ROI may have come meanwhile.
            take_rois(&mut composer, &mut pending, &mut kept, &mut counts)?;
            if let Some(p) = pending.take() {
                // No ROI came for it (an ROI period above 1, or the ROI was lost).
                publish(&composer, &p, None, &mut counts)?;
            }
            let view =
                View { pixels: px, width: h.width, height: h.height, stride: h.stride as usize };
            composer.set_ffov(view)?;
            while kept.front().is_some_and(|k| k.header.sequence < h.sequence) {
                kept.pop_front();
                counts.unmatched_roi += 1;
            }
            match kept.pop_front() {
                Some(k) if k.header.sequence == h.sequence => {
                    let view = View {
                        pixels: &k.pixels,
                        width: k.header.width,
                        height: k.header.height,
                        stride: k.header.stride as usize,
                    };
                    composer.paste_roi(view, target_rect(k.header.roi, sensor, size))?;
                    publish(&composer, h, Some(&k.header), &mut counts)?;
                }
                Some(k) => {
                    // Ahead of this FFoV: still waiting for its own.
                    kept.push_front(k);
                    pending = Some(*h);
                }
                None => pending = Some(*h),
            }
        }
        take_rois(&mut composer, &mut pending, &mut kept, &mut counts)?;
        let done = stopped(stop) || o.duration.is_some_and(|d| start.elapsed() >= d);
        if Instant::now() >= next_report || done {
            next_report = Instant::now() + Duration::from_secs(1);
            eprintln!(
                "fovea composite: {} published ({} without an ROI), {} ROIs without their FFoV",
                counts.published, counts.without_roi, counts.unmatched_roi
            );
        }
        if done {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_land_where_the_scale_puts_them() {
        let w = WireRect { x: 480, y: 270, width: 480, height: 270 };
        assert_eq!(target_rect(w, (1920, 1080), (1920, 1080)), (480, 270, 480, 270));
        assert_eq!(target_rect(w, (1920, 1080), (960, 540)), (240, 135, 240, 135));
        // Edges are rounded, so neighbouring windows neither overlap nor leave a gap.
        let a = target_rect(WireRect { x: 0, y: 0, width: 333, height: 10 }, (1000, 10), (300, 3));
        let b =
            target_rect(WireRect { x: 333, y: 0, width: 667, height: 10 }, (1000, 10), (300, 3));
        assert_eq!(a.0 + a.2, b.0);
        assert_eq!(b.0 + b.2, 300);
        assert_eq!(default_size((1920, 1080), 1.0), (1920, 1080));
        assert_eq!(default_size((16384, 12288), 1.0), (3840, 2880));
        assert_eq!(default_size((1920, 1080), 0.5), (960, 540));
    }

    #[test]
    fn the_roi_is_pasted_pixel_for_pixel_over_the_upsampled_ffov() {
        // A 4x2 grey FFoV of a 16x8 sensor, composed at 16x8; an ROI of 4x2 sensor pixels at
        // (8, 4), at full resolution.
        let ffov: Vec<u8> = (0..8).map(|i| 10 * i as u8).collect();
        let mut c = Composer::new((16, 8), 1).unwrap();
        c.set_ffov(View { pixels: &ffov, width: 4, height: 2, stride: 4 }).unwrap();
        // Bilinear upsampling keeps a flat region flat and stays within the source's range.
        assert!(c.pixels().iter().all(|&v| v <= 70));
        let roi = [200u8, 201, 202, 203, 210, 211, 212, 213];
        let rect = target_rect(WireRect { x: 8, y: 4, width: 4, height: 2 }, (16, 8), (16, 8));
        c.paste_roi(View { pixels: &roi, width: 4, height: 2, stride: 4 }, rect).unwrap();
        let px = c.pixels();
        assert_eq!(&px[4 * 16 + 8..4 * 16 + 12], &roi[..4]);
        assert_eq!(&px[5 * 16 + 8..5 * 16 + 12], &roi[4..]);
        // Outside the window nothing of the ROI.
        assert!(px.iter().enumerate().all(|(i, &v)| {
            let (x, y) = (i % 16, i / 16);
            (8..12).contains(&x) && (4..6).contains(&y) || v <= 70
        }));
        // A padded ROI (stride > width) and a smaller composite: resampled into its window.
        let padded = [200u8, 200, 200, 200, 0, 0, 200, 200, 200, 200, 0, 0];
        let mut c = Composer::new((8, 4), 1).unwrap();
        c.set_ffov(View { pixels: &ffov, width: 4, height: 2, stride: 4 }).unwrap();
        let rect = target_rect(WireRect { x: 8, y: 4, width: 4, height: 2 }, (16, 8), (8, 4));
        assert_eq!(rect, (4, 2, 2, 1));
        c.paste_roi(View { pixels: &padded, width: 4, height: 2, stride: 6 }, rect).unwrap();
        assert_eq!(&c.pixels()[2 * 8 + 4..2 * 8 + 6], &[200, 200]);
    }

    #[test]
    fn the_header_says_composite_and_carries_the_rois_window_and_plan() {
        let ffov = FrameHeader {
            sequence: 7,
            sensor_width: 1920,
            sensor_height: 1080,
            width: 480,
            height: 270,
            budget_fraction: 0.0625,
            ..FrameHeader::default()
        };
        let roi = FrameHeader {
            sequence: 7,
            roi: WireRect { x: 1, y: 2, width: 480, height: 270 },
            plan_id: 9,
            plan_source_sequence: 4,
            flags: frame_flags::ROI_HELD,
            budget_fraction: 0.0625,
            ..FrameHeader::default()
        };
        let h = composite_header(&ffov, Some(&roi), (1920, 1080), 5760, 3);
        assert_eq!(
            (h.stream, h.sequence, h.width, h.stride, h.publish_index),
            (STREAM_COMPOSITE, 7, 1920, 5760, 3)
        );
        assert_eq!((h.roi, h.plan_id, h.plan_source_sequence), (roi.roi, 9, 4));
        assert_eq!(h.flags, frame_flags::ROI_HELD | frame_flags::COMPOSITE);
        assert!((h.scale - 1.0).abs() < 1e-6 && (h.budget_fraction - 0.125).abs() < 1e-6);
        let h = composite_header(&ffov, None, (960, 540), 2880, 4);
        assert_eq!(h.flags, frame_flags::COMPOSITE | frame_flags::COMPOSITE_NO_ROI);
        assert_eq!((h.roi, h.plan_id), (WireRect::default(), 0));
    }
}
