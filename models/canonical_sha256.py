"""SHA-256 of an ONNX model with its weight tensors renamed by order of first use.

usage: canonical_sha256.py MODEL.onnx [MODEL.onnx ...]

tf2onnx numbers the constants it creates with a process-global counter whose values depend on
the order its optimiser visits nodes, which changes from run to run: two conversions of the same
TFLite file differ only in those names (and so in size and SHA-256). Renaming every initializer
to C0, C1, ... in the order the nodes first read it, and sorting the initializers the same way,
gives a hash that two such conversions share, so `convert_blazepose.sh` can show that it
reproduced the committed model.
"""
import hashlib
import sys

import onnx


def canonical_sha256(path: str) -> str:
    model = onnx.load(path)
    graph = model.graph
    weights = {t.name for t in graph.initializer}
    names: dict[str, str] = {}
    for node in graph.node:
        for i, name in enumerate(node.input):
            if name in weights:
                node.input[i] = names.setdefault(name, f"C{len(names)}")
    for t in graph.initializer:
        t.name = names.get(t.name, t.name)
    order = sorted(graph.initializer, key=lambda t: int(t.name[1:]) if t.name in names.values() else -1)
    del graph.initializer[:]
    graph.initializer.extend(order)
    return hashlib.sha256(model.SerializeToString()).hexdigest()


if __name__ == "__main__":
    for p in sys.argv[1:]:
        print(f"{canonical_sha256(p)}  {p}")
