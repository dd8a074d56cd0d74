//! fovea's shared-memory layer: the wire format and the client API, over iceoryx2 0.10.0.
//!
//! This crate is the only one that names iceoryx2 services or defines what crosses a process
//! boundary. Every participant must use exactly iceoryx2 0.10.0 (the version is part of
//! iceoryx2's compatibility check) and the same iceoryx2 configuration (root path, prefix) and
//! Unix user (iceoryx2 memory is owner-only). `docs/wire-format.md` describes all of it for
//! clients in other languages.
//!
//! # Layout
//! - [`wire`]: `#[repr(C)]` types with versioned type names: [`FrameHeader`], [`RoiPlan`],
//!   [`Stats`].
//! - [`services`]: service names (`fovea/<camera>/{ffov,roi,plan,stats,detections,tracks}`) and
//!   QoS.
//! - [`client`]: [`Shm`] (a node), publishers for the daemon and subscribers for clients.
//! - [`admin`]: dead-node cleanup and service listing.
//! - [`uninit`]: frame loans without iceoryx2's zero-fill (the crate's one `unsafe` module).
//!
//! # Example: receive frames zero-copy
//! ```no_run
//! use std::time::Duration;
//! use fovea_shm::{CameraName, Shm, ShmConfig, Topic};
//! # fn main() -> Result<(), fovea_shm::ShmError> {
//! let shm = Shm::new("my_client", &ShmConfig::default())?;
//! let roi = shm.frame_subscriber(&CameraName::new("mock0")?, Topic::Roi)?;
//! while let Some(frame) = roi.next(Duration::from_secs(1))? {
//!     let (header, pixels) = frame.parts(); // both point into shared memory
//!     println!("frame {} roi {:?} {} bytes", header.sequence, header.roi, pixels.len());
//! }
//! # Ok(()) }
//! ```

pub mod admin;
pub mod client;
mod error;
pub mod ownership;
pub mod services;
pub mod uninit;
pub mod wire;

pub use client::{
    Frame, FrameLoan, FramePublisher, FrameSubscriber, Listens, MessagePublisher,
    MessageSubscriber, PlanPublisher, PublisherInfo, Shm, ShmConfig, StatsPublisher, TopicInfo,
    TypeInfo, wait_any,
};
pub use error::ShmError;
pub use services::{CameraName, OPERATOR_SLOTS, Qos, Topic, service_name};
pub use wire::{
    DetectionsMsg, FrameHeader, MAX_DETECTIONS, MAX_PLAN_ENTRIES, MAX_TRACKS, PlanEntry, RoiPlan,
    Stats, TracksMsg, WireDetection, WireRect, WireTrack,
};

/// The iceoryx2 release every participant must use.
pub const ICEORYX2_VERSION: &str = "0.10.0";
