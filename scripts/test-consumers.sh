#!/usr/bin/env bash
# Builds and runs the two consumer projects in tests/consumers: one finds an
# installed eadreg with find_package(), the other uses add_subdirectory().
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="$(realpath -m "${1:-$root/build/test}")/consumers"
rm -rf "$work"
mkdir -p "$work"
prefix="$work/prefix"
cmake -S "$root" -B "$work/eadreg" -DEADREG_BUILD_TESTS=OFF -DEADREG_BUILD_EXAMPLES=OFF \
      -DEADREG_BUILD_BENCHMARKS=OFF -DCMAKE_INSTALL_PREFIX="$prefix" > "$work/configure.log"
cmake --install "$work/eadreg" > "$work/install.log"
cmake -S "$root/tests/consumers/find_package" -B "$work/find_package" -DCMAKE_PREFIX_PATH="$prefix" > "$work/fp.log"
cmake --build "$work/find_package" > "$work/fp-build.log"
"$work/find_package/consumer"
cmake -S "$root/tests/consumers/add_subdirectory" -B "$work/add_subdirectory" -DEADREG_SOURCE_DIR="$root" > "$work/as.log"
cmake --build "$work/add_subdirectory" > "$work/as-build.log"
"$work/add_subdirectory/consumer"
echo "consumers: 2 passed, 0 failed"
