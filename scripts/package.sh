#!/usr/bin/env bash
# Builds the Debian package: bash scripts/package.sh [BUILD_DIR]
# (default build/pkg). Prints the path of the .deb it wrote.
# The build is configured for /usr, where the CLI looks for its model
# (EADREG_INSTALLED_MODEL); unpacked elsewhere, point EADREG_MODEL at
# DIR/usr/share/eadreg/eadreg.eadw (docs/install.md).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$(realpath -m "${1:-$root/build/pkg}")"
mkdir -p "$build"
# Portable programs (no -march=native); the module where Debian puts extensions;
# `cpack` installs what these targets built and builds nothing else.
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX=/usr \
      -DEADREG_BUILD_TESTS=OFF -DEADREG_BUILD_BENCHMARKS=OFF -DEADREG_NATIVE=OFF \
      -DEADREG_PYTHON_INSTALL_DIR=lib/python3/dist-packages -DCMAKE_SKIP_INSTALL_ALL_DEPENDENCY=ON > "$build/configure.log"
cmake --build "$build" -j "$(nproc)" --target eadreg_cli eadreg-sim eadreg_python
(cd "$build" && cpack -G DEB > cpack.log)
ls "$build"/eadreg_*.deb
