"""Re-expresses a policy ONNX exported before `BoxMLP` computed its octaves by angle doubling.

    train/.venv/bin/python train/policy/angle_doubling.py models/policy/fovea-policy-tracking.onnx

The box MLPs see sin and cos of each box centre at pi * 2^k, k = 0..5 (`model.py`, BoxMLP).
The first export computed all six octaves with one Sin and one Cos node each. tract runs
those nodes slowly (`docs/benchmarks-history.md`: they were about half of the Set Transformer's time).
`model.py` now computes sin and cos at pi only and gets the higher octaves from
sin 2a = 2 sin a cos a, cos 2a = 1 - 2 sin^2 a. This script rewrites an older graph the same
way, in place: every Concat(Sin(Mul(u, freq)), Cos(Mul(u, freq))) becomes the doubling
chain, with the same weights. It checks the result against the logits PyTorch recorded at
export (`parity/<task>/`, onnxruntime, max abs difference printed; refused above 1e-4).
"""
import argparse
import math
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnx import helper, numpy_helper

INPUTS = ["roi", "global", "det", "motion", "mask", "cond"]


def rewrite(model: onnx.ModelProto) -> int:
    g = model.graph
    producer = {o: n for n in g.node for o in n.output}
    inits = {i.name: i for i in g.initializer}
    done = 0
    nodes = []
    dead = set()
    for n in g.node:
        src = [producer.get(i) for i in n.input]
        if not (n.op_type == "Concat" and len(src) == 2 and src[0] is not None and src[1] is not None
                and src[0].op_type == "Sin" and src[1].op_type == "Cos"
                and src[0].input[0] == src[1].input[0]):
            nodes.append(n)
            continue
        mul = producer[src[0].input[0]]
        u = mul.input[0]
        octaves = int(np.prod(numpy_helper.to_array(inits["det_mlp.freq"]).shape))
        p = f"{n.name}/doubling"
        nodes.append(helper.make_node("Constant", [], [f"{p}/pi"], value=helper.make_tensor(
            f"{p}/pi_v", onnx.TensorProto.FLOAT, [1], [math.pi])))
        nodes.append(helper.make_node("Constant", [], [f"{p}/one"], value=helper.make_tensor(
            f"{p}/one_v", onnx.TensorProto.FLOAT, [1], [1.0])))
        nodes.append(helper.make_node("Constant", [], [f"{p}/two"], value=helper.make_tensor(
            f"{p}/two_v", onnx.TensorProto.FLOAT, [1], [2.0])))
        nodes.append(helper.make_node("Mul", [u, f"{p}/pi"], [f"{p}/a0"]))
        nodes.append(helper.make_node("Sin", [f"{p}/a0"], [f"{p}/s0"]))
        nodes.append(helper.make_node("Cos", [f"{p}/a0"], [f"{p}/c0"]))
        for k in range(1, octaves):
            s, c = f"{p}/s{k - 1}", f"{p}/c{k - 1}"
            nodes.append(helper.make_node("Mul", [f"{p}/two", s], [f"{p}/2s{k}"]))
            nodes.append(helper.make_node("Mul", [f"{p}/2s{k}", c], [f"{p}/s{k}"]))
            nodes.append(helper.make_node("Mul", [f"{p}/2s{k}", s], [f"{p}/2ss{k}"]))
            nodes.append(helper.make_node("Sub", [f"{p}/one", f"{p}/2ss{k}"], [f"{p}/c{k}"]))
        parts = [f"{p}/s{k}" for k in range(octaves)] + [f"{p}/c{k}" for k in range(octaves)]
        nodes.append(helper.make_node("Concat", parts, list(n.output), name=n.name, axis=-1))
        dead.update([mul.name, src[0].name, src[1].name])
        done += 1
    nodes = [n for n in nodes if n.name not in dead]
    del g.node[:]
    g.node.extend(nodes)
    # The frequency buffers are unused now (an Identity may alias one for the second MLP).
    used = {i for n in g.node for i in n.input}
    while True:
        gone = [n for n in g.node if n.op_type == "Identity" and all(o not in used for o in n.output)]
        if not gone:
            break
        for n in gone:
            g.node.remove(n)
        used = {i for n in g.node for i in n.input}
    keep = [i for i in g.initializer if i.name in used]
    del g.initializer[:]
    g.initializer.extend(keep)
    return done


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", type=Path)
    args = ap.parse_args()
    m = onnx.load(str(args.model))
    n = rewrite(m)
    if n == 0:
        print(f"{args.model}: no Sin/Cos octave block to rewrite; left as it is")
        return
    onnx.checker.check_model(m)
    task = "tracking" if "tracking" in args.model.name else "text"
    pdir = args.model.parent / "parity" / task
    sess = ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
    ref = np.load(pdir / "logits.npy")
    x = {k: np.load(pdir / f"{k}.npy").astype(np.float32) for k in INPUTS}
    worst = 0.0
    for i in range(ref.shape[0]):
        out = sess.run(None, {k: v[i:i + 1] for k, v in x.items()})[0][0]
        worst = max(worst, float(np.abs(out - ref[i]).max()))
    if worst > 1e-4:
        raise SystemExit(f"{args.model}: rewritten graph differs from the recorded logits by {worst:.2e} > 1e-4")
    onnx.save(m, str(args.model))
    print(f"{args.model}: {n} octave blocks rewritten; onnxruntime vs the recorded PyTorch logits {worst:.2e}")


if __name__ == "__main__":
    main()
