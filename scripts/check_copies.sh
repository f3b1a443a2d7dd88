#!/usr/bin/env bash
# Checks that the repository's copies of the shared checks and data are still
# byte-identical to their originals in the shared folder (../shared beside the
# repository root), so that a clone without that folder tests the same bytes:
#
#   shared/checks/linear_rts           -> tests/data/linear_rts
#   shared/checks/hard                 -> tests/data/hard
#   shared/checks/compare_estimates.py -> tests/data/compare_estimates.py
#   shared/data/plaza2                 -> data/plaza2   (data/plaza2/SOURCE.md
#                                         is the repository's own, not a copy)
#
# Every file of an original is compared with its copy (cmp); a file present in
# only one of the two is reported as well. Without the shared folder the
# check is skipped (one line, exit 0).
#
# usage: scripts/check_copies.sh [SHARED_DIR]   (default: ROOT/../shared)
# Exits 1, naming each mismatch, if any copy differs from its original.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
shared=${1:-$root/../shared}
if [ ! -d "$shared" ]; then
  echo "check_copies: $shared not found; the copies were not checked (skipped)"
  exit 0
fi
shared=$(cd "$shared" && pwd)

# original (under the shared folder)   copy (under the repository root)
copies=(
  "checks/linear_rts           tests/data/linear_rts"
  "checks/hard                 tests/data/hard"
  "checks/compare_estimates.py tests/data/compare_estimates.py"
  "data/plaza2                 data/plaza2"
)
# Files of a copy that are the repository's own, not part of the copy.
own=(data/plaza2/SOURCE.md)

is_own() {
  local f
  for f in "${own[@]}"; do [ "$1" = "$f" ] && return 0; done
  return 1
}

# The files under a folder, as paths relative to it, sorted.
list() { (cd "$1" && find . \( -type f -o -type l \) -print | sed 's|^\./||' | LC_ALL=C sort); }

bad=0
checked=0
mismatch() { echo "check_copies: MISMATCH: $*"; bad=$((bad + 1)); }

for entry in "${copies[@]}"; do
  read -r from to <<<"$entry"
  orig=$shared/$from
  copy=$root/$to
  if [ ! -e "$orig" ]; then
    mismatch "$to: the original $orig is missing"
    continue
  fi
  if [ ! -e "$copy" ]; then
    mismatch "$to: the copy is missing (original $orig)"
    continue
  fi
  if [ -f "$orig" ]; then
    if [ ! -f "$copy" ]; then
      mismatch "$to: not a file (original $orig is one)"
    elif ! cmp -s "$orig" "$copy"; then
      mismatch "$to differs from $orig"
    fi
    checked=$((checked + 1))
    continue
  fi
  if [ ! -d "$copy" ]; then
    mismatch "$to: not a folder (original $orig is one)"
    continue
  fi
  while IFS= read -r f; do
    if [ ! -e "$copy/$f" ]; then
      mismatch "$to/$f is missing (only in $orig)"
    elif ! cmp -s "$orig/$f" "$copy/$f"; then
      mismatch "$to/$f differs from $orig/$f"
    fi
    checked=$((checked + 1))
  done < <(list "$orig")
  while IFS= read -r f; do
    is_own "$to/$f" && continue
    [ -e "$orig/$f" ] || mismatch "$to/$f is not in the original $orig"
  done < <(list "$copy")
done

if [ "$bad" -ne 0 ]; then
  echo "check_copies: $bad mismatch(es) between the copies and $shared"
  exit 1
fi
echo "check_copies: $checked files identical to their originals in $shared"
