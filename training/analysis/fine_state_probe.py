#!/usr/bin/env python3
"""Does the fine stage's diffusion state matter when only the state carries a
level's progress? Trains F_c and F_f as train.py does (eq. 16-20, own-state
training) with F_G^t either re-built at every step (Algorithm 1 as shipped)
or fixed at the level's start, then runs the fine stage on validation dumps
with C_t real, zeroed and fresh noise at every step (docs/ablations.md,
session 20). Run with Debian's /usr/bin/python3."""
import argparse
import json
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
from eadreg_train import ddim, features  # noqa: E402
from eadreg_train.data import PairSet  # noqa: E402
from eadreg_train.geometry import rre_deg, rte_m  # noqa: E402
from eadreg_train.model import CorrespondenceNet  # noqa: E402
from eadreg_train.stages import FINE_GEOMETRIES, FINE_STATES, coarse_stage, fine_stage  # noqa: E402
from train import run_batch  # noqa: E402


def evaluate(nets, pairs, cfg, schedule, state):
    """Per pair (coarse RTE, RRE, fine RTE, RRE) with F_f shown `state`."""
    coarse_net, fine_net = nets
    levels = cfg['levels']
    rows = []
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for batch in torch.utils.data.DataLoader(pairs, batch_size=8):
            R_gt, t_gt = batch['T'][:, :3, :3], batch['T'][:, :3, 3]
            c = coarse_stage(coarse_net, batch, levels[0], cfg['K_coarse'])
            R, t = c['R'], c['t']
            for level in levels[1:]:
                R, t = fine_stage(fine_net, batch, level, cfg['K_fine'], R, t, schedule, cfg['time_dim'],
                                  cfg['logit_scale'], cfg['steps'], generator=g, state=state,
                                  geometry=cfg['fine_geometry'])
            for i in range(R_gt.shape[0]):
                rows.append((float(rte_m(c['t'][i], t_gt[i])), float(rre_deg(c['R'][i], R_gt[i])),
                             float(rte_m(t[i], t_gt[i])), float(rre_deg(R[i], R_gt[i]))))
    ok = [r for r in rows if r[2] < 2 and r[3] < 5]
    mean = lambda xs: sum(xs) / len(xs) if xs else float('nan')  # noqa: E731
    return {'pairs': len(rows), 'recall': len(ok) / max(len(rows), 1),
            'coarse_rte_m': mean([r[0] for r in rows]), 'fine_rte_m': mean([r[2] for r in rows]),
            'fine_rre_deg': mean([r[3] for r in rows]), 'fine_rte_ok_m': mean([r[2] for r in ok]),
            'fine_rre_ok_deg': mean([r[3] for r in ok])}


def main():
    a = argparse.ArgumentParser(description=__doc__)
    a.add_argument('--train', nargs='+', required=True)
    a.add_argument('--val', nargs='+', required=True)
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
    params = [p for n in nets for p in n.parameters()]
    opt = torch.optim.Adam(params, lr=1e-3)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=max(1, args.epochs // 4), gamma=0.5)
    g = torch.Generator().manual_seed(args.seed)
    loader = torch.utils.data.DataLoader(train_set, batch_size=8, shuffle=True, generator=g, drop_last=True)
    for epoch in range(args.epochs):
        total, count = 0.0, 0
        for batch in loader:
            loss, _, _ = run_batch(nets, batch, cfg, schedule, g, train=True)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 10.0)
            opt.step()
            total, count = total + float(loss), count + 1
        sched.step()
        print(json.dumps({'epoch': epoch + 1, 'loss': total / max(count, 1), 'seconds': round(time.time() - t0)}),
              file=sys.stderr, flush=True)
    for n in nets:
        n.eval()
    results = {'geometry': args.geometry, 'train_pairs': len(train_set), 'epochs': args.epochs, 'steps': args.steps,
               'states': {state: evaluate(nets, val_set, cfg, schedule, state) for state in FINE_STATES}}
    with open(args.out, 'w') as f:
        json.dump(results, f, indent=1)
    print(json.dumps(results), flush=True)


if __name__ == '__main__':
    main()
