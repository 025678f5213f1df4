#!/usr/bin/env bash
# Side-by-side throughput of `manipulens assess` and the independent Python implementation of
# the same job (scripts/python_assess.py: pyrealsense2 playback + rs.align, onnxruntime, numpy,
# OpenCV, mcap) on the same capture and the same BlazePose model, in one call.
#
#   scripts/bench_python_vs_rust.sh CAPTURE.bag [ROUNDS]      (ROUNDS default 2)
#
# Each round runs both, alternating which goes first, under /usr/bin/time -v:
#   manipulens: target/release/manipulens assess CAPTURE -o OUT --arm right --images jpeg --json
#   python:     .cache/venv-pybench/bin/python scripts/python_assess.py CAPTURE -o OUT
# and prints per run frames, frames/s (frames / process wall time, model load included, for both),
# each tool's own frames/s (model load excluded), CPU ms per frame ((user + sys) / frames, the
# whole process) and peak RSS; then the medians over the rounds and the ratio manipulens/python.
# The last round's two MCAP files are opened with the python mcap reader (messages per topic)
# before they are deleted.
#
# Numbers are only meaningful on an otherwise idle machine: onnxruntime's default threading in
# the Python job (one spinning worker per core) degrades sharply when another process takes a
# core, so each run's record carries the 1-minute load average seen just before it.
#
# The venv .cache/venv-pybench (gitignored) is created on first use with pinned versions. The
# onnxruntime wheel is the same 1.31.1 whose libonnxruntime.so manipulens loads
# (scripts/bootstrap.sh), so both run the same inference engine. Needs a built
# target/release/manipulens; not part of CI.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CAPTURE="${1:?usage: $0 CAPTURE.bag [ROUNDS]}"
ROUNDS="${2:-2}"
BIN="$ROOT/target/release/manipulens"
VENV="$ROOT/.cache/venv-pybench"
PY="$VENV/bin/python"
PINS=(pyrealsense2==2.57.7.10387 numpy==2.2.6 onnxruntime==1.31.1
      opencv-python-headless==4.12.0.88 mcap==1.6.0 mcap-protobuf-support==0.6.0
      foxglove-schemas-protobuf==0.4.0)

[[ -f "$CAPTURE" ]] || { echo "no such capture: $CAPTURE" >&2; exit 2; }
[[ -x "$BIN" ]] || { echo "build first: cargo build --release ($BIN missing)" >&2; exit 2; }
[[ -x /usr/bin/time ]] || { echo "/usr/bin/time is needed (apt-get install time)" >&2; exit 2; }
if ! "$PY" -c "import pyrealsense2, onnxruntime, cv2, mcap, mcap_protobuf, foxglove_schemas_protobuf" 2>/dev/null; then
    echo "creating $VENV ..." >&2
    python3 -m venv "$VENV"
    "$PY" -m pip install --quiet --disable-pip-version-check "${PINS[@]}"
fi

WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

run_one() { # impl round
    local impl="$1" round="$2" out="$WORK/$1_$2.mcap"
    local base="$WORK/$1_$2"
    cut -d' ' -f1 /proc/loadavg >"$base.load"
    if [[ "$impl" == rust ]]; then
        /usr/bin/time -v -o "$base.time" "$BIN" assess "$CAPTURE" -o "$out" --arm right \
            --images jpeg --json >"$base.stdout" 2>"$base.stderr"
    else
        # OpenBLAS tuning variables some machines set are not part of a user's setup.
        /usr/bin/time -v -o "$base.time" env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE \
            "$PY" "$ROOT/scripts/python_assess.py" "$CAPTURE" -o "$out" >"$base.stdout" 2>"$base.stderr"
    fi
    "$PY" - "$impl" "$round" "$base" <<'EOF'
import json, re, sys
impl, rnd, base = sys.argv[1], int(sys.argv[2]), sys.argv[3]
t = open(base + ".time").read()
def field(name):
    return re.search(re.escape(name) + r":\s*(.+)", t).group(1).strip()
el = [float(x) for x in field("Elapsed (wall clock) time (h:mm:ss or m:ss)").split(":")]
wall = sum(v * 60 ** i for i, v in enumerate(reversed(el)))
cpu = float(field("User time (seconds)")) + float(field("System time (seconds)"))
rss = int(field("Maximum resident set size (kbytes)")) / 1024
out = open(base + ".stdout").read()
s = json.loads(out[out.index("{"):])
if impl == "rust":
    frames = s["frames_in"] - s["status_counts"].get("skipped", 0)
    own_fps = s["fps"]
else:
    frames = s["frames"]
    own_fps = s["fps"]
rec = {"impl": impl, "round": rnd, "frames": frames, "wall_s": round(wall, 2),
       "fps": round(frames / wall, 2), "own_fps": round(own_fps, 2), "cpu_s": round(cpu, 2),
       "cpu_ms_per_frame": round(1000 * cpu / frames, 2), "peak_rss_mb": round(rss, 1),
       "load_before": float(open(base + ".load").read())}
print(json.dumps(rec))
EOF
}

echo "capture: $CAPTURE; rounds: $ROUNDS; $(nproc) cores; load average: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "manipulens: $("$BIN" --version 2>/dev/null || echo "$BIN"); python: $("$PY" -c 'import onnxruntime, cv2, numpy; print("onnxruntime", onnxruntime.__version__, "opencv", cv2.__version__, "numpy", numpy.__version__)')"
RESULTS="$WORK/results.jsonl"
for ((r = 1; r <= ROUNDS; r++)); do
    if ((r % 2)); then order=(rust python); else order=(python rust); fi
    for impl in "${order[@]}"; do
        run_one "$impl" "$r" | tee -a "$RESULTS"
        if ((r < ROUNDS)); then rm -f "$WORK/${impl}_$r.mcap"; fi
    done
done

"$PY" - "$RESULTS" "$WORK" "$ROUNDS" <<'EOF'
import json, statistics, sys
from collections import Counter
from mcap.reader import make_reader
rows = [json.loads(l) for l in open(sys.argv[1])]
work, last = sys.argv[2], int(sys.argv[3])
med = {}
for impl in ("rust", "python"):
    rs = [r for r in rows if r["impl"] == impl]
    med[impl] = {k: round(statistics.median(r[k] for r in rs), 2)
                 for k in ("frames", "fps", "own_fps", "cpu_ms_per_frame", "peak_rss_mb")}
for impl, name in (("rust", "manipulens"), ("python", "python")):
    m = med[impl]
    print(f"{name:10s} median of {sum(r['impl'] == impl for r in rows)}: {m['frames']:.0f} frames, "
          f"{m['fps']:.2f} frames/s ({m['own_fps']:.2f} own, model load excluded), "
          f"{m['cpu_ms_per_frame']:.1f} CPU ms/frame, peak RSS {m['peak_rss_mb']:.0f} MB")
ratio = med["rust"]["fps"] / med["python"]["fps"]
print(f"ratio manipulens/python: {ratio:.2f}x frames/s (own: {med['rust']['own_fps'] / med['python']['own_fps']:.2f}x), "
      f"{med['python']['cpu_ms_per_frame'] / med['rust']['cpu_ms_per_frame']:.2f}x less CPU per frame")
for impl in ("rust", "python"):
    with open(f"{work}/{impl}_{last}.mcap", "rb") as f:  # decodes every message
        c = Counter(ch.topic for _, ch, _ in make_reader(f).iter_messages())
    print(f"{impl} MCAP topics: {dict(sorted(c.items()))}")
print(json.dumps({"ratio_fps": round(ratio, 3), "rust": med["rust"], "python": med["python"]}))
EOF
