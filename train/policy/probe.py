"""What a trained policy uses: its held-out top-1-in-target with parts of its input blanked.

    train/.venv/bin/python train/policy/probe.py --data train/data/policy-tracking \
        --model models/policy/fovea-policy-tracking.onnx

Runs the ONNX model (onnxruntime) on the validation split that `train_policy.py` holds out
(the last 10 % of the scenes) and prints, over the supervised frames:
- top-1-in-target as trained, with the ROI features zeroed, with the condition box zeroed and
  with the named flag zeroed;
  a part the policy ignores changes nothing when blanked;
- for a conditioned model, how often the named slot (the track the tracker follows as the
  target) is in the target set, and how often the policy picks it.
"""
import argparse

import numpy as np
import onnxruntime as ort

INPUTS = ["roi", "global", "det", "motion", "mask", "cond"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--model", required=True)
    args = ap.parse_args()
    a = {k: np.load(f"{args.data}/{k}.npy") for k in INPUTS + ["target", "target_mask", "scene"]}
    scenes = np.unique(a["scene"])
    val = set(scenes[-max(1, len(scenes) // 10):].tolist())
    idx = np.nonzero([s in val for s in a["scene"]])[0]
    sess = ort.InferenceSession(args.model, providers=["CPUExecutionProvider"])
    target, tmask, mask, cond = a["target"][idx], a["target_mask"][idx], a["mask"][idx], a["cond"][idx]
    g = cond.shape[1] - 5

    def run(blank=None):
        out = []
        for i in idx:
            x = {k: a[k][i:i + 1].astype(np.float32) for k in INPUTS}
            if blank:
                blank(x)
            out.append(sess.run(None, x)[0][0])
        return np.stack(out).argmax(-1)  # [S, T_p]

    def in_target(choice):
        hit = np.take_along_axis(target, choice[..., None], -1)[..., 0] > 0
        return float((hit * tmask).sum() / max(tmask.sum(), 1.0))

    def no_roi(x):
        x["roi"][:] = 0.0

    def no_cond_box(x):
        x["cond"][0, g:g + 4] = 0.0

    def no_named(x):
        x["det"][..., 5] = 0.0

    chosen = run()
    print(f"{len(idx)} held-out samples, {int(tmask.sum())} supervised frames")
    print(f"top-1 in target: {in_target(chosen):.3f}")
    print(f"  ROI features zeroed: {in_target(run(no_roi)):.3f}")
    if cond[:, -1].any():
        print(f"  condition box zeroed: {in_target(run(no_cond_box)):.3f}")
        print(f"  named flag zeroed: {in_target(run(no_named)):.3f}")
        named = a["det"][idx][:, :, -1, 5].argmax(-1)
        frames = np.repeat(named[:, None], target.shape[1], 1)
        print(f"the named track is in the target set: {in_target(frames):.3f}; "
              f"the policy picks it: {float(((chosen == frames) * tmask).sum() / tmask.sum()):.3f}")


if __name__ == "__main__":
    main()
