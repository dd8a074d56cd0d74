"""Trains a YOLO-11n saliency detector from its yaml (random initialisation) on frames
rendered by fovea's own scene, validates it, exports ONNX for tract and writes the model card.

Run through ../train.sh detector (which makes the venv and the data set); see train/README.md.
"""

import argparse
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path

os.environ.setdefault("YOLO_OFFLINE", "1")

import numpy as np  # noqa: E402
import onnxruntime as ort  # noqa: E402
import torch  # noqa: E402
import ultralytics  # noqa: E402
from ultralytics import YOLO  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from onnx_rewrite import rewrite  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=["detect", "obb"], default="detect")
    ap.add_argument("--data", required=True, help="data.yaml written by `fovea dataset detector`")
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--imgsz", type=int, default=480, help="training size (square, letterboxed)")
    ap.add_argument("--export-hw", default="288,480", help="ONNX input height,width (multiples of 32)")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--name", required=True, help="model file stem, e.g. fovea-yolo11n-det")
    ap.add_argument("--out", required=True, help="folder for the ONNX file and the model card")
    ap.add_argument("--runs", default="runs")
    args = ap.parse_args()

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = Path(args.runs).resolve()
    device = "0" if torch.cuda.is_available() else "cpu"
    yaml = "yolo11n.yaml" if args.task == "detect" else "yolo11n-obb.yaml"
    t0 = time.time()
    model = YOLO(yaml, task=args.task)
    model.train(
        data=args.data,
        epochs=args.epochs,
        imgsz=args.imgsz,
        batch=args.batch,
        workers=args.workers,
        device=device,
        amp=device != "cpu",
        seed=0,
        deterministic=True,
        pretrained=False,
        plots=False,
        project=str(runs),
        name=args.name,
        exist_ok=True,
        verbose=True,
    )
    train_s = time.time() - t0
    best = Path(model.trainer.save_dir) / "weights" / "best.pt"
    model = YOLO(str(best), task=args.task)
    metrics = model.val(data=args.data, imgsz=args.imgsz, batch=args.batch, split="val", plots=False,
                        device=device, project=str(runs), name=f"{args.name}-val", exist_ok=True)
    box = metrics.box
    names = model.names
    per_class = {
        names[int(c)]: {"precision": float(box.p[i]), "recall": float(box.r[i]), "mAP50": float(box.ap50[i]),
                        "mAP50_95": float(box.ap[i])}
        for i, c in enumerate(box.ap_class_index)
    }
    summary = {"precision": float(box.mp), "recall": float(box.mr), "mAP50": float(box.map50),
               "mAP50_95": float(box.map)}

    h, w = (int(v) for v in args.export_hw.split(","))
    exported = Path(model.export(format="onnx", imgsz=(h, w), dynamic=False, simplify=True, device="cpu"))
    final = out / f"{args.name}-{w}x{h}.onnx"
    n_softmax, p3_from = rewrite(str(exported), str(final))

    # The rewrite must not change the outputs.
    x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
    a = ort.InferenceSession(str(exported), providers=["CPUExecutionProvider"]).run(None, {"images": x})[0]
    b_out = ort.InferenceSession(str(final), providers=["CPUExecutionProvider"]).run(None, {"images": x})
    diff = float(np.abs(a - b_out[0]).max())
    assert diff < 1e-3, f"rewrite changed outputs by {diff}"

    card = {
        "task": args.task,
        "architecture": yaml,
        "initialisation": "random (from yaml, no pretrained weights)",
        "classes": {int(k): v for k, v in names.items()},
        "data": str(Path(args.data).read_text().splitlines()[0].lstrip("# ")),
        "epochs": args.epochs,
        "imgsz_train": args.imgsz,
        "batch": args.batch,
        "device": device if device == "cpu" else torch.cuda.get_device_name(0),
        "training_seconds": round(train_s),
        "validation": summary,
        "validation_per_class": per_class,
        "onnx": final.name,
        "onnx_input": [1, 3, h, w],
        "onnx_outputs": {o.name: [d for d in o.shape] for o in ort.InferenceSession(str(final)).get_outputs()},
        "softmax_rewritten": n_softmax,
        "p3_from": p3_from,
        "rewrite_max_abs_diff": diff,
        "parameters": int(sum(p.numel() for p in model.model.parameters())),
        "versions": {"ultralytics": ultralytics.__version__, "torch": torch.__version__,
                     "onnxruntime": ort.__version__, "python": platform.python_version()},
    }
    (out / f"{args.name}.json").write_text(json.dumps(card, indent=2) + "\n")
    shutil.copy(best, runs / f"{args.name}-best.pt")
    print(json.dumps(card, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
