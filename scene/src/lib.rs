//! Procedural scene: the mock sensor's image source, with ground truth for evaluation.
//!
//! A [`Scene`] is a soccer-like world (textured pitch with markings, a crowd, advertising boards,
//! players of two teams, a referee, a small fast ball and text-like patches) defined in
//! resolution-independent world units. It can be rendered for a virtual sensor of any size up to
//! 16384×12288 (200 MP): [`Scene::render`] draws only the requested sensor window at the requested
//! output size, so a read-out costs only the pixels read out. Everything is a pure function of the
//! seed and the frame sequence: any frame can be rendered or scored in any order and always gives
//! the same bytes.
//!
//! # Layout
//! - [`scene`]: settings, motion, ground truth ([`Scene::ground_truth`]).
//! - [`render`]: the prefiltered rasteriser.
//! - [`geometry`]: pixel rectangles and sub-pixel boxes.

pub mod geometry;
mod glyph;
mod hash;
pub mod render;
pub mod scene;

pub use geometry::{BoxF, PixelRect};
pub use glyph::ALPHABET;
pub use render::{ImageMut, Layout, RenderError};
pub use scene::{
    GroundTruth, MAX_OBJECTS, MAX_SENSOR_HEIGHT, MAX_SENSOR_WIDTH, ObjectClass, Scene, SceneConfig,
    SceneError, TextLabel,
};
