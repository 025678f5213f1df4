#!/usr/bin/env bash
# Installs what manipulens needs to build and run, idempotently. Sourced by the other scripts
# (run-sample.sh, test.sh) so that a fresh Debian/Ubuntu machine needs no other step.
#
#  * system packages for the `opencv` crate: libopencv-dev, clang, libclang-dev, and for the
#    colour JPEG (libjpeg-turbo's TurboJPEG API, `turbojpeg-sys`): libturbojpeg0-dev (apt, as root);
#  * the ONNX Runtime shared library for `ort` (load-dynamic): taken from the pinned
#    `onnxruntime` wheel on PyPI, SHA-256 checked, only libonnxruntime.so* unpacked into
#    .cache/onnxruntime/, which ORT_DYLIB_PATH (and .cargo/config.toml) point at;
#  * librealsense for `assess --live`, `--via-sdk` and `devices`: the extension module of the
#    pinned `pyrealsense2` wheel (it carries the whole SDK and exports its C API), SHA-256
#    checked, unpacked into .cache/realsense/, which MANIPULENS_REALSENSE_LIB points at; it
#    needs the Python runtime library libpython3.11.so.1.0 (Debian package libpython3.11).
set -euo pipefail

MANIPULENS_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ORT_VERSION="1.31.1"
ORT_WHEEL="onnxruntime-${ORT_VERSION}-cp311-cp311-manylinux_2_28_x86_64.whl"
ORT_WHEEL_SHA256="5752bd508126ae7c49894d3b9d2e83f0c3d487319246d04c444b393308d7ad7f"
ORT_DIR="${MANIPULENS_ROOT}/.cache/onnxruntime"
RS_VERSION="2.57.7.10387"
RS_WHEEL="pyrealsense2-${RS_VERSION}-cp311-cp311-manylinux1_x86_64.whl"
RS_WHEEL_SHA256="3f95183e07b964c86794e508ec82c82700ae597acbf0751083f7a387a490eb1c"
RS_MODULE="pyrealsense2.cpython-311-x86_64-linux-gnu.so"
RS_MODULE_SHA256="5da768d495ba927f444484c3728d8e3283c623bdfc2f4382cd714c7febe5a401"
RS_DIR="${MANIPULENS_ROOT}/.cache/realsense"
# libpython3.11: the Python runtime library the SDK module refers to (no interpreter runs).
APT_PACKAGES=(libopencv-dev libturbojpeg0-dev clang libclang-dev pkg-config python3-pip python3-venv libpython3.11)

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

# fetch_wheel SPEC PLATFORM WHEEL SHA256: downloads the pinned wheel with pip into a new temp
# folder, checks its SHA-256 and prints the folder (exits on a mismatch).
fetch_wheel() {
    local spec="$1" platform="$2" wheel="$3" sha="$4" tmp
    tmp="$(mktemp -d)"
    python3 -m pip download --quiet --no-deps --only-binary=:all: \
        --python-version 3.11 --platform "$platform" -d "$tmp" "$spec"
    echo "${sha}  ${tmp}/${wheel}" | sha256sum --check --quiet - || {
        log "SHA-256 mismatch for ${wheel}; refusing to use it"
        rm -rf "$tmp"
        exit 1
    }
    printf '%s\n' "$tmp"
}

ensure_onnxruntime() {
    local lib="${ORT_DIR}/libonnxruntime.so.${ORT_VERSION}"
    if [[ ! -f "$lib" ]]; then
        log "fetching ONNX Runtime ${ORT_VERSION} (PyPI wheel ${ORT_WHEEL})"
        local tmp
        tmp="$(fetch_wheel "onnxruntime==${ORT_VERSION}" manylinux_2_28_x86_64 "$ORT_WHEEL" "$ORT_WHEEL_SHA256")"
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

ensure_realsense() {
    local lib="${RS_DIR}/${RS_MODULE}"
    if [[ ! -f "$lib" ]] || ! echo "${RS_MODULE_SHA256}  ${lib}" | sha256sum --check --quiet - 2>/dev/null; then
        log "fetching librealsense (PyPI wheel ${RS_WHEEL})"
        local tmp
        tmp="$(fetch_wheel "pyrealsense2==${RS_VERSION}" manylinux1_x86_64 "$RS_WHEEL" "$RS_WHEEL_SHA256")"
        mkdir -p "$RS_DIR"
        # Only the SDK's extension module: it exports librealsense's C API.
        python3 - "$tmp/${RS_WHEEL}" "$RS_DIR" "$RS_MODULE" <<'PY'
import sys, zipfile, os
wheel, dest, module = sys.argv[1:4]
with zipfile.ZipFile(wheel) as z:
    with z.open("pyrealsense2/" + module) as src, open(os.path.join(dest, module), "wb") as dst:
        dst.write(src.read())
PY
        rm -rf "$tmp"
        echo "${RS_MODULE_SHA256}  ${lib}" | sha256sum --check --quiet - || {
            log "SHA-256 mismatch for ${RS_MODULE}; refusing to use it"
            rm -f "$lib"
            exit 1
        }
    fi
    export MANIPULENS_REALSENSE_LIB="$lib"
}

ensure_apt_packages
ensure_rust
ensure_onnxruntime
ensure_realsense
