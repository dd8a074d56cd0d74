//! Service names and quality of service: the only place that names an iceoryx2 service.

use crate::error::ShmError;

/// Root of every fovea service name.
pub const ROOT: &str = "fovea";

/// The four streams a camera publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// Full-field-of-view frames (`[u8]` + `fovea.FrameHeader.v1`).
    Ffov,
    /// Region-of-interest frames (`[u8]` + `fovea.FrameHeader.v1`).
    Roi,
    /// ROI plans (`fovea.RoiPlan.v1`).
    Plan,
    /// Daemon statistics (`fovea.Stats.v1`).
    Stats,
    /// Saliency detections of FFoV frames (`fovea.Detections.v1`).
    Detections,
    /// Tracked objects (`fovea.Tracks.v1`).
    Tracks,
    /// Composite frames, the FFoV upsampled with the ROI pasted (`[u8]` +
    /// `fovea.FrameHeader.v1`), published by `fovea composite`, not by the daemon.
    Composite,
    /// A `fovea-bridge`'s own statistics (`fovea.BridgeStats.v1`), on the host it runs on.
    Bridge,
}

impl Topic {
    /// Every topic.
    pub const ALL: [Topic; 8] = [
        Topic::Ffov,
        Topic::Roi,
        Topic::Plan,
        Topic::Stats,
        Topic::Detections,
        Topic::Tracks,
        Topic::Composite,
        Topic::Bridge,
    ];

    /// Last component of the service name.
    pub const fn suffix(self) -> &'static str {
        match self {
            Topic::Ffov => "ffov",
            Topic::Roi => "roi",
            Topic::Plan => "plan",
            Topic::Stats => "stats",
            Topic::Detections => "detections",
            Topic::Tracks => "tracks",
            Topic::Composite => "composite",
            Topic::Bridge => "bridge",
        }
    }

    /// The topic a service-name suffix names.
    pub fn from_suffix(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.suffix() == s)
    }
}

/// A validated camera name: 1–31 bytes of `A–Z a–z 0–9 _ -`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct CameraName(String);

impl CameraName {
    /// Validates a camera name.
    ///
    /// # Errors
    /// [`ShmError::CameraName`] when it is empty, longer than 31 bytes or has other characters.
    pub fn new(name: &str) -> Result<Self, ShmError> {
        let ok = !name.is_empty()
            && name.len() < crate::wire::CAMERA_NAME_LEN
            && name.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'_' || c == b'-');
        if ok { Ok(Self(name.to_owned())) } else { Err(ShmError::CameraName(name.to_owned())) }
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for CameraName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The service name of `topic` for `camera`: `fovea/<camera>/<topic>`. The publish-subscribe
/// service and its paired event service share the name.
pub fn service_name(camera: &CameraName, topic: Topic) -> String {
    format!("{ROOT}/{camera}/{}", topic.suffix())
}

/// Splits a service name into camera and topic, if it is a fovea service.
pub fn parse_service_name(name: &str) -> Option<(String, Topic)> {
    let mut parts = name.split('/');
    let (root, camera, topic) = (parts.next()?, parts.next()?, parts.next()?);
    if root != ROOT || parts.next().is_some() || CameraName::new(camera).is_err() {
        return None;
    }
    Some((camera.to_owned(), Topic::from_suffix(topic)?))
}

/// Subscribers of the statistics service beyond `services.max-subscribers`: room for the
/// operator's tools when clients have taken every slot of the frame services.
pub const OPERATOR_SLOTS: usize = 4;

/// Quality of service of a publish-subscribe service, as the daemon creates it. Clients open
/// services without QoS requirements and get these.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Most subscribers at once.
    pub max_subscribers: usize,
    /// Queue depth per subscriber; when full, the newest sample replaces the oldest.
    pub buffer: usize,
    /// Samples a subscriber may hold at once.
    pub borrowed: usize,
    /// Samples replayed to a subscriber that connects late.
    pub history: usize,
}

impl Qos {
    /// Frames: latest-wins, two deep, the newest frame replayed to late joiners.
    pub const fn frames(max_subscribers: usize) -> Self {
        Self { max_subscribers, buffer: 2, borrowed: 2, history: 1 }
    }

    /// Plans: eight deep, the last four replayed (a late joiner learns the plans that
    /// commanded the frames it is about to see).
    pub const fn plans(max_subscribers: usize) -> Self {
        Self { max_subscribers, buffer: 8, borrowed: 2, history: 4 }
    }

    /// Detections and tracks: four deep, the last one replayed.
    pub const fn perception(max_subscribers: usize) -> Self {
        Self { max_subscribers, buffer: 4, borrowed: 2, history: 1 }
    }

    /// Statistics: the last message replayed, with [`OPERATOR_SLOTS`] subscribers more than
    /// the other services, so that `fovea stat` gets in when idle clients fill those.
    pub const fn stats(max_subscribers: usize) -> Self {
        Self {
            max_subscribers: max_subscribers + OPERATOR_SLOTS,
            buffer: 2,
            borrowed: 1,
            history: 1,
        }
    }

    /// Chunks iceoryx2 preallocates per publisher:
    /// `subscribers × (buffer + borrowed) + history + loaned`.
    pub const fn chunks(&self, loaned: usize) -> usize {
        self.max_subscribers * (self.buffer + self.borrowed) + self.history + loaned
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        let cam = CameraName::new("mock0").unwrap();
        assert_eq!(service_name(&cam, Topic::Roi), "fovea/mock0/roi");
        assert_eq!(parse_service_name("fovea/mock0/plan"), Some(("mock0".into(), Topic::Plan)));
        assert_eq!(parse_service_name("fovea/mock0/other"), None);
        assert_eq!(parse_service_name("other/mock0/roi"), None);
        assert_eq!(parse_service_name("fovea/mock0/roi/x"), None);
        for bad in ["", "has space", "sl/ash", &"x".repeat(32), "é"] {
            assert!(CameraName::new(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn chunk_formula() {
        assert_eq!(Qos::frames(8).chunks(1), 34);
    }

    mod properties {
        use proptest::prelude::*;

        use super::super::*;
        use crate::wire::FrameHeader;

        fn topic() -> impl Strategy<Value = Topic> {
            proptest::sample::select(Topic::ALL.to_vec())
        }

        proptest! {
            #[test]
            fn service_names_round_trip(name in "[A-Za-z0-9_-]{1,31}", t in topic()) {
                let cam = CameraName::new(&name).unwrap();
                prop_assert_eq!(parse_service_name(&service_name(&cam, t)), Some((name, t)));
            }

            #[test]
            fn any_string_is_a_camera_name_exactly_when_the_rule_says(name in any::<String>()) {
                let rule = (1..=31).contains(&name.len())
                    && name.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'_' || c == b'-');
                prop_assert_eq!(CameraName::new(&name).is_ok(), rule);
            }

            #[test]
            fn parsing_any_string_never_panics_and_gives_back_its_input(
                s in "(fovea|other)?/?[A-Za-z0-9_/ -]{0,40}/?(ffov|roi|plan|stats|detections|tracks|x)?",
            ) {
                if let Some((camera, t)) = parse_service_name(&s) {
                    prop_assert_eq!(service_name(&CameraName::new(&camera).unwrap(), t), s);
                }
            }

            #[test]
            fn a_header_keeps_any_camera_name_it_can_hold(name in any::<String>()) {
                let mut h = FrameHeader::default();
                h.set_camera(&name);
                let got = h.camera();
                // Cut to at most 31 bytes on a character boundary (and at a NUL, if any).
                prop_assert!(got.len() <= 31 && name.starts_with(got), "{:?} -> {:?}", name, got);
                if name.len() <= 31 && !name.contains('\0') {
                    prop_assert_eq!(got, name.as_str());
                }
            }
        }
    }
}
