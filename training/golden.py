#!/usr/bin/env python3
"""Regenerates the golden vectors of an exported model from one dumped pair:
    /usr/bin/python3 training/golden.py models/eadreg.eadw DUMP_DIR [--backbone BACKBONE.eadw]
(--backbone: copy that backbone's own golden vectors in, as train.py does.)"""
import argparse
import os
import sys
from types import SimpleNamespace

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from eadreg_train.data import PairSet  # noqa: E402
from eadreg_train.export import load_folded, write_golden  # noqa: E402


def main():
    a = argparse.ArgumentParser(description=__doc__)
    a.add_argument('model')
    a.add_argument('dump')
    a.add_argument('--backbone', default='', help="the learned backbone's weights (its .golden.eadw is copied in)")
    args = a.parse_args()
    w, coarse, fine = load_folded(args.model)
    dataset = PairSet([args.dump], limit=1)
    cfg = {'K_coarse': w.get('coarse_k'), 'K_fine': w.get('fine_k'), 'steps': w.get('sampling_steps'),
           'time_dim': w.get('time_embedding_dim'), 'logit_scale': w.get('fine_logit_scale')}
    hyper = SimpleNamespace(T=w.get('training_steps'), schedule=w.get('noise_schedule'))
    write_golden(args.model[:-5] + '.golden.eadw', coarse, fine, cfg, hyper, dataset.levels, dataset, args.backbone)


if __name__ == '__main__':
    main()
