#!/usr/bin/env bash
# Regenerates the example logs and truths data/<scenario>/{log,truth}.csv with
# the built fgs_simulate, from each data/<scenario>/setup.yaml, with fixed
# seeds and durations (each file stays well under 1 MB).
#
# usage: tools/make_data.sh [build_dir]     (default: build/, or $FGS_BUILD_DIR)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-${FGS_BUILD_DIR:-$root/build}}"
simulate="$build/fgs_simulate"
if [ ! -x "$simulate" ]; then
  echo "make_data: $simulate not found; build first (scripts/build.sh)" >&2
  exit 1
fi

# scenario  duration (s)  seed
scenarios=(
  "gnss     300 1"
  "radar    300 2"
  "turn     300 3"
  "beacons  300 4"
)
for entry in "${scenarios[@]}"; do
  read -r name duration seed <<<"$entry"
  dir="$root/data/$name"
  echo "== $name (duration $duration s, seed $seed)"
  "$simulate" --setup="$dir/setup.yaml" --duration="$duration" --seed="$seed" \
    --log="$dir/log.csv" --truth="$dir/truth.csv"
done
