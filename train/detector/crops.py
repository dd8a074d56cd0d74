"""Cuts a detector data set (written by `fovea dataset detector`) into square crops at the same
pixel scale, for training at a small --imgsz without shrinking the objects.

Ultralytics letterboxes every training image into an imgsz x imgsz square, so a 480x270 FFoV
trained at 480 is 44 % padding; and the ball, the class the detector needs most, is one small
object per image. Each image gives one crop placed so that the ball (class 0) lies inside it at
a random position, or a random crop when there is no ball, and with probability --extra a
second, random crop. It also writes `data-ball.yaml`, whose training list (`train-ball.txt`)
holds every crop with the ball and every --others-th of the rest. A box is kept when at least --keep of its area lies in the crop (clipped
to it), else dropped. The split's images are all cropped, so the validation split is crops too;
the model card's held-out numbers come from whole frames (train/detector/val.py).

    train/.venv/bin/python train/detector/crops.py --data train/data/detect2 --out train/data/detect2-crops
"""

import argparse
import random
import sys
from pathlib import Path

from PIL import Image


def read_labels(path):
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        if line.strip():
            c, *v = line.split()
            rows.append((int(c), *(float(x) for x in v)))
    return rows


def crop_labels(rows, iw, ih, x0, y0, size, keep):
    out = []
    for c, cx, cy, w, h in rows:
        bx1, by1 = (cx - w / 2) * iw, (cy - h / 2) * ih
        bx2, by2 = (cx + w / 2) * iw, (cy + h / 2) * ih
        x1, y1 = max(bx1, x0), max(by1, y0)
        x2, y2 = min(bx2, x0 + size), min(by2, y0 + size)
        if x2 <= x1 or y2 <= y1 or (x2 - x1) * (y2 - y1) < keep * (bx2 - bx1) * (by2 - by1):
            continue
        out.append(f"{c} {((x1 + x2) / 2 - x0) / size:.6f} {((y1 + y2) / 2 - y0) / size:.6f} "
                   f"{(x2 - x1) / size:.6f} {(y2 - y1) / size:.6f}")
    return out


def origin(rng, centre, extent, size, margin):
    """A crop origin in [0, extent - size] that puts `centre` (if any) inside the crop."""
    hi = max(0, extent - size)
    if centre is None:
        return rng.randint(0, hi)
    lo_c, hi_c = int(centre - size + margin), int(centre - margin)
    lo, up = max(0, lo_c), min(hi, hi_c)
    return rng.randint(lo, up) if lo <= up else min(max(0, int(centre - size / 2)), hi)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="a data set folder (images/, labels/, data.yaml)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--size", type=int, default=256, help="crop side in pixels (also the training --imgsz)")
    ap.add_argument("--extra", type=float, default=0.35, help="probability of a second, random crop per image")
    ap.add_argument("--keep", type=float, default=0.5, help="smallest share of a box's area inside the crop")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--others", type=int, default=4, help="train-ball.txt keeps every N-th crop without the ball")
    args = ap.parse_args()

    src, out = Path(args.data), Path(args.out)
    yaml = (src / "data.yaml").read_text()
    rng = random.Random(args.seed)
    counts = {}
    ball_list, others = [], 0
    for split in ("train", "val"):
        images = sorted((src / "images" / split).glob("*.png")) + sorted((src / "images" / split).glob("*.jpg"))
        if not images:
            raise SystemExit(f"{src / 'images' / split}: no images")
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
        n = balls = 0
        for i, path in enumerate(images):
            im = Image.open(path).convert("RGB")
            rows = read_labels(src / "labels" / split / (path.stem + ".txt"))
            ball = next(((cx * im.width, cy * im.height) for c, cx, cy, _, _ in rows if c == 0), None)
            spots = [ball] + ([None] if rng.random() < args.extra else [])
            for k, spot in enumerate(spots):
                x0 = origin(rng, spot and spot[0], im.width, args.size, 12)
                y0 = origin(rng, spot and spot[1], im.height, args.size, 12)
                tile = Image.new("RGB", (args.size, args.size), (114, 114, 114))
                tile.paste(im.crop((x0, y0, min(x0 + args.size, im.width), min(y0 + args.size, im.height))))
                labels = crop_labels(rows, im.width, im.height, x0, y0, args.size, args.keep)
                name = f"{path.stem}_{k}"
                tile.save(out / "images" / split / f"{name}.png")
                (out / "labels" / split / f"{name}.txt").write_text("".join(line + "\n" for line in labels))
                n += 1
                has_ball = any(line.startswith("0 ") for line in labels)
                balls += has_ball
                if split == "train" and (has_ball or others % args.others == 0):
                    ball_list.append(str((out / "images" / split / f"{name}.png").resolve()))
                others += split == "train" and not has_ball
            if (i + 1) % 400 == 0:
                print(f"crops {split}: {i + 1}/{len(images)} images", flush=True)
        counts[split] = (len(images), n, balls)
    lines = [ln for ln in yaml.splitlines() if not ln.startswith(("path:", "#"))]
    summary = ", ".join(f"{s} {c[1]} crops of {c[0]} images ({c[2]} with the ball)" for s, c in counts.items())
    (out / "data.yaml").write_text(
        f"# {args.size}x{args.size} crops of {src.name} (train/detector/crops.py, seed {args.seed}): {summary}. "
        + yaml.splitlines()[0].lstrip("# ") + "\n" + f"path: {out.resolve()}\n" + "\n".join(lines) + "\n")
    (out / "train-ball.txt").write_text("".join(p + "\n" for p in ball_list))
    (out / "data-ball.yaml").write_text((out / "data.yaml").read_text().replace("train: images/train", "train: train-ball.txt"))
    print(summary + f"; train-ball.txt: {len(ball_list)} crops")
    return 0


if __name__ == "__main__":
    sys.exit(main())
