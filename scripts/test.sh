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
    --arm both --frames 0:12 --images jpeg >/dev/null
"$VENV/bin/python" tests/python/validate_mcap.py "$LOG"
echo "mcap-validation: 1 passed, 0 failed"
