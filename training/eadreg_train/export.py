"""Export: the flat-binary model with batch norm folded (docs/weights-format.md)
and golden vectors that tests/test_golden.cpp replays through the C++ code."""
import numpy as np
import torch

from . import ddim, features
from .model import folded_tensors
from .stages import coarse_stage, fine_stage
from .backbone import copy_backbone
from .weights import WeightsFile

GOLDEN_SOURCES = 64


def export_model(path, coarse_net, fine_net, cfg, args, D, levels, dataset):
    w = WeightsFile(path)
    w.set_int_list('levels', [int(dataset.pairs[0][f'src_{lv}_xyz'].shape[0]) for lv in levels])
    w.set_int('coarse_k', cfg['K_coarse'])
    w.set_int('fine_k', cfg['K_fine'])
    w.set_int('sampling_steps', cfg['steps'])
    w.set_int('training_steps', args.T)
    w.set_string('noise_schedule', args.schedule)
    w.set_float('ddim_eta', 0.0)
    w.set_int('time_embedding_dim', cfg['time_dim'])
    w.set_string('descriptor_type', 'fpfh')
    w.set_int('descriptor_dim', D)
    backbone = getattr(args, 'backbone', '')
    if backbone:  # the learned backbone the dumps were made with (docs/detector.md)
        source = WeightsFile.load(backbone)
        if int(source.get('descriptor_dim')) != D:
            raise SystemExit(f'{backbone}: descriptor_dim {source.get("descriptor_dim")}, the dumps hold {D}-d descriptors')
        copy_backbone(source, w)
    w.set_int('feature_layout_version', features.FEATURE_LAYOUT_VERSION)
    w.set_float('fine_logit_scale', cfg['logit_scale'])
    for name, tensor in folded_tensors(coarse_net, 'coarse') + folded_tensors(fine_net, 'fine'):
        w.add_tensor(name, tensor)
    w.save(path)
    golden = path[:-5] + '.golden.eadw' if path.endswith('.eadw') else path + '.golden'
    write_golden(golden, coarse_net, fine_net, cfg, args, levels, dataset, backbone)


def write_golden(path, coarse_net, fine_net, cfg, args, levels, dataset, backbone=''):
    """One pair through both stages, in eval mode, with every intermediate the
    C++ side must reproduce."""
    g = WeightsFile(path)
    item = dataset[0]
    batch = {k: v.unsqueeze(0) for k, v in item.items()}
    g.set_int('coarse_k', cfg['K_coarse'])
    g.set_int('fine_k', cfg['K_fine'])
    for side in ('src', 'tgt'):
        for lv_i, lv in enumerate(levels[:2]):
            for what in ('xyz', 'desc', 'unc'):
                g.add_tensor(f'{side}.{lv_i}.{what}', batch[f'{side}_{lv}_{what}'][0].numpy())
        g.add_tensor(f'{side}.keep', batch[f'{side}_keep'][0].float().numpy())
    with torch.no_grad():
        c = coarse_stage(coarse_net, batch, levels[0], cfg['K_coarse'])
        sx, sd, su = (batch[f'src_{levels[0]}_{w}'] for w in ('xyz', 'desc', 'unc'))
        tx, td, tu = (batch[f'tgt_{levels[0]}_{w}'] for w in ('xyz', 'desc', 'unc'))
        x, _ = features.coarse_features(sx, tx, sd, td, su, tu, c['idx'], batch['src_keep'], batch['tgt_keep'])
        g.add_tensor('coarse.candidates', c['idx'][0].float().numpy())
        # The first GOLDEN_SOURCES source points' columns keep the file small.
        g.add_tensor('coarse.input_head', x[0, :, :GOLDEN_SOURCES * cfg['K_coarse']].numpy())
        logits, weights, conf = coarse_net(x, cfg['K_coarse'])
        g.add_tensor('coarse.logits', logits[0].numpy())
        g.add_tensor('coarse.weights', weights[0].numpy())
        g.add_tensor('coarse.confidence', conf[0].numpy())
        T = np.eye(4, dtype=np.float32)
        T[:3, :3] = c['R'][0].numpy()
        T[:3, 3] = c['t'][0].numpy()
        g.add_tensor('coarse.T', T)
        # Every step of Algorithm 1 at the first fine level, from python's
        # coarse transform and a seeded C_T.
        schedule = {'alpha_bar': ddim.alpha_bar(args.T, args.schedule)}
        steps = ddim.sampling_timesteps(args.T, cfg['steps'])
        gen = torch.Generator().manual_seed(0)
        record = []
        fine_stage(fine_net, batch, levels[1], cfg['K_fine'], c['R'], c['t'], schedule, cfg['time_dim'],
                   cfg['logit_scale'], cfg['steps'], generator=gen, on_step=lambda s, out: record.append(out))
        g.set_int('fine.steps', len(steps))
        g.add_tensor('fine.candidates', record[0]['idx'][0].float().numpy())
        for s, out in enumerate(record):
            g.set_int(f'fine.{s}.timestep', steps[s])
            g.add_tensor(f'fine.{s}.x_t', out['x_t'][0].numpy())
            g.add_tensor(f'fine.{s}.c0', out['c0'][0].numpy())
            g.add_tensor(f'fine.{s}.confidence', out['confidence'][0].numpy())
            T = np.eye(4, dtype=np.float32)
            T[:3, :3] = out['R'][0].numpy()
            T[:3, 3] = out['t'][0].numpy()
            g.add_tensor(f'fine.{s}.T', T)
    if backbone:  # the backbone's own golden vectors (train_backbone.py), replayed by the same test
        golden = WeightsFile.load(backbone[:-5] + '.golden.eadw' if backbone.endswith('.eadw') else backbone + '.golden')
        for name, array in golden.tensors.items():
            if name.startswith('backbone_golden.'):
                g.add_tensor(name, array)
    g.save(path)


def load_folded(path):
    """Networks rebuilt from an exported (folded) model, batch norm as the
    identity, so golden vectors can be regenerated from a shipped file."""
    from .model import CorrespondenceNet
    w = WeightsFile.load(path)

    def build(prefix):
        trunk = []
        while f'{prefix}.trunk.{len(trunk)}.weight' in w.tensors:
            trunk.append(w.tensors[f'{prefix}.trunk.{len(trunk)}.weight'].shape[0])
        conf = []
        while f'{prefix}.confidence.{len(conf) + 1}.weight' in w.tensors:
            conf.append(w.tensors[f'{prefix}.confidence.{len(conf)}.weight'].shape[0])
        net = CorrespondenceNet(w.tensors[f'{prefix}.trunk.0.weight'].shape[1], tuple(trunk), tuple(conf))
        with torch.no_grad():
            layers = [(layer, f'{prefix}.trunk.{i}') for i, layer in enumerate(net.trunk)]
            layers += [(layer, f'{prefix}.confidence.{i}') for i, layer in enumerate(net.confidence)]
            for layer, name in layers:
                layer[0].weight.copy_(torch.from_numpy(w.tensors[name + '.weight']).unsqueeze(-1))
                layer[0].bias.copy_(torch.from_numpy(w.tensors[name + '.bias']))
                bn = layer[1]
                bn.weight.fill_(1.0)
                bn.bias.zero_()
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
            net.logit.weight.copy_(torch.from_numpy(w.tensors[f'{prefix}.logit.weight']).unsqueeze(-1))
            net.logit.bias.copy_(torch.from_numpy(w.tensors[f'{prefix}.logit.bias']))
            j = len(conf)
            net.confidence_out.weight.copy_(torch.from_numpy(w.tensors[f'{prefix}.confidence.{j}.weight']).unsqueeze(-1))
            net.confidence_out.bias.copy_(torch.from_numpy(w.tensors[f'{prefix}.confidence.{j}.bias']))
        return net.eval()

    return w, build('coarse'), build('fine')
