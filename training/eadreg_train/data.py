"""Pairs exported by `eadreg dump` (docs/dump-format.md): one folder per pair
holding .npy files. Everything geometric was computed by the C++ library;
this module only loads it and adds the Sinkhorn supervision (section 3.4)."""
import glob
import os

import numpy as np
import torch

from .geometry import sinkhorn_plan

SIDES = ('src', 'tgt')


def read_levels(pair_dir):
    with open(os.path.join(pair_dir, 'levels.txt')) as f:
        return [line.split()[0] for line in f if line.strip()]


def load_pair(pair_dir):
    levels = read_levels(pair_dir)
    pair = {'T': np.load(os.path.join(pair_dir, 'T_target_source.npy')).astype(np.float64), 'levels': levels}
    for level in levels:
        for side in SIDES:
            for what in ('xyz', 'desc', 'unc'):
                pair[f'{side}_{level}_{what}'] = np.load(os.path.join(pair_dir, f'{side}_{level}_{what}.npy'))
    for side in SIDES:
        pair[f'{side}_keep'] = np.load(os.path.join(pair_dir, f'{side}_{levels[0]}_keep.npy')).astype(bool)
    return pair


def sparse_supervision(src_xyz, tgt_xyz, T, top=8, scale=0.5):
    """Top entries of each row of the Sinkhorn plan between the GT-warped
    source and the target: (N, top) target indices and plan values."""
    R = torch.from_numpy(T[:3, :3]).float()
    t = torch.from_numpy(T[:3, 3]).float()
    src_gt = torch.from_numpy(src_xyz).float() @ R.T + t
    plan = sinkhorn_plan(src_gt.unsqueeze(0), torch.from_numpy(tgt_xyz).float().unsqueeze(0), scale=scale)[0]
    values, indices = torch.topk(plan, top, dim=1)
    return indices.numpy().astype(np.int64), values.numpy().astype(np.float32)


class PairSet(torch.utils.data.Dataset):
    def __init__(self, roots, limit=None, sinkhorn=True):
        dirs = []
        for root in roots:
            dirs += sorted(d for d in glob.glob(os.path.join(root, '*')) if os.path.isfile(os.path.join(d, 'levels.txt')))
        if limit:
            dirs = dirs[:limit]
        if not dirs:
            raise SystemExit(f'no dumped pairs under {roots}')
        self.pairs = []
        for d in dirs:
            p = load_pair(d)
            if sinkhorn:  # only the 'sinkhorn' C_gt needs the plan
                for level in p['levels'][1:]:
                    p[f'sup_{level}'] = sparse_supervision(p[f'src_{level}_xyz'], p[f'tgt_{level}_xyz'], p['T'])
            self.pairs.append(p)
        self.levels = self.pairs[0]['levels']

    def __len__(self):
        return len(self.pairs)

    def __getitem__(self, i):
        p = self.pairs[i]
        out = {'T': torch.from_numpy(p['T']).float()}
        for key, value in p.items():
            if key in ('T', 'levels'):
                continue
            if key.startswith('sup_'):
                out[key + '_idx'] = torch.from_numpy(value[0])
                out[key + '_val'] = torch.from_numpy(value[1])
            else:
                out[key] = torch.from_numpy(np.ascontiguousarray(value))
        return out
