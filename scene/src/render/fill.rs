//! Drawing from column tables: the bytes of the per-pixel function ([`Pass`]) at a fraction
//! of its cost, for [`Scene::render`], for the read-outs [`crate::Renderer`] cannot keep (a
//! camera that pans, zooms or drives), for the tiles and requests it keeps, and for the
//! objects it draws over them.
//!
//! [`Scene::render_per_pixel`] evaluates the whole scene function at every pixel. But in a
//! read-out of the pitch or the street much of it depends on the column alone: the world `x`
//! of an output column is the same in every row, and so are the mowing stripe's colour, the
//! board's, the cells of the crowd, grain and patch noise it falls in; on the street, the
//! building front a column's ray meets, its distance, facade and the windows along it. Those
//! are computed once per frame into a table, what depends on the row once per row, and each
//! pixel combines them with the same arithmetic, in the same order, as the per-pixel
//! function (IEEE-754 operations give the same result wherever they are computed; Rust never
//! fuses them), in loops the compiler vectorises where it can. Where a pitch marking or the
//! centre circle can reach, the per-pixel function's own marking code draws over the grass
//! computed so; objects are drawn by its own code over the background's colours, before they
//! are rounded to bytes.
//!
//! The tests compare every byte with [`Pass::Background`] and [`Pass::Everything`] (objects
//! drawn over a kept background too), over windows, scales, layouts, scenes, frames and
//! thread counts.

use super::CellCache;
use super::lanes::{self, F4};
use super::{
    ASPHALT, BOARD_BLOCK, BOARDS, BackgroundRow, COARSE_CELL, CROWD, CROWD_CELL, CROWD_MEAN,
    FAR_TOUCHLINE, FrameSetup, GLASS, GRAIN_CELL, HAZE, ImageMut, LINE_HALF_WIDTH, Layout, MARKING,
    PAVEMENT, Pass, ROAD_HALF_WIDTH, Rgb, RoadRow, RowBackground, STAND_END, STRIPE_DARK,
    STRIPE_LIGHT, STRIPE_WIDTH, Spans, WORLD_HEIGHT, building, floor_i32, in_bands, lattice,
    lattice_signed, mix, periodic_box,
};
use crate::geometry::PixelRect;
use crate::hash::{LATTICE_X, LATTICE_Y, lattice_finish};
use crate::road::{CAMERA_HEIGHT, RoadView};
use crate::scene::{FrameState, Scene, View};
use wide::{CmpGt, CmpLt};

/// What the output columns of a pitch read-out depend on, one entry per column (arrays, so
/// that a row's loops run over plain slices).
#[derive(Debug, Default)]
struct PitchColumns {
    /// World `x` of the column's sample points.
    x: Vec<f32>,
    /// The mowing stripe's colour, red, green and blue.
    stripe: [Vec<f32>; 3],
    board: Vec<Rgb>,
    /// The crowd cell's column, multiplied as [`lattice`] multiplies it.
    crowd_mul: Vec<u32>,
    /// The grain cell's column, multiplied as [`lattice`] multiplies it.
    grain_mul: Vec<u32>,
    coarse_ix: Vec<i32>,
    coarse_fx: Vec<f32>,
    /// The least and greatest `coarse_ix`.
    coarse_range: (i32, i32),
    /// Runs of columns in one coarse cell: `(first column, end, cell)`, in column order.
    coarse_runs: Vec<(usize, usize, i32)>,
}

impl PitchColumns {
    fn clear(&mut self) {
        self.x.clear();
        for s in &mut self.stripe {
            s.clear();
        }
        self.board.clear();
        self.crowd_mul.clear();
        self.grain_mul.clear();
        self.coarse_ix.clear();
        self.coarse_fx.clear();
        self.coarse_runs.clear();
    }
}

/// What one output column of a street read-out depends on.
#[derive(Debug, Clone, Copy, Default)]
struct RoadColumn {
    /// `x` minus the principal point, image units.
    xr: f32,
    /// Whether the column's ray meets a building front (at `z_wall`, if before the ground).
    wall: bool,
    z_wall: f32,
    height: f32,
    facade: Rgb,
    /// The shop fronts' darker facade.
    shop: Rgb,
    /// Glass and window coverage along the street (the factor that depends on `z` only).
    glass_along: f32,
    window_along: f32,
    /// Footprint on the wall, vertical (m).
    fy: f32,
    haze: f32,
}

/// [`RoadColumn`]s as arrays, one entry per output column, so that four adjacent columns
/// load as one lane group ([`lanes::load`]).
#[derive(Debug, Default)]
struct RoadColumns {
    xr: Vec<f32>,
    /// 1 where the column's ray meets a building front, else 0.
    wall: Vec<f32>,
    z_wall: Vec<f32>,
    height: Vec<f32>,
    facade: [Vec<f32>; 3],
    shop: [Vec<f32>; 3],
    glass_along: Vec<f32>,
    window_along: Vec<f32>,
    fy: Vec<f32>,
    haze: Vec<f32>,
}

impl RoadColumns {
    /// The tables of `width` output columns of a street read-out.
    fn make(&mut self, v: &RoadView, frame: &FrameSetup<'_>, width: u32) {
        self.xr.clear();
        self.wall.clear();
        self.z_wall.clear();
        self.height.clear();
        for k in 0..3 {
            self.facade[k].clear();
            self.shop[k].clear();
        }
        self.glass_along.clear();
        self.window_along.clear();
        self.fy.clear();
        self.haze.clear();
        for ox in 0..width {
            let c = road_column(v, frame.f, frame.x_of(ox));
            self.xr.push(c.xr);
            self.wall.push(if c.wall { 1.0 } else { 0.0 });
            self.z_wall.push(c.z_wall);
            self.height.push(c.height);
            for k in 0..3 {
                self.facade[k].push(c.facade[k]);
                self.shop[k].push(c.shop[k]);
            }
            self.glass_along.push(c.glass_along);
            self.window_along.push(c.window_along);
            self.fy.push(c.fy);
            self.haze.push(c.haze);
        }
    }
}

/// The column tables, kept between calls so that a stream of frames allocates nothing.
#[derive(Debug, Default)]
pub(crate) struct Columns {
    pitch: PitchColumns,
    road: RoadColumns,
}

/// What [`Scene::fill`] draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Fill {
    /// The background alone, every pixel ([`Pass::Background`]'s bytes).
    Background,
    /// Background and objects, every pixel ([`Pass::Everything`]'s bytes).
    Everything,
    /// Only the pixels the objects can reach ([`Pass::Objects`]'s bytes there), over an
    /// image that holds this frame's background elsewhere.
    Objects,
}

impl Scene {
    /// Draws `state` (see [`Fill`]) of `window` into `image`, which [`Scene::check_request`]
    /// accepted: the bytes of the matching [`Pass`], on up to `threads` threads. The
    /// background comes from the column tables; the objects are drawn over its colours, before
    /// they are rounded to bytes, by the per-pixel function's own code. Returns the pixels
    /// written.
    pub(crate) fn fill(
        &self,
        state: &FrameState,
        window: PixelRect,
        image: &mut ImageMut<'_>,
        what: Fill,
        threads: usize,
        columns: &mut Columns,
    ) -> u64 {
        let (width, height, stride) = (image.width, image.height, image.stride);
        let pass = if what == Fill::Background { Pass::Background } else { Pass::Everything };
        let frame = FrameSetup::new(self, state, window, (width, height), pass);
        let layout = image.layout;
        let tables = match state.view {
            View::Pitch { .. } => {
                columns.pitch.make(&frame, width);
                Tables::Pitch(&columns.pitch)
            }
            View::Road(v) => {
                columns.road.make(&v, &frame, width);
                Tables::Road(v, &columns.road)
            }
        };
        in_bands(image.data, (width, height, stride), threads, |rows, band| {
            let mut cells = Cells::default();
            let mut spans = Spans::default();
            let mut scratch = Scratch::default();
            rows.enumerate()
                .map(|(i, oy)| {
                    let line = &mut band[i * stride..];
                    fill_row(
                        &frame,
                        tables,
                        (&mut cells, &mut spans, &mut scratch),
                        oy,
                        layout,
                        line,
                        what,
                    )
                })
                .sum()
        })
    }
}

/// One frame's column tables.
#[derive(Clone, Copy)]
enum Tables<'a> {
    Pitch(&'a PitchColumns),
    Road(RoadView, &'a RoadColumns),
}

impl PitchColumns {
    /// The tables of `width` output columns of `frame`.
    fn make(&mut self, frame: &FrameSetup<'_>, width: u32) {
        self.clear();
        let inv_f = 1.0 / frame.bg.f;
        let seed = frame.bg.seed;
        for ox in 0..width {
            let x = frame.x0 + frame.x_of(ox) / frame.zoom;
            let gx = x * (1.0 / COARSE_CELL);
            let coarse_ix = floor_i32(gx);
            self.x.push(x);
            let c = stripe(x, inv_f);
            for (s, v) in self.stripe.iter_mut().zip(c) {
                s.push(v);
            }
            let block = floor_i32(x * (1.0 / BOARD_BLOCK));
            self.board.push(BOARDS[(lattice(seed ^ 0xb0a2, block, 0) % 5) as usize]);
            self.crowd_mul.push((floor_i32(x * (1.0 / CROWD_CELL)) as u32).wrapping_mul(LATTICE_X));
            self.grain_mul.push((floor_i32(x * (1.0 / GRAIN_CELL)) as u32).wrapping_mul(LATTICE_X));
            self.coarse_ix.push(coarse_ix);
            self.coarse_fx.push(gx - coarse_ix as f32);
        }
        self.coarse_range =
            self.coarse_ix.iter().fold((i32::MAX, i32::MIN), |(lo, hi), &i| (lo.min(i), hi.max(i)));
        let mut start = 0;
        for (i, &ix) in self.coarse_ix.iter().enumerate() {
            if i + 1 == self.coarse_ix.len() || self.coarse_ix[i + 1] != ix {
                self.coarse_runs.push((start, i + 1, ix));
                start = i + 1;
            }
        }
    }
}

/// Colour planes of up to [`CHUNK`] pixels.
type Planes = [[f32; CHUNK]; 3];

/// One thread's working arrays (made once per band, not per row or chunk).
struct Scratch {
    rgb: Planes,
    coarse: [f32; CHUNK],
    words: [u32; CHUNK],
}

impl Default for Scratch {
    fn default() -> Self {
        Self { rgb: [[0.0; CHUNK]; 3], coarse: [0.0; CHUNK], words: [0; CHUNK] }
    }
}

/// Draws output row `oy` (see [`Fill`]) into `out`; returns the pixels written.
#[allow(clippy::too_many_arguments)]
fn fill_row(
    frame: &FrameSetup<'_>,
    tables: Tables<'_>,
    (cells, spans, scratch): (&mut Cells, &mut Spans, &mut Scratch),
    oy: u32,
    layout: Layout,
    out: &mut [u8],
    what: Fill,
) -> u64 {
    let bpp = layout.bytes_per_pixel();
    let mut row = frame.row(oy);
    let width = match tables {
        Tables::Pitch(p) => p.x.len(),
        Tables::Road(_, cols) => cols.xr.len(),
    };
    let objects = what != Fill::Background && row.n_items > 0;
    if objects {
        spans.collect(frame, &row, width as u32);
    }
    if what == Fill::Objects && !objects {
        return 0;
    }
    let mut bg = match (tables, &row.bg) {
        (Tables::Pitch(p), RowBackground::Pitch(r)) => RowFill::Pitch(PitchRow::new(r, p, cells)),
        (Tables::Road(v, cols), RowBackground::Road(r)) => {
            RowFill::Road(Ground::new(&v, r.f, r.ground_z, r.haze).with_cells(&v, cols, cells))
        }
        _ => return 0,
    };
    let whole = [(0u32, width as u32)];
    let ranges: &[(u32, u32)] = if what == Fill::Objects { spans.merged() } else { &whole };
    let mut written = 0u64;
    for &(lo, hi) in ranges {
        let (lo, hi) = (lo as usize, hi as usize);
        for start in (lo..hi).step_by(CHUNK) {
            let n = CHUNK.min(hi - start);
            match (&mut bg, &mut row.bg, tables) {
                (RowFill::Pitch(st), RowBackground::Pitch(r), Tables::Pitch(p)) => {
                    st.chunk(r, p, cells, start, n, scratch);
                }
                (RowFill::Road(g), RowBackground::Road(r), Tables::Road(v, cols)) => {
                    road_chunk(r, g, cells, &v, (cols, start, n), scratch);
                }
                _ => {}
            }
            if objects {
                let rgb = &mut scratch.rgb;
                for &(a, b) in spans.merged() {
                    let (a, b) = ((a as usize).max(start), (b as usize).min(start + n));
                    for ox in a..b {
                        let i = ox - start;
                        let c = [rgb[0][i], rgb[1][i], rgb[2][i]];
                        let c = frame.shade_over(&row, ox as u32, c);
                        (rgb[0][i], rgb[1][i], rgb[2][i]) = (c[0], c[1], c[2]);
                    }
                }
            }
            let out = &mut out[start * bpp..(start + n) * bpp];
            store_planes(layout, &scratch.rgb, &mut scratch.words, n, out);
            written += n as u64;
        }
    }
    written
}

/// A row's background state, by world.
enum RowFill {
    Pitch(PitchRow),
    Road(Ground),
}

/// The mowing stripe's colour at world `x` (as [`super::BackgroundRow::colour`] mixes it).
#[inline]
fn stripe(x: f32, inv_f: f32) -> Rgb {
    let s = x * (1.0 / STRIPE_WIDTH);
    let fl = floor_i32(s);
    let fr = s - fl as f32;
    let dist = fr.min(1.0 - fr) * STRIPE_WIDTH;
    let (own, other) =
        if fl & 1 == 0 { (STRIPE_LIGHT, STRIPE_DARK) } else { (STRIPE_DARK, STRIPE_LIGHT) };
    mix(other, own, (0.5 + dist * inv_f).min(1.0))
}

/// Output pixels a row's loops take at a time (their arrays live on the stack).
const CHUNK: usize = 64;
/// Most coarse-noise cells one row's table holds; wider rows use the per-pixel cache.
const MAX_CELLS: usize = 128;

/// One row's coarse-noise cells: per cell `(a, b - a, c, d - c)` of its four corners.
struct Cells {
    /// The lattice row the table is for, and its first cell.
    row: i32,
    first: i32,
    len: usize,
    corners: [(f32, f32, f32, f32); MAX_CELLS],
}

impl Default for Cells {
    fn default() -> Self {
        Self { row: i32::MIN, first: 0, len: 0, corners: [(0.0, 0.0, 0.0, 0.0); MAX_CELLS] }
    }
}

impl Cells {
    /// Makes the table hold cells `lo..=hi` of lattice row `iy`; false when they do not fit.
    fn cover(&mut self, seed: u32, iy: i32, (lo, hi): (i32, i32)) -> bool {
        let len = (i64::from(hi) - i64::from(lo) + 1).max(0) as usize;
        if len > MAX_CELLS {
            return false;
        }
        if self.row == iy && self.first == lo && self.len == len {
            return true;
        }
        for (k, slot) in self.corners[..len].iter_mut().enumerate() {
            let ix = lo + k as i32;
            let (a, b) = (lattice_signed(seed, ix, iy), lattice_signed(seed, ix + 1, iy));
            let (c, d) = (lattice_signed(seed, ix, iy + 1), lattice_signed(seed, ix + 1, iy + 1));
            *slot = (a, b - a, c, d - c);
        }
        (self.row, self.first, self.len) = (iy, lo, len);
        true
    }
}

/// `to_u8` of the renderer, in a form the compiler vectorises (a saturating `as` cast is a
/// branchy scalar sequence per value): the same byte, in a `u32`, for every input. `max`
/// makes a NaN 0, as `clamp` then `as u8` does; adding 2^23 rounds the value in [0, 255] to
/// the nearest integer, which lands in the low mantissa bits, and one is taken off where that
/// rounded up: the truncation `as u8` makes.
#[inline(always)]
fn byte(v: f32) -> u32 {
    const MAGIC: f32 = 8_388_608.0;
    // Not `clamp`: it keeps a NaN, which the integer steps below must not see.
    #[allow(clippy::manual_clamp)]
    let w = (v * 255.0 + 0.5).max(0.0).min(255.0);
    let s = w + MAGIC;
    (s.to_bits() & 0x1ff) - u32::from(s - MAGIC > w)
}

/// Stores `n` pixels of colour planes `rgb` as [`super::store`] would: every pixel's bytes
/// made at once in a `u32` (loops the compiler vectorises), then written.
#[inline(always)]
fn store_planes(layout: Layout, rgb: &Planes, words: &mut [u32; CHUNK], n: usize, out: &mut [u8]) {
    match layout {
        Layout::Rgb24 => {
            for (i, w) in words.iter_mut().enumerate() {
                *w = byte(rgb[0][i]) | byte(rgb[1][i]) << 8 | byte(rgb[2][i]) << 16;
            }
            // Four bytes a pixel, the fourth overwritten by the next pixel; the last three.
            let out = &mut out[..n * 3];
            let last = n.saturating_sub(1);
            for (i, w) in words[..last].iter().enumerate() {
                out[i * 3..i * 3 + 4].copy_from_slice(&w.to_le_bytes());
            }
            if n > 0 {
                out[last * 3..last * 3 + 3].copy_from_slice(&words[last].to_le_bytes()[..3]);
            }
        }
        Layout::Grey8 => {
            for (i, w) in words.iter_mut().enumerate() {
                *w = byte(0.299 * rgb[0][i] + 0.587 * rgb[1][i] + 0.114 * rgb[2][i]);
            }
            for (o, w) in out[..n].iter_mut().zip(words.iter()) {
                *o = *w as u8;
            }
        }
    }
}

/// What one row of the pitch, stand or boards computes once.
struct PitchRow {
    kind: PitchKind,
    /// Grain seed with the row's lattice part.
    grain_seed: u32,
    amp: f32,
    fy: f32,
    /// Whether the row's coarse cells are in the table.
    table: bool,
    /// Column ranges a marking or the centre circle can reach, sorted.
    lines: [(usize, usize); 11],
    n_lines: usize,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum PitchKind {
    Crowd,
    Boards,
    Pitch,
}

impl PitchRow {
    fn new(r: &BackgroundRow<'_>, cols: &PitchColumns, cells: &mut Cells) -> Self {
        let bg = r.bg;
        let kind = if r.y < STAND_END {
            PitchKind::Crowd
        } else if r.y < FAR_TOUCHLINE * WORLD_HEIGHT - LINE_HALF_WIDTH - 1.0 {
            PitchKind::Boards
        } else {
            PitchKind::Pitch
        };
        let mut st = Self {
            kind,
            grain_seed: (bg.seed ^ 0x9a1e) ^ (r.grain_row as u32).wrapping_mul(LATTICE_Y),
            amp: r.grain_amp,
            fy: r.coarse.fy,
            table: false,
            lines: [(0, 0); 11],
            n_lines: 0,
        };
        if kind != PitchKind::Pitch {
            return st;
        }
        st.table = cells.cover(bg.seed, r.coarse.row, cols.coarse_range);
        // Where a marking or the circle can reach, the per-pixel function itself. The ranges
        // are a world unit wider on each side than its own tests, so they hold every pixel
        // it marks.
        let reach = LINE_HALF_WIDTH + bg.f;
        let span = |lo: f32, hi: f32| {
            (cols.x.partition_point(|&x| x < lo - 1.0), cols.x.partition_point(|&x| x <= hi + 1.0))
        };
        for &i in &r.marks[..r.n_marks] {
            let m = &bg.marks[i as usize];
            st.lines[st.n_lines] = span(m.ax.min(m.bx) - reach, m.ax.max(m.bx) + reach);
            st.n_lines += 1;
        }
        if r.circle_row {
            // The circle's annulus crosses this row in up to two ranges of |x - cx|; they are
            // widened by 1 in d² (far beyond its rounding) and by the span's own unit.
            let (cx, cy, radius) = bg.circle;
            let (inner, outer) = ((radius - reach).max(0.0), radius + reach);
            let dy2 = (r.y - cy) * (r.y - cy);
            let far = outer * outer - dy2 + 1.0;
            if far >= 0.0 {
                let far = far.sqrt();
                let near = (inner * inner - dy2 - 1.0).max(0.0).sqrt();
                st.lines[st.n_lines] = span(cx - far, cx - near);
                st.lines[st.n_lines + 1] = span(cx + near, cx + far);
                st.n_lines += 2;
            }
        }
        st.lines[..st.n_lines].sort_unstable();
        st
    }

    /// The background of columns `start..start + n` into `scratch.rgb`.
    #[inline(never)]
    fn chunk(
        &self,
        r: &mut BackgroundRow<'_>,
        cols: &PitchColumns,
        cells: &Cells,
        start: usize,
        n: usize,
        scratch: &mut Scratch,
    ) {
        let end = start + n;
        let rgb = &mut scratch.rgb;
        match self.kind {
            PitchKind::Crowd => {
                // One random colour per cell: the hash in a loop the compiler vectorises, the
                // colour table looked up, then the mix towards the mean.
                let seed = (r.bg.seed ^ 0x51ab) ^ (r.crowd_row as u32).wrapping_mul(LATTICE_Y);
                let (hashes, shade) = (&mut scratch.words, &mut scratch.coarse);
                for ((h, s), &m) in
                    hashes.iter_mut().zip(shade.iter_mut()).zip(&cols.crowd_mul[start..end])
                {
                    *h = lattice_finish(seed ^ m);
                    *s = 0.45 + 0.55 * ((*h >> 8) & 0xff) as f32 / 255.0;
                }
                for (i, h) in hashes[..n].iter().enumerate() {
                    let c = CROWD[(h % 6) as usize];
                    (rgb[0][i], rgb[1][i], rgb[2][i]) = (c[0], c[1], c[2]);
                }
                let t = r.crowd_mix;
                for (plane, mean) in rgb.iter_mut().zip(CROWD_MEAN) {
                    for (v, &s) in plane[..n].iter_mut().zip(&shade[..n]) {
                        *v = mean + (*v * s - mean) * t;
                    }
                }
                return;
            }
            PitchKind::Boards => {
                for (i, c) in cols.board[start..end].iter().enumerate() {
                    (rgb[0][i], rgb[1][i], rgb[2][i]) = (c[0], c[1], c[2]);
                }
                return;
            }
            PitchKind::Pitch => {}
        }
        // The coarse noise from the row's cell table, the grain hashed per pixel, both added
        // to the column's stripe colour.
        let coarse = &mut scratch.coarse;
        let (ix, fx) = (&cols.coarse_ix[start..end], &cols.coarse_fx[start..end]);
        if self.table {
            // Run by run of one cell, its corners constant: loops the compiler vectorises.
            let first = cols.coarse_runs.partition_point(|&(_, e, _)| e <= start);
            for &(lo, hi, ix) in &cols.coarse_runs[first..] {
                if lo >= end {
                    break;
                }
                let (lo, hi) = (lo.max(start), hi.min(end));
                let (a, ba, c, dc) = cells.corners[(ix - cells.first) as usize];
                let fy = self.fy;
                for (v, &fx) in coarse[lo - start..hi - start].iter_mut().zip(&fx[lo - start..]) {
                    let top = a + ba * fx;
                    let bot = c + dc * fx;
                    *v = 0.035 * (top + (bot - top) * fy);
                }
            }
        } else {
            for ((v, &ix), &fx) in coarse.iter_mut().zip(ix).zip(fx) {
                *v = 0.035 * r.coarse_at(ix, fx);
            }
        }
        let grain_mul = &cols.grain_mul[start..end];
        let (sr, sg, sb) =
            (&cols.stripe[0][start..end], &cols.stripe[1][start..end], &cols.stripe[2][start..end]);
        for i in 0..n {
            let h = lattice_finish(self.grain_seed ^ grain_mul[i]);
            let grain = self.amp * ((h >> 8) as f32 * (2.0 / (1u32 << 24) as f32) - 1.0);
            let v = coarse[i] + grain;
            rgb[0][i] = sr[i] + v;
            rgb[1][i] = sg[i] + v;
            rgb[2][i] = sb[i] + 0.6 * v;
        }
        // The markings over the grass, as the per-pixel function draws them. Ranges may
        // overlap; a pixel drawn twice would have the lines drawn twice, so each is once.
        let mut done = start;
        for &(lo, hi) in &self.lines[..self.n_lines] {
            for ox in lo.max(done)..hi.min(end) {
                let i = ox - start;
                let c = r.lines_over(cols.x[ox], [rgb[0][i], rgb[1][i], rgb[2][i]]);
                (rgb[0][i], rgb[1][i], rgb[2][i]) = (c[0], c[1], c[2]);
            }
            done = done.max(hi.min(end));
        }
    }
}

/// What one street column depends on: the building front its ray meets.
fn road_column(v: &RoadView, f: f32, x: f32) -> RoadColumn {
    let xr = x - v.cx;
    let (side, wall_x) = if xr < 0.0 { (0u32, v.walls.0) } else { (1, v.walls.1) };
    let xw_rel = wall_x - v.lateral;
    let mut col = RoadColumn { xr, ..RoadColumn::default() };
    if xr.abs() > 1e-3 && xr * xw_rel > 0.0 {
        let z_rel = v.focal * xw_rel / xr;
        let z = z_rel + v.travelled;
        let (height, facade, h) = building(v, side, z);
        let fz = f * z_rel * z_rel / (v.focal * xw_rel.abs().max(0.1));
        let style = (h >> 16) % 3;
        let (pitch, width) = [(3.0, 1.5), (2.4, 1.2), (4.0, 2.6)][style as usize];
        col = RoadColumn {
            xr,
            wall: true,
            z_wall: z_rel,
            height,
            facade,
            shop: [facade[0] * 0.7, facade[1] * 0.7, facade[2] * 0.7],
            glass_along: periodic_box(z - 0.6, 4.0, 3.0, fz),
            window_along: periodic_box(z, pitch, width, fz),
            fy: f * z_rel / v.focal,
            haze: 1.0 - (-z_rel / 180.0).exp(),
        };
    }
    col
}

/// The street background of columns `start..start + n` of row `r` into `scratch.rgb`, four
/// pixels at a time ([`lanes`]): each lane takes the branch of the per-pixel function
/// ([`RoadRow::colour`]) by a select, and a kind of surface is computed only for groups of
/// four that show it.
#[inline(never)]
fn road_chunk(
    r: &RoadRow,
    g: &Ground,
    cells: &Cells,
    v: &RoadView,
    (cols, start, n): (&RoadColumns, usize, usize),
    scratch: &mut Scratch,
) {
    let end = start + n;
    let ground_z = r.ground_z;
    let below = F4::splat(r.y - v.horizon);
    let (focal, lateral, z_rel) = (F4::splat(v.focal), F4::splat(v.lateral), F4::splat(g.z_rel));
    let (meets_wall, z_wall) = (&cols.wall[start..end], &cols.z_wall[start..end]);
    let (height, xr) = (&cols.height[start..end], &cols.xr[start..end]);
    let sky = [F4::splat(r.sky[0]), F4::splat(r.sky[1]), F4::splat(r.sky[2])];
    let blend = |m: F4, a: [F4; 3], b: [F4; 3]| {
        [m.blend(a[0], b[0]), m.blend(a[1], b[1]), m.blend(a[2], b[2])]
    };
    for k in (0..n).step_by(4) {
        let zw = lanes::load(z_wall, k);
        let y_m = F4::splat(CAMERA_HEIGHT) - below * zw / focal;
        // The per-pixel function's own tests, NaN and all.
        let meets =
            lanes::load(meets_wall, k).cmp_gt(F4::splat(0.5)) & zw.cmp_lt(F4::splat(ground_z));
        let on_wall = y_m.cmp_gt(lanes::load(height, k)).blend(F4::ZERO, meets);
        let mut c = sky;
        if ground_z.is_finite() {
            let x = lanes::load(xr, k) * z_rel / focal + lateral;
            let road = x.abs().cmp_lt(F4::splat(ROAD_HALF_WIDTH));
            let ground = lanes::not(on_wall);
            if (road & ground).any() {
                c = blend(road & ground, g.road(cells, x), c);
            }
            if (lanes::not(road) & ground).any() {
                c = blend(lanes::not(road) & ground, g.pavement(x), c);
            }
        }
        if on_wall.any() {
            c = blend(on_wall, wall(cols, start + k, y_m), c);
        }
        for (plane, c) in scratch.rgb.iter_mut().zip(c) {
            lanes::store(&mut plane[..n], k, c);
        }
    }
}

/// The building fronts of columns `a..a + 4` at heights `y_m`: [`RoadRow::wall`]'s shop glass,
/// windows or plain facade, chosen per lane.
#[inline(always)]
fn wall(cols: &RoadColumns, a: usize, y_m: F4) -> [F4; 3] {
    let shop = y_m.cmp_lt(F4::splat(3.2));
    let windows = y_m.cmp_lt(lanes::load(&cols.height, a) - F4::ONE);
    let offset = shop.blend(F4::splat(0.3), F4::splat(3.8));
    let period = shop.blend(F4::splat(10.0), F4::splat(3.2));
    let on = shop.blend(F4::splat(2.4), F4::splat(1.6));
    let along = shop.blend(lanes::load(&cols.glass_along, a), lanes::load(&cols.window_along, a));
    let t = along * lanes::periodic(y_m - offset, period, on, lanes::load(&cols.fy, a));
    // A plain facade (above the windows) mixes in nothing: `facade + (GLASS - facade) × 0` is
    // the facade itself.
    let t = (shop | windows).blend(t, F4::ZERO);
    let (s, f) = (&cols.shop, &cols.facade);
    let base = [
        shop.blend(lanes::load(&s[0], a), lanes::load(&f[0], a)),
        shop.blend(lanes::load(&s[1], a), lanes::load(&f[1], a)),
        shop.blend(lanes::load(&s[2], a), lanes::load(&f[2], a)),
    ];
    lanes::mix(lanes::mix(base, GLASS, t), HAZE, lanes::load(&cols.haze, a))
}

/// What the road surface seen in one row depends on.
struct Ground {
    z_rel: f32,
    fx: f32,
    grain_x: f32,
    grain_z: f32,
    centre_along: f32,
    joints_along: f32,
    haze: f32,
    /// The wear noise's cells along this row.
    noise: CellCache,
}

impl Ground {
    fn new(v: &RoadView, f: f32, z_rel: f32, haze: f32) -> Self {
        let z = z_rel + v.travelled;
        let fx = f * z_rel / v.focal;
        let fz = f * z_rel * z_rel / (v.focal * CAMERA_HEIGHT);
        let gz = z * 2.0;
        let noise_row = floor_i32(gz);
        Self {
            z_rel,
            fx,
            grain_x: (0.5 / fx.max(0.5)).min(1.0),
            grain_z: (0.5 / fz.max(0.5)).min(1.0),
            centre_along: periodic_box(z, 12.0, 3.0, fz),
            joints_along: 1.0 - 0.25 * periodic_box(z, 0.8, 0.05, fz),
            haze,
            noise: CellCache::new(v.seed ^ 0xa5f1, noise_row, gz - noise_row as f32),
        }
    }

    /// The same, with the wear noise's cells that this row's road can show hashed into
    /// `cells` (at most 28: the road is 14 m wide, a cell half a metre; fewer where the
    /// columns see less of it).
    fn with_cells(self, v: &RoadView, cols: &RoadColumns, cells: &mut Cells) -> Self {
        if self.z_rel.is_finite() {
            // Ground `x` grows with the column: the first and last columns bound every cell.
            let cell = |xr: f32| {
                let x = xr * self.z_rel / v.focal + v.lateral;
                let lim = 2.0 * ROAD_HALF_WIDTH;
                floor_i32((x * 2.0).clamp(-lim, lim - 1.0))
            };
            let (first, last) = (cols.xr.first(), cols.xr.last());
            if let (Some(&a), Some(&b)) = (first, last) {
                let covered = cells.cover(self.noise.seed, self.noise.row, (cell(a), cell(b)));
                debug_assert!(covered, "a street row needs at most 28 noise cells");
            }
        }
        self
    }

    /// The road surface at ground `x` of four pixels: [`RoadRow::ground`]'s asphalt with its
    /// wear noise (from the row's cell table), kerb lines and centre line.
    #[inline(always)]
    fn road(&self, cells: &Cells, x: F4) -> [F4; 3] {
        let fx = F4::splat(self.fx);
        let ax = x.abs();
        let gx = x * F4::splat(2.0);
        // `floor_i32`: truncation, one less below a negative fraction.
        let t = F4::from_i32x4(gx.fast_trunc_int());
        let cell = t.cmp_gt(gx).blend(t - F4::ONE, t);
        let tx = gx - cell;
        let index = (cell - F4::splat(cells.first as f32)).fast_trunc_int().to_array();
        let mut q = [[0.0f32; 4]; 4];
        for (lane, &i) in index.iter().enumerate() {
            // Always covered (`Ground::with_cells`) where the lane is road; the bounds only
            // keep other lanes in the table.
            let (a, ba, c, dc) = cells.corners[(i.max(0) as usize).min(MAX_CELLS - 1)];
            (q[0][lane], q[1][lane], q[2][lane], q[3][lane]) = (a, ba, c, dc);
        }
        let [a, ba, c, dc] = [F4::new(q[0]), F4::new(q[1]), F4::new(q[2]), F4::new(q[3])];
        let top = a + ba * tx;
        let bot = c + dc * tx;
        let noise = top + (bot - top) * F4::splat(self.noise.fy);
        let grain = F4::splat(0.025) * noise * F4::splat(self.grain_x) * F4::splat(self.grain_z);
        let edge = lanes::strip_coverage(ax - F4::splat(ROAD_HALF_WIDTH - 0.25), 0.08, fx);
        let centre = lanes::strip_coverage(x, 0.07, fx) * F4::splat(self.centre_along);
        let asphalt = |k: usize| F4::splat(ASPHALT[k]) + grain;
        let asphalt = [asphalt(0), asphalt(1), asphalt(2)];
        let c = lanes::mix(asphalt, MARKING, edge.max(centre));
        lanes::mix(c, HAZE, F4::splat(self.haze))
    }

    /// The pavement at ground `x` of four pixels: [`RoadRow::ground`]'s slabs, their joints
    /// and the kerb.
    #[inline(always)]
    fn pavement(&self, x: F4) -> [F4; 3] {
        let fx = F4::splat(self.fx);
        let ax = x.abs();
        let kerb = lanes::strip_coverage(ax - F4::splat(ROAD_HALF_WIDTH) - F4::splat(0.1), 0.1, fx);
        let periodic = lanes::periodic(x, F4::splat(0.8), F4::splat(0.05), fx);
        let joints = F4::splat(self.joints_along) - F4::splat(0.2) * periodic;
        let p = |k: usize| F4::splat(PAVEMENT[k]) * joints;
        let p = [p(0), p(1), p(2)];
        lanes::mix(lanes::mix(p, [0.72, 0.72, 0.70], kerb), HAZE, F4::splat(self.haze))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{CameraMotion, SceneConfig, SceneKind};

    fn scenes() -> Vec<Scene> {
        let soccer = SceneConfig::default();
        [
            soccer.clone(),
            SceneConfig { seed: 1001, camera: CameraMotion::Broadcast, ..soccer.clone() },
            SceneConfig { seed: 7, camera: CameraMotion::Broadcast, ..soccer.clone() },
            SceneConfig {
                seed: 2001,
                kind: SceneKind::Road,
                players: 6,
                text_patches: 5,
                ..soccer.clone()
            },
            SceneConfig { seed: 33, kind: SceneKind::Road, ..soccer.clone() },
            SceneConfig { sensor_width: 4096, sensor_height: 3072, ..soccer },
        ]
        .into_iter()
        .map(|c| Scene::new(c).unwrap())
        .collect()
    }

    /// Renders `window` at `size` both ways, background alone, everything, and objects over
    /// the background, and requires the same bytes.
    fn check(
        scene: &Scene,
        seq: u64,
        window: PixelRect,
        (w, h): (u32, u32),
        layout: Layout,
        threads: usize,
    ) {
        let state = scene.frame(seq);
        let bg = FrameState::new(state.view);
        let stride = w as usize * layout.bytes_per_pixel() + 5;
        let len = stride * h as usize;
        fn image(
            buf: &mut [u8],
            (w, h, stride): (u32, u32, usize),
            layout: Layout,
        ) -> ImageMut<'_> {
            ImageMut { data: buf, width: w, height: h, stride, layout }
        }
        let dims = (w, h, stride);
        let per_pixel = |st: &FrameState, pass: Pass| {
            let mut a = vec![0x5au8; len];
            scene.check_request(window, &image(&mut a, dims, layout)).unwrap();
            scene.render_pass(st, window, &mut image(&mut a, dims, layout), pass, 1);
            a
        };
        let (background, everything) =
            (per_pixel(&bg, Pass::Background), per_pixel(&state, Pass::Everything));
        let mut columns = Columns::default();
        let mut fill = |st: &FrameState, what: Fill, start: &[u8]| {
            let mut b = start.to_vec();
            let n = scene.fill(
                st,
                window,
                &mut image(&mut b, dims, layout),
                what,
                threads,
                &mut columns,
            );
            if what != Fill::Objects {
                assert_eq!(n, u64::from(w) * u64::from(h));
            }
            b
        };
        let fresh = vec![0x5au8; len];
        for (what, got, want) in [
            ("background", fill(&bg, Fill::Background, &fresh), &background),
            ("everything", fill(&state, Fill::Everything, &fresh), &everything),
            ("objects", fill(&state, Fill::Objects, &background), &everything),
        ] {
            if let Some(i) = want.iter().zip(&got).position(|(x, y)| x != y) {
                let (row, col) = (i / stride, (i % stride) / layout.bytes_per_pixel());
                panic!(
                    "{what}, frame {seq}, {window:?} at {w}x{h} {layout:?}: pixel ({col}, {row}) \
                     differs: {:?} vs {:?}",
                    &want[i..i + 3.min(len - i)],
                    &got[i..i + 3.min(len - i)]
                );
            }
        }
    }

    #[test]
    fn the_whole_field_at_every_scale_matches_the_per_pixel_background() {
        for scene in scenes() {
            let (sw, sh) = (scene.config().sensor_width, scene.config().sensor_height);
            let all = PixelRect::new(0, 0, sw, sh);
            for seq in [0u64, 37, 211, 600] {
                for size in [(480, 270), (679, 382), (240, 135), (960, 540), (97, 61)] {
                    check(&scene, seq, all, size, Layout::Rgb24, 1);
                }
                check(&scene, seq, all, (320, 180), Layout::Grey8, 1);
            }
        }
    }

    #[test]
    fn random_windows_and_sizes_match_the_per_pixel_background() {
        let mut state = 0x1234_5678_9abc_def0u64;
        let mut next = |n: u32| {
            state = crate::hash::mix64(state.wrapping_add(0x9e37_79b9_7f4a_7c15));
            (state % u64::from(n)) as u32
        };
        for scene in scenes() {
            let (sw, sh) = (scene.config().sensor_width, scene.config().sensor_height);
            for _ in 0..40 {
                let (w, h) = (1 + next(sw / 2), 1 + next(sh / 2));
                let window = PixelRect::new(next(sw - w + 1), next(sh - h + 1), w, h);
                // At 1x (an ROI), or scaled down or up.
                let size = match next(3) {
                    0 => (w, h),
                    1 => ((w / (1 + next(8))).max(1), (h / (1 + next(8))).max(1)),
                    _ => ((w / 4).clamp(1, 300), (h / 2).clamp(1, 200)),
                };
                let layout = if next(4) == 0 { Layout::Grey8 } else { Layout::Rgb24 };
                check(&scene, u64::from(next(900)), window, size, layout, 1);
            }
        }
    }

    #[test]
    fn the_vectorised_byte_is_to_u8() {
        let mut h = 7u32;
        let mut vals = vec![0.0f32, -0.0, 1.0, -1.0, 0.5, 254.9 / 255.0, f32::NAN, f32::INFINITY];
        vals.push(f32::NEG_INFINITY);
        for _ in 0..200_000 {
            h = crate::hash::lattice_finish(h.wrapping_add(0x9e37_79b9));
            vals.push(f32::from_bits(h));
            vals.push(h as f32 / u32::MAX as f32 * 1.4 - 0.2);
        }
        for v in vals {
            assert_eq!(byte(v), u32::from(super::super::to_u8(v)), "{v}");
        }
    }

    #[test]
    fn threads_do_not_change_the_bytes() {
        for scene in scenes() {
            let (sw, sh) = (scene.config().sensor_width, scene.config().sensor_height);
            check(&scene, 5, PixelRect::new(0, 0, sw, sh), (1024, 576), Layout::Rgb24, 2);
        }
    }
}
