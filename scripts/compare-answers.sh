#!/usr/bin/env bash
# Compares the answers of two eadreg CLIs pair by pair, ignoring times:
#
#   scripts/compare-answers.sh BASE_CLI NEW_CLI
#
# Data: KITTI 00's 00_eval pairs (KITTI00 below; skipped with a message when
# absent) and one short simulated sequence per sensor (eadreg-sim, found next
# to NEW_CLI or as $EADREG_SIM), each with the default and the paper preset.
# For every pair it runs `eval --json` (every per-pair field but `ms`:
# rte_m, rre_deg and the ratios at 17 significant digits, status,
# dense_iterations, ...) and `register --json` (T_target_source at 17
# significant digits, which round-trip a double exactly, status, message,
# dense_iterations). On the simulated vlp32c and indoor sequences it also
# runs `odometry --json` (the prior path; per frame status, message, path,
# step errors and the predicted translation std from the information
# matrix, plus the poses file byte for byte). Prints `identical: N of N
# pairs` (odometry frames counted as pairs) and exits 1 on any difference
# (each one listed), 2 on a usage or run error. Fields that only NEW_CLI
# reports are listed and not compared.
set -euo pipefail

if [[ $# -ne 2 ]]; then
  echo "usage: $0 BASE_CLI NEW_CLI" >&2
  exit 2
fi
BASE=$(realpath "$1")
NEW=$(realpath "$2")
REPO=$(cd "$(dirname "$0")/.." && pwd)
KITTI00=${KITTI00:-$REPO/../shared/data/kitti00}
SIM=${EADREG_SIM:-$(dirname "$NEW")/../sim/eadreg-sim}
FRAMES=${SIM_FRAMES:-14}  # with gap 3: 11 pairs per sensor
PY=/usr/bin/python3
for tool in "$BASE" "$NEW"; do
  [[ -x "$tool" ]] || { echo "$0: $tool is not executable" >&2; exit 2; }
done

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

# name|pairs file|scans directory
SETS=()
if [[ -f "$KITTI00/pairs/00_eval.txt" && -d "$KITTI00/sequences/00/velodyne" ]]; then
  SETS+=("kitti00|$KITTI00/pairs/00_eval.txt|$KITTI00/sequences/00/velodyne")
else
  echo "KITTI: skipped ($KITTI00/pairs/00_eval.txt or its scans are absent; set KITTI00=DIR)"
fi
if [[ -x "$SIM" ]]; then
  seed=4101
  for sensor in hdl64e vlp32c vlp16 os1_128; do
    out="$WORK/sim-$sensor"
    "$SIM" --seed "$seed" --style suburban --sensor "$sensor" --frames "$FRAMES" --gap 3 --out "$out" --quiet
    SETS+=("sim-$sensor|$out/pairs/00.txt|$out/sequences/00/velodyne")
    seed=$((seed + 1))
  done
  # An indoor walk: the scene scale s < 1 path (docs/indoor.md).
  out="$WORK/sim-indoor"
  "$SIM" --seed 4201 --style indoor --trajectory handheld --sensor vlp16 --frames "$FRAMES" --gap 3 --out "$out" --quiet
  SETS+=("sim-indoor-vlp16|$out/pairs/00.txt|$out/sequences/00/velodyne")
else
  echo "simulated sets: skipped (no eadreg-sim at $SIM; set EADREG_SIM=PATH)"
fi
[[ ${#SETS[@]} -gt 0 ]] || { echo "$0: no data to compare" >&2; exit 2; }

run_set() {  # which cli name pairs scans preset
  local which=$1 cli=$2 name=$3 pairs=$4 scans=$5 preset=$6 dir
  dir="$WORK/$which/$name.$preset"
  mkdir -p "$dir"
  # eval exits 1 only for unreadable scans; the JSON says which.
  "$cli" eval --pairs "$pairs" --scans "$scans" --preset "$preset" --json "$dir/eval.json" > "$dir/eval.txt" 2>&1 ||
    echo "  ($which eval exited $? on $name, $preset)"
  while read -r src dst _; do
    [[ -n "$src" ]] || continue
    # register exits 1 for an answer that is not ok; its JSON is still complete.
    "$cli" register "$(printf '%s/%06d.bin' "$scans" "$src")" "$(printf '%s/%06d.bin' "$scans" "$dst")" \
      --preset "$preset" --json > "$dir/$src-$dst.json" || true
  done < "$pairs"
}

run_odometry() {  # which cli name root
  local dir="$WORK/odometry-$1/$3"
  mkdir -p "$dir"
  "$2" odometry --kitti "$4" --seq 00 --out "$dir/poses.txt" --json "$dir/odometry.json" > "$dir/odometry.txt" 2>&1 ||
    echo "  ($1 odometry exited $? on $3)"
}

for set in "${SETS[@]}"; do
  IFS='|' read -r name pairs scans <<< "$set"
  for preset in kitti paper; do
    echo "running $name ($(grep -c . "$pairs") pairs, preset $preset)"
    run_set base "$BASE" "$name" "$pairs" "$scans" "$preset"
    run_set new "$NEW" "$name" "$pairs" "$scans" "$preset"
  done
  if [[ $name == sim-vlp32c || $name == sim-indoor-vlp16 ]]; then
    echo "running $name odometry"
    run_odometry base "$BASE" "$name" "$(dirname "$(dirname "$(dirname "$scans")")")"
    run_odometry new "$NEW" "$name" "$(dirname "$(dirname "$(dirname "$scans")")")"
  fi
done

"$PY" - "$WORK" <<'EOF'
import json, os, sys

work = sys.argv[1]
IGNORED = {"ms", "total_ms", "stage_ms"}  # wall times

def load(path):
    with open(path) as f:
        return json.load(f)

added = set()  # fields only NEW reports: listed, not compared

def strip(entry, base=None):
    kept = {k: v for k, v in entry.items() if k not in IGNORED}
    if base is not None:
        added.update(k for k in kept if k not in base)
        kept = {k: v for k, v in kept.items() if k in base}
    return kept

pairs = same = 0
for run in sorted(os.listdir(os.path.join(work, "base"))):
    base_dir, new_dir = os.path.join(work, "base", run), os.path.join(work, "new", run)
    base_eval, new_eval = load(os.path.join(base_dir, "eval.json")), load(os.path.join(new_dir, "eval.json"))
    if len(base_eval["per_pair"]) != len(new_eval["per_pair"]):
        print(f"DIFFERENT {run}: {len(base_eval['per_pair'])} vs {len(new_eval['per_pair'])} pairs")
        pairs += 1
        continue
    run_same = 0
    for b, n in zip(base_eval["per_pair"], new_eval["per_pair"]):
        pairs += 1
        key = f"{b['src']}-{b['dst']}"
        differences = []
        if strip(b) != strip(n, b):
            differences.append(f"eval: {strip(b)} vs {strip(n, b)}")
        rb_path, rn_path = os.path.join(base_dir, key + ".json"), os.path.join(new_dir, key + ".json")
        try:
            rb = strip(load(rb_path))
            rn = strip(load(rn_path), rb)
            for field in sorted(set(rb) | set(rn)):
                if rb.get(field) != rn.get(field):
                    differences.append(f"register {field}: {rb.get(field)} vs {rn.get(field)}")
        except (OSError, ValueError) as e:
            differences.append(f"register: no answer ({e})")
        if differences:
            print(f"DIFFERENT {run} pair {key}:")
            for d in differences:
                print("   ", d)
        else:
            run_same += 1
    same += run_same
    print(f"  {run}: {run_same} of {len(base_eval['per_pair'])} identical")
ODOMETRY_TIMES = IGNORED | {"cpu_ms", "time_median_ms", "time_p95_ms", "cpu_median_ms", "cpu_p95_ms"}
base_runs = os.path.join(work, "odometry-base")
for run in sorted(os.listdir(base_runs)) if os.path.isdir(base_runs) else []:
    b_dir, n_dir = os.path.join(base_runs, run), os.path.join(work, "odometry-new", run)
    b, n = load(os.path.join(b_dir, "odometry.json")), load(os.path.join(n_dir, "odometry.json"))
    b_frames, n_frames = b.pop("frames"), n.pop("frames")
    summary_same = {k: v for k, v in b.items() if k not in ODOMETRY_TIMES} == {k: v for k, v in n.items() if k not in ODOMETRY_TIMES}
    with open(os.path.join(b_dir, "poses.txt")) as fb, open(os.path.join(n_dir, "poses.txt")) as fn:
        poses_same = fb.read() == fn.read()
    if not (summary_same and poses_same and len(b_frames) == len(n_frames)):
        print(f"DIFFERENT odometry {run}: summary {'same' if summary_same else 'differs'}, poses {'same' if poses_same else 'differ'}")
        pairs += 1
        continue
    run_same = 0
    for fb, fn in zip(b_frames, n_frames):
        pairs += 1
        fb, fn = ({k: v for k, v in f.items() if k not in ODOMETRY_TIMES} for f in (fb, fn))
        if fb == fn:
            run_same += 1
        else:
            print(f"DIFFERENT odometry {run} frame {fb.get('frame')}: {fb} vs {fn}")
    same += run_same
    print(f"  odometry {run}: {run_same} of {len(b_frames)} frames identical, poses file identical")
if added:
    print(f"fields only the new CLI reports (not compared): {', '.join(sorted(added))}")
print(f"identical: {same} of {pairs} pairs")
sys.exit(0 if same == pairs and pairs > 0 else 1)
EOF
