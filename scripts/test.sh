#!/usr/bin/env bash
# Runs the whole test suite (installs what it needs first).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
cd "$MANIPULENS_ROOT"
cargo test --release --all-targets "$@"
