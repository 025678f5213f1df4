#!/usr/bin/env bash
# Installs what manipulens needs to build and run, idempotently. Sourced by the other scripts
# (run-sample.sh, test.sh) so that a fresh Debian/Ubuntu machine needs no other step.
#
#  * system packages for the `opencv` crate: libopencv-dev, clang, libclang-dev (apt, as root);
#  * the ONNX Runtime shared library for `ort` (load-dynamic): taken from the pinned
#    `onnxruntime` wheel on PyPI, SHA-256 checked, only libonnxruntime.so* unpacked into
#    .cache/onnxruntime/, which ORT_DYLIB_PATH (and .cargo/config.toml) point at.
set -euo pipefail

MANIPULENS_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ORT_VERSION="1.31.1"
ORT_WHEEL="onnxruntime-${ORT_VERSION}-cp311-cp311-manylinux_2_28_x86_64.whl"
ORT_WHEEL_SHA256="5752bd508126ae7c49894d3b9d2e83f0c3d487319246d04c444b393308d7ad7f"
ORT_DIR="${MANIPULENS_ROOT}/.cache/onnxruntime"
APT_PACKAGES=(libopencv-dev clang libclang-dev pkg-config python3-pip python3-venv)

log() { printf '[bootstrap] %s\n' "$*" >&2; }

ensure_apt_packages() {
    local missing=()
    for p in "${APT_PACKAGES[@]}"; do
        # python3-pip / python3-venv only when the python3 on PATH lacks them (pyenv has both).
        if [[ "$p" == python3-pip ]] && python3 -m pip --version >/dev/null 2>&1; then continue; fi
        if [[ "$p" == python3-venv ]] && python3 -c "import ensurepip, venv" >/dev/null 2>&1; then continue; fi
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
    done
    ((${#missing[@]} == 0)) && return 0
    if [[ $(id -u) -ne 0 ]]; then
        log "missing system packages: ${missing[*]}"
        log "run:  sudo apt-get update && sudo apt-get install -y ${missing[*]}"
        exit 1
    fi
    log "installing ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
}

ensure_rust() {
    if ! command -v cargo >/dev/null 2>&1; then
        log "cargo not found: install a Rust toolchain (rustup, Rust >= 1.92) and re-run"
        exit 1
    fi
}

ensure_onnxruntime() {
    local lib="${ORT_DIR}/libonnxruntime.so.${ORT_VERSION}"
    if [[ ! -f "$lib" ]]; then
        log "fetching ONNX Runtime ${ORT_VERSION} (PyPI wheel ${ORT_WHEEL})"
        local tmp
        tmp="$(mktemp -d)"
        python3 -m pip download --quiet --no-deps --only-binary=:all: \
            --python-version 3.11 --platform manylinux_2_28_x86_64 \
            -d "$tmp" "onnxruntime==${ORT_VERSION}"
        echo "${ORT_WHEEL_SHA256}  ${tmp}/${ORT_WHEEL}" | sha256sum --check --quiet - || {
            log "SHA-256 mismatch for ${ORT_WHEEL}; refusing to use it"
            rm -rf "$tmp"
            exit 1
        }
        mkdir -p "$ORT_DIR"
        # Only the runtime library: the wheel's Python bindings are not needed.
        python3 - "$tmp/${ORT_WHEEL}" "$ORT_DIR" <<'PY'
import sys, zipfile, os
wheel, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        base = os.path.basename(name)
        if name.startswith("onnxruntime/capi/") and base.startswith("libonnxruntime.so"):
            with z.open(name) as src, open(os.path.join(dest, base), "wb") as dst:
                dst.write(src.read())
PY
        rm -rf "$tmp"
    fi
    ln -sf "libonnxruntime.so.${ORT_VERSION}" "${ORT_DIR}/libonnxruntime.so"
    export ORT_DYLIB_PATH="${ORT_DIR}/libonnxruntime.so"
}

ensure_apt_packages
ensure_rust
ensure_onnxruntime
