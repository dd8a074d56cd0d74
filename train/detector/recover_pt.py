"""Rebuilds a trainable Ultralytics checkpoint (.pt) from one of fovea's detector ONNX exports.

The export folds every BatchNorm into its convolution, so the ONNX holds, per convolution, the
folded weight W and bias B. This script puts them back into an unfused YOLO-11n of the same
classes: each convolution gets W, and its BatchNorm is set so that it adds B in inference. So
that training mode (which normalises with the batch's statistics) starts from the same function
too, the BatchNorm statistics are re-estimated on real images first: with mean m and variance v
of W*x over those images, the BatchNorm gets running mean m, running variance v, scale
sqrt(v + eps) and shift B + m, which is W*x + B in inference again.

It checks that the rebuilt model's output equals the ONNX file's (onnxruntime, same input) and
fails otherwise. Used when a training run's `best.pt` is lost and only the committed ONNX is
left (train/README.md).

    train/.venv/bin/python train/detector/recover_pt.py \
        --onnx models/detector/fovea-yolo11n-det-480x288.onnx --card models/detector/fovea-yolo11n-det.json \
        --images train/data/detect2/images/train --out train/runs/fovea-yolo11n-det-stage2-best.pt
"""

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("YOLO_OFFLINE", "1")

import numpy as np  # noqa: E402
import onnx  # noqa: E402
import onnxruntime as ort  # noqa: E402
import torch  # noqa: E402
from onnx import numpy_helper  # noqa: E402
from PIL import Image  # noqa: E402
from ultralytics import YOLO  # noqa: E402
from ultralytics.nn.modules.conv import Conv  # noqa: E402
from ultralytics.nn.tasks import DetectionModel  # noqa: E402


def letterbox(path, h, w):
    """An image as the detector sees it: resized to fit h x w, padded with grey 114, RGB in [0, 1]."""
    im = Image.open(path).convert("RGB")
    s = min(w / im.width, h / im.height)
    nw, nh = round(im.width * s), round(im.height * s)
    canvas = Image.new("RGB", (w, h), (114, 114, 114))
    canvas.paste(im.resize((nw, nh), Image.BILINEAR), ((w - nw) // 2, (h - nh) // 2))
    return np.asarray(canvas, dtype=np.float32).transpose(2, 0, 1) / 255.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--onnx", required=True, help="a detector exported by train/detector/export.py")
    ap.add_argument("--card", required=True, help="its model card (classes, architecture)")
    ap.add_argument("--images", required=True, help="a folder of FFoV images for the BatchNorm statistics")
    ap.add_argument("--count", type=int, default=96, help="images used for the statistics")
    ap.add_argument("--out", required=True, help="the .pt to write")
    args = ap.parse_args()

    card = json.loads(Path(args.card).read_text())
    if card.get("task") != "detect":
        raise SystemExit(f"{args.card}: task {card.get('task')!r}; only detect models are supported")
    names = {int(k): v for k, v in card["classes"].items()}
    graph = onnx.load(args.onnx)
    weights = {i.name: torch.from_numpy(numpy_helper.to_array(i).copy()) for i in graph.graph.initializer}
    _, _, h, w = (d.dim_value for d in graph.graph.input[0].type.tensor_type.shape.dim)

    # A stock Ultralytics yaml by name, or one of train/ (a path relative to it, as train.py records it).
    local = Path(__file__).resolve().parent.parent / card["architecture"]
    arch = str(local) if local.exists() else card["architecture"]
    model = DetectionModel(arch, nc=len(names), verbose=False)
    model.names = names
    convs = {name: m for name, m in model.named_modules() if isinstance(m, Conv)}
    used = set()
    with torch.no_grad():
        for name, m in convs.items():
            wk, bk = f"{name}.conv.weight", f"{name}.conv.bias"
            if wk not in weights or weights[wk].shape != m.conv.weight.shape:
                raise SystemExit(f"{args.onnx}: no weight {wk} of shape {tuple(m.conv.weight.shape)}")
            m.conv.weight.copy_(weights[wk])
            m.bn.weight.fill_(1.0)
            m.bn.bias.copy_(weights[bk])
            m.bn.running_mean.zero_()
            m.bn.running_var.fill_(1.0 - m.bn.eps)
            used.update((wk, bk))
        # The rest (the head's last 1x1 convolutions, the DFL's fixed one) by name.
        for name, p in list(model.named_parameters()) + list(model.named_buffers()):
            if name in weights and name not in used:
                if weights[name].shape != p.shape:
                    raise SystemExit(f"{args.onnx}: {name} has shape {tuple(weights[name].shape)}, not {tuple(p.shape)}")
                p.copy_(weights[name])
                used.add(name)
    params = {k for k in weights if k.startswith("model.")}
    if params - used:
        raise SystemExit(f"{args.onnx}: weights with no place in {arch}: {sorted(params - used)[:8]}")

    files = sorted(p for p in Path(args.images).iterdir() if p.suffix.lower() in (".png", ".jpg"))[: args.count]
    if not files:
        raise SystemExit(f"{args.images}: no images")
    batch = torch.from_numpy(np.stack([letterbox(p, h, w) for p in files]))
    model.eval()
    check(model, args.onnx, batch[:2], "folded BatchNorm")

    # Statistics of every convolution's output (the BatchNorm's input), over the images.
    sums = {}

    def hook(name):
        def f(_, inputs, __):
            y = inputs[0].double()
            s = sums.setdefault(name, [0.0, 0.0, 0])
            s[0] = s[0] + y.sum(dim=(0, 2, 3))
            s[1] = s[1] + (y * y).sum(dim=(0, 2, 3))
            s[2] += y.shape[0] * y.shape[2] * y.shape[3]
        return f

    handles = [m.bn.register_forward_hook(hook(n)) for n, m in convs.items()]
    with torch.no_grad():
        for chunk in batch.split(16):
            model(chunk)
    for hd in handles:
        hd.remove()
    with torch.no_grad():
        for name, m in convs.items():
            s1, s2, n = sums[name]
            mean = s1 / n
            var = (s2 / n - mean * mean).clamp_min(1e-6)
            m.bn.running_mean.copy_(mean.float())
            m.bn.running_var.copy_(var.float())
            m.bn.weight.copy_(torch.sqrt(var + m.bn.eps).float())
            m.bn.bias.copy_((m.bn.bias.double() + mean).float())
    check(model, args.onnx, batch[:2], "re-estimated BatchNorm")

    yolo = YOLO(arch, task="detect")
    yolo.model = model
    model.args = {"task": "detect", "imgsz": card.get("imgsz_train", 480)}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    yolo.save(out)
    # Saved in half precision, as Ultralytics saves every checkpoint: check the file as loaded.
    check(YOLO(str(out), task="detect").model.float().eval(), args.onnx, batch[:2], f"{out} as loaded", tol=0.02)
    print(f"{out}: rebuilt from {args.onnx} ({len(used)} tensors; BatchNorm statistics from {len(files)} images)")
    return 0


def check(model, onnx_path, x, what, tol=2e-3):
    """Fails unless the model's class scores and boxes equal the ONNX file's on x."""
    sess = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    with torch.no_grad():
        ours = model(x)
    ours = (ours[0] if isinstance(ours, (tuple, list)) else ours).numpy()
    for i in range(x.shape[0]):
        ref = sess.run(["output0"], {"images": x[i : i + 1].numpy()})[0][0]
        boxes = np.abs(ours[i, :4] - ref[:4]).max() / max(1.0, np.abs(ref[:4]).max())
        scores = np.abs(ours[i, 4:] - ref[4:]).max()
        if boxes > tol or scores > tol:
            raise SystemExit(f"{what}: output differs from {onnx_path} (boxes {boxes:.2e} relative, scores {scores:.2e})")
    print(f"{what}: output equals {Path(onnx_path).name} (within {tol})", flush=True)


if __name__ == "__main__":
    sys.exit(main())
