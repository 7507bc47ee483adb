#!/usr/bin/env bash
# Installs the Debian packages eadreg needs to build, test, train and compare.
# Non-interactive and idempotent: apt runs only when something is missing.
set -euo pipefail
packages=(
  build-essential cmake git
  libeigen3-dev libnanoflann-dev catch2 libbenchmark-dev libpng-dev
  pybind11-dev python3-dev
  python3-numpy python3-torch libopenblas0-pthread python3-open3d python3-sklearn python3-matplotlib python3-distributed
  clang libclang-rt-14-dev
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi
echo "install-deps: installing ${missing[*]}"
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
