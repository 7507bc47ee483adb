#!/usr/bin/env bash
# The PCL adapter (include/eadreg/adapters/pcl.hpp) against Debian's PCL:
# installs libpcl-dev if missing, installs eadreg's headers into a scratch
# prefix and builds and runs tests/consumers/pcl (one translation unit).
# Usage: bash scripts/test-pcl.sh [BUILD_DIR]   (default build/pcl)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="$(realpath -m "${1:-$root/build/pcl}")"
if ! dpkg-query -W -f='${Status}' libpcl-dev 2>/dev/null | grep -q "install ok installed"; then
  echo "test-pcl: installing libpcl-dev"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends libpcl-dev
fi
rm -rf "$work/eadreg" "$work/prefix"
mkdir -p "$work"
cmake -S "$root" -B "$work/eadreg" -DEADREG_BUILD_TESTS=OFF -DEADREG_BUILD_EXAMPLES=OFF \
      -DEADREG_BUILD_BENCHMARKS=OFF -DEADREG_BUILD_PYTHON=OFF -DCMAKE_INSTALL_PREFIX="$work/prefix" > "$work/configure.log"
cmake --install "$work/eadreg" > "$work/install.log"
cmake -S "$root/tests/consumers/pcl" -B "$work/consumer" -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_PREFIX_PATH="$work/prefix" > "$work/consumer-configure.log"
cmake --build "$work/consumer" > "$work/consumer-build.log" || { cat "$work/consumer-build.log"; exit 1; }
"$work/consumer/consumer_pcl"
