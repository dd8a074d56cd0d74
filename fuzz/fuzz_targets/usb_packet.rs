//! Every decoder of the USB sensor protocol on arbitrary bytes: a frame packet as the host
//! reads it (header, then the payload it announces, checked against its CRC), and the control
//! messages. Nothing may panic; a packet that decodes must encode back to the same header.
#![no_main]

use fovea_drivers::usb::protocol::{
    DeviceInfo, DeviceStatus, FrameHeader, PlanMessage, StreamSetup,
};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let head = &data[..data.len().min(FrameHeader::LEN)];
    if let Ok(h) = FrameHeader::decode(head, 1 << 20) {
        let _ = h.check_payload(&data[head.len()..]);
        assert_eq!(h.encode().ok().as_ref().map(|b| &b[..]), Some(head));
    }
    if let Ok(p) = PlanMessage::decode(data) {
        let mut out = vec![0u8; p.encoded_len()];
        assert!(p.encode_into(&mut out).is_ok(), "a decoded plan must encode: {p:?}");
    }
    let _ = DeviceInfo::decode(data);
    let _ = StreamSetup::decode(data);
    let _ = DeviceStatus::decode(data);
});
