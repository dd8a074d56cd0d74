//! fovea's frames as ROS 2 messages, the way `rmw_zenoh` puts them on zenoh.
//!
//! What `rmw_zenoh_cpp` (the ROS 2 middleware on zenoh, Jazzy and later) expects of a
//! publication, from its design document (`docs/design.md` of github.com/ros2/rmw_zenoh,
//! "Topic and Service name mapping", "Publishers") and its `attachment_helpers.cpp`:
//!
//! - **Key expression** `<domain_id>/<topic without its leading slash>/<DDS type name>/<type
//!   hash>`, e.g. `0/fovea/mock0/roi/image_raw/sensor_msgs::msg::dds_::Image_/RIHS01_d31d…`.
//!   The type hash is the REP-2011 `RIHS01_` hash of the message's type description.
//! - **Payload** the message in CDR: the 4-byte encapsulation header `00 01 00 00` (plain CDR,
//!   little endian), then the fields, each aligned to its own size counted from the end of the
//!   header; strings as a `u32` length that counts a closing NUL, the bytes, the NUL;
//!   sequences as a `u32` count and the elements.
//! - **Attachment** (since rmw_zenoh 0.2.4, zenoh-ext serialisation, 33 bytes): the
//!   publisher's sequence number (`i64`, little endian, from 1), the source timestamp (`i64`,
//!   CLOCK_REALTIME nanoseconds), the publisher's 16-byte GID as a byte sequence (a varint
//!   length, 16, then the bytes). A subscriber drops a sample without it.
//! - **Liveliness tokens** for the graph (`ros2 topic list`): `@ros2_lv/<domain>/<zenoh
//!   id>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node name>[/<topic>/<type>/<type
//!   hash>/<qos>]`, with each `/` inside a name written `%` and an empty part as `%`.
//!
//! The CDR and the attachment are checked here against `rosbags` (an independent CDR
//! implementation) and the `eclipse-zenoh` Python deserialiser (`tests/ros2_bridge.rs`). No
//! ROS 2 installation was at hand: that a ROS 2 node subscribes to these keys and lists these
//! tokens is what the design document says, not something this project ran.

use fovea_shm::wire::{FrameHeader, WireRect};

use crate::CodecError;

/// A ROS 2 message type as rmw_zenoh names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RosType {
    /// The ROS name, `sensor_msgs/msg/Image`.
    pub name: &'static str,
    /// The DDS name in key expressions, `sensor_msgs::msg::dds_::Image_`.
    pub dds_name: &'static str,
    /// The REP-2011 type hash (ROS 2 Jazzy's `sensor_msgs`, as computed by `rosbags`).
    pub hash: &'static str,
}

/// `sensor_msgs/msg/Image`.
pub const IMAGE: RosType = RosType {
    name: "sensor_msgs/msg/Image",
    dds_name: "sensor_msgs::msg::dds_::Image_",
    hash: "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
};

/// `sensor_msgs/msg/RegionOfInterest`.
pub const REGION_OF_INTEREST: RosType = RosType {
    name: "sensor_msgs/msg/RegionOfInterest",
    dds_name: "sensor_msgs::msg::dds_::RegionOfInterest_",
    hash: "RIHS01_ad16bcba5f9131dcdba6fbded19f726f5440e3c513b4fb586dd3027eeed8abb1",
};

/// The CDR encapsulation header: plain CDR, little endian.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Bytes of an rmw_zenoh attachment.
pub const ATTACHMENT_LEN: usize = 33;

/// A ROS name that is not usable: empty parts, characters outside `[A-Za-z0-9_/]`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("ROS name {name:?}: {why}")]
pub struct NameError {
    /// The name as given.
    pub name: String,
    /// What is wrong with it.
    pub why: &'static str,
}

/// A ROS 2 namespace or topic name, absolute (`/fovea/mock0/roi/image_raw`), checked against
/// the rules of ROS names (parts of letters, digits and `_`, not starting with a digit).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RosName(String);

impl RosName {
    /// Checks `name`; a relative name is taken as absolute (`fovea` → `/fovea`).
    ///
    /// # Errors
    /// [`NameError`] for an empty part, a part starting with a digit, or another character.
    pub fn new(name: &str) -> Result<Self, NameError> {
        let err = |why| NameError { name: name.to_owned(), why };
        let trimmed = name.strip_prefix('/').unwrap_or(name);
        if trimmed.is_empty() {
            return Err(err("empty"));
        }
        for part in trimmed.split('/') {
            if part.is_empty() {
                return Err(err("an empty part (a doubled or a trailing '/')"));
            }
            if part.starts_with(|c: char| c.is_ascii_digit()) {
                return Err(err("a part starts with a digit"));
            }
            if !part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(err("only letters, digits, '_' and '/' are allowed"));
            }
        }
        Ok(Self(format!("/{trimmed}")))
    }

    /// `self/part/part…`.
    ///
    /// # Errors
    /// As [`new`](Self::new), for the joined name.
    pub fn join(&self, parts: &[&str]) -> Result<Self, NameError> {
        Self::new(&format!("{}/{}", self.0, parts.join("/")))
    }

    /// The name, starting with `/`.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The name in a liveliness token: every `/` written `%`.
    pub fn mangled(&self) -> String {
        self.0.replace('/', "%")
    }
}

/// `name` as one part of a ROS name: characters ROS refuses become `_`, and a leading digit
/// gets a `c` in front (`mock0` stays, `cam-2` is `cam_2`, `2a` is `c2a`).
pub fn name_part(name: &str) -> String {
    let mut p: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
    if p.starts_with(|c: char| c.is_ascii_digit()) {
        p.insert(0, 'c');
    }
    p
}

/// The key expression rmw_zenoh publishes `topic` of type `ty` on in `domain`.
pub fn data_key(domain: u32, topic: &RosName, ty: &RosType) -> String {
    format!("{domain}/{}/{}/{}", &topic.as_str()[1..], ty.dds_name, ty.hash)
}

/// The liveliness token of a node `name` in `namespace`.
pub fn node_token(domain: u32, zid: &str, node_id: u32, namespace: &RosName, name: &str) -> String {
    format!("@ros2_lv/{domain}/{zid}/{node_id}/{node_id}/NN/%/{}/{name}", namespace.mangled())
}

/// QoS of fovea's frame topics in a liveliness token: best effort (a congested link drops
/// frames, latest wins), volatile, keep last 1; the rest ROS's defaults (empty fields).
pub const FRAME_QOS: &str = "2:2:1,1:,:,:,,";

/// The liveliness token of a publisher `entity_id` of node `node_id` on `topic`.
#[allow(clippy::too_many_arguments)]
pub fn publisher_token(
    domain: u32,
    zid: &str,
    node_id: u32,
    entity_id: u32,
    namespace: &RosName,
    node: &str,
    topic: &RosName,
    ty: &RosType,
) -> String {
    format!(
        "@ros2_lv/{domain}/{zid}/{node_id}/{entity_id}/MP/%/{}/{node}/{}/{}/{}/{FRAME_QOS}",
        namespace.mangled(),
        topic.mangled(),
        ty.dds_name,
        ty.hash
    )
}

/// A publisher's GID: the session's zenoh id (16 bytes, little endian) with the entity id
/// folded into its last four bytes, so the publishers of one bridge differ.
pub fn gid(zid_le: [u8; 16], entity_id: u32) -> [u8; 16] {
    let mut g = zid_le;
    for (b, e) in g[12..].iter_mut().zip(entity_id.to_le_bytes()) {
        *b ^= e;
    }
    g
}

/// The attachment of one publication: `sequence` (from 1, per publisher), `timestamp_ns`
/// (CLOCK_REALTIME) and the publisher's `gid`, serialised as zenoh-ext does.
pub fn attachment(sequence: i64, timestamp_ns: i64, gid: [u8; 16]) -> [u8; ATTACHMENT_LEN] {
    let mut a = [0u8; ATTACHMENT_LEN];
    a[..8].copy_from_slice(&sequence.to_le_bytes());
    a[8..16].copy_from_slice(&timestamp_ns.to_le_bytes());
    a[16] = 16; // the GID's length, a one-byte LEB128 varint
    a[17..].copy_from_slice(&gid);
    a
}

/// Appends CDR fields after the encapsulation header, aligned as plain CDR aligns them.
struct Cdr<'a> {
    out: &'a mut Vec<u8>,
    /// Index of the first byte after the encapsulation header: alignment counts from here.
    origin: usize,
}

impl<'a> Cdr<'a> {
    fn new(out: &'a mut Vec<u8>) -> Self {
        out.clear();
        out.extend_from_slice(&CDR_LE);
        let origin = out.len();
        Self { out, origin }
    }

    fn align(&mut self, n: usize) {
        while !(self.out.len() - self.origin).is_multiple_of(n) {
            self.out.push(0);
        }
    }

    fn u8(&mut self, v: u8) {
        self.out.push(v);
    }

    fn u32(&mut self, v: u32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    fn i32(&mut self, v: i32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }

    fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.out.extend_from_slice(b);
    }
}

/// The ROS image encoding of a fovea pixel format (`sensor_msgs/image_encodings.hpp`).
pub fn image_encoding(pixel_format: u32) -> Option<&'static str> {
    match &pixel_format.to_le_bytes() {
        b"RGB3" => Some("rgb8"),
        b"GREY" => Some("mono8"),
        _ => None,
    }
}

/// Encodes one frame as a CDR `sensor_msgs/msg/Image` into `out`: `header.stamp` is
/// `stamp_ns` (CLOCK_REALTIME), `header.frame_id` is `frame_id`, `step` the frame's stride,
/// `data` its pixels as they are.
///
/// # Errors
/// [`CodecError::Pixels`] when `px` is not `stride × height` bytes, [`CodecError::Format`]
/// for a pixel format ROS has no encoding name for here.
pub fn image_cdr(
    h: &FrameHeader,
    px: &[u8],
    stamp_ns: u64,
    frame_id: &str,
    out: &mut Vec<u8>,
) -> Result<(), CodecError> {
    let need = h.stride as usize * h.height as usize;
    if px.len() != need {
        return Err(CodecError::Pixels {
            got: px.len(),
            need,
            width: h.width,
            height: h.height,
            stride: h.stride,
        });
    }
    let encoding = image_encoding(h.pixel_format)
        .ok_or(CodecError::Format { fourcc: h.pixel_format.to_le_bytes() })?;
    let mut c = Cdr::new(out);
    // builtin_interfaces/Time: int32 sec, uint32 nanosec.
    c.i32((stamp_ns / 1_000_000_000) as i32);
    c.u32((stamp_ns % 1_000_000_000) as u32);
    c.string(frame_id);
    c.u32(h.height);
    c.u32(h.width);
    c.string(encoding);
    c.u8(0); // is_bigendian: the pixels are bytes
    c.u32(h.stride);
    c.bytes(px);
    Ok(())
}

/// Encodes a sensor window as a CDR `sensor_msgs/msg/RegionOfInterest` into `out`
/// (`do_rectify` false: the window is in raw sensor pixels).
pub fn region_cdr(r: &WireRect, out: &mut Vec<u8>) {
    let mut c = Cdr::new(out);
    c.u32(r.x);
    c.u32(r.y);
    c.u32(r.height);
    c.u32(r.width);
    c.u8(0);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(w: u32, h: u32, fourcc: &[u8; 4], stride: u32) -> FrameHeader {
        FrameHeader {
            width: w,
            height: h,
            stride,
            pixel_format: u32::from_le_bytes(*fourcc),
            ..FrameHeader::default()
        }
    }

    #[test]
    fn an_image_is_laid_out_as_plain_cdr() {
        let h = header(2, 1, b"RGB3", 6);
        let mut out = Vec::new();
        image_cdr(&h, &[1, 2, 3, 4, 5, 6], 3_000_000_007, "cam", &mut out).unwrap();
        let mut want = CDR_LE.to_vec();
        want.extend_from_slice(&3i32.to_le_bytes()); // sec
        want.extend_from_slice(&7u32.to_le_bytes()); // nanosec
        want.extend_from_slice(&4u32.to_le_bytes()); // "cam\0"
        want.extend_from_slice(b"cam\0");
        want.extend_from_slice(&1u32.to_le_bytes()); // height
        want.extend_from_slice(&2u32.to_le_bytes()); // width
        want.extend_from_slice(&5u32.to_le_bytes()); // "rgb8\0"
        want.extend_from_slice(b"rgb8\0");
        want.push(0); // is_bigendian
        want.extend_from_slice(&[0, 0]); // align step to 4 (29 bytes so far)
        want.extend_from_slice(&6u32.to_le_bytes()); // step
        want.extend_from_slice(&6u32.to_le_bytes()); // data length
        want.extend_from_slice(&[1, 2, 3, 4, 5, 6]);
        assert_eq!(out, want);
    }

    #[test]
    fn a_frame_of_the_wrong_size_or_format_is_refused() {
        let mut out = Vec::new();
        let h = header(2, 2, b"GREY", 2);
        assert!(matches!(image_cdr(&h, &[0; 3], 0, "c", &mut out), Err(CodecError::Pixels { .. })));
        let h = header(2, 2, b"YUYV", 4);
        assert!(matches!(image_cdr(&h, &[0; 8], 0, "c", &mut out), Err(CodecError::Format { .. })));
    }

    #[test]
    fn a_window_is_five_fields() {
        let mut out = Vec::new();
        region_cdr(&WireRect { x: 1, y: 2, width: 3, height: 4 }, &mut out);
        assert_eq!(out, [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 4, 0, 0, 0, 3, 0, 0, 0, 0]);
    }

    #[test]
    fn the_attachment_is_two_integers_and_a_sized_gid() {
        let a = attachment(1, -2, [7; 16]);
        assert_eq!(&a[..8], &1i64.to_le_bytes());
        assert_eq!(&a[8..16], &(-2i64).to_le_bytes());
        assert_eq!(a[16], 16);
        assert_eq!(&a[17..], &[7; 16]);
        assert_ne!(gid([0; 16], 1), gid([0; 16], 2));
    }

    #[test]
    fn names_keys_and_tokens_follow_rmw_zenoh() {
        let ns = RosName::new("fovea").unwrap();
        assert_eq!(ns.as_str(), "/fovea");
        let topic = ns.join(&["mock0", "roi", "image_raw"]).unwrap();
        assert_eq!(
            data_key(0, &topic, &IMAGE),
            "0/fovea/mock0/roi/image_raw/sensor_msgs::msg::dds_::Image_/\
             RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"
        );
        assert_eq!(node_token(3, "abc", 0, &ns, "bridge"), "@ros2_lv/3/abc/0/0/NN/%/%fovea/bridge");
        let t = publisher_token(0, "abc", 0, 1, &ns, "bridge", &topic, &REGION_OF_INTEREST);
        assert!(t.starts_with("@ros2_lv/0/abc/0/1/MP/%/%fovea/bridge/%fovea%mock0%roi%image_raw/"));
        for bad in ["", "/", "a//b", "a/", "1a", "a-b", "a b"] {
            assert!(RosName::new(bad).is_err(), "{bad:?}");
        }
        assert_eq!(name_part("mock0"), "mock0");
        assert_eq!(name_part("cam-2"), "cam_2");
        assert_eq!(name_part("2a"), "c2a");
        for name in ["mock0", "cam-2", "2a", "a.b"] {
            assert!(RosName::new(&name_part(name)).is_ok(), "{name}");
        }
    }
}
