#!/usr/bin/env bash
# Reproduces models/blazepose_landmark_full.onnx from scratch.
#
#   models/convert_blazepose.sh [WORKDIR]
#
# 1. fetches the npm package @mediapipe/pose@0.5.1675469404 with `npm pack` and checks the
#    SHA-256 of pose_landmark_full.tflite;
# 2. builds a Python 3.11 virtualenv (WORKDIR/venv, or $VENV if set) with pinned
#    tensorflow-cpu / tf2onnx / onnx / onnxruntime;
# 3. converts the TFLite model with tf2onnx (opset 17);
# 4. keeps only the landmark and presence outputs (models/prune_blazepose.py): ONNX Runtime
#    would otherwise compute the unused segmentation and heatmap decoders on every frame;
# 5. checks the ONNX model against the TFLite interpreter on a real photo crop
#    (models/verify_blazepose.py) and prints the SHA-256 of the result, plain and canonical
#    (models/canonical_sha256.py).
#
# WORKDIR defaults to .work/blazepose-convert in the repository (git-ignored).
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
WORK="${1:-$ROOT/.work/blazepose-convert}"
VENV="${VENV:-$WORK/venv}"
PKG="@mediapipe/pose@0.5.1675469404"
TFLITE_SHA256="e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f"
OUT="$HERE/blazepose_landmark_full.onnx"
PHOTO="${PHOTO:-$ROOT/fixtures/photos/000000000294.jpg}"

mkdir -p "$WORK"
cd "$WORK"

if [ ! -f package/pose_landmark_full.tflite ]; then
  npm pack "$PKG"
  tar xzf mediapipe-pose-0.5.1675469404.tgz
fi
echo "$TFLITE_SHA256  package/pose_landmark_full.tflite" | sha256sum -c -

if [ ! -x "$VENV/bin/python" ]; then
  python3.11 -m venv "$VENV" 2>/dev/null || python3 -m venv "$VENV"
fi
# tensorflow-cpu 2.17 pins numpy<2 and ml_dtypes 0.4; onnx 1.18+ needs ml_dtypes>=0.5, so
# onnx stays at 1.17.
"$VENV/bin/pip" install -q "tensorflow-cpu==2.17.1" "tf2onnx==1.17.0" "onnx==1.17.0" \
  "onnxruntime==1.31.1" "numpy==1.26.4" "pillow"

"$VENV/bin/python" -m tf2onnx.convert --tflite package/pose_landmark_full.tflite \
  --output blazepose_landmark_full.onnx --opset 17

"$VENV/bin/python" "$HERE/verify_blazepose.py" package/pose_landmark_full.tflite \
  blazepose_landmark_full.onnx "$PHOTO"

# The converter's own output (blazepose_landmark_full.onnx here, SHA-256 in models/README.md),
# then the pruned model that is committed.
"$VENV/bin/python" "$HERE/prune_blazepose.py" blazepose_landmark_full.onnx pruned.onnx

"$VENV/bin/python" "$HERE/verify_blazepose.py" package/pose_landmark_full.tflite \
  pruned.onnx "$PHOTO"

cp pruned.onnx "$OUT"
sha256sum package/pose_landmark_full.tflite blazepose_landmark_full.onnx "$OUT"
# tf2onnx's constant names change from run to run; this hash does not (models/README.md).
echo "canonical (weights renamed by first use):"
"$VENV/bin/python" "$HERE/canonical_sha256.py" blazepose_landmark_full.onnx "$OUT"
