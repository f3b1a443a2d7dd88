#!/usr/bin/env bash
# The main job on the bundled data: installs what is missing, builds, smooths
# the example log data/radar (cv + radar + biased gnss) and prints the
# position RMSE against its truth. It builds only the two programs it runs;
# scripts/test.sh builds the rest.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
"$root/scripts/install_deps.sh"
"$root/scripts/build.sh" fgs_smooth fgs_evaluate  # only what the demo runs
build="${FGS_BUILD_DIR:-$root/build}"
out="$(mktemp -d)"
scenario="$root/data/radar"
"$build/fgs_smooth" --setup="$scenario/setup.yaml" --log="$scenario/log.csv" \
  --out="$out/estimates.csv" --biases_out="$out/biases.csv"
"$build/fgs_evaluate" --estimates="$out/estimates.csv" --truth="$scenario/truth.csv"
echo "estimates in $out"
