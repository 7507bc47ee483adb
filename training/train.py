#!/usr/bin/env python3
"""Trains the coarse predictor F_c and the fine denoiser F_f on pairs dumped
by `eadreg dump`, then exports the flat-binary model (batch norm folded) and
golden vectors. Run with Debian's /usr/bin/python3; docs/training.md."""
import argparse
import json
import os
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from eadreg_train import ddim, features  # noqa: E402
from eadreg_train.data import PairSet  # noqa: E402
from eadreg_train.geometry import random_rotation, rre_deg, rte_m, transform_loss  # noqa: E402
from eadreg_train.model import CorrespondenceNet  # noqa: E402
from eadreg_train.stages import coarse_stage, fine_diffusion_step, fine_stage  # noqa: E402


def parse_args():
    a = argparse.ArgumentParser(description=__doc__)
    a.add_argument('--train', nargs='+', required=True, help='folders of dumped pairs')
    a.add_argument('--val', nargs='*', default=[], help='folders of dumped validation pairs')
    a.add_argument('--out', required=True, help='output model (.eadw)')
    a.add_argument('--epochs', type=int, default=20)
    a.add_argument('--batch', type=int, default=8)
    a.add_argument('--lr', type=float, default=1e-3)
    a.add_argument('--lr-step', type=int, default=0,
                   help='halve the learning rate every this many epochs (the paper: 10 of 50, batch 16); '
                        '0 = every quarter of the epochs')
    a.add_argument('--limit', type=int, default=0, help='use at most this many training pairs')
    a.add_argument('--K-coarse', type=int, default=8)
    a.add_argument('--K-fine', type=int, default=3)
    a.add_argument('--steps', type=int, default=3, help='DDIM sampling steps S')
    a.add_argument('--T', type=int, default=1000)
    a.add_argument('--schedule', default='cosine')
    a.add_argument('--time-dim', type=int, default=16)
    a.add_argument('--logit-scale', type=float, default=5.0)
    a.add_argument('--alpha', type=float, default=4.0, help='rotation loss weight (eq. 16)')
    a.add_argument('--aux', type=float, default=1.0, help='weight of the match and confidence losses')
    a.add_argument('--teacher', type=float, default=0.5, help='probability the fine stage starts from a perturbed GT')
    a.add_argument('--own-state', type=float, default=0.0,
                   help='probability that F_f is trained on the state its own earlier DDIM step hands it (docs/training.md)')
    a.add_argument('--c-gt', default='nearest', choices=('nearest', 'sinkhorn'),
                   help='C_gt of the fine stage (section 3.4): nearest candidate to the GT-warped source, or the OT plan')
    a.add_argument('--seed', type=int, default=1)
    a.add_argument('--threads', type=int, default=0)
    a.add_argument('--augment-yaw', type=float, default=180.0,
                   help='rotate half the source clouds by up to this yaw (deg); 0 for learned descriptors, which are not '
                        'rotation invariant (augment at dump time instead: eadreg dump --augment-yaw)')
    a.add_argument('--backbone', default='',
                   help='the train_backbone.py export the dumps were made with: its backbone goes into the model')
    a.add_argument('--curves', default='', help='write learning curves (json) here')
    return a.parse_args()


def match_losses(dist, weights, confidence, valid, radius):
    """Auxiliary supervision (not in the paper, docs/training.md): candidates
    within `radius` of the GT-warped source are positives; the softmax mass on
    them is pushed up and the confidence learns whether any exists."""
    pos = (dist < radius).float()
    has = (pos.sum(-1) > 0).float() * valid
    mass = (weights * pos).sum(-1).clamp_min(1e-6)
    ce = -(torch.log(mass) * has).sum() / has.sum().clamp_min(1.0)
    bce = torch.nn.functional.binary_cross_entropy(confidence.clamp(1e-6, 1 - 1e-6), has, reduction='none')
    bce = (bce * valid).sum() / valid.sum().clamp_min(1.0)
    return ce + bce


def augment(batch, generator, levels, max_yaw=180.0):
    """Random rotation of the source frame about the sensor origin: rotation
    invariant descriptors stay valid, the GT changes accordingly. max_yaw 0
    turns it off (learned descriptors are not rotation invariant)."""
    if max_yaw <= 0:
        return batch
    B = batch['T'].shape[0]
    for b in range(B):
        R = random_rotation(generator, max_yaw, 3.0) if torch.rand(1, generator=generator) < 0.5 else torch.eye(3)
        for level in levels:
            batch[f'src_{level}_xyz'][b] = batch[f'src_{level}_xyz'][b] @ R.T
        T = batch['T'][b]
        T[:3, :3] = T[:3, :3] @ R.T
    return batch


def perturbed_start(R_gt, t_gt, generator):
    """Per pair, a start near the truth: yaw up to 3 deg, roll and pitch up to
    1 deg, translation up to 1.5 m per axis, each scaled by one U(0, 1) draw so
    that small and large errors are both seen (as after a good or a rough
    coarse stage)."""
    B = R_gt.shape[0]
    R, t = R_gt.clone(), t_gt.clone()
    for b in range(B):
        scale = float(torch.rand(1, generator=generator))
        R[b] = random_rotation(generator, 3.0 * scale, 1.0 * scale) @ R_gt[b]
        t[b] = t_gt[b] + (torch.rand(3, generator=generator) * 2 - 1) * 1.5 * scale
    return R, t


def fine_losses(out, batch, level, cfg, R_gt, t_gt):
    """Per fine level: the transform loss (eq. 16-18) on the step's SVD, the
    diffusion loss (eq. 20) and a confidence cross-entropy (whether any
    candidate lies within 0.5 m of the GT-warped source)."""
    diff = ((out['c0'] - out['c_gt']) ** 2).mean()
    warped_gt = batch[f'src_{level}_xyz'] @ R_gt.transpose(1, 2) + t_gt.unsqueeze(1)
    d = (warped_gt.unsqueeze(2) - out['cand']).norm(dim=-1)
    has = (d.min(-1).values < 0.5).float()
    bce = torch.nn.functional.binary_cross_entropy(out['confidence'].clamp(1e-6, 1 - 1e-6), has)
    return transform_loss(out['R'], out['t'], R_gt, t_gt, cfg['alpha']) + diff + cfg['aux'] * bce


def run_batch(nets, batch, cfg, schedule, generator, train):
    coarse_net, fine_net = nets
    levels = cfg['levels']
    R_gt, t_gt = batch['T'][:, :3, :3], batch['T'][:, :3, 3]
    c = coarse_stage(coarse_net, batch, levels[0], cfg['K_coarse'])
    loss = transform_loss(c['R'], c['t'], R_gt, t_gt, cfg['alpha'])
    sx = batch[f'src_{levels[0]}_xyz']
    gt_src = sx @ R_gt.transpose(1, 2) + t_gt.unsqueeze(1)
    dist = (gt_src.unsqueeze(2) - c['cand']).norm(dim=-1)
    loss = loss + cfg['aux'] * match_losses(dist, c['weights'], c['confidence'], c['keep'].float(), 1.0)
    R, t = c['R'].detach(), c['t'].detach()
    if not train:
        for level in levels[1:]:
            R, t = fine_stage(fine_net, batch, level, cfg['K_fine'], R, t, schedule, cfg['time_dim'], cfg['logit_scale'],
                              cfg['steps'], generator=generator, state=cfg.get('fine_state', 'real'),
                              geometry=cfg.get('fine_geometry', 'rebuilt'))
        return loss, (c['R'].detach(), c['t'].detach()), (R, t)
    # Diffusion training (eq. 20): each pair's fine stage starts from its
    # coarse answer or, with probability `teacher`, from a perturbed truth.
    R_p, t_p = perturbed_start(R_gt, t_gt, generator)
    use_p = (torch.rand(R.shape[0], generator=generator) < cfg['teacher']).view(-1, 1, 1)
    R = torch.where(use_p, R_p, R)
    t = torch.where(use_p.view(-1, 1), t_p, t)
    fine_terms = []
    for level in levels[1:]:
        out = fine_diffusion_step(fine_net, batch, level, cfg['K_fine'], R, t, schedule, cfg['time_dim'],
                                  cfg['logit_scale'], generator, cfg['c_gt'], cfg['own_state'],
                                  cfg.get('fine_geometry', 'rebuilt'))
        fine_terms.append(fine_losses(out, batch, level, cfg, R_gt, t_gt))
        R, t = out['R'].detach(), out['t'].detach()
    loss = loss + sum(fine_terms) / len(fine_terms)
    return loss, (c['R'].detach(), c['t'].detach()), (R, t)


def validation_errors(nets, loader, cfg, schedule):
    """Per validation pair (coarse RRE, coarse RTE, fine RRE, fine RTE), the
    fine stage shown cfg's 'fine_state' (default: the real C_t)."""
    for n in nets:
        n.eval()
    rows = []
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for batch in loader:
            _, (Rc, tc), (Rf, tf) = run_batch(nets, batch, cfg, schedule, g, train=False)
            R_gt, t_gt = batch['T'][:, :3, :3], batch['T'][:, :3, 3]
            for i in range(R_gt.shape[0]):
                rows.append((float(rre_deg(Rc[i], R_gt[i])), float(rte_m(tc[i], t_gt[i])),
                             float(rre_deg(Rf[i], R_gt[i])), float(rte_m(tf[i], t_gt[i]))))
    for n in nets:
        n.train()
    return rows


def evaluate(nets, loader, cfg, schedule):
    rows = validation_errors(nets, loader, cfg, schedule)
    ok_c = [r for r in rows if r[0] < 5 and r[1] < 2]
    ok_f = [r for r in rows if r[2] < 5 and r[3] < 2]
    mean = lambda xs: sum(xs) / len(xs) if xs else float('nan')  # noqa: E731
    return {'pairs': len(rows), 'coarse_recall': len(ok_c) / max(len(rows), 1),
            'fine_recall': len(ok_f) / max(len(rows), 1),
            'fine_rte_m': mean([r[3] for r in ok_f]), 'fine_rre_deg': mean([r[2] for r in ok_f])}


def fit(nets, train_set, cfg, schedule, epochs, batch_size, lr, lr_step, seed, augment_yaw, val_loader=None, t0=None):
    """Adam on F_c and F_f together, the rate halved every `lr_step` epochs,
    gradient norm clipped at 10; one json row per epoch on stderr (with the
    validation figures when `val_loader` is given). Returns the rows."""
    t0 = time.time() if t0 is None else t0
    params = [p for n in nets for p in n.parameters()]
    opt = torch.optim.Adam(params, lr=lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=lr_step, gamma=0.5)
    g = torch.Generator().manual_seed(seed)
    loader = torch.utils.data.DataLoader(train_set, batch_size=batch_size, shuffle=True, generator=g, drop_last=True)
    curves = []
    for epoch in range(epochs):
        total, count = 0.0, 0
        for batch in loader:
            batch = augment(batch, g, cfg['levels'], augment_yaw)
            loss, _, _ = run_batch(nets, batch, cfg, schedule, g, train=True)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 10.0)
            opt.step()
            total += float(loss)
            count += 1
        sched.step()
        row = {'epoch': epoch + 1, 'loss': total / max(count, 1), 'seconds': time.time() - t0}
        if val_loader:
            row.update(evaluate(nets, val_loader, cfg, schedule))
        curves.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
    return curves


def main():
    args = parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    t0 = time.time()
    sinkhorn = args.c_gt == 'sinkhorn'
    train_set = PairSet(args.train, args.limit or None, sinkhorn)
    val_set = PairSet(args.val, sinkhorn=sinkhorn) if args.val else None
    levels = train_set.levels
    D = train_set.pairs[0][f'src_{levels[0]}_desc'].shape[1]
    print(f'train pairs {len(train_set)}, val pairs {len(val_set) if val_set else 0}, levels {levels}, D={D}, '
          f'loaded in {time.time() - t0:.0f} s', file=sys.stderr)
    cfg = {'levels': levels, 'K_coarse': args.K_coarse, 'K_fine': args.K_fine, 'alpha': args.alpha, 'aux': args.aux,
           'teacher': args.teacher, 'time_dim': args.time_dim, 'logit_scale': args.logit_scale, 'steps': args.steps,
           'c_gt': args.c_gt, 'own_state': args.own_state}
    schedule = {'alpha_bar': ddim.alpha_bar(args.T, args.schedule)}
    coarse_net = CorrespondenceNet(features.coarse_channels(D))
    fine_net = CorrespondenceNet(1 + args.time_dim + features.fine_channels(D))
    val_loader = torch.utils.data.DataLoader(val_set, batch_size=args.batch) if val_set else None
    curves = fit((coarse_net, fine_net), train_set, cfg, schedule, args.epochs, args.batch, args.lr,
                 args.lr_step or max(1, args.epochs // 4), args.seed, args.augment_yaw, val_loader, t0)
    coarse_net.eval()
    fine_net.eval()
    from eadreg_train.export import export_model
    export_model(args.out, coarse_net, fine_net, cfg, args, D, levels, train_set)
    if args.curves:
        with open(args.curves, 'w') as f:
            json.dump(curves, f, indent=1)
    print(f'wrote {args.out} in {time.time() - t0:.0f} s', file=sys.stderr)


if __name__ == '__main__':
    main()
