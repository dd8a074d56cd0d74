"""Export-time graph rewrites for fast tract inference (see docs/benchmarks-history.md).

1. Ultralytics' DFL head computes Softmax over a non-innermost axis, which tract runs on a slow
   strided path (more than half of YOLO11n's time). Replace every Softmax(axis != -1) by the
   same maths: ReduceMax -> Sub -> Exp -> ReduceSum -> Div over that axis (bit-for-bit close:
   < 1e-4 on outputs of magnitude 600).
2. Expose the stride-8 feature map (the P3 input of the Detect head) as a second output,
   named `p3`, for RoIAlign global features.
3. Drop metadata properties (Python-dict strings that some readers choke on); the model card
   keeps the facts.
"""

import onnx
from onnx import helper, numpy_helper
import numpy as np


def _rank(model, name):
    for vi in list(model.graph.value_info) + list(model.graph.input) + list(model.graph.output):
        if vi.name == name:
            return len(vi.type.tensor_type.shape.dim)
    return None


def fix_softmax(model):
    g = model.graph
    new_nodes = []
    count = 0
    opset = max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx"))
    for node in g.node:
        if node.op_type != "Softmax":
            new_nodes.append(node)
            continue
        axis = next((a.i for a in node.attribute if a.name == "axis"), -1)
        rank = _rank(model, node.input[0])
        if axis == -1 or (rank is not None and axis == rank - 1):
            new_nodes.append(node)
            continue
        x, y, base = node.input[0], node.output[0], node.name or f"softmax{count}"
        axes_name = f"{base}_axes"
        if opset >= 18:
            g.initializer.append(numpy_helper.from_array(np.array([axis], dtype=np.int64), axes_name))
            rmax = helper.make_node("ReduceMax", [x, axes_name], [f"{base}_max"], keepdims=1, name=f"{base}/max")
            rsum = helper.make_node("ReduceSum", [f"{base}_exp", axes_name], [f"{base}_sum"], keepdims=1, name=f"{base}/sum")
        else:
            g.initializer.append(numpy_helper.from_array(np.array([axis], dtype=np.int64), axes_name))
            rmax = helper.make_node("ReduceMax", [x], [f"{base}_max"], axes=[axis], keepdims=1, name=f"{base}/max")
            rsum = helper.make_node("ReduceSum", [f"{base}_exp", axes_name], [f"{base}_sum"], keepdims=1, name=f"{base}/sum")
        sub = helper.make_node("Sub", [x, f"{base}_max"], [f"{base}_sub"], name=f"{base}/sub")
        exp = helper.make_node("Exp", [f"{base}_sub"], [f"{base}_exp"], name=f"{base}/exp")
        div = helper.make_node("Div", [f"{base}_exp", f"{base}_sum"], [y], name=f"{base}/div")
        new_nodes.extend([rmax, sub, exp, rsum, div])
        count += 1
    del g.node[:]
    g.node.extend(new_nodes)
    return count


def add_p3_output(model, detect_prefix):
    """Adds the tensor feeding the Detect head's stride-8 branch as graph output `p3`."""
    g = model.graph
    produced = {o: n for n in g.node for o in n.output}
    # The first node of the head's first (stride-8) box branch: <detect>/cv2.0/cv2.0.0/conv/Conv.
    first = [n for n in g.node if n.name.startswith(f"{detect_prefix}/cv2.0/") and n.op_type == "Conv"]
    if not first:
        raise SystemExit(f"no stride-8 branch under {detect_prefix}; nodes: {[n.name for n in g.node[-20:]]}")
    p3 = first[0].input[0]
    assert p3 in produced, p3
    ident = helper.make_node("Identity", [p3], ["p3"], name="p3_output")
    g.node.append(ident)
    g.output.append(helper.make_tensor_value_info("p3", onnx.TensorProto.FLOAT, None))
    return p3


def detect_prefix_of(model):
    """The Detect head's node-name prefix, `/model.N` (N = 23 in yolo11n.yaml, 26 with the P2 level)."""
    heads = {n.name.split("/dfl/")[0] for n in model.graph.node if "/dfl/" in n.name}
    if len(heads) != 1:
        raise SystemExit(f"expected one Detect head (a .../dfl/... node), found {sorted(heads)}")
    return heads.pop()


def rewrite(src, dst, detect_prefix=None):
    model = onnx.load(src)
    n = fix_softmax(model)
    p3 = add_p3_output(model, detect_prefix or detect_prefix_of(model))
    del model.metadata_props[:]
    model = onnx.shape_inference.infer_shapes(model)
    onnx.checker.check_model(model)
    onnx.save(model, dst)
    return n, p3


if __name__ == "__main__":
    import sys

    n, p3 = rewrite(sys.argv[1], sys.argv[2])
    print(f"rewrote {n} Softmax node(s); p3 output from {p3}")
