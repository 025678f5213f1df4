#!/usr/bin/env bash
# Runs manipulens' main job on the bundled sample (installs what it needs first).
# Until the capture pipeline lands this is the paper's planar simulation study.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
cd "$MANIPULENS_ROOT"
cargo run --release --quiet -- simulate planar --out-dir out/planar "$@"
