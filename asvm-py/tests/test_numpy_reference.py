"""`Model.evaluate` against an independent numpy recomputation, in f64, from `Model.to_dict()`
alone (the formulas of docs: h and ∇h of math §2, the LPV base DS, the modulation of §4), and
∇h against finite differences of h.

Tolerance: relative 1e-6 with an absolute floor of 1e-9 × the largest magnitude of the batch. An
f64 model is evaluated with libm's exp, so both sides agree to ~1e-13; 1e-6 is the issue's bound
and leaves room for the order of the sums. The f32 model's evaluator uses a polynomial exp
(2e-7 relative per kernel) and f32 sums: compared at 1e-4 of the batch's scale.
"""

from __future__ import annotations

import numpy as np
import pytest


def class_h_grad(c, P):
    """h and ∇h of one class (dict from to_dict()) at the rows of P (n×N), vectorised."""
    lam = c["kernel_precision"]
    h = np.full(len(P), c["bias"], dtype=float)
    g = np.zeros_like(P)
    if c["alpha"]:
        Xa = np.array([a["x"] for a in c["alpha"]])
        ay = np.array([a["ay"] for a in c["alpha"]])
        D = P[:, None, :] - Xa[None, :, :]
        K = np.exp(-lam * np.einsum("nsd,nsd->ns", D, D))
        h += K @ ay
        g += -2 * lam * np.einsum("ns,s,nsd->nd", K, ay, D)
    if c["beta"]:
        Xb = np.array([b["x"] for b in c["beta"]])
        Vb = np.array([b["v"] for b in c["beta"]])
        bb = np.array([b["b"] for b in c["beta"]])
        D = P[:, None, :] - Xb[None, :, :]
        K = np.exp(-lam * np.einsum("nsd,nsd->ns", D, D))
        dv = np.einsum("nsd,sd->ns", D, Vb)
        h += 2 * lam * np.einsum("ns,s,ns->n", K, bb, dv)
        g += 2 * lam * (np.einsum("ns,s,sd->nd", K, bb, Vb) - 2 * lam * np.einsum("ns,s,ns,nsd->nd", K, bb, dv, D))
    gam = np.array(c["gamma"])
    D = P - np.array(c["attractor"])
    k = np.exp(-lam * np.einsum("nd,nd->n", D, D))
    dg = D @ gam
    h -= 2 * lam * k * dg
    g -= 2 * lam * (k[:, None] * gam[None, :] - 2 * lam * (k * dg)[:, None] * D)
    return h, g


def base_velocity(c, P):
    ds = c["base_ds"]
    E = P - np.array(c["attractor"])
    comps = ds["components"]
    if ds["kind"] == "linear" or len(comps) == 1:
        return E @ np.array(comps[0]["A"]).T
    logits = []
    for k in comps:
        cov = np.array(k["cov"])
        diff = P - np.array(k["mean"])
        sign, logdet = np.linalg.slogdet(cov)
        assert sign > 0
        maha = np.einsum("nd,nd->n", diff, np.linalg.solve(cov, diff.T).T)
        logits.append(np.log(k["prior"]) - 0.5 * (logdet + P.shape[1] * np.log(2 * np.pi) + maha))
    L = np.array(logits).T
    W = np.exp(L - L.max(axis=1, keepdims=True))
    W /= W.sum(axis=1, keepdims=True)
    return sum(W[:, [i]] * (E @ np.array(k["A"]).T) for i, k in enumerate(comps))


def reference(d, P):
    hg = [class_h_grad(c, P) for c in d["classes"]]
    H = np.stack([h for h, _ in hg], axis=1)
    G = np.stack([g for _, g in hg], axis=1)
    win = H.argmax(axis=1)
    vel = np.empty_like(P)
    for i, x in enumerate(P):
        c = d["classes"][win[i]]
        v0 = base_velocity(c, x[None, :])[0]
        g = G[i, win[i]]
        r = np.linalg.norm(x - np.array(c["attractor"]))
        eps = d["epsilon"] * min(1.0, r / d["fade_radius"])
        gn = np.linalg.norm(g)
        if gn == 0:
            vel[i] = v0
            continue
        n = g / gn
        dn = n @ v0
        vel[i] = v0 + (max(eps, dn) - dn) * n
    return H, win, G, vel


def points(model, data, n=300, seed=7):
    rng = np.random.default_rng(seed)
    lo, hi = data.X.min(0), data.X.max(0)
    span = hi - lo
    return np.concatenate([rng.uniform(lo - 0.3 * span, hi + 0.3 * span, size=(n, model.dim)), data.X[::9]])


def close(a, b, rtol):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * 1e-3 * max(np.abs(b).max(), 1e-300))


@pytest.mark.parametrize("name", ["model2d_f64", "model3d_f64"])
def test_f64_evaluate_equals_numpy(name, request, small2d, small3d):
    model = request.getfixturevalue(name)
    data = small2d if model.dim == 2 else small3d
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
    close(e.velocity[clear], vel[clear], 1e-6)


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
