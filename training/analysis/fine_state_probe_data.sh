#!/usr/bin/env bash
# Data of training/analysis/fine_state_probe.py (docs/ablations.md, session 20):
# reproduce.sh's training seeds 3101-3110 (40 frames each, every sensor),
# each dumped twice with the shipped backbone (two augmentation draws), and
# its validation seeds 4101-4102, and KITTI's 00_eval pairs when
# ../shared/data/kitti00 (or KITTI_ROOT) is there (evaluated, never trained
# on). Usage: fine_state_probe_data.sh WORK (the eadreg CLI and simulator
# built in build/lead).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
w="$(realpath -m "$1")"
kitti="${KITTI_ROOT:-$root/../shared/data/kitti00}"
cd "$root"
sim=build/lead/tools/sim/eadreg-sim
cli=build/lead/tools/cli/eadreg
bash training/simulate_training.sh "$sim" "$w/sim_train" 40
"$sim" --seed 4101 --style suburban --sensor hdl64e --frames 40 --out "$w/sim_val" --sequence 00 --quiet
"$sim" --seed 4102 --style urban --sensor os1_128 --frames 40 --out "$w/sim_val" --sequence 01 --quiet
learned=(--levels 1024,512,1024 --weights models/eadreg.eadw --no-ground-mask)
for s in 00 01 02 03 04 05 06 07 08 09; do
  "$cli" dump --kitti "$w/sim_train" --seq $s --out "$w/train" --name sim$s "${learned[@]}" --augment-yaw 15 --augment-tilt 1
  "$cli" dump --kitti "$w/sim_train" --seq $s --out "$w/train_b" --name sim${s}b --seed 2 "${learned[@]}" --augment-yaw 15 --augment-tilt 1
done
for s in 00 01; do "$cli" dump --kitti "$w/sim_val" --seq $s --out "$w/val" --name val$s "${learned[@]}"; done
if [ -f "$kitti/pairs/00_eval.txt" ]; then
  "$cli" dump --pairs "$kitti/pairs/00_eval.txt" --scans "$kitti/sequences/00/velodyne" --out "$w/kitti_eval" --name kitti "${learned[@]}"
fi
