"""Exports trained YOLO weights to the ONNX that fovea runs through tract: Ultralytics' export
at a fixed input size, then onnx_rewrite (DFL softmax on the last axis, the stride-8 feature
map as a second output `p3`, metadata stripped), checked against the plain export with
onnxruntime.

    train/.venv/bin/python train/detector/export.py --weights best.pt --hw 160,256 \
        --out models/detector/fovea-yolo11n-det-256x160.onnx
"""

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("YOLO_OFFLINE", "1")

import numpy as np  # noqa: E402
import onnxruntime as ort  # noqa: E402
from ultralytics import YOLO  # noqa: E402

from detector.onnx_rewrite import rewrite  # noqa: E402


def export(model, h, w, final):
    """Exports `model` (an ultralytics YOLO) at h x w into `final`; returns the rewrite facts."""
    exported = Path(model.export(format="onnx", imgsz=(h, w), dynamic=False, simplify=True, device="cpu"))
    n_softmax, p3_from = rewrite(str(exported), str(final))
    # The rewrite must not change the outputs.
    x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
    a = ort.InferenceSession(str(exported), providers=["CPUExecutionProvider"]).run(None, {"images": x})[0]
    b = ort.InferenceSession(str(final), providers=["CPUExecutionProvider"]).run(None, {"images": x})
    diff = float(np.abs(a - b[0]).max())
    if diff >= 1e-3:
        raise SystemExit(f"the rewrite changed the outputs by {diff}")
    outputs = {o.name: list(o.shape) for o in ort.InferenceSession(str(final)).get_outputs()}
    return {"softmax_rewritten": n_softmax, "p3_from": p3_from, "rewrite_max_abs_diff": diff,
            "onnx_input": [1, 3, h, w], "onnx_outputs": outputs}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", required=True, help="a .pt written by train.py")
    ap.add_argument("--hw", required=True, help="input height,width (multiples of 32)")
    ap.add_argument("--out", required=True, help="the .onnx file to write")
    ap.add_argument("--card", help="a model card (JSON) written by train.py: add this export to its downstream list")
    args = ap.parse_args()
    h, w = (int(v) for v in args.hw.split(","))
    if h % 32 or w % 32:
        raise SystemExit(f"--hw {h},{w}: both must be multiples of 32")
    facts = export(YOLO(args.weights), h, w, Path(args.out))
    print(f"{args.out}: {facts}")
    if args.card:
        card = json.loads(Path(args.card).read_text())
        name = Path(args.out).name
        card["downstream"] = [d for d in card.get("downstream", []) if d["onnx"] != name]
        card["downstream"].append({"onnx": name, **facts})
        Path(args.card).write_text(json.dumps(card, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
