#!/bin/sh
# The Plaza2 real-data pipeline (docs/plaza2.md, Results):
#   1. convert the data set (tools/plaza_to_fgs.py),
#   2. calibrate on it with its truth's positions (fgs_calibrate
#      --truths=truth.csv, t,x1,x2: the truth's heading is the vehicle's,
#      not the direction of travel the ct model's heading is, and held to
#      it the solver fakes a wheel scale; see docs/plaza2.md), once with
#      every bias and scale setup.yaml asks for, once without the wheel's
#      scale,
#   3. smooth the log (fgs_smooth): uncalibrated (setup_nominal.yaml), with
#      each calibration, and with biases and scales estimated jointly
#      (setup.yaml),
#   4. compare each with the truth (fgs_evaluate against truth_pose.csv,
#      t,x1,x2,x4: the position RMSE, and a heading error that includes the
#      side slip; the whole output in evaluate_NAME.txt) and with dead
#      reckoning (tools/dead_reckoning.py).
#
# usage: tools/plaza_pipeline.sh [INPUT_DIR [WORK_DIR [BUILD_DIR]]]
#   INPUT_DIR  a Plaza-shaped folder (default data/plaza2 in the repository)
#   WORK_DIR   where the outputs go (default a fresh folder from mktemp -d,
#              printed)
#   BUILD_DIR  the build tree with the programs (default build)
# FGS_PIPELINE_QUICK=1 runs only the uncalibrated and the calibrated smoothing
# (the ctest). Prints a table, and one line `rmse NAME METRES` per run,
# writes the results table as markdown to WORK_DIR/results.md, and
# writes what the calibration found to WORK_DIR/calibration.md.
# FGS_PIPELINE_DOCS=docs/plaza2.md also puts each table into that file,
# between its lines `<!-- plaza_pipeline NAME: begin -->` and
# `<!-- plaza_pipeline NAME: end -->`, NAME results or calibration
# (docs/plaza2.md quotes the generated tables; tests/plaza_pipeline_test.cc
# checks that the quotes are current).
set -eu

ROOT=$(cd "$(dirname "$0")/.." && pwd)
IN=${1:-$ROOT/data/plaza2}
WORK=${2:-$(mktemp -d "${TMPDIR:-/tmp}/fgs_plaza2.XXXXXX")}
BUILD=${3:-$ROOT/build}
QUICK=${FGS_PIPELINE_QUICK:-0}
PY=/usr/bin/python3
mkdir -p "$WORK"

rmse() {  # NAME -> position RMSE of estimates_NAME.csv against the truth
  "$BUILD/fgs_evaluate" --estimates="$WORK/estimates_$1.csv" \
    --truth="$WORK/truth_pose.csv" >"$WORK/evaluate_$1.txt"
  sed -n 's/^position_rmse //p' "$WORK/evaluate_$1.txt"
}

converged() {  # program output -> "converged" or "NOT converged"
  if grep -q "NOT converged" "$1"; then echo "NOT converged"; else echo "converged"; fi
}

smooth() {  # NAME SETUP
  "$BUILD/fgs_smooth" --setup="$2" --log="$WORK/log.csv" \
    --out="$WORK/estimates_$1.csv" --biases_out="$WORK/biases_$1.csv" \
    --allow_unconverged >"$WORK/smooth_$1.txt" 2>&1
  echo "$1 $(rmse "$1") $(converged "$WORK/smooth_$1.txt")" \
    >>"$WORK/results.txt"
}

describe() {  # NAME -> the table's first column
  case $1 in
    uncalibrated) echo 'fgs_smooth, uncalibrated (`setup_nominal.yaml`)' ;;
    calibrated) echo 'fgs_smooth with the fgs_calibrate calibration (`calibrated.yaml`)' ;;
    calibrated_no_wheel_scale) echo 'the same, calibration without the wheel scale' ;;
    joint) echo 'fgs_smooth, biases and scales estimated jointly (`setup.yaml`)' ;;
    *) echo "$1" ;;
  esac
}

calibrate() {  # NAME SETUP
  "$BUILD/fgs_calibrate" --setup="$2" --logs="$WORK/log.csv" \
    --truths="$WORK/truth.csv" --out="$WORK/$1.yaml" --allow_unconverged \
    >"$WORK/calibrate_$1.txt" 2>"$WORK/calibrate_$1.log"
}

echo "plaza pipeline: $IN -> $WORK"
"$PY" "$ROOT/tools/plaza_to_fgs.py" "$IN" "$WORK" >"$WORK/convert.txt"
: >"$WORK/results.txt"

calibrate calibrated "$WORK/setup.yaml"
smooth uncalibrated "$WORK/setup_nominal.yaml"
smooth calibrated "$WORK/calibrated.yaml"
if [ "$QUICK" != 1 ]; then
  # setup.yaml without the wheel's scale entry.
  sed '/^  wheel:/,/^  [a-z]/{/^    scale:/d}' "$WORK/setup.yaml" \
    >"$WORK/setup_no_wheel_scale.yaml"
  calibrate calibrated_no_wheel_scale "$WORK/setup_no_wheel_scale.yaml"
  smooth calibrated_no_wheel_scale "$WORK/calibrated_no_wheel_scale.yaml"
  smooth joint "$WORK/setup.yaml"
fi
DR=$("$PY" "$ROOT/tools/dead_reckoning.py" "$IN" | sed -n 's/^dead_reckoning_rmse //p')

echo
echo "calibration (fgs_calibrate with the truth's positions, setup.yaml):"
sed 's/^/  /' "$WORK/calibrate_calibrated.txt"
# glog's held-back warnings (lines "W<date> <time> <thread> <file:line>] ...").
grep -h '^W' "$WORK/calibrate_calibrated.log" | sed 's/^[^]]*\] /  warning: /' || true
if [ "$QUICK" != 1 ]; then
  echo "calibration without the wheel scale:"
  sed 's/^/  /' "$WORK/calibrate_calibrated_no_wheel_scale.txt"
fi
echo
printf '%-28s %10s\n' "run" "position RMSE (m)"
printf '%-28s %10.3f\n' "dead reckoning (raw)" "$DR"
while read -r name value state; do
  printf '%-28s %10.3f  %s\n' "$name" "$value" "$state"
done <"$WORK/results.txt"
echo
echo "rmse dead_reckoning $DR"
while read -r name value state; do echo "rmse $name $value"; done <"$WORK/results.txt"

# The markdown table: one row per run, from the programs' own outputs.
{
  echo '| run | position RMSE (m) | heading RMSE (rad) | NEES (3 dof) | solver |'
  echo '|---|---|---|---|---|'
  printf '| dead reckoning, raw odometry | %.2f | | | |\n' "$DR"
  while read -r name value state; do
    heading=$(sed -n 's/^heading_rmse //p' "$WORK/evaluate_$name.txt")
    nees=$(sed -n 's/^nees \([^ ]*\).*/\1/p' "$WORK/evaluate_$name.txt")
    iterations=$(sed -n 's/^smoothed .* in \([0-9]*\) iterations.*/\1/p' \
      "$WORK/smooth_$name.txt")
    printf '| %s | %.2f | %.3f | %.2f | %s, %s iterations |\n' \
      "$(describe "$name")" "$value" "$heading" "$nees" "$state" "$iterations"
  done <"$WORK/results.txt"
} >"$WORK/results.md"

# The calibration found, from fgs_calibrate's own lines
# "sensor 'NAME' bias|scale: VALUE +- STD (prior std PRIOR)".
{
  echo '| parameter | fgs_calibrate with the truth | prior std | from its prior |'
  echo '|---|---|---|---|'
  sed -n "s/^  sensor '\([^']*\)' \([a-z]*\): \(.*\) +- \([^ ]*\) (prior std \([^)]*\))$/\1 \2 \3 \4 \5/p" \
    "$WORK/calibrate_calibrated.txt" |
    while read -r sensor kind value std prior; do
      printf '| `%s` %s | %s +- %s | %s | %.1f prior std |\n' "$sensor" "$kind" \
        "$value" "$std" "$prior" "$(echo "$value $prior" |
          awk '{ v = $1 / $2; print v < 0 ? -v : v }')"
    done
} >"$WORK/calibration.md"
echo "results tables: $WORK/results.md, $WORK/calibration.md"

quote() {  # NAME FILE: FILE between the docs' NAME markers
  begin="<!-- plaza_pipeline $1: begin -->"
  end="<!-- plaza_pipeline $1: end -->"
  grep -qx "$begin" "$FGS_PIPELINE_DOCS" && grep -qx "$end" "$FGS_PIPELINE_DOCS" ||
    { echo "plaza_pipeline: $FGS_PIPELINE_DOCS has no '$begin' and '$end' lines" >&2; exit 1; }
  tmp=$(mktemp "$FGS_PIPELINE_DOCS.XXXXXX")
  awk -v begin="$begin" -v end="$end" -v table="$2" '
    $0 == begin { print; while ((getline line < table) > 0) print line; skip = 1; next }
    $0 == end { skip = 0 }
    !skip { print }' "$FGS_PIPELINE_DOCS" >"$tmp"
  mv "$tmp" "$FGS_PIPELINE_DOCS"
}
if [ -n "${FGS_PIPELINE_DOCS:-}" ]; then
  quote results "$WORK/results.md"
  quote calibration "$WORK/calibration.md"
  echo "updated the tables in $FGS_PIPELINE_DOCS"
fi
