//! The evaluation harness: procedural scenes run in lock-step (deterministic, faster than real
//! time) through the saliency detector, the tracker and every policy and baseline, at several
//! pixel budgets; real downstream perception (a correlation tracker, a PP-OCRv4 text reader)
//! runs on exactly the pixels each method acquired and is scored against the ground truth
//! only the simulator has, with bootstrap intervals over scenes.
//!
//! Pure: scenes, models (as loaded detectors) and the spec are passed in; the `fovea eval`
//! command reads files, shows progress and writes the tables, JSON and plot.
//!
//! # Layout
//! - [`spec`]: what to run (from a TOML file of seeds and scene settings).
//! - [`sim`]: one scene at one budget, every method and task.
//! - [`source`]: what a scene is made of: a procedural scene or recorded footage.
//! - [`dataset`]: the learned policy's training data (lock-step scenes, supervision).
//! - [`learned`]: the learned policy's observations, conditioning and training targets.
//! - [`report`]: aggregation, Markdown tables, SVG plot.

pub mod dataset;
pub mod learned;
pub mod report;
pub mod sim;
pub mod source;
pub mod spec;

pub use learned::LearnedModels;
pub use sim::{
    MethodPlans, Models, RunResult, method_plans, progress_steps, replicate_full, run_scene_budget,
    scene_config,
};
pub use source::{SceneSource, Source, Video};
pub use spec::{Camera, EvalSpec, Kind, Method, SceneSpec, Task};
