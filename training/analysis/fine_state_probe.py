#!/usr/bin/env python3
"""Does the fine stage's diffusion state matter when only the state carries a
level's progress? Trains F_c and F_f with train.py's fit (eq. 16-20,
own-state training) with F_G^t either re-built at every step (Algorithm 1 as
shipped) or fixed at the level's start, then runs the fine stage on
validation dumps (and the KITTI evaluation pairs, with --kitti) with C_t
real, zeroed and fresh noise at every step (docs/ablations.md, session 20). Run with Debian's /usr/bin/python3."""
import argparse
import json
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
from eadreg_train import ddim, features  # noqa: E402
from eadreg_train.data import PairSet  # noqa: E402
from eadreg_train.model import CorrespondenceNet  # noqa: E402
from eadreg_train.stages import FINE_GEOMETRIES, FINE_STATES  # noqa: E402
from train import fit, validation_errors  # noqa: E402


def summary(nets, loader, cfg, schedule, state):
    """Recall (< 2 m, < 5°) and mean errors, over all pairs and over the registered ones."""
    rows = validation_errors(nets, loader, dict(cfg, fine_state=state), schedule)  # (c RRE, c RTE, f RRE, f RTE)
    ok = [r for r in rows if r[3] < 2 and r[2] < 5]
    mean = lambda xs: sum(xs) / len(xs) if xs else float('nan')  # noqa: E731
    return {'pairs': len(rows), 'recall': len(ok) / max(len(rows), 1),
            'coarse_rte_m': mean([r[1] for r in rows]), 'fine_rte_m': mean([r[3] for r in rows]),
            'fine_rre_deg': mean([r[2] for r in rows]), 'fine_rte_ok_m': mean([r[3] for r in ok]),
            'fine_rre_ok_deg': mean([r[2] for r in ok])}


def main():
    a = argparse.ArgumentParser(description=__doc__)
    a.add_argument('--train', nargs='+', required=True)
    a.add_argument('--val', nargs='+', required=True)
    a.add_argument('--kitti', default='', help='dumped KITTI pairs (00_eval), evaluated on their own; never trained on')
    a.add_argument('--geometry', choices=FINE_GEOMETRIES, required=True)
    a.add_argument('--epochs', type=int, default=12)
    a.add_argument('--steps', type=int, default=6)
    a.add_argument('--threads', type=int, default=1)
    a.add_argument('--seed', type=int, default=1)
    a.add_argument('--out', required=True, help='results (json)')
    args = a.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    t0 = time.time()
    train_set, val_set = PairSet(args.train, sinkhorn=False), PairSet(args.val, sinkhorn=False)
    levels = train_set.levels
    D = train_set.pairs[0][f'src_{levels[0]}_desc'].shape[1]
    # train.py's defaults, as reproduce.sh runs it (--own-state 1.0, no rotations for learned descriptors).
    cfg = {'levels': levels, 'K_coarse': 8, 'K_fine': 3, 'alpha': 4.0, 'aux': 1.0, 'teacher': 0.5, 'time_dim': 16,
           'logit_scale': 5.0, 'steps': args.steps, 'c_gt': 'nearest', 'own_state': 1.0,
           'fine_geometry': args.geometry}
    schedule = {'alpha_bar': ddim.alpha_bar(1000, 'cosine')}
    nets = (CorrespondenceNet(features.coarse_channels(D)), CorrespondenceNet(1 + 16 + features.fine_channels(D)))
    fit(nets, train_set, cfg, schedule, args.epochs, 8, 1e-3, max(1, args.epochs // 4), args.seed, 0.0, t0=t0)
    for n in nets:
        n.eval()
    val_loader = torch.utils.data.DataLoader(val_set, batch_size=8)
    results = {'geometry': args.geometry, 'train_pairs': len(train_set), 'epochs': args.epochs, 'steps': args.steps,
               'states': {state: summary(nets, val_loader, cfg, schedule, state) for state in FINE_STATES}}
    if args.kitti:
        kitti_loader = torch.utils.data.DataLoader(PairSet([args.kitti], sinkhorn=False), batch_size=8)
        results['kitti'] = {state: summary(nets, kitti_loader, cfg, schedule, state) for state in FINE_STATES}
    with open(args.out, 'w') as f:
        json.dump(results, f, indent=1)
    print(json.dumps(results), flush=True)


if __name__ == '__main__':
    main()
