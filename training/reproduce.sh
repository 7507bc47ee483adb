#!/usr/bin/env bash
# Reproduces the shipped models from scratch:
#   bash training/reproduce.sh [WORK]          models/eadreg.eadw, the learned backbone (default WORK=build/training)
#   FPFH=1 bash training/reproduce.sh [WORK]   models/eadreg-fpfh.eadw, the FPFH baseline
# 1. builds the eadreg tools, 2. simulates training and validation
# sequences, 3. dumps the KITTI training split (frames 0-55, gaps 5-15) and
# the simulated pairs with `eadreg dump`, 4. trains with training/train.py
# (CUDA when available, else CPU) and exports the model, golden vectors and
# learning curves. Needs ../shared/data/kitti00 (or KITTI_ROOT); without it
# the model is trained on simulated pairs only. docs/training.md.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="$(realpath -m "${1:-$root/build/training}")"
kitti="${KITTI_ROOT:-$root/../shared/data/kitti00}"
epochs="${EPOCHS:-}"   # default: 8 for the learned model, 6 for FPFH
python=/usr/bin/python3
cd "$root"
bash scripts/install-deps.sh
cmake -S . -B "$work/build" -DCMAKE_BUILD_TYPE=Release -DEADREG_BUILD_TESTS=OFF -DEADREG_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$work/build" --target eadreg_cli eadreg-sim -j "$(nproc)"
cli="$work/build/tools/cli/eadreg"
sim="$work/build/tools/sim/eadreg-sim"
# --no-ground-mask: the shipped model was trained on BGMM masks alone; the
# pipeline's ground mask (features/ground.hpp) came later and is applied at
# inference only. Retraining on ground-masked dumps was not measured.
dump=(--levels 1024,512,1024 --radius 2.0 --no-ground-mask)

# Simulated sequences: seeds 31xx for training, 41xx for validation (never reused).
if [ ! -f "$work/sim.done" ]; then
  rm -rf "$work/sim_train" "$work/sim_val"
  bash training/simulate_training.sh "$sim" "$work/sim_train" 60
  "$sim" --seed 4101 --style suburban --sensor hdl64e --frames 40 --out "$work/sim_val" --sequence 00 --quiet
  "$sim" --seed 4102 --style urban --sensor os1_128 --frames 40 --out "$work/sim_val" --sequence 01 --quiet
  touch "$work/sim.done"
fi
kitti_pairs="$work/kitti_train_pairs.txt"
if [ -d "$kitti/sequences/00" ]; then
  "$python" training/kitti_pairs.py "$kitti" --refined "$kitti/pairs/00_train.txt" --out "$kitti_pairs"
fi

# The superpoint verifier's thresholds (docs/result.md): paper-preset evals
# of the simulated calibration sets (seeds 2001-2004, 5301-5304, 5401-5404,
# 5501-5504, 5001-5004, 5901-5904: never trained on; 1920 pairs, every
# sensor in every style) and, with KITTI=1
# and when there, KITTI 00_train (as the shipped learned model; the FPFH one
# is calibrated on the simulated sets alone); calibrate_verifier.py with
# MARGIN writes them into MODEL.
calibrate() {
  local model=$1 margin=$2 with_kitti=$3 evals=() i=0
  if [ ! -f "$work/sim_calib24.done" ]; then
    rm -rf "$work/sim_calib"
    for spec in "2001 suburban hdl64e" "2002 urban vlp32c" "2003 rural vlp16" "2004 parking os1_128" \
      "5301 suburban hdl64e" "5302 urban vlp32c" "5303 rural vlp16" "5304 parking os1_128" \
      "5401 suburban hdl64e" "5402 urban vlp32c" "5403 rural vlp16" "5404 parking os1_128" \
      "5501 urban hdl64e" "5502 rural vlp32c" "5503 parking vlp16" "5504 suburban os1_128" \
      "5001 rural hdl64e" "5002 parking vlp32c" "5003 suburban vlp16" "5004 urban os1_128" \
      "5901 parking hdl64e" "5902 suburban vlp32c" "5903 urban vlp16" "5904 rural os1_128"; do
      set -- $spec
      "$sim" --seed $1 --style $2 --sensor $3 --frames 90 --gap 10 --out "$work/sim_calib" --sequence $(printf %02d $i) --quiet
      i=$((i + 1))
    done
    touch "$work/sim_calib24.done"
  fi
  for s in $(seq -w 0 23); do
    "$cli" eval --kitti "$work/sim_calib" --seq $s --preset paper --weights "$model" --json "$work/calib_$s.json" >/dev/null
    evals+=("$work/calib_$s.json")
  done
  if [ "$with_kitti" = 1 ] && [ -d "$kitti/sequences/00" ]; then
    "$cli" eval --pairs "$kitti/pairs/00_train.txt" --scans "$kitti/sequences/00/velodyne" --preset paper \
      --weights "$model" --json "$work/calib_kitti.json" >/dev/null
    evals+=("$work/calib_kitti.json")
  fi
  "$python" training/calibrate_verifier.py "$model" "${evals[@]}" $margin
}

# The default: the learned backbone (docs/detector.md) in two phases, as
# HRegNet trains it: (1) train_backbone.py on `eadreg dump --dense` pairs
# (KITTI source frames < 46 and the simulated training sequences), (2) the
# usual superpoint dumps made with that backbone, F_c/F_f trained on them
# without train.py's rotations (learned descriptors are not rotation
# invariant; the dump rotates the source instead). Writes eadreg.eadw.
if [ "${FPFH:-0}" != 1 ]; then
  bb_minutes="${BACKBONE_MINUTES:-20}"
  if [ ! -f "$work/dense.done" ]; then
    rm -rf "$work/dense_"*
    if [ -f "$kitti_pairs" ]; then
      awk '$1 < 46' "$kitti_pairs" > "$work/kitti_train_pairs_src46.txt"
      "$cli" dump --dense --pairs "$work/kitti_train_pairs_src46.txt" --scans "$kitti/sequences/00/velodyne" --out "$work/dense_kitti" --name kitti
    fi
    for s in 00 01 02 03 04 05 06 07 08 09; do "$cli" dump --dense --kitti "$work/sim_train" --seq $s --interval 8 --out "$work/dense_sim_train" --name sim$s; done
    "$cli" dump --dense --kitti "$work/sim_val" --seq 00 --interval 10 --out "$work/dense_sim_val" --name val00
    touch "$work/dense.done"
  fi
  dense_sets=("$work/dense_sim_train")
  [ -d "$work/dense_kitti" ] && dense_sets+=("$work/dense_kitti")
  "$python" training/train_backbone.py --train "${dense_sets[@]}" --val "$work/dense_sim_val" --out "$work/backbone.eadw" \
    --batch 2 --epochs 1000 --time-budget $((bb_minutes * 60)) --threads "$(nproc)" --curves "$work/backbone_curves.json"
  learned=(--levels 1024,512,1024 --weights "$work/backbone.eadw" --no-ground-mask --augment-yaw 15 --augment-tilt 1)
  rm -rf "$work/learned_"*
  for s in 00 01 02 03 04 05 06 07 08 09; do "$cli" dump --kitti "$work/sim_train" --seq $s --out "$work/learned_sim_train" --name sim$s "${learned[@]}"; done
  "$cli" dump --kitti "$work/sim_val" --seq 00 --out "$work/learned_sim_val" --name val00 --levels 1024,512,1024 --weights "$work/backbone.eadw" --no-ground-mask
  learned_sets=("$work/learned_sim_train")
  if [ -f "$work/kitti_train_pairs_src46.txt" ]; then
    "$cli" dump --pairs "$work/kitti_train_pairs_src46.txt" --scans "$kitti/sequences/00/velodyne" --out "$work/learned_kitti" --name kitti "${learned[@]}"
    learned_sets+=("$work/learned_kitti")
  fi
  "$python" training/train.py --train "${learned_sets[@]}" --val "$work/learned_sim_val" --out "$work/eadreg.eadw" \
    --backbone "$work/backbone.eadw" --augment-yaw 0 --own-state 1.0 --steps 6 --epochs "${epochs:-8}" --batch 8 --threads "$(nproc)" --curves "$work/curves_learned.json"
  calibrate "$work/eadreg.eadw" "--wrong-beyond-m 1.5 --slack 0.05" 1
  echo "model: $work/eadreg.eadw (copy it with its .golden.eadw to models/ to ship it)"
  exit 0
fi

train_sets=()
if [ ! -f "$work/dump.done" ]; then
  rm -rf "$work/dump_"*
  for s in 00 01 02 03 04 05 06 07 08 09; do "$cli" dump --kitti "$work/sim_train" --seq $s --out "$work/dump_sim_train" --name sim$s "${dump[@]}"; done
  for s in 00 01; do "$cli" dump --kitti "$work/sim_val" --seq $s --out "$work/dump_sim_val" --name val$s "${dump[@]}"; done
  if [ -f "$kitti_pairs" ]; then
    "$cli" dump --pairs "$kitti_pairs" --scans "$kitti/sequences/00/velodyne" --out "$work/dump_kitti" --name kitti "${dump[@]}"
  fi
  touch "$work/dump.done"
fi
[ -d "$work/dump_kitti" ] && train_sets+=("$work/dump_kitti")
train_sets+=("$work/dump_sim_train")
"$python" training/train.py --train "${train_sets[@]}" --val "$work/dump_sim_val" --out "$work/eadreg-fpfh.eadw" \
  --epochs "${epochs:-6}" --lr-step 2 --batch 8 --threads "$(nproc)" --curves "$work/curves.json"
"$python" training/plot_curves.py "$work/curves.json" "$work/learning_curves.png"
calibrate "$work/eadreg-fpfh.eadw" "" 0
echo "model: $work/eadreg-fpfh.eadw (copy it with its .golden.eadw to models/ to ship it)"
