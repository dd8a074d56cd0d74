"""The saliency detector's training, validation and export (Ultralytics YOLO-11n): run each
module with `python -m detector.<name>` (`train/train.sh` does).
"""
