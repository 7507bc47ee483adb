#!/usr/bin/env bash
# The simulated training sequences every training script uses: seeds
# 3101-3110, every sensor (docs/training.md; never evaluated on).
# Usage: simulate_training.sh SIM OUT FRAMES  (SIM: the eadreg-sim binary;
# sequences 00-09 under OUT, FRAMES frames each).
set -euo pipefail
sim="$1"
out="$2"
frames="$3"
i=0
for spec in "3101 suburban hdl64e" "3102 urban hdl64e" "3103 rural hdl64e" "3104 suburban vlp32c" "3105 rural vlp16" \
  "3106 parking os1_128" "3107 urban vlp16" "3108 suburban os1_128" "3109 parking hdl64e" "3110 urban vlp32c"; do
  set -- $spec
  "$sim" --seed $1 --style $2 --sensor $3 --frames "$frames" --out "$out" --sequence $(printf %02d $i) --quiet
  i=$((i + 1))
done
