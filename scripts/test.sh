#!/usr/bin/env bash
# Builds eadreg and runs every test: unit tests in C++17 and C++20, the two
# consumer projects (find_package and add_subdirectory).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/install-deps.sh
jobs="$(nproc)"
build="${EADREG_BUILD_DIR:-$root/build/test}"

# Benchmarks are built by scripts/bench.sh; warnings are reported here and
# kept at zero by developers with -DEADREG_WERROR=ON (docs/architecture.md).
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DEADREG_BUILD_BENCHMARKS=OFF
cmake --build "$build" -j "$jobs"
(cd "$build" && ctest --output-on-failure -j "$jobs")

bash scripts/test-consumers.sh "$build"
