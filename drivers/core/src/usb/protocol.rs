//! The fovea vendor USB protocol, version 1: byte layouts and their encoders and decoders.
//!
//! `docs/usb-protocol.md` is the normative description; this module is its implementation and
//! is shared by the host side ([`UsbSensor`](super::UsbSensor)) and the device side
//! ([`DeviceCore`](super::DeviceCore)). Everything is little-endian. Decoders never panic: every
//! malformed input is a [`ProtocolError`].

use fovea_scene::PixelRect;

use crate::sensor::{PixelFormat, RoiTarget, StreamKind};

/// Protocol version carried in every message.
pub const PROTOCOL_VERSION: u16 = 1;

/// Default USB vendor id: pid.codes, the open-source vendor id.
pub const DEFAULT_VID: u16 = 0x1209;
/// Default USB product id: pid.codes test id 0x0001 (for private testing).
pub const DEFAULT_PID: u16 = 0x0001;
/// Interface number of the fovea function.
pub const INTERFACE: u8 = 0;
/// Bulk IN endpoint carrying frames.
pub const BULK_IN_EP: u8 = 0x81;

/// `bmRequestType` for vendor requests to the interface, device-to-host.
pub const REQUEST_TYPE_IN: u8 = 0xC1;
/// `bmRequestType` for vendor requests to the interface, host-to-device.
pub const REQUEST_TYPE_OUT: u8 = 0x41;

/// Vendor control requests (`bRequest`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Request {
    /// IN: [`DeviceInfo`].
    GetInfo = 0x01,
    /// OUT: [`StreamSetup`].
    SetStreams = 0x02,
    /// IN: the applied [`StreamSetup`].
    GetStreams = 0x03,
    /// OUT: [`PlanMessage`].
    SetPlan = 0x04,
    /// OUT, no data: start streaming.
    Start = 0x05,
    /// OUT, no data: stop streaming.
    Stop = 0x06,
    /// IN: [`DeviceStatus`].
    GetStatus = 0x07,
}

impl Request {
    /// The request with code `code`.
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0x01 => Request::GetInfo,
            0x02 => Request::SetStreams,
            0x03 => Request::GetStreams,
            0x04 => Request::SetPlan,
            0x05 => Request::Start,
            0x06 => Request::Stop,
            0x07 => Request::GetStatus,
            _ => return None,
        })
    }
}

/// Why bytes could not be decoded (or a value not encoded).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ProtocolError {
    /// Fewer bytes than the message needs.
    #[error("{what}: truncated, {got} of {need} bytes")]
    Truncated {
        /// Message.
        what: &'static str,
        /// Bytes received.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
    /// The message does not start with its magic number.
    #[error("{what}: bad magic 0x{got:08x}")]
    BadMagic {
        /// Message.
        what: &'static str,
        /// What was found.
        got: u32,
    },
    /// Unsupported protocol version.
    #[error("{what}: unsupported protocol version {got} (this host speaks {PROTOCOL_VERSION})")]
    Version {
        /// Message.
        what: &'static str,
        /// Version found.
        got: u16,
    },
    /// The frame header's own CRC does not match.
    #[error("frame header CRC mismatch (header says 0x{expected:08x}, bytes give 0x{actual:08x})")]
    HeaderCrc {
        /// CRC in the header.
        expected: u32,
        /// CRC of the bytes.
        actual: u32,
    },
    /// The payload CRC does not match.
    #[error(
        "frame payload CRC mismatch (header says 0x{expected:08x}, payload gives 0x{actual:08x})"
    )]
    PayloadCrc {
        /// CRC in the header.
        expected: u32,
        /// CRC of the payload.
        actual: u32,
    },
    /// A length larger than allowed.
    #[error("{what}: length {len} exceeds the maximum {max}")]
    Oversize {
        /// Message.
        what: &'static str,
        /// Length found.
        len: usize,
        /// Largest allowed.
        max: usize,
    },
    /// A frame whose payload length does not match its size and format.
    #[error(
        "{stream:?} frame: payload {got} bytes, but {width}x{height} {format:?} needs {expected}"
    )]
    LengthMismatch {
        /// Stream.
        stream: StreamKind,
        /// Payload length in the header.
        got: usize,
        /// Length implied by size and format.
        expected: usize,
        /// Width in the header.
        width: u32,
        /// Height in the header.
        height: u32,
        /// Format in the header.
        format: PixelFormat,
    },
    /// A field with a value outside its range.
    #[error("{what}: invalid value {value}")]
    BadField {
        /// Field.
        what: &'static str,
        /// Value found.
        value: u64,
    },
    /// A plan whose targets are not strictly increasing or too far apart.
    #[error("plan targets must be strictly increasing and within 2^32 frames of the first")]
    PlanOrder,
}

fn need(what: &'static str, buf: &[u8], n: usize) -> Result<(), ProtocolError> {
    if buf.len() < n {
        Err(ProtocolError::Truncated { what, got: buf.len(), need: n })
    } else {
        Ok(())
    }
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}
fn put_u16(b: &mut [u8], at: usize, v: u16) {
    b[at..at + 2].copy_from_slice(&v.to_le_bytes());
}
fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}
fn put_u64(b: &mut [u8], at: usize, v: u64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

fn check_magic_version(what: &'static str, b: &[u8], magic: u32) -> Result<(), ProtocolError> {
    let got = u32_at(b, 0);
    if got != magic {
        return Err(ProtocolError::BadMagic { what, got });
    }
    let v = u16_at(b, 4);
    if v != PROTOCOL_VERSION {
        return Err(ProtocolError::Version { what, got: v });
    }
    Ok(())
}

/// Protocol code of a pixel format.
pub const fn format_code(f: PixelFormat) -> u8 {
    match f {
        PixelFormat::Rgb24 => 1,
        PixelFormat::Grey8 => 2,
    }
}

/// Pixel format of a protocol code.
pub fn format_from_code(code: u8) -> Option<PixelFormat> {
    PixelFormat::ALL.into_iter().find(|f| format_code(*f) == code)
}

/// Protocol code of a stream.
pub const fn stream_code(s: StreamKind) -> u8 {
    match s {
        StreamKind::Ffov => 1,
        StreamKind::Roi => 2,
    }
}

/// Stream of a protocol code.
pub fn stream_from_code(code: u8) -> Option<StreamKind> {
    StreamKind::ALL.into_iter().find(|s| stream_code(*s) == code)
}

fn str_field(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

fn put_str(b: &mut [u8], s: &str) {
    let n = s.len().min(b.len() - 1);
    b[..n].copy_from_slice(&s.as_bytes()[..n]);
    b[n..].fill(0);
}

/// `GET_INFO` reply: what the device is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    /// Sensor width in pixels.
    pub sensor_width: u32,
    /// Sensor height in pixels.
    pub sensor_height: u32,
    /// Highest frame rate in millihertz (30 fps = 30000).
    pub max_fps_milli: u32,
    /// Supported formats: bit `code - 1` set for each [`format_code`].
    pub formats: u32,
    /// Most plan entries one `SET_PLAN` may carry.
    pub max_plan_entries: u16,
    /// Largest frame payload the device will ever send.
    pub max_payload: u32,
    /// Model string (≤ 31 bytes).
    pub model: String,
    /// Serial number (≤ 31 bytes).
    pub serial: String,
}

impl DeviceInfo {
    /// Magic: `b"FVDI"`.
    pub const MAGIC: u32 = u32::from_le_bytes(*b"FVDI");
    /// Encoded size.
    pub const LEN: usize = 96;

    /// Encodes into `LEN` bytes.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut b = [0u8; Self::LEN];
        put_u32(&mut b, 0, Self::MAGIC);
        put_u16(&mut b, 4, PROTOCOL_VERSION);
        put_u16(&mut b, 6, Self::LEN as u16);
        put_u32(&mut b, 8, self.sensor_width);
        put_u32(&mut b, 12, self.sensor_height);
        put_u32(&mut b, 16, self.max_fps_milli);
        put_u32(&mut b, 20, self.formats);
        put_u16(&mut b, 24, self.max_plan_entries);
        put_u32(&mut b, 28, self.max_payload);
        put_str(&mut b[32..64], &self.model);
        put_str(&mut b[64..96], &self.serial);
        b
    }

    /// Decodes.
    ///
    /// # Errors
    /// [`ProtocolError`] for short input, bad magic/version, or an empty sensor.
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        const WHAT: &str = "device info";
        need(WHAT, b, Self::LEN)?;
        check_magic_version(WHAT, b, Self::MAGIC)?;
        let info = Self {
            sensor_width: u32_at(b, 8),
            sensor_height: u32_at(b, 12),
            max_fps_milli: u32_at(b, 16),
            formats: u32_at(b, 20),
            max_plan_entries: u16_at(b, 24),
            max_payload: u32_at(b, 28),
            model: str_field(&b[32..64]),
            serial: str_field(&b[64..96]),
        };
        if info.sensor_width == 0 || info.sensor_height == 0 {
            return Err(ProtocolError::BadField { what: "sensor size", value: 0 });
        }
        if info.max_fps_milli == 0 {
            return Err(ProtocolError::BadField { what: "max fps", value: 0 });
        }
        Ok(info)
    }

    /// The supported formats as a list.
    pub fn format_list(&self) -> Vec<PixelFormat> {
        PixelFormat::ALL
            .into_iter()
            .filter(|f| self.formats & (1 << (format_code(*f) - 1)) != 0)
            .collect()
    }
}

/// `SET_STREAMS` / `GET_STREAMS`: the stream configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamSetup {
    /// FFoV output width.
    pub ffov_width: u32,
    /// FFoV output height.
    pub ffov_height: u32,
    /// ROI window width, sensor pixels.
    pub roi_width: u32,
    /// ROI window height, sensor pixels.
    pub roi_height: u32,
    /// ROI output width.
    pub roi_output_width: u32,
    /// ROI output height.
    pub roi_output_height: u32,
    /// Frame rate, millihertz.
    pub fps_milli: u32,
    /// Pixel format.
    pub format: PixelFormat,
    /// The ROI is read only in frames whose sequence is a multiple of this (0 and 1: every
    /// frame). With a whole-sensor ROI and no FFoV this is the temporal-downsampling baseline.
    pub roi_period: u8,
}

impl StreamSetup {
    /// Whether the FFoV stream is on (its size is not zero).
    pub fn ffov_enabled(&self) -> bool {
        self.ffov_width != 0
    }

    /// Whether the ROI stream is on.
    pub fn roi_enabled(&self) -> bool {
        self.roi_width != 0
    }

    /// Whether frame `sequence` has an ROI.
    pub fn roi_in(&self, sequence: u64) -> bool {
        self.roi_enabled()
            && (self.roi_period <= 1 || sequence.is_multiple_of(u64::from(self.roi_period)))
    }

    /// Magic: `b"FVSS"`.
    pub const MAGIC: u32 = u32::from_le_bytes(*b"FVSS");
    /// Encoded size.
    pub const LEN: usize = 40;

    /// Encodes into `LEN` bytes.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut b = [0u8; Self::LEN];
        put_u32(&mut b, 0, Self::MAGIC);
        put_u16(&mut b, 4, PROTOCOL_VERSION);
        put_u16(&mut b, 6, Self::LEN as u16);
        put_u32(&mut b, 8, self.ffov_width);
        put_u32(&mut b, 12, self.ffov_height);
        put_u32(&mut b, 16, self.roi_width);
        put_u32(&mut b, 20, self.roi_height);
        put_u32(&mut b, 24, self.roi_output_width);
        put_u32(&mut b, 28, self.roi_output_height);
        put_u32(&mut b, 32, self.fps_milli);
        b[36] = format_code(self.format);
        b[37] = self.roi_period;
        b
    }

    /// Decodes.
    ///
    /// # Errors
    /// [`ProtocolError`] for short input, bad magic/version, zero sizes or an unknown format.
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        const WHAT: &str = "stream setup";
        need(WHAT, b, Self::LEN)?;
        check_magic_version(WHAT, b, Self::MAGIC)?;
        let format = format_from_code(b[36])
            .ok_or(ProtocolError::BadField { what: "pixel format", value: u64::from(b[36]) })?;
        let s = Self {
            ffov_width: u32_at(b, 8),
            ffov_height: u32_at(b, 12),
            roi_width: u32_at(b, 16),
            roi_height: u32_at(b, 20),
            roi_output_width: u32_at(b, 24),
            roi_output_height: u32_at(b, 28),
            fps_milli: u32_at(b, 32),
            format,
            roi_period: b[37],
        };
        if s.fps_milli == 0 || s.fps_milli > 1 << 20 {
            return Err(ProtocolError::BadField { what: "fps", value: u64::from(s.fps_milli) });
        }
        // A stream is off when all its sizes are zero, on when none is.
        let groups: [(&str, &[u32]); 2] = [
            ("ffov size", &[s.ffov_width, s.ffov_height]),
            ("roi size", &[s.roi_width, s.roi_height, s.roi_output_width, s.roi_output_height]),
        ];
        for (what, sizes) in groups {
            let zeros = sizes.iter().filter(|&&v| v == 0).count();
            if (zeros != 0 && zeros != sizes.len()) || sizes.iter().any(|&v| v > 1 << 20) {
                return Err(ProtocolError::BadField {
                    what,
                    value: u64::from(sizes.iter().copied().max().unwrap_or(0)),
                });
            }
        }
        if !s.ffov_enabled() && !s.roi_enabled() {
            return Err(ProtocolError::BadField { what: "streams (both off)", value: 0 });
        }
        Ok(s)
    }
}

/// `SET_PLAN`: a whole ROI plan in one request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlanMessage {
    /// Plan identifier (non-zero).
    pub plan_id: u64,
    /// Device sequence of the frame the plan was computed from.
    pub source_sequence: u64,
    /// Targets in device sequences, strictly increasing.
    pub targets: Vec<RoiTarget>,
}

impl PlanMessage {
    /// Magic: `b"FVPL"`.
    pub const MAGIC: u32 = u32::from_le_bytes(*b"FVPL");
    /// Fixed part.
    pub const HEADER_LEN: usize = 32;
    /// Bytes per target.
    pub const ENTRY_LEN: usize = 12;
    /// Most targets in one message (fits one 4096-byte control transfer).
    pub const MAX_ENTRIES: usize = 256;
    /// Largest encoded size.
    pub const MAX_LEN: usize = Self::HEADER_LEN + Self::ENTRY_LEN * Self::MAX_ENTRIES;

    /// Encoded size of this plan.
    pub fn encoded_len(&self) -> usize {
        Self::HEADER_LEN + Self::ENTRY_LEN * self.targets.len()
    }

    /// Encodes into `out` (at least [`encoded_len`](Self::encoded_len) bytes); returns the length.
    ///
    /// # Errors
    /// [`ProtocolError`] when there are too many targets, they are not strictly increasing, or a
    /// rectangle does not fit 16-bit fields.
    pub fn encode_into(&self, out: &mut [u8]) -> Result<usize, ProtocolError> {
        let n = self.targets.len();
        if n > Self::MAX_ENTRIES {
            return Err(ProtocolError::Oversize { what: "plan", len: n, max: Self::MAX_ENTRIES });
        }
        let len = self.encoded_len();
        need("plan buffer", out, len)?;
        let first = self.targets.first().map_or(0, |t| t.sequence);
        put_u32(out, 0, Self::MAGIC);
        put_u16(out, 4, PROTOCOL_VERSION);
        put_u16(out, 6, n as u16);
        put_u64(out, 8, self.plan_id);
        put_u64(out, 16, self.source_sequence);
        put_u64(out, 24, first);
        let mut prev: Option<u64> = None;
        for (i, t) in self.targets.iter().enumerate() {
            if prev.is_some_and(|p| t.sequence <= p) {
                return Err(ProtocolError::PlanOrder);
            }
            prev = Some(t.sequence);
            let offset = u32::try_from(t.sequence - first).map_err(|_| ProtocolError::PlanOrder)?;
            let at = Self::HEADER_LEN + i * Self::ENTRY_LEN;
            put_u32(out, at, offset);
            for (k, v) in [t.rect.x, t.rect.y, t.rect.width, t.rect.height].into_iter().enumerate()
            {
                let v = u16::try_from(v).map_err(|_| ProtocolError::BadField {
                    what: "plan rectangle",
                    value: u64::from(v),
                })?;
                put_u16(out, at + 4 + 2 * k, v);
            }
        }
        Ok(len)
    }

    /// Decodes.
    ///
    /// # Errors
    /// [`ProtocolError`] for short or oversize input, bad magic/version, a zero plan id or
    /// targets out of order.
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        const WHAT: &str = "plan";
        need(WHAT, b, Self::HEADER_LEN)?;
        check_magic_version(WHAT, b, Self::MAGIC)?;
        let n = u16_at(b, 6) as usize;
        if n > Self::MAX_ENTRIES {
            return Err(ProtocolError::Oversize { what: WHAT, len: n, max: Self::MAX_ENTRIES });
        }
        need(WHAT, b, Self::HEADER_LEN + n * Self::ENTRY_LEN)?;
        let plan_id = u64_at(b, 8);
        if plan_id == 0 {
            return Err(ProtocolError::BadField { what: "plan id", value: 0 });
        }
        let source_sequence = u64_at(b, 16);
        let first = u64_at(b, 24);
        let mut targets = Vec::with_capacity(n);
        let mut prev: Option<u32> = None;
        for i in 0..n {
            let at = Self::HEADER_LEN + i * Self::ENTRY_LEN;
            let offset = u32_at(b, at);
            if prev.is_some_and(|p| offset <= p) {
                return Err(ProtocolError::PlanOrder);
            }
            prev = Some(offset);
            let rect = PixelRect::new(
                u32::from(u16_at(b, at + 4)),
                u32::from(u16_at(b, at + 6)),
                u32::from(u16_at(b, at + 8)),
                u32::from(u16_at(b, at + 10)),
            );
            let sequence = first.checked_add(u64::from(offset)).ok_or(ProtocolError::PlanOrder)?;
            targets.push(RoiTarget { sequence, rect });
        }
        Ok(Self { plan_id, source_sequence, targets })
    }
}

/// `GET_STATUS` reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeviceStatus {
    /// Whether the device is streaming.
    pub streaming: bool,
    /// Device sequence of the next frame it will capture.
    pub next_sequence: u64,
    /// Device clock (ns) when the reply was made.
    pub device_time_ns: u64,
    /// Frames the device dropped because the host did not read in time.
    pub dropped: u64,
    /// Plan entries that arrived after their frame had been captured.
    pub late_entries: u64,
    /// Frames sent.
    pub frames_sent: u64,
}

impl DeviceStatus {
    /// Magic: `b"FVST"`.
    pub const MAGIC: u32 = u32::from_le_bytes(*b"FVST");
    /// Encoded size.
    pub const LEN: usize = 48;

    /// Encodes into `LEN` bytes.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut b = [0u8; Self::LEN];
        put_u32(&mut b, 0, Self::MAGIC);
        put_u16(&mut b, 4, PROTOCOL_VERSION);
        put_u16(&mut b, 6, u16::from(self.streaming));
        put_u64(&mut b, 8, self.next_sequence);
        put_u64(&mut b, 16, self.device_time_ns);
        put_u64(&mut b, 24, self.dropped);
        put_u64(&mut b, 32, self.late_entries);
        put_u64(&mut b, 40, self.frames_sent);
        b
    }

    /// Decodes.
    ///
    /// # Errors
    /// [`ProtocolError`] for short input or bad magic/version.
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        const WHAT: &str = "device status";
        need(WHAT, b, Self::LEN)?;
        check_magic_version(WHAT, b, Self::MAGIC)?;
        Ok(Self {
            streaming: u16_at(b, 6) != 0,
            next_sequence: u64_at(b, 8),
            device_time_ns: u64_at(b, 16),
            dropped: u64_at(b, 24),
            late_entries: u64_at(b, 32),
            frames_sent: u64_at(b, 40),
        })
    }
}

/// The header that precedes every frame payload on the bulk IN endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameHeader {
    /// Stream.
    pub stream: StreamKind,
    /// Pixel format.
    pub format: PixelFormat,
    /// Device flags ([`crate::flags`] bits that the device can know).
    pub flags: u16,
    /// Payload bytes that follow.
    pub payload_len: u32,
    /// Device frame sequence.
    pub sequence: u64,
    /// Capture time, device clock, ns.
    pub timestamp_ns: u64,
    /// Sensor window read out.
    pub window: PixelRect,
    /// Output width.
    pub width: u16,
    /// Output height.
    pub height: u16,
    /// Bytes per output row.
    pub stride: u32,
    /// Plan that commanded the window (0: none).
    pub plan_id: u64,
    /// CRC-32 (IEEE) of the payload.
    pub payload_crc32: u32,
}

impl FrameHeader {
    /// Magic: `b"FVFR"`.
    pub const MAGIC: u32 = u32::from_le_bytes(*b"FVFR");
    /// Encoded size.
    pub const LEN: usize = 64;

    /// Encodes into `LEN` bytes, with the header CRC in the last four.
    ///
    /// # Errors
    /// [`ProtocolError::BadField`] when the window does not fit 16-bit fields.
    pub fn encode(&self) -> Result<[u8; Self::LEN], ProtocolError> {
        let mut b = [0u8; Self::LEN];
        put_u32(&mut b, 0, Self::MAGIC);
        put_u16(&mut b, 4, PROTOCOL_VERSION);
        put_u16(&mut b, 6, Self::LEN as u16);
        b[8] = stream_code(self.stream);
        b[9] = format_code(self.format);
        put_u16(&mut b, 10, self.flags);
        put_u32(&mut b, 12, self.payload_len);
        put_u64(&mut b, 16, self.sequence);
        put_u64(&mut b, 24, self.timestamp_ns);
        let w = self.window;
        for (k, v) in [w.x, w.y, w.width, w.height].into_iter().enumerate() {
            let v = u16::try_from(v).map_err(|_| ProtocolError::BadField {
                what: "frame window",
                value: u64::from(v),
            })?;
            put_u16(&mut b, 32 + 2 * k, v);
        }
        put_u16(&mut b, 40, self.width);
        put_u16(&mut b, 42, self.height);
        put_u32(&mut b, 44, self.stride);
        put_u64(&mut b, 48, self.plan_id);
        put_u32(&mut b, 56, self.payload_crc32);
        let crc = crc32fast::hash(&b[..60]);
        put_u32(&mut b, 60, crc);
        Ok(b)
    }

    /// Decodes and checks a header, including that its payload length fits `max_payload`.
    ///
    /// # Errors
    /// [`ProtocolError`] for a short buffer, bad magic/version/length, header CRC mismatch,
    /// unknown stream or format, a payload larger than `max_payload`, or a payload length that
    /// disagrees with the frame size.
    pub fn decode(b: &[u8], max_payload: usize) -> Result<Self, ProtocolError> {
        const WHAT: &str = "frame header";
        need(WHAT, b, Self::LEN)?;
        check_magic_version(WHAT, b, Self::MAGIC)?;
        let len = u16_at(b, 6) as usize;
        if len != Self::LEN {
            return Err(ProtocolError::BadField { what: "frame header length", value: len as u64 });
        }
        let expected = u32_at(b, 60);
        let actual = crc32fast::hash(&b[..60]);
        if expected != actual {
            return Err(ProtocolError::HeaderCrc { expected, actual });
        }
        let stream = stream_from_code(b[8])
            .ok_or(ProtocolError::BadField { what: "stream", value: u64::from(b[8]) })?;
        let format = format_from_code(b[9])
            .ok_or(ProtocolError::BadField { what: "pixel format", value: u64::from(b[9]) })?;
        let h = Self {
            stream,
            format,
            flags: u16_at(b, 10),
            payload_len: u32_at(b, 12),
            sequence: u64_at(b, 16),
            timestamp_ns: u64_at(b, 24),
            window: PixelRect::new(
                u32::from(u16_at(b, 32)),
                u32::from(u16_at(b, 34)),
                u32::from(u16_at(b, 36)),
                u32::from(u16_at(b, 38)),
            ),
            width: u16_at(b, 40),
            height: u16_at(b, 42),
            stride: u32_at(b, 44),
            plan_id: u64_at(b, 48),
            payload_crc32: u32_at(b, 56),
        };
        let payload = h.payload_len as usize;
        if payload > max_payload {
            return Err(ProtocolError::Oversize {
                what: "frame payload",
                len: payload,
                max: max_payload,
            });
        }
        let row = u32::from(h.width) * format.bytes_per_pixel();
        let implied = h.stride as usize * usize::from(h.height);
        if h.width == 0 || h.height == 0 || h.stride < row || implied != payload {
            return Err(ProtocolError::LengthMismatch {
                stream,
                got: payload,
                expected: row as usize * usize::from(h.height),
                width: u32::from(h.width),
                height: u32::from(h.height),
                format,
            });
        }
        Ok(h)
    }

    /// Checks a received payload against the header's CRC.
    ///
    /// # Errors
    /// [`ProtocolError::Truncated`] when `payload` is shorter than announced,
    /// [`ProtocolError::PayloadCrc`] when the bytes are damaged.
    pub fn check_payload(&self, payload: &[u8]) -> Result<(), ProtocolError> {
        if payload.len() != self.payload_len as usize {
            return Err(ProtocolError::Truncated {
                what: "frame payload",
                got: payload.len(),
                need: self.payload_len as usize,
            });
        }
        let actual = payload_crc32(payload);
        if actual != self.payload_crc32 {
            return Err(ProtocolError::PayloadCrc { expected: self.payload_crc32, actual });
        }
        Ok(())
    }
}

/// Payloads at least this long get their CRC computed on several threads.
const PARALLEL_CRC_BYTES: usize = 8 << 20;
/// Most threads one payload's CRC uses.
const CRC_THREADS_MAX: usize = 4;

/// The CRC-32 (IEEE) of a frame payload, as in the header's `payload_crc32`.
///
/// A 200 MP profile's 37.7 MB frame takes about 8 ms on one core, and the device and the host
/// each compute it once per frame on the capture path: payloads of 8 MiB and more are split
/// into one part per core (at most 4), hashed on scoped threads and combined, which gives the
/// same value. Smaller payloads are hashed on the calling thread, without allocating.
pub fn payload_crc32(payload: &[u8]) -> u32 {
    // The core count is looked up once (on Linux it reads the cgroup's CPU limits).
    static THREADS: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    let threads = if payload.len() < PARALLEL_CRC_BYTES {
        1
    } else {
        *THREADS.get_or_init(|| {
            std::thread::available_parallelism().map_or(1, usize::from).min(CRC_THREADS_MAX)
        })
    };
    if threads <= 1 {
        return crc32fast::hash(payload);
    }
    let part = payload.len().div_ceil(threads);
    std::thread::scope(|scope| {
        let handles: Vec<_> = payload
            .chunks(part)
            .map(|chunk| {
                scope.spawn(move || {
                    let mut h = crc32fast::Hasher::new();
                    h.update(chunk);
                    h
                })
            })
            .collect();
        let mut total = crc32fast::Hasher::new();
        for h in handles {
            // A part that panicked would have panicked on one thread too: pass it on.
            total.combine(&h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        }
        total.finalize()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payload_crc_on_threads_equals_one_pass() {
        for len in [0, 1, PARALLEL_CRC_BYTES - 1, PARALLEL_CRC_BYTES, PARALLEL_CRC_BYTES + 12_345] {
            let bytes: Vec<u8> =
                (0..len).map(|i| (i as u32).wrapping_mul(2_654_435_761).to_le_bytes()[3]).collect();
            assert_eq!(payload_crc32(&bytes), crc32fast::hash(&bytes), "length {len}");
        }
    }

    fn header(payload: &[u8]) -> FrameHeader {
        FrameHeader {
            stream: StreamKind::Roi,
            format: PixelFormat::Rgb24,
            flags: 0,
            payload_len: payload.len() as u32,
            sequence: 77,
            timestamp_ns: 123_456_789,
            window: PixelRect::new(720, 405, 480, 270),
            width: 4,
            height: 2,
            stride: 12,
            plan_id: 9,
            payload_crc32: payload_crc32(payload),
        }
    }

    #[test]
    fn frame_header_round_trip() {
        let payload = [7u8; 24];
        let h = header(&payload);
        let b = h.encode().unwrap();
        let d = FrameHeader::decode(&b, 1 << 20).unwrap();
        assert_eq!(d, h);
        d.check_payload(&payload).unwrap();
    }

    #[test]
    fn truncated_header_is_an_error() {
        let b = header(&[0; 24]).encode().unwrap();
        for n in [0, 1, 32, 63] {
            assert!(matches!(
                FrameHeader::decode(&b[..n], 1 << 20),
                Err(ProtocolError::Truncated { got, need: 64, .. }) if got == n
            ));
        }
    }

    #[test]
    fn wrong_magic_is_an_error() {
        let mut b = header(&[0; 24]).encode().unwrap();
        b[0] ^= 0xff;
        assert!(matches!(FrameHeader::decode(&b, 1 << 20), Err(ProtocolError::BadMagic { .. })));
    }

    #[test]
    fn corrupt_header_crc_is_an_error() {
        let mut b = header(&[0; 24]).encode().unwrap();
        b[20] ^= 1; // inside the sequence number
        assert!(matches!(FrameHeader::decode(&b, 1 << 20), Err(ProtocolError::HeaderCrc { .. })));
    }

    #[test]
    fn corrupt_or_short_payload_is_an_error() {
        let payload = [3u8; 24];
        let h = header(&payload);
        let mut bad = payload;
        bad[5] = 4;
        assert!(matches!(h.check_payload(&bad), Err(ProtocolError::PayloadCrc { .. })));
        assert!(matches!(
            h.check_payload(&payload[..20]),
            Err(ProtocolError::Truncated { got: 20, need: 24, .. })
        ));
    }

    #[test]
    fn oversize_payload_is_an_error() {
        let h = header(&[0; 24]);
        let b = h.encode().unwrap();
        assert!(matches!(
            FrameHeader::decode(&b, 23),
            Err(ProtocolError::Oversize { len: 24, max: 23, .. })
        ));
        let mut big = h;
        big.payload_len = u32::MAX;
        let b = big.encode().unwrap();
        assert!(matches!(FrameHeader::decode(&b, 1 << 26), Err(ProtocolError::Oversize { .. })));
    }

    #[test]
    fn inconsistent_length_is_an_error() {
        let mut h = header(&[0; 24]);
        h.payload_len = 25;
        let b = h.encode().unwrap();
        assert!(matches!(
            FrameHeader::decode(&b, 1 << 20),
            Err(ProtocolError::LengthMismatch { .. })
        ));
    }

    #[test]
    fn unknown_codes_and_versions_are_errors() {
        let mut b = header(&[0; 24]).encode().unwrap();
        b[8] = 9;
        let crc = crc32fast::hash(&b[..60]);
        b[60..].copy_from_slice(&crc.to_le_bytes());
        assert!(matches!(FrameHeader::decode(&b, 1 << 20), Err(ProtocolError::BadField { .. })));
        let mut b = header(&[0; 24]).encode().unwrap();
        b[4] = 2;
        assert!(matches!(
            FrameHeader::decode(&b, 1 << 20),
            Err(ProtocolError::Version { got: 2, .. })
        ));
    }

    #[test]
    fn random_bytes_never_panic() {
        let mut state = 0x1234_5678u32;
        let mut buf = [0u8; 128];
        for _ in 0..20_000 {
            for b in buf.iter_mut() {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                *b = state as u8;
            }
            // Half the time start with a valid magic so decoding gets further.
            if state & 1 == 0 {
                buf[..4].copy_from_slice(&FrameHeader::MAGIC.to_le_bytes());
                buf[4..6].copy_from_slice(&1u16.to_le_bytes());
            }
            let n = (state as usize >> 8) % buf.len();
            let _ = FrameHeader::decode(&buf[..n], 1 << 24);
            let _ = PlanMessage::decode(&buf[..n]);
            let _ = DeviceInfo::decode(&buf[..n]);
            let _ = StreamSetup::decode(&buf[..n]);
            let _ = DeviceStatus::decode(&buf[..n]);
        }
    }

    #[test]
    fn device_info_round_trip() {
        let info = DeviceInfo {
            sensor_width: 16384,
            sensor_height: 12288,
            max_fps_milli: 30_000,
            formats: 0b11,
            max_plan_entries: 256,
            max_payload: 1 << 28,
            model: "fovea mock sensor".into(),
            serial: "MOCK-0001".into(),
        };
        let d = DeviceInfo::decode(&info.encode()).unwrap();
        assert_eq!(d, info);
        assert_eq!(d.format_list(), vec![PixelFormat::Rgb24, PixelFormat::Grey8]);
        let long = DeviceInfo { model: "x".repeat(100), ..info };
        assert_eq!(DeviceInfo::decode(&long.encode()).unwrap().model.len(), 31);
    }

    #[test]
    fn stream_setup_round_trip_and_validation() {
        let s = StreamSetup {
            ffov_width: 480,
            ffov_height: 270,
            roi_width: 480,
            roi_height: 270,
            roi_output_width: 480,
            roi_output_height: 270,
            fps_milli: 30_000,
            format: PixelFormat::Grey8,
            roi_period: 0,
        };
        assert_eq!(StreamSetup::decode(&s.encode()).unwrap(), s);
        // A stream may be off (all sizes zero), never half off, and not both.
        let off = StreamSetup { ffov_width: 0, ffov_height: 0, roi_period: 8, ..s };
        assert_eq!(StreamSetup::decode(&off.encode()).unwrap(), off);
        assert!(off.roi_in(16) && !off.roi_in(17));
        let half = StreamSetup { ffov_height: 0, ..s };
        assert!(StreamSetup::decode(&half.encode()).is_err());
        let none = StreamSetup {
            roi_width: 0,
            roi_height: 0,
            roi_output_width: 0,
            roi_output_height: 0,
            ..off
        };
        assert!(StreamSetup::decode(&none.encode()).is_err());
        let mut b = s.encode();
        b[8..12].copy_from_slice(&0u32.to_le_bytes());
        assert!(matches!(StreamSetup::decode(&b), Err(ProtocolError::BadField { .. })));
        let mut b = s.encode();
        b[36] = 0;
        assert!(matches!(StreamSetup::decode(&b), Err(ProtocolError::BadField { .. })));
    }

    #[test]
    fn plan_round_trip_and_limits() {
        let targets: Vec<RoiTarget> = (0..200)
            .map(|i| RoiTarget {
                sequence: 1_000_000 + 2 * i,
                rect: PixelRect::new(i as u32, 2 * i as u32, 480, 270),
            })
            .collect();
        let plan = PlanMessage { plan_id: 5, source_sequence: 999_990, targets };
        let mut buf = vec![0u8; PlanMessage::MAX_LEN];
        let n = plan.encode_into(&mut buf).unwrap();
        assert!(n <= 4096, "a plan must fit one control transfer");
        assert_eq!(PlanMessage::decode(&buf[..n]).unwrap(), plan);
        assert!(matches!(PlanMessage::decode(&buf[..n - 1]), Err(ProtocolError::Truncated { .. })));

        let mut unordered = plan.clone();
        unordered.targets.swap(3, 4);
        assert_eq!(unordered.encode_into(&mut buf), Err(ProtocolError::PlanOrder));

        let too_long = PlanMessage {
            targets: (0..257)
                .map(|i| RoiTarget { sequence: i, rect: PixelRect::new(0, 0, 1, 1) })
                .collect(),
            ..plan.clone()
        };
        assert!(matches!(too_long.encode_into(&mut buf), Err(ProtocolError::Oversize { .. })));
        // A forged count larger than the maximum is refused before reading entries.
        let mut forged = buf[..n].to_vec();
        forged[6..8].copy_from_slice(&1000u16.to_le_bytes());
        assert!(matches!(PlanMessage::decode(&forged), Err(ProtocolError::Oversize { .. })));

        let mut zero = buf[..n].to_vec();
        zero[8..16].fill(0);
        assert!(matches!(PlanMessage::decode(&zero), Err(ProtocolError::BadField { .. })));
    }

    #[test]
    fn status_round_trip() {
        let s = DeviceStatus {
            streaming: true,
            next_sequence: 42,
            device_time_ns: 9,
            dropped: 1,
            late_entries: 2,
            frames_sent: 80,
        };
        assert_eq!(DeviceStatus::decode(&s.encode()).unwrap(), s);
    }

    /// Properties of the bulk frame packet (a 64-byte header, then the payload) and of every
    /// decoder, over generated packets and mutations of them.
    mod properties {
        use super::*;
        use proptest::prelude::*;

        /// Decodes a packet as the host reads one: header, then its payload.
        fn decode_packet(p: &[u8], max_payload: usize) -> Result<FrameHeader, ProtocolError> {
            let h = FrameHeader::decode(&p[..p.len().min(FrameHeader::LEN)], max_payload)?;
            h.check_payload(&p[p.len().min(FrameHeader::LEN)..])?;
            Ok(h)
        }

        /// A valid frame: any header fields, a payload of exactly the size they announce.
        fn frame() -> impl Strategy<Value = (FrameHeader, Vec<u8>)> {
            let stream = prop_oneof![Just(StreamKind::Ffov), Just(StreamKind::Roi)];
            let format = prop_oneof![Just(PixelFormat::Rgb24), Just(PixelFormat::Grey8)];
            let window = (any::<u16>(), any::<u16>(), any::<u16>(), any::<u16>());
            let ids = (any::<u16>(), any::<u64>(), any::<u64>(), any::<u64>());
            (stream, format, 1u16..=20, 1u16..=12, 0u32..=5, window, ids).prop_flat_map(
                |(stream, format, width, height, pad, (x, y, w, h), (flags, seq, ts, plan))| {
                    let stride = u32::from(width) * format.bytes_per_pixel() + pad;
                    let len = stride as usize * usize::from(height);
                    proptest::collection::vec(any::<u8>(), len).prop_map(move |payload| {
                        let header = FrameHeader {
                            stream,
                            format,
                            flags,
                            payload_len: payload.len() as u32,
                            sequence: seq,
                            timestamp_ns: ts,
                            window: PixelRect::new(
                                u32::from(x),
                                u32::from(y),
                                u32::from(w),
                                u32::from(h),
                            ),
                            width,
                            height,
                            stride,
                            plan_id: plan,
                            payload_crc32: crc32fast::hash(&payload),
                        };
                        (header, payload)
                    })
                },
            )
        }

        fn packet(h: &FrameHeader, payload: &[u8]) -> Vec<u8> {
            let mut p = h.encode().unwrap().to_vec();
            p.extend_from_slice(payload);
            p
        }

        proptest! {
            #[test]
            fn every_valid_packet_round_trips((h, payload) in frame()) {
                prop_assert_eq!(decode_packet(&packet(&h, &payload), 1 << 20).unwrap(), h);
            }

            #[test]
            fn every_single_bit_flip_is_rejected((h, payload) in frame(), bit in any::<prop::sample::Index>()) {
                let mut p = packet(&h, &payload);
                let bit = bit.index(p.len() * 8);
                p[bit / 8] ^= 1 << (bit % 8);
                prop_assert!(decode_packet(&p, 1 << 20).is_err(), "bit {} accepted", bit);
            }

            #[test]
            fn every_length_change_is_rejected(
                (h, payload) in frame(),
                cut in any::<prop::sample::Index>(),
                extra in proptest::collection::vec(any::<u8>(), 1..16),
            ) {
                let p = packet(&h, &payload);
                let n = cut.index(p.len());
                prop_assert!(decode_packet(&p[..n], 1 << 20).is_err(), "{} of {} bytes accepted", n, p.len());
                let mut longer = p.clone();
                longer.extend_from_slice(&extra);
                prop_assert!(decode_packet(&longer, 1 << 20).is_err());
                // A payload_len field that disagrees with the bytes, even with a fresh header CRC.
                let mut lied = h;
                lied.payload_len += extra.len() as u32;
                prop_assert!(decode_packet(&packet(&lied, &payload), 1 << 20).is_err());
            }

            #[test]
            fn every_valid_plan_round_trips_and_every_truncation_is_rejected(
                plan_id in 1u64..,
                source in any::<u64>(),
                first in 0u64..(1 << 62),
                steps in proptest::collection::vec((1u32..1000, any::<[u16; 4]>()), 0..=PlanMessage::MAX_ENTRIES),
                cut in any::<prop::sample::Index>(),
            ) {
                let mut sequence = first;
                let targets = steps
                    .iter()
                    .enumerate()
                    .map(|(i, (step, r))| {
                        if i > 0 {
                            sequence += u64::from(*step);
                        }
                        let rect = PixelRect::new(r[0].into(), r[1].into(), r[2].into(), r[3].into());
                        RoiTarget { sequence, rect }
                    })
                    .collect();
                let plan = PlanMessage { plan_id, source_sequence: source, targets };
                let mut b = vec![0u8; plan.encoded_len()];
                prop_assert_eq!(plan.encode_into(&mut b).unwrap(), b.len());
                prop_assert_eq!(&PlanMessage::decode(&b).unwrap(), &plan);
                let n = cut.index(b.len());
                prop_assert!(PlanMessage::decode(&b[..n]).is_err(), "{} of {} bytes accepted", n, b.len());
            }

            #[test]
            fn no_decoder_panics_on_any_bytes(
                mut b in proptest::collection::vec(any::<u8>(), 0..160),
                magic in 0usize..6,
            ) {
                // Most inputs start with a real magic and version, so decoding gets past them.
                let magics = [FrameHeader::MAGIC, PlanMessage::MAGIC, DeviceInfo::MAGIC, StreamSetup::MAGIC, DeviceStatus::MAGIC];
                if let Some(m) = magics.get(magic) && b.len() >= 6 {
                    b[..4].copy_from_slice(&m.to_le_bytes());
                    b[4..6].copy_from_slice(&PROTOCOL_VERSION.to_le_bytes());
                }
                let _ = decode_packet(&b, 1 << 16);
                let _ = PlanMessage::decode(&b);
                let _ = DeviceInfo::decode(&b);
                let _ = StreamSetup::decode(&b);
                let _ = DeviceStatus::decode(&b);
            }
        }
    }
}
