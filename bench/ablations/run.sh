#!/usr/bin/env bash
# Re-measures the paper's ablation tables with `eadreg eval` and prints them
# as markdown (docs/ablations.md):
#   bash bench/ablations/run.sh EADREG MODEL LABEL EVAL-ARGS...
# e.g. bash bench/ablations/run.sh build/release/tools/cli/eadreg models/eadreg.eadw \
#        "KITTI 00 eval" --pairs ../shared/data/kitti00/pairs/00_eval.txt --scans ../shared/data/kitti00/sequences/00/velodyne
set -euo pipefail
cli="$1" model="$2" label="$3"
shift 3
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
row() {  # name, then extra eval flags
  local name="$1"
  shift
  "$cli" eval "$@" --weights "$model" --json "$out/r.json" "${EVAL[@]}" > /dev/null 2>&1
  /usr/bin/python3 - "$out/r.json" "$name" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
f = lambda v: 'n/a' if v is None else f'{v:.3f}'
print(f"| {sys.argv[2]} | {f(r['rte_mean_m'])} ± {f(r['rte_std_m'])} | {f(r['rre_mean_deg'])} ± {f(r['rre_std_deg'])} | "
      f"{100 * r['recall']:.1f}% | {r['time_median_ms']:.0f} |")
PY
}
EVAL=("$@")
echo "### $label"
echo
echo "| setting | RTE (m) | RRE (°) | recall | time (ms, median) |"
echo "| --- | --- | --- | --- | --- |"
row "default (kitti preset)"
row "paper preset" --preset paper
row "default, only coarse (+ dense refinement)" --only-coarse
row "default, without GMM" --no-gmm
for J in 12 16 32; do row "default, J = $J" --clusters $J; done
for K in 1 3 5 7; do row "default, fine K = $K" --fine-K $K; done
for S in 1 2 4 5 6; do row "default, S = $S" --steps $S; done
row "paper, only coarse" --preset paper --only-coarse
row "paper, without GMM" --preset paper --no-gmm
for J in 12 16 32; do row "paper, J = $J" --preset paper --clusters $J; done
for K in 1 3 5 7; do row "paper, fine K = $K" --preset paper --fine-K $K; done
for S in 1 2 4 5 6; do row "paper, S = $S" --preset paper --steps $S; done
