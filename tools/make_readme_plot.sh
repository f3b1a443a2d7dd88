#!/bin/sh
# Regenerates docs/images/plaza2_trajectory.png (640x480 px): the Plaza2
# real-data run, smoothed with its calibration, against the ground truth,
# with the four beacons and 2-sigma ellipses.
#
# The steps are those of tools/plaza_pipeline.sh (docs/plaza2.md), in a
# fresh folder from mktemp -d that is removed at the end:
#   1. tools/plaza_to_fgs.py converts data/plaza2,
#   2. fgs_calibrate calibrates setup.yaml against the truth's positions,
#   3. fgs_smooth smooths the log with calibrated.yaml,
#   4. tools/plot_fgs.py draws the trajectory (8x6 in at 80 dpi) against
#      truth_pose.csv.
#
# usage: tools/make_readme_plot.sh [BUILD_DIR]
#   BUILD_DIR  the build tree with the programs (default build)
set -eu

ROOT=$(cd "$(dirname "$0")/.." && pwd)
BUILD=${1:-$ROOT/build}
PY=/usr/bin/python3
OUT=$ROOT/docs/images/plaza2_trajectory.png
for p in fgs_calibrate fgs_smooth; do
  if [ ! -x "$BUILD/$p" ]; then
    echo "make_readme_plot: $BUILD/$p not found (build first, or give BUILD_DIR)" >&2
    exit 1
  fi
done
WORK=$(mktemp -d "${TMPDIR:-/tmp}/fgs_readme_plot.XXXXXX")
trap 'rm -rf "$WORK"' EXIT

step() {  # NAME COMMAND...: runs it, its output in WORK/NAME.txt, shown on failure
  name=$1
  shift
  if ! "$@" >"$WORK/$name.txt" 2>&1; then
    echo "make_readme_plot: $name failed:" >&2
    sed 's/^/  /' "$WORK/$name.txt" >&2
    exit 1
  fi
}

echo "make_readme_plot: converting, calibrating and smoothing data/plaza2 in $WORK"
step convert "$PY" "$ROOT/tools/plaza_to_fgs.py" "$ROOT/data/plaza2" "$WORK"
step calibrate "$BUILD/fgs_calibrate" --setup="$WORK/setup.yaml" \
  --logs="$WORK/log.csv" --truths="$WORK/truth.csv" \
  --out="$WORK/calibrated.yaml" --allow_unconverged
step smooth "$BUILD/fgs_smooth" --setup="$WORK/calibrated.yaml" \
  --log="$WORK/log.csv" --out="$WORK/estimates.csv" --allow_unconverged --quiet
grep -q "NOT converged" "$WORK/smooth.txt" &&
  echo "make_readme_plot: warning: the smoother did not converge" >&2
step plot "$PY" "$ROOT/tools/plot_fgs.py" --setup="$WORK/calibrated.yaml" \
  --estimates="$WORK/estimates.csv" --truth="$WORK/truth_pose.csv" \
  --only=trajectory --dpi=80 --out_dir="$WORK/plots"

mkdir -p "$(dirname "$OUT")"
cp "$WORK/plots/trajectory.png" "$OUT.tmp"
mv "$OUT.tmp" "$OUT"
echo "make_readme_plot: wrote $OUT"
