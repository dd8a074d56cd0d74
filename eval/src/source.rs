//! What a scene of the evaluation is made of: a procedural [`Scene`] (rendered for any window
//! and scale, with exact ground truth) or recorded footage ([`Video`]: frames held in memory,
//! with reference tracks standing in for ground truth).
//!
//! Both answer the same two questions: the pixels of a sensor window at an output size, and
//! what is where in a frame. For footage the window is box-filtered from the full frame (area
//! averaging, as the replay sensor's FFoV), so a method acquires the same pixels it would get
//! from the replay sensor.

use std::cell::RefCell;

use fovea_scene::{BoxF, GroundTruth, ImageMut, ObjectClass, PixelRect, Renderer, Scene};

/// A procedural scene rendered through a [`Renderer`]: the bytes of [`Scene::render`] for
/// every window, faster for a stream of frames (a still camera's background is kept). One
/// source belongs to one evaluation run, on one thread.
#[derive(Debug)]
pub struct SceneSource {
    /// Boxed: a renderer is large beside the footage variant.
    renderer: RefCell<Box<Renderer>>,
}

impl From<Scene> for SceneSource {
    fn from(scene: Scene) -> Self {
        Self { renderer: RefCell::new(Box::new(Renderer::new(scene))) }
    }
}

impl SceneSource {
    /// Sensor size.
    fn sensor(&self) -> (u32, u32) {
        let r = self.renderer.borrow();
        (r.scene().config().sensor_width, r.scene().config().sensor_height)
    }
}

/// Recorded footage: RGB frames of one size, and per frame the reference objects (class
/// `Player` for people), loaded by the caller.
#[derive(Debug, Clone)]
pub struct Video {
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Sequence of the first frame held.
    pub first: u64,
    /// RGB frames (`width × height × 3` bytes each); `frames[i]` is sequence `first + i`.
    pub frames: Vec<Vec<u8>>,
    /// Reference objects per frame (sensor pixels), same indexing.
    pub truth: Vec<Vec<GroundTruth>>,
}

impl Video {
    /// Footage from frames (sequences `first..`) and reference boxes `(sequence, id, box)`:
    /// people, class `Player`.
    pub fn new(
        width: u32,
        height: u32,
        first: u64,
        frames: Vec<Vec<u8>>,
        boxes: &[(u64, u32, BoxF)],
    ) -> Self {
        let mut truth = vec![Vec::new(); frames.len()];
        for &(seq, id, bbox) in boxes {
            if let Some(f) = seq.checked_sub(first).and_then(|i| truth.get_mut(i as usize)) {
                f.push(GroundTruth { id, class: ObjectClass::Player, bbox, text: None });
            }
        }
        Self { width, height, first, frames, truth }
    }

    fn index(&self, seq: u64) -> Option<usize> {
        seq.checked_sub(self.first).map(|i| i as usize)
    }
}

/// A scene of the evaluation.
#[derive(Debug)]
pub enum Source<'a> {
    /// Procedural.
    Scene(SceneSource),
    /// Recorded.
    Video(&'a Video),
}

impl Source<'_> {
    /// Sensor size.
    pub fn sensor(&self) -> (u32, u32) {
        match self {
            Source::Scene(s) => s.sensor(),
            Source::Video(v) => (v.width, v.height),
        }
    }

    /// Renders `window` of frame `seq` into `image` (RGB), scaled to its size. A window
    /// outside the sensor, or a frame the footage does not have, gives black.
    pub fn render(&self, seq: u64, window: PixelRect, image: &mut ImageMut<'_>) {
        match self {
            Source::Scene(s) => {
                if s.renderer.borrow_mut().render(seq, window, image).is_err() {
                    image.data.fill(0);
                }
            }
            Source::Video(v) => match v.index(seq).and_then(|i| v.frames.get(i)) {
                Some(f) if window.fits_in(v.width, v.height) && !window.is_empty() => {
                    area_resample(f, v.width, window, image);
                }
                _ => image.data.fill(0),
            },
        }
    }

    /// What is in frame `seq` (`out` is cleared first).
    pub fn ground_truth(&self, seq: u64, out: &mut Vec<GroundTruth>) {
        match self {
            Source::Scene(s) => s.renderer.borrow().scene().ground_truth(seq, out),
            Source::Video(v) => {
                out.clear();
                if let Some(f) = v.index(seq).and_then(|i| v.truth.get(i)) {
                    out.extend_from_slice(f);
                }
            }
        }
    }
}

/// Box-filters `window` of an RGB frame `width` pixels wide into `image`: each output pixel
/// is the area-weighted mean of the source pixels its footprint covers.
fn area_resample(frame: &[u8], width: u32, window: PixelRect, image: &mut ImageMut<'_>) {
    let (ow, oh) = (image.width as usize, image.height as usize);
    let sx = window.width as f64 / ow as f64;
    let sy = window.height as f64 / oh as f64;
    // Per output column: the source columns it covers and their weights.
    let spans = |n: usize, s: f64, origin: u32| -> Vec<Vec<(usize, f64)>> {
        (0..n)
            .map(|i| {
                let (a, b) = (origin as f64 + i as f64 * s, origin as f64 + (i + 1) as f64 * s);
                let mut v = Vec::new();
                let mut p = a.floor();
                while p < b {
                    let w = (p + 1.0).min(b) - p.max(a);
                    if w > 1e-9 {
                        v.push((p as usize, w / s));
                    }
                    p += 1.0;
                }
                v
            })
            .collect()
    };
    let cols = spans(ow, sx, window.x);
    let rows = spans(oh, sy, window.y);
    let stride = width as usize * 3;
    for (oy, row) in rows.iter().enumerate() {
        for (ox, col) in cols.iter().enumerate() {
            let mut acc = [0.0f64; 3];
            for &(y, wy) in row {
                for &(x, wx) in col {
                    let o = y * stride + x * 3;
                    for (a, &v) in acc.iter_mut().zip(&frame[o..o + 3]) {
                        *a += f64::from(v) * wx * wy;
                    }
                }
            }
            let o = oy * image.stride + ox * 3;
            for (d, a) in image.data[o..o + 3].iter_mut().zip(acc) {
                *d = a.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fovea_scene::Layout;

    #[test]
    fn footage_is_box_filtered_and_cropped_exactly() {
        // A 4 x 2 frame: 2 x 2 blocks average to their mean.
        let px: Vec<u8> =
            [10u8, 20, 30, 40, 50, 60, 70, 80].iter().flat_map(|&v| [v, v, v]).collect();
        let v = Video::new(4, 2, 3, vec![px], &[(3, 7, BoxF { x: 1.0, y: 0.0, w: 2.0, h: 2.0 })]);
        let src = Source::Video(&v);
        let mut out = vec![0u8; 2 * 3];
        let mut img =
            ImageMut { data: &mut out, width: 2, height: 1, stride: 6, layout: Layout::Rgb24 };
        src.render(3, PixelRect::new(0, 0, 4, 2), &mut img);
        assert_eq!(out, vec![35, 35, 35, 55, 55, 55]);
        let mut crop = vec![0u8; 3];
        let mut img =
            ImageMut { data: &mut crop, width: 1, height: 1, stride: 3, layout: Layout::Rgb24 };
        src.render(3, PixelRect::new(3, 1, 1, 1), &mut img);
        assert_eq!(crop, vec![80, 80, 80]);
        let mut gt = Vec::new();
        src.ground_truth(3, &mut gt);
        assert_eq!(gt.len(), 1);
        assert_eq!(gt[0].id, 7);
        src.ground_truth(5, &mut gt);
        assert!(gt.is_empty());
        src.ground_truth(0, &mut gt);
        assert!(gt.is_empty());
    }
}
