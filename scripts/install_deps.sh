#!/usr/bin/env bash
# Installs the Debian 12 packages fgs needs to build, test and plot.
# Safe to run repeatedly: it only calls apt-get when something is missing.
#
# usage: scripts/install_deps.sh [--fuzz]
#   --fuzz  also clang and its libFuzzer runtime (for scripts/fuzz.sh)
set -euo pipefail

packages=(
  build-essential cmake pkg-config
  libceres-dev libeigen3-dev libsuitesparse-dev
  libgoogle-glog-dev libgflags-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libyaml-cpp-dev
  python3 python3-matplotlib python3-numpy time
  libopenmpi-dev openmpi-bin
)
case "${1:-}" in
  "") ;;
  --fuzz) packages+=(clang libclang-rt-dev) ;;
  *) echo "install_deps: unknown argument '$1' (usage: install_deps.sh [--fuzz])" >&2
     exit 2 ;;
esac

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install_deps: installing ${missing[*]}"
sudo_cmd=""
if [ "$(id -u)" -ne 0 ]; then sudo_cmd="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$sudo_cmd apt-get update -qq
$sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}"
