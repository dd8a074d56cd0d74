"""CLEAR-MOT metrics of a tracker output against MOTChallenge ground truth, computed by the
independent `motmetrics` package (IoU >= 0.5 matching, as the MOTChallenge devkit).

    python mot_score.py GT.txt TRACKS.txt   ->  one JSON object on stdout
"""

import json
import sys

import motmetrics as mm

gt = mm.io.loadtxt(sys.argv[1], fmt="mot15-2D", min_confidence=1)
ts = mm.io.loadtxt(sys.argv[2], fmt="mot15-2D")
acc = mm.utils.compare_to_groundtruth(gt, ts, "iou", distth=0.5)
names = ["mota", "motp", "idf1", "num_false_positives", "num_misses", "num_switches", "num_frames"]
s = mm.metrics.create().compute(acc, metrics=names, name="seq")
print(json.dumps({k: float(s[k].iloc[0]) for k in names}))
