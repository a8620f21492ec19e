"""`Model.evaluate` against an independent numpy recomputation, in f64, from `Model.to_dict()`
alone (numpy_model.py: h and ∇h of math §2 with the attractor's γ and curvature Z terms of
docs/model-format.md, the LPV base DS, the modulation of §4), and ∇h against finite differences
of h. The planted-saddle model has Z ≠ 0 (its Hessian constraint is active), so that the Z term
is exercised; the curved sets' models have Z = 0.

Tolerance: relative 1e-6 with an absolute floor of 1e-9 × the largest magnitude of the batch. An
f64 model is evaluated with libm's exp, so both sides agree to ~1e-13; 1e-6 is the issue's bound
and leaves room for the order of the sums. The f32 model's evaluator uses a polynomial exp
(2e-7 relative per kernel) and f32 sums: compared at 1e-4 of the batch's scale.
"""

from __future__ import annotations

import numpy as np
import pytest

from numpy_model import NpModel, class_h_grad, np_class


def reference(d, P):
    """h (n×M), winner, ∇h (n×M×N) and the modulated velocity of the model dict ``d`` at P, by
    the numpy model of numpy_model.py (h with its γ and curvature Z terms)."""
    m = NpModel(d)
    H, G = m.h_grad(P)
    win, vel = m.evaluate(P)
    return H, win, G, vel


def points(model, data, n=300, seed=7):
    rng = np.random.default_rng(seed)
    lo, hi = data.X.min(0), data.X.max(0)
    span = hi - lo
    return np.concatenate([rng.uniform(lo - 0.3 * span, hi + 0.3 * span, size=(n, model.dim)), data.X[::9]])


def close(a, b, rtol):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * 1e-3 * max(np.abs(b).max(), 1e-300))


@pytest.mark.parametrize("name", ["model2d_f64", "model3d_f64", "saddle_f64"])
def test_f64_evaluate_equals_numpy(name, request, small2d, small3d, saddle2d):
    model = request.getfixturevalue(name)
    data = {"model2d_f64": small2d, "model3d_f64": small3d, "saddle_f64": saddle2d}[name]
    d = model.to_dict()
    assert d["scalar"] == "f64"
    P = points(model, data)
    e = model.evaluate(P)
    H, win, G, vel = reference(d, P)
    close(e.h, H, 1e-6)
    close(e.grad, G, 1e-6)
    clear = np.sort(H, axis=1)[:, -1] - np.sort(H, axis=1)[:, -2] > 1e-9 * np.abs(H).max()
    assert clear.mean() > 0.95
    assert np.array_equal(e.winner[clear], win[clear])
    # The modulation's direction n = ∇h/‖∇h‖ is rounding noise where ∇h of the winner vanishes
    # to rounding (on the planted saddle's demos, where the Lyapunov constraints hold with
    # equality): compared where ‖∇h‖ is above 1e-9 of its largest.
    gw = np.linalg.norm(G[np.arange(len(P)), win], axis=1)
    steep = clear & (gw > 1e-9 * gw.max())
    assert steep.mean() > 0.9
    close(e.velocity[steep], vel[steep], 1e-6)


def test_f32_evaluate_is_near_numpy(model2d, small2d):
    d = model2d.to_dict()
    assert d["scalar"] == "f32"
    P = points(model2d, small2d)
    e = model2d.evaluate(P)
    H, win, G, vel = reference(d, P.astype(np.float32).astype(float))
    scale = np.abs(H).max()
    assert np.abs(e.h - H).max() < 1e-4 * scale
    assert np.abs(e.grad - G).max() < 1e-4 * np.abs(G).max()


def test_gradient_matches_finite_differences(model2d_f64, small2d):
    P = points(model2d_f64, small2d, n=50)
    e = model2d_f64.evaluate(P)
    step = 1e-6
    for k in range(model2d_f64.dim):
        dP = np.zeros_like(P)
        dP[:, k] = step
        fd = (model2d_f64.evaluate(P + dP).h - model2d_f64.evaluate(P - dP).h) / (2 * step)
        np.testing.assert_allclose(e.grad[:, :, k], fd, rtol=1e-5, atol=1e-6 * np.abs(e.grad).max())


def test_every_attractor_is_stationary_and_won_by_its_class(model2d_f64):
    e = model2d_f64.evaluate(model2d_f64.attractors)
    assert np.array_equal(e.winner, np.arange(model2d_f64.n_classes))
    own = e.grad[np.arange(model2d_f64.n_classes), e.winner]
    assert np.abs(own).max() < 1e-8 * np.abs(e.grad).max() + 1e-12
    assert np.abs(e.velocity).max() < 1e-12


def test_the_curvature_term_is_evaluated(saddle_f64, saddle2d):
    """The planted saddle's h_a has Z ≠ 0; numpy without the Z term misses the evaluator by far
    more than the tolerance near x*_a (there the term is −k·(4λ²·dᵀZd − 2λ·tr Z) ≈ 2λ·tr Z), and
    with it agrees."""
    d = saddle_f64.to_dict()
    c = d["classes"][0]
    assert c["label"] == "a"
    Z = np.array(c["curvature"])
    assert np.abs(Z).max() > 1e-4 and np.array_equal(Z, Z.T)
    assert np.linalg.eigvalsh(Z).min() >= -1e-12 * np.abs(Z).max()
    x_star = np.array(c["attractor"])
    P = np.concatenate([points(saddle_f64, saddle2d, n=100), x_star + np.random.default_rng(5).normal(scale=0.05, size=(50, 2))])
    e = saddle_f64.evaluate(P)
    H, _, G, _ = reference(d, P)
    close(e.h, H, 1e-6)
    close(e.grad, G, 1e-6)
    no_z = dict(c, curvature=np.zeros_like(Z).tolist())
    h0, _ = class_h_grad(np_class(no_z), P)
    near = np.linalg.norm(P - x_star, axis=1) < 0.1
    assert near.any()
    lam = c["kernel_precision"]
    assert np.abs(e.h[near, 0] - h0[near]).max() > 0.5 * 2 * lam * np.trace(Z)
