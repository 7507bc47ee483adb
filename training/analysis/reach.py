#!/usr/bin/env python3
"""How often the coarse stage's true match is within reach (docs/ablations.md):
the fraction of coarse source superpoints whose top-K descriptor candidates
include a target superpoint within RADIUS metres after the ground-truth warp.
Reads pairs dumped by `eadreg dump`; with and without the BGMM masks."""
import argparse
import glob
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
from eadreg_train.data import load_pair  # noqa: E402


def reach(pair, K, radius, use_masks):
    lv = pair['levels'][0]
    sx, tx = pair[f'src_{lv}_xyz'], pair[f'tgt_{lv}_xyz']
    sd, td = pair[f'src_{lv}_desc'], pair[f'tgt_{lv}_desc']
    skeep = pair['src_keep'] if use_masks else np.ones(len(sx), bool)
    tkeep = pair['tgt_keep'] if use_masks else np.ones(len(tx), bool)
    T = pair['T']
    warped = sx @ T[:3, :3].T + T[:3, 3]
    d2 = ((sd[:, None, :] - td[None, :, :]) ** 2).sum(-1)
    d2[:, ~tkeep] = np.inf
    K = min(K, int(tkeep.sum()))
    idx = np.argsort(d2, axis=1, kind='stable')[:, :K]
    dist = np.linalg.norm(warped[:, None, :] - tx[idx], axis=-1)
    hit = (dist < radius).any(1)
    exists = (np.linalg.norm(warped[:, None, :] - tx[None, tkeep], axis=-1) < radius).any(1)
    # Among the kept sources: true match in the top K, and any target within reach at all.
    return hit[skeep].mean(), exists[skeep].mean(), int(skeep.sum()), hit[skeep].sum()


def main():
    a = argparse.ArgumentParser(description=__doc__)
    a.add_argument('dumps', nargs='+')
    a.add_argument('--K', type=int, default=8)
    a.add_argument('--radius', type=float, default=1.0)
    args = a.parse_args()
    dirs = sorted(d for root in args.dumps for d in glob.glob(os.path.join(root, '*')) if os.path.isfile(os.path.join(d, 'levels.txt')))
    for use_masks in (False, True):
        rows = [reach(load_pair(d), args.K, args.radius, use_masks) for d in dirs]
        r = np.array([x[0] for x in rows])
        e = np.array([x[1] for x in rows])
        print(f"{'with' if use_masks else 'without'} BGMM: pairs {len(rows)}, kept sources {np.mean([x[2] for x in rows]):.0f}, "
              f"reach@K={args.K} {100 * r.mean():.1f}% (min {100 * r.min():.1f}%), true matches per pair {np.mean([x[3] for x in rows]):.1f}, "
              f"any target within {args.radius} m {100 * e.mean():.1f}%")


if __name__ == '__main__':
    main()
