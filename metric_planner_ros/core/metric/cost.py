"""Path cost of Eq. (path_cost): L(γ) = ∫ sqrt(γ'ᵀ G(γ) γ') dt for polylines, differentiable."""
from __future__ import annotations

from typing import Callable

import torch

MetricFn = Callable[[torch.Tensor], torch.Tensor]  # points (P,2) -> G (P,2,2)


def quad_form(g: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
    """dᵀ G d for G (...,2,2) and d (...,2)."""
    return g[..., 0, 0] * d[..., 0] ** 2 + 2.0 * g[..., 0, 1] * d[..., 0] * d[..., 1] + g[..., 1, 1] * d[..., 1] ** 2


def polyline_cost(metric_fn: MetricFn, paths: torch.Tensor, samples: int = 1) -> torch.Tensor:
    """Eq. (path_cost) on polylines (B,N,2) or (N,2) by the composite midpoint rule.

    Each segment is split into ``samples`` equal parts and G is read at each part's midpoint;
    the integrand is constant in t on a straight segment except through G, so this converges
    to the integral as samples grows. Returns (B,) or a scalar. One batched metric call.
    """
    single = paths.dim() == 2
    p = paths[None] if single else paths
    a, b = p[:, :-1], p[:, 1:]
    d = (b - a) / samples                                              # (B,S,2) sub-step
    t = (torch.arange(samples, dtype=p.dtype) + 0.5) / samples         # (Q,)
    q = a[:, :, None] + t[None, None, :, None] * (b - a)[:, :, None]   # (B,S,Q,2)
    g = metric_fn(q.reshape(-1, 2)).reshape(*q.shape[:-1], 2, 2)
    val = torch.sqrt(quad_form(g, d[:, :, None].expand_as(q)) + 1e-300).sum((1, 2))
    return val[0] if single else val


def path_cost(metric_fn: MetricFn, path: torch.Tensor, step: float = 0.01) -> torch.Tensor:
    """Eq. (path_cost) for one polyline with sampling density 1/step: every sub-step is ≤ step long."""
    seg = path[1:] - path[:-1]
    lens = torch.sqrt((seg * seg).sum(-1))
    n = torch.clamp(torch.ceil(lens / step), min=1).long()            # sub-steps per segment
    idx = torch.repeat_interleave(torch.arange(len(seg)), n)
    starts = torch.cumsum(n, 0) - n
    k = (torch.arange(int(n.sum())) - torch.repeat_interleave(starts, n)).to(path.dtype)
    frac = (k + 0.5) / n[idx].to(path.dtype)
    q = path[:-1][idx] + frac[:, None] * seg[idx]
    d = seg[idx] / n[idx].to(path.dtype)[:, None]
    g = metric_fn(q)
    return torch.sqrt(quad_form(g, d) + 1e-300).sum()
