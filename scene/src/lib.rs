//! Procedural scenes: the mock sensor's image source, with ground truth for evaluation.
//!
//! A [`Scene`] is one of two worlds, defined in resolution-independent image units:
//! - [`SceneKind::Soccer`]: a textured pitch with markings, a crowd, advertising boards with
//!   words, players of two teams, referees and a small fast ball that is carried, passed,
//!   lofted and hidden behind players; seen by a static wide camera or by a broadcast camera
//!   that pans and zooms with the play ([`CameraMotion`]).
//! - [`SceneKind::Road`]: a drive down a city street; signs with words (some slanted, some
//!   seen at an angle) approach and pass in 1–3 s, pedestrians wear printed shirts.
//!
//! Words are real tokens of a word list ([`words::WORDS`]: mixed case, some with digits) set
//! in real fonts (DejaVu Sans and Serif Bold, rasterised by `ab_glyph`), so a real text
//! recognizer can read them where the pixels allow. A scene can be rendered for a virtual
//! sensor of any size up to 16384×12288 (200 MP): [`Scene::render`] draws only the requested
//! sensor window at the requested output size, so a read-out costs only the pixels read out.
//! Everything is a pure function of the seed and the frame sequence: any frame can be rendered
//! or scored in any order and always gives the same bytes.
//!
//! # Layout
//! - [`scene`]: settings, the shared object model, ground truth ([`Scene::ground_truth`]).
//! - `soccer`, `road`: the two worlds and their cameras.
//! - [`render`]: the prefiltered rasteriser; [`Renderer`]: the same bytes for a stream of
//!   frames, with a still camera's background drawn once.
//! - [`font`]: the glyph atlas; [`words`]: what the text says.
//! - [`geometry`]: pixel rectangles and sub-pixel boxes.

mod cache;
pub mod font;
pub mod geometry;
mod hash;
pub mod render;
mod road;
pub mod scene;
mod soccer;
pub mod words;

pub use cache::{RenderCounts, Renderer, TILE_BYTES_MAX};
pub use font::CHARSET;
pub use geometry::{BoxF, PixelRect};
pub use render::{ImageMut, Layout, RenderError};
pub use scene::{
    CameraMotion, GroundTruth, MAX_OBJECTS, MAX_SENSOR_HEIGHT, MAX_SENSOR_WIDTH, MAX_TEXT_LEN,
    ObjectClass, Scene, SceneConfig, SceneError, SceneKind, TextLabel,
};
