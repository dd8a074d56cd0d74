"""The policy pipeline end to end on a tiny synthetic data set in `fovea dataset policy`'s
layout: a few iterations of training with early stopping, the ONNX export, and the exported
model against PyTorch's logits (recorded by the run as parity vectors) through onnxruntime."""
import json
import math

import numpy as np
import onnxruntime as ort
import pytest
import torch

from policy.model import DET_DIM, SetTransformerPolicy
from policy.train_policy import INPUTS, EarlyStopping, main

N, T_O, T_P, ROI, GLOBAL = 25, 4, 16, 16, 12


def write_data(folder, samples=60, scenes=6, seed=0):
    """Samples whose target is the slot with the rightmost box, in the shapes and dtypes the
    Rust generator writes (`docs/policy.md`)."""
    rng = np.random.default_rng(seed)
    mask = np.zeros((samples, N), np.float32)
    used = rng.integers(2, 9, size=samples)
    for i, u in enumerate(used):
        mask[i, :u] = 1.0
    live = mask[:, :, None, None]
    roi = (rng.normal(size=(samples, N, T_O, ROI + 1)) * live).astype(np.float16)
    glob = (rng.normal(size=(samples, N, T_O, GLOBAL + 1)) * live).astype(np.float16)
    det = (rng.uniform(size=(samples, N, T_O, DET_DIM)) * live).astype(np.float32)
    motion = (rng.uniform(size=(samples, N, T_P, 4)) * live).astype(np.float32)
    cond = np.zeros((samples, GLOBAL + 5), np.float32)
    target = np.zeros((samples, T_P, N), np.float32)
    for i, u in enumerate(used):
        target[i, :, int(np.argmax(det[i, :u, -1, 0]))] = 1.0
    arrays = {
        "roi": roi, "global": glob, "det": det, "motion": motion, "mask": mask, "cond": cond,
        "target": target, "target_mask": np.ones((samples, T_P), np.float32),
        "scene": np.repeat(np.arange(scenes), samples // scenes).astype(np.int64),
    }
    folder.mkdir(parents=True, exist_ok=True)
    for k, v in arrays.items():
        np.save(folder / f"{k}.npy", v)
    meta = {"roi_dim": ROI, "global_dim": GLOBAL, "history": T_O, "horizon": T_P, "max_objects": N}
    (folder / "meta.json").write_text(json.dumps(meta))
    return folder


def test_early_stopping_keeps_the_lowest_loss_and_waits_for_patience():
    s = EarlyStopping(patience=3)
    seen = [(it, s.update(it, loss), s.should_stop())
            for it, loss in enumerate([3.0, 2.0, 2.5, 2.0, 2.4])]
    assert [b for _, b, _ in seen] == [True, True, False, False, False]
    assert [stop for _, _, stop in seen] == [False, False, False, False, True]
    assert (s.best, s.best_iter) == (2.0, 1)
    never = EarlyStopping(patience=0)
    for it in range(10):
        never.update(it, float(it))
    assert not never.should_stop()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("policy")
    data = write_data(root / "data")
    out = root / "out"
    card = main(["--data", str(data), "--task", "tracking", "--iters", "30", "--batch", "16",
                 "--val-every", "5", "--patience", "2", "--parity", "3", "--out", str(out)])
    return card, out


def test_a_tiny_run_trains_exports_and_writes_its_card(trained):
    card, out = trained
    t = card["training"]
    assert 1 <= t["kept_iteration"] <= t["iterations"] <= t["max_iterations"] == 30
    assert card["validation"]["samples"] > 0 and math.isfinite(card["validation"]["loss"])
    # The curve has a point per validation, and the kept one is the lowest.
    losses = {c["iter"] + 1: c["val_loss"] for c in card["curve"]}
    assert t["kept_iteration"] == min(losses, key=losses.get)
    assert (out / "fovea-policy-tracking.onnx").stat().st_size > 100_000
    assert json.loads((out / "fovea-policy-tracking.json").read_text())["task"] == "tracking"


def test_the_onnx_export_gives_pytorchs_logits(trained):
    card, out = trained
    assert card["parity"]["onnxruntime_max_abs_diff"] < 1e-4
    pdir = out / "parity" / "tracking"
    x = [np.load(pdir / f"{k}.npy") for k in INPUTS]
    want = np.load(pdir / "logits.npy")
    assert want.shape == (3, T_P, N)
    sess = ort.InferenceSession(str(out / "fovea-policy-tracking.onnx"), providers=["CPUExecutionProvider"])
    for i in range(len(want)):
        got = sess.run(None, {k: v[i:i + 1] for k, v in zip(INPUTS, x)})[0]
        assert np.abs(got - want[i:i + 1]).max() < 1e-4
        # Padded slots are masked out.
        assert (got[0][:, x[4][i] == 0] <= -1e3).all()


def test_the_model_masks_padding_in_pytorch_too():
    torch.manual_seed(0)
    model = SetTransformerPolicy(ROI, GLOBAL, T_O, T_P).eval()
    mask = torch.zeros(1, N)
    mask[0, :3] = 1.0
    x = [torch.randn(1, N, T_O, ROI + 1), torch.randn(1, N, T_O, GLOBAL + 1),
         torch.rand(1, N, T_O, DET_DIM), torch.rand(1, N, T_P, 4), mask, torch.zeros(1, GLOBAL + 5)]
    with torch.no_grad():
        logits = model(*x)
    assert logits.shape == (1, T_P, N)
    assert (logits[0, :, 3:] <= -1e3).all()
