#!/usr/bin/env bash
# Runs the whole test suite (installs what it needs first): the Rust tests, then an
# independent validation of a session log with the Python MCAP / Foxglove tools.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
cd "$MANIPULENS_ROOT"
cargo test --release --all-targets "$@"

# Independent MCAP validation (Python `mcap`, `mcap-protobuf-support`,
# `foxglove-schemas-protobuf`, `jsonschema`, pinned, in a private virtualenv).
VENV="$MANIPULENS_ROOT/.cache/venv"
if [[ ! -x "$VENV/bin/python" ]]; then
    python3 -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        mcap==1.6.0 mcap-protobuf-support==0.6.0 foxglove-schemas-protobuf==0.4.0 jsonschema==4.26.0
fi
LOG="$(mktemp -d)/sample.mcap"
./target/release/manipulens assess fixtures/sample/dev_D1_c2_h369.bag -o "$LOG" \
    --arm both --frames 0:12 --images jpeg --weighting mobility >/dev/null
"$VENV/bin/python" tests/python/validate_mcap.py "$LOG"
echo "mcap-validation: 1 passed, 0 failed"

# Synthetic captures played back by librealsense itself (pyrealsense2 2.57.7, sensor level and
# pipeline): frame counts, numbers, timestamps, intrinsics, extrinsics, depth scale, pixels,
# accelerometer, against the ground truth written next to each capture.
RSVENV="$MANIPULENS_ROOT/.cache/venv-rs"
if [[ ! -x "$RSVENV/bin/python" ]]; then
    python3 -m venv "$RSVENV"
    "$RSVENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        pyrealsense2==2.57.7.10387 numpy==2.2.6
fi
SYN="$(mktemp -d)"
./target/release/manipulens synth -o "$SYN/c2.bag" --config 2 --hours 3,9 --frames 16 \
    --width 320 --height 240 --noise realsense --tilt 8 --seed 7 >/dev/null
"$RSVENV/bin/python" tests/python/playback_synth.py "$SYN/c2.bag"
./target/release/manipulens synth -o "$SYN/c1.bag" --config 1 --ik full --hours 6 --frames 12 \
    --width 424 --height 240 --no-compression --seed 8 >/dev/null
"$RSVENV/bin/python" tests/python/playback_synth.py "$SYN/c1.bag"

# The Panda as a generic chain against the Robotics Toolbox for Python (roboticstoolbox-python
# 1.5.0, pinned, in a private virtualenv): FK, jacob0 position rows, Yoshikawa, radii, axes, r, l.
RTBVENV="$MANIPULENS_ROOT/.cache/venv-rtb"
if [[ ! -x "$RTBVENV/bin/python" ]]; then
    python3 -m venv "$RTBVENV"
    "$RTBVENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        roboticstoolbox-python==1.5.0 spatialmath-python==1.1.19 spatialgeometry==1.4.2 rtb-data==2.0.0 \
        xacrodoc==2.0.1 xacro==2.2.0 numpy==2.4.6 scipy==1.17.1 matplotlib==3.11.2
fi
"$RTBVENV/bin/python" tests/python/validate_chain_rtb.py ./target/release/manipulens models/chains/panda.toml
echo "chain-rtb-validation: 1 passed, 0 failed"
