//! Pure perception for fovea: saliency detection, tracking, motion prediction and scanpath
//! policies.
//!
//! Nothing here reads a clock, spawns a thread or touches a file: frames, times (frame numbers)
//! and models (ONNX bytes) are passed in, so every result can be replayed. The daemon's
//! inference and policy threads, the evaluation harness and the `fovea track` command call it.
//!
//! # Layout
//! - [`geometry`]: the box type.
//! - [`detection`]: detections and NMS.
//! - [`graph`]: the graph passes every tract network here goes through (in place of tract's
//!   stock declutter and optimise).
//! - [`hungarian`]: minimum-cost assignment.
//! - [`kalman`]: constant-velocity box filter.
//! - [`tracker`]: association, birth/death, gap-filled history, prediction.
//! - [`mot`]: MOTChallenge text files.
//! - [`ocr`]: the downstream text reader (PP-OCRv4 detection and recognition via tract).
//! - [`policy`]: the heuristic scanpath policies and the plan geometry.
//! - [`planner`]: the planning loop (tracker, policy, replanning cadence) that the daemon, the
//!   evaluation and the training data all drive.
//! - [`sot`]: the downstream single-object tracker (a kernelized correlation filter) that
//!   follows a target through whatever pixels a method acquired.
//! - [`learned`]: the learned policy (object tokens, ROI encoder, Set Transformer).

pub mod detection;
pub mod detector;
pub mod geometry;
pub mod graph;
pub mod hungarian;
pub mod kalman;
pub mod learned;
pub mod mot;
pub mod ocr;
pub mod planner;
pub mod policy;
pub mod sot;
pub mod tracker;

pub use detection::{Detection, NmsMode, nms};
pub use geometry::BBox;
pub use planner::{Cadence, FrameInput, Planner, RoiInput};
pub use tracker::{HistoryEntry, Track, Tracker, TrackerConfig};
