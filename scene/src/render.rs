//! The rasteriser: renders any window of the sensor at any output size.
//!
//! Every output pixel is one sample of the scene at the centre of the sensor area it covers,
//! *prefiltered* for that area (the footprint): edges get their exact one-dimensional box-filter
//! coverage, and texture finer than the footprint fades to its mean. So a 0.25× read-out looks
//! like 4×4 binning, costs one evaluation per output pixel, and a 200 MP sensor costs only the
//! pixels actually read out.

use crate::font;
use crate::geometry::PixelRect;
use crate::hash::{lattice, lattice_signed};
use crate::road::{CAMERA_HEIGHT, ROAD_HALF_WIDTH, RoadView};
use crate::scene::{
    Drawable, FrameState, IMAGE_HEIGHT, Kit, MAX_OBJECTS, Scene, Shape, TextPatch, View,
};
use crate::soccer::{FAR_TOUCHLINE, NEAR_TOUCHLINE, STAND_END};

mod fill;
mod lanes;
pub(crate) use fill::{Columns, Fill};

const WORLD_HEIGHT: f32 = IMAGE_HEIGHT;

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

impl<'a> ImageMut<'a> {
    /// Packed RGB24 rows (`stride` = 3 × `width`) in `data`.
    pub fn rgb24(data: &'a mut [u8], width: u32, height: u32) -> Self {
        Self { data, width, height, stride: width as usize * 3, layout: Layout::Rgb24 }
    }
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

/// The lens's blur, in sensor pixels (the width of the box it adds to every pixel's
/// footprint): full-resolution read-outs are a little soft, as a real camera's are.
const LENS_BLUR_PX: f32 = 0.8;

const LINE_HALF_WIDTH: f32 = 2.5;
const LINE_COLOUR: Rgb = [0.93, 0.94, 0.92];
const STRIPE_WIDTH: f32 = 96.0;
const STRIPE_LIGHT: Rgb = [0.31, 0.58, 0.25];
const STRIPE_DARK: Rgb = [0.26, 0.51, 0.21];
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

struct Background {
    seed: u32,
    f: f32,
    marks: [Segment; 9],
    circle: (f32, f32, f32),
}

/// Per-row state of the background: what depends on `y` only, and a one-cell cache of the
/// coarse noise lattice (a cell spans many output pixels, so its corners are hashed once).
struct BackgroundRow<'a> {
    bg: &'a Background,
    y: f32,
    crowd_row: i32,
    grain_row: i32,
    inv_f: f32,
    coarse: CellCache,
    marks: [u8; 9],
    n_marks: usize,
    circle_row: bool,
    grain_amp: f32,
    crowd_mix: f32,
}

impl<'a> BackgroundRow<'a> {
    fn new(bg: &'a Background, y: f32) -> Self {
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
            coarse: CellCache::new(bg.seed, floor_i32(gy), gy - floor_i32(gy) as f32),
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
        self.coarse_at(ix, gx - ix as f32)
    }

    /// The coarse noise in lattice cell `ix` of this row, `fx` of the way across it.
    #[inline]
    fn coarse_at(&mut self, ix: i32, fx: f32) -> f32 {
        self.coarse.at(ix, fx)
    }
}

/// Bilinear value noise between two rows of the unit lattice (`row` and `row + 1`, `fy` of
/// the way down), with the four corners of the last cell asked for kept: a cell spans many
/// output pixels, so its corners are hashed once.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CellCache {
    pub(crate) seed: u32,
    pub(crate) row: i32,
    pub(crate) fy: f32,
    cell: i32,
    corners: (f32, f32, f32, f32),
}

impl CellCache {
    pub(crate) fn new(seed: u32, row: i32, fy: f32) -> Self {
        Self { seed, row, fy, cell: i32::MIN, corners: (0.0, 0.0, 0.0, 0.0) }
    }

    /// The noise in lattice cell `ix`, `fx` of the way across it.
    #[inline]
    pub(crate) fn at(&mut self, ix: i32, fx: f32) -> f32 {
        if ix != self.cell {
            let (s, iy) = (self.seed, self.row);
            self.corners = (
                lattice_signed(s, ix, iy),
                lattice_signed(s, ix + 1, iy),
                lattice_signed(s, ix, iy + 1),
                lattice_signed(s, ix + 1, iy + 1),
            );
            self.cell = ix;
        }
        let (a, b, c, d) = self.corners;
        let top = a + (b - a) * fx;
        let bot = c + (d - c) * fx;
        top + (bot - top) * self.fy
    }
}

impl<'a> BackgroundRow<'a> {
    #[inline]
    fn colour(&mut self, x: f32) -> Rgb {
        let bg = self.bg;
        let y = self.y;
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
        self.lines_over(x, c)
    }

    /// The pitch markings and the centre circle at `x` of this row, over the grass `c`
    /// (always inlined: [`Self::colour`] compiles as it did with this code written in it).
    #[inline(always)]
    fn lines_over(&self, x: f32, c: Rgb) -> Rgb {
        let bg = self.bg;
        let (f, y) = (bg.f, self.y);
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

/// The background of one output row: the pitch (in world units) or the street.
enum RowBackground<'a> {
    Pitch(BackgroundRow<'a>),
    Road(RoadRow),
}

/// Bilinear value noise in `[-1, 1]` on the unit lattice.
#[inline]
fn value_noise(seed: u32, x: f32, y: f32) -> f32 {
    let (ix, iy) = (floor_i32(x), floor_i32(y));
    let (tx, ty) = (x - ix as f32, y - iy as f32);
    let (a, b) = (lattice_signed(seed, ix, iy), lattice_signed(seed, ix + 1, iy));
    let (c, d) = (lattice_signed(seed, ix, iy + 1), lattice_signed(seed, ix + 1, iy + 1));
    let top = a + (b - a) * tx;
    let bot = c + (d - c) * tx;
    top + (bot - top) * ty
}

/// A sign's post: a grey vertical bar from `top` to `bottom` at `x`.
#[inline]
fn draw_pole(c: Rgb, x: f32, y: f32, f: f32, (px, top, bottom, half): (f32, f32, f32, f32)) -> Rgb {
    let across = strip_coverage(x - px, half, f);
    let along = strip_coverage(y - 0.5 * (top + bottom), 0.5 * (bottom - top), f);
    mix(c, [0.35, 0.36, 0.38], across * along)
}

/// Box-filtered coverage of a periodic pattern: "on" for the first `on` of every `period`,
/// averaged over a footprint of width `f` centred at `z` (exact for the square wave).
#[inline]
fn periodic_box(z: f32, period: f32, on: f32, f: f32) -> f32 {
    let cumulative = |z: f32| {
        let k = (z / period).floor();
        k * on + (z - k * period).min(on)
    };
    if f <= 1e-6 {
        return if z - (z / period).floor() * period < on { 1.0 } else { 0.0 };
    }
    if f >= 4.0 * period {
        return on / period; // many periods under the footprint: their mean
    }
    ((cumulative(z + 0.5 * f) - cumulative(z - 0.5 * f)) / f).clamp(0.0, 1.0)
}

const SKY_TOP: Rgb = [0.42, 0.60, 0.84];
const SKY_HORIZON: Rgb = [0.80, 0.86, 0.92];
const HAZE: Rgb = [0.74, 0.78, 0.82];
const ASPHALT: Rgb = [0.27, 0.27, 0.29];
const PAVEMENT: Rgb = [0.58, 0.57, 0.54];
const MARKING: Rgb = [0.93, 0.93, 0.90];
const FACADES: [Rgb; 6] = [
    [0.72, 0.62, 0.50],
    [0.60, 0.36, 0.30],
    [0.80, 0.78, 0.72],
    [0.50, 0.52, 0.56],
    [0.78, 0.70, 0.52],
    [0.44, 0.40, 0.38],
];
const GLASS: Rgb = [0.20, 0.26, 0.33];
/// Length of one building along the street (m).
const BUILDING_M: f32 = 16.0;

/// The building at distance `z` (m, from the start) on `side` (0 left, 1 right): its height
/// (m), facade colour and hash.
#[inline]
fn building(v: &RoadView, side: u32, z: f32) -> (f32, Rgb, u32) {
    let seg = (z / BUILDING_M).floor() as i32;
    let h = lattice(v.seed ^ 0xb17d ^ side, seg, 7);
    let height = 7.0 + 15.0 * ((h >> 8) & 0xff) as f32 / 255.0;
    (height, FACADES[(h % FACADES.len() as u32) as usize], h)
}

/// Per-row state of the street background.
struct RoadRow {
    v: RoadView,
    y: f32,
    f: f32,
    /// Distance of the road surface seen in this row (infinite above the horizon).
    ground_z: f32,
    haze: f32,
    sky: Rgb,
}

impl RoadRow {
    fn new(v: &RoadView, y: f32, f: f32) -> Self {
        let below = y - v.horizon;
        let ground_z = if below > 0.0 { v.focal * CAMERA_HEIGHT / below } else { f32::INFINITY };
        let t = ((v.horizon - y) / v.horizon).clamp(0.0, 1.0);
        Self {
            v: *v,
            y,
            f,
            ground_z,
            haze: 1.0 - (-ground_z.min(400.0) / 180.0).exp(),
            sky: mix(SKY_HORIZON, SKY_TOP, t.sqrt()),
        }
    }

    #[inline]
    fn building(&self, side: u32, z: f32) -> (f32, Rgb, u32) {
        building(&self.v, side, z)
    }

    fn wall(&self, side: u32, z_rel: f32, y_m: f32, xw_rel: f32) -> Option<Rgb> {
        let z = z_rel + self.v.travelled;
        let (height, facade, h) = self.building(side, z);
        if y_m > height {
            return None;
        }
        // Footprints on the wall: vertical, and along the street (very oblique).
        let fy = self.f * z_rel / self.v.focal;
        let fz = self.f * z_rel * z_rel / (self.v.focal * xw_rel.abs().max(0.1));
        let mut c = facade;
        if y_m < 3.2 {
            // Shop fronts: dark glass between pillars.
            let glass =
                periodic_box(z - 0.6, 4.0, 3.0, fz) * periodic_box(y_m - 0.3, 10.0, 2.4, fy);
            c = mix([facade[0] * 0.7, facade[1] * 0.7, facade[2] * 0.7], GLASS, glass);
        } else if y_m < height - 1.0 {
            let style = (h >> 16) % 3;
            let (pitch, width) = [(3.0, 1.5), (2.4, 1.2), (4.0, 2.6)][style as usize];
            let window = periodic_box(z, pitch, width, fz) * periodic_box(y_m - 3.8, 3.2, 1.6, fy);
            c = mix(facade, GLASS, window);
        }
        let haze = 1.0 - (-z_rel / 180.0).exp();
        Some(mix(c, HAZE, haze))
    }

    fn ground(&self, x: f32) -> Rgb {
        let z_rel = self.ground_z;
        let xm = (x - self.v.cx) * z_rel / self.v.focal + self.v.lateral;
        let z = z_rel + self.v.travelled;
        let fx = self.f * z_rel / self.v.focal;
        let fz = self.f * z_rel * z_rel / (self.v.focal * CAMERA_HEIGHT);
        let ax = xm.abs();
        let mut c = if ax < ROAD_HALF_WIDTH {
            // Smooth wear over half-metre cells, fading where a pixel covers many of them.
            let n = value_noise(self.v.seed ^ 0xa5f1, xm * 2.0, z * 2.0);
            let grain = 0.025 * n * (0.5 / fx.max(0.5)).min(1.0) * (0.5 / fz.max(0.5)).min(1.0);
            let mut c = [ASPHALT[0] + grain, ASPHALT[1] + grain, ASPHALT[2] + grain];
            // Kerb lines, and the dashed centre line (3 m in every 12 m).
            let edge = strip_coverage(ax - (ROAD_HALF_WIDTH - 0.25), 0.08, fx);
            let centre = strip_coverage(xm, 0.07, fx) * periodic_box(z, 12.0, 3.0, fz);
            c = mix(c, MARKING, edge.max(centre));
            c
        } else {
            let kerb = strip_coverage(ax - ROAD_HALF_WIDTH - 0.1, 0.1, fx);
            let joints =
                1.0 - 0.25 * periodic_box(z, 0.8, 0.05, fz) - 0.2 * periodic_box(xm, 0.8, 0.05, fx);
            let p = [PAVEMENT[0] * joints, PAVEMENT[1] * joints, PAVEMENT[2] * joints];
            mix(p, [0.72, 0.72, 0.70], kerb)
        };
        c = mix(c, HAZE, self.haze);
        c
    }

    #[inline]
    fn colour(&self, x: f32) -> Rgb {
        let xr = x - self.v.cx;
        // The building front on this side, if the ray meets it before the ground.
        let (side, wall_x) = if xr < 0.0 { (0u32, self.v.walls.0) } else { (1, self.v.walls.1) };
        let xw_rel = wall_x - self.v.lateral;
        if xr.abs() > 1e-3 && xr * xw_rel > 0.0 {
            let z_wall = self.v.focal * xw_rel / xr;
            if z_wall < self.ground_z {
                let y_m = CAMERA_HEIGHT - (self.y - self.v.horizon) * z_wall / self.v.focal;
                if let Some(c) = self.wall(side, z_wall, y_m, xw_rel) {
                    return c;
                }
                if self.ground_z.is_infinite() {
                    return self.sky;
                }
            }
        }
        if self.ground_z.is_finite() { self.ground(x) } else { self.sky }
    }
}

/// Coverage of a rounded box (see [`sd_box`]) by a footprint of width `f`, with the box
/// evaluated only where the footprint can reach it: a point more than `f` outside the box's
/// bounds in `x` or `y` is at least that far from the box, where the coverage is exactly 0.
/// So the value is the same as `edge_coverage(sd_box(..), f)` everywhere.
#[inline]
#[allow(clippy::too_many_arguments)]
fn box_coverage(px: f32, py: f32, cx: f32, cy: f32, hx: f32, hy: f32, r: f32, f: f32) -> f32 {
    if (px - cx).abs() - hx > f || (py - cy).abs() - hy > f {
        return 0.0;
    }
    edge_coverage(sd_box(px, py, cx, cy, hx, hy, r), f)
}

/// The same for a circle.
#[inline]
fn circle_coverage(px: f32, py: f32, cx: f32, cy: f32, r: f32, f: f32) -> f32 {
    if (px - cx).abs() - r > f || (py - cy).abs() - r > f {
        return 0.0;
    }
    edge_coverage(sd_circle(px, py, cx, cy, r), f)
}

/// `mix(c, colour, t)`, and `c` itself (same bytes once stored) where `t` is 0.
#[inline]
fn over(c: Rgb, colour: Rgb, t: f32) -> Rgb {
    if t > 0.0 { mix(c, colour, t) } else { c }
}

#[inline]
fn draw_person(c: Rgb, x: f32, y: f32, f: f32, foot: (f32, f32), scale: f32, kit: &Kit) -> Rgb {
    let lx = (x - foot.0) / scale;
    let ly = (y - foot.1) / scale;
    let fl = f / scale;
    let socks = [kit.jersey[0] * 0.8, kit.jersey[1] * 0.8, kit.jersey[2] * 0.8];
    let mut c = c;
    // Each part is drawn only where its footprint-widened bounds reach (most pixels of a
    // player's box lie on one or two of its twelve parts).
    for cx in [-4.6f32, 4.6] {
        c = over(c, kit.skin, box_coverage(lx, ly, cx, -17.5, 3.4, 8.5, 1.0, fl));
        c = over(c, socks, box_coverage(lx, ly, cx, -5.5, 3.6, 3.5, 1.0, fl));
        c = over(c, kit.boots, box_coverage(lx, ly, cx, -1.0, 3.8, 1.2, 0.8, fl));
    }
    c = over(c, kit.shorts, box_coverage(lx, ly, 0.0, -30.5, 9.5, 6.5, 2.0, fl));
    let jersey = box_coverage(lx, ly, 0.0, -46.5, 11.5, 11.5, 4.0, fl);
    c = over(c, kit.jersey, jersey);
    if kit.number_len > 0 && jersey > 0.0 {
        // The shirt number: white, 9 units tall, centred on the chest.
        const CAP: f32 = 9.0;
        let k = font::MASTER_CAP / CAP;
        let u = (lx * k) + 0.5 * kit.number_lay.width;
        let v = (ly + 46.5 - 0.5 * CAP) * k;
        let ink = font::coverage(
            font::Face::Sans,
            &kit.number[..kit.number_len as usize],
            &kit.number_lay,
            u,
            v,
            fl * k,
        );
        c = mix(c, [0.97, 0.97, 0.95], ink * jersey);
    }
    c = over(c, kit.skin, circle_coverage(lx, ly, 0.0, -64.5, 7.0, fl));
    over(c, kit.hair, circle_coverage(lx, ly, 0.0, -68.5, 5.0, fl))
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

/// A word on its board, smeared along its motion during the exposure: the mean of the
/// sharp word at up to 8 positions along the blur, each prefiltered for the footprint.
#[inline]
fn draw_text(c: Rgb, x: f32, y: f32, f: f32, p: &TextPatch) -> Rgb {
    let len = p.blur.0.hypot(p.blur.1);
    if len <= 0.5 * f {
        return draw_text_at(c, x, y, f, p);
    }
    let taps = ((len / f).ceil() as usize).clamp(2, 8);
    let mut acc = [0.0f32; 3];
    for i in 0..taps {
        let t = (i as f32 + 0.5) / taps as f32 - 0.5;
        let s = draw_text_at(c, x - t * p.blur.0, y - t * p.blur.1, f, p);
        for k in 0..3 {
            acc[k] += s[k];
        }
    }
    let n = taps as f32;
    [acc[0] / n, acc[1] / n, acc[2] / n]
}

/// A word on its board: the board's edge and frame, then the ink, all prefiltered.
#[inline]
fn draw_text_at(c: Rgb, x: f32, y: f32, f: f32, p: &TextPatch) -> Rgb {
    let (dx, dy) = (x - p.origin.0, y - p.origin.1);
    let u = p.inv[0] * dx + p.inv[1] * dy;
    let v = p.inv[2] * dx + p.inv[3] * dy;
    // The footprint in texels: image footprint over the geometric mean of the texel sizes.
    let fp = f * (p.inv[0] * p.inv[3] - p.inv[1] * p.inv[2]).abs().sqrt();
    let (w, h) = p.size;
    let sd = sd_box(u, v, 0.5 * w, 0.5 * h, 0.5 * w, 0.5 * h, 0.0);
    let outer = edge_coverage(sd, fp);
    if outer <= 0.0 {
        return c;
    }
    let mut board = p.paper;
    if p.frame > 0.0 {
        let frame = [p.paper[0] * 0.55, p.paper[1] * 0.55, p.paper[2] * 0.55];
        let inner = edge_coverage(sd + p.frame, fp);
        board = mix(frame, p.paper, inner);
    }
    let label = &p.label[..p.len as usize];
    let ink = font::coverage(p.face, label, &p.lay, u - p.pen0.0, v - p.pen0.1, fp);
    board = mix(board, p.ink, ink);
    mix(c, board, outer)
}

#[inline]
fn draw_shadow(c: Rgb, x: f32, y: f32, f: f32, centre: (f32, f32), rx: f32, ry: f32) -> Rgb {
    let (nx, ny) = ((x - centre.0) / rx, (y - centre.1) / ry);
    let d = (nx * nx + ny * ny).sqrt();
    let cov = edge_coverage((d - 1.0) * ry, f) * (1.0 - 0.5 * d).clamp(0.0, 1.0);
    let dark = [c[0] * 0.55, c[1] * 0.55, c[2] * 0.55];
    mix(c, dark, cov)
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
    /// `sx = window.width / image.width`. The same inputs always give the same bytes: those of
    /// [`Scene::render_per_pixel`], from column tables (`render/fill.rs`) at a fraction of its
    /// cost. [`crate::Renderer`] gives the same bytes faster still when frames are rendered
    /// one after another (a still camera's background is kept).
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
        self.check_request(window, image)?;
        let state = self.frame(sequence);
        let _ = self.fill(&state, window, image, Fill::Everything, 1, &mut Columns::default());
        Ok(())
    }

    /// [`Scene::render`] by the reference: the whole scene function evaluated at every output
    /// pixel (about 40 ns a pixel on one core). It defines the bytes every faster path must
    /// give (the tests compare them) and is the benchmarks' baseline.
    ///
    /// # Errors
    /// As [`Scene::render`].
    pub fn render_per_pixel(
        &self,
        sequence: u64,
        window: PixelRect,
        image: &mut ImageMut<'_>,
    ) -> Result<(), RenderError> {
        self.check_request(window, image)?;
        let state = self.frame(sequence);
        let _ = self.render_pass(&state, window, image, Pass::Everything, 1);
        Ok(())
    }

    /// Refuses a window outside the sensor and an image that does not fit its buffer.
    pub(crate) fn check_request(
        &self,
        window: PixelRect,
        image: &ImageMut<'_>,
    ) -> Result<(), RenderError> {
        let cfg = self.config();
        if window.is_empty() || !window.fits_in(cfg.sensor_width, cfg.sensor_height) {
            return Err(RenderError::Window {
                window,
                sensor_width: cfg.sensor_width,
                sensor_height: cfg.sensor_height,
            });
        }
        let row_bytes = image.width as usize * image.layout.bytes_per_pixel();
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
        Ok(())
    }

    /// Draws `state` (or a part of it, see [`Pass`]) into `image`, which
    /// [`Scene::check_request`] accepted for `window`, on up to `threads` threads (the bytes
    /// do not depend on how many). Returns the pixels evaluated.
    pub(crate) fn render_pass(
        &self,
        state: &FrameState,
        window: PixelRect,
        image: &mut ImageMut<'_>,
        pass: Pass,
        threads: usize,
    ) -> u64 {
        let frame = FrameSetup::new(self, state, window, (image.width, image.height), pass);
        let layout = image.layout;
        let (width, height, stride) = (image.width, image.height, image.stride);
        in_bands(image.data, (width, height, stride), threads, |rows, band| {
            frame.rows(layout, (width, stride), rows, band, pass)
        })
    }
}

/// Runs `work(rows, band)` over the rows `0..height` of an image (`band` starts at the first
/// of `rows`, `stride` bytes a row) and sums what it returns: on the calling thread for
/// images under [`PARALLEL_PIXELS`] or one thread, else in bands of [`BAND_ROWS`] rows dealt
/// out in turn to up to `threads` threads, so that rows full of objects are shared.
pub(crate) fn in_bands<F>(
    data: &mut [u8],
    (width, height, stride): (u32, u32, usize),
    threads: usize,
    work: F,
) -> u64
where
    F: Fn(std::ops::Range<u32>, &mut [u8]) -> u64 + Sync,
{
    let bands = threads.clamp(1, MAX_THREADS);
    if bands == 1 || u64::from(width) * u64::from(height) < PARALLEL_PIXELS {
        return work(0..height, data);
    }
    let mut parts: Vec<Vec<(std::ops::Range<u32>, &mut [u8])>> =
        (0..bands).map(|_| Vec::new()).collect();
    let mut rest = &mut data[..];
    let mut oy = 0u32;
    let mut n = 0usize;
    while oy < height {
        let rows = BAND_ROWS.min(height - oy);
        let len = if oy + rows == height { rest.len() } else { rows as usize * stride };
        let (band, tail) = rest.split_at_mut(len.min(rest.len()));
        parts[n % bands].push((oy..oy + rows, band));
        rest = tail;
        oy += rows;
        n += 1;
    }
    let work = &work;
    std::thread::scope(|scope| {
        let handles: Vec<_> = parts
            .into_iter()
            .map(|part| {
                scope.spawn(move || {
                    part.into_iter().map(|(rows, band)| work(rows, band)).sum::<u64>()
                })
            })
            .collect();
        // A band that panicked would have panicked on one thread too: pass it on.
        handles.into_iter().map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).sum()
    })
}

/// Most threads one render uses.
pub const MAX_THREADS: usize = 16;
/// Copies at least this long are split over threads by [`copy_bytes`].
const PARALLEL_COPY_BYTES: usize = 8 << 20;

/// Copies `src` into `dst` (same length) on up to `threads` threads when it is at least
/// 8 MiB (a 200 MP profile's 37.7 MB frame: one core's copy was a tenth of its capture path),
/// on the calling thread and without allocating otherwise.
///
/// # Panics
/// When the lengths differ, as `copy_from_slice` does.
pub fn copy_bytes(dst: &mut [u8], src: &[u8], threads: usize) {
    let threads = threads.clamp(1, MAX_THREADS);
    if threads == 1 || src.len() < PARALLEL_COPY_BYTES || dst.len() != src.len() {
        dst.copy_from_slice(src);
        return;
    }
    let part = src.len().div_ceil(threads);
    std::thread::scope(|scope| {
        for (d, s) in dst.chunks_mut(part).zip(src.chunks(part)) {
            scope.spawn(move || d.copy_from_slice(s));
        }
    });
}
/// Images smaller than this are rendered on the calling thread (a thread costs more).
const PARALLEL_PIXELS: u64 = 1 << 18;
/// Rows of one band handed to a thread.
const BAND_ROWS: u32 = 16;

impl FrameSetup<'_> {
    /// Draws output rows `rows` into `out`, which starts at the first of them. Returns the
    /// pixels evaluated.
    fn rows(
        &self,
        layout: Layout,
        (width, stride): (u32, usize),
        rows: std::ops::Range<u32>,
        out: &mut [u8],
        pass: Pass,
    ) -> u64 {
        let bpp = layout.bytes_per_pixel();
        let row_bytes = width as usize * bpp;
        let mut spans = Spans::default();
        let mut evaluated = 0u64;
        for (i, oy) in rows.enumerate() {
            let line = &mut out[i * stride..i * stride + row_bytes];
            let mut row = self.row(oy);
            if pass != Pass::Objects {
                for (ox, px) in line.chunks_exact_mut(bpp).enumerate() {
                    store(layout, px, self.shade(&mut row, ox as u32));
                }
                evaluated += u64::from(width);
                continue;
            }
            if row.n_items == 0 {
                continue;
            }
            // Only the pixels an object can reach; the rest already hold the background.
            spans.collect(self, &row, width);
            for &(lo, hi) in spans.merged() {
                evaluated += u64::from(hi - lo);
                for ox in lo..hi {
                    let i = ox as usize * bpp;
                    store(layout, &mut line[i..i + bpp], self.shade(&mut row, ox));
                }
            }
        }
        evaluated
    }
}

/// What [`Scene::render_pass`] draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Pass {
    /// Every pixel, background and objects.
    Everything,
    /// Every pixel, without the objects.
    Background,
    /// Only the pixels an object's bounds (widened by the footprint) can reach, background
    /// and objects, over an image that already holds this frame's background elsewhere.
    Objects,
}

/// What one render call computes once.
struct FrameSetup<'a> {
    items: [Option<&'a Drawable>; MAX_OBJECTS],
    view: &'a View,
    bg: Background,
    x0: f32,
    y0: f32,
    zoom: f32,
    k: f32,
    sx: f32,
    sy: f32,
    f: f32,
    wx: f32,
    wy: f32,
}

/// What one output row computes once.
struct RowSetup<'a> {
    y: f32,
    items: [u8; MAX_OBJECTS],
    n_items: usize,
    bg: RowBackground<'a>,
}

impl<'a> FrameSetup<'a> {
    /// What a render of `window` at `size` computes once: the objects of `state` unless
    /// `pass` is [`Pass::Background`].
    fn new(
        scene: &Scene,
        state: &'a FrameState,
        window: PixelRect,
        (width, height): (u32, u32),
        pass: Pass,
    ) -> Self {
        let k = scene.units_per_px();
        let sx = window.width as f32 / width as f32;
        let sy = window.height as f32 / height as f32;
        // The footprint of an output pixel: its sensor area, widened by the lens's blur (a
        // real sensor's pixels never see a perfectly sharp image).
        let f = (sx.max(sy).powi(2) + LENS_BLUR_PX * LENS_BLUR_PX).sqrt() * k;
        let (marks, circle) = markings(scene.image_width());
        // The pitch background is drawn in world units: image units through the camera.
        let (x0, y0, zoom) = match state.view {
            View::Pitch { x0, y0, zoom } => (x0, y0, zoom),
            View::Road(_) => (0.0, 0.0, 1.0),
        };
        let bg = Background { seed: scene.seed32(), f: f / zoom, marks, circle };
        let mut items: [Option<&Drawable>; MAX_OBJECTS] = [None; MAX_OBJECTS];
        if pass != Pass::Background {
            for (slot, d) in items.iter_mut().zip(state.iter()) {
                *slot = Some(d);
            }
        }
        FrameSetup {
            items,
            view: &state.view,
            bg,
            x0,
            y0,
            zoom,
            k,
            sx,
            sy,
            f,
            wx: window.x as f32,
            wy: window.y as f32,
        }
    }

    fn row(&'a self, oy: u32) -> RowSetup<'a> {
        let f = self.f;
        let y = (self.wy + (oy as f32 + 0.5) * self.sy) * self.k;
        let mut items = [0u8; MAX_OBJECTS];
        let mut n_items = 0;
        for (i, d) in self.items.iter().enumerate() {
            if let Some(d) = d
                && y >= d.bounds.1 - f
                && y <= d.bounds.3 + f
            {
                items[n_items] = i as u8;
                n_items += 1;
            }
        }
        let bg = match self.view {
            View::Pitch { .. } => {
                RowBackground::Pitch(BackgroundRow::new(&self.bg, self.y0 + y / self.zoom))
            }
            View::Road(v) => RowBackground::Road(RoadRow::new(v, y, f)),
        };
        RowSetup { y, items, n_items, bg }
    }

    /// The image-unit `x` of output column `ox`.
    #[inline]
    fn x_of(&self, ox: u32) -> f32 {
        (self.wx + (ox as f32 + 0.5) * self.sx) * self.k
    }

    /// The colour of output pixel `ox` of `row`.
    #[inline]
    fn shade(&self, row: &mut RowSetup<'a>, ox: u32) -> Rgb {
        let x = self.x_of(ox);
        let c = match row.bg {
            RowBackground::Pitch(ref mut r) => r.colour(self.x0 + x / self.zoom),
            RowBackground::Road(ref r) => r.colour(x),
        };
        self.shade_over(row, ox, c)
    }

    /// The objects of `row` at output pixel `ox`, drawn over its background colour `c`.
    #[inline]
    fn shade_over(&self, row: &RowSetup<'a>, ox: u32, c: Rgb) -> Rgb {
        let (x, y, f) = (self.x_of(ox), row.y, self.f);
        let mut c = c;
        for &i in &row.items[..row.n_items] {
            let Some(d) = self.items[i as usize] else { continue };
            if x < d.bounds.0 - f || x > d.bounds.2 + f {
                continue;
            }
            c = match d.shape {
                Shape::Person { foot, scale, ref kit } => draw_person(c, x, y, f, foot, scale, kit),
                Shape::Ball { centre, radius, spin } => draw_ball(c, x, y, f, centre, radius, spin),
                Shape::Shadow { centre, rx, ry } => draw_shadow(c, x, y, f, centre, rx, ry),
                Shape::Pole { x: px, top, bottom, half } => {
                    draw_pole(c, x, y, f, (px, top, bottom, half))
                }
                Shape::Text(ref p) => draw_text(c, x, y, f, p),
            };
        }
        c
    }
}

/// The output columns of one row that objects can reach, as merged half-open ranges (fixed
/// arrays: rendering allocates nothing per row or frame).
struct Spans {
    raw: [(u32, u32); MAX_OBJECTS],
    n_raw: usize,
    merged: [(u32, u32); MAX_OBJECTS],
    n_merged: usize,
}

impl Default for Spans {
    fn default() -> Self {
        Self { raw: [(0, 0); MAX_OBJECTS], n_raw: 0, merged: [(0, 0); MAX_OBJECTS], n_merged: 0 }
    }
}

impl Spans {
    fn collect(&mut self, frame: &FrameSetup<'_>, row: &RowSetup<'_>, width: u32) {
        self.n_raw = 0;
        self.n_merged = 0;
        let f = frame.f;
        // Output column of image-unit x: the inverse of `x_of`, widened by two columns so
        // that rounding never leaves out a column the exact test in `shade` accepts.
        let col = |x: f32| (x / frame.k - frame.wx) / frame.sx - 0.5;
        for &i in &row.items[..row.n_items] {
            let Some(d) = frame.items[i as usize] else { continue };
            let lo = col(d.bounds.0 - f).floor() - 2.0;
            let hi = col(d.bounds.2 + f).ceil() + 3.0;
            if hi <= 0.0 || lo >= width as f32 {
                continue;
            }
            let lo = lo.max(0.0) as u32;
            let hi = (hi.min(width as f32) as u32).max(lo);
            self.raw[self.n_raw] = (lo, hi);
            self.n_raw += 1;
        }
        self.raw[..self.n_raw].sort_unstable();
        for &(lo, hi) in &self.raw[..self.n_raw] {
            match self.merged[..self.n_merged].last_mut() {
                Some(last) if lo <= last.1 => last.1 = last.1.max(hi),
                _ => {
                    self.merged[self.n_merged] = (lo, hi);
                    self.n_merged += 1;
                }
            }
        }
    }

    fn merged(&self) -> &[(u32, u32)] {
        &self.merged[..self.n_merged]
    }
}

#[inline]
fn store(layout: Layout, px: &mut [u8], c: Rgb) {
    match layout {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{ObjectClass, SceneConfig};

    fn render(scene: &Scene, seq: u64, window: PixelRect, w: u32, h: u32) -> Vec<u8> {
        let mut buf = vec![0u8; (w * h * 3) as usize];
        let mut img = ImageMut::rgb24(&mut buf, w, h);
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
