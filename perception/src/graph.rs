//! The graph passes every network fovea runs through tract goes through, between typing and
//! code generation. They replace tract's stock `into_decluttered()` / `into_optimized()`.
//!
//! Three differences from the stock passes, the first two measured on the 480×288 YOLO-11n
//! detector (`docs/benchmarks.md`, the per-operator table under "Detector, ROI encoder and
//! control delay"), the third on the ROI encoder (`docs/benchmarks-history.md`):
//!
//! 1. **No concat-then-einsum split.** tract's declutter rewrites a convolution whose input
//!    is a channel concatenation into one matrix product per concatenated part, summed
//!    (`ConcatThenEinsum`). On YOLO's C3k2 blocks that turns one 1×1 convolution of 48 or 96
//!    input channels into three of 16 or 32, each reading and writing the whole output: the
//!    products become memory-bound. Keeping the concatenation and one product is faster.
//! 2. **A max over a small axis by halving.** tract's `Reduce<Max>` walks the output element
//!    by element through a generic path (its `Reduce<Sum>` is vectorised). The detector's DFL
//!    softmax (`train/detector/onnx_rewrite.py`) takes a max over 16 bins at every anchor, and
//!    that generic path cost 2 ms a frame. A max is exact whatever the order, so the same
//!    values come from comparing the two halves of the axis, then the halves of that, and so
//!    on: four element-wise `Max` over ever-smaller slices for 16 bins. Outputs are bit
//!    for bit those of the reduction.
//! 3. **Depthwise convolutions padded in front.** tract's depthwise kernel vectorises along
//!    an output row where every tap reads inside the input, and walks the points whose taps
//!    reach into the padding one by one. The ROI encoder's depthwise convolutions run on maps
//!    of 48×48 down to 3×3 with 3×3 and 5×5 kernels; on the small late maps most points are
//!    such border points. An explicit zero `Pad` before the convolution (a copy of a small
//!    plane) and no padding of its own puts every point in the vectorised zone: the encoder
//!    runs 1.14–1.15× faster. Each output is the same sum with the padded taps' zero products
//!    added.
//!
//! Nothing here changes what a network computes beyond floating-point summation order (1):
//! the tests compare the rewritten max with tract's own reduction and the padded
//! convolutions' outputs with the unpadded ones (the encoder's and a detector's, equal), and
//! `fovea-bench-runtime` prints the largest difference of the detector's outputs under
//! tract's stock passes and these.
//! [`runnable`] then makes the plan, on a [`Workers`] pool when more than one thread is asked
//! for; each run is handed to one of its workers whole ([`Workers::run`]).

use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::DimLike;
use tract_onnx::tract_core::ops::array::Slice;
use tract_onnx::tract_core::ops::nn::{Reduce, Reducer};
use tract_onnx::tract_core::optim::Optimizer;

/// The largest axis a max is rewritten over (the tree has `log2` levels; beyond this the
/// slices cost more than they save).
const MAX_HALVED_AXIS: usize = 64;

/// Types-only model in, decluttered model out: [`reduce_max_by_halving`], then tract's
/// declutter passes less `ConcatThenEinsum`.
///
/// # Errors
/// Whatever tract reports for the model.
pub fn declutter(model: TypedModel) -> TractResult<TypedModel> {
    declutter_with(model, true)
}

/// [`declutter`], with or without [`pad_depthwise`] (the tests compare both).
fn declutter_with(mut model: TypedModel, pad: bool) -> TractResult<TypedModel> {
    reduce_max_by_halving(&mut model)?;
    let mut passes = Optimizer::declutter();
    passes.passes.retain(|p| !format!("{p:?}").starts_with("ConcatThenEinsum"));
    passes.optimize(&mut model)?;
    if pad {
        pad_depthwise(&mut model)?;
    }
    Ok(model)
}

/// A model from [`declutter`] in, code-generated model out (tract's codegen, which does not
/// declutter again).
///
/// # Errors
/// Whatever tract reports for the model.
pub fn optimize(mut model: TypedModel) -> TractResult<TypedModel> {
    model.optimize()?;
    Ok(model)
}

/// The threads a network runs on: the calling thread alone, or a pool of workers that each
/// whole run is handed to ([`Workers::run`]).
///
/// tract splits a large matrix product over its executor's pool. Given only the pool
/// (`Executor::multithread`), every such product is handed from the calling thread to the
/// workers and the caller woken when they finish: two thread wake-ups per product, 92
/// products in the 480×288 detector, and a sleeping thread takes about 50 µs to wake on a
/// small VM. With the run itself on a worker, a product's parts start and end inside the pool
/// and the caller is woken once per run. Same outputs (tract splits the work the same way).
#[derive(Debug, Clone, Default)]
pub struct Workers {
    pool: Option<Arc<rayon::ThreadPool>>,
}

impl Workers {
    /// Workers for `threads` threads: none for one (the calling thread runs everything).
    ///
    /// # Errors
    /// When the pool's threads cannot be started.
    pub fn new(threads: usize) -> TractResult<Self> {
        if threads <= 1 {
            return Ok(Self::default());
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("tract-{i}"))
            .build()?;
        Ok(Self { pool: Some(Arc::new(pool)) })
    }

    /// Runs `f` (a plan's run) on one of the workers, the caller waiting; on the calling
    /// thread when there are none.
    pub fn run<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(pool) => pool.install(f),
            None => f(),
        }
    }
}

/// A code-generated model in, a runnable plan out: on `workers`' pool as tract's executor
/// when there is one, on the calling thread otherwise. Run it through [`Workers::run`].
///
/// # Errors
/// Whatever tract reports for the model.
pub fn runnable(model: TypedModel, workers: &Workers) -> TractResult<Arc<TypedSimplePlan>> {
    match &workers.pool {
        Some(pool) => {
            let options = RunOptions {
                executor: Some(tract_linalg::multithread::Executor::MultiThread(Arc::clone(pool))),
                ..RunOptions::default()
            };
            model.into_runnable_with_options(&options)
        }
        None => model.into_runnable(),
    }
}

/// A network ready to run: its run state and the [`Workers`] each run is handed to. What the
/// detector and the learned networks hold.
#[derive(Debug)]
pub struct RunState {
    state: TypedSimpleState,
    workers: Workers,
}

impl RunState {
    /// The plan of a code-generated `model` ([`runnable`]) on `threads` threads, spawned.
    ///
    /// # Errors
    /// Whatever tract reports for the model, or when the pool's threads cannot be started.
    pub fn new(model: TypedModel, threads: usize) -> TractResult<Self> {
        let workers = Workers::new(threads)?;
        let state = runnable(model, &workers)?.spawn()?;
        Ok(Self { state, workers })
    }

    /// One run of the network on `inputs`, through [`Workers::run`].
    ///
    /// # Errors
    /// Whatever tract reports for the run.
    pub fn run(&mut self, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let state = &mut self.state;
        self.workers.run(|| state.run(inputs))
    }
}

/// Gives every depthwise convolution (`f32`, one group per channel) with explicit padding a
/// zero `Pad` in front and no padding of its own (see the module documentation). Returns how
/// many it changed.
///
/// # Errors
/// Whatever tract reports while patching.
pub fn pad_depthwise(model: &mut TypedModel) -> TractResult<usize> {
    use tract_onnx::tract_core::ops::array::{Pad, PadMode};
    use tract_onnx::tract_core::ops::cnn::{Conv, PaddingSpec};
    let mut changed = 0;
    loop {
        let found = model.nodes().iter().find_map(|node| {
            let conv = node.op_as::<Conv>()?;
            let spec = &conv.pool_spec;
            if conv.q_params.is_some()
                || conv.group <= 1
                || conv.group != spec.input_channels
                || conv.group != spec.output_channels
            {
                return None;
            }
            let PaddingSpec::Explicit(before, after) = &spec.padding else { return None };
            if before.iter().chain(after.iter()).all(|&p| p == 0) {
                return None;
            }
            let fact = model.outlet_fact(*node.inputs.first()?).ok()?;
            (fact.datum_type == f32::datum_type()).then(|| {
                let pads: Vec<(usize, usize)> =
                    before.iter().copied().zip(after.iter().copied()).collect();
                (node.id, conv.clone(), pads, fact.rank())
            })
        });
        let Some((id, conv, spatial, rank)) = found else { return Ok(changed) };
        let node = model.node(id);
        let name = node.name.clone();
        let shape = conv.pool_spec.data_format.shape((0..rank).collect::<TVec<usize>>())?;
        let h = shape.h_axis();
        let mut pads = vec![(0usize, 0usize); rank];
        pads[h..h + spatial.len()].copy_from_slice(&spatial);
        let mut patch = TypedModelPatch::new(format!("{name}: pad before depthwise"));
        let taps: TVec<OutletId> =
            node.inputs.iter().map(|&i| patch.tap_model(model, i)).collect::<TractResult<_>>()?;
        let padded = patch.wire_node(
            format!("{name}.pad"),
            Pad { pads, mode: PadMode::Constant(Arc::new(Tensor::from(0.0f32))) },
            &[taps[0]],
        )?[0];
        let mut valid = conv.clone();
        valid.pool_spec.padding = PaddingSpec::Valid;
        let mut inputs = taps.clone();
        inputs[0] = padded;
        let out = patch.wire_node(format!("{name}.valid"), valid, &inputs)?[0];
        patch.shunt_outside(model, OutletId::new(id, 0), out)?;
        patch.apply(model)?;
        model.compact()?;
        changed += 1;
    }
}

/// Replaces every `Reduce<Max>` over one axis of at most [`MAX_HALVED_AXIS`] elements of
/// `f32` by a tree of slices and element-wise maxima (see the module documentation). Returns
/// how many it replaced.
///
/// # Errors
/// Whatever tract reports while patching.
pub fn reduce_max_by_halving(model: &mut TypedModel) -> TractResult<usize> {
    let mut replaced = 0;
    loop {
        let found = model.nodes().iter().find_map(|node| {
            let reduce = node.op_as::<Reduce>()?;
            if reduce.reducer != Reducer::Max || reduce.axes.len() != 1 {
                return None;
            }
            let axis = reduce.axes[0];
            let fact = model.outlet_fact(*node.inputs.first()?).ok()?;
            let len = fact.shape.get(axis)?.to_usize().ok()?;
            (fact.datum_type == f32::datum_type() && (2..=MAX_HALVED_AXIS).contains(&len))
                .then_some((node.id, axis, len))
        });
        let Some((id, axis, len)) = found else { return Ok(replaced) };
        let node = model.node(id);
        let name = node.name.clone();
        let mut patch = TypedModelPatch::new(format!("{name}: max by halving"));
        let mut x = patch.tap_model(model, node.inputs[0])?;
        let mut n = len;
        let mut level = 0;
        while n > 1 {
            // Both halves are `ceil(n / 2)` long; for an odd `n` they share the middle element,
            // which a max does not mind.
            let half = n.div_ceil(2);
            let lo = patch.wire_node(
                format!("{name}.halve{level}.lo"),
                Slice::new(axis, 0, half),
                &[x],
            )?[0];
            let hi = patch.wire_node(
                format!("{name}.halve{level}.hi"),
                Slice::new(axis, n - half, n),
                &[x],
            )?[0];
            x = patch.wire_node(
                format!("{name}.halve{level}.max"),
                tract_onnx::tract_core::ops::math::max(),
                &[lo, hi],
            )?[0];
            n = half;
            level += 1;
        }
        patch.shunt_outside(model, OutletId::new(id, 0), x)?;
        patch.apply(model)?;
        model.compact()?;
        replaced += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tract_onnx::tract_core::ops::nn::Reduce;

    /// A one-node model: `Reduce<Max>` over `axis` of an input of `shape`.
    fn max_model(shape: &[usize], axis: usize) -> TypedModel {
        let mut model = TypedModel::default();
        let x = model.add_source("x", f32::fact(shape)).unwrap();
        let y = model
            .wire_node("max", Reduce { axes: tvec![axis], reducer: Reducer::Max }, &[x])
            .unwrap();
        model.select_output_outlets(&y).unwrap();
        model
    }

    fn run(model: TypedModel, input: &Tensor) -> Tensor {
        let plan = model.into_runnable().unwrap();
        plan.run(tvec![input.clone().into_tvalue()]).unwrap().remove(0).into_tensor()
    }

    fn values(t: &Tensor) -> Vec<f32> {
        t.try_as_plain_ram().unwrap().as_slice::<f32>().unwrap().to_vec()
    }

    #[test]
    fn a_halved_max_gives_the_reductions_values_on_every_axis_and_odd_lengths() {
        for (shape, axis) in [
            (vec![2, 16, 35], 1),
            (vec![3, 5, 7], 0),
            (vec![3, 5, 7], 1),
            (vec![3, 5, 7], 2),
            (vec![1, 1, 4, 9], 3),
        ] {
            let count: usize = shape.iter().product();
            // Distinct values in a scrambled order, negatives included, so that every
            // position along the axis is the maximum somewhere.
            let data: Vec<f32> =
                (0..count).map(|i| ((i * 7919) % count) as f32 - count as f32 / 2.0).collect();
            let input = Tensor::from_shape(&shape, &data).unwrap();
            let reference = run(max_model(&shape, axis), &input);
            let mut rewritten = max_model(&shape, axis);
            assert_eq!(reduce_max_by_halving(&mut rewritten).unwrap(), 1, "{shape:?} axis {axis}");
            assert!(
                rewritten.nodes().iter().all(|n| n.op_as::<Reduce>().is_none()),
                "the reduction is still there"
            );
            let got = run(rewritten, &input);
            assert_eq!(got.shape(), reference.shape(), "{shape:?} axis {axis}");
            assert_eq!(values(&got), values(&reference), "{shape:?} axis {axis}");
        }
    }

    /// The committed ROI encoder (eleven depthwise convolutions, maps of 48×48 to 3×3) and the
    /// detector, through fovea's passes with and without [`pad_depthwise`].
    #[test]
    fn padded_depthwise_convolutions_give_the_same_outputs() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        for (file, changed) in [
            ("models/policy/fovea-mobilenetv3-small-roi96.onnx", 11),
            ("models/detector/fovea-yolo11n-det-ft256-256x160.onnx", 7),
        ] {
            let bytes = std::fs::read(root.join(file)).unwrap();
            let typed = || {
                tract_onnx::onnx().model_for_read(&mut &bytes[..]).unwrap().into_typed().unwrap()
            };
            let mut counted = declutter_with(typed(), false).unwrap();
            assert_eq!(pad_depthwise(&mut counted).unwrap(), changed, "{file}");
            assert_eq!(pad_depthwise(&mut counted).unwrap(), 0, "{file}: a second pass");
            let shape: Vec<usize> =
                counted.input_fact(0).unwrap().shape.as_concrete().unwrap().to_vec();
            let count: usize = shape.iter().product();
            // A crop-like input: a smooth gradient with a hashed texture, in the 0–255 range the
            // encoder takes (the detector's normalised input stays finite too).
            let data: Vec<f32> =
                (0..count).map(|i| ((i * 7919) % 251) as f32 * 0.5 + (i % 97) as f32).collect();
            let input = Tensor::from_shape(&shape, &data).unwrap();
            let outputs = |pad: bool| {
                let model = optimize(declutter_with(typed(), pad).unwrap()).unwrap();
                let plan = model.into_runnable().unwrap();
                plan.run(tvec![input.clone().into_tvalue()]).unwrap()
            };
            let (stock, padded) = (outputs(false), outputs(true));
            assert_eq!(stock.len(), padded.len());
            for (a, b) in stock.iter().zip(&padded) {
                let (a, b) = (values(&a.clone().into_tensor()), values(&b.clone().into_tensor()));
                assert_eq!(a.len(), b.len(), "{file}");
                // Equal as numbers (a sum that was -0.0 may come out +0.0 with a zero added).
                let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
                assert_eq!(differ, 0, "{file}: {differ} of {} outputs differ", a.len());
            }
        }
    }

    #[test]
    fn a_long_axis_and_other_reductions_are_left_to_tract() {
        let mut long = max_model(&[2, MAX_HALVED_AXIS + 1], 1);
        assert_eq!(reduce_max_by_halving(&mut long).unwrap(), 0);
        let mut model = TypedModel::default();
        let x = model.add_source("x", f32::fact([2, 16])).unwrap();
        let y =
            model.wire_node("sum", Reduce { axes: tvec![1], reducer: Reducer::Sum }, &[x]).unwrap();
        model.select_output_outlets(&y).unwrap();
        assert_eq!(reduce_max_by_halving(&mut model).unwrap(), 0);
    }
}
