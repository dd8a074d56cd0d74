"""Train one learned scanpath policy (tracking or text) on `fovea dataset policy` output,
export it to ONNX and record the parity vectors the Rust test replays through tract.

The paper's settings (A.4): AdamW, learning rate 1e-4 with cosine decay after a 10 % linear
warm-up, batch 128; 3,000 iterations for tracking, 5,000 for text recognition. Those are the
most iterations run: the validation loss is measured every `--val-every` iterations, and the
run stops once it has not improved for `--patience` measurements; the weights of the lowest
validation loss are the ones exported (`EarlyStopping`).

    python -m policy.train_policy --task tracking --data DIR --iters 3000 --out models/policy
"""
import argparse
import copy
import json
import math
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from policy.model import SetTransformerPolicy

INPUTS = ["roi", "global", "det", "motion", "mask", "cond"]


def load(folder: Path):
    arrays = {k: np.load(folder / f"{k}.npy") for k in INPUTS + ["target", "target_mask", "scene"]}
    for k in ("roi", "global"):
        arrays[k] = arrays[k].astype(np.float32)
    return arrays, json.loads((folder / "meta.json").read_text())


def shift_and_flip(x, shift, flip, reach=0.3):
    """Training augmentation: every box of a sample (history, predictions, the condition box)
    mirrored left-right where `flip`, then moved by `shift * reach` (fractions of the image).
    The supervision does not change, so the policy has to choose by the boxes' relations
    (which track the condition box names, who is near whom), not by where they sit in the
    image, which it would otherwise memorise from a few dozen training scenes."""
    roi, glob, det, motion, mask, cond = x
    det, motion, cond = det.clone(), motion.clone(), cond.clone()
    b = det.shape[0]
    d = shift * reach
    f = flip.float()

    def move(xy, view):
        cx = xy[..., 0] * (1.0 - f.view(view)) + (1.0 - xy[..., 0]) * f.view(view)
        return torch.stack([cx + d[:, 0].view(view), xy[..., 1] + d[:, 1].view(view)], dim=-1)

    live = mask.view(b, -1, 1, 1)
    det[..., 0:2] = move(det[..., 0:2], (b, 1, 1)) * live
    motion[..., 0:2] = move(motion[..., 0:2], (b, 1, 1)) * live
    g = cond.shape[1] - 5
    cond[:, g:g + 2] = move(cond[:, g:g + 2], (b,)) * cond[:, g + 4:g + 5]
    return [roi, glob, det, motion, mask, cond]


def loss_and_hits(logits, target, tmask):
    logp = torch.log_softmax(logits, dim=-1)
    ce = -(target * logp).sum(-1)
    frames = tmask.sum().clamp(min=1.0)
    hit = (target.gather(-1, logits.argmax(-1, keepdim=True)).squeeze(-1) > 0).float()
    return (ce * tmask).sum() / frames, (hit * tmask).sum() / frames


class EarlyStopping:
    """Keeps the best validation loss seen and says when to stop: after `patience`
    measurements in a row without a lower one (`patience` 0: never)."""

    def __init__(self, patience: int):
        self.patience = patience
        self.best = math.inf
        self.best_iter = None
        self.since = 0

    def update(self, it: int, val_loss: float) -> bool:
        """Records the loss of iteration `it`; True when it is the best so far."""
        if val_loss < self.best:
            self.best, self.best_iter, self.since = val_loss, it, 0
            return True
        self.since += 1
        return False

    def should_stop(self) -> bool:
        return self.patience > 0 and self.since >= self.patience


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", required=True)
    ap.add_argument("--task", required=True, choices=["tracking", "text"])
    ap.add_argument("--iters", type=int, required=True)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--parity", type=int, default=4, help="test vectors to record")
    ap.add_argument("--no-augment", action="store_true", help="train without the box shift/flip augmentation")
    ap.add_argument("--val-every", type=int, default=100, help="iterations between validation losses")
    ap.add_argument("--patience", type=int, default=6,
                    help="stop after this many validations without a lower loss (0: run every iteration)")
    args = ap.parse_args(argv)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    data, meta = load(Path(args.data))
    m = len(data["mask"])
    scenes = np.unique(data["scene"])
    val_scenes = set(scenes[-max(1, len(scenes) // 10):].tolist())
    is_val = np.array([s in val_scenes for s in data["scene"]])
    train_idx, val_idx = np.nonzero(~is_val)[0], np.nonzero(is_val)[0]
    print(f"policy {args.task}: {len(train_idx)} train / {len(val_idx)} val samples "
          f"({len(scenes) - len(val_scenes)} / {len(val_scenes)} scenes)", flush=True)
    t = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in data.items()}
    model = SetTransformerPolicy(meta["roi_dim"], meta["global_dim"], meta["history"], meta["horizon"])
    params = sum(p.numel() for p in model.parameters())
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=0.01)
    warm = max(1, args.iters // 10)

    def lr_at(i):
        if i < warm:
            return (i + 1) / warm
        return 0.5 * (1.0 + math.cos(math.pi * (i - warm) / max(1, args.iters - warm)))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_at)

    def batch(idx, augment=False):
        j = torch.from_numpy(idx)
        x = [t[k][j] for k in INPUTS]
        if augment:
            x = shift_and_flip(x, torch.rand(len(idx), 2) * 2.0 - 1.0, torch.rand(len(idx)) < 0.5)
        return x, t["target"][j], t["target_mask"][j]

    def validate(subset=True):
        # During training a fixed subset of at most 1,024 validation samples; all at the end.
        idx = val_idx[:1024] if subset else val_idx
        model.eval()
        with torch.no_grad():
            tot_l, tot_h, tot_f = 0.0, 0.0, 0.0
            for i in range(0, len(idx), 256):
                x, y, tm = batch(idx[i:i + 256])
                l, h = loss_and_hits(model(*x), y, tm)
                f = float(tm.sum())
                tot_l += float(l) * f
                tot_h += float(h) * f
                tot_f += f
        model.train()
        return tot_l / max(tot_f, 1.0), tot_h / max(tot_f, 1.0)

    curve = []
    stopping = EarlyStopping(args.patience)
    best_state = copy.deepcopy(model.state_dict())
    stopped_at = args.iters - 1
    started = time.time()
    model.train()
    for it in range(args.iters):
        x, y, tm = batch(rng.choice(train_idx, size=args.batch, replace=len(train_idx) < args.batch),
                         augment=not args.no_augment)
        loss, hits = loss_and_hits(model(*x), y, tm)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        if it % args.val_every == 0 or it == args.iters - 1:
            vl, vh = validate()
            curve.append({"iter": it, "train_loss": loss.item(), "train_hit": hits.item(),
                          "val_loss": vl, "val_hit": vh, "lr": sched.get_last_lr()[0]})
            if stopping.update(it, vl):
                best_state = copy.deepcopy(model.state_dict())
            print(f"policy {args.task} iter {it + 1}/{args.iters}: loss {loss.item():.3f} "
                  f"val loss {vl:.3f} (best {stopping.best:.3f} at {stopping.best_iter + 1}) "
                  f"val top-1 in target {vh:.3f} ({time.time() - started:.0f} s)", flush=True)
            if stopping.should_stop():
                stopped_at = it
                print(f"policy {args.task}: no lower validation loss in {args.patience} validations; "
                      f"stopped at iteration {it + 1}, keeping iteration {stopping.best_iter + 1}", flush=True)
                break
    seconds = time.time() - started
    model.load_state_dict(best_state)
    vl, vh = validate(subset=False)

    # The uniform baseline: what choosing any slot at random would score on the validation set.
    with torch.no_grad():
        x, y, tm = batch(val_idx)
        mask = x[4]
        uniform = (y > 0).float().sum(-1) / mask.sum(-1, keepdim=True).clamp(min=1.0)
        chance = float((uniform * tm).sum() / tm.sum().clamp(min=1.0))

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = f"fovea-policy-{args.task}"
    model.eval()
    sample = [v[:1] for v in batch(val_idx[:1])[0]]
    onnx_path = out / f"{name}.onnx"
    torch.onnx.export(model, tuple(sample), str(onnx_path), input_names=INPUTS, output_names=["logits"],
                      opset_version=17, dynamo=False)

    # Parity vectors: validation samples, PyTorch logits recorded now.
    pdir = out / "parity" / args.task
    pdir.mkdir(parents=True, exist_ok=True)
    pick = val_idx[np.linspace(0, len(val_idx) - 1, args.parity).astype(int)]
    x, _, _ = batch(pick)
    with torch.no_grad():
        ref = model(*x).numpy()
    for k, v in zip(INPUTS, x):
        np.save(pdir / f"{k}.npy", v.numpy().astype(np.float32))
    np.save(pdir / "logits.npy", ref.astype(np.float32))
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    ort_diff = 0.0
    for i in range(len(pick)):
        got = sess.run(None, {k: v[i:i + 1].numpy() for k, v in zip(INPUTS, x)})[0]
        ort_diff = max(ort_diff, float(np.abs(got - ref[i:i + 1]).max()))

    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
        its = [c["iter"] for c in curve]
        ax[0].plot(its, [c["train_loss"] for c in curve], label="train (batch)")
        ax[0].plot(its, [c["val_loss"] for c in curve], label="validation")
        ax[0].set_xlabel("iteration")
        ax[0].set_ylabel("soft cross-entropy")
        ax[0].legend()
        ax[1].plot(its, [c["val_hit"] for c in curve], label="validation")
        ax[1].axhline(chance, color="grey", linestyle="--", label="uniform choice")
        ax[1].set_xlabel("iteration")
        ax[1].set_ylabel("top-1 in the target set")
        ax[1].legend()
        for a in ax:
            a.axvline(stopping.best_iter, color="black", linewidth=0.8, linestyle=":",
                      label="kept (lowest validation loss)")
        ax[0].legend()
        fig.suptitle(f"fovea learned policy ({args.task}), {stopped_at + 1} of at most {args.iters} iterations")
        fig.tight_layout()
        fig.savefig(out / f"{name}-loss.png", dpi=90)
    except ImportError:
        print("matplotlib missing: no loss plot", flush=True)

    card = {
        "model": "Set Transformer scanpath policy (paper A.4): tokens of up to 25 objects (+ conditioning token), "
                 "2-layer Transformer encoder, 4 heads, 256-d feed-forward, d_model 128",
        "task": args.task,
        "parameters": int(params),
        "inputs": {k: list(v.shape[1:]) for k, v in zip(INPUTS, sample)},
        "output": "logits [1, T_p, N]; padded slots -1e4",
        "data": meta,
        "training": {"iterations": stopped_at + 1, "max_iterations": args.iters,
                     "kept_iteration": stopping.best_iter + 1, "early_stopping":
                     f"validation loss every {args.val_every} iterations, patience {args.patience}",
                     "batch": args.batch, "optimiser": "AdamW (weight decay 0.01)",
                     "augmentation": "none" if args.no_augment else
                     "boxes mirrored left-right (p 0.5) and shifted by up to 0.3 of the image per sample",
                     "lr": args.lr, "schedule": "10% linear warm-up, cosine decay", "grad_clip": 1.0,
                     "seconds": round(seconds, 1), "seed": args.seed, "device": "cpu"},
        "validation": {"loss": vl, "top1_in_target": vh, "uniform_choice_top1_in_target": chance,
                       "samples": int(len(val_idx)), "scenes": len(val_scenes)},
        "parity": {"vectors": int(len(pick)), "onnxruntime_max_abs_diff": ort_diff},
        "curve": curve,
    }
    (out / f"{name}.json").write_text(json.dumps(card, indent=2) + "\n")
    return card
    print(f"policy {args.task}: val loss {vl:.3f}, top-1 in target {vh:.3f} (uniform {chance:.3f}), "
          f"{seconds:.0f} s; wrote {onnx_path} (onnxruntime vs PyTorch {ort_diff:.1e})", flush=True)


if __name__ == "__main__":
    main()
