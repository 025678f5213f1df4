"""Keep only the outputs manipulens reads from the converted BlazePose landmark model.

usage: prune_blazepose.py IN.onnx OUT.onnx

The TFLite model (and so tf2onnx's output) computes five outputs: landmarks (`Identity`),
pose presence (`Identity_1`), a 256x256 segmentation mask (`Identity_2`), 64x64x39 heatmaps
(`Identity_3`) and world landmarks (`Identity_4`). ONNX Runtime runs every node of a graph on
every call, whatever outputs are asked for, and the segmentation and heatmap decoders cost about
two thirds of the inference time. This extracts the subgraph from `input_1` to `Identity` and
`Identity_1`: the remaining nodes, their weights and so those two outputs are unchanged (bit for
bit under ONNX Runtime), only the unused branches are gone.

Deterministic for a given onnx version (1.17.0, as pinned in convert_blazepose.sh).
"""
import sys

import onnx
from onnx import utils

KEEP = ["Identity", "Identity_1"]


def main() -> int:
    src, dst = sys.argv[1:3]
    utils.extract_model(src, dst, ["input_1"], KEEP, check_model=True)
    model = onnx.load(dst)
    outputs = [o.name for o in model.graph.output]
    if outputs != KEEP:
        print(f"unexpected outputs {outputs}", file=sys.stderr)
        return 1
    before = len(onnx.load(src).graph.node)
    print(f"kept {len(model.graph.node)} of {before} nodes; outputs {outputs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
