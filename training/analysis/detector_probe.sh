#!/usr/bin/env bash
# The two detector/descriptor probes of docs/detector.md (session 22), on
# reproduce.sh's training and validation seeds (3101-3110, 4101) and the
# KITTI training split (source frames < 46). Needs ../shared/data/kitti00
# (or KITTI_ROOT) and the eadreg CLI and simulator built in build/lead.
#   detector_probe.sh power WORK [P]  F_c/F_f retrained (reproduce.sh's phase 2,
#                                     one thread) on superpoints picked with
#                                     --detector-sigma-power P (default 4),
#                                     shipped backbone: WORK/p<P>.eadw
#   detector_probe.sh data WORK       the backbone (phase 1, 20 minutes, one
#                                     thread each, side by side) without and
#                                     with 16 more simulated sequences (seeds
#                                     3111-3126, every sensor in every style):
#                                     WORK/bb0.eadw, WORK/bb1.eadw
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
mode="$1"
w="$(realpath -m "$2")"
power="${3:-4}"
kitti="${KITTI_ROOT:-$root/../shared/data/kitti00}"
cd "$root"
sim=build/lead/tools/sim/eadreg-sim
cli=build/lead/tools/cli/eadreg
python=/usr/bin/python3

if [ ! -f "$w/sim.done" ]; then
  bash training/simulate_training.sh "$sim" "$w/sim_train" 60
  "$sim" --seed 4101 --style suburban --sensor hdl64e --frames 40 --out "$w/sim_val" --sequence 00 --quiet
  "$python" training/kitti_pairs.py "$kitti" --refined "$kitti/pairs/00_train.txt" --out "$w/kitti_train_pairs.txt"
  awk '$1 < 46' "$w/kitti_train_pairs.txt" > "$w/kitti_src46.txt"
  touch "$w/sim.done"
fi

case "$mode" in
  power)
    learned=(--levels 1024,512,1024 --weights models/eadreg.eadw --detector-sigma-power "$power" --no-ground-mask)
    rm -rf "$w/p${power}_"*
    for s in 00 01 02 03 04 05 06 07 08 09; do
      "$cli" dump --kitti "$w/sim_train" --seq $s --out "$w/p${power}_sim" --name sim$s "${learned[@]}" --augment-yaw 15 --augment-tilt 1
    done
    "$cli" dump --kitti "$w/sim_val" --seq 00 --out "$w/p${power}_val" --name val00 "${learned[@]}"
    "$cli" dump --pairs "$w/kitti_src46.txt" --scans "$kitti/sequences/00/velodyne" --out "$w/p${power}_kitti" --name kitti \
      "${learned[@]}" --augment-yaw 15 --augment-tilt 1
    "$python" training/train.py --train "$w/p${power}_sim" "$w/p${power}_kitti" --val "$w/p${power}_val" --out "$w/p${power}.eadw" \
      --backbone models/eadreg.eadw --augment-yaw 0 --own-state 1.0 --steps 6 --epochs 8 --batch 8 --threads 1
    ;;
  data)
    seed=3111
    i=0
    rm -rf "$w/sim_more" "$w/dense_"*
    for style in urban suburban rural parking; do
      for sensor in hdl64e vlp32c vlp16 os1_128; do
        "$sim" --seed $seed --style $style --sensor $sensor --frames 60 --out "$w/sim_more" --sequence $(printf %02d $i) --quiet
        seed=$((seed + 1))
        i=$((i + 1))
      done
    done
    "$cli" dump --dense --pairs "$w/kitti_src46.txt" --scans "$kitti/sequences/00/velodyne" --out "$w/dense_kitti" --name kitti
    for s in 00 01 02 03 04 05 06 07 08 09; do
      "$cli" dump --dense --kitti "$w/sim_train" --seq $s --interval 8 --out "$w/dense_sim_train" --name sim$s
    done
    for s in $(seq -w 0 15); do "$cli" dump --dense --kitti "$w/sim_more" --seq $s --interval 8 --out "$w/dense_sim_more" --name more$s; done
    "$cli" dump --dense --kitti "$w/sim_val" --seq 00 --interval 10 --out "$w/dense_sim_val" --name val00
    common=(--val "$w/dense_sim_val" --batch 2 --epochs 1000 --time-budget 1200 --threads 1)
    "$python" training/train_backbone.py --train "$w/dense_sim_train" "$w/dense_kitti" --out "$w/bb0.eadw" "${common[@]}" &
    "$python" training/train_backbone.py --train "$w/dense_sim_train" "$w/dense_sim_more" "$w/dense_kitti" --out "$w/bb1.eadw" "${common[@]}"
    wait
    ;;
  *)
    echo "usage: detector_probe.sh power|data WORK [P]" >&2
    exit 2
    ;;
esac
