#!/usr/bin/env bash
# Builds eadreg and runs every test: unit tests in C++17 and C++20, the two
# consumer projects (find_package and add_subdirectory).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/install-deps.sh
jobs="$(nproc)"
build="${EADREG_BUILD_DIR:-$root/build/test}"

cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DEADREG_WERROR=ON
cmake --build "$build" -j "$jobs"
(cd "$build" && ctest --output-on-failure -j "$jobs")

bash scripts/test-consumers.sh "$build"
