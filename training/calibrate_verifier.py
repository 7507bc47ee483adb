#!/usr/bin/env python3
"""Calibrates the superpoint verifier (the final check without dense
refinement, solver/superpoint_verifier.hpp) for one model and writes its
thresholds into the model file as verify_* hyper-parameters:
    /usr/bin/python3 training/calibrate_verifier.py MODEL EVAL.json [EVAL.json ...]
The eval files come from `eadreg eval --preset paper --json` on pairs the
model was not trained on (docs/result.md). Of the threshold sets under which
no wrong answer would pass all four checks, the one passing the most right
answers is kept."""
import argparse
import itertools
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from eadreg_train.weights import WeightsFile  # noqa: E402

KEYS = [('fine_confidence', 'verify_min_fine_confidence'), ('inlier_ratio', 'verify_min_inlier_ratio'),
        ('structure_ratio', 'verify_min_structure_ratio'), ('weak_direction_support', 'verify_min_weak_direction')]


def main():
    a = argparse.ArgumentParser(description=__doc__)
    a.add_argument('model')
    a.add_argument('evals', nargs='+')
    a.add_argument('--dry-run', action='store_true', help='print, do not write the model')
    a.add_argument('--wrong-beyond-m', type=float, default=None,
                   help='count answers more than this far off (RTE, m) as wrong too: a margin below the success '
                        'threshold for near misses the calibration pairs do not show')
    a.add_argument('--slack', type=float, default=0.0,
                   help='give up at most this fraction of the right answers that could pass, for the strictest '
                        'thresholds (sum of threshold / median right value): keeps checks the calibration pairs '
                        'never needed but unseen scenes may (docs/result.md)')
    args = a.parse_args()
    pairs = [p for path in args.evals for p in json.load(open(path))['per_pair'] if p.get('status') != 'error']
    values = np.array([[p[k] for k, _ in KEYS] for p in pairs])
    right = np.array([bool(p['success']) and (args.wrong_beyond_m is None or p['rte_m'] <= args.wrong_beyond_m)
                      for p in pairs])
    if right.all() or not right.any():
        raise SystemExit(f'need right and wrong answers to calibrate, found {right.sum()} right of {len(pairs)}')
    # Candidate thresholds: 0 and quantiles of the right answers' values.
    grids = [np.unique(np.concatenate([[0.0], np.quantile(values[right, j], np.linspace(0, 1, 26))])) for j in range(len(KEYS))]
    safe = []  # (right answers passing, combo) of every set that keeps each wrong answer out
    for combo in itertools.product(*grids):
        passes = (values >= np.array(combo)).all(axis=1)
        if not passes[~right].any():
            safe.append((int(passes[right].sum()), combo))
    if not safe:
        raise SystemExit('no threshold set keeps every wrong answer out')
    most = max(n for n, _ in safe)
    if args.slack > 0:
        scale = np.maximum(np.median(values[right], axis=0), 1e-9)
        best = max(((n, c) for n, c in safe if n >= (1 - args.slack) * most),
                   key=lambda nc: (float((np.array(nc[1]) / scale).sum()), nc[0]))
    else:
        best = min(((n, c) for n, c in safe if n == most), key=lambda nc: sum(nc[1]))
    print(f'{len(pairs)} pairs, {right.sum()} right, {(~right).sum()} wrong; {best[0]} right answers pass, 0 wrong')
    for (field, key), value, j in zip(KEYS, best[1], range(len(KEYS))):
        wrong_max = values[~right, j].max()
        print(f'  {key} = {value:.4f}   (right: min {values[right, j].min():.3f}, median {np.median(values[right, j]):.3f}; '
              f'wrong: max {wrong_max:.3f}, median {np.median(values[~right, j]):.3f})')
    if args.dry_run:
        return
    w = WeightsFile.load(args.model)
    for (_, key), value in zip(KEYS, best[1]):
        w.set_float(key, float(value))
    w.save(args.model)
    print(f'wrote {args.model}')


if __name__ == '__main__':
    main()
