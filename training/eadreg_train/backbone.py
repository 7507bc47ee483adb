"""The learned detector/descriptor backbone (docs/detector.md) as a PyTorch
module, in the structure nn/backbone_net.hpp rebuilds from the weights file:
a local encoder over each candidate's k nearest dense points, a context
encoder over its nearest candidates, a unit descriptor and σ."""
import numpy as np
import torch
from torch import nn

from .model import fold


class CBR(nn.Module):
    """Linear (a 1x1 convolution) + batch norm + ReLU over the last axis,
    channels last, which is several times faster on a CPU than Conv1d."""

    def __init__(self, c_in, c_out, bn=True):
        super().__init__()
        self.linear = nn.Linear(c_in, c_out)
        self.bn = nn.BatchNorm1d(c_out) if bn else nn.Identity()

    def __getitem__(self, i):  # (linear, bn), as fold() expects
        return (self.linear, self.bn)[i]

    def forward(self, x):
        shape = x.shape
        h = self.bn(self.linear(x.reshape(-1, shape[-1])))
        return torch.relu(h).reshape(*shape[:-1], -1)


def folded(layer):
    """(W, b) of a CBR layer with its batch norm folded in (or none to fold)."""
    if isinstance(layer.bn, nn.Identity):
        return layer.linear.weight.detach(), layer.linear.bias.detach()
    return fold(layer.linear, layer.bn)


def gather(points, index):
    """points (B, N, C), index (B, ...) -> (B, ..., C)."""
    B = points.shape[0]
    flat = index.reshape(B, -1)
    out = torch.gather(points, 1, flat.unsqueeze(-1).expand(-1, -1, points.shape[-1]))
    return out.reshape(*index.shape, points.shape[-1])


class Backbone(nn.Module):
    def __init__(self, local=(16, 32), context=(32, 32), dim=32, sigma=(32,), bn=False):
        super().__init__()
        cbr = lambda a, b: CBR(a, b, bn)  # noqa: E731
        self.local = nn.ModuleList()
        c = 4
        for w in local:
            self.local.append(cbr(c, w))
            c = w
        c_local = c
        self.context = nn.ModuleList()
        c = 4 + c_local
        for w in context:
            self.context.append(cbr(c, w))
            c = w
        joint = c_local + c
        self.descriptor = nn.Linear(joint, dim)
        self.sigma = nn.ModuleList()
        c = joint
        for w in sigma:
            self.sigma.append(cbr(c, w))
            c = w
        self.sigma_out = nn.Linear(c, 1)
        self.widths = {'local': tuple(local), 'context': tuple(context), 'dim': dim, 'sigma': tuple(sigma), 'bn': bn}

    @staticmethod
    def _encode(layers, x):
        for layer in layers:
            x = layer(x)
        return x

    def forward(self, dense, cand, local, context):
        """dense (B,N,3), cand (B,M), local (B,M,kl) into dense, context (B,M,kc)
        into the candidates -> descriptors (B,M,D), sigma (B,M)."""
        c = gather(dense, cand)                                   # (B,M,3)
        local_rel = gather(dense, local) - c.unsqueeze(2)         # (B,M,kl,3)
        context_rel = gather(c, context) - c.unsqueeze(2)         # (B,M,kc,3)
        return self.forward_relative(local_rel, context_rel, context)

    def forward_relative(self, local_rel, context_rel, context):
        """As forward(), from the neighbours' offsets (which a rotation of the
        whole cloud rotates, and whose norms it keeps)."""
        x = torch.cat([local_rel, local_rel.norm(dim=-1, keepdim=True)], -1)  # [x_j - x_i, |x_j - x_i|]
        f_local = self._encode(self.local, x).max(2).values                   # (B,M,CA)
        fj = gather(f_local, context)                                         # (B,M,kc,CA)
        x = torch.cat([context_rel, context_rel.norm(dim=-1, keepdim=True), fj], -1)
        f_context = self._encode(self.context, x).max(2).values
        joint = torch.cat([f_local, f_context], -1)                           # (B,M,CA+CB)
        desc = torch.nn.functional.normalize(self.descriptor(joint), dim=-1, eps=1e-12)
        s = self._encode(self.sigma, joint)
        sigma = torch.nn.functional.softplus(self.sigma_out(s)).squeeze(-1) + 0.001
        return desc, sigma


def backbone_tensors(net, prefix='backbone'):
    """Folded (weight, bias) tensors as nn/backbone_net.hpp expects."""
    out = []
    for group in ('local', 'context', 'sigma'):
        for i, layer in enumerate(getattr(net, group)):
            W, b = folded(layer)
            out += [(f'{prefix}.{group}.{i}.weight', W), (f'{prefix}.{group}.{i}.bias', b)]
    j = len(net.sigma)
    out += [(f'{prefix}.sigma.{j}.weight', net.sigma_out.weight.detach()),
            (f'{prefix}.sigma.{j}.bias', net.sigma_out.bias.detach())]
    out += [(f'{prefix}.descriptor.weight', net.descriptor.weight.detach()),
            (f'{prefix}.descriptor.bias', net.descriptor.bias.detach())]
    return [(n, t.contiguous().numpy().astype(np.float32)) for n, t in out]


def load_backbone(weights, prefix='backbone'):
    """A Backbone rebuilt from folded tensors (batch norm as the identity)."""
    t = weights.tensors

    def widths(group):
        w = []
        while f'{prefix}.{group}.{len(w)}.weight' in t:
            w.append(t[f'{prefix}.{group}.{len(w)}.weight'].shape[0])
        return w

    sig = widths('sigma')
    net = Backbone(tuple(widths('local')), tuple(widths('context')), t[f'{prefix}.descriptor.weight'].shape[0], tuple(sig[:-1]))
    with torch.no_grad():
        for group in ('local', 'context', 'sigma'):
            for i, layer in enumerate(getattr(net, group)):
                layer.linear.weight.copy_(torch.from_numpy(t[f'{prefix}.{group}.{i}.weight']))
                layer.linear.bias.copy_(torch.from_numpy(t[f'{prefix}.{group}.{i}.bias']))
        j = len(net.sigma)
        net.sigma_out.weight.copy_(torch.from_numpy(t[f'{prefix}.sigma.{j}.weight']))
        net.sigma_out.bias.copy_(torch.from_numpy(t[f'{prefix}.sigma.{j}.bias']))
        net.descriptor.weight.copy_(torch.from_numpy(t[f'{prefix}.descriptor.weight']))
        net.descriptor.bias.copy_(torch.from_numpy(t[f'{prefix}.descriptor.bias']))
    return net.eval()


def copy_backbone(src, dst):
    """Copies the backbone tensors and hyper-parameters of one weights file into another."""
    for key in ('backbone_candidates', 'backbone_local_k', 'backbone_context_k'):
        dst.set_int(key, src.get(key))
    dst.set_string('descriptor_type', 'learned')
    dst.set_int('descriptor_dim', int(src.get('descriptor_dim')))
    for name, array in src.tensors.items():
        if name.startswith('backbone.'):
            dst.add_tensor(name, array)
