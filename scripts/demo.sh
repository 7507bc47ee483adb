#!/usr/bin/env bash
# The main job: builds eadreg and registers a pair end to end, printing the
# transform and its error against ground truth.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/install-deps.sh
build="$root/build/release"
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DEADREG_BUILD_TESTS=OFF -DEADREG_BUILD_BENCHMARKS=OFF > /dev/null
cmake --build "$build" -j "$(nproc)" --target example_demo
"$build/examples/example_demo" "$@"
