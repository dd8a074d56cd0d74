#!/usr/bin/env python3
"""Issue 14 item 5's targets against a `fovea eval` run: one table per budget.

Usage: scripts/policy-targets.py RESULTS.json [--method learned] [--resamples 2000]

For every task (tracking IoU of ball, referee and player; word recall of text) it prints the
scored method's mean and four ratios or differences, each with a 95 % interval from a paired
bootstrap over scenes (every resample draws scenes, and all methods' scores of a drawn scene
go with it):

- the method / the better of spatial and temporal downsampling (target >= 1.5);
- the method - follow (conditioned tracking) or - saccade (text) (target >= 0);
- the method / the ground-truth oracle (target >= 0.9);
- the ceiling: full resolution / the better naive baseline. Full resolution reads every
  pixel of every frame, so where it stays below 1.5x the better baseline, the 1.5x target
  cannot be reached by any policy with this downstream perception and these scenes.

"Better" is chosen on the means over all scenes, as the targets say. Standard library only.
"""

import argparse
import json
import random
import sys
from collections import defaultdict

TASKS = ["ball", "referee", "player", "text"]


def score(run):
    return run["text_recall"] if run["task"] == "text" else run["iou"]


def interval(values):
    values = sorted(values)
    n = len(values)
    return values[int(0.025 * (n - 1))], values[int(0.975 * (n - 1))]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results")
    ap.add_argument("--method", default="learned")
    ap.add_argument("--resamples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    try:
        with open(a.results) as f:
            runs = json.load(f)["runs"]
    except (OSError, ValueError, KeyError) as e:
        sys.exit(f"policy-targets: cannot read {a.results}: {e}")
    # (budget, task) -> seed -> method -> score (runs without a score are left out).
    table = defaultdict(lambda: defaultdict(dict))
    for r in runs:
        s = score(r)
        if s is not None:
            table[(r["budget"], r["task"])][r["seed"]][r["method"]] = s
    rng = random.Random(a.seed)
    m = a.method
    budgets = sorted({b for b, _ in table}, reverse=True)
    for b in budgets:
        print(f"\n### Budget 1/{round(1 / b)}\n")
        print(f"| task | {m} | / better of spatial, temporal (>= 1.5) | - follow or saccade (>= 0) "
              f"| / oracle (>= 0.9) | ceiling: full / better baseline | scenes |")
        print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
        for task in TASKS:
            peer = "saccade" if task == "text" else "follow"
            need = [m, "spatial", "temporal", "oracle", "full", peer]
            seeds = [s for s, v in table.get((b, task), {}).items() if all(k in v for k in need)]
            if not seeds:
                continue
            v = table[(b, task)]

            def stats(sample):
                mean = {k: sum(v[s][k] for s in sample) / len(sample) for k in need}
                base = max(mean["spatial"], mean["temporal"])
                ratio = lambda x, y: x / y if y > 0 else float("inf")
                return (
                    mean[m],
                    ratio(mean[m], base),
                    mean[m] - mean[peer],
                    ratio(mean[m], mean["oracle"]),
                    ratio(mean["full"], base),
                )

            point = stats(seeds)
            boots = [stats([rng.choice(seeds) for _ in seeds]) for _ in range(a.resamples)]
            cells = []
            for i, p in enumerate(point):
                lo, hi = interval([x[i] for x in boots])
                cells.append(f"{p:.3f} [{lo:.3f}, {hi:.3f}]")
            goal = [None, 1.5, 0.0, 0.9, 1.5]
            for i in (1, 2, 3):
                cells[i] += " met" if point[i] >= goal[i] else " **missed**"
            cells[4] += " (reachable)" if point[4] >= 1.5 else " (1.5x out of reach)"
            print(f"| {task} | " + " | ".join(cells) + f" | {len(seeds)} |")
    print(f"\n95 % intervals: paired bootstrap over scenes, {a.resamples} resamples, seed {a.seed}.")


if __name__ == "__main__":
    main()
