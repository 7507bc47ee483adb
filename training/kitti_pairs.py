#!/usr/bin/env python3
"""Writes the KITTI training pair list: every (i, j) with gap 5..15 frames and
both frames in 0..MAX (the training split of ../shared/data/kitti00 is frames
0-55), ground truth from poses and calib, replaced by the refined pair list
where that has the pair. Output: HRegNet's format (src dst + 3x4 row-major)."""
import argparse

import numpy as np


def read_matrix_lines(path):
    out = []
    for line in open(path):
        v = [float(x) for x in line.split()]
        if len(v) == 12:
            T = np.eye(4)
            T[:3, :] = np.array(v).reshape(3, 4)
            out.append(T)
    return out


def main():
    a = argparse.ArgumentParser(description=__doc__)
    a.add_argument('root')
    a.add_argument('--seq', default='00')
    a.add_argument('--max-frame', type=int, default=55)
    a.add_argument('--min-gap', type=int, default=5)
    a.add_argument('--max-gap', type=int, default=15)
    a.add_argument('--refined', default='', help='pair list whose transforms override the poses')
    a.add_argument('--out', required=True)
    args = a.parse_args()
    poses = read_matrix_lines(f'{args.root}/poses/{args.seq}.txt')
    Tr = np.eye(4)
    for line in open(f'{args.root}/sequences/{args.seq}/calib.txt'):
        if line.startswith('Tr:'):
            Tr[:3, :] = np.array([float(x) for x in line.split()[1:]]).reshape(3, 4)
    refined = {}
    if args.refined:
        for line in open(args.refined):
            v = line.split()
            if len(v) == 14:
                T = np.eye(4)
                T[:3, :] = np.array([float(x) for x in v[2:]]).reshape(3, 4)
                refined[(int(v[0]), int(v[1]))] = T
    with open(args.out, 'w') as f:
        for i in range(args.max_frame + 1):
            for j in range(i + args.min_gap, min(i + args.max_gap, args.max_frame) + 1):
                T = refined.get((i, j))
                if T is None:
                    T = np.linalg.inv(Tr) @ np.linalg.inv(poses[j]) @ poses[i] @ Tr
                f.write(f'{i} {j} ' + ' '.join(repr(float(x)) for x in T[:3, :].reshape(-1)) + '\n')


if __name__ == '__main__':
    main()
