"""Train the learned policy's ROI encoder: MobileNetV3-Small (torchvision, random init) as a
4-class classifier (ball, player, referee, text) on object crops cut out of full-resolution
ROI windows (`fovea dataset crops`), then export its pooled 576-d features to ONNX.

The exported graph takes a 1x3xSxS crop with values 0-255 (planar RGB, as
`fovea_perception::learned::crop_resized` writes it) and returns 1x576 features; the
normalisation is inside the graph.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
import torch.nn as nn
import torchvision

CLASSES = ["ball", "player", "referee", "text"]


class Features(nn.Module):
    """Normalise, MobileNetV3-Small features, global average pool."""

    def __init__(self, net: nn.Module):
        super().__init__()
        self.features = net.features
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1) * 255.0)
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1) * 255.0)

    def forward(self, x):
        x = (x - self.mean) / self.std
        return self.features(x).mean(dim=(2, 3))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", required=True, help="folder with crops.npy and labels.npy")
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--out", required=True, help="models/policy")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    torch.set_num_threads(max(1, torch.get_num_threads()))

    x = np.load(Path(args.data) / "crops.npy")
    y = np.load(Path(args.data) / "labels.npy").astype(np.int64)
    n = len(y)
    order = np.random.permutation(n)
    n_val = max(1, n // 10)
    val, train = order[:n_val], order[n_val:]
    size = x.shape[-1]
    print(f"encoder: {len(train)} train / {len(val)} val crops of {size}x{size}", flush=True)

    net = torchvision.models.mobilenet_v3_small(num_classes=len(CLASSES))
    # torchvision builds MobileNetV3 with BatchNorm momentum 0.01 (for ImageNet-length runs);
    # over a few hundred steps the running statistics would stay near their initial values.
    for m in net.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.momentum = 0.1
    feats = Features(net)
    model = nn.Sequential(feats, net.classifier)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-4)
    steps = args.epochs * (len(train) // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2e-3, total_steps=max(1, steps))
    xt = torch.from_numpy(x)
    yt = torch.from_numpy(y)
    started = time.time()
    step = 0
    for epoch in range(args.epochs):
        model.train()
        perm = np.random.permutation(train)
        total, correct, loss_sum = 0, 0, 0.0
        for i in range(0, len(perm) - args.batch + 1, args.batch):
            idx = torch.from_numpy(perm[i:i + args.batch])
            xb = xt[idx].float()
            if np.random.rand() < 0.5:
                xb = xb.flip(3)
            xb = (xb * (0.8 + 0.4 * torch.rand(xb.shape[0], 1, 1, 1))).clamp(0, 255)
            yb = yt[idx]
            out = model(xb)
            loss = nn.functional.cross_entropy(out, yb)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            step += 1
            loss_sum += float(loss.detach()) * len(idx)
            total += len(idx)
            correct += int((out.argmax(1) == yb).sum())
        acc = evaluate(model, xt, yt, val)
        print(f"encoder epoch {epoch + 1}/{args.epochs}: loss {loss_sum / total:.3f} "
              f"train acc {correct / total:.3f} val acc {acc['accuracy']:.3f} "
              f"({time.time() - started:.0f} s)", flush=True)
    acc = evaluate(model, xt, yt, val)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    onnx_path = out_dir / f"fovea-mobilenetv3-small-roi{size}.onnx"
    feats.eval()
    dummy = xt[val[:1]].float()
    torch.onnx.export(feats, (dummy,), str(onnx_path), input_names=["crop"], output_names=["features"],
                      opset_version=17, dynamo=False)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    with torch.no_grad():
        ref = feats(dummy).numpy()
    got = sess.run(None, {"crop": dummy.numpy()})[0]
    params = sum(p.numel() for p in feats.parameters())
    card = {
        "model": "MobileNetV3-Small (torchvision architecture, random initialisation), features + global average pool",
        "input": f"1x3x{size}x{size} float, RGB 0-255 planar (normalised inside the graph)",
        "output": f"1x{got.shape[1]} features",
        "parameters_exported": int(params),
        "training": {
            "objective": "4-class crop classification (ball, player, referee, text); the classifier head is dropped at export",
            "data": json.loads((Path(args.data) / "meta.json").read_text()) if (Path(args.data) / "meta.json").exists() else str(args.data),
            "train_crops": int(len(train)), "val_crops": int(len(val)),
            "epochs": args.epochs, "batch": args.batch, "optimiser": "AdamW, one-cycle lr max 2e-3",
            "seconds": round(time.time() - started, 1), "seed": args.seed,
        },
        "validation": acc,
        "onnxruntime_max_abs_diff": float(np.abs(ref - got).max()),
    }
    (out_dir / f"fovea-mobilenetv3-small-roi{size}.json").write_text(json.dumps(card, indent=2) + "\n")
    print(f"encoder: val accuracy {acc['accuracy']:.3f}; wrote {onnx_path} "
          f"(ONNX vs PyTorch max abs diff {card['onnxruntime_max_abs_diff']:.2e})", flush=True)


def evaluate(model, xt, yt, idx):
    model.eval()
    correct = np.zeros(len(CLASSES))
    count = np.zeros(len(CLASSES))
    with torch.no_grad():
        for i in range(0, len(idx), 256):
            j = torch.from_numpy(idx[i:i + 256])
            pred = model(xt[j].float()).argmax(1)
            for c in range(len(CLASSES)):
                m = yt[j] == c
                count[c] += int(m.sum())
                correct[c] += int((pred[m] == c).sum())
    return {
        "accuracy": float(correct.sum() / max(1, count.sum())),
        "per_class": {CLASSES[c]: float(correct[c] / max(1, count[c])) for c in range(len(CLASSES))},
    }


if __name__ == "__main__":
    main()
