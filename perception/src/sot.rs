//! The downstream single-object tracker: a kernelized correlation filter (KCF, Henriques et
//! al., TPAMI 2015) on HOG and colour features, with a three-scale search (as in SAMF and DSST)
//! and a constant-velocity guess of where to search.
//!
//! Why a correlation filter: it follows any target by appearance alone, started from one box,
//! whatever its class (a 10-pixel ball as well as a player), needs no training data, runs in a
//! millisecond or two per frame on a CPU, and, like every appearance tracker, gets worse when
//! its pixels get coarser — which is what the evaluation measures. It is the classical
//! family that OpenCV's `TrackerKCF` and `TrackerCSRT` belong to, so an implementation nobody
//! here wrote can check it (`tests/downstream_tracker.rs`).
//!
//! What it sees: only what a method acquired for the frame, as a list of [`Acquired`] images,
//! each placed in sensor coordinates at its own scale, in order of preference (the ROI at full
//! resolution first, then the FFoV, or the spatial baseline's frame, or a full frame). Every
//! sample of the search window is read from the first image that holds it, so a target half
//! in the ROI is seen sharp where the ROI is and coarse elsewhere. With no image holding the
//! target's predicted centre, the tracker predicts (constant velocity) and learns nothing.
//!
//! Pure: no clock, no threads, no I/O; the FFTs are `rustfft`'s.

use std::sync::Arc;

use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};

use crate::detector::{FrameFormat, FrameView};
use crate::geometry::BBox;

/// One image a method acquired for a frame.
#[derive(Debug, Clone, Copy)]
pub struct Acquired<'a> {
    /// The pixels (RGB or grey).
    pub view: FrameView<'a>,
    /// The sensor rectangle they cover: pixel `(i, j)` of the image shows the sensor area
    /// `region.x1 + i·sx ..`, with `sx = region.width() / view.width`.
    pub region: BBox,
}

impl<'a> Acquired<'a> {
    /// Image pixels per sensor pixel (horizontal).
    pub fn scale(&self) -> f32 {
        self.view.width as f32 / self.region.width().max(1e-6)
    }

    fn contains(&self, x: f32, y: f32) -> bool {
        holds(&self.region, x, y)
    }

    /// The constants of [`sample`](Sampler::sample) for this image, computed once per image
    /// instead of once per sample.
    fn sampler(&self) -> Sampler<'a> {
        let v = self.view;
        Sampler {
            view: v,
            region: self.region,
            sx: v.width as f32 / self.region.width(),
            sy: v.height as f32 / self.region.height(),
            u_max: v.width as f32 - 1.0,
            w_max: v.height as f32 - 1.0,
            last_col: v.width as usize - 1,
            last_row: v.height as usize - 1,
            scale: self.scale(),
        }
    }
}

/// Bilinear sampling of one acquired image.
struct Sampler<'a> {
    view: FrameView<'a>,
    region: BBox,
    /// Image pixels per sensor pixel.
    sx: f32,
    sy: f32,
    u_max: f32,
    w_max: f32,
    last_col: usize,
    last_row: usize,
    /// [`Acquired::scale`].
    scale: f32,
}

/// Whether sensor point `(x, y)` lies in `region` (half-open, as pixels are).
fn holds(region: &BBox, x: f32, y: f32) -> bool {
    x >= region.x1 && x < region.x2 && y >= region.y1 && y < region.y2
}

impl Sampler<'_> {
    fn contains(&self, x: f32, y: f32) -> bool {
        holds(&self.region, x, y)
    }

    /// Bilinear sample at sensor point `(x, y)`, RGB in `[0, 1]` (the reference that
    /// [`sample_grid`] is tested against).
    #[cfg(test)]
    fn sample(&self, x: f32, y: f32) -> [f32; 3] {
        let v = &self.view;
        let u = ((x - self.region.x1) * self.sx - 0.5).clamp(0.0, self.u_max);
        let w = ((y - self.region.y1) * self.sy - 0.5).clamp(0.0, self.w_max);
        // `u` and `w` are clamped to be non-negative, so truncation is their floor (and
        // needs no call into libm, which `floor` is without SSE4.1).
        let (iu, iw) = (u as usize, w as usize);
        let (tu, tw) = (u - iu as f32, w - iw as f32);
        let (iu1, iw1) = ((iu + 1).min(self.last_col), (iw + 1).min(self.last_row));
        let bpp = v.format.bytes_per_pixel();
        self.sample_at(
            Tap { near: iw * v.stride, far: iw1 * v.stride, t: tw },
            Tap { near: bpp * iu, far: bpp * iu1, t: tu },
        )
    }
}

/// Settings of the correlation tracker (defaults: KCF's HOG settings).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SotConfig {
    /// Search window = target size + padding × √(target area) on each axis ...
    pub padding: f32,
    /// ... but at least this many sensor pixels of context: a 10-pixel ball moving 20 pixels a
    /// frame needs room a context in proportion to its size does not give.
    pub min_context: f32,
    /// Ridge regularisation.
    pub lambda: f32,
    /// Gaussian kernel bandwidth.
    pub kernel_sigma: f32,
    /// Width of the desired response, as a fraction of the target size.
    pub output_sigma: f32,
    /// Model learning rate per frame.
    pub learning_rate: f32,
    /// Feature cell size in template pixels.
    pub cell: usize,
    /// The search window is resampled to between `min_template²` and `max_template²` pixels.
    pub min_template: f32,
    /// See `min_template`.
    pub max_template: f32,
    /// Relative scale step of the three-scale search.
    pub scale_step: f32,
    /// A response peak below this is a miss: the model is not updated and the tracker coasts.
    pub min_peak: f32,
}

impl Default for SotConfig {
    fn default() -> Self {
        Self {
            padding: 2.5,
            min_context: 64.0,
            lambda: 1e-4,
            kernel_sigma: 0.5,
            output_sigma: 0.1,
            learning_rate: 0.02,
            cell: 4,
            min_template: 64.0,
            max_template: 96.0,
            scale_step: 1.04,
            min_peak: 0.1,
        }
    }
}

impl SotConfig {
    /// Context added to each side of a `w × h` target's window (sensor pixels).
    fn context(&self, w: f32, h: f32) -> f32 {
        (self.padding * (w * h).sqrt()).max(self.min_context)
    }
}

/// How one frame was handled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SotStep {
    /// The tracker's box after the frame (sensor pixels).
    pub bbox: BBox,
    /// Index of the acquired image that held the target's predicted centre, or `None` when
    /// none did (the box is a prediction).
    pub source: Option<usize>,
    /// Peak of the correlation response (0 when predicted).
    pub peak: f32,
}

/// HOG bins + grey + two colour-opponent channels.
const CHANNELS: usize = 12;
const ORIENTATIONS: usize = 9;

/// The kernelized correlation filter tracker. A clone carries on from the same state.
#[derive(Clone)]
pub struct CorrelationTracker {
    config: SotConfig,
    /// Target centre and size, sensor pixels.
    centre: (f32, f32),
    size: (f32, f32),
    /// Per-frame motion, estimated from the localisations (not from the frames in between).
    velocity: (f32, f32),
    /// The centre at the last localisation and the frames since it: a target seen every
    /// fourth frame (temporal downsampling) moved four frames' worth between two sightings.
    anchor: (f32, f32),
    since: u32,
    /// Template size in cells, and sensor pixels per template pixel at scale 1.
    grid: (usize, usize),
    zoom: f32,
    window: Vec<f32>,
    label_f: Vec<Complex32>,
    model_x: Vec<Complex32>,
    model_alpha: Vec<Complex32>,
    fft: Option<Fft2>,
    initialised: bool,
    // Scratch.
    patch: Vec<[f32; 3]>,
    grey: Vec<f32>,
    feat: Vec<f32>,
    feat_f: Vec<Complex32>,
    tmp: Vec<Complex32>,
}

impl std::fmt::Debug for CorrelationTracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CorrelationTracker")
            .field("centre", &self.centre)
            .field("size", &self.size)
            .field("grid", &self.grid)
            .finish_non_exhaustive()
    }
}

/// Row-then-column 2-D FFT of a `h × w` grid.
#[derive(Clone)]
struct Fft2 {
    w: usize,
    h: usize,
    row: Arc<dyn Fft<f32>>,
    col: Arc<dyn Fft<f32>>,
    row_inv: Arc<dyn Fft<f32>>,
    col_inv: Arc<dyn Fft<f32>>,
    /// The grid transposed (`w` columns of `h`), so that one call transforms every column.
    columns: Vec<Complex32>,
    /// rustfft's scratch, allocated once (its `process` allocates it on every call).
    scratch: Vec<Complex32>,
}

impl Fft2 {
    fn new(h: usize, w: usize) -> Self {
        let mut p = FftPlanner::new();
        let (row, col) = (p.plan_fft_forward(w), p.plan_fft_forward(h));
        let (row_inv, col_inv) = (p.plan_fft_inverse(w), p.plan_fft_inverse(h));
        let scratch = [&row, &col, &row_inv, &col_inv]
            .iter()
            .map(|f| f.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
        Self {
            w,
            h,
            row,
            col,
            row_inv,
            col_inv,
            columns: vec![Complex32::new(0.0, 0.0); w * h],
            scratch: vec![Complex32::new(0.0, 0.0); scratch],
        }
    }

    fn run(&mut self, data: &mut [Complex32], inverse: bool) {
        let (row, col) =
            if inverse { (&self.row_inv, &self.col_inv) } else { (&self.row, &self.col) };
        let (w, h) = (self.w, self.h);
        // Every row, then every column, each in one call (rustfft transforms each chunk of a
        // longer buffer in turn).
        row.process_with_scratch(data, &mut self.scratch[..row.get_inplace_scratch_len()]);
        for (y, r) in data.chunks_exact(w).enumerate() {
            for (x, v) in r.iter().enumerate() {
                self.columns[x * h + y] = *v;
            }
        }
        col.process_with_scratch(
            &mut self.columns,
            &mut self.scratch[..col.get_inplace_scratch_len()],
        );
        for (y, r) in data.chunks_exact_mut(w).enumerate() {
            for (x, v) in r.iter_mut().enumerate() {
                *v = self.columns[x * h + y];
            }
        }
        if inverse {
            let n = 1.0 / (self.w * self.h) as f32;
            for v in data.iter_mut() {
                *v *= n;
            }
        }
    }
}

impl CorrelationTracker {
    /// A tracker with `config`; [`init`](Self::init) starts it.
    pub fn new(config: SotConfig) -> Self {
        Self {
            config,
            centre: (0.0, 0.0),
            size: (1.0, 1.0),
            velocity: (0.0, 0.0),
            anchor: (0.0, 0.0),
            since: 0,
            grid: (1, 1),
            zoom: 1.0,
            window: Vec::new(),
            label_f: Vec::new(),
            model_x: Vec::new(),
            model_alpha: Vec::new(),
            fft: None,
            initialised: false,
            patch: Vec::new(),
            grey: Vec::new(),
            feat: Vec::new(),
            feat_f: Vec::new(),
            tmp: Vec::new(),
        }
    }

    /// The current box, sensor pixels.
    pub fn bbox(&self) -> BBox {
        BBox::from_cxcywh(self.centre.0, self.centre.1, self.size.0, self.size.1)
    }

    /// The sensor area the next [`update`](Self::update) may read (every scale of its
    /// search, at the predicted centre): the pixels a caller has to provide.
    pub fn search_region(&self) -> BBox {
        let (gh, gw) = self.grid;
        let c = self.config.cell as f32;
        let z = self.zoom * self.config.scale_step;
        let (w, h) = (gw as f32 * c * z + 2.0 * z, gh as f32 * c * z + 2.0 * z);
        let guess = (self.centre.0 + self.velocity.0, self.centre.1 + self.velocity.1);
        BBox::from_cxcywh(guess.0, guess.1, w, h)
    }

    /// The sensor area [`init`](Self::init) reads for a target at `target`.
    pub fn init_region(&self, target: BBox) -> BBox {
        let c = &self.config;
        let (w, h) = (target.width().max(2.0), target.height().max(2.0));
        let context = c.context(w, h);
        let (cx, cy) = target.centre();
        // The template is a whole number of cells: allow one cell of rounding on each side.
        let area = ((w + context) * (h + context)).sqrt();
        let cell = c.cell as f32 * area / area.clamp(c.min_template, c.max_template);
        BBox::from_cxcywh(cx, cy, w + context + 2.0 * cell, h + context + 2.0 * cell)
    }

    /// Starts tracking `target` (sensor pixels) in the images acquired for the first frame.
    /// Returns the index of the image the target was learned from, or `None` when no image
    /// holds its centre (the tracker then starts from the box alone and learns at the first
    /// frame that shows it).
    pub fn init(&mut self, sources: &[Acquired<'_>], target: BBox) -> Option<usize> {
        let c = &self.config;
        self.centre = target.centre();
        self.size = (target.width().max(2.0), target.height().max(2.0));
        self.velocity = (0.0, 0.0);
        self.anchor = self.centre;
        self.since = 0;
        // Context on every side in proportion to the target's mean side (as SiamFC's), so a
        // tall thin player gets as much room to move sideways as up and down.
        let context = c.context(self.size.0, self.size.1);
        let win = (self.size.0 + context, self.size.1 + context);
        let area = win.0 * win.1;
        let t = area.sqrt().clamp(c.min_template, c.max_template);
        self.zoom = area.sqrt() / t; // sensor pixels per template pixel
        let cells = |v: f32| ((v / self.zoom / c.cell as f32).round() as usize).max(4);
        self.grid = (cells(win.1), cells(win.0));
        let (gh, gw) = self.grid;
        self.fft = Some(Fft2::new(gh, gw));
        self.window = (0..gh * gw)
            .map(|i| {
                let (y, x) = (i / gw, i % gw);
                let hann = |k: usize, n: usize| {
                    0.5 - 0.5 * (std::f32::consts::TAU * k as f32 / (n as f32 - 1.0).max(1.0)).cos()
                };
                hann(y, gh) * hann(x, gw)
            })
            .collect();
        // Desired response: a Gaussian peaked at (0, 0), wrapped around.
        let sigma =
            (self.size.0 * self.size.1).sqrt() * c.output_sigma / (self.zoom * c.cell as f32);
        let mut y: Vec<Complex32> = (0..gh * gw)
            .map(|i| {
                let (r, q) = (i / gw, i % gw);
                let dy = if r > gh / 2 { r as f32 - gh as f32 } else { r as f32 };
                let dx = if q > gw / 2 { q as f32 - gw as f32 } else { q as f32 };
                Complex32::new((-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp(), 0.0)
            })
            .collect();
        if let Some(f) = self.fft.as_mut() {
            f.run(&mut y, false);
        }
        self.label_f = y;
        self.initialised = false;
        let source = primary(sources, self.centre);
        if source.is_some() {
            self.learn(sources, 1.0);
        }
        source
    }

    /// Tracks the target into a new frame, from what was acquired for it.
    pub fn update(&mut self, sources: &[Acquired<'_>]) -> SotStep {
        let guess = (self.centre.0 + self.velocity.0, self.centre.1 + self.velocity.1);
        self.since = self.since.saturating_add(1);
        let Some(source) = primary(sources, guess) else {
            // Nothing acquired where the target should be: coast.
            self.centre = guess;
            self.velocity = (0.9 * self.velocity.0, 0.9 * self.velocity.1);
            return SotStep { bbox: self.bbox(), source: None, peak: 0.0 };
        };
        if !self.initialised {
            self.centre = guess;
            self.anchor = guess;
            self.since = 0;
            self.learn(sources, 1.0);
            return SotStep { bbox: self.bbox(), source: Some(source), peak: 1.0 };
        }
        let step = self.config.scale_step;
        let mut best = (f32::NEG_INFINITY, (0.0f32, 0.0f32), 1.0f32);
        for s in [1.0 / step, 1.0, step] {
            let (peak, shift) = self.detect(sources, guess, s);
            // A small preference for keeping the size (as SAMF and KCF's scale variants do).
            let score = if s == 1.0 { peak } else { 0.98 * peak };
            if score > best.0 {
                best = (score, shift, s);
            }
        }
        let (peak, shift, s) = best;
        if peak < self.config.min_peak {
            // Lost or hidden: keep going the way it went, and do not learn the occluder.
            self.centre = guess;
            self.velocity = (0.9 * self.velocity.0, 0.9 * self.velocity.1);
            return SotStep { bbox: self.bbox(), source: Some(source), peak };
        }
        let new = (guess.0 + shift.0, guess.1 + shift.1);
        // The motion per frame since the last localisation, however many frames it spans.
        let frames = self.since.max(1) as f32;
        let moved = ((new.0 - self.anchor.0) / frames, (new.1 - self.anchor.1) / frames);
        self.velocity =
            (0.2 * self.velocity.0 + 0.8 * moved.0, 0.2 * self.velocity.1 + 0.8 * moved.1);
        self.centre = new;
        self.anchor = new;
        self.since = 0;
        self.size = (self.size.0 * s, self.size.1 * s);
        self.zoom *= s;
        self.learn(sources, self.config.learning_rate);
        SotStep { bbox: self.bbox(), source: Some(source), peak }
    }

    /// Features of the window centred at `centre` at relative scale `s`, into `feat_f`
    /// (one FFT per channel, channel-major).
    fn features(&mut self, sources: &[Acquired<'_>], centre: (f32, f32), s: f32) {
        let (gh, gw) = self.grid;
        let cell = self.config.cell;
        let (th, tw) = (gh * cell, gw * cell);
        // Sample the window (tw × th template pixels of `zoom · s` sensor pixels each) with a
        // box filter as wide as a template pixel.
        let z = self.zoom * s;
        self.patch.resize(tw * th, [0.0; 3]);
        let x0 = centre.0 - 0.5 * tw as f32 * z;
        let y0 = centre.1 - 0.5 * th as f32 * z;
        let samplers: Vec<Sampler<'_>> = sources.iter().map(Acquired::sampler).collect();
        sample_grid(&samplers, (x0, y0), z, (tw, th), &mut self.patch);
        // Per-cell HOG (gradient orientation histogram of the grey image), grey mean and colour.
        let n = gh * gw;
        self.feat.clear();
        self.feat.resize(CHANNELS * n, 0.0);
        // Grey once per template pixel: each is read five times below.
        self.grey.clear();
        self.grey.extend(self.patch.iter().map(|p| 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]));
        for ty in 0..th {
            for tx in 0..tw {
                let at = |x: usize, y: usize| self.grey[y * tw + x];
                let gx = at((tx + 1).min(tw - 1), ty) - at(tx.saturating_sub(1), ty);
                let gy = at(tx, (ty + 1).min(th - 1)) - at(tx, ty.saturating_sub(1));
                let mag = (gx * gx + gy * gy).sqrt();
                let c = (ty / cell) * gw + tx / cell;
                // No gradient adds nothing (the bins only ever hold sums of non-negative
                // terms): skip its angle, the costliest call here.
                if mag > 0.0 {
                    let mut ang = gy.atan2(gx);
                    if ang < 0.0 {
                        ang += std::f32::consts::PI;
                    }
                    let b = ang / std::f32::consts::PI * ORIENTATIONS as f32;
                    // `b` is in [0, 9]: truncation is its floor.
                    let fb = b as usize;
                    let b0 = fb % ORIENTATIONS;
                    let b1 = (b0 + 1) % ORIENTATIONS;
                    let t = b - fb as f32;
                    self.feat[b0 * n + c] += mag * (1.0 - t);
                    self.feat[b1 * n + c] += mag * t;
                }
                let p = self.patch[ty * tw + tx];
                self.feat[9 * n + c] += self.grey[ty * tw + tx];
                self.feat[10 * n + c] += p[0] - p[1];
                self.feat[11 * n + c] += p[2] - 0.5 * (p[0] + p[1]);
            }
        }
        // Normalise each cell's histogram by the energy of its 3×3 neighbourhood, then clip.
        let mut energy = vec![0.0f32; n];
        for (c, e) in energy.iter_mut().enumerate() {
            *e = (0..ORIENTATIONS).map(|b| self.feat[b * n + c].powi(2)).sum();
        }
        let area = (cell * cell) as f32;
        for cy in 0..gh {
            for cx in 0..gw {
                let mut e = 0.0;
                for dy in -1i32..=1 {
                    for dx in -1i32..=1 {
                        let (y, x) = (cy as i32 + dy, cx as i32 + dx);
                        if y >= 0 && x >= 0 && (y as usize) < gh && (x as usize) < gw {
                            e += energy[y as usize * gw + x as usize];
                        }
                    }
                }
                let norm = 1.0 / (e / 9.0 + 1e-4).sqrt();
                let c = cy * gw + cx;
                for b in 0..ORIENTATIONS {
                    self.feat[b * n + c] = (self.feat[b * n + c] * norm).min(0.4);
                }
                self.feat[9 * n + c] = self.feat[9 * n + c] / area - 0.5;
                self.feat[10 * n + c] /= area;
                self.feat[11 * n + c] /= area;
            }
        }
        self.feat_f.clear();
        self.feat_f.resize(CHANNELS * n, Complex32::new(0.0, 0.0));
        for ch in 0..CHANNELS {
            let dst = &mut self.feat_f[ch * n..(ch + 1) * n];
            for (i, d) in dst.iter_mut().enumerate() {
                *d = Complex32::new(self.feat[ch * n + i] * self.window[i], 0.0);
            }
            if let Some(f) = self.fft.as_mut() {
                f.run(dst, false);
            }
        }
    }

    /// Gaussian kernel correlation of `a` with `b` (both in the Fourier domain), into `tmp`
    /// (Fourier domain).
    fn kernel(&mut self, a: &[Complex32], b: &[Complex32]) {
        let n = self.grid.0 * self.grid.1;
        let energy = |v: &[Complex32]| v.iter().map(|c| c.norm_sqr()).sum::<f32>() / n as f32;
        let (aa, bb) = (energy(a), energy(b));
        self.tmp.clear();
        self.tmp.resize(n, Complex32::new(0.0, 0.0));
        for ch in 0..CHANNELS {
            for i in 0..n {
                self.tmp[i] += a[ch * n + i] * b[ch * n + i].conj();
            }
        }
        if let Some(f) = self.fft.as_mut() {
            f.run(&mut self.tmp, true);
        }
        let total = (n * CHANNELS) as f32;
        let s2 = self.config.kernel_sigma * self.config.kernel_sigma;
        for v in self.tmp.iter_mut() {
            let d = ((aa + bb - 2.0 * v.re) / total).max(0.0);
            *v = Complex32::new((-d / s2).exp(), 0.0);
        }
        if let Some(f) = self.fft.as_mut() {
            f.run(&mut self.tmp, false);
        }
    }

    /// The response peak and the shift it implies (sensor pixels) for a window at `centre`
    /// and relative scale `s`.
    fn detect(
        &mut self,
        sources: &[Acquired<'_>],
        centre: (f32, f32),
        s: f32,
    ) -> (f32, (f32, f32)) {
        self.features(sources, centre, s);
        let zf = std::mem::take(&mut self.feat_f);
        let model = std::mem::take(&mut self.model_x);
        self.kernel(&zf, &model);
        self.model_x = model;
        self.feat_f = zf;
        for (v, a) in self.tmp.iter_mut().zip(&self.model_alpha) {
            *v *= *a;
        }
        let mut resp = std::mem::take(&mut self.tmp);
        if let Some(f) = self.fft.as_mut() {
            f.run(&mut resp, true);
        }
        let (gh, gw) = self.grid;
        let (mut best, mut at) = (f32::NEG_INFINITY, 0usize);
        for (i, v) in resp.iter().enumerate() {
            if v.re > best {
                best = v.re;
                at = i;
            }
        }
        let (r, q) = (at / gw, at % gw);
        // Sub-cell peak by a parabola through the neighbours (wrapped).
        let get = |r: usize, q: usize| resp[(r % gh) * gw + (q % gw)].re;
        let sub = |l: f32, c: f32, rr: f32| {
            let d = l - 2.0 * c + rr;
            if d.abs() > 1e-9 { (0.5 * (l - rr) / d).clamp(-0.5, 0.5) } else { 0.0 }
        };
        let dx = sub(get(r, q + gw - 1), best, get(r, q + 1));
        let dy = sub(get(r + gh - 1, q), best, get(r + 1, q));
        self.tmp = resp;
        let wrap = |k: usize, n: usize| if k > n / 2 { k as f32 - n as f32 } else { k as f32 };
        let cell = self.config.cell as f32 * self.zoom * s;
        (best, ((wrap(q, gw) + dx) * cell, (wrap(r, gh) + dy) * cell))
    }

    /// Learns the appearance at the current box with learning rate `rate` (1: from scratch).
    fn learn(&mut self, sources: &[Acquired<'_>], rate: f32) {
        let centre = self.centre;
        self.features(sources, centre, 1.0);
        let xf = std::mem::take(&mut self.feat_f);
        self.kernel(&xf, &xf);
        let lambda = self.config.lambda;
        let alpha: Vec<Complex32> =
            self.label_f.iter().zip(&self.tmp).map(|(y, k)| y / (k + lambda)).collect();
        if rate >= 1.0 || !self.initialised {
            self.model_x.clone_from(&xf);
            self.model_alpha = alpha;
            self.initialised = true;
        } else {
            for (m, x) in self.model_x.iter_mut().zip(&xf) {
                *m = *m * (1.0 - rate) + x * rate;
            }
            for (m, a) in self.model_alpha.iter_mut().zip(&alpha) {
                *m = *m * (1.0 - rate) + a * rate;
            }
        }
        self.feat_f = xf;
    }
}

/// The first image that holds sensor point `p`.
fn primary(sources: &[Acquired<'_>], p: (f32, f32)) -> Option<usize> {
    sources.iter().position(|s| s.contains(p.0, p.1))
}

/// The colour at sensor point `(x, y)` averaged over a footprint `z` sensor pixels wide, from
/// the first image that holds the point (black outside every image): the reference that
/// [`sample_grid`] is tested against.
#[cfg(test)]
fn sample_footprint(sources: &[Sampler<'_>], x: f32, y: f32, z: f32) -> [f32; 3] {
    let Some(s) = sources.iter().find(|s| s.contains(x, y)) else { return [0.0; 3] };
    // Taps per axis: enough to cover the footprint at the image's own pixel size.
    let taps = ((z * s.scale).ceil() as usize).clamp(1, 4);
    if taps == 1 {
        return s.sample(x, y);
    }
    let mut acc = [0.0; 3];
    let step = z / taps as f32;
    for j in 0..taps {
        for i in 0..taps {
            let px = x - 0.5 * z + (i as f32 + 0.5) * step;
            let py = y - 0.5 * z + (j as f32 + 0.5) * step;
            let v = s.sample(px, py);
            for k in 0..3 {
                acc[k] += v[k];
            }
        }
    }
    let n = (taps * taps) as f32;
    [acc[0] / n, acc[1] / n, acc[2] / n]
}

/// One tap's place along an axis of one image: the byte offsets of the two neighbouring
/// pixels (columns: `bpp ×` index; rows: `stride ×` index) and the weight of the second.
#[derive(Debug, Clone, Copy)]
struct Tap {
    near: usize,
    far: usize,
    t: f32,
}

/// [`sample_footprint`] at every point of a `tw × th` grid of footprints `z` wide whose first
/// centre is `origin + z / 2`, into `out` (row-major). The same values bit for bit: every tap
/// coordinate is the same expression, but the column and row halves of the bilinear lookups,
/// which depend on one axis each, are computed once per grid column and row instead of once
/// per tap (the sampling was the tracker's largest cost).
fn sample_grid(
    sources: &[Sampler<'_>],
    origin: (f32, f32),
    z: f32,
    (tw, th): (usize, usize),
    out: &mut [[f32; 3]],
) {
    let (x0, y0) = origin;
    let cx = |tx: usize| x0 + (tx as f32 + 0.5) * z;
    let cy = |ty: usize| y0 + (ty as f32 + 0.5) * z;
    // Per image: taps per axis, then the column taps (tw × taps) and row taps (th × taps).
    let tables: Vec<(usize, Vec<Tap>, Vec<Tap>)> = sources
        .iter()
        .map(|s| {
            let taps = ((z * s.scale).ceil() as usize).clamp(1, 4);
            let step = z / taps as f32;
            // The tap coordinates exactly as `sample_footprint` computes them.
            let at = |c: f32, i: usize| {
                if taps == 1 { c } else { c - 0.5 * z + (i as f32 + 0.5) * step }
            };
            let bpp = s.view.format.bytes_per_pixel();
            let col = |x: f32| {
                let u = ((x - s.region.x1) * s.sx - 0.5).clamp(0.0, s.u_max);
                let iu = u as usize;
                Tap { near: bpp * iu, far: bpp * (iu + 1).min(s.last_col), t: u - iu as f32 }
            };
            let row = |y: f32| {
                let w = ((y - s.region.y1) * s.sy - 0.5).clamp(0.0, s.w_max);
                let iw = w as usize;
                let stride = s.view.stride;
                Tap { near: stride * iw, far: stride * (iw + 1).min(s.last_row), t: w - iw as f32 }
            };
            let cols = (0..tw).flat_map(|tx| (0..taps).map(move |i| col(at(cx(tx), i)))).collect();
            let rows = (0..th).flat_map(|ty| (0..taps).map(move |j| row(at(cy(ty), j)))).collect();
            (taps, cols, rows)
        })
        .collect();
    for ty in 0..th {
        let y = cy(ty);
        for tx in 0..tw {
            let x = cx(tx);
            let Some(k) = sources.iter().position(|s| s.contains(x, y)) else {
                out[ty * tw + tx] = [0.0; 3];
                continue;
            };
            let (s, (taps, cols, rows)) = (&sources[k], &tables[k]);
            let taps = *taps;
            let (cols, rows) = (&cols[tx * taps..][..taps], &rows[ty * taps..][..taps]);
            if taps == 1 {
                out[ty * tw + tx] = s.sample_at(rows[0], cols[0]);
                continue;
            }
            let mut acc = [0.0; 3];
            for &r in rows {
                for &c in cols {
                    let v = s.sample_at(r, c);
                    for k in 0..3 {
                        acc[k] += v[k];
                    }
                }
            }
            let n = (taps * taps) as f32;
            out[ty * tw + tx] = [acc[0] / n, acc[1] / n, acc[2] / n];
        }
    }
}

impl Sampler<'_> {
    /// A bilinear sample from its row and column halves (the pixel fetch and interpolation of
    /// every sample, `sample` included).
    #[inline]
    fn sample_at(&self, row: Tap, col: Tap) -> [f32; 3] {
        let bytes = self.view.data;
        let (r0, r1, c0, c1) = (row.near, row.far, col.near, col.far);
        let (a, b, c, d) = match self.view.format {
            FrameFormat::Rgb24 => {
                let px = |o: usize| {
                    [f32::from(bytes[o]), f32::from(bytes[o + 1]), f32::from(bytes[o + 2])]
                };
                (px(r0 + c0), px(r0 + c1), px(r1 + c0), px(r1 + c1))
            }
            FrameFormat::Grey8 => {
                let px = |o: usize| {
                    let g = f32::from(bytes[o]);
                    [g, g, g]
                };
                (px(r0 + c0), px(r0 + c1), px(r1 + c0), px(r1 + c1))
            }
        };
        let (tu, tw) = (col.t, row.t);
        let mut out = [0.0; 3];
        for k in 0..3 {
            let top = a[k] + (b[k] - a[k]) * tu;
            let bot = c[k] + (d[k] - c[k]) * tu;
            out[k] = (top + (bot - top) * tw) * (1.0 / 255.0);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_sampler_gives_sample_footprint_bit_for_bit() {
        // A sharp ROI inside a coarse whole field, both textured, in RGB and grey.
        let (fw, fh) = (96usize, 54usize);
        let field: Vec<u8> = (0..fw * fh * 3).map(|i| (i * 131 % 253) as u8).collect();
        let (rw, rh) = (120usize, 90usize);
        let roi: Vec<u8> = (0..rw * rh * 3).map(|i| (i * 71 % 241) as u8).collect();
        let grey: Vec<u8> = (0..rw * rh).map(|i| (i * 29 % 239) as u8).collect();
        fn img(data: &[u8], w: usize, h: usize, format: FrameFormat, region: BBox) -> Acquired<'_> {
            let (width, height, stride) = (w as u32, h as u32, w * format.bytes_per_pixel());
            Acquired { view: FrameView { data, width, height, stride, format }, region }
        }
        let whole = img(&field, fw, fh, FrameFormat::Rgb24, BBox::new(0.0, 0.0, 384.0, 216.0));
        for sharp in [
            img(&roi, rw, rh, FrameFormat::Rgb24, BBox::new(100.0, 60.0, 220.0, 150.0)),
            img(&grey, rw, rh, FrameFormat::Grey8, BBox::new(150.5, 20.25, 270.5, 110.25)),
        ] {
            let samplers = [sharp.sampler(), whole.sampler()];
            for (origin, z, size) in [
                ((80.3, 40.7), 1.0f32, (48usize, 40usize)),
                ((95.0, 55.0), 2.7, (40, 36)),
                ((-20.0, -10.0), 9.5, (44, 30)),
                ((140.2, 30.1), 0.37, (64, 64)),
            ] {
                let mut got = vec![[9.0f32; 3]; size.0 * size.1];
                sample_grid(&samplers, origin, z, size, &mut got);
                for ty in 0..size.1 {
                    for tx in 0..size.0 {
                        let x = origin.0 + (tx as f32 + 0.5) * z;
                        let y = origin.1 + (ty as f32 + 0.5) * z;
                        let want = sample_footprint(&samplers, x, y, z);
                        assert_eq!(got[ty * size.0 + tx], want, "z {z} at ({tx}, {ty})");
                    }
                }
            }
        }
    }

    /// A textured background with a bright square target at `(cx, cy)`.
    fn frame(w: usize, h: usize, cx: f32, cy: f32, side: f32) -> Vec<u8> {
        let mut v = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let o = (y * w + x) * 3;
                let bg = (((x / 7 + y / 5) % 3) * 30 + 40) as u8;
                let inside =
                    (x as f32 - cx).abs() < side / 2.0 && (y as f32 - cy).abs() < side / 2.0;
                let stripe = inside && ((x as f32 - cx + side) as usize / 3).is_multiple_of(2);
                v[o] = if inside { 230 } else { bg };
                v[o + 1] = if stripe {
                    40
                } else if inside {
                    200
                } else {
                    bg
                };
                v[o + 2] = if inside { 60 } else { bg };
            }
        }
        v
    }

    fn view(data: &[u8], w: usize, h: usize) -> Acquired<'_> {
        Acquired {
            view: FrameView {
                data,
                width: w as u32,
                height: h as u32,
                stride: w * 3,
                format: FrameFormat::Rgb24,
            },
            region: BBox::new(0.0, 0.0, w as f32, h as f32),
        }
    }

    #[test]
    fn follows_a_moving_target_and_coasts_without_pixels() {
        let (w, h) = (320, 240);
        let mut t = CorrelationTracker::new(SotConfig::default());
        let f0 = frame(w, h, 100.0, 120.0, 24.0);
        assert_eq!(
            t.init(&[view(&f0, w, h)], BBox::from_cxcywh(100.0, 120.0, 24.0, 24.0)),
            Some(0)
        );
        let mut last = t.bbox();
        for k in 1..40 {
            let cx = 100.0 + 3.0 * k as f32;
            let cy = 120.0 + 1.0 * k as f32;
            let f = frame(w, h, cx, cy, 24.0);
            let step = t.update(&[view(&f, w, h)]);
            let truth = BBox::from_cxcywh(cx, cy, 24.0, 24.0);
            assert!(step.bbox.iou(&truth) > 0.6, "frame {k}: {:?} vs {truth:?}", step.bbox);
            last = step.bbox;
        }
        // No image at all: it predicts, moving on at the speed it had.
        let step = t.update(&[]);
        assert_eq!(step.source, None);
        assert!(step.bbox.centre().0 > last.centre().0 + 1.0);
    }

    #[test]
    fn a_target_seen_every_fourth_frame_is_followed_at_its_speed_per_frame() {
        // Temporal downsampling: pixels at frames 0, 4, 8, ..., nothing in between. The speed
        // is learned per frame, so the guesses in between stay on the target.
        let (w, h) = (480, 240);
        let mut t = CorrelationTracker::new(SotConfig::default());
        let f0 = frame(w, h, 60.0, 120.0, 24.0);
        t.init(&[view(&f0, w, h)], BBox::from_cxcywh(60.0, 120.0, 24.0, 24.0));
        let mut ious = Vec::new();
        for k in 1..=64 {
            let cx = 60.0 + 5.0 * k as f32;
            let truth = BBox::from_cxcywh(cx, 120.0, 24.0, 24.0);
            let step = if k % 4 == 0 {
                let f = frame(w, h, cx, 120.0, 24.0);
                t.update(&[view(&f, w, h)])
            } else {
                t.update(&[])
            };
            ious.push(step.bbox.iou(&truth));
        }
        // After the first sightings, every frame (seen or guessed) overlaps the target.
        let late = &ious[16..];
        assert!(late.iter().all(|&v| v > 0.5), "{ious:?}");
    }

    #[test]
    fn the_search_region_covers_every_sample_it_reads() {
        let (w, h) = (320, 240);
        let f0 = frame(w, h, 100.0, 120.0, 24.0);
        let mut t = CorrelationTracker::new(SotConfig::default());
        let target = BBox::from_cxcywh(100.0, 120.0, 24.0, 30.0);
        let init = t.init_region(target);
        t.init(&[view(&f0, w, h)], target);
        let region = t.search_region();
        // The template of the largest scale, centred where the tracker will look.
        let (gh, gw) = t.grid;
        let z = t.zoom * t.config.scale_step;
        assert!(region.width() >= gw as f32 * 4.0 * z && region.height() >= gh as f32 * 4.0 * z);
        assert!(
            init.width() >= gw as f32 * 4.0 * t.zoom && init.height() >= gh as f32 * 4.0 * t.zoom
        );
    }

    #[test]
    fn reads_each_sample_from_the_first_image_that_holds_it() {
        let full = vec![200u8; 40 * 40 * 3];
        let low = vec![50u8; 10 * 10 * 3];
        let roi = Acquired {
            view: FrameView {
                data: &full,
                width: 40,
                height: 40,
                stride: 120,
                format: FrameFormat::Rgb24,
            },
            region: BBox::new(20.0, 20.0, 60.0, 60.0),
        };
        let ffov = Acquired {
            view: FrameView {
                data: &low,
                width: 10,
                height: 10,
                stride: 30,
                format: FrameFormat::Rgb24,
            },
            region: BBox::new(0.0, 0.0, 100.0, 100.0),
        };
        let srcs = [roi, ffov];
        assert_eq!(primary(&srcs, (30.0, 30.0)), Some(0));
        assert_eq!(primary(&srcs, (10.0, 30.0)), Some(1));
        assert_eq!(primary(&srcs, (130.0, 30.0)), None);
        let samplers = [roi.sampler(), ffov.sampler()];
        assert!((sample_footprint(&samplers, 30.0, 30.0, 2.0)[0] - 200.0 / 255.0).abs() < 1e-3);
        assert!((sample_footprint(&samplers, 10.0, 30.0, 2.0)[0] - 50.0 / 255.0).abs() < 1e-3);
    }
}
