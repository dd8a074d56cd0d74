//! The two learned networks, run by tract: the ROI encoder (MobileNetV3-Small on object crops)
//! and the Set Transformer policy over object tokens.

use std::sync::Arc;

use tract_onnx::prelude::*;

use super::LearnedError;
use super::tokens::{DET_DIM, MOTION_DIM, TokenBatch, TokenShape};
use crate::detector::count_cost;

fn tract(e: impl std::fmt::Display) -> LearnedError {
    LearnedError::Inference(format!("{e:#}"))
}

/// Parameter count and GFLOPs per call of a loaded network (for the runtime table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetFacts {
    /// Weights.
    pub parameters: u64,
    /// Giga floating-point operations per call (2 per multiply-add).
    pub gflops: f64,
}

type Plan = crate::graph::RunState;

fn load(onnx: &[u8], threads: usize) -> Result<(Plan, TypedModel, NetFacts), LearnedError> {
    let model = tract_onnx::onnx().model_for_read(&mut &onnx[..]).map_err(tract)?;
    let typed = crate::graph::declutter(model.into_typed().map_err(tract)?).map_err(tract)?;
    let (parameters, gflops) = count_cost(&typed);
    let optimized = crate::graph::optimize(typed.clone()).map_err(tract)?;
    let plan = Plan::new(optimized, threads).map_err(tract)?;
    Ok((plan, typed, NetFacts { parameters, gflops }))
}

fn input_shape(model: &TypedModel, i: usize) -> Result<Vec<usize>, LearnedError> {
    let fact = model.input_fact(i).map_err(tract)?;
    fact.shape
        .as_concrete()
        .map(<[usize]>::to_vec)
        .ok_or_else(|| LearnedError::Model(format!("input {i} must have a static shape")))
}

/// MobileNetV3-Small features of one object crop (`1 × 3 × S × S`, RGB 0–255 → a feature
/// vector; the normalisation is inside the exported graph).
#[derive(Debug)]
pub struct RoiEncoder {
    state: Plan,
    input: Arc<Tensor>,
    size: usize,
    dim: usize,
    out: Vec<f32>,
    facts: NetFacts,
}

impl RoiEncoder {
    /// Loads the encoder from ONNX bytes.
    ///
    /// # Errors
    /// [`LearnedError`] when tract cannot load it or its shapes are not `1×3×S×S → 1×D`.
    pub fn new(onnx: &[u8], threads: usize) -> Result<Self, LearnedError> {
        let (state, typed, facts) = load(onnx, threads)?;
        let shape = input_shape(&typed, 0)?;
        let [1, 3, h, w] = shape[..] else {
            return Err(LearnedError::Model(format!("encoder input {shape:?} is not 1x3xSxS")));
        };
        if h != w {
            return Err(LearnedError::Model(format!("encoder input {h}x{w} is not square")));
        }
        let out = typed.output_fact(0).map_err(tract)?.shape.as_concrete().map(<[usize]>::to_vec);
        let Some([1, dim]) = out.as_deref().and_then(|s| <[usize; 2]>::try_from(s).ok()) else {
            return Err(LearnedError::Model(format!("encoder output {out:?} is not 1xD")));
        };
        Ok(Self {
            state,
            input: Arc::new(Tensor::zero::<f32>(&[1, 3, h, w]).map_err(tract)?),
            size: h,
            dim,
            out: vec![0.0; dim],
            facts,
        })
    }

    /// Crop side in pixels.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Features per crop.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Cost facts.
    pub fn facts(&self) -> NetFacts {
        self.facts
    }

    /// Fills the reused input (`3 × S × S`, e.g. with [`super::crop_resized`]) with `fill`
    /// and runs the encoder: the features of that crop.
    ///
    /// # Errors
    /// [`LearnedError::Inference`] when tract fails.
    pub fn run(&mut self, fill: impl FnOnce(&mut [f32])) -> Result<&[f32], LearnedError> {
        {
            let t = Arc::get_mut(&mut self.input)
                .ok_or_else(|| LearnedError::Inference("encoder input still shared".into()))?;
            let mut view = t.try_as_plain_ram_mut().map_err(tract)?;
            fill(view.as_slice_mut::<f32>().map_err(tract)?);
        }
        let outputs =
            self.state.run(tvec![TValue::from_const(Arc::clone(&self.input))]).map_err(tract)?;
        let v = outputs[0].try_as_plain_ram().map_err(tract)?;
        let v = v.as_slice::<f32>().map_err(tract)?;
        self.out.copy_from_slice(&v[..self.dim]);
        Ok(&self.out)
    }
}

/// The Set Transformer policy: tokens in, selection logits `T_p × N` out.
#[derive(Debug)]
pub struct SetTransformerNet {
    state: Plan,
    shape: TokenShape,
    logits: Vec<f32>,
    facts: NetFacts,
}

/// Input names, in order.
pub const POLICY_INPUTS: [&str; 6] = ["roi", "global", "det", "motion", "mask", "cond"];

impl SetTransformerNet {
    /// Loads the policy from ONNX bytes; the token shape is read from its inputs.
    ///
    /// # Errors
    /// [`LearnedError`] when tract cannot load it or its inputs are not the token arrays.
    pub fn new(onnx: &[u8], threads: usize) -> Result<Self, LearnedError> {
        let (state, typed, facts) = load(onnx, threads)?;
        if typed.inputs.len() != POLICY_INPUTS.len() {
            return Err(LearnedError::Model(format!(
                "{} inputs, expected {POLICY_INPUTS:?}",
                typed.inputs.len()
            )));
        }
        let s: Vec<Vec<usize>> =
            (0..POLICY_INPUTS.len()).map(|i| input_shape(&typed, i)).collect::<Result<_, _>>()?;
        let bad = |what: &str| LearnedError::Model(format!("policy input {what}: {s:?}"));
        let [1, n, to, r1] = s[0][..] else { return Err(bad("roi")) };
        let [1, n2, to2, g1] = s[1][..] else { return Err(bad("global")) };
        let [1, n3, to3, DET_DIM] = s[2][..] else { return Err(bad("det")) };
        let [1, n4, tp, MOTION_DIM] = s[3][..] else { return Err(bad("motion")) };
        if [n2, n3, n4] != [n; 3] || [to2, to3] != [to; 2] || s[4] != [1, n] || r1 < 2 || g1 < 2 {
            return Err(bad("shapes disagree"));
        }
        let shape = TokenShape {
            max_objects: n,
            history: to,
            horizon: tp,
            roi_dim: r1 - 1,
            global_dim: g1 - 1,
        };
        if s[5] != [1, shape.cond_len()] {
            return Err(bad("cond"));
        }
        Ok(Self { state, shape, logits: vec![0.0; n * tp], facts })
    }

    /// The token shape the model was exported with.
    pub fn shape(&self) -> TokenShape {
        self.shape
    }

    /// Cost facts.
    pub fn facts(&self) -> NetFacts {
        self.facts
    }

    /// Logits for `tokens`, `T_p × N` row-major (padding slots very negative).
    ///
    /// # Errors
    /// [`LearnedError`] when the arrays do not have the model's sizes or tract fails.
    pub fn run(&mut self, tokens: &TokenBatch) -> Result<&[f32], LearnedError> {
        let s = self.shape;
        let n = s.max_objects;
        let arrays: [(&[f32], Vec<usize>); 6] = [
            (&tokens.roi, vec![1, n, s.history, s.roi_dim + 1]),
            (&tokens.global, vec![1, n, s.history, s.global_dim + 1]),
            (&tokens.det, vec![1, n, s.history, DET_DIM]),
            (&tokens.motion, vec![1, n, s.horizon, MOTION_DIM]),
            (&tokens.mask, vec![1, n]),
            (&tokens.cond, vec![1, s.cond_len()]),
        ];
        let mut inputs = TVec::new();
        for ((data, shape), name) in arrays.iter().zip(POLICY_INPUTS) {
            if data.len() != shape.iter().product::<usize>() {
                return Err(LearnedError::Model(format!(
                    "{name}: {} values for shape {shape:?}",
                    data.len()
                )));
            }
            inputs.push(Tensor::from_shape(shape, data).map_err(tract)?.into_tvalue());
        }
        let outputs = self.state.run(inputs).map_err(tract)?;
        let v = outputs[0].try_as_plain_ram().map_err(tract)?;
        let v = v.as_slice::<f32>().map_err(tract)?;
        if v.len() != self.logits.len() {
            return Err(LearnedError::Model(format!(
                "{} logits, expected {}",
                v.len(),
                n * s.horizon
            )));
        }
        self.logits.copy_from_slice(v);
        Ok(&self.logits)
    }
}
