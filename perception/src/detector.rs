//! The saliency detector: an Ultralytics YOLO-11n (detection or oriented-box variant) exported
//! to ONNX, run by tract.
//!
//! The model arrives as bytes (no file I/O here). Each frame is letterboxed straight from the
//! caller's pixels (for the daemon: the FFoV sample in shared memory) into one input tensor that
//! is allocated once and reused; the raw output `(1, 4 + classes [+ 1 angle], anchors)` is decoded
//! into [`Detection`]s in frame pixels and filtered by confidence and NMS. The stride-8 feature
//! map, exported as a second output named `p3`, is kept for RoIAlign.

use std::sync::Arc;

use tract_onnx::prelude::*;

use crate::detection::{Detection, NmsMode, nms};
use crate::geometry::BBox;

/// Which head the model has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum YoloVariant {
    /// Axis-aligned boxes: output `(1, 4 + classes, anchors)`.
    Detect,
    /// Oriented boxes: output `(1, 4 + classes + 1, anchors)`, the last channel the angle.
    Obb,
}

/// Detector settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// Head variant.
    pub variant: YoloVariant,
    /// Smallest class score kept (Ultralytics' default 0.25; the paper's out-of-the-box 0.02).
    pub confidence: f32,
    /// NMS IoU threshold (Ultralytics' default 0.7; the paper's out-of-the-box 0.1).
    pub nms_iou: f32,
    /// Class-aware or class-agnostic NMS (the paper's out-of-the-box: agnostic).
    pub nms: NmsMode,
    /// Most detections returned per frame.
    pub max_detections: usize,
    /// Threads for tract's matrix products (1: run on the caller's thread only).
    pub threads: usize,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            variant: YoloVariant::Detect,
            confidence: 0.25,
            nms_iou: 0.7,
            nms: NmsMode::ClassAware,
            max_detections: 300,
            threads: 1,
        }
    }
}

/// Why the detector failed.
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    /// tract could not load, optimise or run the model.
    #[error("inference: {0}")]
    Inference(String),
    /// The model is not a YOLO of the expected shape.
    #[error("model: {0}")]
    Model(String),
    /// The frame is not what it claims.
    #[error("frame: {0}")]
    Frame(String),
}

pub(crate) fn inference(e: impl std::fmt::Display) -> DetectorError {
    DetectorError::Inference(format!("{e:#}"))
}

/// Pixel layout of a frame handed to the detector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFormat {
    /// R, G, B bytes.
    Rgb24,
    /// One luma byte (replicated to three channels).
    Grey8,
}

impl FrameFormat {
    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            FrameFormat::Rgb24 => 3,
            FrameFormat::Grey8 => 1,
        }
    }
}

/// A frame borrowed from the caller (for example a shared-memory sample).
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    /// Pixel rows, `stride` bytes apart.
    pub data: &'a [u8],
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Bytes per row.
    pub stride: usize,
    /// Layout.
    pub format: FrameFormat,
}

impl FrameView<'_> {
    /// Whether the view is a non-empty image whose rows fit their stride and the buffer.
    pub fn fits(&self) -> bool {
        let (w, h, bpp) =
            (self.width as usize, self.height as usize, self.format.bytes_per_pixel());
        w > 0
            && h > 0
            && self.stride >= w * bpp
            && self.data.len() >= (h - 1) * self.stride + w * bpp
    }
}

/// How a frame was fitted into the model input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Model input pixels per frame pixel.
    pub scale: f32,
    /// Left padding, model input pixels.
    pub pad_x: f32,
    /// Top padding, model input pixels.
    pub pad_y: f32,
}

impl Letterbox {
    /// Frame pixels of a model-input point.
    pub fn to_frame(&self, x: f32, y: f32) -> (f32, f32) {
        ((x - self.pad_x) / self.scale, (y - self.pad_y) / self.scale)
    }

    /// Model-input pixels of a frame point.
    pub fn to_input(&self, x: f32, y: f32) -> (f32, f32) {
        (x * self.scale + self.pad_x, y * self.scale + self.pad_y)
    }
}

/// The stride-8 feature map of the last frame, `channels × height × width`, row-major.
#[derive(Debug, Clone, Copy)]
pub struct FeatureMap<'a> {
    /// Values.
    pub data: &'a [f32],
    /// Channels.
    pub channels: usize,
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// Model-input pixels per feature cell (8).
    pub stride: f32,
    /// How the frame sat in the model input.
    pub letterbox: Letterbox,
}

/// Static facts about the loaded model (for the runtime table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelFacts {
    /// Weights.
    pub parameters: u64,
    /// Multiply-adds per inference ×2, in units of 10⁹.
    pub gflops: f64,
    /// Input width.
    pub input_width: u32,
    /// Input height.
    pub input_height: u32,
    /// Classes.
    pub classes: usize,
    /// Channels of the stride-8 feature map exported as the second output (`p3`), which the
    /// learned policy's RoIAlign features are cut from; `None` when the model has no such
    /// output.
    pub feature_channels: Option<usize>,
}

/// The detector.
#[derive(Debug)]
pub struct YoloDetector {
    state: crate::graph::RunState,
    input: Arc<Tensor>,
    last_raw: Option<TValue>,
    last_p3: Option<TValue>,
    cfg: DetectorConfig,
    facts: ModelFacts,
    anchors: usize,
    letterbox: Letterbox,
}

/// The letterbox grey (114/255), as Ultralytics pads.
const PAD: f32 = 114.0 / 255.0;

impl YoloDetector {
    /// Loads an ONNX YOLO model from `onnx` (bytes of the file). The input shape is read from
    /// the model (it must be static: `1 × 3 × H × W`).
    ///
    /// # Errors
    /// [`DetectorError`] when tract cannot load it or it is not a YOLO of `cfg.variant`.
    pub fn new(onnx: &[u8], cfg: DetectorConfig) -> Result<Self, DetectorError> {
        let model = tract_onnx::onnx().model_for_read(&mut &onnx[..]).map_err(inference)?;
        let fact = model.input_fact(0).map_err(inference)?.clone();
        let shape: Vec<usize> =
            fact.shape.as_concrete_finite().ok().flatten().map(|s| s.to_vec()).ok_or_else(
                || {
                    DetectorError::Model(
                        "the input shape must be static (export with dynamic=False)".into(),
                    )
                },
            )?;

        let [1, 3, h, w] = shape[..] else {
            return Err(DetectorError::Model(format!("input shape {shape:?} is not 1x3xHxW")));
        };
        let typed =
            crate::graph::declutter(model.into_typed().map_err(inference)?).map_err(inference)?;
        let (parameters, gflops) = count_cost(&typed);
        let out =
            typed.output_fact(0).map_err(inference)?.shape.as_concrete().map(<[usize]>::to_vec);
        let Some([1, channels, anchors]) =
            out.as_deref().and_then(|s| <[usize; 3]>::try_from(s).ok())
        else {
            return Err(DetectorError::Model(format!("output 0 shape {out:?} is not 1xCxA")));
        };
        let extra = match cfg.variant {
            YoloVariant::Detect => 4,
            YoloVariant::Obb => 5,
        };
        if channels <= extra {
            return Err(DetectorError::Model(format!(
                "{channels} output channels leave no classes for {:?}",
                cfg.variant
            )));
        }
        let classes = channels - extra;
        let feature_channels = match typed.output_outlets().map_err(inference)?.len() {
            0 | 1 => None,
            _ => {
                let p3 = typed.output_fact(1).map_err(inference)?.shape.as_concrete();
                match p3 {
                    Some(&[1, c, _, _]) => Some(c),
                    other => {
                        return Err(DetectorError::Model(format!(
                            "output 1 (p3) shape {other:?} is not 1xCxHxW"
                        )));
                    }
                }
            }
        };
        let optimized = crate::graph::optimize(typed).map_err(inference)?;
        let state = crate::graph::RunState::new(optimized, cfg.threads).map_err(inference)?;
        let input = Arc::new(Tensor::zero::<f32>(&[1, 3, h, w]).map_err(inference)?);
        Ok(Self {
            state,
            input,
            last_raw: None,
            last_p3: None,
            cfg,
            facts: ModelFacts {
                parameters,
                gflops,
                input_width: w as u32,
                input_height: h as u32,
                classes,
                feature_channels,
            },
            anchors,
            letterbox: Letterbox { scale: 1.0, pad_x: 0.0, pad_y: 0.0 },
        })
    }

    /// Model facts.
    pub fn facts(&self) -> ModelFacts {
        self.facts
    }

    /// Settings.
    pub fn config(&self) -> &DetectorConfig {
        &self.cfg
    }

    /// Detects objects in `frame`; `out` is cleared and filled with boxes in frame pixels.
    ///
    /// # Errors
    /// [`DetectorError::Frame`] when the buffer does not hold the frame it describes,
    /// [`DetectorError::Inference`] when tract fails.
    pub fn detect(
        &mut self,
        frame: &FrameView<'_>,
        out: &mut Vec<Detection>,
    ) -> Result<(), DetectorError> {
        out.clear();
        self.preprocess(frame)?;
        // The state drops its reference to the input after the run, so the buffer is ours
        // again for the next frame (no copy, no new allocation).
        let outputs = self
            .state
            .run(tvec![TValue::from_const(Arc::clone(&self.input))])
            .map_err(inference)?;
        let raw = outputs[0].try_as_plain_ram().map_err(inference)?;
        let raw = raw.as_slice::<f32>().map_err(inference)?;
        self.decode(raw, frame, out);
        self.last_raw = outputs.first().cloned();
        self.last_p3 = outputs.get(1).cloned();
        nms(out, self.cfg.nms_iou, self.cfg.nms, self.cfg.max_detections);
        Ok(())
    }

    /// The model input of the last [`detect`](Self::detect) (`1 × 3 × H × W`, row-major).
    pub fn input(&self) -> Option<&[f32]> {
        self.input.try_as_plain_ram().ok()?.as_slice::<f32>().ok()
    }

    /// The raw output 0 of the last [`detect`](Self::detect), before decoding.
    pub fn raw_output(&self) -> Option<&[f32]> {
        self.last_raw.as_ref()?.try_as_plain_ram().ok()?.as_slice::<f32>().ok()
    }

    /// The stride-8 feature map of the last [`detect`](Self::detect), when the model exports one.
    pub fn feature_map(&self) -> Option<FeatureMap<'_>> {
        let t = self.last_p3.as_ref()?;
        let shape = t.shape();
        let [1, c, h, w] = *shape else { return None };
        let data = t.try_as_plain_ram().ok()?.as_slice::<f32>().ok()?;
        Some(FeatureMap {
            data,
            channels: c,
            height: h,
            width: w,
            stride: 8.0,
            letterbox: self.letterbox,
        })
    }

    fn preprocess(&mut self, f: &FrameView<'_>) -> Result<(), DetectorError> {
        let bpp = f.format.bytes_per_pixel();
        let (fw, fh) = (f.width as usize, f.height as usize);
        if !f.fits() {
            return Err(DetectorError::Frame(format!(
                "{}x{} with stride {} does not fit {} bytes",
                f.width,
                f.height,
                f.stride,
                f.data.len()
            )));
        }
        let (iw, ih) = (self.facts.input_width as usize, self.facts.input_height as usize);
        let scale = (iw as f32 / fw as f32).min(ih as f32 / fh as f32);
        let (nw, nh) = (
            ((fw as f32 * scale).round() as usize).min(iw),
            ((fh as f32 * scale).round() as usize).min(ih),
        );
        let (dw, dh) = ((iw - nw) as f32 / 2.0, (ih - nh) as f32 / 2.0);
        let (left, top) =
            ((dw - 0.1).round().max(0.0) as usize, (dh - 0.1).round().max(0.0) as usize);
        self.letterbox = Letterbox { scale, pad_x: left as f32, pad_y: top as f32 };
        let input = Arc::get_mut(&mut self.input)
            .ok_or_else(|| DetectorError::Inference("input tensor still shared".into()))?;
        let mut view = input.try_as_plain_ram_mut().map_err(inference)?;
        let buf = view.as_slice_mut::<f32>().map_err(inference)?;
        let plane = iw * ih;
        buf.fill(PAD);
        let exact = nw == fw && nh == fh;
        for y in 0..nh {
            let row_out = (top + y) * iw + left;
            if exact {
                let src = &f.data[y * f.stride..y * f.stride + fw * bpp];
                for x in 0..nw {
                    for c in 0..3 {
                        let v = src[x * bpp + if bpp == 3 { c } else { 0 }];
                        buf[c * plane + row_out + x] = f32::from(v) * (1.0 / 255.0);
                    }
                }
                continue;
            }
            // Bilinear resampling (pixel centres aligned, as OpenCV's INTER_LINEAR).
            let sy = ((y as f32 + 0.5) / scale - 0.5).clamp(0.0, (fh - 1) as f32);
            let (y0, wy) = (sy.floor() as usize, sy - sy.floor());
            let y1 = (y0 + 1).min(fh - 1);
            for x in 0..nw {
                let sx = ((x as f32 + 0.5) / scale - 0.5).clamp(0.0, (fw - 1) as f32);
                let (x0, wx) = (sx.floor() as usize, sx - sx.floor());
                let x1 = (x0 + 1).min(fw - 1);
                for c in 0..3 {
                    let ch = if bpp == 3 { c } else { 0 };
                    let p = |yy: usize, xx: usize| f32::from(f.data[yy * f.stride + xx * bpp + ch]);
                    let top_v = p(y0, x0) * (1.0 - wx) + p(y0, x1) * wx;
                    let bot_v = p(y1, x0) * (1.0 - wx) + p(y1, x1) * wx;
                    buf[c * plane + row_out + x] =
                        (top_v * (1.0 - wy) + bot_v * wy) * (1.0 / 255.0);
                }
            }
        }
        Ok(())
    }

    fn decode(&self, raw: &[f32], frame: &FrameView<'_>, out: &mut Vec<Detection>) {
        let a = self.anchors;
        let nc = self.facts.classes;
        let lb = self.letterbox;
        let (fw, fh) = (frame.width as f32, frame.height as f32);
        for i in 0..a {
            let mut best = 0usize;
            let mut score = f32::MIN;
            for c in 0..nc {
                let s = raw[(4 + c) * a + i];
                if s > score {
                    score = s;
                    best = c;
                }
            }
            if score < self.cfg.confidence {
                continue;
            }
            let (cx, cy, w, h) = (raw[i], raw[a + i], raw[2 * a + i], raw[3 * a + i]);
            let (cx, cy) = lb.to_frame(cx, cy);
            let (w, h) = (w / lb.scale, h / lb.scale);
            let mut d = match self.cfg.variant {
                YoloVariant::Detect => {
                    Detection::new(BBox::from_cxcywh(cx, cy, w, h), best as u32, score)
                }
                YoloVariant::Obb => {
                    let angle = raw[(4 + nc) * a + i];
                    let (s, c) = angle.sin_cos();
                    let ew = (w * c).abs() + (h * s).abs();
                    let eh = (w * s).abs() + (h * c).abs();
                    Detection {
                        bbox: BBox::from_cxcywh(cx, cy, ew, eh),
                        class: best as u32,
                        score,
                        angle,
                        obb_size: (w, h),
                    }
                }
            };
            d.bbox = BBox::new(
                d.bbox.x1.clamp(0.0, fw),
                d.bbox.y1.clamp(0.0, fh),
                d.bbox.x2.clamp(0.0, fw),
                d.bbox.y2.clamp(0.0, fh),
            );
            if d.bbox.area() > 0.0 {
                out.push(d);
            }
        }
    }
}

/// `(parameters, GFLOPs)` of a decluttered model: constants' elements, and 2 × the
/// multiply-adds tract's cost model reports.
pub(crate) fn count_cost(model: &TypedModel) -> (u64, f64) {
    let mut params = 0u64;
    let mut fma = 0f64;
    for node in model.nodes() {
        if let Some(c) = node.op_as::<tract_onnx::tract_core::ops::konst::Const>() {
            let t = c.val();
            if t.rank() > 1 {
                params += t.len() as u64;
            }
        }
        let inputs: Vec<&TypedFact> =
            node.inputs.iter().filter_map(|o| model.outlet_fact(*o).ok()).collect();
        if let Ok(costs) = node.op.cost(&inputs) {
            for (cost, n) in costs {
                if let (tract_onnx::tract_core::ops::Cost::FMA(_), Ok(n)) = (cost, n.to_i64()) {
                    fma += n as f64;
                }
            }
        }
    }
    (params, 2.0 * fma / 1e9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn letterbox_round_trips() {
        let lb = Letterbox { scale: 0.5, pad_x: 10.0, pad_y: 4.0 };
        let (x, y) = lb.to_input(100.0, 50.0);
        assert_eq!(lb.to_frame(x, y), (100.0, 50.0));
    }

    #[test]
    fn garbage_is_not_a_model() {
        let e = YoloDetector::new(b"not an onnx file", DetectorConfig::default()).unwrap_err();
        assert!(matches!(e, DetectorError::Inference(_)), "{e}");
    }
}
