"""Lie-algebra pieces: the fixed sym(2) generators, RotSym, a bound on H and ExpSym.

Symmetric 2x2 matrices are carried as their three components ``(..., 3) = (xx, xy, yy)``
so that every operation is a handful of vectorised elementwise ops (differentiable in torch).
"""
from __future__ import annotations

import math

import torch

# Eq. (generators): fixed, non-learnable basis of sym(2), as (xx, xy, yy).
B_ISO = (1.0, 0.0, 1.0)
B_ANISO = (1.0, 0.0, -1.0)
B_SHEAR = (0.0, 1.0, 0.0)
GENERATORS = (B_ISO, B_ANISO, B_SHEAR)
GENERATOR_NAMES = ("iso", "aniso", "shear")

_SMALL = 1e-6  # below this squared radius, cosh/sinhc use their Taylor series


def generator_matrices(dtype=torch.float64) -> torch.Tensor:
    """The three generators of Eq. (generators) as a (3, 2, 2) tensor."""
    return torch.tensor([[[a, b], [b, c]] for a, b, c in GENERATORS], dtype=dtype)


def sym_to_matrix(h: torch.Tensor) -> torch.Tensor:
    """(..., 3) components -> (..., 2, 2) symmetric matrices."""
    a, b, c = h.unbind(-1)
    return torch.stack([torch.stack([a, b], -1), torch.stack([b, c], -1)], -2)


def matrix_to_sym(m: torch.Tensor) -> torch.Tensor:
    """(..., 2, 2) -> (..., 3) components (symmetrised)."""
    return torch.stack([m[..., 0, 0], 0.5 * (m[..., 0, 1] + m[..., 1, 0]), m[..., 1, 1]], -1)


def rotsym(gen_index: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """RotSym(B, v) = R B R^T with R rotating the x-axis onto unit vector v (Alg. 1, line 'R_i').

    ``gen_index`` (...,) in {0: iso, 1: aniso, 2: shear} broadcasts against ``v`` (..., 2).
    Uses the double angle: for aniso R B R^T = (cos2φ, sin2φ, -cos2φ); shear (-sin2φ, cos2φ, sin2φ).
    """
    vx, vy = v.unbind(-1)
    c2 = vx * vx - vy * vy
    s2 = 2.0 * vx * vy
    one = torch.ones_like(c2)
    zero = torch.zeros_like(c2)
    iso = torch.stack([one, zero, one], -1)
    aniso = torch.stack([c2, s2, -c2], -1)
    shear = torch.stack([-s2, c2, s2], -1)
    g = gen_index.unsqueeze(-1)
    return torch.where(g == 0, iso, torch.where(g == 1, aniso, shear))


def _even_series(r2: torch.Tensor, fn, series) -> torch.Tensor:
    """Evaluate an even function f(sqrt(r2)) with a Taylor branch near 0 (finite gradients)."""
    small = r2 < _SMALL
    safe = torch.where(small, torch.ones_like(r2), r2)
    return torch.where(small, series(r2), fn(torch.sqrt(safe)))


def bound_sym(h: torch.Tensor, h_max: float) -> torch.Tensor:
    """Smooth radial bound on H: H * h_max*tanh(|H|_F/h_max)/|H|_F, so every |eigenvalue| < h_max.

    The paper's ratio loss is scale-free; without this the amplitudes grow until exp(H)
    overflows. Direction (eigenvectors, eigenvalue ratio) is preserved; small H is unchanged
    to first order (factor 1 - |H|²/(3 h_max²)).
    """
    n2 = (h[..., 0] ** 2 + 2.0 * h[..., 1] ** 2 + h[..., 2] ** 2) / (h_max * h_max)
    factor = _even_series(n2, lambda x: torch.tanh(x) / x,
                          lambda x: 1.0 - x / 3.0 + 2.0 * x * x / 15.0)
    return h * factor.unsqueeze(-1)


def expsym(h: torch.Tensor) -> torch.Tensor:
    """Closed-form exp of symmetric 2x2 matrices (Alg. 1, ExpSym): (..., 3) -> (..., 2, 2) SPD.

    With H = m I + N, m = tr(H)/2, N traceless with N² = ρ² I:
    exp(H) = e^m (cosh ρ I + sinh(ρ)/ρ N). cosh and sinh(ρ)/ρ are even in ρ and are
    evaluated as functions of ρ² with a series branch near 0, so gradients stay finite.
    """
    a, b, c = h.unbind(-1)
    m = 0.5 * (a + c)
    d = 0.5 * (a - c)
    r2 = d * d + b * b
    ch = _even_series(r2, torch.cosh, lambda x: 1.0 + x / 2.0 + x * x / 24.0 + x ** 3 / 720.0)
    sc = _even_series(r2, lambda x: torch.sinh(x) / x, lambda x: 1.0 + x / 6.0 + x * x / 120.0 + x ** 3 / 5040.0)
    e = torch.exp(m)
    g11 = e * (ch + sc * d)
    g22 = e * (ch - sc * d)
    g12 = e * sc * b
    return torch.stack([torch.stack([g11, g12], -1), torch.stack([g12, g22], -1)], -2)


def spd_eig(g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Closed-form eigen-decomposition of SPD 2x2 (..., 2, 2): (λ_min, λ_max, unit eigenvector of λ_min)."""
    a, b, c = g[..., 0, 0], g[..., 0, 1], g[..., 1, 1]
    m = 0.5 * (a + c)
    r = torch.sqrt((0.5 * (a - c)) ** 2 + b * b)
    lmin, lmax = m - r, m + r
    # eigenvector of λ_min: angle φ with tan 2φ = 2b/(a-c), shifted by π/2 for the min.
    phi = 0.5 * torch.atan2(2.0 * b, a - c) + 0.5 * math.pi
    return lmin, lmax, torch.stack([torch.cos(phi), torch.sin(phi)], -1)
