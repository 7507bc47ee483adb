#!/usr/bin/env bash
# The sanitizer and fuzzing step of CI (docs/robustness.md):
#   asan  the Catch2 suite (C++17 only) built with g++ -O1
#         -fsanitize=address,undefined into build/asan and run; any ASan or
#         UBSan report stops it (halt_on_error=1);
#   python  the Python module built the same way into build/asan/python,
#         running test_bindings.py option_reader (the keyword options read
#         from lists, tuples, numpy arrays, ranges, generators; no
#         registration) under /usr/bin/python3 with libasan preloaded (the
#         module, one translation unit, builds in about 3 CPU minutes; the
#         run takes 2 s);
#   tsan  test_robustness.cpp's [concurrency] tests built with
#         -fsanitize=thread into build/tsan and run;
#   fuzz  scripts/fuzz.sh: every libFuzzer target for EADREG_FUZZ_SECONDS
#         seconds (default 60).
# Prints the wall time of each step and fails on the first failing one.
#
#   scripts/sanitize.sh [asan] [python] [tsan] [fuzz]      (default: all four, in that order)
#
# EADREG_ASAN_FILTER: Catch2 test spec for the ASan run (default: every test).
# EADREG_SANITIZE_CXX: the compiler for asan and tsan (default g++).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

steps=("$@")
[ ${#steps[@]} -gt 0 ] || steps=(asan python tsan fuzz)
for s in "${steps[@]}"; do
  case "$s" in asan|python|tsan|fuzz) ;; *) echo "sanitize.sh: unknown step '$s' (asan, python, tsan, fuzz)" >&2; exit 2 ;; esac
done

cxx="${EADREG_SANITIZE_CXX:-g++}"
jobs="$(nproc)"
eigen_inc="$(pkg-config --cflags-only-I eigen3 2>/dev/null || echo -I/usr/include/eigen3)"
# Under the sanitizers a report must fail the run, not scroll by.
export ASAN_OPTIONS="halt_on_error=1:abort_on_error=1:detect_leaks=1:strict_init_order=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1"

# GCC 12's TSan runtime cannot map its shadow memory when the kernel
# randomises mmap with more than 28 bits; run without ASLR then.
no_aslr=()
if [ "$(cat /proc/sys/vm/mmap_rnd_bits 2>/dev/null || echo 28)" -gt 28 ] && command -v setarch >/dev/null 2>&1; then
  no_aslr=(setarch "$(uname -m)" -R)
fi

asan_build="$root/build/asan"

configure_asan() {
  # -g1: line tables for the reports' stack traces, without the cost of full
  # debug info. g++ 12 warns falsely (maybe-uninitialized, inside libstdc++'s
  # <regex> that Catch2 uses) under -fsanitize=address.
  local flags="-O1 -g1 -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined -Wno-maybe-uninitialized"
  # Build type "Sanitize" has no flags of its own: only the ones above.
  cmake -S . -B "$asan_build" -DCMAKE_BUILD_TYPE=Sanitize -DCMAKE_CXX_COMPILER="$cxx" \
    -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
    -DCMAKE_MODULE_LINKER_FLAGS="-fsanitize=address,undefined" \
    -DEADREG_BUILD_TESTS=ON -DEADREG_BUILD_EXAMPLES=OFF -DEADREG_BUILD_BENCHMARKS=OFF -DEADREG_NATIVE=OFF >/dev/null
}

step_asan() {
  configure_asan
  cmake --build "$asan_build" --target eadreg_tests_cxx17 -j "$jobs"
  local spec=()
  [ -z "${EADREG_ASAN_FILTER:-}" ] || spec=("$EADREG_ASAN_FILTER")
  "$asan_build/tests/eadreg_tests_cxx17" "${spec[@]}"
}

step_python() {
  configure_asan
  cmake --build "$asan_build" --target eadreg_python -j "$jobs"
  # CPython is not instrumented: the ASan runtime is preloaded, with
  # libstdc++ (python3 does not link it; ASan's __cxa_throw interceptor needs
  # it at start). PYTHONMALLOC=malloc: a freed Python object goes back to
  # malloc, where ASan sees its reuse, not to CPython's own pools. No
  # LeakSanitizer: CPython keeps objects until exit by design.
  local libasan libstdcxx
  libasan="$("$cxx" -print-file-name=libasan.so)"
  libstdcxx="$("$cxx" -print-file-name=libstdc++.so)"
  if [ ! -f "$libasan" ] || [ ! -f "$libstdcxx" ]; then
    echo "sanitize.sh: python: $cxx has no shared libasan.so and libstdc++.so to preload (g++ has)" >&2
    return 1
  fi
  ASAN_OPTIONS="${ASAN_OPTIONS/detect_leaks=1/detect_leaks=0}" PYTHONMALLOC=malloc LD_PRELOAD="$libasan $libstdcxx" \
    PYTHONPATH="$asan_build/python" /usr/bin/python3 python/tests/test_bindings.py option_reader
}

step_tsan() {
  local build="$root/build/tsan"
  mkdir -p "$build"
  # EADREG_SOURCE_DIR: the robustness tests load the shipped model, as in tests/CMakeLists.txt.
  local flags=(-std=c++17 -O1 -g1 -fno-omit-frame-pointer -fsanitize=thread -Wall -Wextra -Wpedantic
               -I"$root/include" $eigen_inc -DEADREG_SOURCE_DIR=\"$root\")
  # Catch2's main never changes: compile it once, beside the test file.
  local main_pid=""
  if [ ! -f "$build/test_main.o" ]; then
    "$cxx" "${flags[@]}" -c tests/test_main.cpp -o "$build/test_main.o.tmp" &
    main_pid=$!
  fi
  "$cxx" "${flags[@]}" -c tests/test_robustness.cpp -o "$build/test_robustness.o"
  if [ -n "$main_pid" ]; then
    wait "$main_pid"
    mv "$build/test_main.o.tmp" "$build/test_main.o"
  fi
  "$cxx" -fsanitize=thread "$build/test_main.o" "$build/test_robustness.o" -o "$build/eadreg_tsan_tests" -lpthread
  "${no_aslr[@]}" "$build/eadreg_tsan_tests" "[concurrency]"
}

step_fuzz() {
  bash scripts/fuzz.sh "${EADREG_FUZZ_SECONDS:-60}"
}

summary=()
for s in "${steps[@]}"; do
  echo "== sanitize.sh: $s"
  start=$(date +%s)
  "step_$s"
  summary+=("$s $(( $(date +%s) - start ))s")
done
echo "== sanitize.sh: done (${summary[*]})"
