#!/usr/bin/env bash
# Generates the simulated training and validation sets (docs/simulator.md).
#
#   scripts/make-dataset.sh OUT [JOBS]
#
# OUT/train: 12 sequences x 80 frames, pairs at gaps 8, 10 and 12 (2520 pairs);
# OUT/val:    4 sequences x 90 frames, one per sensor, pairs at gap 10 (320 pairs).
# Each is a KITTI odometry root (sequences/SS/velodyne, calib.txt, poses/SS.txt,
# pairs/SS.txt in HRegNet's format) plus labels/ and OUT/manifest.txt. Every
# sequence has its own seed; train and val seeds never overlap. Seven training
# sequences are HDL-64E (the sensor of KITTI), the rest VLP-32C, VLP-16 and
# OS1-128, over all four styles. Needs about 2.3 GB; JOBS sequences run in
# parallel (default 2). Set EADREG_SIM to use an existing eadreg-sim binary.
set -euo pipefail
if [ $# -lt 1 ] || [ $# -gt 2 ]; then
  echo "usage: $0 OUT [JOBS]" >&2
  exit 2
fi
out="$1"
jobs="${2:-2}"
case "$jobs" in '' | *[!0-9]*) echo "$0: JOBS must be a positive integer, found '$jobs'" >&2; exit 2 ;; esac
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

sim="${EADREG_SIM:-}"
if [ -z "$sim" ]; then
  build="$root/build/dataset"
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DEADREG_BUILD_TESTS=OFF -DEADREG_BUILD_BENCHMARKS=OFF >/dev/null
  cmake --build "$build" --target eadreg-sim -j "$jobs" >/dev/null
  sim="$build/tools/sim/eadreg-sim"
fi
[ -x "$sim" ] || { echo "$0: eadreg-sim not found at $sim" >&2; exit 1; }

mkdir -p "$out/train" "$out/val"
# split sequence seed style sensor frames extra-flags...
plan=$(cat <<'EOF'
train 00 1001 suburban hdl64e  80 --gap 8 --gap 10 --gap 12
train 01 1002 urban    hdl64e  80 --gap 8 --gap 10 --gap 12
train 02 1003 rural    hdl64e  80 --gap 8 --gap 10 --gap 12
train 03 1004 parking  hdl64e  80 --gap 8 --gap 10 --gap 12
train 04 1005 suburban hdl64e  80 --gap 8 --gap 10 --gap 12 --motion-distortion
train 05 1006 urban    hdl64e  80 --gap 8 --gap 10 --gap 12
train 06 1007 suburban hdl64e  80 --gap 8 --gap 10 --gap 12 --min-speed 2 --max-speed 8
train 07 1008 urban    vlp32c  80 --gap 8 --gap 10 --gap 12
train 08 1009 rural    vlp32c  80 --gap 8 --gap 10 --gap 12
train 09 1010 suburban os1_128 80 --gap 8 --gap 10 --gap 12
train 10 1011 parking  os1_128 80 --gap 8 --gap 10 --gap 12
train 11 1012 suburban vlp16   80 --gap 8 --gap 10 --gap 12
val   00 2001 suburban hdl64e  90 --gap 10
val   01 2002 urban    vlp32c  90 --gap 10
val   02 2003 rural    vlp16   90 --gap 10
val   03 2004 parking  os1_128 90 --gap 10
EOF
)
{
  echo "# split sequence seed style sensor frames flags (eadreg-sim)"
  echo "$plan"
} >"$out/manifest.txt"

start=$(date +%s)
export EADREG_DATASET_OUT="$out"
echo "$plan" | xargs -P "$jobs" -L 1 sh -c '
  split=$1 seq=$2 seed=$3 style=$4 sensor=$5 frames=$6; shift 6
  "$0" --seed "$seed" --style "$style" --sensor "$sensor" --frames "$frames" \
       --out "$EADREG_DATASET_OUT/$split" --sequence "$seq" --labels --quiet "$@"
  echo "make-dataset: $split/$seq ($style, $sensor) done" >&2
' "$sim"
pairs_train=$(cat "$out"/train/pairs/*.txt | wc -l)
pairs_val=$(cat "$out"/val/pairs/*.txt | wc -l)
echo "make-dataset: $pairs_train training pairs, $pairs_val validation pairs in $out ($(($(date +%s) - start)) s)" >&2
