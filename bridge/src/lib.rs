//! fovea's streams on zenoh: the key expressions and the bytes of each sample.
//!
//! A zenoh sample of `fovea/<camera>/<topic>` carries exactly the wire format of
//! `docs/wire-format.md`: for the frame topics (`ffov`, `roi`, `composite`) the 192-byte
//! `fovea.FrameHeader.v1` followed by the pixels (`stride × height` bytes); for the message
//! topics the `#[repr(C)]` message itself (`fovea.RoiPlan.v1`, `fovea.Stats.v1`, ...). The
//! sample's attachment is the type name (`fovea.FrameHeader.v1`, ...), so a receiver of
//! another wire version refuses it instead of misreading it, as iceoryx2 does locally. Byte
//! views come from `zerocopy`: no copy beyond the one into the zenoh buffer, no `unsafe`.

pub mod ros2;

use fovea_shm::wire::{DetectionsMsg, FrameHeader, RoiPlan, Stats, TracksMsg};
use fovea_shm::{CameraName, Topic, service_name};
use zerocopy::{FromBytes, Immutable, IntoBytes};

/// Bytes of a frame header on the wire.
pub const FRAME_HEADER_LEN: usize = size_of::<FrameHeader>();

/// A sample that is not what its key expression says.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CodecError {
    /// Shorter than a frame header.
    #[error("{got} bytes, shorter than a frame header ({FRAME_HEADER_LEN})")]
    Short {
        /// Bytes received.
        got: usize,
    },
    /// The pixels are not `stride × height` bytes.
    #[error("{got} pixel bytes for a {width}x{height} frame of stride {stride} ({need} expected)")]
    Pixels {
        /// Bytes received after the header.
        got: usize,
        /// Bytes the header announces.
        need: usize,
        /// Header width.
        width: u32,
        /// Header height.
        height: u32,
        /// Header stride.
        stride: u32,
    },
    /// A message of the wrong size.
    #[error("{what}: {got} bytes, not {need}")]
    Size {
        /// Type name.
        what: &'static str,
        /// Bytes received.
        got: usize,
        /// The type's size.
        need: usize,
    },
    /// A pixel format the encoding has no name for.
    #[error("pixel format {:?} has no encoding here", String::from_utf8_lossy(fourcc))]
    Format {
        /// The frame's FourCC.
        fourcc: [u8; 4],
    },
    /// A JPEG frame that cannot be encoded or decoded, or does not match its header.
    #[error("JPEG: {0}")]
    Jpeg(String),
    /// The attachment names another type (another wire version).
    #[error("type {got:?} where {want} was expected (another fovea wire version?)")]
    Type {
        /// What the sender said.
        got: String,
        /// What this build speaks.
        want: &'static str,
    },
}

/// The topics the bridge carries, in the order it opens them.
pub const TOPICS: [Topic; 7] = [
    Topic::Ffov,
    Topic::Roi,
    Topic::Composite,
    Topic::Plan,
    Topic::Stats,
    Topic::Detections,
    Topic::Tracks,
];

/// Whether `topic` carries frames (header + pixels) rather than a fixed-size message.
pub const fn is_frame(topic: Topic) -> bool {
    matches!(topic, Topic::Ffov | Topic::Roi | Topic::Composite)
}

/// The wire type name a sample of `topic` carries (its attachment).
pub const fn type_name(topic: Topic) -> &'static str {
    match topic {
        Topic::Ffov | Topic::Roi | Topic::Composite => "fovea.FrameHeader.v1",
        Topic::Plan => "fovea.RoiPlan.v1",
        Topic::Stats => "fovea.Stats.v1",
        Topic::Detections => "fovea.Detections.v1",
        Topic::Tracks => "fovea.Tracks.v1",
        Topic::Bridge => "fovea.BridgeStats.v1",
    }
}

/// The zenoh key expression of `camera`'s `topic`: the iceoryx2 service name itself,
/// `fovea/<camera>/<topic>`.
pub fn key(camera: &CameraName, topic: Topic) -> String {
    service_name(camera, topic)
}

/// The key expression that matches every topic of `camera`.
pub fn camera_keys(camera: &CameraName) -> String {
    format!("fovea/{camera}/*")
}

/// The topic a received key expression names (`None`: not one the bridge carries).
pub fn topic_of(key: &str) -> Option<Topic> {
    fovea_shm::services::parse_service_name(key).map(|(_, t)| t)
}

/// Writes a frame sample (header, then pixels) into `out`.
pub fn encode_frame(header: &FrameHeader, pixels: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.reserve(FRAME_HEADER_LEN + pixels.len());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(pixels);
}

/// The attachment of a frame whose pixels travel as JPEG (the header stays raw).
pub const JPEG_FRAME_TYPE: &str = "fovea.FrameHeader.v1+jpeg";

/// How a sample's pixels travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pixels {
    /// As in shared memory.
    Raw,
    /// JPEG-compressed (frame topics only).
    Jpeg,
}

/// Checks the attachment of a sample of `topic` and says how its pixels travel.
///
/// # Errors
/// [`CodecError::Type`] when it names another type.
pub fn check_type(topic: Topic, attachment: Option<&[u8]>) -> Result<Pixels, CodecError> {
    let want = type_name(topic);
    match attachment {
        Some(a) if a == want.as_bytes() => Ok(Pixels::Raw),
        Some(a) if is_frame(topic) && a == JPEG_FRAME_TYPE.as_bytes() => Ok(Pixels::Jpeg),
        other => Err(CodecError::Type {
            got: other.map_or_else(|| "(none)".into(), |a| String::from_utf8_lossy(a).into_owned()),
            want,
        }),
    }
}

fn jpeg_color(header: &FrameHeader) -> Result<(jpeg_encoder::ColorType, usize), CodecError> {
    match &header.pixel_format.to_le_bytes() {
        b"RGB3" => Ok((jpeg_encoder::ColorType::Rgb, 3)),
        b"GREY" => Ok((jpeg_encoder::ColorType::Luma, 1)),
        other => Err(CodecError::Jpeg(format!(
            "pixel format {} cannot be sent as JPEG",
            String::from_utf8_lossy(other)
        ))),
    }
}

/// Writes a frame sample with JPEG pixels at `quality` (1-100) into `out`: the raw header,
/// then the JPEG stream of the frame.
///
/// # Errors
/// [`CodecError::Jpeg`] for a pixel format other than RGB24/GREY8 or a frame wider or higher
/// than 65535.
pub fn encode_frame_jpeg(
    header: &FrameHeader,
    pixels: &[u8],
    quality: u8,
    out: &mut Vec<u8>,
    scratch: &mut Vec<u8>,
) -> Result<(), CodecError> {
    let (color, bpp) = jpeg_color(header)?;
    let (w, h) = (header.width as usize, header.height as usize);
    let row = w * bpp;
    let stride = header.stride as usize;
    if pixels.len() < stride * h || row > stride {
        return Err(CodecError::Pixels {
            got: pixels.len(),
            need: stride * h,
            width: header.width,
            height: header.height,
            stride: header.stride,
        });
    }
    let packed = if stride == row {
        &pixels[..row * h]
    } else {
        scratch.clear();
        for r in pixels.chunks(stride).take(h) {
            scratch.extend_from_slice(&r[..row]);
        }
        scratch.as_slice()
    };
    let (w16, h16) = (
        u16::try_from(w).map_err(|_| CodecError::Jpeg(format!("width {w} over 65535")))?,
        u16::try_from(h).map_err(|_| CodecError::Jpeg(format!("height {h} over 65535")))?,
    );
    out.clear();
    out.extend_from_slice(header.as_bytes());
    jpeg_encoder::Encoder::new(&mut *out, quality.clamp(1, 100))
        .encode(packed, w16, h16, color)
        .map_err(|e| CodecError::Jpeg(e.to_string()))
}

/// The header and raw pixels (`stride × height` bytes) of a JPEG frame sample.
///
/// # Errors
/// [`CodecError::Short`], or [`CodecError::Jpeg`] when the stream does not decode to the
/// header's size and format.
pub fn decode_frame_jpeg(bytes: &[u8]) -> Result<(FrameHeader, Vec<u8>), CodecError> {
    use zune_jpeg::zune_core::bytestream::ZCursor;
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let (header, jpeg) =
        FrameHeader::read_from_prefix(bytes).map_err(|_| CodecError::Short { got: bytes.len() })?;
    let (_, bpp) = jpeg_color(&header)?;
    let colorspace = if bpp == 3 { ColorSpace::RGB } else { ColorSpace::Luma };
    let options = DecoderOptions::default().jpeg_set_out_colorspace(colorspace);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(jpeg), options);
    let packed = decoder.decode().map_err(|e| CodecError::Jpeg(e.to_string()))?;
    let (w, h, stride) = (header.width as usize, header.height as usize, header.stride as usize);
    let row = w * bpp;
    if packed.len() != row * h || row > stride {
        return Err(CodecError::Jpeg(format!(
            "decoded {} bytes for a {w}x{h} frame of {bpp} bytes a pixel",
            packed.len()
        )));
    }
    if stride == row {
        return Ok((header, packed));
    }
    let mut out = vec![0u8; stride * h];
    for (dst, src) in out.chunks_exact_mut(stride).zip(packed.chunks_exact(row)) {
        dst[..row].copy_from_slice(src);
    }
    Ok((header, out))
}

/// Splits a frame sample into its header and pixels, checking that the pixels are exactly
/// what the header announces.
///
/// # Errors
/// [`CodecError::Short`] or [`CodecError::Pixels`].
pub fn decode_frame(bytes: &[u8]) -> Result<(FrameHeader, &[u8]), CodecError> {
    let (header, pixels) =
        FrameHeader::read_from_prefix(bytes).map_err(|_| CodecError::Short { got: bytes.len() })?;
    let need = header.stride as usize * header.height as usize;
    if pixels.len() != need || (header.width as usize) > header.stride as usize {
        return Err(CodecError::Pixels {
            got: pixels.len(),
            need,
            width: header.width,
            height: header.height,
            stride: header.stride,
        });
    }
    Ok((header, pixels))
}

/// The bytes of a message.
pub fn encode_message<T: IntoBytes + Immutable>(message: &T) -> &[u8] {
    message.as_bytes()
}

/// A message from its bytes.
///
/// # Errors
/// [`CodecError::Size`] when the bytes are not exactly one `T`.
pub fn decode_message<T: FromBytes>(bytes: &[u8], what: &'static str) -> Result<T, CodecError> {
    T::read_from_bytes(bytes).map_err(|_| CodecError::Size {
        what,
        got: bytes.len(),
        need: size_of::<T>(),
    })
}

/// A decoded sample of one of the message topics.
#[derive(Debug, Clone)]
pub enum Message {
    /// `fovea/<camera>/plan`.
    Plan(Box<RoiPlan>),
    /// `fovea/<camera>/stats`.
    Stats(Box<Stats>),
    /// `fovea/<camera>/detections`.
    Detections(Box<DetectionsMsg>),
    /// `fovea/<camera>/tracks`.
    Tracks(Box<TracksMsg>),
}

/// Decodes a sample of a message topic (`None` for a frame topic).
///
/// # Errors
/// [`CodecError::Size`].
pub fn decode(topic: Topic, bytes: &[u8]) -> Result<Option<Message>, CodecError> {
    let name = type_name(topic);
    Ok(Some(match topic {
        Topic::Plan => Message::Plan(Box::new(decode_message(bytes, name)?)),
        Topic::Stats => Message::Stats(Box::new(decode_message(bytes, name)?)),
        Topic::Detections => Message::Detections(Box::new(decode_message(bytes, name)?)),
        Topic::Tracks => Message::Tracks(Box::new(decode_message(bytes, name)?)),
        // Frames are decoded by decode_frame; a bridge's own statistics stay on its host.
        Topic::Ffov | Topic::Roi | Topic::Composite | Topic::Bridge => return Ok(None),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use fovea_shm::wire::WireRect;

    #[test]
    fn frames_round_trip_and_wrong_sizes_are_refused() {
        let h = FrameHeader {
            sequence: 17_976_000_000_042,
            width: 4,
            height: 2,
            stride: 12,
            roi: WireRect { x: 1, y: 2, width: 3, height: 4 },
            run_id: 9,
            publish_index: 3,
            ..FrameHeader::default()
        };
        let pixels: Vec<u8> = (0..24).collect();
        let mut out = Vec::new();
        encode_frame(&h, &pixels, &mut out);
        assert_eq!(out.len(), 192 + 24);
        let (back, px) = decode_frame(&out).unwrap();
        assert_eq!((back, px), (h, pixels.as_slice()));
        assert_eq!(decode_frame(&out[..100]), Err(CodecError::Short { got: 100 }));
        assert!(matches!(decode_frame(&out[..out.len() - 1]), Err(CodecError::Pixels { .. })));
        out.push(0);
        assert!(matches!(decode_frame(&out), Err(CodecError::Pixels { .. })));
    }

    #[test]
    fn jpeg_frames_keep_their_header_and_come_back_close() {
        // A smooth 64x48 RGB gradient with a padded stride.
        let (w, h, stride) = (64u32, 48u32, 64 * 3 + 8);
        let mut pixels = vec![0u8; stride as usize * h as usize];
        for y in 0..h as usize {
            for x in 0..w as usize {
                let p = y * stride as usize + x * 3;
                pixels[p..p + 3].copy_from_slice(&[(x * 4) as u8, (y * 5) as u8, 128]);
            }
        }
        let header = FrameHeader {
            width: w,
            height: h,
            stride,
            pixel_format: u32::from_le_bytes(*b"RGB3"),
            sequence: 5,
            ..FrameHeader::default()
        };
        let (mut out, mut scratch) = (Vec::new(), Vec::new());
        encode_frame_jpeg(&header, &pixels, 90, &mut out, &mut scratch).unwrap();
        assert!(out.len() < pixels.len() / 3, "{} bytes", out.len());
        let (back, px) = decode_frame_jpeg(&out).unwrap();
        assert_eq!(back, header);
        assert_eq!(px.len(), pixels.len());
        let mut se = 0.0f64;
        for y in 0..h as usize {
            for x in 0..(w * 3) as usize {
                let i = y * stride as usize + x;
                se += (f64::from(px[i]) - f64::from(pixels[i])).powi(2);
            }
        }
        let psnr = 10.0 * (255.0f64.powi(2) / (se / f64::from(w * h * 3))).log10();
        assert!(psnr > 35.0, "PSNR {psnr:.1} dB");
        assert_eq!(check_type(Topic::Roi, Some(JPEG_FRAME_TYPE.as_bytes())), Ok(Pixels::Jpeg));
        assert!(check_type(Topic::Stats, Some(JPEG_FRAME_TYPE.as_bytes())).is_err());
        // A format JPEG cannot carry is refused, not mangled.
        let odd = FrameHeader { pixel_format: u32::from_le_bytes(*b"YUYV"), ..header };
        assert!(encode_frame_jpeg(&odd, &pixels, 90, &mut out, &mut scratch).is_err());
    }

    #[test]
    fn messages_round_trip_and_types_are_checked() {
        let s = Stats { frames: [5, 6], run_id: 77, corrupt: 3, ..Stats::default() };
        let bytes = encode_message(&s).to_vec();
        assert_eq!(bytes.len(), 168);
        let Some(Message::Stats(back)) = decode(Topic::Stats, &bytes).unwrap() else { panic!() };
        assert_eq!(*back, s);
        assert!(matches!(decode(Topic::Plan, &bytes), Err(CodecError::Size { need: 8256, .. })));
        assert!(decode(Topic::Roi, &bytes).unwrap().is_none());
        assert_eq!(check_type(Topic::Stats, Some(b"fovea.Stats.v1")), Ok(Pixels::Raw));
        assert!(check_type(Topic::Stats, Some(b"fovea.Stats.v2")).is_err());
        assert!(check_type(Topic::Ffov, None).is_err());
    }

    #[test]
    fn keys_are_the_service_names() {
        let cam = CameraName::new("mock0").unwrap();
        assert_eq!(key(&cam, Topic::Roi), "fovea/mock0/roi");
        assert_eq!(topic_of("fovea/mock0/composite"), Some(Topic::Composite));
        assert_eq!(topic_of("fovea/mock0/other"), None);
        assert_eq!(camera_keys(&cam), "fovea/mock0/*");
        assert!(TOPICS.iter().all(|&t| topic_of(&key(&cam, t)) == Some(t)));
    }
}
