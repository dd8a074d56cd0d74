//! [`Renderer`]: a scene's frames, one after another, with the still camera's background
//! drawn once.
//!
//! [`Scene::render_per_pixel`] evaluates the whole scene at every output pixel: about 40 ns a
//! pixel on one core, so a 200 MP mock sensor cannot stream. [`Scene::render`] takes what
//! depends on the column or the row alone from tables (`render/fill.rs`): 2.5–6× faster a
//! pixel. But with a still camera the background (crowd, boards, pitch and markings) is the
//! same in every frame, and the objects cover a small part of the image. The renderer keeps
//! the background's bytes and, per frame, copies them and draws only the pixels an object's
//! bounds can reach, from the same tables: the bytes are identical (`tests/pinned_frames.rs`
//! and the tests below compare every one).
//!
//! Two stores, both valid for one camera position only (a camera that moves empties them):
//! - **requests**: the background of one exact request (window, output size, layout), for
//!   read-outs that repeat unchanged such as the FFoV. Built the second time a request is
//!   seen, so windows that move every frame never pay for it.
//! - **tiles**: the full-resolution background in 128×128 sensor-pixel tiles, for windows
//!   read at 1× (the ROI), which may move every frame: a full-resolution pixel's sample point
//!   does not depend on the window it is read through, so any window is assembled from the
//!   tiles. At most [`TILE_BYTES_MAX`] are kept, the least recently used dropped first; a
//!   sensor whose whole background is at most 32 MB gets every tile with the first.
//!
//! After the first frames nothing is allocated per frame at such sizes (the daemon's
//! `tests/zero_copy.rs` counts); renders of 256 Ki pixels and more on several threads
//! allocate for the threads they start.

use std::collections::HashMap;

use crate::geometry::PixelRect;
use crate::render::{Columns, Fill, ImageMut, Layout, RenderError};
use crate::scene::{FrameState, Scene, View};

/// Side of a background tile, in sensor pixels.
const TILE: u32 = 128;
/// Most bytes of full-resolution background tiles kept (a 200 MP sensor's whole background
/// is 604 MB in RGB; a 4096×3072 ROI needs 38 MB of it at a time).
pub const TILE_BYTES_MAX: usize = 256 << 20;
/// A sensor whose whole full-resolution background takes at most this many bytes gets all
/// its tiles at once (1920×1080 RGB: 6.2 MB).
const WHOLE_SENSOR_BYTES: u64 = 32 << 20;
/// Most exact requests whose background is kept, and most requests remembered as seen once.
const REQUESTS_MAX: usize = 4;
const SEEN_MAX: usize = 8;

/// One render request, as far as the background depends on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Key {
    window: PixelRect,
    width: u32,
    height: u32,
    layout: Layout,
}

/// The background of one request, in packed rows.
#[derive(Debug)]
struct Stored {
    key: Key,
    bytes: Vec<u8>,
}

/// One full-resolution background tile, packed rows of `rect.width` pixels.
#[derive(Debug)]
struct Tile {
    rect: PixelRect,
    bytes: Vec<u8>,
    used: u64,
}

/// How many output pixels [`Renderer::render`] made, and how.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RenderCounts {
    /// Output pixels of all calls.
    pub pixels: u64,
    /// Pixels evaluated one by one (where objects can reach).
    pub evaluated: u64,
    /// Background pixels filled column by column (moving cameras, first frames, new tiles
    /// and stored requests); copies of kept background are in neither count.
    pub filled: u64,
}

/// Renders frames of one [`Scene`], reusing the background while the camera stands still.
/// Gives the same bytes as [`Scene::render`] (and the per-pixel reference) for every call.
#[derive(Debug)]
pub struct Renderer {
    scene: Scene,
    /// The camera of the last frame rendered, bit for bit; `None` for a street view (which
    /// moves every frame) and before the first frame.
    view: Option<[u32; 3]>,
    /// The first frame seen with `view`: the camera counts as still from the next frame on
    /// (read-outs of one frame share its camera, moving or not).
    view_since: u64,
    stored: Vec<Stored>,
    seen: Vec<Key>,
    tiles: HashMap<(u32, u32, Layout), Tile>,
    tile_bytes: usize,
    /// Reused list of the tiles a window lacks.
    missing: Vec<PixelRect>,
    clock: u64,
    counts: RenderCounts,
    threads: usize,
    /// Reused column tables of [`Scene::fill_background`].
    columns: Columns,
    /// The state of the last frame asked for, by sequence: a sensor reads a frame's FFoV and
    /// ROI one after the other, and working out where everything is costs 3–20 µs.
    state: Option<(u64, FrameState)>,
}

impl Renderer {
    /// A renderer of `scene`, with nothing stored yet.
    pub fn new(scene: Scene) -> Self {
        Self {
            scene,
            view: None,
            view_since: 0,
            stored: Vec::new(),
            seen: Vec::new(),
            tiles: HashMap::new(),
            tile_bytes: 0,
            missing: Vec::new(),
            clock: 0,
            counts: RenderCounts::default(),
            threads: 1,
            columns: Columns::default(),
            state: None,
        }
    }

    /// The same, rendering large images on up to `threads` threads (rows dealt out in bands;
    /// the bytes do not depend on the number). Images under 256 Ki pixels use the caller's.
    #[must_use]
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads.clamp(1, crate::render::MAX_THREADS);
        self
    }

    /// The scene rendered.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Pixels rendered and evaluated so far.
    pub fn counts(&self) -> RenderCounts {
        self.counts
    }

    /// Bytes of background kept now.
    pub fn stored_bytes(&self) -> usize {
        self.tile_bytes + self.stored.iter().map(|s| s.bytes.len()).sum::<usize>()
    }

    /// Renders frame `sequence`, the sensor window `window`, scaled to the size of `image`:
    /// the same bytes as [`Scene::render`] with the same arguments.
    ///
    /// # Errors
    /// [`RenderError`] as [`Scene::render`]; nothing is written then.
    pub fn render(
        &mut self,
        sequence: u64,
        window: PixelRect,
        image: &mut ImageMut<'_>,
    ) -> Result<(), RenderError> {
        self.scene.check_request(window, image)?;
        let state = match self.state.take() {
            Some((seq, state)) if seq == sequence => state,
            _ => self.scene.frame(sequence),
        };
        self.draw(sequence, &state, window, image);
        self.state = Some((sequence, state));
        Ok(())
    }

    /// [`Renderer::render`] of a request [`Scene::check_request`] accepted, frame `sequence`
    /// being `state`.
    fn draw(
        &mut self,
        sequence: u64,
        state: &FrameState,
        window: PixelRect,
        image: &mut ImageMut<'_>,
    ) {
        let pixels = u64::from(image.width) * u64::from(image.height);
        self.counts.pixels += pixels;
        let view = match state.view {
            View::Pitch { x0, y0, zoom } => Some([x0.to_bits(), y0.to_bits(), zoom.to_bits()]),
            View::Road(_) => None,
        };
        if view.is_none() || view != self.view {
            self.clear();
            self.view = view;
            self.view_since = sequence;
        }
        if view.is_none() || sequence == self.view_since {
            self.draw_over_fill(state, window, image);
            return;
        }
        let key = Key { window, width: image.width, height: image.height, layout: image.layout };
        if window.width == image.width && window.height == image.height {
            self.copy_tiles(state.view, key, image);
        } else if let Some(i) = self.stored.iter().position(|s| s.key == key) {
            let s = self.stored.remove(i);
            copy_rows(&s.bytes, image, self.threads);
            self.stored.insert(0, s);
        } else if self.seen.contains(&key) {
            self.seen.retain(|k| *k != key);
            let bytes =
                self.background(state.view, window, image.width, image.height, image.layout);
            copy_rows(&bytes, image, self.threads);
            self.stored.insert(0, Stored { key, bytes });
            self.stored.truncate(REQUESTS_MAX);
        } else {
            self.seen.insert(0, key);
            self.seen.truncate(SEEN_MAX);
            self.draw_over_fill(state, window, image);
            return;
        }
        self.counts.evaluated +=
            self.scene.fill(state, window, image, Fill::Objects, self.threads, &mut self.columns);
    }

    /// A read-out nothing is kept for: background and objects, from the column tables
    /// ([`Scene::fill`]).
    fn draw_over_fill(&mut self, state: &FrameState, window: PixelRect, image: &mut ImageMut<'_>) {
        self.counts.filled += self.scene.fill(
            state,
            window,
            image,
            Fill::Everything,
            self.threads,
            &mut self.columns,
        );
    }

    fn clear(&mut self) {
        self.stored.clear();
        self.seen.clear();
        self.tiles.clear();
        self.tile_bytes = 0;
    }

    /// The background alone of a request seen through `view`, in packed rows.
    fn background(
        &mut self,
        view: View,
        window: PixelRect,
        width: u32,
        height: u32,
        layout: Layout,
    ) -> Vec<u8> {
        let (bytes, n) =
            background_of(&self.scene, view, window, (width, height), layout, self.threads);
        self.counts.filled += n;
        bytes
    }

    /// Assembles a full-resolution window from the background tiles, making those missing.
    fn copy_tiles(&mut self, view: View, key: Key, image: &mut ImageMut<'_>) {
        self.clock += 1;
        let w = key.window;
        let bpp = key.layout.bytes_per_pixel();
        let (sw, sh) = (self.scene.config().sensor_width, self.scene.config().sensor_height);
        let (tx0, tx1) = (w.x / TILE, (w.x + w.width - 1) / TILE);
        let (ty0, ty1) = (w.y / TILE, (w.y + w.height - 1) / TILE);
        let tile_rect = |tx: u32, ty: u32| {
            let (x, y) = (tx * TILE, ty * TILE);
            PixelRect::new(x, y, TILE.min(sw - x), TILE.min(sh - y))
        };
        let mut missing = std::mem::take(&mut self.missing);
        missing.clear();
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                if !self.tiles.contains_key(&(tx, ty, key.layout)) {
                    missing.push(tile_rect(tx, ty));
                }
            }
        }
        // A sensor whose whole background is small gets all its tiles with the first: one
        // longer frame at the start instead of a tile now and then (and no allocation later).
        let whole = u64::from(sw) * u64::from(sh) * bpp as u64;
        if !missing.is_empty() && self.tiles.is_empty() && whole <= WHOLE_SENSOR_BYTES {
            missing.clear();
            for ty in 0..sh.div_ceil(TILE) {
                for tx in 0..sw.div_ceil(TILE) {
                    missing.push(tile_rect(tx, ty));
                }
            }
        }
        if !missing.is_empty() {
            for tile in self.make_tiles(view, &missing, key.layout) {
                self.tile_bytes += tile.bytes.len();
                self.tiles.insert((tile.rect.x / TILE, tile.rect.y / TILE, key.layout), tile);
            }
        }
        self.missing = missing;
        for id in (ty0..=ty1).flat_map(|ty| (tx0..=tx1).map(move |tx| (tx, ty, key.layout))) {
            let Some(tile) = self.tiles.get_mut(&id) else { continue };
            tile.used = self.clock;
            let t = tile.rect;
            // The part of the tile inside the window, in tile and in output coordinates.
            let (x0, x1) = (t.x.max(w.x), (t.x + t.width).min(w.x + w.width));
            let (y0, y1) = (t.y.max(w.y), (t.y + t.height).min(w.y + w.height));
            let len = (x1 - x0) as usize * bpp;
            for y in y0..y1 {
                let src = ((y - t.y) as usize * t.width as usize + (x0 - t.x) as usize) * bpp;
                let dst = (y - w.y) as usize * image.stride + (x0 - w.x) as usize * bpp;
                image.data[dst..dst + len].copy_from_slice(&tile.bytes[src..src + len]);
            }
        }
        if self.tile_bytes > TILE_BYTES_MAX {
            self.evict();
        }
    }

    /// Renders the background of the tiles `rects`, shared out among the threads.
    fn make_tiles(&mut self, view: View, rects: &[PixelRect], layout: Layout) -> Vec<Tile> {
        let scene = &self.scene;
        let one = |rect: PixelRect| {
            let (bytes, n) = background_of(scene, view, rect, (rect.width, rect.height), layout, 1);
            (Tile { rect, bytes, used: 0 }, n)
        };
        let made: Vec<(Tile, u64)> = if self.threads <= 1 || rects.len() < 2 {
            rects.iter().map(|&r| one(r)).collect()
        } else {
            let per = rects.len().div_ceil(self.threads);
            std::thread::scope(|scope| {
                let handles: Vec<_> = rects
                    .chunks(per)
                    .map(|chunk| {
                        scope.spawn(move || chunk.iter().map(|&r| one(r)).collect::<Vec<_>>())
                    })
                    .collect();
                handles
                    .into_iter()
                    .flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
                    .collect()
            })
        };
        made.into_iter()
            .map(|(tile, n)| {
                self.counts.filled += n;
                tile
            })
            .collect()
    }

    /// Drops the least recently used tiles (never the current window's) to 3/4 of the cap.
    fn evict(&mut self) {
        let mut by_age: Vec<((u32, u32, Layout), u64, usize)> =
            self.tiles.iter().map(|(id, t)| (*id, t.used, t.bytes.len())).collect();
        by_age.sort_unstable_by_key(|&(_, used, _)| used);
        for (id, used, len) in by_age {
            if self.tile_bytes <= TILE_BYTES_MAX / 4 * 3 || used == self.clock {
                break;
            }
            self.tiles.remove(&id);
            self.tile_bytes -= len;
        }
    }
}

/// The background of `window` seen through `view`, rendered at `size` in packed rows, on up
/// to `threads` threads; and the pixels filled.
fn background_of(
    scene: &Scene,
    view: View,
    window: PixelRect,
    (width, height): (u32, u32),
    layout: Layout,
    threads: usize,
) -> (Vec<u8>, u64) {
    let stride = width as usize * layout.bytes_per_pixel();
    let mut bytes = vec![0u8; stride * height as usize];
    let mut image = ImageMut { data: &mut bytes, width, height, stride, layout };
    let state = FrameState::new(view);
    let n =
        scene.fill(&state, window, &mut image, Fill::Background, threads, &mut Columns::default());
    (bytes, n)
}

/// Copies packed rows into `image` (of the same size and layout), row by row.
fn copy_rows(bytes: &[u8], image: &mut ImageMut<'_>, threads: usize) {
    let row = image.width as usize * image.layout.bytes_per_pixel();
    if image.stride == row {
        crate::render::copy_bytes(&mut image.data[..bytes.len()], bytes, threads);
        return;
    }
    for (oy, src) in bytes.chunks_exact(row).enumerate() {
        let dst = oy * image.stride;
        image.data[dst..dst + row].copy_from_slice(src);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{CameraMotion, SceneConfig, SceneKind};

    fn image_of(buf: &mut [u8], w: u32, h: u32, layout: Layout) -> ImageMut<'_> {
        ImageMut {
            data: buf,
            width: w,
            height: h,
            stride: w as usize * layout.bytes_per_pixel(),
            layout,
        }
    }

    /// Renders `calls` through one renderer and through the per-pixel reference, byte for byte.
    fn same_bytes(config: SceneConfig, calls: &[(u64, PixelRect, u32, u32, Layout)]) -> Renderer {
        same_bytes_on(config, calls, 1)
    }

    fn same_bytes_on(
        config: SceneConfig,
        calls: &[(u64, PixelRect, u32, u32, Layout)],
        threads: usize,
    ) -> Renderer {
        let scene = Scene::new(config).unwrap();
        let mut r = Renderer::new(scene.clone()).with_threads(threads);
        for (n, &(seq, win, w, h, layout)) in calls.iter().enumerate() {
            let len = (w * h) as usize * layout.bytes_per_pixel();
            let (mut a, mut b) = (vec![0x5au8; len], vec![0xa5u8; len]);
            scene.render_per_pixel(seq, win, &mut image_of(&mut a, w, h, layout)).unwrap();
            r.render(seq, win, &mut image_of(&mut b, w, h, layout)).unwrap();
            if let Some(i) = a.iter().zip(&b).position(|(x, y)| x != y) {
                panic!("call {n} (frame {seq}, {win:?} at {w}x{h} {layout:?}): byte {i} differs");
            }
        }
        r
    }

    /// A frame-by-frame stream like the daemon's: the FFoV, then an ROI that moves.
    fn stream(
        sensor: (u32, u32),
        ffov: (u32, u32),
        roi: (u32, u32),
        frames: u64,
    ) -> Vec<(u64, PixelRect, u32, u32, Layout)> {
        let all = PixelRect::new(0, 0, sensor.0, sensor.1);
        let mut calls = Vec::new();
        for seq in 0..frames {
            calls.push((seq, all, ffov.0, ffov.1, Layout::Rgb24));
            // Moves by odd steps, so windows start inside tiles and straddle their edges.
            let x = ((seq * 37) % u64::from(sensor.0 - roi.0)) as u32;
            let y = ((seq * 23) % u64::from(sensor.1 - roi.1)) as u32;
            calls.push((seq, PixelRect::new(x, y, roi.0, roi.1), roi.0, roi.1, Layout::Rgb24));
            // A window read at half scale, moving: never stored.
            calls.push((
                seq,
                PixelRect::new(x, y, 2 * roi.0, roi.1),
                roi.0,
                roi.1 / 2,
                Layout::Rgb24,
            ));
        }
        calls
    }

    #[test]
    fn a_still_camera_gives_the_bytes_of_scene_render_and_draws_its_background_once() {
        let calls = stream((1920, 1080), (480, 270), (480, 270), 24);
        let scene = Scene::new(SceneConfig::default()).unwrap();
        let mut r = same_bytes(SceneConfig::default(), &calls);
        let warm = r.counts();
        // The same windows again, later frames: the tiles and the FFoV's background exist, so
        // only objects are evaluated.
        let mut buf = vec![0u8; 480 * 270 * 3];
        for &(seq, win, w, h, layout) in calls.iter().filter(|c| c.3 == 270) {
            r.render(seq + 100, win, &mut image_of(&mut buf, w, h, layout)).unwrap();
            let mut expect = vec![0u8; buf.len()];
            scene
                .render_per_pixel(seq + 100, win, &mut image_of(&mut expect, w, h, layout))
                .unwrap();
            assert!(buf == expect);
        }
        let c = r.counts();
        let (pixels, evaluated) = (c.pixels - warm.pixels, c.evaluated - warm.evaluated);
        assert!(evaluated * 10 < pixels, "{evaluated} of {pixels} pixels evaluated");
        assert_eq!(c.filled, warm.filled, "no background is drawn again");
        assert!(r.stored_bytes() > 0);
    }

    #[test]
    fn grey_and_rgb_requests_of_the_same_window_are_kept_apart() {
        let all = PixelRect::new(0, 0, 1920, 1080);
        let roi = PixelRect::new(700, 300, 300, 200);
        let mut calls = Vec::new();
        for seq in 0..5 {
            for layout in [Layout::Rgb24, Layout::Grey8] {
                calls.push((seq, all, 320, 180, layout));
                calls.push((seq, roi, 300, 200, layout));
            }
        }
        same_bytes(SceneConfig::default(), &calls);
    }

    #[test]
    fn moving_cameras_give_the_bytes_of_scene_render() {
        let calls = stream((1920, 1080), (240, 135), (200, 120), 6);
        // Full frames: large enough to be shared between threads.
        let all = PixelRect::new(0, 0, 1920, 1080);
        let full: Vec<_> = (0..3).map(|seq| (seq, all, 1920, 1080, Layout::Rgb24)).collect();
        same_bytes_on(SceneConfig::default(), &full, 2);
        let broadcast =
            SceneConfig { seed: 1001, camera: CameraMotion::Broadcast, ..SceneConfig::default() };
        same_bytes(broadcast, &calls);
        let road = SceneConfig {
            seed: 2001,
            kind: SceneKind::Road,
            players: 6,
            text_patches: 5,
            ..SceneConfig::default()
        };
        let r = same_bytes(road, &calls);
        assert_eq!(r.counts().filled, r.counts().pixels, "a street view is never reused");
    }

    #[test]
    fn a_200_mp_sensor_and_a_full_tile_store_give_the_bytes_of_scene_render() {
        let config = SceneConfig {
            sensor_width: 16384,
            sensor_height: 12288,
            fps: 15.0,
            ..SceneConfig::default()
        };
        // Windows at the sensor's far edges (partial tiles), then enough of them to pass the
        // tile store's cap and evict.
        let mut calls = vec![
            (0, PixelRect::new(16384 - 300, 12288 - 200, 300, 200), 300, 200, Layout::Rgb24),
            (1, PixelRect::new(16384 - 300, 12288 - 200, 300, 200), 300, 200, Layout::Rgb24),
        ];
        calls.extend(stream((16384, 12288), (512, 384), (640, 480), 6));
        // Three threads: bands of rows dealt out unevenly.
        let r = same_bytes_on(config, &calls, 3);
        assert!(r.stored_bytes() <= TILE_BYTES_MAX + (512 * 384 * 3) * REQUESTS_MAX);
    }

    #[test]
    fn evicting_keeps_the_current_window_and_the_cap() {
        let config = SceneConfig {
            sensor_width: 16384,
            sensor_height: 12288,
            fps: 15.0,
            ..SceneConfig::default()
        };
        let scene = Scene::new(config).unwrap();
        let mut r = Renderer::new(scene.clone());
        let (w, h) = (4096u32, 3072u32);
        let mut buf = vec![0u8; (w * h * 3) as usize];
        // Frame 0 sets the camera; then three far-apart 38 MB windows of frame 1 fill the
        // store; each call keeps its own tiles.
        for (seq, x, y) in
            [(0, 0, 0), (1, 0, 0), (1, 8192, 0), (1, 0, 6144), (1, 8192, 6144), (1, 12288, 9216)]
        {
            r.render(seq, PixelRect::new(x, y, w, h), &mut image_of(&mut buf, w, h, Layout::Rgb24))
                .unwrap();
            assert!(r.tile_bytes <= TILE_BYTES_MAX, "{} bytes kept", r.tile_bytes);
        }
        let mut expect = vec![0u8; buf.len()];
        scene
            .render_per_pixel(
                1,
                PixelRect::new(12288, 9216, w, h),
                &mut image_of(&mut expect, w, h, Layout::Rgb24),
            )
            .unwrap();
        assert!(buf == expect);
    }
}
