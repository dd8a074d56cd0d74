//! The learned scanpath policy (the paper's A.4): object tokens built from the tracker's
//! history, a Set Transformer over them, selection logits for each of the next `T_p` frames.
//!
//! - [`features`]: RoIAlign on the detector's stride-8 map (global features) and object crops
//!   for the ROI encoder;
//! - [`tokens`]: per-track feature memories and the fixed-shape token arrays;
//! - [`nets`]: the ROI encoder (MobileNetV3-Small) and the Set Transformer, run by tract;
//! - [`npy`]: reading recorded test vectors;
//! - [`LearnedPolicy`]: the [`Policy`] that plans with them.
//!
//! Shapes and semantics of every input and output: `docs/policy.md`. Pure like the rest of the
//! crate: the caller passes frames, features and frame numbers in.

pub mod features;
pub mod nets;
pub mod npy;
pub mod tokens;

pub use features::{
    ROI_ALIGN_BINS, crop_footprint, crop_resized, crop_resized_part, roi_align, roi_align_len,
};
pub use nets::{NetFacts, POLICY_INPUTS, RoiEncoder, SetTransformerNet};
pub use tokens::{DET_DIM, MOTION_DIM, TokenBatch, TokenBuilder, TokenShape};

use crate::geometry::BBox;
use crate::planner::{CropFn, FrameInput};
use crate::policy::{PlanContext, PlanGeometry, PlannedWindow, Policy, Window, code};
use crate::tracker::Track;

/// Errors of the learned networks.
#[derive(Debug, thiserror::Error)]
pub enum LearnedError {
    /// tract could not load, optimise or run a network.
    #[error("inference: {0}")]
    Inference(String),
    /// A network does not have the expected inputs or outputs.
    #[error("model: {0}")]
    Model(String),
}

/// How a plan is read out of the logits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decode {
    /// The most likely object each frame.
    Argmax,
    /// A sample of each frame's softmax, from a seeded generator (replayable).
    Sample {
        /// Seed.
        seed: u64,
    },
}

/// The tracks whose box (track pixels; `track_to_sensor` sensor pixels each), predicted
/// `ahead` frames past the tracker's latest update, lies wholly in `window` (sensor pixels),
/// with that box in the ROI image's sensor-pixel coordinates (relative to the window's corner):
/// the objects "contained in the foveated region" whose crops feed the ROI encoder.
pub fn objects_in_window<'a>(
    tracks: &'a [Track],
    window: &Window,
    track_to_sensor: f32,
    ahead: u32,
) -> impl Iterator<Item = (&'a Track, BBox)> + 'a {
    let w = window.bbox();
    tracks.iter().filter(|t| t.time_since_update == 0).filter_map(move |t| {
        let b = t.predicted(ahead).scaled(track_to_sensor, track_to_sensor);
        b.is_inside(&w, 0.0)
            .then(|| (t, BBox::new(b.x1 - w.x1, b.y1 - w.y1, b.x2 - w.x1, b.y2 - w.y1)))
    })
}

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// What the learned policy reads between plans, fed by the
/// [`Planner`](crate::planner::Planner) through the [`Policy`] hooks: the token builder (the
/// detections' RoIAlign features, the ROI encoder's features of the objects inside the ROI),
/// the ROI encoder, and the conditioning target's initial box. The learned policy holds one;
/// so does the training data's behaviour policy, which builds the same tokens without a
/// network to run.
#[derive(Debug)]
pub struct PolicyInputs {
    builder: TokenBuilder,
    encoder: Option<RoiEncoder>,
    condition: Option<BBox>,
    zeros: Vec<f32>,
}

impl PolicyInputs {
    /// Inputs for models of `shape`: no encoder (no ROI features), unconditioned.
    pub fn new(shape: TokenShape) -> Self {
        Self {
            builder: TokenBuilder::new(shape),
            encoder: None,
            condition: None,
            zeros: vec![0.0; shape.global_dim],
        }
    }

    /// With the ROI encoder that gives the objects' ROI features.
    pub fn with_encoder(mut self, encoder: RoiEncoder) -> Self {
        self.encoder = Some(encoder);
        self
    }

    /// Conditions the next stream on the object at `initial` (sensor pixels), or on nothing.
    pub fn set_condition_box(&mut self, initial: Option<BBox>) {
        self.condition = initial;
    }

    /// The conditioning target's initial box (sensor pixels).
    pub fn condition_box(&self) -> Option<BBox> {
        self.condition
    }

    /// The token builder.
    pub fn builder(&self) -> &TokenBuilder {
        &self.builder
    }

    /// The token builder, to feed it by hand.
    pub fn builder_mut(&mut self) -> &mut TokenBuilder {
        &mut self.builder
    }

    /// The ROI encoder.
    pub fn encoder(&self) -> Option<&RoiEncoder> {
        self.encoder.as_ref()
    }

    /// The ROI encoder, given back.
    pub fn into_encoder(self) -> Option<RoiEncoder> {
        self.encoder
    }

    /// A new stream: every track forgotten, the conditioning token set from `features` (the
    /// RoIAlign features at the condition box in the first frame; zeros when the caller had
    /// none, so that the box alone conditions).
    pub fn start(&mut self, features: Option<&[f32]>, g: &PlanGeometry) {
        self.builder.forget();
        let image = image_of(g);
        match self.condition {
            Some(b) => {
                let s = 1.0 / g.track_to_sensor;
                let f = features.unwrap_or(&self.zeros);
                self.builder.set_condition(Some((f, b.scaled(s, s))), image);
            }
            None => self.builder.set_condition(None, image),
        }
    }

    /// One frame's detections' features (the tracker was just updated with them).
    pub fn observe(&mut self, sequence: u64, tracks: &[Track], frame: &FrameInput<'_>) {
        self.builder.observe_detections(sequence, tracks, frame.detections, frame.features);
    }

    /// Whether there is an encoder to read crops with.
    pub fn wants_roi(&self) -> bool {
        self.encoder.is_some()
    }

    /// The ROI encoder's features of track `id`'s crop at `rect` (ROI image pixels), read
    /// through `crop`.
    ///
    /// # Errors
    /// tract failed.
    pub fn observe_roi(
        &mut self,
        sequence: u64,
        id: u64,
        rect: &BBox,
        crop: &mut CropFn<'_>,
    ) -> Result<(), LearnedError> {
        let Some(encoder) = self.encoder.as_mut() else { return Ok(()) };
        let size = encoder.size();
        let features = encoder.run(|input| crop(rect, size, input))?;
        self.builder.observe_roi(sequence, id, features);
        Ok(())
    }
}

/// The detector's image size of a plan geometry.
fn image_of(g: &PlanGeometry) -> (f32, f32) {
    (g.sensor_width as f32 / g.track_to_sensor, g.sensor_height as f32 / g.track_to_sensor)
}

/// The learned policy. Feed it every frame through [`LearnedPolicy::builder_mut`]
/// (detections' RoIAlign features, ROI crops' features); [`Policy::plan`] then builds the
/// tokens, runs the Set Transformer and follows the chosen object in each planned frame.
#[derive(Debug)]
pub struct LearnedPolicy {
    net: SetTransformerNet,
    inputs: PolicyInputs,
    batch: TokenBatch,
    decode: Decode,
    rng: u64,
    last_error: Option<LearnedError>,
    probabilities: Vec<f32>,
}

impl LearnedPolicy {
    /// A policy over `net` (its token shape sets the builder's).
    pub fn new(net: SetTransformerNet, decode: Decode) -> Self {
        let shape = net.shape();
        let rng = match decode {
            Decode::Sample { seed } => seed,
            Decode::Argmax => 0,
        };
        Self {
            net,
            inputs: PolicyInputs::new(shape),
            batch: TokenBatch::default(),
            decode,
            rng,
            last_error: None,
            probabilities: Vec::new(),
        }
    }

    /// With the ROI encoder (without one the policy reads no ROI crops).
    pub fn with_encoder(mut self, encoder: RoiEncoder) -> Self {
        self.inputs = self.inputs.with_encoder(encoder);
        self
    }

    /// Conditions the next stream on the object at `initial` (sensor pixels), or on nothing.
    pub fn set_condition_box(&mut self, initial: Option<BBox>) {
        self.inputs.set_condition_box(initial);
    }

    /// What the policy has read.
    pub fn inputs(&self) -> &PolicyInputs {
        &self.inputs
    }

    /// Forgets every track and restarts the sampler (a new scene or stream).
    pub fn reset(&mut self) {
        self.inputs.builder_mut().forget();
        self.rng = match self.decode {
            Decode::Sample { seed } => seed,
            Decode::Argmax => 0,
        };
        self.last_error = None;
        self.probabilities.clear();
    }

    /// The token builder, to feed per-frame features.
    pub fn builder_mut(&mut self) -> &mut TokenBuilder {
        self.inputs.builder_mut()
    }

    /// The token shape.
    pub fn shape(&self) -> TokenShape {
        self.net.shape()
    }

    /// The network's cost facts.
    pub fn facts(&self) -> NetFacts {
        self.net.facts()
    }

    /// The last planning error (the plan then held the centre), cleared by a good plan.
    pub fn last_error(&self) -> Option<&LearnedError> {
        self.last_error.as_ref()
    }

    /// The tokens of the last plan.
    pub fn last_tokens(&self) -> &TokenBatch {
        &self.batch
    }

    /// Softmax probabilities of the last plan, `T_p × N` (padding 0).
    pub fn last_probabilities(&self) -> &[f32] {
        &self.probabilities
    }

    fn choose(&mut self, row: &[f32]) -> usize {
        match self.decode {
            Decode::Argmax => row
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)))
                .map_or(0, |(i, _)| i),
            Decode::Sample { .. } => {
                let u = (splitmix(&mut self.rng) >> 11) as f32 / (1u64 << 53) as f32;
                let mut acc = 0.0;
                for (i, p) in row.iter().enumerate() {
                    acc += p;
                    if u < acc {
                        return i;
                    }
                }
                row.iter().rposition(|p| *p > 0.0).unwrap_or(0)
            }
        }
    }
}

impl Policy for LearnedPolicy {
    fn name(&self) -> &'static str {
        "learned"
    }
    fn code(&self) -> u32 {
        code::LEARNED
    }
    fn start(&mut self, condition: Option<&[f32]>, geometry: &PlanGeometry) {
        self.reset();
        self.inputs.start(condition, geometry);
    }
    fn condition_box(&self) -> Option<BBox> {
        self.inputs.condition_box()
    }
    fn wants_features(&self) -> bool {
        true
    }
    fn observe(&mut self, sequence: u64, tracks: &[Track], frame: &FrameInput<'_>) {
        self.inputs.observe(sequence, tracks, frame);
    }
    fn wants_roi(&self) -> bool {
        self.inputs.wants_roi()
    }
    fn observe_roi(
        &mut self,
        sequence: u64,
        id: u64,
        rect: &BBox,
        crop: &mut CropFn<'_>,
    ) -> Result<(), LearnedError> {
        self.inputs.observe_roi(sequence, id, rect, crop)
    }
    fn last_failure(&self) -> Option<String> {
        self.last_error.as_ref().map(ToString::to_string)
    }
    fn plan(&mut self, ctx: &PlanContext<'_>, out: &mut Vec<PlannedWindow>) {
        out.clear();
        let g = ctx.geometry;
        let image = image_of(&g);
        let mut batch = std::mem::take(&mut self.batch);
        let builder = self.inputs.builder_mut();
        builder.follow_condition(ctx.tracks, image);
        builder.build(ctx.source_sequence, ctx.tracks, image, &mut batch);
        let shape = self.net.shape();
        let used = batch.ids.len();
        let logits = if used == 0 { Ok(&[][..]) } else { self.net.run(&batch) };
        // The last plan's buffer, reused.
        let mut p = std::mem::take(&mut self.probabilities);
        p.clear();
        let probabilities = match logits {
            Ok(l) if used > 0 => {
                self.last_error = None;
                let n = shape.max_objects;
                p.resize(shape.horizon * n, 0.0);
                for k in 0..shape.horizon {
                    let row = &l[k * n..k * n + used];
                    let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    let sum: f32 = row.iter().map(|v| (v - m).exp()).sum();
                    for (i, v) in row.iter().enumerate() {
                        p[k * n + i] = (v - m).exp() / sum;
                    }
                }
                p
            }
            Ok(_) => p,
            Err(e) => {
                self.last_error = Some(e);
                p
            }
        };
        self.batch = batch;
        if probabilities.is_empty() {
            self.probabilities = probabilities;
            for k in 1..=u64::from(ctx.horizon) {
                out.push(PlannedWindow {
                    sequence: ctx.source_sequence + k,
                    window: g.centre(),
                    object_id: 0,
                    score: 0.0,
                });
            }
            return;
        }
        let n = shape.max_objects;
        for k in 1..=ctx.horizon as usize {
            // Beyond the model's horizon the last frame's choice is repeated.
            let row_k = (k - 1).min(shape.horizon - 1);
            let row = &probabilities[row_k * n..row_k * n + used];
            let slot = self.choose(row);
            let id = self.batch.ids[slot];
            let Some(t) = ctx.tracks.iter().find(|t| t.id == id) else { continue };
            let (cx, cy) = g.to_sensor(&t.predicted(k as u32)).centre();
            out.push(PlannedWindow {
                sequence: ctx.source_sequence + k as u64,
                window: g.window_at(cx, cy),
                object_id: id,
                score: row[slot],
            });
        }
        self.probabilities = probabilities;
    }
}
