"""One ONNX model in onnxruntime (CPU), for fovea-bench-runtime.

    python ort_bench.py MODEL THREADS ITERATIONS [INPUT]          ->  JSON on stdout (median)
    python ort_bench.py --serve MODEL THREADS [INPUT]             ->  one run per request

INPUT is the raw little-endian float32 tensor fovea-bench-runtime fed to tract (the same
preprocessed frame or crop), a folder holding one `<input name>.npy` per model input (the
first sample of each is used: the learned policy's recorded test vectors), or random data
when none is given.

With --serve the model is loaded and run three times unmeasured, then `ready` is printed;
each `run` line on stdin runs it once and prints that run's milliseconds, `sum` prints the
sum of the last run's output 0, and end of input ends it. fovea-bench-runtime uses this to
let tract and onnxruntime take turns of a few calls, so that both see the same machine: on a
shared VM whose speed drifts within a minute, one engine's whole series after the other's
does not.
"""
import os

import json
import sys
import time

import numpy as np
import onnxruntime as ort

serve = len(sys.argv) > 1 and sys.argv[1] == "--serve"
args = sys.argv[2:] if serve else sys.argv[1:]
if serve:
    model, threads, iters, data = args[0], int(args[1]), 0, args[2] if len(args) > 2 else None
else:
    model, threads, iters = args[0], int(args[1]), int(args[2])
    data = args[3] if len(args) > 3 else None
so = ort.SessionOptions()
so.intra_op_num_threads = threads
so.inter_op_num_threads = 1
so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
sess = ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])
feed = {}
for inp in sess.get_inputs():
    shape = [int(d) for d in inp.shape]
    if data is not None and os.path.isdir(data):
        feed[inp.name] = np.load(os.path.join(data, inp.name + ".npy"))[:1].astype(np.float32)
    elif data is not None:
        feed[inp.name] = np.fromfile(data, dtype="<f4").reshape(shape)
    else:
        feed[inp.name] = np.random.default_rng(0).random(shape, dtype=np.float32)
for _ in range(3):
    out = sess.run(None, feed)


def output_sum():
    return float(np.asarray(out[0], dtype=np.float64).sum())


if serve:
    print("ready", flush=True)
    for line in sys.stdin:
        request = line.strip()
        if request == "run":
            t = time.perf_counter()
            out = sess.run(None, feed)
            print(f"{(time.perf_counter() - t) * 1e3:.6f}", flush=True)
        elif request == "sum":
            print(repr(output_sum()), flush=True)
        else:
            sys.exit(f"ort_bench.py --serve: unknown request {request!r}")
    sys.exit(0)

times = []
for _ in range(iters):
    t = time.perf_counter()
    out = sess.run(None, feed)
    times.append((time.perf_counter() - t) * 1e3)
times.sort()
print(json.dumps({"median_ms": times[len(times) // 2], "min_ms": times[0], "iterations": iters,
                  "threads": threads, "output0_sum": output_sum(),
                  "onnxruntime": ort.__version__}))
