"""The coarse stage (eq. 3-9) and the autoregressive fine stage (eq. 10-15,
Algorithm 1) in PyTorch, run exactly as the C++ pipeline runs them."""
import torch

from . import ddim, features
from .geometry import weighted_kabsch


def _level_inputs(batch, level):
    return [batch[f'{side}_{level}_{what}'] for side in ('src', 'tgt') for what in ('xyz', 'desc', 'unc')]


def coarse_stage(net, batch, level, K, use_gmm=True):
    sx, sd, su, tx, td, tu = _level_inputs(batch, level)
    skeep = batch['src_keep'] if use_gmm else torch.ones_like(batch['src_keep'])
    tkeep = batch['tgt_keep'] if use_gmm else torch.ones_like(batch['tgt_keep'])
    idx = features.descriptor_candidates(sd, td, K, tkeep)
    x, cand = features.coarse_features(sx, tx, sd, td, su, tu, idx, skeep, tkeep)
    logits, w, conf = net(x, K)
    fused = (w.unsqueeze(-1) * cand).sum(2)  # eq. 7
    weights = conf * skeep.float()
    R, t = weighted_kabsch(sx, fused, weights)  # eq. 9
    return {'R': R, 't': t, 'idx': idx, 'cand': cand, 'weights': w, 'confidence': conf, 'keep': skeep}


def gt_correspondence(batch, level, idx):
    """P~ over the K candidates from the sparse Sinkhorn plan: (B,N,K) in [0,1]."""
    sup_idx = batch[f'sup_{level}_idx']  # (B,N,top)
    sup_val = batch[f'sup_{level}_val']
    match = (idx.unsqueeze(-1) == sup_idx.unsqueeze(2)).float()  # (B,N,K,top)
    return (match * sup_val.unsqueeze(2)).sum(-1).clamp(0, 1)


def fine_stage(net, batch, level, K, R, t, schedule, E, logit_scale, S, eta=0.0, generator=None, on_step=None):
    """S DDIM steps at one fine level, starting from (R, t). Calls
    on_step(step, out) after each step so training can add its losses."""
    sx, sd, su, tx, td, tu = _level_inputs(batch, level)
    B, N, _ = sx.shape
    abar = schedule['alpha_bar']
    steps = ddim.sampling_timesteps(len(abar), S)
    x_t = torch.randn(B, N, K, generator=generator)
    for s, t_step in enumerate(steps):
        warped = sx @ R.transpose(1, 2) + t.unsqueeze(1)  # eq. 13
        idx = features.spatial_candidates(warped, tx, K)
        feat, cand = features.fine_features(warped, tx, sd, td, su, tu, idx)
        temb = features.time_embedding(t_step, E).view(1, E, 1).expand(B, E, N * K)
        inp = torch.cat([x_t.reshape(B, 1, N * K), temb, feat], dim=1)
        c0, w, conf = net(inp, K, logit_scale)
        fused = (w.unsqueeze(-1) * cand).sum(2)
        dR, dt = weighted_kabsch(warped, fused, conf)  # eq. 14
        R_new = dR @ R  # eq. 15: history product
        t_new = (dR @ t.unsqueeze(-1)).squeeze(-1) + dt
        out = {'R': R_new, 't': t_new, 'idx': idx, 'cand': cand, 'c0': c0, 'confidence': conf, 'x_t': x_t}
        if on_step is not None:
            on_step(s, out)
        abar_t = float(abar[t_step])
        abar_prev = float(abar[steps[s + 1]]) if s + 1 < len(steps) else 1.0
        x_t = ddim.ddim_step(x_t, c0.detach(), abar_t, abar_prev, eta)
        R, t = R_new.detach(), t_new.detach()
    return R, t
