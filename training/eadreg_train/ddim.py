"""DDIM noise schedule and update, mirroring include/eadreg/diffusion/ddim.hpp
(the golden-vector test proves it)."""
import math

import torch


def alpha_bar(T, schedule):
    """alpha_bar_t for t = 0..T-1 (float64)."""
    if schedule == 'cosine':
        s = 0.008
        steps = torch.arange(T + 1, dtype=torch.float64)
        f = torch.cos(((steps / T) + s) / (1 + s) * math.pi / 2) ** 2
        betas = (1 - f[1:] / f[:-1]).clamp(max=0.999)
    elif schedule == 'linear':
        betas = torch.linspace(1e-4, 0.02, T, dtype=torch.float64)
    else:
        raise ValueError(f'unknown schedule {schedule!r}')
    return torch.cumprod(1 - betas, dim=0)


def sampling_timesteps(T, S):
    """S descending timesteps with trailing spacing, as DdimScheduler's
    default: round(T - i T / S) - 1 for i = 0..S-1 (T=1000, S=3: 999, 666, 332)."""
    step = T / S
    return [int(math.floor(T - i * step + 0.5)) - 1 for i in range(S)]


def ddim_step(x_t, x0_hat, abar_t, abar_prev, eta=0.0, noise=None):
    """One DDIM update (Algorithm 1, lines 9-10, standard form). abar_t and
    abar_prev are floats (one step of the sampler) or tensors that broadcast
    against x_t (one timestep per pair, as in training)."""
    abar_t, abar_prev = (a if torch.is_tensor(a) else torch.tensor(a, dtype=torch.float64) for a in (abar_t, abar_prev))
    eps = (x_t - abar_t.sqrt() * x0_hat) / (1 - abar_t).clamp_min(1e-12).sqrt()
    sigma = eta * ((1 - abar_prev) / (1 - abar_t) * (1 - abar_t / abar_prev)).clamp_min(0.0).sqrt()
    x = abar_prev.sqrt() * x0_hat + (1 - abar_prev - sigma ** 2).clamp_min(0.0).sqrt() * eps
    if eta > 0 and noise is not None:
        x = x + sigma * noise
    return x
