"""The two correspondence networks as PyTorch modules. Their structure is the
one nn/correspondence_net.hpp rebuilds from the weights file: a CBR trunk, a
1-channel logit layer with softmax over K (eq. 6 / 14), and a confidence MLP
on the softmax-fused trunk feature (eq. 8)."""
import torch
from torch import nn


def cbr(c_in, c_out):
    return nn.Sequential(nn.Conv1d(c_in, c_out, 1), nn.BatchNorm1d(c_out), nn.ReLU())


class CorrespondenceNet(nn.Module):
    def __init__(self, in_channels, trunk=(64, 64), confidence=(32,)):
        super().__init__()
        layers, c = [], in_channels
        for width in trunk:
            layers.append(cbr(c, width))
            c = width
        self.trunk = nn.ModuleList(layers)
        self.logit = nn.Conv1d(c, 1, 1)
        conf, h = [], c
        for width in confidence:
            conf.append(cbr(h, width))
            h = width
        self.confidence = nn.ModuleList(conf)
        self.confidence_out = nn.Conv1d(h, 1, 1)
        self.in_channels = in_channels

    def forward(self, x, K, logit_scale=1.0):
        """x (B, C, N*K) -> logits (B,N,K), weights (B,N,K), confidence (B,N)."""
        B, _, NK = x.shape
        N = NK // K
        h = x
        for layer in self.trunk:
            h = layer(h)
        logits = self.logit(h).reshape(B, N, K)
        weights = torch.softmax(logit_scale * logits, dim=2)
        fused = (h.reshape(B, h.shape[1], N, K) * weights.unsqueeze(1)).sum(-1)  # (B,H,N)
        c = fused
        for layer in self.confidence:
            c = layer(c)
        confidence = torch.sigmoid(self.confidence_out(c)).squeeze(1)
        return logits, weights, confidence


def fold(conv, bn):
    """Folds an eval-mode BatchNorm into the preceding 1x1 conv: W', b'."""
    W = conv.weight.detach().squeeze(-1).double()
    b = conv.bias.detach().double()
    scale = bn.weight.detach().double() / torch.sqrt(bn.running_var.double() + bn.eps)
    return (W * scale.unsqueeze(1)).float(), ((b - bn.running_mean.double()) * scale + bn.bias.detach().double()).float()


def folded_tensors(net, prefix):
    """Named (weight, bias) tensors as nn/correspondence_net.hpp expects."""
    out = []
    for i, layer in enumerate(net.trunk):
        W, b = fold(layer[0], layer[1])
        out += [(f'{prefix}.trunk.{i}.weight', W), (f'{prefix}.trunk.{i}.bias', b)]
    out += [(f'{prefix}.logit.weight', net.logit.weight.detach().squeeze(-1)),
            (f'{prefix}.logit.bias', net.logit.bias.detach())]
    for i, layer in enumerate(net.confidence):
        W, b = fold(layer[0], layer[1])
        out += [(f'{prefix}.confidence.{i}.weight', W), (f'{prefix}.confidence.{i}.bias', b)]
    j = len(net.confidence)
    out += [(f'{prefix}.confidence.{j}.weight', net.confidence_out.weight.detach().squeeze(-1)),
            (f'{prefix}.confidence.{j}.bias', net.confidence_out.bias.detach())]
    return [(n, t.contiguous().numpy().astype('float32')) for n, t in out]
