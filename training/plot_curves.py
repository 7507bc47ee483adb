#!/usr/bin/env python3
"""Plots the learning curves written by train.py --curves as a PNG."""
import json
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402


def main():
    rows = json.load(open(sys.argv[1]))
    epochs = [r['epoch'] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    axes[0].plot(epochs, [r['loss'] for r in rows], marker='o')
    axes[0].set_xlabel('epoch')
    axes[0].set_ylabel('training loss (eq. 16 + 19 + auxiliary)')
    axes[0].grid(alpha=0.3)
    if 'fine_recall' in rows[0]:
        axes[1].plot(epochs, [100 * r['coarse_recall'] for r in rows], marker='o', label='coarse recall (%)')
        axes[1].plot(epochs, [100 * r['fine_recall'] for r in rows], marker='o', label='fine recall (%)')
        ax2 = axes[1].twinx()
        ax2.plot(epochs, [r['fine_rte_m'] for r in rows], color='gray', linestyle='--', label='fine RTE (m)')
        ax2.set_ylabel('fine RTE over successes (m)')
        axes[1].set_xlabel('epoch')
        axes[1].set_ylabel('recall on validation pairs (%)')
        axes[1].legend(loc='lower right')
        axes[1].grid(alpha=0.3)
    fig.suptitle('eadreg training (paper preset stages, no consistency gate or ICP)')
    fig.tight_layout()
    fig.savefig(sys.argv[2], dpi=90)


if __name__ == '__main__':
    main()
