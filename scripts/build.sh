#!/usr/bin/env bash
# Configures and builds fgs in Release into build/ (or $FGS_BUILD_DIR).
#   scripts/build.sh                 everything (libraries, programs, tests)
#   scripts/build.sh TARGET...       only those targets and what they need,
#                                    e.g. scripts/build.sh fgs_smooth
# Extra CMake configure options go in $FGS_CMAKE_ARGS.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${FGS_BUILD_DIR:-$root/build}"
# shellcheck disable=SC2086
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release ${FGS_CMAKE_ARGS:-} \
  >/dev/null
if [ $# -gt 0 ]; then
  cmake --build "$build" -j "$(nproc)" --target "$@"
else
  cmake --build "$build" -j "$(nproc)"
fi
