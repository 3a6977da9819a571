import numpy as np
import pytest
import scipy.linalg as sl
import torch

from metric_planner_ros.core.metric.lie import (B_ANISO, B_ISO, B_SHEAR, bound_sym, expsym, generator_matrices, rotsym,
                                         spd_eig, sym_to_matrix)


def test_generators_are_the_paper_basis():
    g = generator_matrices()
    assert torch.equal(g[0], torch.eye(2, dtype=torch.float64))
    assert torch.equal(g[1], torch.tensor([[1.0, 0.0], [0.0, -1.0]], dtype=torch.float64))
    assert torch.equal(g[2], torch.tensor([[0.0, 1.0], [1.0, 0.0]], dtype=torch.float64))
    # a basis of sym(2): the three flattened matrices are linearly independent
    assert np.linalg.matrix_rank(g.reshape(3, 4).numpy()) == 3


@pytest.mark.parametrize("scale", [1e-8, 1e-3, 0.5, 3.0, 15.0])
def test_expsym_matches_scipy(scale):
    rng = np.random.default_rng(0)
    h = torch.tensor(rng.normal(size=(500, 3)) * scale)
    got = expsym(h).numpy()
    ref = np.stack([sl.expm(m) for m in sym_to_matrix(h).numpy()])
    rel = np.abs(got - ref).max(axis=(1, 2)) / np.abs(ref).max(axis=(1, 2))
    assert rel.max() < 1e-10


def test_expsym_exact_special_cases():
    h = torch.tensor([[0.0, 0.0, 0.0], [2.0, 0.0, 2.0], [1.0, 0.0, -1.0]], dtype=torch.float64)
    g = expsym(h)
    assert torch.allclose(g[0], torch.eye(2, dtype=torch.float64))
    assert torch.allclose(g[1], np.e ** 2 * torch.eye(2, dtype=torch.float64))
    assert torch.allclose(g[2], torch.diag(torch.tensor([np.e, 1 / np.e], dtype=torch.float64)))


def test_bounded_expsym_is_finite_spd_for_extreme_inputs():
    h = torch.tensor([[1e30, -1e30, 1e30], [-1e30, 0, -1e30], [1e6, 1e6, -1e6], [0, 1e-300, 0],
                      [700.0, 0.0, 700.0]], dtype=torch.float32)
    for dt in (torch.float32, torch.float64):
        g = expsym(bound_sym(h.to(dt), 20.0))
        assert torch.isfinite(g).all()
        lmin, lmax, _ = spd_eig(g.double())
        assert (lmin > 0).all()
        assert (lmax <= np.exp(20.0) * (1 + 1e-5)).all()


def test_bound_keeps_small_h_and_caps_eigenvalues():
    rng = np.random.default_rng(1)
    small = torch.tensor(rng.normal(size=(100, 3)) * 1e-3)
    assert torch.allclose(bound_sym(small, 20.0), small, rtol=1e-7, atol=0)  # factor 1 - |H|²/(3 h²)
    big = torch.tensor(rng.normal(size=(100, 3)) * 1e3)
    ev = np.linalg.eigvalsh(sym_to_matrix(bound_sym(big, 20.0)).numpy())
    assert np.abs(ev).max() < 20.0
    # direction preserved: bounded H is a positive multiple of H
    b = bound_sym(big, 20.0)
    ratio = b / big
    assert torch.allclose(ratio, ratio[:, :1].expand_as(ratio), rtol=1e-9)


def test_gradients_finite_everywhere():
    h = torch.tensor([[0.0, 0.0, 0.0], [1e-9, 0.0, -1e-9], [1.0, 2.0, 3.0], [50.0, -40.0, 30.0]],
                     dtype=torch.float64, requires_grad=True)
    g = expsym(bound_sym(h, 20.0))
    g.sum().backward()
    assert torch.isfinite(h.grad).all()


def test_expsym_gradcheck():
    h = torch.tensor([[0.3, -0.2, 0.1], [1e-5, 1e-5, -1e-5], [2.0, 0.5, -1.0]], dtype=torch.float64,
                     requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: expsym(bound_sym(x, 5.0)), (h,))


def test_rotsym_rotates_generators():
    phi = torch.tensor([0.0, 0.3, 1.2, -2.0], dtype=torch.float64)
    v = torch.stack([torch.cos(phi), torch.sin(phi)], -1)
    gens = generator_matrices()
    for k in range(3):
        got = sym_to_matrix(rotsym(torch.full((4,), k), v))
        for i, p in enumerate(phi):
            r = torch.tensor([[torch.cos(p), -torch.sin(p)], [torch.sin(p), torch.cos(p)]], dtype=torch.float64)
            assert torch.allclose(got[i], r @ gens[k] @ r.T, atol=1e-12)


def test_spd_eig_cheap_direction():
    # G = diag(1, 9): cheapest direction is x
    g = torch.tensor([[[1.0, 0.0], [0.0, 9.0]]], dtype=torch.float64)
    lmin, lmax, v = spd_eig(g)
    assert torch.allclose(lmin, torch.tensor([1.0], dtype=torch.float64))
    assert torch.allclose(lmax, torch.tensor([9.0], dtype=torch.float64))
    assert abs(abs(v[0, 0].item()) - 1) < 1e-12
