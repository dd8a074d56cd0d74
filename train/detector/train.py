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

import onnxruntime as ort  # noqa: E402
import torch  # noqa: E402
import ultralytics  # noqa: E402
from ultralytics import YOLO  # noqa: E402
from ultralytics.nn.tasks import load_checkpoint  # noqa: E402

from detector.export import export  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=["detect", "obb"], default="detect")
    ap.add_argument("--data", required=True, help="data.yaml written by `fovea dataset detector`")
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--imgsz", type=int, default=480, help="training size (square, letterboxed)")
    ap.add_argument("--export-hw", default="288,480;160,256",
                    help="ONNX input height,width (multiples of 32); several separated by ';', the first is the saliency model")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--nbs", type=int, default=64,
                    help="nominal batch: gradients are accumulated to it (Ultralytics' default 64); "
                         "equal to --batch steps the optimiser every batch, for small data sets")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cls-pw", type=float, default=0.0,
                    help="Ultralytics' class-weight power: each class's classification loss weighted by its inverse "
                         "training frequency to this power (0 = off; 0.5 for the ball, one per image against 10-20 players)")
    ap.add_argument("--scale-aug", type=float, default=0.25,
                    help="Ultralytics' random rescale gain (its default 0.5 halves an 8-px ball box "
                         "to 4 px, below the smallest learnable size at stride 8)")
    ap.add_argument("--name", required=True, help="run name, and model file stem unless --stem, e.g. fovea-yolo11n-det")
    ap.add_argument("--stem", help="model file stem when it differs from the run name (a second training stage "
                    "that replaces the first stage's model)")
    ap.add_argument("--out", required=True, help="folder for the ONNX file and the model card")
    ap.add_argument("--runs", default="runs")
    ap.add_argument("--init", help="a .pt whose matching layers initialise the model (e.g. the trained detect model for the OBB variant)")
    ap.add_argument("--finetune", help="a trained .pt of the same task and classes to continue from, whole (head included), "
                                       "e.g. at another --imgsz")
    ap.add_argument("--freeze", type=int, default=0,
                    help="freeze the first N layers (23 = every layer of the stock yolo11n.yaml, so that only "
                         "the P2 arch's new level and the head train)")
    ap.add_argument("--lr0", type=float, help="AdamW learning rate instead of Ultralytics' automatic choice")
    ap.add_argument("--arch", help="model yaml instead of Ultralytics' yolo11n.yaml / yolo11n-obb.yaml, e.g. "
                                   "detector/yolo11n-p2.yaml (a stride-4 level for the ball)")
    ap.add_argument("--no-warmup", action="store_true",
                    help="no warm-up epochs (as --finetune): for --init from a trained model of the same classes, "
                         "whose class head the warm-up's bias lr 0.1 would wipe")
    ap.add_argument("--resume", action="store_true",
                    help="continue an interrupted run from RUNS/NAME/weights/last.pt; --epochs becomes its new length")
    args = ap.parse_args()

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = Path(args.runs).resolve()
    device = "0" if torch.cuda.is_available() else "cpu"
    yaml = args.arch or ("yolo11n.yaml" if args.task == "detect" else "yolo11n-obb.yaml")
    t0 = time.time()
    if args.resume:
        return_code = resume(runs / args.name / "weights" / "last.pt", args)
        if return_code:
            return return_code
    elif args.finetune:
        model = YOLO(args.finetune, task=args.task)
        train(model, args, runs, device)
    else:
        model = YOLO(yaml, task=args.task)
        if args.init:
            init_from(model, args.init)
        train(model, args, runs, device)
    train_s = time.time() - t0
    finish(args, runs, device, yaml, train_s, out)
    return 0


def init_from(model, path):
    """Copies the tensors of a trained .pt into `model` where name and shape match. The Detect head
    is matched by its place (the last layer) rather than its index, so a stock yolo11n.yaml
    checkpoint (head = layer 23) also initialises the P2 arch (head = layer 26)."""
    src, _ = load_checkpoint(path)
    s_head, d_head = f"model.{len(src.model) - 1}.", f"model.{len(model.model.model) - 1}."
    renamed = {(d_head + k[len(s_head):] if k.startswith(s_head) else k): v for k, v in src.float().state_dict().items()}
    dst = model.model.state_dict()
    match = {k: v for k, v in renamed.items() if k in dst and dst[k].shape == v.shape}
    model.model.load_state_dict(match, strict=False)
    print(f"--init {path}: {len(match)}/{len(dst)} tensors transferred", flush=True)
    model.load(model.model)  # marks the model as initialised, so that train() keeps these weights


def resume(last, args):
    """Continues an interrupted run. Ultralytics keeps the schedule length in the checkpoint and
    refuses to change it on resume, so the new length is written into the checkpoint first."""
    if not last.exists():
        print(f"--resume: {last} does not exist (nothing to resume)", file=sys.stderr)
        return 2
    ckpt = torch.load(last, map_location="cpu", weights_only=False)
    done = int(ckpt.get("epoch", -1)) + 1
    if done == 0:  # Ultralytics marks a finished run with epoch -1
        print(f"--resume: {last} is a finished run; validating and exporting it", flush=True)
        return 0
    if args.epochs <= done:
        print(f"--resume: {last} has finished {done} epochs already; pass --epochs > {done}", file=sys.stderr)
        return 2
    was = ckpt["train_args"]["epochs"]
    ckpt["train_args"]["epochs"] = args.epochs
    if isinstance(getattr(ckpt.get("model"), "args", None), dict):
        ckpt["model"].args["epochs"] = args.epochs
    torch.save(ckpt, last)
    print(f"resuming {last} after epoch {done}: schedule {was} -> {args.epochs} epochs", flush=True)
    YOLO(str(last)).train(resume=True, data=args.data)
    return 0


def train(model, args, runs, device):
    model.train(
        data=args.data,
        epochs=args.epochs,
        imgsz=args.imgsz,
        batch=args.batch,
        nbs=args.nbs,
        workers=args.workers,
        device=device,
        amp=device != "cpu",
        seed=0,
        deterministic=True,
        # False makes Ultralytics rebuild the model from its yaml with random weights, which
        # would discard --init and --finetune.
        pretrained=bool(args.init or args.finetune),
        scale=args.scale_aug,
        cls_pw=args.cls_pw,
        **({"freeze": args.freeze} if args.freeze else {}),
        **({"optimizer": "AdamW", "lr0": args.lr0} if args.lr0 else {}),
        plots=False,
        project=str(runs),
        name=args.name,
        exist_ok=True,
        verbose=True,
        # Ultralytics' warm-up starts the biases at lr 0.1: from scratch that is harmless, on a
        # trained model (fine-tuning) it wipes the class head in the first iterations.
        **({"warmup_epochs": 0.0} if args.finetune or args.no_warmup else {}),
    )


def finish(args, runs, device, yaml, train_s, out):
    """Validates best.pt, exports the ONNX files and writes the model card."""
    results = runs / args.name / "results.csv"
    if results.exists():  # its time column restarts at 0 in a resumed run: add the segments
        times = [float(r.split(",")[1]) for r in results.read_text().split("\n")[1:] if r.strip()]
        train_s = sum(t for t, nxt in zip(times, times[1:] + [0.0]) if nxt < t)
    best = runs / args.name / "weights" / "best.pt"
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

    exports = []
    for hw in args.export_hw.split(";"):
        h, w = (int(v) for v in hw.split(","))
        final = out / f"{args.stem or args.name}-{w}x{h}.onnx"
        exports.append((final, export(model, h, w, final)))
    (final, facts), downstream = exports[0], exports[1:]

    card = {
        "task": args.task,
        "architecture": yaml,
        "initialisation": f"fine-tuned from {Path(args.finetune).name} (all layers)" if args.finetune
        else f"from {Path(args.init).name} where layers match, else random" if args.init
        else "random (from yaml, no pretrained weights)",
        "classes": {int(k): v for k, v in names.items()},
        "data": str(Path(args.data).read_text().splitlines()[0].lstrip("# ")),
        "run": args.name,
        "epochs": args.epochs,
        "imgsz_train": args.imgsz,
        "batch": args.batch,
        "nominal_batch": args.nbs,
        "class_weight_power": args.cls_pw,
        "frozen_layers": args.freeze,
        "lr0": args.lr0 or "automatic",
        "device": device if device == "cpu" else torch.cuda.get_device_name(0),
        "training_seconds": round(train_s),
        "validation": summary,
        "validation_per_class": per_class,
        "onnx": final.name,
        **facts,
        "downstream": [{"onnx": f.name, **x} for f, x in downstream],
        "parameters": int(sum(p.numel() for p in model.model.parameters())),
        "versions": {"ultralytics": ultralytics.__version__, "torch": torch.__version__,
                     "onnxruntime": ort.__version__, "python": platform.python_version()},
    }
    (out / f"{args.stem or args.name}.json").write_text(json.dumps(card, indent=2) + "\n")
    shutil.copy(best, runs / f"{args.name}-best.pt")
    print(json.dumps(card, indent=2))


if __name__ == "__main__":
    sys.exit(main())
