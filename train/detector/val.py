"""Validates a trained detector at one or more input sizes on a data set's val split.

    train/.venv/bin/python train/detector/val.py --weights train/runs/fovea-yolo11n-det-best.pt \
        --data train/data/detect/data.yaml --imgsz 480,256

Prints one Markdown table per size (precision, recall, mAP50, mAP50-95 per class), the same
Ultralytics `val` as train.py runs at the end of training. A smaller size is how
configs/low-latency.toml runs the same weights.
"""
import argparse
import tempfile

from ultralytics import YOLO


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--data", required=True, help="data.yaml written by `fovea dataset detector`")
    ap.add_argument("--imgsz", default="480,256", help="comma-separated input sizes (long side)")
    ap.add_argument("--batch", type=int, default=16)
    args = ap.parse_args()
    model = YOLO(args.weights)
    runs = tempfile.mkdtemp(prefix="fovea-val-")
    for size in [int(s) for s in args.imgsz.split(",")]:
        m = model.val(data=args.data, imgsz=size, batch=args.batch, split="val", plots=False, device="cpu",
                      project=runs, name=f"val-{size}", exist_ok=True, verbose=False)
        box = m.box
        print(f"\nimgsz {size}\n")
        print("| class | precision | recall | mAP50 | mAP50-95 |")
        print("| --- | ---: | ---: | ---: | ---: |")
        print(f"| all | {box.mp:.3f} | {box.mr:.3f} | {box.map50:.3f} | {box.map:.3f} |")
        for i, c in enumerate(box.ap_class_index):
            print(f"| {model.names[int(c)]} | {box.p[i]:.3f} | {box.r[i]:.3f} | {box.ap50[i]:.3f} | {box.ap[i]:.3f} |")
    print(f"\n(Ultralytics' run folders: {runs})", flush=True)


if __name__ == "__main__":
    main()
