//! The types that cross process boundaries, laid out for any language.
//!
//! Every type is `#[repr(C)]`, has no implicit padding (explicit reserved fields fill every
//! gap), and carries an explicit, versioned iceoryx2 type name. The layouts are frozen by the
//! compile-time assertions at the bottom of this file and documented field by field in
//! `docs/wire-format.md`.
//!
//! **Version rule.** A type's name ends in `.vN`. Reserved fields are zero when written and
//! ignored when read; a new field may take reserved space without a new name if zero keeps
//! meaning "absent". Any other change (a field moved, resized, removed or given a new meaning,
//! or the size changed) takes a new name `.vN+1`, which iceoryx2 then refuses to match with the
//! old one (`IncompatibleTypes`), so mismatched clients fail at `open`, never by misreading.

use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Longest camera name, in bytes (the name field holds it NUL-padded).
pub const CAMERA_NAME_LEN: usize = 32;
/// Most entries one [`RoiPlan`] can carry.
pub const MAX_PLAN_ENTRIES: usize = 256;

/// Stream code of the full field of view in [`FrameHeader::stream`].
pub const STREAM_FFOV: u32 = 1;
/// Stream code of the region of interest in [`FrameHeader::stream`].
pub const STREAM_ROI: u32 = 2;
/// Stream code of a composite frame (`fovea composite`) in [`FrameHeader::stream`].
pub const STREAM_COMPOSITE: u32 = 3;

/// Frame flags ([`FrameHeader::flags`]); the same bits as `fovea_drivers::flags`.
pub mod frame_flags {
    /// No plan entry named this frame; the previous ROI was held.
    pub const ROI_HELD: u32 = 1 << 0;
    /// No plan entry has named a frame yet: the sensor's default (centred) ROI.
    pub const ROI_DEFAULT: u32 = 1 << 1;
    /// First frame after the driver reconnected to the device.
    pub const RECONNECTED: u32 = 1 << 2;
    /// The ROI was cropped by the sensor or driver hardware.
    pub const CROP_HARDWARE: u32 = 1 << 3;
    /// The ROI was cropped in software from a full-resolution frame.
    pub const CROP_SOFTWARE: u32 = 1 << 4;
    /// A composite frame (`fovea/<camera>/composite`): the FFoV upsampled, the ROI of the same
    /// sequence pasted at its window (`roi`).
    pub const COMPOSITE: u32 = 1 << 5;
    /// A composite without an ROI: none of that sequence arrived; `roi` is empty.
    pub const COMPOSITE_NO_ROI: u32 = 1 << 6;
}

/// A rectangle in sensor pixel coordinates.
#[repr(C)]
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("fovea.Rect.v1")]
pub struct WireRect {
    /// Left edge.
    pub x: u32,
    /// Top edge.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

/// The user header of every frame sample on `fovea/<camera>/ffov` and `fovea/<camera>/roi`;
/// the payload is the pixels (`[u8]`, `height` rows of `stride` bytes).
#[repr(C)]
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("fovea.FrameHeader.v1")]
pub struct FrameHeader {
    /// Camera name, UTF-8, NUL-padded.
    pub camera_name: [u8; CAMERA_NAME_LEN],
    /// Numeric camera id from the daemon's configuration.
    pub camera_id: u32,
    /// [`STREAM_FFOV`] or [`STREAM_ROI`].
    pub stream: u32,
    /// Frame sequence; the FFoV and ROI of one sensor frame share it; it only increases.
    pub sequence: u64,
    /// Capture time, CLOCK_MONOTONIC nanoseconds.
    pub capture_timestamp_ns: u64,
    /// When the daemon sent the sample, CLOCK_MONOTONIC nanoseconds.
    pub publish_timestamp_ns: u64,
    /// Full sensor width in pixels.
    pub sensor_width: u32,
    /// Full sensor height in pixels.
    pub sensor_height: u32,
    /// Sensor window actually read out for this frame (the whole sensor for the FFoV; the ROI
    /// actually applied for the ROI stream).
    pub roi: WireRect,
    /// Output width in pixels.
    pub width: u32,
    /// Output height in pixels.
    pub height: u32,
    /// Bytes per output row.
    pub stride: u32,
    /// V4L2 FourCC of the pixel format (`RGB3`, `GREY`).
    pub pixel_format: u32,
    /// Output pixels per sensor pixel along x (`width / roi.width`).
    pub scale: f32,
    /// Pixels of this frame as a fraction of the sensor's pixels.
    pub budget_fraction: f32,
    /// Id of the ROI plan that commanded this window (0: none).
    pub plan_id: u64,
    /// Sequence of the frame that plan was computed from (0 when `plan_id` is 0).
    pub plan_source_sequence: u64,
    /// The driver's own frame counter (differs from `sequence` after a reconnect).
    pub driver_sequence: u64,
    /// [`frame_flags`] bits.
    pub flags: u32,
    /// Zero.
    pub reserved0: u32,
    /// The daemon run that published the frame: its start time, CLOCK_REALTIME nanoseconds
    /// (a new value at every start; 0: not set, a writer older than this field).
    pub run_id: u64,
    /// This frame's number among the frames of its stream published in this run, from 1: a
    /// client that sees it jump by more than one missed the frames in between (0: not set).
    pub publish_index: u64,
    /// Zero.
    pub reserved: [u64; 4],
}

impl FrameHeader {
    /// The camera name as a string (empty if not UTF-8).
    pub fn camera(&self) -> &str {
        name_str(&self.camera_name)
    }

    /// Sets the camera name (truncated to 31 bytes).
    pub fn set_camera(&mut self, name: &str) {
        set_name(&mut self.camera_name, name);
    }

    /// Control delay in frames: how many frames after the frame its plan was computed from this
    /// frame was captured. `None` without a plan.
    pub fn control_delay_frames(&self) -> Option<u64> {
        (self.plan_id != 0).then(|| self.sequence.saturating_sub(self.plan_source_sequence))
    }
}

fn name_str(b: &[u8]) -> &str {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    core::str::from_utf8(&b[..end]).unwrap_or("")
}

fn set_name(b: &mut [u8; CAMERA_NAME_LEN], name: &str) {
    let mut n = name.len().min(CAMERA_NAME_LEN - 1);
    while !name.is_char_boundary(n) {
        n -= 1;
    }
    b.fill(0);
    b[..n].copy_from_slice(&name.as_bytes()[..n]);
}

/// One entry of an ROI plan: the window to read out at frame `target_sequence`.
#[repr(C)]
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("fovea.PlanEntry.v1")]
pub struct PlanEntry {
    /// Frame the window applies to.
    pub target_sequence: u64,
    /// Window in sensor pixels.
    pub rect: WireRect,
    /// Object the policy selected for this frame (0: none).
    pub object_id: u32,
    /// Policy confidence or probability of the selection (0 when not applicable).
    pub score: f32,
}

impl PlanEntry {
    const ZERO: PlanEntry = PlanEntry {
        target_sequence: 0,
        rect: WireRect { x: 0, y: 0, width: 0, height: 0 },
        object_id: 0,
        score: 0.0,
    };
}

/// An ROI plan, the payload of `fovea/<camera>/plan`.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[type_name("fovea.RoiPlan.v1")]
pub struct RoiPlan {
    /// Plan id, increasing, never 0.
    pub plan_id: u64,
    /// Sequence of the frame the plan was computed from.
    pub source_sequence: u64,
    /// When the plan was published, CLOCK_MONOTONIC nanoseconds.
    pub created_timestamp_ns: u64,
    /// Camera id.
    pub camera_id: u32,
    /// Valid entries in `entries`.
    pub count: u32,
    /// Policy that made the plan (see `docs/wire-format.md`).
    pub policy: u32,
    /// Zero.
    pub flags: u32,
    /// Zero.
    pub reserved: [u64; 3],
    /// `count` entries, strictly increasing in `target_sequence`.
    pub entries: [PlanEntry; MAX_PLAN_ENTRIES],
}

impl Default for RoiPlan {
    fn default() -> Self {
        Self {
            plan_id: 0,
            source_sequence: 0,
            created_timestamp_ns: 0,
            camera_id: 0,
            count: 0,
            policy: 0,
            flags: 0,
            reserved: [0; 3],
            entries: [PlanEntry::ZERO; MAX_PLAN_ENTRIES],
        }
    }
}

impl RoiPlan {
    /// The valid entries.
    pub fn entries(&self) -> &[PlanEntry] {
        &self.entries[..(self.count as usize).min(MAX_PLAN_ENTRIES)]
    }

    /// The entry for frame `sequence`, if the plan has one.
    pub fn entry_for(&self, sequence: u64) -> Option<&PlanEntry> {
        self.entries().iter().find(|e| e.target_sequence == sequence)
    }
}

/// Most detections one [`DetectionsMsg`] carries.
pub const MAX_DETECTIONS: usize = 128;
/// Most tracks one [`TracksMsg`] carries.
pub const MAX_TRACKS: usize = 64;

/// One detection, in sensor pixels.
#[repr(C)]
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("fovea.Detection.v1")]
pub struct WireDetection {
    /// Left.
    pub x1: f32,
    /// Top.
    pub y1: f32,
    /// Right.
    pub x2: f32,
    /// Bottom.
    pub y2: f32,
    /// Confidence.
    pub score: f32,
    /// Class index (0 ball, 1 player, 2 referee, 3 text for the shipped model).
    pub class: u32,
    /// Rotation of an oriented box, radians (0 for axis-aligned detections).
    pub angle: f32,
    /// Zero.
    pub reserved: u32,
}

/// The saliency detections of one FFoV frame: the payload of `fovea/<camera>/detections`.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[type_name("fovea.Detections.v1")]
pub struct DetectionsMsg {
    /// Sequence of the FFoV frame.
    pub sequence: u64,
    /// Its capture time, CLOCK_MONOTONIC ns.
    pub capture_timestamp_ns: u64,
    /// Time the detector took on it, ns.
    pub inference_ns: u64,
    /// Camera id.
    pub camera_id: u32,
    /// Valid entries.
    pub count: u32,
    /// Zero.
    pub reserved: [u64; 4],
    /// `count` detections, in sensor pixels.
    pub detections: [WireDetection; MAX_DETECTIONS],
}

impl Default for DetectionsMsg {
    fn default() -> Self {
        Self {
            sequence: 0,
            capture_timestamp_ns: 0,
            inference_ns: 0,
            camera_id: 0,
            count: 0,
            reserved: [0; 4],
            detections: [WireDetection::default(); MAX_DETECTIONS],
        }
    }
}

impl DetectionsMsg {
    /// The valid detections.
    pub fn detections(&self) -> &[WireDetection] {
        &self.detections[..(self.count as usize).min(MAX_DETECTIONS)]
    }
}

/// One tracked object, in sensor pixels.
#[repr(C)]
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("fovea.Track.v1")]
pub struct WireTrack {
    /// Track id (never reused within a daemon run).
    pub id: u64,
    /// Filtered box: left.
    pub x1: f32,
    /// Top.
    pub y1: f32,
    /// Right.
    pub x2: f32,
    /// Bottom.
    pub y2: f32,
    /// Centre velocity, sensor pixels per frame, x.
    pub vx: f32,
    /// Centre velocity, y.
    pub vy: f32,
    /// Score of the last matched detection.
    pub score: f32,
    /// Class of the last matched detection.
    pub class: u32,
    /// Matched detections so far.
    pub hits: u32,
    /// Frames since the last match (0: matched in this frame).
    pub frames_since_update: u32,
}

/// The tracker's state after one FFoV frame: the payload of `fovea/<camera>/tracks`.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[type_name("fovea.Tracks.v1")]
pub struct TracksMsg {
    /// Sequence of the frame the tracker was last updated with.
    pub sequence: u64,
    /// Camera id.
    pub camera_id: u32,
    /// Valid entries.
    pub count: u32,
    /// Zero.
    pub reserved: [u64; 2],
    /// `count` confirmed tracks.
    pub tracks: [WireTrack; MAX_TRACKS],
}

impl Default for TracksMsg {
    fn default() -> Self {
        Self {
            sequence: 0,
            camera_id: 0,
            count: 0,
            reserved: [0; 2],
            tracks: [WireTrack::default(); MAX_TRACKS],
        }
    }
}

impl TracksMsg {
    /// The valid tracks.
    pub fn tracks(&self) -> &[WireTrack] {
        &self.tracks[..(self.count as usize).min(MAX_TRACKS)]
    }
}

/// One stream's counters in [`BridgeStats`].
#[repr(C)]
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    Eq,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("fovea.BridgeStream.v1")]
pub struct BridgeStream {
    /// Samples carried since the bridge started.
    pub samples: u64,
    /// Bytes put on (or taken from) the link, payload only.
    pub bytes: u64,
    /// Frames left out by the rate limit (`--max-fps`).
    pub skipped: u64,
    /// Samples refused (another wire version, a frame that did not decode or encode).
    pub refused: u64,
    /// Time spent compressing frames (`--jpeg`), nanoseconds in all.
    pub encode_ns: u64,
}

/// Direction codes in [`BridgeStats::direction`].
pub mod bridge_direction {
    /// Shared memory to zenoh (the camera host).
    pub const TO_ZENOH: u32 = 1;
    /// Zenoh to shared memory (a remote host).
    pub const TO_SHM: u32 = 2;
}

/// Streams in [`BridgeStats::streams`], in this order.
pub const BRIDGE_STREAMS: [&str; 7] =
    ["ffov", "roi", "composite", "plan", "stats", "detections", "tracks"];

/// A `fovea-bridge`'s own statistics, the payload of `fovea/<camera>/bridge` on the host it
/// runs on, published every report interval.
#[repr(C)]
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    Eq,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("fovea.BridgeStats.v1")]
pub struct BridgeStats {
    /// When the message was made, CLOCK_MONOTONIC nanoseconds.
    pub timestamp_ns: u64,
    /// Time since the bridge started, nanoseconds.
    pub uptime_ns: u64,
    /// [`bridge_direction`] code.
    pub direction: u32,
    /// Zero.
    pub reserved0: u32,
    /// Per stream, in [`BRIDGE_STREAMS`] order.
    pub streams: [BridgeStream; 7],
    /// Zero.
    pub reserved: [u64; 4],
}

/// Daemon state codes in [`Stats::state`].
pub mod daemon_state {
    /// Starting up.
    pub const STARTING: u32 = 0;
    /// Streaming.
    pub const STREAMING: u32 = 1;
    /// The sensor is disconnected; the daemon is trying to reconnect.
    pub const RECONNECTING: u32 = 2;
    /// Shutting down.
    pub const STOPPING: u32 = 3;
    /// Streaming, but many frame reads fail (damaged, timed out): see `corrupt` and
    /// `timeouts`.
    pub const DEGRADED: u32 = 4;

    /// The state's name, as `fovea stat` and the daemon's status line print it.
    pub const fn name(code: u32) -> &'static str {
        match code {
            STARTING => "starting",
            STREAMING => "streaming",
            RECONNECTING => "reconnecting",
            STOPPING => "stopping",
            DEGRADED => "degraded",
            _ => "unknown",
        }
    }
}

/// Daemon statistics, the payload of `fovea/<camera>/stats`, published once per interval.
#[repr(C)]
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    IntoBytes,
    FromBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("fovea.Stats.v1")]
pub struct Stats {
    /// When the message was made, CLOCK_MONOTONIC nanoseconds.
    pub timestamp_ns: u64,
    /// Time since the daemon started.
    pub uptime_ns: u64,
    /// Camera id.
    pub camera_id: u32,
    /// [`daemon_state`] code.
    pub state: u32,
    /// Frames published per stream since start: `[ffov, roi]`.
    pub frames: [u64; 2],
    /// Frames per second per stream over the last interval: `[ffov, roi]`.
    pub fps: [f32; 2],
    /// Sensor frames lost (sequence gaps) since start.
    pub dropped: u64,
    /// Damaged frames discarded since start.
    pub corrupt: u64,
    /// Reads that timed out since start.
    pub timeouts: u64,
    /// Reconnections since start.
    pub reconnects: u64,
    /// Plans published since start.
    pub plans: u64,
    /// Last frame sequence published.
    pub last_sequence: u64,
    /// Capture→publish latency over the last interval, p50, ns.
    pub publish_latency_p50_ns: u64,
    /// Capture→publish latency over the last interval, p99, ns.
    pub publish_latency_p99_ns: u64,
    /// Samples that found no subscriber to deliver to, since start.
    pub undelivered: u64,
    /// Detector time per FFoV frame over the last interval, p50, ns (0: no detector).
    pub inference_p50_ns: u64,
    /// Detector time, p99, ns.
    pub inference_p99_ns: u64,
    /// FFoV frames the detector processed since start.
    pub detected_frames: u64,
    /// Driver in use, ASCII, NUL-padded (`mock`, `usb`, `v4l2`, `replay`; zeros: unknown).
    pub driver: [u8; 8],
    /// FourCC the device delivers (`YUYV`, `MJPG`, ...); zeros: the frames' own pixel format.
    pub device_format: [u8; 4],
    /// Plans the sensor refused (stalled or rejected requests) since start, saturating.
    pub plans_refused: u32,
    /// The daemon run: its start time, CLOCK_REALTIME nanoseconds (0: not set).
    pub run_id: u64,
}

impl Stats {
    /// Packs a driver name into [`Stats::driver`] (longer names are cut at 8 bytes).
    pub fn driver_field(name: &str) -> [u8; 8] {
        let mut out = [0u8; 8];
        for (o, b) in out.iter_mut().zip(name.bytes()) {
            *o = b;
        }
        out
    }

    /// [`Stats::driver`] as text (empty when unknown).
    pub fn driver_name(&self) -> String {
        let end = self.driver.iter().position(|&b| b == 0).unwrap_or(self.driver.len());
        String::from_utf8_lossy(&self.driver[..end]).into_owned()
    }

    /// [`Stats::device_format`] as text (`None` when zero).
    pub fn device_format_name(&self) -> Option<String> {
        (self.device_format != [0; 4])
            .then(|| String::from_utf8_lossy(&self.device_format).trim_end().to_owned())
    }
}

// Layout freeze: these fail to compile if a field moves. docs/wire-format.md lists the same.
const _: () = {
    use core::mem::{align_of, offset_of, size_of};
    assert!(size_of::<WireRect>() == 16 && align_of::<WireRect>() == 4);
    assert!(size_of::<FrameHeader>() == 192 && align_of::<FrameHeader>() == 8);
    assert!(offset_of!(FrameHeader, camera_id) == 32);
    assert!(offset_of!(FrameHeader, stream) == 36);
    assert!(offset_of!(FrameHeader, sequence) == 40);
    assert!(offset_of!(FrameHeader, capture_timestamp_ns) == 48);
    assert!(offset_of!(FrameHeader, publish_timestamp_ns) == 56);
    assert!(offset_of!(FrameHeader, sensor_width) == 64);
    assert!(offset_of!(FrameHeader, sensor_height) == 68);
    assert!(offset_of!(FrameHeader, roi) == 72);
    assert!(offset_of!(FrameHeader, width) == 88);
    assert!(offset_of!(FrameHeader, height) == 92);
    assert!(offset_of!(FrameHeader, stride) == 96);
    assert!(offset_of!(FrameHeader, pixel_format) == 100);
    assert!(offset_of!(FrameHeader, scale) == 104);
    assert!(offset_of!(FrameHeader, budget_fraction) == 108);
    assert!(offset_of!(FrameHeader, plan_id) == 112);
    assert!(offset_of!(FrameHeader, plan_source_sequence) == 120);
    assert!(offset_of!(FrameHeader, driver_sequence) == 128);
    assert!(offset_of!(FrameHeader, flags) == 136);
    assert!(offset_of!(FrameHeader, reserved0) == 140);
    assert!(offset_of!(FrameHeader, run_id) == 144);
    assert!(offset_of!(FrameHeader, publish_index) == 152);
    assert!(offset_of!(FrameHeader, reserved) == 160);
    assert!(size_of::<PlanEntry>() == 32 && align_of::<PlanEntry>() == 8);
    assert!(offset_of!(PlanEntry, rect) == 8);
    assert!(offset_of!(PlanEntry, object_id) == 24);
    assert!(offset_of!(PlanEntry, score) == 28);
    assert!(size_of::<RoiPlan>() == 64 + 32 * MAX_PLAN_ENTRIES && align_of::<RoiPlan>() == 8);
    assert!(offset_of!(RoiPlan, source_sequence) == 8);
    assert!(offset_of!(RoiPlan, created_timestamp_ns) == 16);
    assert!(offset_of!(RoiPlan, camera_id) == 24);
    assert!(offset_of!(RoiPlan, count) == 28);
    assert!(offset_of!(RoiPlan, policy) == 32);
    assert!(offset_of!(RoiPlan, flags) == 36);
    assert!(offset_of!(RoiPlan, entries) == 64);
    assert!(size_of::<Stats>() == 168 && align_of::<Stats>() == 8);
    assert!(offset_of!(Stats, camera_id) == 16);
    assert!(offset_of!(Stats, state) == 20);
    assert!(offset_of!(Stats, frames) == 24);
    assert!(offset_of!(Stats, fps) == 40);
    assert!(offset_of!(Stats, dropped) == 48);
    assert!(offset_of!(Stats, corrupt) == 56);
    assert!(offset_of!(Stats, timeouts) == 64);
    assert!(offset_of!(Stats, reconnects) == 72);
    assert!(offset_of!(Stats, plans) == 80);
    assert!(offset_of!(Stats, last_sequence) == 88);
    assert!(offset_of!(Stats, publish_latency_p50_ns) == 96);
    assert!(offset_of!(Stats, publish_latency_p99_ns) == 104);
    assert!(offset_of!(Stats, undelivered) == 112);
    assert!(offset_of!(Stats, inference_p50_ns) == 120);
    assert!(offset_of!(Stats, inference_p99_ns) == 128);
    assert!(offset_of!(Stats, detected_frames) == 136);
    assert!(offset_of!(Stats, driver) == 144);
    assert!(offset_of!(Stats, device_format) == 152);
    assert!(offset_of!(Stats, plans_refused) == 156);
    assert!(size_of::<BridgeStream>() == 40 && align_of::<BridgeStream>() == 8);
    assert!(size_of::<BridgeStats>() == 336 && align_of::<BridgeStats>() == 8);
    assert!(offset_of!(BridgeStats, direction) == 16);
    assert!(offset_of!(BridgeStats, streams) == 24);
    assert!(offset_of!(BridgeStats, reserved) == 304);
    assert!(offset_of!(Stats, run_id) == 160);
    assert!(size_of::<WireDetection>() == 32 && align_of::<WireDetection>() == 4);
    assert!(offset_of!(WireDetection, score) == 16);
    assert!(offset_of!(WireDetection, class) == 20);
    assert!(offset_of!(WireDetection, angle) == 24);
    assert!(
        size_of::<DetectionsMsg>() == 64 + 32 * MAX_DETECTIONS && align_of::<DetectionsMsg>() == 8
    );
    assert!(offset_of!(DetectionsMsg, inference_ns) == 16);
    assert!(offset_of!(DetectionsMsg, camera_id) == 24);
    assert!(offset_of!(DetectionsMsg, count) == 28);
    assert!(offset_of!(DetectionsMsg, detections) == 64);
    assert!(size_of::<WireTrack>() == 48 && align_of::<WireTrack>() == 8);
    assert!(offset_of!(WireTrack, x1) == 8);
    assert!(offset_of!(WireTrack, vx) == 24);
    assert!(offset_of!(WireTrack, score) == 32);
    assert!(offset_of!(WireTrack, class) == 36);
    assert!(offset_of!(WireTrack, hits) == 40);
    assert!(offset_of!(WireTrack, frames_since_update) == 44);
    assert!(size_of::<TracksMsg>() == 32 + 48 * MAX_TRACKS && align_of::<TracksMsg>() == 8);
    assert!(offset_of!(TracksMsg, count) == 12);
    assert!(offset_of!(TracksMsg, tracks) == 32);
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_names_round_trip_and_truncate() {
        let mut h = FrameHeader::default();
        h.set_camera("mock0");
        assert_eq!(h.camera(), "mock0");
        h.set_camera(&"é".repeat(40));
        assert!(h.camera().len() <= 31 && h.camera().chars().all(|c| c == 'é'));
    }

    #[test]
    fn control_delay() {
        let h = FrameHeader {
            sequence: 20,
            plan_id: 3,
            plan_source_sequence: 18,
            ..Default::default()
        };
        assert_eq!(h.control_delay_frames(), Some(2));
        assert_eq!(FrameHeader::default().control_delay_frames(), None);
    }

    #[test]
    fn plan_entries() {
        let mut p = RoiPlan { count: 2, ..Default::default() };
        p.entries[0].target_sequence = 5;
        p.entries[1].target_sequence = 6;
        p.entries[2].target_sequence = 7;
        assert_eq!(p.entries().len(), 2);
        assert!(p.entry_for(6).is_some() && p.entry_for(7).is_none());
        p.count = 10_000;
        assert_eq!(p.entries().len(), MAX_PLAN_ENTRIES);
    }
}
