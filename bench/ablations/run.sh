#!/usr/bin/env bash
# Re-measures the paper's ablation tables with `eadreg eval` and prints them
# as markdown (docs/ablations.md):
#   bash bench/ablations/run.sh EADREG MODEL LABEL EVAL-ARGS... [--and EVAL-ARGS...]...
# Each `--and` starts another eval set (e.g. one simulated sequence each);
# every row pools the pairs of all sets. Examples:
#   bash bench/ablations/run.sh build/release/tools/cli/eadreg models/eadreg.eadw \
#     "KITTI 00 eval" --pairs ../shared/data/kitti00/pairs/00_eval.txt --scans ../shared/data/kitti00/sequences/00/velodyne
#   bash bench/ablations/run.sh build/release/tools/cli/eadreg models/eadreg.eadw "simulated val" \
#     --kitti VAL --seq 00 --limit 20 --and --kitti VAL --seq 01 --limit 20
# EADREG_ABLATION_ROWS=presets prints only the two preset rows, =default only
# the default preset's rows, =fine the fine-stage rows (the state ablations
# of both presets, the paper preset's S and K sweeps).
set -euo pipefail
if [ $# -lt 4 ]; then
  echo "usage: $0 EADREG MODEL LABEL EVAL-ARGS... [--and EVAL-ARGS...]..." >&2
  exit 2
fi
cli="$1" model="$2" label="$3"
shift 3
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT

# Split the eval arguments into sets at each --and (stored as NUL-separated files).
sets=0
: >"$out/set0"
for arg in "$@"; do
  if [ "$arg" = "--and" ]; then
    sets=$((sets + 1))
    : >"$out/set$sets"
  else
    printf '%s\0' "$arg" >>"$out/set$sets"
  fi
done

row() {  # name, then extra eval flags
  local name="$1"
  shift
  local s jsons=()
  for s in $(seq 0 "$sets"); do
    local args=()
    mapfile -d '' args <"$out/set$s"
    "$cli" eval "${args[@]}" "$@" --weights "$model" --json "$out/r$s.json" >/dev/null 2>"$out/err" ||
      { echo "$0: eval failed for '$name':" >&2; cat "$out/err" >&2; exit 1; }
    jsons+=("$out/r$s.json")
  done
  /usr/bin/python3 - "$name" "${jsons[@]}" <<'PY'
import json, statistics, sys
pairs = [p for path in sys.argv[2:] for p in json.load(open(path))['per_pair']]
ok = [p for p in pairs if p['success']]
def mean_std(key):
    if not ok:
        return 'n/a'
    values = [p[key] for p in ok]
    return f"{statistics.fmean(values):.3f} ± {statistics.pstdev(values):.3f}"
wrong_ok = sum(1 for p in pairs if p['status'] == 'ok' and not p['success'])
# Pairs whose coarse answer is within 2 m / 5 deg: the coarse stage does not
# depend on the fine settings, so these are the same pairs in every row.
reach = [p for p in pairs if p['coarse_rte_m'] < 2 and p['coarse_rre_deg'] < 5]
fmean = lambda key: f"{statistics.fmean(p[key] for p in reach):.3f}" if reach else 'n/a'
print(f"| {sys.argv[1]} | {len(pairs)} | {mean_std('rte_m')} | {mean_std('rre_deg')} | "
      f"{100 * len(ok) / len(pairs):.1f}% | {wrong_ok} | {len(reach)}: {fmean('coarse_rte_m')} / {fmean('coarse_rre_deg')} -> "
      f"{fmean('rte_m')} / {fmean('rre_deg')} | {statistics.median(p['ms'] for p in pairs):.0f} |")
PY
}

echo "### $label"
echo
echo "| setting | pairs | RTE (m) | RRE (°) | recall | wrong, reported ok | coarse within reach: coarse RTE / RRE -> final RTE / RRE (m / °) | time (ms, median) |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
rows="${EADREG_ABLATION_ROWS:-all}"
case "$rows" in all|presets|default|fine) ;; *) echo "$0: EADREG_ABLATION_ROWS must be all, presets, default or fine" >&2; exit 2 ;; esac
if [ "$rows" = fine ]; then
  row "paper preset (Algorithm 1)" --preset paper
  row "paper, C_t zeroed at every step" --preset paper --fine-state zero
  row "paper, C_t fresh noise at every step" --preset paper --fine-state noise
  row "paper, only coarse" --preset paper --only-coarse
  for S in 1 2 4 5 6; do row "paper, S = $S" --preset paper --steps $S; done
  for K in 1 5 7; do row "paper, fine K = $K" --preset paper --fine-K $K; done
  row "default (kitti preset)"
  row "default, C_t zeroed" --fine-state zero
  row "default, C_t fresh noise" --fine-state noise
  exit 0
fi
row "default (kitti preset)"
[ "$rows" = default ] || row "paper preset" --preset paper
[ "$rows" = presets ] && exit 0
row "default, only coarse (+ dense refinement)" --only-coarse
row "default, without GMM" --no-gmm
row "default, without the ground mask" --no-ground-mask
row "default, one coarse answer" --hypotheses 1
for J in 12 16 32; do row "default, J = $J" --clusters $J; done
for K in 1 3 5 7; do row "default, fine K = $K" --fine-K $K; done
for S in 1 2 4 5 6; do row "default, S = $S" --steps $S; done
[ "$rows" = default ] && exit 0
row "paper, only coarse" --preset paper --only-coarse
row "paper, without GMM" --preset paper --no-gmm
for J in 12 16 32; do row "paper, J = $J" --preset paper --clusters $J; done
for K in 1 3 5 7; do row "paper, fine K = $K" --preset paper --fine-K $K; done
for S in 1 2 4 5 6; do row "paper, S = $S" --preset paper --steps $S; done
