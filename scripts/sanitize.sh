#!/bin/bash
# Builds the test suite with AddressSanitizer and UndefinedBehaviorSanitizer
# (-DFGS_SANITIZE=ON: every library, program and test) in build-asan and
# runs it with CTest, except the slow Monte-Carlo tests. The tests run the
# programs, so those are checked too.
#
# usage: scripts/sanitize.sh [ctest arguments...]   (e.g. -R BadInput)
# Exits non-zero if the build fails or a test fails (a sanitizer report
# fails its test: the report aborts the program).
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
build=${FGS_ASAN_BUILD_DIR:-$root/build-asan}
jobs=${FGS_JOBS:-$(nproc)}

"$root/scripts/install_deps.sh"
# -O1 with line tables (-g1): half the compile time of -O2 -g, fast enough
# for the suite, line numbers in the reports. No NDEBUG: Eigen's bounds
# assertions and glog's DCHECKs are on too.
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
  -DFGS_SANITIZE=ON -DFGS_BUILD_BENCHMARKS=OFF >"$build.cmake.log" 2>&1 ||
  { cat "$build.cmake.log"; exit 1; }
make -C "$build" -j"$jobs" >"$build.make.log" 2>&1 ||
  { grep -E "error|Error" "$build.make.log" | head -40; exit 1; }

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:detect_stack_use_after_return=1:check_initialization_order=1:strict_init_order=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
cd "$build"
# The Monte-Carlo tests (label slow) ran once in the main suite.
ctest --output-on-failure -j "$jobs" -LE slow "$@"
