"""The certificate of `asvm fit` recomputed independently in numpy (float64), from `asvm inspect
--json` of the model file alone (numpy_model.py: h, ∇h and the Hessian with the curvature Z term,
the linear and LPV base DS, the modulation, RK4), without the package's evaluator:

- the certificate's own search (its per_axis^N grid over its workspace): the same per-class
  counts of converged starts, up to a few starts whose fate differs between the f32 evaluator
  and f64 numpy;
- a denser grid (61 per axis in 2-D against the certificate's 41) over the same box: per class
  the fraction of converged starts within 2 percentage points of the certificate's, and at least
  0.98 for the classes it calls certified;
- the Hessian of h_m at x*_m in closed form: negative definite, and the certificate's eigenvalues
  (central differences of the f32 evaluator's gradient) to 1e-3 relative; ∇h_m(x*_m) ≈ 0;
- on the planted saddle (conftest.planted_saddle), that the Hessian constraint removed the
  saddle: both eigenvalues at x*_a at most −0.99·δ, δ = 0.01/σ², with Z ≠ 0 doing it.

A convergent start, as the certificate counts it: the class m winning at the start, the flow
(RK4, dt 0.01, at most 2000 steps, stopping within tol = 1e-3 × scale of the current winner's
attractor) ends within tol of x*_m with m winning there.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import planted_saddle, write_demonstrations
from numpy_model import NpModel, class_h_grad, class_hessian, grid, per_class_fraction

DENSE = {1: 301, 2: 61, 3: 19}


@pytest.fixture(scope="module")
def certified(cli, tmp_path_factory):
    """curved-2d (3 demos of 60 samples per class) fitted by `asvm fit --sigma 0.8`, which
    certifies by default: (inspect --json, the report)."""
    tmp = tmp_path_factory.mktemp("certified")
    cli("example", "curved-2d", "--demos", 3, "--samples", 60, "-o", tmp / "d.csv")
    cli("fit", tmp / "d.csv", "--sigma", "0.8", "-o", tmp / "m.asvm")
    d = json.loads(cli("inspect", tmp / "m.asvm", "--json").stdout)
    report = json.loads((tmp / "m.asvm.report.json").read_text())
    assert report["certificate"] is not None, "asvm fit certifies by default"
    return d, report["certificate"]


@pytest.fixture(scope="module")
def flows(certified):
    """The numpy flow from the certificate's grid and from the dense grid, in one batch."""
    d, cert = certified
    model = NpModel(d)
    ws = cert["workspace"]
    n = d["dim"]
    own = grid(ws["lo"], ws["hi"], cert["per_axis"])
    dense = grid(ws["lo"], ws["hi"], DENSE[n])
    assert cert["halton"] == 0 and len(own) == cert["starts"]
    sw, ew, conv, _, end = model.simulate(np.concatenate([own, dense]))
    k = len(own)
    return model, (sw[:k], ew[:k], conv[:k]), (sw[k:], ew[k:], conv[k:])


def test_the_certificates_own_search_is_reproduced(certified, flows):
    d, cert = certified
    _, (sw, ew, conv), _ = flows
    assert cert["scalar"] == d["scalar"]
    for m, c in enumerate(cert["classes"]):
        assert c["label"] == d["classes"][m]["label"]
        sel = sw == m
        ok = int((conv[sel] & (ew[sel] == m)).sum())
        # Starts on a region boundary can change side between f32 and f64: a few per class.
        slack = max(2, int(0.005 * c["starts"]))
        assert abs(int(sel.sum()) - c["starts"]) <= slack, (c["label"], int(sel.sum()), c["starts"])
        assert abs(ok - c["converged"]) <= slack, (c["label"], ok, c["converged"])
    assert sum(c["starts"] for c in cert["classes"]) == cert["starts"]


def test_dense_grid_convergence_matches_the_certificate(certified, flows):
    d, cert = certified
    _, _, (sw, ew, conv) = flows
    frac = per_class_fraction(sw, ew, conv, len(d["classes"]))
    for m, c in enumerate(cert["classes"]):
        assert frac[m] is not None, f"class {c['label']} wins no start of the dense grid"
        assert abs(frac[m] - c["fraction"]) <= 0.02, (c["label"], frac[m], c["fraction"])
        if c["certified"]:
            assert frac[m] >= 0.98, (c["label"], frac[m])


def test_hessian_and_gradient_at_each_attractor(certified, flows):
    d, cert = certified
    model, _, _ = flows
    ws = cert["workspace"]
    probe = grid(ws["lo"], ws["hi"], 21)
    for c, cc in zip(model.classes, cert["classes"]):
        x = c.attractor
        H = class_hessian(c, x)
        # The closed form against central differences of numpy's own ∇h (f64, step 1e-5·σ).
        step = 1e-5 * c.sigma
        fd = np.stack([(class_h_grad(c, (x + step * e)[None])[1][0] - class_h_grad(c, (x - step * e)[None])[1][0]) / (2 * step)
                       for e in np.eye(len(x))], axis=1)
        np.testing.assert_allclose(H, 0.5 * (fd + fd.T), rtol=0, atol=1e-7 * np.abs(H).max())
        ev = np.linalg.eigvalsh(H)
        assert (ev < 0).all(), (c.label, ev)
        # The certificate's come from central differences (step 3e-3·σ) of the f32 evaluator's
        # gradient: about 1e-5 relative from the step and the f32 rounding.
        np.testing.assert_allclose(ev, cc["hessian_eigenvalues"], rtol=1e-3, err_msg=c.label)
        # ∇h(x*) = 0 up to the f32 rounding of the stored numbers.
        g_star = class_h_grad(c, x[None])[1][0]
        g_max = np.linalg.norm(class_h_grad(c, probe)[1], axis=1).max()
        assert np.linalg.norm(g_star) <= 1e-5 * g_max, (c.label, g_star, g_max)


def test_the_hessian_constraint_removes_a_planted_saddle(cli, tmp):
    write_demonstrations(tmp / "saddle.csv", planted_saddle())
    sigma = 0.1
    cli("fit", tmp / "saddle.csv", "--sigma", sigma, "--no-certify", "-o", tmp / "s.asvm")
    d = json.loads(cli("inspect", tmp / "s.asvm", "--json").stdout)
    model = NpModel(d)
    a = next(c for c in model.classes if c.label == "a")
    delta = 0.01 / sigma**2
    ev = np.linalg.eigvalsh(class_hessian(a, a.attractor))
    assert (ev <= -0.99 * delta).all(), ev
    # A non-zero curvature, whose term's −4λ²·tr Z alone is more than δ of curvature.
    lam = a.lam
    assert np.abs(a.Z).max() > 0 and 4 * lam**2 * np.trace(a.Z) > delta, a.Z
    # It is the Z term that makes x*_a a maximum: the rest of h_a has a saddle there.
    H_z = -4 * lam**2 * (2 * a.Z + np.trace(a.Z) * np.eye(len(a.Z)))
    assert np.linalg.eigvalsh(class_hessian(a, a.attractor) - H_z).max() > 0
    g = class_h_grad(a, a.attractor[None])[1][0]
    assert np.linalg.norm(g) <= 1e-6 / sigma
    report = json.loads((tmp / "s.asvm.report.json").read_text())
    assert report["certificate"] is None
    checks = next(c["checks"] for c in report["classes"] if c["label"] == "a")
    np.testing.assert_allclose(ev, checks["hessian_eigenvalues"], rtol=1e-4)
