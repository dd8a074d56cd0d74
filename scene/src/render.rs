//! The rasteriser: renders any window of the sensor at any output size.
//!
//! Every output pixel is one sample of the scene at the centre of the sensor area it covers,
//! *prefiltered* for that area (the footprint): edges get their exact one-dimensional box-filter
//! coverage, and texture finer than the footprint fades to its mean. So a 0.25× read-out looks
//! like 4×4 binning, costs one evaluation per output pixel, and a 200 MP sensor costs only the
//! pixels actually read out.

use crate::geometry::PixelRect;
use crate::glyph;
use crate::hash::{lattice, lattice_signed};
use crate::scene::{
    Drawable, FAR_TOUCHLINE, GLYPH_ASPECT, GLYPH_GAP, Kit, MAX_OBJECTS, NEAR_TOUCHLINE, Scene,
    Shape, TEXT_PAD, WORLD_HEIGHT, text_size,
};

/// Pixel layout of a rendered image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Layout {
    /// 3 bytes per pixel: red, green, blue.
    Rgb24,
    /// 1 byte per pixel: luma (BT.601 weights).
    Grey8,
}

impl Layout {
    /// Bytes per pixel.
    pub const fn bytes_per_pixel(self) -> usize {
        match self {
            Layout::Rgb24 => 3,
            Layout::Grey8 => 1,
        }
    }
}

/// A mutable image in caller-owned memory (for example a loaned shared-memory sample).
#[derive(Debug)]
pub struct ImageMut<'a> {
    /// Pixel rows, `stride` bytes apart.
    pub data: &'a mut [u8],
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes from one row to the next (at least `width × bytes per pixel`).
    pub stride: usize,
    /// Pixel layout.
    pub layout: Layout,
}

/// Why a render request was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RenderError {
    /// The window is empty or reaches past the sensor.
    #[error("window {window:?} is empty or outside the {sensor_width}x{sensor_height} sensor")]
    Window {
        /// The requested window.
        window: PixelRect,
        /// Sensor width.
        sensor_width: u32,
        /// Sensor height.
        sensor_height: u32,
    },
    /// The output image is empty, its stride too small, or its buffer too short.
    #[error("output image {width}x{height} (stride {stride}) does not fit a {len}-byte buffer")]
    Image {
        /// Output width.
        width: u32,
        /// Output height.
        height: u32,
        /// Output stride in bytes.
        stride: usize,
        /// Buffer length in bytes.
        len: usize,
    },
}

type Rgb = [f32; 3];

const LINE_HALF_WIDTH: f32 = 2.5;
const LINE_COLOUR: Rgb = [0.93, 0.94, 0.92];
const STRIPE_WIDTH: f32 = 96.0;
const STRIPE_LIGHT: Rgb = [0.31, 0.58, 0.25];
const STRIPE_DARK: Rgb = [0.26, 0.51, 0.21];
const STAND_END: f32 = 0.085 * WORLD_HEIGHT;
const BOARD_BLOCK: f32 = 170.0;
const CROWD_CELL: f32 = 3.0;
const GRAIN_CELL: f32 = 1.6;
const COARSE_CELL: f32 = 40.0;
const CROWD: [Rgb; 6] = [
    [0.75, 0.2, 0.2],
    [0.2, 0.3, 0.7],
    [0.85, 0.85, 0.8],
    [0.15, 0.15, 0.15],
    [0.8, 0.7, 0.25],
    [0.35, 0.5, 0.35],
];
const CROWD_MEAN: Rgb = [0.517, 0.442, 0.375];
const BOARDS: [Rgb; 5] =
    [[0.1, 0.2, 0.6], [0.85, 0.2, 0.1], [0.95, 0.75, 0.1], [0.1, 0.55, 0.3], [0.2, 0.2, 0.2]];

/// One-dimensional box-filter coverage of the strip `[-half, half]` by a footprint of width
/// `f` centred at distance `d` from the strip's centre line.
#[inline]
fn strip_coverage(d: f32, half: f32, f: f32) -> f32 {
    let lo = (d - 0.5 * f).max(-half);
    let hi = (d + 0.5 * f).min(half);
    ((hi - lo) / f).clamp(0.0, 1.0)
}

/// Coverage of a solid shape from its signed distance (negative inside).
#[inline]
fn edge_coverage(sd: f32, f: f32) -> f32 {
    (0.5 - sd / f).clamp(0.0, 1.0)
}

/// `floor` without a libm call (baseline x86-64 has no SSE4.1 `roundss`).
#[inline]
fn floor_i32(v: f32) -> i32 {
    let i = v as i32;
    if (i as f32) > v { i - 1 } else { i }
}

#[inline]
fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

/// Signed distance to a rounded box centred at `(cx, cy)` with half sizes `(hx, hy)`.
#[inline]
fn sd_box(px: f32, py: f32, cx: f32, cy: f32, hx: f32, hy: f32, r: f32) -> f32 {
    let qx = (px - cx).abs() - (hx - r);
    let qy = (py - cy).abs() - (hy - r);
    let ox = qx.max(0.0);
    let oy = qy.max(0.0);
    (ox * ox + oy * oy).sqrt() + qx.max(qy).min(0.0) - r
}

#[inline]
fn sd_circle(px: f32, py: f32, cx: f32, cy: f32, r: f32) -> f32 {
    ((px - cx) * (px - cx) + (py - cy) * (py - cy)).sqrt() - r
}

/// A straight pitch marking from `a` to `b`.
#[derive(Debug, Clone, Copy)]
struct Segment {
    ax: f32,
    ay: f32,
    bx: f32,
    by: f32,
}

impl Segment {
    fn distance(&self, px: f32, py: f32) -> f32 {
        let (dx, dy) = (self.bx - self.ax, self.by - self.ay);
        let len2 = dx * dx + dy * dy;
        let t = if len2 > 0.0 {
            (((px - self.ax) * dx + (py - self.ay) * dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (ex, ey) = (px - self.ax - t * dx, py - self.ay - t * dy);
        (ex * ex + ey * ey).sqrt()
    }

    fn y_range(&self) -> (f32, f32) {
        (self.ay.min(self.by), self.ay.max(self.by))
    }
}

/// The fixed pitch markings of a world of width `ww`.
fn markings(ww: f32) -> ([Segment; 9], (f32, f32, f32)) {
    let top = FAR_TOUCHLINE * WORLD_HEIGHT;
    let bottom = NEAR_TOUCHLINE * WORLD_HEIGHT;
    let (bx0, by0, bx1, by1) = (0.14 * ww, 0.34 * WORLD_HEIGHT, 0.86 * ww, 0.8 * WORLD_HEIGHT);
    let s = |ax, ay, bx, by| Segment { ax, ay, bx, by };
    (
        [
            s(0.0, top, ww, top),
            s(0.0, bottom, ww, bottom),
            s(0.5 * ww, top, 0.5 * ww, bottom),
            s(bx0, by0, bx0, by1),
            s(0.0, by0, bx0, by0),
            s(0.0, by1, bx0, by1),
            s(bx1, by0, bx1, by1),
            s(bx1, by0, ww, by0),
            s(bx1, by1, ww, by1),
        ],
        (0.5 * ww, 0.56 * WORLD_HEIGHT, 0.13 * WORLD_HEIGHT),
    )
}

struct Background<'a> {
    seed: u32,
    f: f32,
    marks: &'a [Segment; 9],
    circle: (f32, f32, f32),
}

/// Per-row state of the background: what depends on `y` only, and a one-cell cache of the
/// coarse noise lattice (a cell spans many output pixels, so its corners are hashed once).
struct BackgroundRow<'a> {
    bg: &'a Background<'a>,
    y: f32,
    crowd_row: i32,
    grain_row: i32,
    inv_f: f32,
    coarse_row: i32,
    coarse_fy: f32,
    cached_cell: i32,
    cached: (f32, f32, f32, f32),
    marks: [u8; 9],
    n_marks: usize,
    circle_row: bool,
    grain_amp: f32,
    crowd_mix: f32,
}

impl<'a> BackgroundRow<'a> {
    fn new(bg: &'a Background<'a>, y: f32) -> Self {
        let f = bg.f;
        let mut marks = [0u8; 9];
        let mut n_marks = 0;
        for (i, m) in bg.marks.iter().enumerate() {
            let (lo, hi) = m.y_range();
            if y >= lo - LINE_HALF_WIDTH - f && y <= hi + LINE_HALF_WIDTH + f {
                marks[n_marks] = i as u8;
                n_marks += 1;
            }
        }
        let gy = y * (1.0 / COARSE_CELL);
        Self {
            bg,
            y,
            crowd_row: floor_i32(y * (1.0 / CROWD_CELL)),
            grain_row: floor_i32(y * (1.0 / GRAIN_CELL)),
            inv_f: 1.0 / f,
            coarse_row: floor_i32(gy),
            coarse_fy: gy - floor_i32(gy) as f32,
            cached_cell: i32::MIN,
            cached: (0.0, 0.0, 0.0, 0.0),
            marks,
            n_marks,
            circle_row: (y - bg.circle.1).abs() <= bg.circle.2 + LINE_HALF_WIDTH + f,
            grain_amp: 0.05 * (GRAIN_CELL / f).min(1.0),
            crowd_mix: (CROWD_CELL / f).min(1.0),
        }
    }

    #[inline]
    fn coarse_noise(&mut self, x: f32) -> f32 {
        let gx = x * (1.0 / COARSE_CELL);
        let ix = floor_i32(gx);
        let fx = gx - ix as f32;
        if ix != self.cached_cell {
            let (s, iy) = (self.bg.seed, self.coarse_row);
            self.cached = (
                lattice_signed(s, ix, iy),
                lattice_signed(s, ix + 1, iy),
                lattice_signed(s, ix, iy + 1),
                lattice_signed(s, ix + 1, iy + 1),
            );
            self.cached_cell = ix;
        }
        let (a, b, c, d) = self.cached;
        let top = a + (b - a) * fx;
        let bot = c + (d - c) * fx;
        top + (bot - top) * self.coarse_fy
    }

    #[inline]
    fn colour(&mut self, x: f32) -> Rgb {
        let bg = self.bg;
        let (f, y) = (bg.f, self.y);
        if y < STAND_END {
            // The crowd: one random colour per cell, fading to its mean when cells get small.
            let h = lattice(bg.seed ^ 0x51ab, floor_i32(x * (1.0 / CROWD_CELL)), self.crowd_row);
            let shade = 0.45 + 0.55 * ((h >> 8) & 0xff) as f32 / 255.0;
            let c = CROWD[(h % 6) as usize];
            let cell = [c[0] * shade, c[1] * shade, c[2] * shade];
            return mix(CROWD_MEAN, cell, self.crowd_mix);
        }
        if y < FAR_TOUCHLINE * WORLD_HEIGHT - LINE_HALF_WIDTH - 1.0 {
            let block = floor_i32(x * (1.0 / BOARD_BLOCK));
            return BOARDS[(lattice(bg.seed ^ 0xb0a2, block, 0) % 5) as usize];
        }
        // The pitch: mowing stripes, smooth patches and fine grass grain.
        let s = x * (1.0 / STRIPE_WIDTH);
        let fl = floor_i32(s);
        let fr = s - fl as f32;
        let dist = fr.min(1.0 - fr) * STRIPE_WIDTH;
        let (own, other) =
            if fl & 1 == 0 { (STRIPE_LIGHT, STRIPE_DARK) } else { (STRIPE_DARK, STRIPE_LIGHT) };
        let mut c = mix(other, own, (0.5 + dist * self.inv_f).min(1.0));
        let coarse = 0.035 * self.coarse_noise(x);
        let grain = self.grain_amp
            * lattice_signed(bg.seed ^ 0x9a1e, floor_i32(x * (1.0 / GRAIN_CELL)), self.grain_row);
        let n = coarse + grain;
        c = [c[0] + n, c[1] + n, c[2] + 0.6 * n];
        let mut line = 0.0f32;
        let reach = LINE_HALF_WIDTH + f;
        for &i in &self.marks[..self.n_marks] {
            let m = &bg.marks[i as usize];
            if x < m.ax.min(m.bx) - reach || x > m.ax.max(m.bx) + reach {
                continue;
            }
            let d = m.distance(x, y);
            line = line.max(strip_coverage(d, LINE_HALF_WIDTH, f));
        }
        if self.circle_row {
            let (cx, cy, r) = bg.circle;
            let d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
            let (inner, outer) = ((r - reach).max(0.0), r + reach);
            if d2 >= inner * inner && d2 <= outer * outer {
                let d = (d2.sqrt() - r).abs();
                line = line.max(strip_coverage(d, LINE_HALF_WIDTH, f));
            }
        }
        if line > 0.0 { mix(c, LINE_COLOUR, line) } else { c }
    }
}

#[inline]
fn draw_person(c: Rgb, x: f32, y: f32, f: f32, foot: (f32, f32), scale: f32, kit: &Kit) -> Rgb {
    let lx = (x - foot.0) / scale;
    let ly = (y - foot.1) / scale;
    let fl = f / scale;
    let socks = [kit.jersey[0] * 0.8, kit.jersey[1] * 0.8, kit.jersey[2] * 0.8];
    let mut c = c;
    for cx in [-4.6f32, 4.6] {
        c = mix(c, kit.skin, edge_coverage(sd_box(lx, ly, cx, -17.5, 3.4, 8.5, 1.0), fl));
        c = mix(c, socks, edge_coverage(sd_box(lx, ly, cx, -4.5, 3.6, 4.5, 1.0), fl));
    }
    c = mix(c, kit.shorts, edge_coverage(sd_box(lx, ly, 0.0, -30.5, 9.5, 6.5, 2.0), fl));
    c = mix(c, kit.jersey, edge_coverage(sd_box(lx, ly, 0.0, -46.5, 11.5, 11.5, 4.0), fl));
    c = mix(c, kit.skin, edge_coverage(sd_circle(lx, ly, 0.0, -64.5, 7.0), fl));
    mix(c, [0.12, 0.09, 0.07], edge_coverage(sd_circle(lx, ly, 0.0, -68.5, 5.0), fl))
}

#[inline]
fn draw_ball(c: Rgb, x: f32, y: f32, f: f32, centre: (f32, f32), r: f32, spin: f32) -> Rgb {
    let cov = edge_coverage(sd_circle(x, y, centre.0, centre.1, r), f);
    if cov <= 0.0 {
        return c;
    }
    let shade = 1.0 - 0.22 * ((y - centre.1) / r).clamp(-1.0, 1.0);
    let mut ball = [0.95 * shade, 0.95 * shade, 0.93 * shade];
    for k in 0..3 {
        let a = spin + k as f32 * (std::f32::consts::TAU / 3.0);
        let (sx, sy) = (centre.0 + 0.5 * r * a.cos(), centre.1 + 0.5 * r * a.sin());
        ball = mix(ball, [0.08, 0.08, 0.08], edge_coverage(sd_circle(x, y, sx, sy, 0.28 * r), f));
    }
    mix(c, ball, cov)
}

#[inline]
fn draw_text(
    c: Rgb,
    x: f32,
    y: f32,
    f: f32,
    origin: (f32, f32),
    glyph_h: f32,
    label: &[u8],
) -> Rgb {
    let (w, h) = text_size(glyph_h, label.len());
    let (cx, cy) = (origin.0 + 0.5 * w, origin.1 + 0.5 * h);
    let border = 0.08 * glyph_h;
    let outer = edge_coverage(sd_box(x, y, cx, cy, 0.5 * w, 0.5 * h, 0.0), f);
    if outer <= 0.0 {
        return c;
    }
    let inner = edge_coverage(sd_box(x, y, cx, cy, 0.5 * w - border, 0.5 * h - border, 0.0), f);
    let mut board = mix([0.1, 0.1, 0.12], [0.96, 0.96, 0.94], inner);
    // Characters: the one the sample falls in, plus its nearer neighbour for wide footprints.
    let gw = GLYPH_ASPECT * glyph_h;
    let pitch = (GLYPH_ASPECT + GLYPH_GAP) * glyph_h;
    let gx = x - origin.0 - TEXT_PAD * glyph_h;
    let gy = y - origin.1 - TEXT_PAD * glyph_h;
    let j = floor_i32(gx / pitch);
    let local = gx - j as f32 * pitch;
    let neighbour = if local > 0.5 * (gw + pitch) { j + 1 } else { j - 1 };
    let half_stroke = 0.09 * glyph_h;
    let mut ink = 0.0f32;
    for g in [j, neighbour] {
        if g < 0 || g as usize >= label.len() {
            continue;
        }
        let code = glyph::ALPHABET.iter().position(|&a| a == label[g as usize]).unwrap_or(0);
        let mask = glyph::strokes(code as u8);
        let d = glyph::distance(mask, gx - g as f32 * pitch, gy, gw, glyph_h);
        ink = ink.max(strip_coverage(d, half_stroke, f));
    }
    board = mix(board, [0.05, 0.05, 0.07], ink * inner);
    mix(c, board, outer)
}

#[inline]
fn to_u8(v: f32) -> u8 {
    (v * 255.0 + 0.5).clamp(0.0, 255.0) as u8
}

impl Scene {
    /// Renders frame `sequence`, the sensor window `window`, scaled to the size of `image`.
    ///
    /// Output pixel `(i, j)` shows the sensor area
    /// `window.x + i·sx .. window.x + (i+1)·sx` (and likewise in `y`), where
    /// `sx = window.width / image.width`. The same inputs always give the same bytes.
    ///
    /// # Errors
    /// [`RenderError`] when the window does not fit the sensor or the image does not fit its
    /// buffer. Nothing is written then.
    pub fn render(
        &self,
        sequence: u64,
        window: PixelRect,
        image: &mut ImageMut<'_>,
    ) -> Result<(), RenderError> {
        let cfg = self.config();
        if window.is_empty() || !window.fits_in(cfg.sensor_width, cfg.sensor_height) {
            return Err(RenderError::Window {
                window,
                sensor_width: cfg.sensor_width,
                sensor_height: cfg.sensor_height,
            });
        }
        let bpp = image.layout.bytes_per_pixel();
        let row_bytes = image.width as usize * bpp;
        let needed = if image.height == 0 {
            0
        } else {
            (image.height as usize - 1) * image.stride + row_bytes
        };
        if image.width == 0
            || image.height == 0
            || image.stride < row_bytes
            || image.data.len() < needed
        {
            return Err(RenderError::Image {
                width: image.width,
                height: image.height,
                stride: image.stride,
                len: image.data.len(),
            });
        }

        let state = self.frame(sequence);
        let k = self.world_per_px();
        let sx = window.width as f32 / image.width as f32;
        let sy = window.height as f32 / image.height as f32;
        let f = sx.max(sy) * k;
        let (marks, circle) = markings(self.world_width());
        let bg = Background { seed: self.seed32(), f, marks: &marks, circle };
        let items: [Option<&Drawable>; MAX_OBJECTS] = {
            let mut a = [None; MAX_OBJECTS];
            for (slot, d) in a.iter_mut().zip(state.iter()) {
                *slot = Some(d);
            }
            a
        };

        for oy in 0..image.height {
            let y = (window.y as f32 + (oy as f32 + 0.5) * sy) * k;
            let mut row_items = [0u8; MAX_OBJECTS];
            let mut n_items = 0;
            for (i, d) in items.iter().enumerate() {
                if let Some(d) = d
                    && y >= d.bounds.1 - f
                    && y <= d.bounds.3 + f
                {
                    row_items[n_items] = i as u8;
                    n_items += 1;
                }
            }
            let mut bg_row = BackgroundRow::new(&bg, y);
            let row_start = oy as usize * image.stride;
            let row = &mut image.data[row_start..row_start + row_bytes];
            for (ox, px) in row.chunks_exact_mut(bpp).enumerate() {
                let x = (window.x as f32 + (ox as f32 + 0.5) * sx) * k;
                let mut c = bg_row.colour(x);
                for &i in &row_items[..n_items] {
                    let Some(d) = items[i as usize] else { continue };
                    if x < d.bounds.0 - f || x > d.bounds.2 + f {
                        continue;
                    }
                    c = match d.shape {
                        Shape::Person { foot, scale, ref kit } => {
                            draw_person(c, x, y, f, foot, scale, kit)
                        }
                        Shape::Ball { centre, radius, spin } => {
                            draw_ball(c, x, y, f, centre, radius, spin)
                        }
                        Shape::Text { origin, glyph_h, ref label, len } => {
                            draw_text(c, x, y, f, origin, glyph_h, &label[..len as usize])
                        }
                    };
                }
                match image.layout {
                    Layout::Rgb24 => {
                        px[0] = to_u8(c[0]);
                        px[1] = to_u8(c[1]);
                        px[2] = to_u8(c[2]);
                    }
                    Layout::Grey8 => {
                        px[0] = to_u8(0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]);
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{ObjectClass, SceneConfig};

    fn render(scene: &Scene, seq: u64, window: PixelRect, w: u32, h: u32) -> Vec<u8> {
        let mut buf = vec![0u8; (w * h * 3) as usize];
        let mut img = ImageMut {
            data: &mut buf,
            width: w,
            height: h,
            stride: w as usize * 3,
            layout: Layout::Rgb24,
        };
        scene.render(seq, window, &mut img).unwrap();
        buf
    }

    #[test]
    fn same_inputs_same_bytes_and_frames_differ() {
        let s = Scene::new(SceneConfig::default()).unwrap();
        let full = PixelRect::new(0, 0, 1920, 1080);
        let a = render(&s, 5, full, 480, 270);
        let b = render(&Scene::new(SceneConfig::default()).unwrap(), 5, full, 480, 270);
        assert_eq!(a, b);
        let c = render(&s, 6, full, 480, 270);
        assert_ne!(a, c);
        let other_seed = Scene::new(SceneConfig { seed: 2, ..SceneConfig::default() }).unwrap();
        assert_ne!(a, render(&other_seed, 5, full, 480, 270));
    }

    #[test]
    fn a_window_at_full_resolution_matches_the_same_pixels_of_a_bigger_window() {
        let s = Scene::new(SceneConfig::default()).unwrap();
        let big = render(&s, 9, PixelRect::new(600, 300, 200, 100), 200, 100);
        let small = render(&s, 9, PixelRect::new(650, 320, 40, 30), 40, 30);
        for row in 0..30 {
            let b0 = ((20 + row) * 200 + 50) * 3;
            assert_eq!(&big[b0..b0 + 120], &small[row * 120..row * 120 + 120]);
        }
    }

    #[test]
    fn downsampled_view_approximates_the_mean_of_full_resolution() {
        let s = Scene::new(SceneConfig::default()).unwrap();
        let win = PixelRect::new(400, 500, 160, 120);
        let full = render(&s, 3, win, 160, 120);
        let quarter = render(&s, 3, win, 40, 30);
        let mean = |v: &[u8]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
        assert!(
            (mean(&full) - mean(&quarter)).abs() < 6.0,
            "{} vs {}",
            mean(&full),
            mean(&quarter)
        );
    }

    #[test]
    fn objects_are_visible_where_ground_truth_says() {
        let s = Scene::new(SceneConfig::default()).unwrap();
        let mut gt = Vec::new();
        s.ground_truth(40, &mut gt);
        let ball = gt.iter().find(|g| g.class == ObjectClass::Ball).unwrap().bbox;
        let (cx, cy) = ball.centre();
        let win = PixelRect::centred_at(cx as f64, cy as f64, 64, 64, 1920, 1080);
        let crop = render(&s, 40, win, 64, 64);
        // The ball is near-white; the grass never is.
        let bright = crop.chunks(3).filter(|p| p.iter().all(|&c| c > 200)).count();
        assert!(bright > 20, "only {bright} bright pixels around the ball");
    }

    #[test]
    fn grey_is_luma_of_rgb() {
        let s = Scene::new(SceneConfig::default()).unwrap();
        let win = PixelRect::new(0, 0, 1920, 1080);
        let mut grey = vec![0u8; 64 * 36];
        let mut img =
            ImageMut { data: &mut grey, width: 64, height: 36, stride: 64, layout: Layout::Grey8 };
        s.render(0, win, &mut img).unwrap();
        let rgb = render(&s, 0, win, 64, 36);
        for (g, p) in grey.iter().zip(rgb.chunks(3)) {
            let l = 0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2]);
            assert!((f32::from(*g) - l).abs() <= 2.0);
        }
    }

    #[test]
    fn refuses_bad_requests_without_writing() {
        let s = Scene::new(SceneConfig::default()).unwrap();
        let mut buf = vec![7u8; 100];
        let mut img =
            ImageMut { data: &mut buf, width: 10, height: 10, stride: 30, layout: Layout::Rgb24 };
        assert!(matches!(
            s.render(0, PixelRect::new(0, 0, 10, 10), &mut img),
            Err(RenderError::Image { .. })
        ));
        let mut img =
            ImageMut { data: &mut buf, width: 5, height: 5, stride: 15, layout: Layout::Rgb24 };
        assert!(matches!(
            s.render(0, PixelRect::new(1915, 0, 10, 10), &mut img),
            Err(RenderError::Window { .. })
        ));
        assert!(buf.iter().all(|&b| b == 7));
    }
}
