#!/bin/sh
# Makes data/radar_gated from data/radar: the same setup with `gate: 0.999`
# on the gnss sensor, and the same log with 8 of its gnss rows (lines 37,
# 148, ..., 814: every 111th line from 37) moved 40 m east. The README's
# gating example runs on it.
set -eu
ROOT=$(cd "$(dirname "$0")/.." && pwd)
IN=$ROOT/data/radar
OUT=$ROOT/data/radar_gated
mkdir -p "$OUT"
sed 's/^    bias: {model: constant, prior_std: \[5, 5\]}$/&\n    gate: 0.999/' \
  "$IN/setup.yaml" >"$OUT/setup.yaml"
grep -q 'gate: 0.999' "$OUT/setup.yaml"
awk -F, 'BEGIN { OFS = "," }
  NR >= 37 && (NR - 37) % 111 == 0 && $2 == "gnss" { $3 = sprintf("%.17g", $3 + 40) }
  { print }' "$IN/log.csv" >"$OUT/log.csv"
cp "$IN/truth.csv" "$OUT/truth.csv"
