#!/bin/bash
# Builds the libFuzzer targets (clang, with ASan and UBSan) in build-fuzz and
# runs each for N seconds (default 60): the setup parser, the log parser
# (with graph building and the initial guess) and the truth/estimates
# parser. The corpus starts from fuzz/corpus/ and pieces of data/*/ and
# grows in build-fuzz/corpus/ across runs.
#
# usage: scripts/fuzz.sh [seconds] [target...]   (targets: setup log truth)
# Exits non-zero if a target crashes; the input is in build-fuzz/artifacts/.
set -euo pipefail

seconds=${1:-60}
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then targets=(setup log truth); fi
root=$(cd "$(dirname "$0")/.." && pwd)
build=${FGS_FUZZ_BUILD_DIR:-$root/build-fuzz}
jobs=${FGS_JOBS:-2}

"$root/scripts/install_deps.sh" --fuzz
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DFGS_FUZZ=ON \
  -DCMAKE_CXX_COMPILER=clang++ -DFGS_BUILD_TESTS=OFF \
  -DFGS_BUILD_BENCHMARKS=OFF >"$build.cmake.log" 2>&1 ||
  { cat "$build.cmake.log"; exit 1; }
make -C "$build" -j"$jobs" "${targets[@]/%/_fuzzer}" >"$build.make.log" 2>&1 ||
  { tail -50 "$build.make.log"; exit 1; }

# Seeds: the hand-written ones, and data/: every setup, the first rows of
# every log and truth. The first byte of a log or truth input picks the
# target's setup (log: 0 cv, 1 ct) or state dimension (truth: 1 cv, 2 ct).
seed() {
  local target=$1 corpus=$build/corpus/$1
  mkdir -p "$corpus"
  cp "$root"/fuzz/corpus/"$target"/* "$corpus"/
  for d in "$root"/data/*/; do
    local name state
    name=$(basename "$d")
    state=0
    if grep -q '^state: *ct' "$d/setup.yaml" 2>/dev/null; then state=1; fi
    case $target in
      setup) [ -f "$d/setup.yaml" ] && cp "$d/setup.yaml" "$corpus/data_$name.yaml" ;;
      log) [ -f "$d/log.csv" ] &&
        { printf '%s' "$state"; head -n 40 "$d/log.csv"; } >"$corpus/data_$name.csv" ;;
      truth) [ -f "$d/truth.csv" ] &&
        { printf "\\$((state + 1))"; head -n 20 "$d/truth.csv"; } >"$corpus/data_$name.csv" ;;
    esac
  done
  return 0
}

status=0
mkdir -p "$build/artifacts"
for target in "${targets[@]}"; do
  seed "$target"
  echo "== ${target}_fuzzer for ${seconds} s"
  start=$(date +%s)
  if ! "$build/fuzz/${target}_fuzzer" "$build/corpus/$target" \
      -dict="$root/fuzz/$target.dict" -max_total_time="$seconds" \
      -max_len=8192 -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix="$build/artifacts/$target-" \
      >"$build/$target.log" 2>&1; then
    status=1
    echo "${target}_fuzzer FAILED; see $build/$target.log:"
    grep -E "ERROR|SUMMARY|Test unit written" "$build/$target.log" | head -20
  fi
  grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb" "$build/$target.log" || true
  echo "   $(ls "$build/corpus/$target" | wc -l) corpus inputs, $(($(date +%s) - start)) s"
done
exit $status
