#!/usr/bin/env bash
# Runs manipulens' main job on the bundled sample capture (installs what it needs first):
# assess the right arm of fixtures/sample/dev_D1_c2_h369.bag and log to out/sample.mcap.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
cd "$MANIPULENS_ROOT"
mkdir -p out
cargo run --release --quiet -- assess fixtures/sample/dev_D1_c2_h369.bag -o out/sample.mcap "$@"
