//! The Linux FunctionFS user-space ABI, as bytes: the descriptor and string blobs written to
//! `ep0` before the UDC is bound, and the 12-byte events read from `ep0` afterwards.
//!
//! Layouts follow `include/uapi/linux/usb/functionfs.h` and `ch9.h` (all fields little-endian,
//! packed). These are pure functions so the byte layout is unit-tested on any machine.

use fovea_drivers::usb::protocol::{BULK_IN_EP, INTERFACE};

/// `FUNCTIONFS_DESCRIPTORS_MAGIC_V2`.
pub const DESCRIPTORS_MAGIC_V2: u32 = 3;
/// `FUNCTIONFS_STRINGS_MAGIC`.
pub const STRINGS_MAGIC: u32 = 2;
/// `FUNCTIONFS_HAS_FS_DESC`.
pub const HAS_FS_DESC: u32 = 1;
/// `FUNCTIONFS_HAS_HS_DESC`.
pub const HAS_HS_DESC: u32 = 2;
/// Bulk max packet size at full speed.
pub const FS_BULK_PACKET: u16 = 64;
/// Bulk max packet size at high speed.
pub const HS_BULK_PACKET: u16 = 512;
/// US English, the one language of the strings blob.
pub const LANG_EN_US: u16 = 0x0409;
/// Size of one `struct usb_functionfs_event`.
pub const EVENT_LEN: usize = 12;

const USB_DT_INTERFACE: u8 = 4;
const USB_DT_ENDPOINT: u8 = 5;
const USB_CLASS_VENDOR_SPEC: u8 = 0xff;
const USB_ENDPOINT_XFER_BULK: u8 = 2;
/// The interface string's index (the first and only string of the blob).
const INTERFACE_STRING: u8 = 1;

/// The interface descriptor (9 bytes): vendor class, one endpoint.
fn interface_descriptor() -> [u8; 9] {
    [9, USB_DT_INTERFACE, INTERFACE, 0, 1, USB_CLASS_VENDOR_SPEC, 0, 0, INTERFACE_STRING]
}

/// A bulk IN endpoint descriptor without the audio fields (7 bytes).
fn bulk_in_descriptor(max_packet: u16) -> [u8; 7] {
    let p = max_packet.to_le_bytes();
    [7, USB_DT_ENDPOINT, BULK_IN_EP, USB_ENDPOINT_XFER_BULK, p[0], p[1], 0]
}

/// The FunctionFS v2 descriptors blob: full- and high-speed sets, each one vendor-class
/// interface with one bulk IN endpoint (`0x81`; 64 and 512 byte packets).
pub fn descriptors() -> Vec<u8> {
    let mut speeds = Vec::new();
    for packet in [FS_BULK_PACKET, HS_BULK_PACKET] {
        speeds.extend_from_slice(&interface_descriptor());
        speeds.extend_from_slice(&bulk_in_descriptor(packet));
    }
    // Header (magic, length, flags), then one descriptor count per speed.
    let len = 12 + 4 + 4 + speeds.len();
    let mut out = Vec::with_capacity(len);
    out.extend_from_slice(&DESCRIPTORS_MAGIC_V2.to_le_bytes());
    out.extend_from_slice(&(len as u32).to_le_bytes());
    out.extend_from_slice(&(HAS_FS_DESC | HAS_HS_DESC).to_le_bytes());
    out.extend_from_slice(&2u32.to_le_bytes()); // fs_count
    out.extend_from_slice(&2u32.to_le_bytes()); // hs_count
    out.extend_from_slice(&speeds);
    out
}

/// The FunctionFS strings blob: one language (en-US) with one string, the interface's name.
pub fn strings(interface_name: &str) -> Vec<u8> {
    let name: Vec<u8> = interface_name.bytes().filter(|&b| b != 0).collect();
    let len = 16 + 2 + name.len() + 1;
    let mut out = Vec::with_capacity(len);
    out.extend_from_slice(&STRINGS_MAGIC.to_le_bytes());
    out.extend_from_slice(&(len as u32).to_le_bytes());
    out.extend_from_slice(&1u32.to_le_bytes()); // str_count
    out.extend_from_slice(&1u32.to_le_bytes()); // lang_count
    out.extend_from_slice(&LANG_EN_US.to_le_bytes());
    out.extend_from_slice(&name);
    out.push(0);
    out
}

/// A USB control request's 8-byte setup packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SetupPacket {
    /// `bmRequestType`.
    pub request_type: u8,
    /// `bRequest`.
    pub request: u8,
    /// `wValue`.
    pub value: u16,
    /// `wIndex` (FunctionFS rewrites an interface number to the function's own numbering).
    pub index: u16,
    /// `wLength`: bytes of the data stage.
    pub length: u16,
}

impl SetupPacket {
    /// Decodes the 8 bytes of a `struct usb_ctrlrequest`.
    pub fn parse(b: [u8; 8]) -> Self {
        Self {
            request_type: b[0],
            request: b[1],
            value: u16::from_le_bytes([b[2], b[3]]),
            index: u16::from_le_bytes([b[4], b[5]]),
            length: u16::from_le_bytes([b[6], b[7]]),
        }
    }

    /// Whether the data stage goes device → host.
    pub fn is_in(&self) -> bool {
        self.request_type & 0x80 != 0
    }

    /// Whether it is a vendor request addressed to an interface (the fovea protocol's
    /// `bmRequestType` 0xC1 / 0x41).
    pub fn is_vendor_interface(&self) -> bool {
        self.request_type & 0x7f == 0x41
    }
}

/// One `struct usb_functionfs_event`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// `FUNCTIONFS_BIND`: the function was bound to a gadget (UDC bound).
    Bind,
    /// `FUNCTIONFS_UNBIND`: the UDC was unbound (the device disappears from the host).
    Unbind,
    /// `FUNCTIONFS_ENABLE`: the host configured the device; endpoints work.
    Enable,
    /// `FUNCTIONFS_DISABLE`: the configuration is gone (unconfigured, reset, unplugged).
    Disable,
    /// `FUNCTIONFS_SETUP`: a control request for this function; answer it before reading more.
    Setup(SetupPacket),
    /// `FUNCTIONFS_SUSPEND`.
    Suspend,
    /// `FUNCTIONFS_RESUME`.
    Resume,
    /// An event type this program does not know.
    Unknown(u8),
}

impl Event {
    /// Decodes one 12-byte event (8-byte setup packet, type, 3 bytes of padding).
    pub fn parse(b: &[u8; EVENT_LEN]) -> Self {
        match b[8] {
            0 => Self::Bind,
            1 => Self::Unbind,
            2 => Self::Enable,
            3 => Self::Disable,
            4 => {
                let mut s = [0u8; 8];
                s.copy_from_slice(&b[..8]);
                Self::Setup(SetupPacket::parse(s))
            }
            5 => Self::Suspend,
            6 => Self::Resume,
            t => Self::Unknown(t),
        }
    }

    /// Decodes the events of one `read(ep0)`; a trailing partial event is ignored.
    pub fn parse_all(buf: &[u8]) -> Vec<Self> {
        buf.chunks_exact(EVENT_LEN)
            .map(|c| {
                let mut e = [0u8; EVENT_LEN];
                e.copy_from_slice(c);
                Self::parse(&e)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptors_layout() {
        let d = descriptors();
        assert_eq!(d.len(), 52);
        assert_eq!(&d[0..4], &3u32.to_le_bytes(), "magic v2");
        assert_eq!(&d[4..8], &52u32.to_le_bytes(), "length");
        assert_eq!(&d[8..12], &3u32.to_le_bytes(), "HAS_FS_DESC | HAS_HS_DESC");
        assert_eq!(&d[12..16], &2u32.to_le_bytes(), "fs_count");
        assert_eq!(&d[16..20], &2u32.to_le_bytes(), "hs_count");
        let intf = [9, 4, 0, 0, 1, 0xff, 0, 0, 1];
        assert_eq!(&d[20..29], &intf);
        assert_eq!(&d[29..36], &[7, 5, 0x81, 2, 64, 0, 0]);
        assert_eq!(&d[36..45], &intf);
        assert_eq!(&d[45..52], &[7, 5, 0x81, 2, 0x00, 0x02, 0], "512-byte packets");
    }

    #[test]
    fn strings_layout() {
        let s = strings("fovea");
        let mut want = Vec::new();
        want.extend_from_slice(&2u32.to_le_bytes());
        want.extend_from_slice(&24u32.to_le_bytes());
        want.extend_from_slice(&1u32.to_le_bytes());
        want.extend_from_slice(&1u32.to_le_bytes());
        want.extend_from_slice(&[0x09, 0x04]);
        want.extend_from_slice(b"fovea\0");
        assert_eq!(s, want);
        // An embedded NUL would end the string early; it is dropped.
        assert_eq!(strings("a\0b").len(), strings("ab").len());
    }

    #[test]
    fn events_parse() {
        // GET_INFO-like vendor IN request: C1 01 0000 0000 6000, type SETUP.
        let setup = [0xc1, 0x01, 0x00, 0x00, 0x00, 0x00, 0x60, 0x00, 4, 0, 0, 0];
        let enable = [0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0];
        let mut buf = Vec::new();
        buf.extend_from_slice(&enable);
        buf.extend_from_slice(&setup);
        buf.extend_from_slice(&[1, 2, 3]); // partial: ignored
        let ev = Event::parse_all(&buf);
        assert_eq!(ev.len(), 2);
        assert_eq!(ev[0], Event::Enable);
        let Event::Setup(s) = ev[1] else { panic!("not a setup: {:?}", ev[1]) };
        assert_eq!(
            s,
            SetupPacket { request_type: 0xc1, request: 1, value: 0, index: 0, length: 96 }
        );
        assert!(s.is_in() && s.is_vendor_interface());
        let out = SetupPacket::parse([0x41, 3, 0x34, 0x12, 1, 0, 0, 1]);
        assert_eq!((out.value, out.index, out.length), (0x1234, 1, 256));
        assert!(!out.is_in() && out.is_vendor_interface());
        assert!(!SetupPacket::parse([0x80, 6, 0, 1, 0, 0, 18, 0]).is_vendor_interface());
        for (t, e) in [
            (0, Event::Bind),
            (1, Event::Unbind),
            (3, Event::Disable),
            (5, Event::Suspend),
            (6, Event::Resume),
            (9, Event::Unknown(9)),
        ] {
            let mut b = [0u8; EVENT_LEN];
            b[8] = t;
            assert_eq!(Event::parse(&b), e);
        }
    }
}
