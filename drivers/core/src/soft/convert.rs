//! Pixel-format conversion of whole frames into the [`FrameStore`].
//!
//! Cameras deliver YUYV, MJPEG, RGB24, BGR24 or GREY; recorded footage comes as PNG, JPEG or
//! Y4M planes. Every source is converted once, into the store's packed RGB24 or GREY frame at
//! full resolution, from which the FFoV is downsampled and the ROI cropped. JPEG goes through
//! `zune-jpeg` (pure Rust, SIMD); YUV uses BT.601 limited-range integer arithmetic, as V4L2
//! cameras and Y4M files from ffmpeg use by default.

use crate::sensor::PixelFormat;

/// A frame format as a camera or a file delivers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SourceFormat {
    /// Packed 8-bit R, G, B (`RGB3`).
    Rgb24,
    /// Packed 8-bit B, G, R (`BGR3`).
    Bgr24,
    /// 8-bit luma (`GREY`).
    Grey,
    /// Packed 4:2:2 Y, U, Y, V (`YUYV`).
    Yuyv,
    /// Motion JPEG: one baseline/progressive JPEG per frame (`MJPG`).
    Mjpeg,
    /// Planar YUV read from a Y4M file (not a camera format).
    Y4m,
}

impl SourceFormat {
    /// Every format, in the order `auto` prefers them for RGB output (no loss first, then the
    /// cheapest to convert).
    pub const ALL: [SourceFormat; 6] = [
        SourceFormat::Rgb24,
        SourceFormat::Bgr24,
        SourceFormat::Yuyv,
        SourceFormat::Mjpeg,
        SourceFormat::Grey,
        SourceFormat::Y4m,
    ];

    /// The V4L2 FourCC code (little-endian).
    pub const fn fourcc(self) -> [u8; 4] {
        match self {
            SourceFormat::Rgb24 => *b"RGB3",
            SourceFormat::Bgr24 => *b"BGR3",
            SourceFormat::Grey => *b"GREY",
            SourceFormat::Yuyv => *b"YUYV",
            SourceFormat::Mjpeg => *b"MJPG",
            SourceFormat::Y4m => *b"Y4M ",
        }
    }

    /// The format with this FourCC, if known.
    pub fn from_fourcc(code: [u8; 4]) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.fourcc() == code)
    }

    /// Configuration-file name (`rgb24`, `bgr24`, `grey`, `yuyv`, `mjpeg`).
    pub const fn name(self) -> &'static str {
        match self {
            SourceFormat::Rgb24 => "rgb24",
            SourceFormat::Bgr24 => "bgr24",
            SourceFormat::Grey => "grey",
            SourceFormat::Yuyv => "yuyv",
            SourceFormat::Mjpeg => "mjpeg",
            SourceFormat::Y4m => "y4m",
        }
    }

    /// The format with a configuration-file name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// Camera formats in the order `auto` tries them for `output`.
    pub fn preference(output: PixelFormat) -> [SourceFormat; 5] {
        match output {
            PixelFormat::Rgb24 => [
                SourceFormat::Rgb24,
                SourceFormat::Bgr24,
                SourceFormat::Yuyv,
                SourceFormat::Mjpeg,
                SourceFormat::Grey,
            ],
            PixelFormat::Grey8 => [
                SourceFormat::Grey,
                SourceFormat::Yuyv,
                SourceFormat::Rgb24,
                SourceFormat::Bgr24,
                SourceFormat::Mjpeg,
            ],
        }
    }

    /// Bytes per pixel of a packed row (`None` for compressed formats).
    pub const fn bytes_per_pixel(self) -> Option<u32> {
        match self {
            SourceFormat::Rgb24 | SourceFormat::Bgr24 => Some(3),
            SourceFormat::Grey => Some(1),
            SourceFormat::Yuyv => Some(2),
            SourceFormat::Mjpeg | SourceFormat::Y4m => None,
        }
    }
}

/// Chroma layout of planar YUV (Y4M `C` tag).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Chroma {
    /// 4:2:0, chroma planes of `ceil(w/2) × ceil(h/2)`.
    C420,
    /// 4:2:2, chroma planes of `ceil(w/2) × h`.
    C422,
    /// 4:4:4, chroma planes of `w × h`.
    C444,
    /// Luma only.
    Mono,
}

impl Chroma {
    /// Size of one chroma plane for a `w × h` frame.
    pub const fn plane_size(self, w: u32, h: u32) -> (u32, u32) {
        match self {
            Chroma::C420 => (w.div_ceil(2), h.div_ceil(2)),
            Chroma::C422 => (w.div_ceil(2), h),
            Chroma::C444 => (w, h),
            Chroma::Mono => (0, 0),
        }
    }

    /// Bytes of one frame (all planes).
    pub const fn frame_len(self, w: u32, h: u32) -> usize {
        let (cw, ch) = self.plane_size(w, h);
        w as usize * h as usize + 2 * cw as usize * ch as usize
    }
}

/// Why a frame could not be converted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConvertError {
    /// The buffer is smaller than the frame it should hold.
    #[error("{what}: {got} bytes, need {need}")]
    Short {
        /// What was being read.
        what: &'static str,
        /// Bytes present.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
    /// A compressed frame did not decode.
    #[error("decoding {what}: {message}")]
    Decode {
        /// Which decoder.
        what: &'static str,
        /// The decoder's message.
        message: String,
    },
    /// The frame is larger than any sensor fovea serves (checked before allocating for it).
    #[error(
        "{what} frame is {width}x{height}, larger than the largest sensor ({}x{})",
        fovea_scene::MAX_SENSOR_WIDTH,
        fovea_scene::MAX_SENSOR_HEIGHT
    )]
    TooLarge {
        /// Which decoder.
        what: &'static str,
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
    },
    /// The frame's size differs from the stream's.
    #[error("frame is {got_w}x{got_h}, the stream is {want_w}x{want_h}")]
    Size {
        /// Frame width.
        got_w: u32,
        /// Frame height.
        got_h: u32,
        /// Stream width.
        want_w: u32,
        /// Stream height.
        want_h: u32,
    },
}

/// Refuses a frame larger than the largest sensor before anything is allocated for it (a
/// damaged header can announce gigapixels).
///
/// # Errors
/// [`ConvertError::TooLarge`].
pub fn check_size(what: &'static str, width: u32, height: u32) -> Result<(), ConvertError> {
    if width > fovea_scene::MAX_SENSOR_WIDTH || height > fovea_scene::MAX_SENSOR_HEIGHT {
        return Err(ConvertError::TooLarge { what, width, height });
    }
    Ok(())
}

/// One full-resolution frame, packed (stride = width × bytes per pixel), owned by the driver
/// and reused frame after frame (it is allocated once per stream size).
#[derive(Debug, Clone)]
pub struct FrameStore {
    data: Vec<u8>,
    width: u32,
    height: u32,
    format: PixelFormat,
}

// BT.601 limited range, 8-bit fixed point (×256): R = 1.164(Y-16) + 1.596(V-128), ...
#[inline]
fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let c = (i32::from(y) - 16) * 298;
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    let clamp = |x: i32| ((x + 128) >> 8).clamp(0, 255) as u8;
    [clamp(c + 409 * e), clamp(c - 100 * d - 208 * e), clamp(c + 516 * d)]
}

/// Luma (BT.601 weights, ×256) of an RGB pixel.
#[inline]
fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((77 * u32::from(r) + 150 * u32::from(g) + 29 * u32::from(b) + 128) >> 8) as u8
}

impl FrameStore {
    /// An empty store producing `format` (RGB24 or GREY8).
    pub fn new(format: PixelFormat) -> Self {
        Self { data: Vec::new(), width: 0, height: 0, format }
    }

    /// Output format.
    pub const fn format(&self) -> PixelFormat {
        self.format
    }

    /// Sets the output format (the next load converts to it).
    pub fn set_format(&mut self, format: PixelFormat) {
        self.format = format;
    }

    /// Width of the stored frame.
    pub const fn width(&self) -> u32 {
        self.width
    }

    /// Height of the stored frame.
    pub const fn height(&self) -> u32 {
        self.height
    }

    /// The packed pixels.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    fn prepare(&mut self, width: u32, height: u32) -> &mut [u8] {
        let len = width as usize * height as usize * self.format.bytes_per_pixel() as usize;
        // Resizing to the same length neither allocates nor clears.
        self.data.resize(len, 0);
        self.width = width;
        self.height = height;
        &mut self.data
    }

    /// Converts a packed or compressed frame. `stride` is bytes per row (0: packed; ignored
    /// for MJPEG).
    ///
    /// # Errors
    /// [`ConvertError`] when the buffer is short, the JPEG is damaged, or a JPEG's size differs
    /// from `width × height`.
    pub fn load(
        &mut self,
        src: &[u8],
        width: u32,
        height: u32,
        stride: usize,
        format: SourceFormat,
    ) -> Result<(), ConvertError> {
        match format {
            SourceFormat::Mjpeg => return self.load_jpeg(src, Some((width, height))),
            SourceFormat::Y4m => return self.load_yuv(src, width, height, Chroma::C420),
            _ => {}
        }
        let bpp = format.bytes_per_pixel().unwrap_or(1) as usize;
        let (w, h) = (width as usize, height as usize);
        let stride = if stride == 0 { w * bpp } else { stride };
        let need = if h == 0 { 0 } else { stride * (h - 1) + w * bpp };
        if src.len() < need || stride < w * bpp {
            return Err(ConvertError::Short { what: format.name(), got: src.len(), need });
        }
        let out_format = self.format;
        let out = self.prepare(width, height);
        let obpp = out_format.bytes_per_pixel() as usize;
        for (row, dst) in out.chunks_exact_mut(w * obpp).enumerate().take(h) {
            let s = &src[row * stride..row * stride + w * bpp];
            match (format, out_format) {
                (SourceFormat::Rgb24, PixelFormat::Rgb24)
                | (SourceFormat::Grey, PixelFormat::Grey8) => {
                    dst.copy_from_slice(s);
                }
                (SourceFormat::Bgr24, PixelFormat::Rgb24) => {
                    for (d, p) in dst.chunks_exact_mut(3).zip(s.chunks_exact(3)) {
                        d.copy_from_slice(&[p[2], p[1], p[0]]);
                    }
                }
                (SourceFormat::Rgb24, PixelFormat::Grey8) => {
                    for (d, p) in dst.iter_mut().zip(s.chunks_exact(3)) {
                        *d = luma(p[0], p[1], p[2]);
                    }
                }
                (SourceFormat::Bgr24, PixelFormat::Grey8) => {
                    for (d, p) in dst.iter_mut().zip(s.chunks_exact(3)) {
                        *d = luma(p[2], p[1], p[0]);
                    }
                }
                (SourceFormat::Grey, PixelFormat::Rgb24) => {
                    for (d, &g) in dst.chunks_exact_mut(3).zip(s) {
                        d.copy_from_slice(&[g, g, g]);
                    }
                }
                (SourceFormat::Yuyv, PixelFormat::Rgb24) => {
                    // Two pixels share one U and one V; an odd last column reuses the pair.
                    for (x, d) in dst.chunks_exact_mut(3).enumerate() {
                        let pair = (x / 2) * 4;
                        let y = s[x * 2];
                        let (u, v) = if pair + 3 < s.len() {
                            (s[pair + 1], s[pair + 3])
                        } else {
                            (128, 128)
                        };
                        d.copy_from_slice(&yuv_to_rgb(y, u, v));
                    }
                }
                (SourceFormat::Yuyv, PixelFormat::Grey8) => {
                    for (x, d) in dst.iter_mut().enumerate() {
                        *d = s[x * 2];
                    }
                }
                // Decoded by `load_jpeg` / `load_yuv` above.
                (SourceFormat::Mjpeg | SourceFormat::Y4m, _) => {}
            }
        }
        Ok(())
    }

    /// Decodes one JPEG (a MJPEG frame or a JPEG file). With `expect`, a frame of another size
    /// is an error.
    ///
    /// # Errors
    /// [`ConvertError::Decode`] or [`ConvertError::Size`].
    pub fn load_jpeg(
        &mut self,
        src: &[u8],
        expect: Option<(u32, u32)>,
    ) -> Result<(), ConvertError> {
        use zune_jpeg::zune_core::bytestream::ZCursor;
        use zune_jpeg::zune_core::colorspace::ColorSpace;
        use zune_jpeg::zune_core::options::DecoderOptions;
        let colorspace = match self.format {
            PixelFormat::Rgb24 => ColorSpace::RGB,
            PixelFormat::Grey8 => ColorSpace::Luma,
        };
        let options = DecoderOptions::default().jpeg_set_out_colorspace(colorspace);
        let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(src), options);
        let err = |e: zune_jpeg::errors::DecodeErrors| ConvertError::Decode {
            what: "JPEG",
            message: e.to_string(),
        };
        decoder.decode_headers().map_err(err)?;
        let info = decoder.info().ok_or_else(|| ConvertError::Decode {
            what: "JPEG",
            message: "no frame header".into(),
        })?;
        let (w, h) = (u32::from(info.width), u32::from(info.height));
        check_size("JPEG", w, h)?;
        if let Some((want_w, want_h)) = expect
            && (w, h) != (want_w, want_h)
        {
            return Err(ConvertError::Size { got_w: w, got_h: h, want_w, want_h });
        }
        let out = self.prepare(w, h);
        decoder.decode_into(out).map_err(err)
    }

    /// Converts planar YUV (Y4M).
    ///
    /// # Errors
    /// [`ConvertError::Short`] when `planes` is smaller than one frame.
    pub fn load_yuv(
        &mut self,
        planes: &[u8],
        width: u32,
        height: u32,
        chroma: Chroma,
    ) -> Result<(), ConvertError> {
        let need = chroma.frame_len(width, height);
        if planes.len() < need {
            return Err(ConvertError::Short { what: "Y4M frame", got: planes.len(), need });
        }
        let (w, h) = (width as usize, height as usize);
        let (cw, ch) = chroma.plane_size(width, height);
        let (cw, ch) = (cw as usize, ch as usize);
        let (luma_plane, rest) = planes.split_at(w * h);
        let (u_plane, v_plane) = rest.split_at(cw * ch);
        let out_format = self.format;
        let out = self.prepare(width, height);
        match out_format {
            PixelFormat::Grey8 => out.copy_from_slice(luma_plane),
            PixelFormat::Rgb24 => {
                for (row, dst) in out.chunks_exact_mut(w * 3).enumerate() {
                    let crow = match chroma {
                        Chroma::C420 => row / 2,
                        _ => row,
                    };
                    for (x, d) in dst.chunks_exact_mut(3).enumerate() {
                        let y = luma_plane[row * w + x];
                        let (u, v) = match chroma {
                            Chroma::Mono => (128, 128),
                            Chroma::C444 => (u_plane[crow * cw + x], v_plane[crow * cw + x]),
                            Chroma::C420 | Chroma::C422 => {
                                (u_plane[crow * cw + x / 2], v_plane[crow * cw + x / 2])
                            }
                        };
                        d.copy_from_slice(&yuv_to_rgb(y, u, v));
                    }
                }
            }
        }
        Ok(())
    }

    /// Takes a decoded RGB8/RGBA8/grey image (PNG) and converts it.
    ///
    /// # Errors
    /// [`ConvertError::Short`] when `pixels` is smaller than the image.
    pub fn load_decoded(
        &mut self,
        pixels: &[u8],
        width: u32,
        height: u32,
        channels: usize,
    ) -> Result<(), ConvertError> {
        let need = width as usize * height as usize * channels;
        if pixels.len() < need || channels == 0 || channels > 4 {
            return Err(ConvertError::Short { what: "decoded image", got: pixels.len(), need });
        }
        let out_format = self.format;
        let out = self.prepare(width, height);
        let obpp = out_format.bytes_per_pixel() as usize;
        for (d, p) in out.chunks_exact_mut(obpp).zip(pixels.chunks_exact(channels)) {
            let (r, g, b) = if channels >= 3 { (p[0], p[1], p[2]) } else { (p[0], p[0], p[0]) };
            match out_format {
                PixelFormat::Rgb24 => d.copy_from_slice(&[r, g, b]),
                PixelFormat::Grey8 => d[0] = if channels >= 3 { luma(r, g, b) } else { p[0] },
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuv_reference_colours() {
        // Limited-range black, white and the primaries' corners.
        assert_eq!(yuv_to_rgb(16, 128, 128), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(235, 128, 128), [255, 255, 255]);
        let red = yuv_to_rgb(81, 90, 240);
        assert!(red[0] > 250 && red[1] < 5 && red[2] < 5, "{red:?}");
    }

    #[test]
    fn packed_formats_convert() {
        let mut s = FrameStore::new(PixelFormat::Rgb24);
        // 2x1 BGR with a padded stride of 8.
        let src = [1, 2, 3, 4, 5, 6, 0, 0];
        s.load(&src, 2, 1, 8, SourceFormat::Bgr24).unwrap();
        assert_eq!(s.data(), &[3, 2, 1, 6, 5, 4]);
        // YUYV white/black pair.
        s.load(&[235, 128, 16, 128], 2, 1, 0, SourceFormat::Yuyv).unwrap();
        assert_eq!(s.data(), &[255, 255, 255, 0, 0, 0]);
        let mut g = FrameStore::new(PixelFormat::Grey8);
        g.load(&[235, 128, 16, 128], 2, 1, 0, SourceFormat::Yuyv).unwrap();
        assert_eq!(g.data(), &[235, 16]);
        assert!(matches!(
            s.load(&[0; 5], 2, 1, 0, SourceFormat::Rgb24),
            Err(ConvertError::Short { need: 6, .. })
        ));
    }

    #[test]
    fn planar_yuv_converts() {
        let mut s = FrameStore::new(PixelFormat::Rgb24);
        // 2x2 4:2:0, all white.
        let planes = [235, 235, 235, 235, 128, 128];
        s.load_yuv(&planes, 2, 2, Chroma::C420).unwrap();
        assert!(s.data().iter().all(|&b| b == 255));
        assert!(s.load_yuv(&planes[..5], 2, 2, Chroma::C420).is_err());
    }

    #[test]
    fn damaged_jpeg_is_an_error_not_a_panic() {
        let mut s = FrameStore::new(PixelFormat::Rgb24);
        let e = s.load(&[0xff, 0xd8, 0xff, 0x00, 1, 2, 3], 4, 4, 0, SourceFormat::Mjpeg);
        assert!(matches!(e, Err(ConvertError::Decode { .. })), "{e:?}");
    }
}
