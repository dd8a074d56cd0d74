"""Median time of one ONNX model in onnxruntime (CPU), for fovea-bench-runtime.

    python ort_bench.py MODEL THREADS ITERATIONS [INPUT.f32 | NPY_DIR]  ->  JSON on stdout

The input is the raw little-endian float32 tensor fovea-bench-runtime fed to tract (the same
preprocessed frame or crop), a folder holding one `<input name>.npy` per model input (the
first sample of each is used: the learned policy's recorded test vectors), or random data
when none is given.
"""
import os

import json
import sys
import time

import numpy as np
import onnxruntime as ort

model, threads, iters = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
so = ort.SessionOptions()
so.intra_op_num_threads = threads
so.inter_op_num_threads = 1
so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
sess = ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])
feed = {}
for inp in sess.get_inputs():
    shape = [int(d) for d in inp.shape]
    if len(sys.argv) > 4 and os.path.isdir(sys.argv[4]):
        feed[inp.name] = np.load(os.path.join(sys.argv[4], inp.name + ".npy"))[:1].astype(np.float32)
    elif len(sys.argv) > 4:
        feed[inp.name] = np.fromfile(sys.argv[4], dtype="<f4").reshape(shape)
    else:
        feed[inp.name] = np.random.default_rng(0).random(shape, dtype=np.float32)
for _ in range(3):
    out = sess.run(None, feed)
times = []
for _ in range(iters):
    t = time.perf_counter()
    out = sess.run(None, feed)
    times.append((time.perf_counter() - t) * 1e3)
times.sort()
print(json.dumps({"median_ms": times[len(times) // 2], "min_ms": times[0], "iterations": iters,
                  "threads": threads, "output0_sum": float(np.asarray(out[0], dtype=np.float64).sum()),
                  "onnxruntime": ort.__version__}))
