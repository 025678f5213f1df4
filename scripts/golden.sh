#!/usr/bin/env bash
# Golden outputs of a manipulens binary, for proving that a refactor changes no output.
#
#   scripts/golden.sh BIN OUTDIR
#   scripts/compare_outputs.py OUTDIR_A OUTDIR_B
#
# Runs BIN over a fixed set of jobs from the repository root (inputs by the same relative paths
# every time), writing everything under the FIXED folder $WORK (wiped first), so that paths the
# outputs embed (e.g. the MCAP metadata's input/output paths) are the same for any BIN; then moves
# the result to OUTDIR (wiped first). Every job leaves NAME.stdout, NAME.stderr (not compared) and
# NAME.rc (exit code); a failing job is recorded, not fatal.
# Needs ORT_DYLIB_PATH (defaults to the repo's .cache/onnxruntime/libonnxruntime.so).
set -euo pipefail

if [[ $# -ne 2 ]]; then
  echo "usage: $0 BIN OUTDIR" >&2
  exit 2
fi
BIN=$(realpath "$1")
OUTDIR=$(realpath -m "$2")
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
WORK=/tmp/manipulens-golden-work
[[ -x "$BIN" ]] || { echo "not an executable: $BIN" >&2; exit 2; }
case "$OUTDIR" in
  / | "$ROOT" | "$ROOT"/* | "$WORK" | "$WORK"/*) echo "refusing OUTDIR=$OUTDIR" >&2; exit 2 ;;
esac
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$ROOT/.cache/onnxruntime/libonnxruntime.so}
export RUST_LOG=${RUST_LOG:-info}
cd "$ROOT"

rm -rf "$WORK"
mkdir -p "$WORK"/{assess,inspect,report,synth,experiment,pose,help}
start=$SECONDS

# job DIR/NAME ARGS...: runs BIN ARGS with stdout/stderr/rc saved as $WORK/DIR/NAME.*
job() {
  local name=$1; shift
  local t0=$SECONDS rc=0
  "$BIN" "$@" >"$WORK/$name.stdout" 2>"$WORK/$name.stderr" || rc=$?
  echo "$rc" >"$WORK/$name.rc"
  printf '%-48s rc=%-3s %4ss\n' "$name" "$rc" "$((SECONDS - t0))" >&2
}

SAMPLE=fixtures/sample/dev_D1_c2_h369.bag
# The developer mannequin captures live beside the checkout (../shared); a clone without them
# runs the other jobs.
shopt -s nullglob
MANNEQUIN=(../shared/fixtures/mannequin/*.bag)
shopt -u nullglob
REALSENSE=(fixtures/realsense/*.bag fixtures/realsense/dev_D1_c2_h369_first15.db3)
stem() { local b; b=$(basename "$1"); echo "${b%.*}"; }

# --- help / version text
job help/version --version
job help/main --help
for c in assess inspect pose simulate experiment report synth; do job "help/$c" "$c" --help; done

# --- assess: the sample with several option sets
A=$WORK/assess
job assess/sample assess "$SAMPLE" -o "$A/sample.mcap" --json
job assess/sample_both assess "$SAMPLE" --arm both -o "$A/sample_both.mcap" --json
job assess/sample_range assess "$SAMPLE" --arm both --frames 200:210 -o "$A/sample_range.mcap"
job assess/sample_opts assess "$SAMPLE" --model full --hours 3,6,9,12 --direction 1,0,0 \
  --images raw --depth-image aligned --lengths frame --frames 0:40 -o "$A/sample_opts.mcap"
job assess/sample_smooth assess "$SAMPLE" --smooth --frames 0:60 -o "$A/sample_smooth.mcap"
job assess/sample_nocs assess "$SAMPLE" --no-crash-safe --images none -o "$A/sample_nocs.mcap"

# --- assess: every mannequin capture (both arms), every RealSense fixture (defaults)
for f in "${MANNEQUIN[@]}"; do
  n=mannequin_$(stem "$f")
  job "assess/$n" assess "$f" --arm both -o "$A/$n.mcap" --json
done
for f in "${REALSENSE[@]}"; do
  n=realsense_$(stem "$f")
  job "assess/$n" assess "$f" -o "$A/$n.mcap" --json
done

# --- report
job report/both report "$A/sample_both.mcap" -o "$WORK/report/both" --csv
job report/compare report --compare "$A/sample.mcap" "$A/sample_both.mcap" -o "$WORK/report/compare"

# --- synth (+ assess of one synthesised capture)
S=$WORK/synth
job synth/synth_c2 synth -o "$S/synth_c2.bag" --config 2 --hours 3,9 --frames 16 --width 320 \
  --height 240 --noise realsense --tilt 8 --seed 7
job synth/synth_c1 synth -o "$S/synth_c1.bag" --config 1 --ik full --hours 6 --frames 12 \
  --width 424 --height 240 --no-compression --seed 8
job assess/synth_c2_both assess "$S/synth_c2.bag" --arm both -o "$A/synth_c2_both.mcap"

# --- inspect (text and JSON) of every capture
for f in "$SAMPLE" "${MANNEQUIN[@]}" "${REALSENSE[@]}" "$S/synth_c2.bag" "$S/synth_c1.bag"; do
  case "$f" in
    "$SAMPLE") n=sample ;;
    ../shared/*) n=mannequin_$(stem "$f") ;;
    fixtures/realsense/*) n=realsense_$(stem "$f") ;;
    *) n=$(stem "$f") ;;
  esac
  job "inspect/$n" inspect "$f"
  job "inspect/${n}_json" inspect "$f" --json
done

# --- experiment on the sample's ground truth (fixtures/sample/dev_D1_c2_h369.gt.json)
job experiment/experiment experiment --capture "$SAMPLE" -o "$WORK/experiment/out" --repeats 1 \
  --noise-px 0,1

# --- pose on the photos
job pose/photos pose fixtures/photos -o "$WORK/pose/photos"

rm -rf "$OUTDIR"
mkdir -p "$(dirname "$OUTDIR")"
mv "$WORK" "$OUTDIR"
echo "golden: $(find "$OUTDIR" -type f | wc -l) files in $OUTDIR, $((SECONDS - start)) s" >&2
