"""Per-candidate feature tensors, layout version 1 (docs/features.md). This
mirrors include/eadreg/correspondence/features.hpp; the golden-vector test
(tests/test_golden.cpp) proves the two agree.

Tensors are (B, C, N*K): column i*K + k is candidate k of source point i."""
import math

import torch

FEATURE_LAYOUT_VERSION = 1


def coarse_channels(D):
    return 10 + 2 * D + 2 + 3


def fine_channels(D):
    return 10 + 2 * D + 2


def descriptor_candidates(src_desc, tgt_desc, K, tgt_keep=None):
    """Top-K target columns by squared L2 descriptor distance (ties: lower
    index). src_desc (B,N,D), tgt_desc (B,M,D) -> (B,N,K) indices."""
    d2 = torch.cdist(src_desc, tgt_desc) ** 2
    if tgt_keep is not None:
        d2 = d2.masked_fill(~tgt_keep.unsqueeze(1), float('inf'))
    return torch.topk(d2, K, dim=2, largest=False, sorted=True).indices


def spatial_candidates(src_xyz, tgt_xyz, K):
    d2 = torch.cdist(src_xyz, tgt_xyz) ** 2
    return torch.topk(d2, K, dim=2, largest=False, sorted=True).indices


def gather(x, idx):
    """x (B,M,C), idx (B,N,K) -> (B,N,K,C)."""
    B, N, K = idx.shape
    flat = idx.reshape(B, N * K)
    out = torch.gather(x, 1, flat.unsqueeze(-1).expand(B, N * K, x.shape[-1]))
    return out.reshape(B, N, K, x.shape[-1])


def geometric_block(src_xyz, cand_xyz):
    """F_G (eq. 3 / 11): src (3), cand (3), src - cand (3), |src - cand| (1)."""
    K = cand_xyz.shape[2]
    src = src_xyz.unsqueeze(2).expand(-1, -1, K, -1)
    rel = src - cand_xyz
    return torch.cat([src, cand_xyz, rel, rel.norm(dim=-1, keepdim=True)], dim=-1)


def descriptor_block(src_desc, cand_desc, src_u, cand_u):
    """F_D without similarity (eq. 12): src_desc, cand_desc, src_u, cand_u."""
    K = cand_desc.shape[2]
    return torch.cat([
        src_desc.unsqueeze(2).expand(-1, -1, K, -1), cand_desc,
        src_u.unsqueeze(-1).unsqueeze(-1).expand(-1, -1, K, 1), cand_u,
    ], dim=-1)


def similarity_block(src_desc, tgt_desc, idx, src_keep=None, tgt_keep=None):
    """S (eq. 4) and HRegNet's normalised variants: cos(s,c),
    cos(s,c) / max_t cos(s,t), cos(s,c) / max_s' cos(s',c), maxima over kept
    points; a maximum <= 1e-6 gives 0."""
    s = src_desc / src_desc.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    t = tgt_desc / tgt_desc.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    cos = s @ t.transpose(1, 2)  # (B,N,M)
    neg = torch.tensor(-2.0, dtype=cos.dtype)
    row_src = cos if tgt_keep is None else torch.where(tgt_keep.unsqueeze(1), cos, neg)
    col_src = cos if src_keep is None else torch.where(src_keep.unsqueeze(2), cos, neg)
    row_max = row_src.max(dim=2).values  # (B,N)
    col_max = col_src.max(dim=1).values  # (B,M)
    c = torch.gather(cos, 2, idx)  # (B,N,K)
    rmax = row_max.unsqueeze(-1).expand_as(c)
    cmax = torch.gather(col_max.unsqueeze(1).expand(-1, idx.shape[1], -1), 2, idx)
    zero = torch.zeros_like(c)
    r = torch.where(rmax > 1e-6, c / rmax.clamp_min(1e-6), zero)
    q = torch.where(cmax > 1e-6, c / cmax.clamp_min(1e-6), zero)
    return torch.stack([c, r, q], dim=-1)


def to_columns(f):
    """(B,N,K,C) -> (B,C,N*K)."""
    B, N, K, C = f.shape
    return f.reshape(B, N * K, C).transpose(1, 2).contiguous()


def coarse_features(src_xyz, tgt_xyz, src_desc, tgt_desc, src_u, tgt_u, idx, src_keep=None, tgt_keep=None):
    cand_xyz = gather(tgt_xyz, idx)
    cand_desc = gather(tgt_desc, idx)
    cand_u = gather(tgt_u.unsqueeze(-1), idx)
    f = torch.cat([
        geometric_block(src_xyz, cand_xyz),
        descriptor_block(src_desc, cand_desc, src_u, cand_u),
        similarity_block(src_desc, tgt_desc, idx, src_keep, tgt_keep),
    ], dim=-1)
    return to_columns(f), cand_xyz


def fine_features(src_xyz_warped, tgt_xyz, src_desc, tgt_desc, src_u, tgt_u, idx):
    cand_xyz = gather(tgt_xyz, idx)
    f = torch.cat([
        geometric_block(src_xyz_warped, cand_xyz),
        descriptor_block(src_desc, gather(tgt_desc, idx), src_u, gather(tgt_u.unsqueeze(-1), idx)),
    ], dim=-1)
    return to_columns(f), cand_xyz


def time_embedding(t, dim):
    """Sinusoidal embedding of integer timestep t: sin(t f_j) for j < dim/2,
    then cos(t f_j), f_j = exp(-ln(10000) j / (dim/2)). Mirrors nn/layers.hpp."""
    half = dim // 2
    j = torch.arange(half, dtype=torch.float64)
    f = torch.exp(-math.log(10000.0) * j / half)
    a = float(t) * f
    return torch.cat([torch.sin(a), torch.cos(a)]).to(torch.float32)
