#!/usr/bin/env bash
# Converts the OpenPose BODY_25 Caffe model to ONNX for the `openpose` pose backend.
#
#   models/openpose_to_onnx.sh PROTOTXT CAFFEMODEL OUT.onnx
#   models/openpose_to_onnx.sh --random PROTOTXT OUT.caffemodel [SEED]
#
# The first form converts the user's own copy of `pose_deploy.prototxt` +
# `pose_iter_584000.caffemodel` (OpenPose's non-commercial licence: this project never ships or
# downloads them). The second writes a caffemodel with random weights for PROTOTXT; the tests use
# it to check the conversion against OpenCV DNN without the licensed weights.
#
# Needs Python 3 with `numpy` and `onnx`. It uses $PYTHON if set, else python3 when that has
# both, else a virtualenv under .work/openpose-convert/venv (git-ignored) with pinned versions.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"

pick_python() {
  if [ -n "${PYTHON:-}" ]; then echo "$PYTHON"; return; fi
  if python3 -c 'import numpy, onnx' 2>/dev/null; then echo python3; return; fi
  local venv="$ROOT/.work/openpose-convert/venv"
  if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import numpy, onnx' 2>/dev/null; then
    echo "creating $venv" >&2
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "numpy==2.4.6" "onnx==1.23.2" >&2
  fi
  echo "$venv/bin/python"
}

usage() { sed -n '2,14p' "$0" >&2; exit 2; }

PY="$(pick_python)"
case "${1:-}" in
  --random)
    [ $# -ge 3 ] && [ $# -le 4 ] || usage
    exec "$PY" "$HERE/caffe_to_onnx.py" random "$2" "$3" "${4:-0}"
    ;;
  -h|--help|"") usage ;;
  *)
    [ $# -eq 3 ] || usage
    exec "$PY" "$HERE/caffe_to_onnx.py" convert "$1" "$2" "$3"
    ;;
esac
