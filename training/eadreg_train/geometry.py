"""Differentiable geometry shared by training and export: weighted Kabsch
(paper eq. 9), the transform losses (eq. 16-18), Sinkhorn optimal transport
for C_gt (paper section 3.4) and the registration metrics of DESIGN.md 2."""
import math

import torch


def weighted_kabsch(src, tgt, w):
    """src, tgt: (B, N, 3); w: (B, N) >= 0. Returns R (B,3,3), t (B,3) with
    R src + t ~ tgt, minimising sum w |R p + t - q|^2 (eq. 9)."""
    w = w / (w.sum(dim=1, keepdim=True) + 1e-4)
    p_mean = (w.unsqueeze(-1) * src).sum(1)
    q_mean = (w.unsqueeze(-1) * tgt).sum(1)
    p = src - p_mean.unsqueeze(1)
    q = tgt - q_mean.unsqueeze(1)
    H = torch.einsum('bn,bni,bnj->bij', w, p, q)
    U, _, Vh = torch.linalg.svd(H)
    V = Vh.transpose(1, 2)
    d = torch.sign(torch.det(V @ U.transpose(1, 2)))
    D = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], dim=1))
    R = V @ D @ U.transpose(1, 2)
    t = q_mean - (R @ p_mean.unsqueeze(-1)).squeeze(-1)
    return R, t


def transform_loss(R_est, t_est, R_gt, t_gt, alpha):
    """L_trans + alpha L_rot (eq. 16-18), averaged over the batch."""
    eye = torch.eye(3, dtype=R_est.dtype, device=R_est.device).expand_as(R_est)
    l_rot = torch.linalg.matrix_norm(R_est.transpose(1, 2) @ R_gt - eye)
    l_trans = torch.linalg.vector_norm(t_est - t_gt, dim=1)
    return (l_trans + alpha * l_rot).mean()


def sinkhorn_plan(src_gt, tgt, epsilon=0.05, iterations=10, scale=1.0):
    """Entropic optimal transport between GT-warped source points (B,N,3) and
    target points (B,M,3) with a dustbin row/column so that points without a
    counterpart can stay unmatched. Returns the (B,N,M) plan scaled so each
    matched row sums to about 1."""
    B, N, _ = src_gt.shape
    M = tgt.shape[1]
    cost = torch.cdist(src_gt, tgt) ** 2 / (scale * scale)
    # Dustbin cost: a point farther than ~1 scale unit from every target
    # prefers to stay unmatched.
    bin_cost = torch.full((B, N + 1, M + 1), 1.0, dtype=cost.dtype, device=cost.device)
    bin_cost[:, :N, :M] = cost
    bin_cost[:, N, M] = 0.0
    log_k = -bin_cost / epsilon
    log_a = torch.full((B, N + 1), 0.0, dtype=cost.dtype, device=cost.device)
    log_b = torch.full((B, M + 1), 0.0, dtype=cost.dtype, device=cost.device)
    log_a[:, N] = math.log(M)
    log_b[:, M] = math.log(N)
    u = torch.zeros_like(log_a)
    v = torch.zeros_like(log_b)
    for _ in range(iterations):
        u = log_a - torch.logsumexp(log_k + v.unsqueeze(1), dim=2)
        v = log_b - torch.logsumexp(log_k + u.unsqueeze(2), dim=1)
    plan = torch.exp(log_k + u.unsqueeze(2) + v.unsqueeze(1))
    return plan[:, :N, :M]


def rre_deg(R_est, R_gt):
    cos = ((R_est.transpose(-1, -2) @ R_gt).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2
    return torch.rad2deg(torch.arccos(cos.clamp(-1, 1)))


def rte_m(t_est, t_gt):
    return torch.linalg.vector_norm(t_est - t_gt, dim=-1)


def random_rotation(generator, max_yaw_deg, max_tilt_deg, dtype=torch.float32):
    """Rotation about z by up to max_yaw, then small roll and pitch."""
    yaw, roll, pitch = [
        math.radians(float((torch.rand(1, generator=generator) * 2 - 1) * a))
        for a in (max_yaw_deg, max_tilt_deg, max_tilt_deg)
    ]
    cz, sz = math.cos(yaw), math.sin(yaw)
    cx, sx = math.cos(roll), math.sin(roll)
    cy, sy = math.cos(pitch), math.sin(pitch)
    Rz = torch.tensor([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]], dtype=dtype)
    Rx = torch.tensor([[1, 0, 0], [0, cx, -sx], [0, sx, cx]], dtype=dtype)
    Ry = torch.tensor([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]], dtype=dtype)
    return Rz @ Ry @ Rx
