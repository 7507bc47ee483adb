#!/usr/bin/env bash
# Training smoke test: simulate a short sequence, dump it with the C++
# library, train a few steps in PyTorch, export, replay the golden vectors
# through the C++ code, and register a pair with the exported model.
# Usage: training_smoke.sh EADREG_SIM EADREG_CLI CATCH_TESTS PYTHON SOURCE_DIR
set -euo pipefail
sim="$1" cli="$2" tests="$3" python="$4" src="$5"
if ! "$python" -c "import torch, numpy" 2>/dev/null; then
  echo "training smoke test skipped: $python cannot import torch and numpy"
  exit 0
fi
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$sim" --seed 77 --style suburban --sensor hdl64e --frames 16 --out "$work/sim" --quiet
"$cli" dump --kitti "$work/sim" --seq 00 --out "$work/dump" --levels 1024,512,1024 --radius 2.0 2> "$work/dump.log"
"$python" "$src/training/train.py" --train "$work/dump" --out "$work/model.eadw" --epochs 1 --batch 2 --threads 1 --own-state 0.5 2> "$work/train.log" \
  || { cat "$work/train.log"; exit 1; }
EADREG_GOLDEN="$work/model.golden.eadw" "$tests" "[golden]" --success
scans="$work/sim/sequences/00/velodyne"
set +e
"$cli" register "$scans/000000.bin" "$scans/000010.bin" --weights "$work/model.eadw" > "$work/register.log" 2>&1
rc=$?
set -e
cat "$work/register.log"
# A few steps of training need not register the pair well; the exported
# model must load and run (exit 0 = ok, 1 = a status other than ok).
if [ "$rc" -gt 1 ] || ! grep -q "^status:" "$work/register.log"; then
  echo "training smoke test: registering with the exported model failed (exit $rc)"
  exit 1
fi
echo "training smoke test: 1 passed, 0 failed"
