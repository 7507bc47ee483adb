#!/usr/bin/env python3
"""Phase 1 of the learned backbone (docs/detector.md, docs/training.md):
trains the detector/descriptor backbone on `eadreg dump --dense` pairs with a
descriptor loss on ground-truth correspondences (InfoNCE on candidate pairs
within --pos-radius after the GT warp) and an uncertainty loss (HRegNet-like:
d/σ + log σ, d the GT-warped candidate's distance to the nearest candidate
of the other cloud), then exports the `backbone.*` tensors (batch norm folded)
and golden vectors. Run with Debian's /usr/bin/python3."""
import argparse
import glob
import json
import math
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from eadreg_train.backbone import Backbone, backbone_tensors  # noqa: E402
from eadreg_train.geometry import random_rotation  # noqa: E402
from eadreg_train.weights import WeightsFile  # noqa: E402


def parse_args():
    a = argparse.ArgumentParser(description=__doc__)
    a.add_argument('--train', nargs='+', required=True, help='folders of `eadreg dump --dense` pairs')
    a.add_argument('--val', nargs='*', default=[], help='folders of dense validation pairs (reach proxy per epoch)')
    a.add_argument('--out', required=True, help='output weights file (.eadw) with the backbone only')
    a.add_argument('--epochs', type=int, default=8)
    a.add_argument('--batch', type=int, default=4)
    a.add_argument('--lr', type=float, default=2e-3)
    a.add_argument('--local', default='16,32', help='local encoder widths')
    a.add_argument('--context', default='32,32', help='context encoder widths')
    a.add_argument('--dim', type=int, default=32, help='descriptor length D')
    a.add_argument('--sigma', default='32', help='hidden widths of the sigma MLP')
    a.add_argument('--pos-radius', type=float, default=0.5, help='candidate pairs closer than this after the GT warp are positives (m)')
    a.add_argument('--neg-radius', type=float, default=1.5, help='pairs farther than this are negatives (m)')
    a.add_argument('--tau', type=float, default=0.07, help='InfoNCE temperature')
    a.add_argument('--sigma-weight', type=float, default=0.2)
    a.add_argument('--sigma-clip', type=float, default=3.0, help='distances clipped here for the sigma loss (m)')
    a.add_argument('--augment-yaw', type=float, default=30.0, help='source clouds rotated by up to this yaw (deg)')
    a.add_argument('--augment-tilt', type=float, default=2.0)
    a.add_argument('--bn', action='store_true', help='batch norm in the CBR layers (folded at export; ~1.5x slower on a CPU)')
    a.add_argument('--loss-rows', type=int, default=512, help='candidates per cloud and step in the losses')
    a.add_argument('--time-budget', type=float, default=0, help='stop after this many seconds of training (0: none)')
    a.add_argument('--seed', type=int, default=1)
    a.add_argument('--threads', type=int, default=2)
    a.add_argument('--curves', default='')
    return a.parse_args()


def dense_dirs(roots):
    dirs = []
    for root in roots:
        dirs += sorted(d for d in glob.glob(os.path.join(root, '*')) if os.path.isfile(os.path.join(d, 'dense.txt')))
    if not dirs:
        raise SystemExit(f'no dense pairs (eadreg dump --dense) under {roots}')
    return dirs


def load_dense(d, keep_dense=False):
    """A dense pair with its neighbour offsets precomputed (a rotation of the
    cloud rotates them and keeps their norms, so augmentation is cheap)."""
    p = {'T': np.load(os.path.join(d, 'T_target_source.npy')).astype(np.float32)}
    raw = {}
    for side in ('src', 'tgt'):
        dense = np.load(os.path.join(d, f'{side}_dense.npy')).astype(np.float32)
        cand, local, context = (np.load(os.path.join(d, f'{side}_{w}.npy')).astype(np.int64) for w in ('cand', 'local', 'context'))
        xyz = dense[cand]
        p[f'{side}_xyz'] = xyz
        p[f'{side}_local_rel'] = dense[local] - xyz[:, None, :]
        p[f'{side}_context_rel'] = xyz[context] - xyz[:, None, :]
        p[f'{side}_context'] = context
        if keep_dense:
            raw.update({f'{side}_dense': dense, f'{side}_cand': cand, f'{side}_local': local, f'{side}_context': context})
    return (p, raw) if keep_dense else p


def stack(pairs, key):
    return torch.from_numpy(np.stack([p[key] for p in pairs]))


def batch_of(pairs):
    return {k: stack(pairs, k) for k in pairs[0]}


def augment(b, g, yaw, tilt):
    """Rotates each source cloud about its sensor origin; kNN and FPS are
    rotation invariant, so the dumped tables stay valid; the GT absorbs it."""
    for i in range(b['T'].shape[0]):
        R = random_rotation(g, yaw, tilt)
        for key in ('src_xyz', 'src_local_rel', 'src_context_rel'):
            b[key][i] = b[key][i] @ R.T
        b['T'][i, :3, :3] = b['T'][i, :3, :3] @ R.T
    return b


def forward_pair(net, b):
    cat = lambda k: torch.cat([b['src_' + k], b['tgt_' + k]])  # noqa: E731
    desc, sigma = net.forward_relative(cat('local_rel'), cat('context_rel'), cat('context'))
    B = b['T'].shape[0]
    return (desc[:B], sigma[:B], b['src_xyz']), (desc[B:], sigma[B:], b['tgt_xyz'])


def losses(src, tgt, T, args, g=None, rows=0):
    """InfoNCE both ways and the sigma loss, on `rows` sampled candidates per
    side (all when 0) against every candidate of the other side."""
    (sd, ss, sx), (td, ts, tx) = src, tgt
    warped = sx @ T[:, :3, :3].transpose(1, 2) + T[:, :3, 3].unsqueeze(1)
    M = sx.shape[1]
    pick = torch.randperm(M, generator=g)[:rows] if rows else torch.arange(M)

    def direction(a_xyz, a_desc, a_sigma, b_xyz, b_desc):
        dist = torch.cdist(a_xyz[:, pick], b_xyz)                 # (B, rows, M)
        pos = dist < args.pos_radius
        neg = dist > args.neg_radius
        sim = a_desc[:, pick] @ b_desc.transpose(1, 2) / args.tau
        has = pos.any(-1)
        l = torch.logsumexp(sim.masked_fill(~(pos | neg), -1e9), -1) - torch.logsumexp(sim.masked_fill(~pos, -1e9), -1)
        nce = (l * has).sum() / has.sum().clamp_min(1)
        d = dist.min(-1).values.clamp(max=args.sigma_clip)
        sig = a_sigma[:, pick]
        return nce, (d / sig + sig.log()).mean(), dist

    n1, s1, dist = direction(warped, sd, ss, tx, td)
    n2, s2, _ = direction(tx, td, ts, warped, sd)
    return 0.5 * (n1 + n2), 0.5 * (s1 + s2), dist


@torch.no_grad()
def reach_proxy(net, pairs, args, K=8, radius=1.0):
    """Among source candidates with a target candidate within `radius`, the
    fraction whose top-K descriptor neighbours hold one (candidate-level reach)."""
    net.eval()
    hits, total = 0, 0
    for i in range(0, len(pairs), args.batch):
        b = batch_of(pairs[i:i + args.batch])
        src, tgt = forward_pair(net, b)
        _, _, dist = losses(src, tgt, b['T'], args)
        d2 = -(src[0] @ tgt[0].transpose(1, 2))  # unit descriptors: nearest = most similar
        idx = d2.topk(K, dim=-1, largest=False).indices
        hit = (torch.gather(dist, 2, idx) < radius).any(-1)
        exists = (dist < radius).any(-1)
        hits += int((hit & exists).sum())
        total += int(exists.sum())
    net.train()
    return hits / max(total, 1)


def export(path, net, args, pair, meta):
    w = WeightsFile(path)
    w.set_string('descriptor_type', 'learned')
    w.set_int('descriptor_dim', args.dim)
    w.set_int('backbone_candidates', meta['candidates'])
    w.set_int('backbone_local_k', meta['local_k'])
    w.set_int('backbone_context_k', meta['context_k'])
    for name, tensor in backbone_tensors(net):
        w.add_tensor(name, tensor)
    w.save(path)
    golden = path[:-5] + '.golden.eadw' if path.endswith('.eadw') else path + '.golden'
    g = WeightsFile(golden)
    write_backbone_golden(g, net, pair)
    g.save(golden)
    return golden


def write_backbone_golden(g, net, raw):
    """One dumped target cloud through the backbone in eval mode: the C++ test
    recomputes the candidates and tables from the dense cloud and the outputs."""
    net.eval()
    with torch.no_grad():
        t = lambda k: torch.from_numpy(raw[k]).unsqueeze(0)  # noqa: E731
        desc, sigma = net(t('tgt_dense'), t('tgt_cand'), t('tgt_local'), t('tgt_context'))
    g.add_tensor('backbone_golden.dense', raw['tgt_dense'])
    for what in ('cand', 'local', 'context'):
        g.add_tensor(f'backbone_golden.{what}', raw[f'tgt_{what}'].astype(np.float32))
    g.add_tensor('backbone_golden.descriptors', desc[0].numpy())
    g.add_tensor('backbone_golden.sigma', sigma[0].numpy())


def read_meta(d):
    meta = {}
    for line in open(os.path.join(d, 'dense.txt')):
        k, v = line.split()
        meta[k] = int(v)
    return meta


def main():
    args = parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    t0 = time.time()
    train_dirs = dense_dirs(args.train)
    train = [load_dense(d) for d in train_dirs]
    val = [load_dense(d) for d in dense_dirs(args.val)] if args.val else []
    meta = read_meta(train_dirs[0])
    _, golden_raw = load_dense(dense_dirs(args.val)[0] if args.val else train_dirs[0], keep_dense=True)
    print(f'train pairs {len(train)}, val pairs {len(val)}, {meta}, loaded in {time.time() - t0:.0f} s', file=sys.stderr)
    widths = lambda s: tuple(int(x) for x in s.split(',') if x)  # noqa: E731
    net = Backbone(widths(args.local), widths(args.context), args.dim, widths(args.sigma), args.bn)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=max(1, args.epochs // 3), gamma=0.5)
    g = torch.Generator().manual_seed(args.seed)
    curves = []
    t_train = time.time()
    stop = False
    for epoch in range(args.epochs):
        order = torch.randperm(len(train), generator=g).tolist()
        sums = np.zeros(2)
        steps = 0
        for i in range(0, len(order) - args.batch + 1, args.batch):
            if args.time_budget:  # the learning rate halves at 1/2 and 3/4 of the budget
                frac = (time.time() - t_train) / args.time_budget
                for group in opt.param_groups:
                    group['lr'] = args.lr * (0.5 if frac > 0.5 else 1.0) * (0.5 if frac > 0.75 else 1.0)
            b = augment(batch_of([train[j] for j in order[i:i + args.batch]]), g, args.augment_yaw, args.augment_tilt)
            src, tgt = forward_pair(net, b)
            dl, sl, _ = losses(src, tgt, b['T'], args, g, args.loss_rows)
            loss = dl + args.sigma_weight * sl
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
            opt.step()
            sums += [float(dl), float(sl)]
            steps += 1
            if args.time_budget and time.time() - t_train > args.time_budget:
                stop = True
                break
        if not args.time_budget:
            sched.step()
        row = {'epoch': epoch + 1, 'desc_loss': sums[0] / max(steps, 1), 'sigma_loss': sums[1] / max(steps, 1),
               'seconds': time.time() - t0}
        if val:
            row['candidate_reach@8'] = reach_proxy(net, val, args)
        curves.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
        if stop:
            break
    net.eval()
    golden = export(args.out, net, args, golden_raw, meta)
    if args.curves:
        with open(args.curves, 'w') as f:
            json.dump(curves, f, indent=1)
    print(f'wrote {args.out} and {golden} in {time.time() - t0:.0f} s', file=sys.stderr)


if __name__ == '__main__':
    main()
