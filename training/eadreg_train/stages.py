"""The coarse stage (eq. 3-9) and the autoregressive fine stage (eq. 10-15,
Algorithm 1) in PyTorch, run exactly as the C++ pipeline runs them, plus the
fine stage's diffusion training step (section 3.4, eq. 20)."""

import torch

from . import ddim, features
from .geometry import weighted_kabsch

# What F_f sees as C_t: the real DDIM state, or the two ablations that blind it.
FINE_STATES = ('real', 'zero', 'noise')
# Where F_G^t comes from at each step of a level: 'rebuilt' from the source
# warped by the accumulated transform (Algorithm 1 as shipped, eq. 13, 15),
# or 'fixed' at the level's start, so that only C_t carries the steps'
# progress (a training-side ablation, docs/ablations.md; the C++ refiner
# runs 'rebuilt').
FINE_GEOMETRIES = ('rebuilt', 'fixed')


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


def warp(xyz, R, t):
    return xyz @ R.transpose(1, 2) + t.unsqueeze(1)


def fine_candidates(batch, level, K, R, t):
    """The K nearest target superpoints in 3D of the source warped by (R, t)
    (eq. 11). The fine stage selects them once per level, so that row i,
    column k of C_t names the same target at every step."""
    return features.spatial_candidates(warp(batch[f'src_{level}_xyz'], R, t), batch[f'tgt_{level}_xyz'], K)


def gt_correspondence(batch, level, idx, mode='nearest', radius=1.0):
    """C_gt over the K candidates, (B,N,K) in [0,1] (section 3.4).
    'nearest': 1 for the candidate nearest the GT-warped source point when it
    lies within `radius`, else 0. 'sinkhorn': the optimal-transport plan
    between the GT-warped source and the target, gathered at the candidates."""
    if mode == 'sinkhorn':
        sup_idx = batch[f'sup_{level}_idx']  # (B,N,top)
        sup_val = batch[f'sup_{level}_val']
        match = (idx.unsqueeze(-1) == sup_idx.unsqueeze(2)).float()  # (B,N,K,top)
        return (match * sup_val.unsqueeze(2)).sum(-1).clamp(0, 1)
    if mode != 'nearest':
        raise ValueError(f'unknown C_gt mode {mode!r}')
    R_gt, t_gt = batch['T'][:, :3, :3], batch['T'][:, :3, 3]
    gt = warp(batch[f'src_{level}_xyz'], R_gt, t_gt)
    cand = features.gather(batch[f'tgt_{level}_xyz'], idx)
    d = (gt.unsqueeze(2) - cand).norm(dim=-1)  # (B,N,K)
    best = d.argmin(-1, keepdim=True)
    onehot = torch.zeros_like(d).scatter_(-1, best, 1.0)
    return onehot * (d.gather(-1, best) < radius).float()


def fine_step(net, batch, level, idx, R, t, c_t, t_steps, E, logit_scale):
    """F_f on fixed candidates `idx` from the source warped by (R, t):
    Ĉ_0 = F_f[C_t, t, F_G^t, F_D] (eq. 10-12), softmax weights (eq. 14), the
    weighted SVD and the history product (eq. 15). t_steps: one timestep per
    batch element."""
    sx, sd, su, tx, td, tu = _level_inputs(batch, level)
    B, N, K = idx.shape
    warped = warp(sx, R, t)  # eq. 13
    feat, cand = features.fine_features(warped, tx, sd, td, su, tu, idx)
    temb = torch.stack([features.time_embedding(int(s), E) for s in t_steps]).view(B, E, 1).expand(B, E, N * K)
    inp = torch.cat([c_t.reshape(B, 1, N * K), temb, feat], dim=1)
    c0, w, conf = net(inp, K, logit_scale)
    fused = (w.unsqueeze(-1) * cand).sum(2)
    dR, dt = weighted_kabsch(warped, fused, conf)  # eq. 14
    R_new = dR @ R  # eq. 15
    t_new = (dR @ t.unsqueeze(-1)).squeeze(-1) + dt
    return {'R': R_new, 't': t_new, 'cand': cand, 'c0': c0, 'confidence': conf}


def fine_stage(net, batch, level, K, R, t, schedule, E, logit_scale, S, eta=0.0, generator=None, on_step=None,
               state='real', geometry='rebuilt'):
    """Algorithm 1 at one fine level, starting from (R, t): C_T ~ N(0, 1),
    then S DDIM steps on candidates selected once. `state` 'zero' or 'noise'
    replaces F_f's C_t input by zeros or fresh noise at every step (the
    ablation that blinds the diffusion state); `geometry` is one of
    FINE_GEOMETRIES. Calls on_step(s, out)."""
    if state not in FINE_STATES:
        raise ValueError(f'unknown fine state {state!r}')
    if geometry not in FINE_GEOMETRIES:
        raise ValueError(f'unknown fine geometry {geometry!r}')
    R_out, t_out = R, t
    abar = schedule['alpha_bar']
    steps = ddim.sampling_timesteps(len(abar), S)
    idx = fine_candidates(batch, level, K, R, t)
    B, N, _ = idx.shape
    x_t = torch.randn(B, N, K, generator=generator)
    for s, t_step in enumerate(steps):
        seen = x_t if state == 'real' else (torch.zeros_like(x_t) if state == 'zero' else torch.randn(B, N, K, generator=generator))
        out = fine_step(net, batch, level, idx, R, t, seen, [t_step] * B, E, logit_scale)
        out.update({'idx': idx, 'x_t': x_t})
        if on_step is not None:
            on_step(s, out)
        abar_t = float(abar[t_step])
        abar_prev = float(abar[steps[s + 1]]) if s + 1 < len(steps) else 1.0
        x_t = ddim.ddim_step(x_t, out['c0'].detach(), abar_t, abar_prev, eta)
        R_out, t_out = out['R'].detach(), out['t'].detach()
        if geometry == 'rebuilt':  # else every step warps by the level's start transform
            R, t = R_out, t_out
    return R_out, t_out


def fine_diffusion_step(net, batch, level, K, R, t, schedule, E, logit_scale, generator, gt_mode='nearest',
                        own_state=0.0, geometry='rebuilt'):
    """One training step of the denoiser (eq. 20): candidates fixed by the
    start transform (R, t), t ~ U{1..T} per pair, the forward process
    C_t = sqrt(ᾱ_t) C_gt + sqrt(1 - ᾱ_t) ε on C_gt mapped to [-1, 1], and F_f
    predicting Ĉ_0. Returns the step's output with 'c_gt' added.

    With probability `own_state` per pair, F_f sees instead the state the
    sampler would hand it (docs/training.md, exposure bias): a first step
    without gradient at a later time t' ~ U{t+1..T} from the forward process
    gives Ĉ_0' and a new transform; C_t is the DDIM update (Algorithm 1, lines 9-10) of that
    state to t, and F_f runs at t with the new transform, as in Algorithm 1
    (with `geometry` 'fixed', at the start transform again)."""
    abar = schedule['alpha_bar']
    T = len(abar)
    idx = fine_candidates(batch, level, K, R, t)
    c_gt = 2 * gt_correspondence(batch, level, idx, gt_mode) - 1
    B = idx.shape[0]
    t_steps = torch.randint(0, T, (B,), generator=generator)  # index t-1 of t ~ U{1..T}
    a = abar[t_steps].float().view(B, 1, 1)
    c_t = a.sqrt() * c_gt + (1 - a).sqrt() * torch.randn(c_gt.shape, generator=generator)
    own = (torch.rand(B, generator=generator) < own_state) & (t_steps < T - 1)
    if bool(own.any()):
        t_prev = t_steps + 1 + (torch.rand(B, generator=generator) * (T - 1 - t_steps).float()).long()
        t_prev = torch.where(own, t_prev.clamp(max=T - 1), t_steps)
        a_prev = abar[t_prev].float().view(B, 1, 1)
        x_prev = a_prev.sqrt() * c_gt + (1 - a_prev).sqrt() * torch.randn(c_gt.shape, generator=generator)
        with torch.no_grad():
            first = fine_step(net, batch, level, idx, R, t, x_prev, t_prev.tolist(), E, logit_scale)
        x_own = ddim.ddim_step(x_prev, first['c0'], a_prev, a)  # deterministic (eta = 0)
        m = own.view(B, 1, 1)
        c_t = torch.where(m, x_own, c_t)
        if geometry == 'rebuilt':
            R = torch.where(m, first['R'], R)
            t = torch.where(own.view(B, 1), first['t'], t)
    out = fine_step(net, batch, level, idx, R, t, c_t, t_steps.tolist(), E, logit_scale)
    out.update({'idx': idx, 'c_gt': c_gt, 'x_t': c_t})
    return out
