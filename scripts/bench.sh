#!/usr/bin/env bash
# Builds every Google Benchmark program (bench/bench_*.cpp) and runs them with
# 5 repetitions, writing medians to build/bench/results/*.json.
# Usage: scripts/bench.sh [FILTER]   (a --benchmark_filter regex)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/install-deps.sh
build="$root/build/bench"
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DEADREG_BUILD_TESTS=OFF -DEADREG_BUILD_EXAMPLES=OFF > /dev/null
cmake --build "$build" -j "$(nproc)"
mkdir -p "$build/results"
for program in "$build"/bench/bench_*; do
  [ -x "$program" ] || continue
  name="$(basename "$program")"
  "$program" --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
    --benchmark_filter="${1:-.}" --benchmark_out="$build/results/$name.json" --benchmark_out_format=json
done
