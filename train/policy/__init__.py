"""The learned policy's training: the ROI encoder, the Set Transformer, their export and
probes; run each module with `python -m policy.<name>` (`train/train.sh` does).
"""
