#!/usr/bin/env bash
# The main job: builds eadreg, simulates an HDL-64E pair in memory, registers
# it end to end with the shipped model (models/eadreg.eadw) and prints the
# transform and its error against the exact ground truth.
# Usage: scripts/demo.sh [SEED]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/install-deps.sh
build="$root/build/release"
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DEADREG_BUILD_TESTS=OFF -DEADREG_BUILD_BENCHMARKS=OFF > /dev/null
cmake --build "$build" -j "$(nproc)" --target example_demo
"$build/examples/example_demo" "$root/models/eadreg.eadw" "${1:-7}"
