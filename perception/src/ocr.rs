//! The downstream text reader: PaddleOCR's PP-OCRv4 text detection (DB) and recognition (CTC)
//! networks, run by tract on whatever pixels were acquired.
//!
//! The models are the ONNX files shipped in the `rapidocr-onnxruntime` 1.4.4 wheel
//! (`scripts/fetch-ocr-models.sh`, `models/ocr/README.md`); the recognizer's character table
//! is read from its ONNX metadata (`character`). The pipeline follows PaddleOCR's: the image is
//! normalised to `(x/255 - 0.5) / 0.5` in BGR order and padded (never resized) to a multiple of
//! 32; the probability map is thresholded at 0.3 and dilated, each connected region kept when
//! its mean probability is at least 0.5, its minimum-area rectangle expanded by DB's unclip
//! rule (ratio 1.6); each rectangle is cut out level, resized to a height of 48 and read by
//! greedy CTC decoding. As in the paper's evaluation (its DeepSolo "with automatic resizing
//! disabled"), nothing upsamples the acquired image before detection: what a coarse
//! acquisition lost stays lost.
//!
//! Pure: the model bytes are passed in; no clock, threads or files.

use tract_onnx::prelude::*;

use crate::detector::{FrameFormat, FrameView};

/// Why the reader failed.
#[derive(Debug, thiserror::Error)]
pub enum OcrError {
    /// tract could not load, optimise or run a model.
    #[error("inference: {0}")]
    Inference(String),
    /// A model is not what the reader expects.
    #[error("model: {0}")]
    Model(String),
    /// The image is not what it claims.
    #[error("image: {0}")]
    Image(String),
}

fn inference(e: impl std::fmt::Display) -> OcrError {
    OcrError::Inference(e.to_string())
}

/// Settings of the reader (PaddleOCR's defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OcrConfig {
    /// Probability threshold of the text map.
    pub map_threshold: f32,
    /// Smallest mean probability of a kept region.
    pub box_threshold: f32,
    /// DB unclip ratio: a region's rectangle grows by `area · ratio / perimeter` on each side.
    pub unclip_ratio: f32,
    /// Height of the recognizer's input.
    pub rec_height: usize,
    /// Width of the recognizer's input (longer crops get a wider input).
    pub rec_width: usize,
    /// Largest side of the detector's input; larger images are refused.
    pub max_side: usize,
}

impl Default for OcrConfig {
    fn default() -> Self {
        Self {
            map_threshold: 0.3,
            box_threshold: 0.5,
            unclip_ratio: 1.6,
            rec_height: 48,
            rec_width: 320,
            max_side: 2048,
        }
    }
}

/// One line of text found and read.
#[derive(Debug, Clone, PartialEq)]
pub struct TextLine {
    /// Its rectangle's corners in image pixels: top-left, top-right, bottom-right, bottom-left
    /// as the text reads.
    pub quad: [[f32; 2]; 4],
    /// What the recognizer read.
    pub text: String,
    /// Mean probability of the characters read (0 for an empty string).
    pub confidence: f32,
}

/// PP-OCRv4 detection + recognition.
pub struct TextReader {
    det: Plans,
    rec: Plans,
    charset: Vec<String>,
    config: OcrConfig,
}

impl std::fmt::Debug for TextReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TextReader")
            .field("characters", &self.charset.len())
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

/// Parses an ONNX model (its symbolic value infos ignored: they conflict with concrete input
/// facts).
fn parse(onnx: &[u8]) -> Result<InferenceModel, OcrError> {
    tract_onnx::onnx()
        .with_ignore_value_info(true)
        .with_ignore_output_shapes(true)
        .model_for_read(&mut &onnx[..])
        .map_err(inference)
}

/// Optimises `model` for an input of `1 × 3 × h × w`.
fn plan(
    model: &InferenceModel,
    h: TDim,
    w: TDim,
) -> Result<std::sync::Arc<TypedSimplePlan>, OcrError> {
    let mut model = model.clone();
    model.set_input_fact(0, f32::fact([1.to_dim(), 3.to_dim(), h, w]).into()).map_err(inference)?;
    let typed = model.into_typed().map_err(inference)?;
    let typed = crate::graph::declutter(typed).map_err(inference)?;
    crate::graph::optimize(typed).map_err(inference)?.into_runnable().map_err(inference)
}

/// A model and its plans for the input sizes seen so far (most recent first). tract cannot
/// type these networks with a symbolic input size (the detector's feature-pyramid
/// concatenation and a reshape in the recognizer do not unify), so each size is a plan;
/// inputs are padded up to a few sizes so that a few plans serve every image.
struct Plans {
    name: &'static str,
    model: InferenceModel,
    plans: Vec<((usize, usize), std::sync::Arc<TypedSimplePlan>)>,
}

impl Plans {
    /// Plans kept per model.
    const KEEP: usize = 24;

    fn get(&mut self, h: usize, w: usize) -> Result<std::sync::Arc<TypedSimplePlan>, OcrError> {
        if let Some(i) = self.plans.iter().position(|(k, _)| *k == (h, w)) {
            let entry = self.plans.remove(i);
            let p = std::sync::Arc::clone(&entry.1);
            self.plans.insert(0, entry);
            return Ok(p);
        }
        let p = plan(&self.model, h.to_dim(), w.to_dim())
            .map_err(|e| OcrError::Inference(format!("{} at {w}x{h}: {e}", self.name)))?;
        self.plans.insert(0, ((h, w), std::sync::Arc::clone(&p)));
        self.plans.truncate(Self::KEEP);
        Ok(p)
    }
}

/// Detector input sizes (multiples of 32, as the network needs).
const DET_SIZES: [usize; 12] = [32, 64, 96, 128, 192, 256, 384, 512, 768, 1024, 1536, 2048];
/// Recognizer input widths (at least PaddleOCR's 320).
const REC_WIDTHS: [usize; 6] = [320, 480, 640, 960, 1280, 1920];

impl TextReader {
    /// Loads the detection and recognition models from their ONNX bytes.
    ///
    /// # Errors
    /// [`OcrError`] when tract cannot load a model or the recognizer carries no character
    /// table.
    pub fn new(det_onnx: &[u8], rec_onnx: &[u8], config: OcrConfig) -> Result<Self, OcrError> {
        let det_model =
            parse(det_onnx).map_err(|e| OcrError::Inference(format!("detector: {e}")))?;
        let rec_model =
            parse(rec_onnx).map_err(|e| OcrError::Inference(format!("recognizer: {e}")))?;
        let table = rec_model
            .properties
            .get("onnx.metadata_props.character")
            .and_then(|t| t.try_as_plain_ram().ok()?.to_scalar::<String>().ok().cloned())
            .ok_or_else(|| {
                OcrError::Model("the recognizer has no `character` table in its metadata".into())
            })?;
        // Index 0 is CTC's blank; the table follows; PaddleOCR appends a space.
        let mut charset = vec![String::new()];
        charset.extend(table.lines().map(str::to_owned));
        charset.push(" ".into());
        let mut reader = Self {
            det: Plans { name: "detector", model: det_model, plans: Vec::new() },
            rec: Plans { name: "recognizer", model: rec_model, plans: Vec::new() },
            charset,
            config,
        };
        // The common sizes up front, so a broken model fails here and not on the first image.
        reader.det.get(64, 256)?;
        reader.rec.get(config.rec_height, config.rec_width)?;
        Ok(reader)
    }

    /// Characters the recognizer can output (CTC blank excluded).
    pub fn characters(&self) -> usize {
        self.charset.len() - 1
    }

    /// Finds and reads every line of text in `image`.
    ///
    /// # Errors
    /// [`OcrError::Image`] for a malformed or oversized image, [`OcrError::Inference`] when
    /// tract fails.
    pub fn read(&mut self, image: &FrameView<'_>) -> Result<Vec<TextLine>, OcrError> {
        let (w, h) = (image.width as usize, image.height as usize);
        check(image)?;
        if w.max(h) > self.config.max_side {
            return Err(OcrError::Image(format!(
                "{w}x{h} is larger than the reader's {} pixels",
                self.config.max_side
            )));
        }
        let bucket =
            |v: usize| DET_SIZES.iter().copied().find(|&s| s >= v).unwrap_or(v.div_ceil(32) * 32);
        let (pw, ph) = (bucket(w), bucket(h));
        let det = self.det.get(ph, pw)?;
        let mut input = tract_ndarray::Array4::<f32>::zeros((1, 3, ph, pw));
        for y in 0..h {
            for x in 0..w {
                let p = pixel(image, x, y);
                // BGR, as PaddleOCR's networks were trained.
                for (c, v) in [p[2], p[1], p[0]].into_iter().enumerate() {
                    input[[0, c, y, x]] = (v / 255.0 - 0.5) / 0.5;
                }
            }
        }
        let out = det.run(tvec![Tensor::from(input).into()]).map_err(inference)?;
        let map = out[0].to_plain_array_view::<f32>().map_err(inference)?;
        let shape = map.shape().to_vec();
        let (mh, mw) = (shape[shape.len() - 2], shape[shape.len() - 1]);
        let prob: Vec<f32> = map.iter().copied().collect();
        let mut lines = Vec::new();
        for region in regions(&prob, mw, mh, w, h, self.config.map_threshold) {
            let score = region.iter().map(|&i| prob[i]).sum::<f32>() / region.len() as f32;
            if score < self.config.box_threshold || region.len() < 4 {
                continue;
            }
            let pts: Vec<(f32, f32)> =
                region.iter().map(|&i| ((i % mw) as f32 + 0.5, (i / mw) as f32 + 0.5)).collect();
            let Some(rect) = min_area_rect(&pts) else { continue };
            let rect = rect.unclip(self.config.unclip_ratio);
            if rect.short_side() < 3.0 {
                continue;
            }
            let quad = rect.reading_quad();
            let (text, confidence) = self.recognise(image, &quad)?;
            lines.push(TextLine { quad, text, confidence });
        }
        // Reading order: top to bottom, then left to right.
        lines.sort_by(|a, b| {
            let ka = (a.quad[0][1] / 8.0).round() * 1e6 + a.quad[0][0];
            let kb = (b.quad[0][1] / 8.0).round() * 1e6 + b.quad[0][0];
            ka.total_cmp(&kb)
        });
        Ok(lines)
    }

    /// Reads the text inside `quad` (reading order corners) of `image`.
    fn recognise(
        &mut self,
        image: &FrameView<'_>,
        quad: &[[f32; 2]; 4],
    ) -> Result<(String, f32), OcrError> {
        let dist = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        let (qw, qh) = (dist(quad[0], quad[1]).max(1.0), dist(quad[0], quad[3]).max(1.0));
        let hh = self.config.rec_height;
        let ratio = qw / qh;
        let width = ((hh as f32 * ratio).ceil() as usize).max(1);
        let width = width.min(REC_WIDTHS[REC_WIDTHS.len() - 1]);
        let input_w = REC_WIDTHS
            .iter()
            .copied()
            .find(|&v| v >= width.max(self.config.rec_width))
            .unwrap_or(width);
        let mut input = tract_ndarray::Array4::<f32>::zeros((1, 3, hh, input_w));
        // Sample the quad level: bilinear along its two axes, averaged over the footprint
        // when the crop shrinks.
        let (ux, uy) =
            ((quad[1][0] - quad[0][0]) / width as f32, (quad[1][1] - quad[0][1]) / width as f32);
        let (vx, vy) =
            ((quad[3][0] - quad[0][0]) / hh as f32, (quad[3][1] - quad[0][1]) / hh as f32);
        let step = (ux.hypot(uy)).max(vx.hypot(vy));
        let taps = (step.ceil() as usize).clamp(1, 4);
        for r in 0..hh {
            for c in 0..width {
                let mut acc = [0.0f32; 3];
                for j in 0..taps {
                    for i in 0..taps {
                        let (fu, fv) = (
                            c as f32 + (i as f32 + 0.5) / taps as f32,
                            r as f32 + (j as f32 + 0.5) / taps as f32,
                        );
                        let x = quad[0][0] + ux * fu + vx * fv;
                        let y = quad[0][1] + uy * fu + vy * fv;
                        let p = bilinear(image, x, y);
                        for k in 0..3 {
                            acc[k] += p[k];
                        }
                    }
                }
                let n = (taps * taps) as f32;
                for (ch, v) in [acc[2], acc[1], acc[0]].into_iter().enumerate() {
                    input[[0, ch, r, c]] = (v / n / 255.0 - 0.5) / 0.5;
                }
            }
        }
        let rec = self.rec.get(hh, input_w)?;
        let out = rec.run(tvec![Tensor::from(input).into()]).map_err(inference)?;
        let probs = out[0].to_plain_array_view::<f32>().map_err(inference)?;
        let shape = probs.shape().to_vec();
        let (steps, classes) = (shape[1], shape[2]);
        if classes != self.charset.len() {
            return Err(OcrError::Model(format!(
                "the recognizer outputs {classes} classes, its table has {}",
                self.charset.len()
            )));
        }
        let flat: Vec<f32> = probs.iter().copied().collect();
        let (mut text, mut conf, mut n, mut prev) = (String::new(), 0.0f32, 0usize, 0usize);
        for t in 0..steps {
            let row = &flat[t * classes..(t + 1) * classes];
            let (best, p) =
                row.iter().enumerate().fold((0usize, f32::NEG_INFINITY), |acc, (i, &v)| {
                    if v > acc.1 { (i, v) } else { acc }
                });
            if best != 0 && best != prev {
                text.push_str(self.charset[best].as_str());
                conf += p;
                n += 1;
            }
            prev = best;
        }
        Ok((text, if n > 0 { conf / n as f32 } else { 0.0 }))
    }
}

fn check(image: &FrameView<'_>) -> Result<(), OcrError> {
    let (w, h) = (image.width as usize, image.height as usize);
    if !image.fits() {
        return Err(OcrError::Image(format!(
            "{w}x{h} (stride {}) does not fit a {}-byte buffer",
            image.stride,
            image.data.len()
        )));
    }
    Ok(())
}

#[inline]
fn pixel(image: &FrameView<'_>, x: usize, y: usize) -> [f32; 3] {
    match image.format {
        FrameFormat::Rgb24 => {
            let o = y * image.stride + 3 * x;
            [f32::from(image.data[o]), f32::from(image.data[o + 1]), f32::from(image.data[o + 2])]
        }
        FrameFormat::Grey8 => {
            let g = f32::from(image.data[y * image.stride + x]);
            [g, g, g]
        }
    }
}

/// Bilinear sample at pixel-space point `(x, y)` (pixel centres at `+0.5`), edge-clamped.
fn bilinear(image: &FrameView<'_>, x: f32, y: f32) -> [f32; 3] {
    let (w, h) = (image.width as f32, image.height as f32);
    let (u, v) = ((x - 0.5).clamp(0.0, w - 1.0), (y - 0.5).clamp(0.0, h - 1.0));
    let (iu, iv) = (u.floor() as usize, v.floor() as usize);
    let (tu, tv) = (u - iu as f32, v - iv as f32);
    let (iu1, iv1) =
        ((iu + 1).min(image.width as usize - 1), (iv + 1).min(image.height as usize - 1));
    let (a, b, c, d) = (
        pixel(image, iu, iv),
        pixel(image, iu1, iv),
        pixel(image, iu, iv1),
        pixel(image, iu1, iv1),
    );
    let mut out = [0.0; 3];
    for k in 0..3 {
        let top = a[k] + (b[k] - a[k]) * tu;
        let bot = c[k] + (d[k] - c[k]) * tu;
        out[k] = top + (bot - top) * tv;
    }
    out
}

/// Connected regions (4-neighbourhood) of the thresholded and 2×2-dilated map, inside the
/// image's own `w × h` (not the padding); each a list of map indices.
fn regions(
    prob: &[f32],
    mw: usize,
    mh: usize,
    w: usize,
    h: usize,
    threshold: f32,
) -> Vec<Vec<usize>> {
    let (w, h) = (w.min(mw), h.min(mh));
    let mut on = vec![false; mw * mh];
    for y in 0..h {
        for x in 0..w {
            if prob[y * mw + x] > threshold {
                // Dilation by a 2×2 kernel, as PaddleOCR's `use_dilation`.
                for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let (yy, xx) = (y + dy, x + dx);
                    if yy < h && xx < w {
                        on[yy * mw + xx] = true;
                    }
                }
            }
        }
    }
    let mut seen = vec![false; mw * mh];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mw * mh {
        if !on[start] || seen[start] {
            continue;
        }
        let mut region = Vec::new();
        seen[start] = true;
        stack.push(start);
        while let Some(i) = stack.pop() {
            region.push(i);
            let (x, y) = (i % mw, i / mw);
            let mut visit = |j: usize| {
                if on[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < mw {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - mw);
            }
            if y + 1 < mh {
                visit(i + mw);
            }
        }
        out.push(region);
    }
    out
}

/// A rotated rectangle: centre, half sizes along its own axes, and the angle of its first
/// axis.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RotatedRect {
    cx: f32,
    cy: f32,
    half_u: f32,
    half_v: f32,
    angle: f32,
}

impl RotatedRect {
    fn short_side(&self) -> f32 {
        2.0 * self.half_u.min(self.half_v)
    }

    /// DB's unclip: every side moves out by `area · ratio / perimeter`.
    fn unclip(self, ratio: f32) -> Self {
        let (w, h) = (2.0 * self.half_u, 2.0 * self.half_v);
        let d = w * h * ratio / (2.0 * (w + h)).max(1e-6);
        Self { half_u: self.half_u + d, half_v: self.half_v + d, ..self }
    }

    /// Corners in reading order: the long axis runs left to right, the text upright.
    fn reading_quad(&self) -> [[f32; 2]; 4] {
        let (mut a, mut hu, mut hv) = (self.angle, self.half_u, self.half_v);
        if hv > hu {
            // Make the first axis the long one.
            a += std::f32::consts::FRAC_PI_2;
            std::mem::swap(&mut hu, &mut hv);
        }
        // Point the long axis rightwards (text is never upside down here).
        let (mut ux, mut uy) = (a.cos(), a.sin());
        if ux < 0.0 {
            ux = -ux;
            uy = -uy;
        }
        let (vx, vy) = (-uy, ux);
        let p = |su: f32, sv: f32| {
            [self.cx + su * hu * ux + sv * hv * vx, self.cy + su * hu * uy + sv * hv * vy]
        };
        [p(-1.0, -1.0), p(1.0, -1.0), p(1.0, 1.0), p(-1.0, 1.0)]
    }
}

/// The minimum-area rectangle around `points` (rotating calipers over their convex hull).
fn min_area_rect(points: &[(f32, f32)]) -> Option<RotatedRect> {
    let hull = convex_hull(points);
    if hull.len() < 3 {
        let (x, y) = *points.first()?;
        return Some(RotatedRect { cx: x, cy: y, half_u: 0.5, half_v: 0.5, angle: 0.0 });
    }
    let mut best: Option<(f32, RotatedRect)> = None;
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let angle = (b.1 - a.1).atan2(b.0 - a.0);
        let (c, s) = (angle.cos(), angle.sin());
        let (mut u0, mut u1, mut v0, mut v1) =
            (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
        for &(x, y) in &hull {
            let (u, v) = (x * c + y * s, -x * s + y * c);
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
        // Pixel centres: the region covers half a pixel more on every side.
        let (w, h) = (u1 - u0 + 1.0, v1 - v0 + 1.0);
        let area = w * h;
        if best.is_none_or(|(a, _)| area < a) {
            let (mu, mv) = (0.5 * (u0 + u1), 0.5 * (v0 + v1));
            let rect = RotatedRect {
                cx: mu * c - mv * s,
                cy: mu * s + mv * c,
                half_u: 0.5 * w,
                half_v: 0.5 * h,
                angle,
            };
            best = Some((area, rect));
        }
    }
    best.map(|b| b.1)
}

/// Convex hull (Andrew's monotone chain), counter-clockwise.
fn convex_hull(points: &[(f32, f32)]) -> Vec<(f32, f32)> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: (f32, f32), a: (f32, f32), b: (f32, f32)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f32, f32)> = Vec::with_capacity(2 * p.len());
    for &q in &p {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    let lower = hull.len() + 1;
    for &q in p.iter().rev().skip(1) {
        while hull.len() >= lower && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    hull.pop();
    hull
}

/// What `lines` say inside the convex quadrilateral `quad` (image pixels, any corner order):
/// the texts of the lines whose centre lies in it, in reading order, spaces removed. This is how
/// a reading is matched to one word when a crop also holds its neighbours.
pub fn text_inside(lines: &[TextLine], quad: &[[f32; 2]; 4]) -> String {
    lines
        .iter()
        .filter(|l| {
            let c = l.quad.iter().fold([0.0f32; 2], |a, p| [a[0] + p[0] / 4.0, a[1] + p[1] / 4.0]);
            inside_quad(quad, c)
        })
        .map(|l| l.text.replace(' ', ""))
        .collect()
}

/// Whether `p` lies inside the convex quadrilateral `q`.
fn inside_quad(q: &[[f32; 2]; 4], p: [f32; 2]) -> bool {
    let mut sign = 0.0f32;
    for i in 0..4 {
        let (a, b) = (q[i], q[(i + 1) % 4]);
        let c = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        if c != 0.0 {
            if sign != 0.0 && c.signum() != sign {
                return false;
            }
            sign = c.signum();
        }
    }
    true
}

/// Levenshtein distance between two strings (by characters).
pub fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.iter().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rectangle_of_a_tilted_bar_is_tilted_and_reads_left_to_right() {
        // A 40 x 6 bar turned by 0.3 rad.
        let (c, s) = (0.3f32.cos(), 0.3f32.sin());
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..6 {
                let (u, v) = (i as f32 - 20.0, j as f32 - 3.0);
                pts.push((50.0 + u * c - v * s, 50.0 + u * s + v * c));
            }
        }
        let r = min_area_rect(&pts).unwrap();
        assert!((r.half_u.max(r.half_v) - 20.0).abs() < 1.5, "{r:?}");
        assert!((r.half_u.min(r.half_v) - 3.0).abs() < 1.5, "{r:?}");
        let q = r.reading_quad();
        let top = (q[1][1] - q[0][1]).atan2(q[1][0] - q[0][0]);
        assert!((top - 0.3).abs() < 0.05, "top edge at {top}");
        assert!(q[1][0] > q[0][0] && q[3][1] > q[0][1]);
        let grown = r.unclip(1.6);
        assert!(grown.half_v > r.half_v + 2.0);
    }

    #[test]
    fn text_inside_keeps_the_lines_centred_on_the_word() {
        let line = |x: f32, t: &str| TextLine {
            quad: [[x, 10.0], [x + 20.0, 10.0], [x + 20.0, 20.0], [x, 20.0]],
            text: t.into(),
            confidence: 0.9,
        };
        let lines = [line(0.0, "Ca fe"), line(22.0, "24"), line(100.0, "other")];
        let word = [[-2.0, 5.0], [45.0, 5.0], [45.0, 25.0], [-2.0, 25.0]];
        assert_eq!(text_inside(&lines, &word), "Cafe24");
    }

    #[test]
    fn edit_distance_counts_edits() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("Cafe", "Cafe"), 0);
    }
}
