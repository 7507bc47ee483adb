#!/usr/bin/env bash
# Builds every libFuzzer target in fuzz/ with Debian's clang++ (ASan + UBSan)
# into build/fuzz and runs each for the given number of seconds (default 60),
# starting from the committed seeds in fuzz/corpus/<target>/. Fails on the
# first crash, leak, sanitizer report, timeout or out-of-memory; the input
# that caused it is left in build/fuzz/artifacts/.
#
#   scripts/fuzz.sh [seconds] [target ...]      e.g. scripts/fuzz.sh 60 pcd ply
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
seconds="${1:-60}"
shift || true
case "$seconds" in ''|*[!0-9]*) echo "fuzz.sh: seconds must be a whole number, got '$seconds'" >&2; exit 2 ;; esac

cxx="${EADREG_FUZZ_CXX:-}"
if [ -z "$cxx" ]; then
  for c in clang++ clang++-14 clang++-15 clang++-16; do
    if command -v "$c" >/dev/null 2>&1; then cxx="$c"; break; fi
  done
fi
[ -n "$cxx" ] || { echo "fuzz.sh: clang++ not found (Debian: apt-get install clang libclang-rt-14-dev)" >&2; exit 1; }

out="$root/build/fuzz"
mkdir -p "$out/bin" "$out/work" "$out/artifacts"
eigen_inc="$(pkg-config --cflags-only-I eigen3 2>/dev/null || echo -I/usr/include/eigen3)"
flags=(-std=c++17 -g -O1 -fno-omit-frame-pointer -fsanitize=fuzzer,address,undefined
       -fno-sanitize-recover=undefined -Wall -Wextra -Wpedantic -I"$root/include" $eigen_inc)

# Every fuzz/fuzz_<name>.cpp is a target; -max_len per target (bytes) bounds
# the inputs to what exercises the parsers without slowing them down.
declare -A max_len=([kitti_bin]=1024 [ply]=4096 [pcd]=4096 [pair_list]=4096 [calib]=2048 [poses]=4096 [weights]=8192)
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for src in fuzz/fuzz_*.cpp; do n="$(basename "$src" .cpp)"; targets+=("${n#fuzz_}"); done
fi

for t in "${targets[@]}"; do
  [ -f "fuzz/fuzz_$t.cpp" ] || { echo "fuzz.sh: no target fuzz/fuzz_$t.cpp" >&2; exit 2; }
  echo "== build fuzz_$t"
  "$cxx" "${flags[@]}" "fuzz/fuzz_$t.cpp" -o "$out/bin/fuzz_$t"
done

# The targets run nproc at a time (each libFuzzer process is single-threaded).
# Runs in a background subshell; exec makes its pid the fuzzer's, so kill reaches it.
run_target() {
  local t="$1" work="$out/work/$1"  # new inputs go to work, never into the committed seeds
  mkdir -p "$work"
  local seeds="fuzz/corpus/$t"
  [ -d "$seeds" ] || seeds=""
  exec "$out/bin/fuzz_$t" -max_total_time="$seconds" -max_len="${max_len[$t]:-4096}" -timeout=10 \
    -rss_limit_mb=2048 -malloc_limit_mb=256 -print_final_stats=1 \
    -artifact_prefix="$out/artifacts/$t-" "$work" $seeds > "$out/fuzz_$t.log" 2>&1
}
report() {
  echo "== fuzz_$1: $(grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "$out/fuzz_$1.log" | tr '\n' ' ')"
}
parallel="${EADREG_FUZZ_JOBS:-$(nproc)}"
declare -A running=()  # pid -> target
status=0
next=0
while [ "$next" -lt "${#targets[@]}" ] || [ "${#running[@]}" -gt 0 ]; do
  while [ "$status" -eq 0 ] && [ "$next" -lt "${#targets[@]}" ] && [ "${#running[@]}" -lt "$parallel" ]; do
    t="${targets[$next]}"
    next=$((next + 1))
    echo "== run fuzz_$t for ${seconds}s"
    run_target "$t" &
    running[$!]="$t"
  done
  [ "${#running[@]}" -gt 0 ] || break
  rc=0
  wait -n -p done_pid "${!running[@]}" || rc=$?
  t="${running[$done_pid]}"
  unset "running[$done_pid]"
  if [ "$rc" -ne 0 ]; then
    echo "fuzz.sh: fuzz_$t FAILED; log: $out/fuzz_$t.log" >&2
    tail -n 40 "$out/fuzz_$t.log" >&2
    status=1
    # The first failure stops the run.
    for pid in "${!running[@]}"; do kill "$pid" 2>/dev/null || true; done
    wait || true
    break
  fi
  report "$t"
done
exit "$status"
