"""An independent numpy (float64) implementation of a model as ``asvm inspect --json`` (or
``Model.to_dict()``) prints it: h_m, ∇h_m and the Hessian of h_m (docs/model-format.md: the
centres' α and β terms, the attractor's γ term and its curvature Z term), the base DS (linear and
LPV), the modulation, and the RK4 simulation of the certification search, all vectorised over the
points. Nothing here calls the package: the tests compare the package's evaluator and the
trainer's certificate against it.

For one class, with λ = kernel_precision, k(a, b) = exp(−λ‖a − b‖²), d = x − x*:

    h(x) = bias + Σ_α k(x, x_c)·ay_c + Σ_β 2λ·b_c·k(x, x_c)·(x − x_c)ᵀv_c
           − 2λ·k(x, x*)·γᵀd − k(x, x*)·(4λ²·dᵀZd − 2λ·tr Z)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional

import numpy as np


@dataclass
class NpClass:
    """One class of the JSON as arrays."""

    label: str
    lam: float
    bias: float
    attractor: np.ndarray  # N
    gamma: np.ndarray  # N
    Z: np.ndarray  # N×N
    Xa: np.ndarray  # α centres, a×N
    ay: np.ndarray  # a
    Xb: np.ndarray  # β centres, b×N
    Vb: np.ndarray  # b×N
    bb: np.ndarray  # b
    linear: bool
    A: np.ndarray  # K×N×N
    means: np.ndarray  # K×N
    cov_inv: np.ndarray  # K×N×N
    log_w0: np.ndarray  # K: ln prior − ½(ln det cov + N ln 2π)
    priors: np.ndarray  # K

    @property
    def sigma(self) -> float:
        return float(np.sqrt(1.0 / (2.0 * self.lam)))


def np_class(c: dict) -> NpClass:
    n = len(c["attractor"])
    ds = c["base_ds"]
    comps = ds["components"]
    covs = np.array([k["cov"] for k in comps], dtype=float).reshape(-1, n, n)
    signs, logdets = np.linalg.slogdet(covs)
    assert (signs > 0).all(), "a base-DS covariance is not positive definite"
    priors = np.array([k["prior"] for k in comps], dtype=float)
    return NpClass(
        label=c["label"],
        lam=float(c["kernel_precision"]),
        bias=float(c["bias"]),
        attractor=np.array(c["attractor"], dtype=float),
        gamma=np.array(c["gamma"], dtype=float),
        Z=np.array(c.get("curvature", np.zeros((n, n))), dtype=float).reshape(n, n),
        Xa=np.array([a["x"] for a in c["alpha"]], dtype=float).reshape(-1, n),
        ay=np.array([a["ay"] for a in c["alpha"]], dtype=float),
        Xb=np.array([b["x"] for b in c["beta"]], dtype=float).reshape(-1, n),
        Vb=np.array([b["v"] for b in c["beta"]], dtype=float).reshape(-1, n),
        bb=np.array([b["b"] for b in c["beta"]], dtype=float),
        linear=ds["kind"] == "linear" or len(comps) == 1,
        A=np.array([k["A"] for k in comps], dtype=float).reshape(-1, n, n),
        means=np.array([k["mean"] for k in comps], dtype=float).reshape(-1, n),
        cov_inv=np.linalg.inv(covs),
        log_w0=np.log(priors) - 0.5 * (logdets + n * np.log(2 * np.pi)),
        priors=priors,
    )


def class_h_grad(c: NpClass, P: np.ndarray):
    """h and ∇h of one class at the rows of P (n×N)."""
    H, G = h_grad([c], P)
    return H[:, 0], G[:, 0]


def h_grad(classes: List[NpClass], P: np.ndarray):
    """h (n×M) and ∇h (n×M×N) of every class at the rows of P (n×N).

    The α and β centres of all classes side by side as kernel terms k·(a + dᵀq), d = x − x_c
    (α: a = ay, q = 0; β: a = 0, q = 2λb·v), with ∇ = k·q − 2λ·k·(a + dᵀq)·d, summed per class
    per class; loops over the N axes on n×S arrays. Then per class the
    attractor's γ and Z terms."""
    n, dim = P.shape
    mc = len(classes)
    C = np.concatenate([np.concatenate([c.Xa, c.Xb]) for c in classes]).reshape(-1, dim)
    a = np.concatenate([np.concatenate([c.ay, np.zeros(len(c.bb))]) for c in classes])
    Q = np.concatenate([np.concatenate([np.zeros_like(c.Xa), 2 * c.lam * c.bb[:, None] * c.Vb]) for c in classes]).reshape(-1, dim)
    counts = [len(c.ay) + len(c.bb) for c in classes]
    ends = np.cumsum(counts)
    slices = [slice(e - k, e) for e, k in zip(ends, counts)]
    lam_s = np.concatenate([np.full(k, c.lam) for k, c in zip(counts, classes)])
    D = [P[:, [i]] - C[None, :, i] for i in range(dim)]
    K = np.exp(-lam_s[None, :] * sum(Di * Di for Di in D))
    KF = K * (a[None, :] + sum(D[i] * Q[None, :, i] for i in range(dim)))
    GS = [K * Q[None, :, i] - 2 * lam_s[None, :] * KF * D[i] for i in range(dim)]
    # Sums per class over its own centres (no BLAS: a matrix product with a 0/1 matrix is slower
    # than these sums on small arrays once the BLAS threads start).
    H = np.stack([c.bias + KF[:, sl].sum(axis=1) for c, sl in zip(classes, slices)], axis=1)
    G = np.stack([np.stack([Gi[:, sl].sum(axis=1) for Gi in GS], axis=1) for sl in slices], axis=1)
    for m, c in enumerate(classes):
        lam = c.lam
        E = P - c.attractor
        k = np.exp(-lam * np.einsum("nd,nd->n", E, E))
        # γ: −2λ·k·γᵀd, ∇ = −2λ·[k·γ − 2λ·k·(γᵀd)·d].
        dg = E @ c.gamma
        H[:, m] -= 2 * lam * k * dg
        G[:, m] -= 2 * lam * (k[:, None] * c.gamma[None, :] - 2 * lam * (k * dg)[:, None] * E)
        # Z: −k·s with s = 4λ²·dᵀZd − 2λ·tr Z, ∇ = −k·[8λ²·Zd − 2λ·s·d].
        Zd = E @ c.Z.T
        s = 4 * lam**2 * np.einsum("nd,nd->n", E, Zd) - 2 * lam * np.trace(c.Z)
        H[:, m] -= k * s
        G[:, m] -= k[:, None] * (8 * lam**2 * Zd - 2 * lam * s[:, None] * E)
    return H, G


def class_hessian(c: NpClass, x: np.ndarray) -> np.ndarray:
    """The Hessian of h of one class at the point x (N), in closed form, term by term.

    A kernel term k(x, x_c)·(a + dᵀq), d = x − x_c (α: a = ay, q = 0; β: a = 0, q = 2λb·v; γ: the
    centre x*, a = 0, q = −2λγ) has the Hessian
        k·[(a + dᵀq)·(4λ²·ddᵀ − 2λ·I) − 2λ·(qdᵀ + dqᵀ)],
    and the Z term −k·s(d) (s = 4λ²·dᵀZd − 2λ·tr Z, ∇s = 8λ²·Zd)
        −k·[s·(4λ²·ddᵀ − 2λ·I) − 2λ·(d·∇sᵀ + ∇s·dᵀ) + 8λ²·Z],
    which is −4λ²·(2Z + tr Z·I) at d = 0.
    """
    lam = c.lam
    n = len(x)
    eye = np.eye(n)

    def kernel_terms(X, a, Q):
        H = np.zeros((n, n))
        for xc, ac, q in zip(X, a, Q):
            d = x - xc
            k = np.exp(-lam * d @ d)
            f = ac + d @ q
            H += k * (f * (4 * lam**2 * np.outer(d, d) - 2 * lam * eye) - 2 * lam * (np.outer(q, d) + np.outer(d, q)))
        return H

    H = kernel_terms(c.Xa, c.ay, np.zeros_like(c.Xa))
    H += kernel_terms(c.Xb, np.zeros(len(c.bb)), 2 * lam * c.bb[:, None] * c.Vb)
    H += kernel_terms(c.attractor[None, :], [0.0], (-2 * lam * c.gamma)[None, :])
    d = x - c.attractor
    k = np.exp(-lam * d @ d)
    s = 4 * lam**2 * d @ c.Z @ d - 2 * lam * np.trace(c.Z)
    ds = 8 * lam**2 * c.Z @ d
    H -= k * (s * (4 * lam**2 * np.outer(d, d) - 2 * lam * eye) - 2 * lam * (np.outer(d, ds) + np.outer(ds, d)) + 8 * lam**2 * c.Z)
    return 0.5 * (H + H.T)


def base_velocity(c: NpClass, P: np.ndarray) -> np.ndarray:
    """f(x) = Σ_k w_k(x)·A_k·(x − x*), w_k the Gaussian posteriors (log-sum-exp; the priors
    where no density is finite, as the evaluator falls back)."""
    E = P - c.attractor
    if c.linear:
        return E @ c.A[0].T
    dim = P.shape[1]
    diff = [P[:, [i]] - c.means[None, :, i] for i in range(dim)]
    maha = sum(diff[i] * c.cov_inv[None, :, i, j] * diff[j] for i in range(dim) for j in range(dim))
    L = c.log_w0[None, :] - 0.5 * maha
    finite = np.isfinite(L)
    best = np.where(finite, L, -np.inf).max(axis=1, keepdims=True)
    W = np.where(finite, np.exp(L - np.where(np.isfinite(best), best, 0.0)), 0.0)
    none = ~finite.any(axis=1)
    W[none] = c.priors
    W /= W.sum(axis=1, keepdims=True)
    return np.stack([sum((W @ c.A[:, i, j]) * E[:, j] for j in range(dim)) for i in range(dim)], axis=1)


class NpModel:
    """A whole model: the winner, the modulated velocity, the simulation."""

    def __init__(self, d: dict) -> None:
        self.classes: List[NpClass] = [np_class(c) for c in d["classes"]]
        self.epsilon = float(d["epsilon"])
        self.fade_radius = float(d["fade_radius"])
        self.attractors = np.array([c.attractor for c in self.classes])
        # The evaluator's gradient floor (MIN_POSITIVE / EPSILON of its scalar type).
        fi = np.finfo(np.float32 if d.get("scalar", "f64") == "f32" else np.float64)
        self.grad_floor = float(fi.tiny / fi.eps)

    @property
    def scale(self) -> float:
        """The largest distance between two attractors, at least the largest σ."""
        s = max(c.sigma for c in self.classes)
        A = self.attractors
        for i in range(len(A)):
            for j in range(i):
                s = max(s, float(np.linalg.norm(A[i] - A[j])))
        return s

    def h_grad(self, P: np.ndarray):
        """H (n×M) and ∇h (n×M×N) of every class."""
        return h_grad(self.classes, P)

    def winner(self, P: np.ndarray) -> np.ndarray:
        return self.h_grad(P)[0].argmax(axis=1)

    def evaluate(self, P: np.ndarray):
        """(winner, modulated velocity) at the rows of P."""
        H, G = self.h_grad(P)
        win = H.argmax(axis=1)  # the lowest index on ties, as the evaluator
        g = G[np.arange(len(P)), win]
        v0 = np.empty_like(P, dtype=float)
        for m, c in enumerate(self.classes):
            sel = win == m
            if sel.any():
                v0[sel] = base_velocity(c, P[sel])
        r = np.linalg.norm(P - self.attractors[win], axis=1)
        eps = self.epsilon * np.minimum(1.0, r / self.fade_radius)
        return win, modulate(v0, g, eps, self.grad_floor)

    def velocity(self, P: np.ndarray) -> np.ndarray:
        return self.evaluate(P)[1]

    def simulate(self, starts: np.ndarray, dt: float = 0.01, steps: int = 2000, tol_rel: float = 1e-3,
                 stop_rel: float = 1.0):
        """RK4 from every row of ``starts`` at once, as the certification search integrates
        (analysis::simulate with its options: at most ``steps`` steps of ``dt``, stopping once
        within ``stop_rel``·tol of the current winner's attractor, tol = ``tol_rel``·scale).
        Returns (start winner, end winner, converged, steps, end): converged is within tol of the
        end winner's attractor."""
        tol = tol_rel * self.scale
        x = np.array(starts, dtype=float, copy=True)
        win, k1 = self.evaluate(x)
        start_win = win.copy()
        taken = np.zeros(len(x), dtype=int)
        active = np.ones(len(x), dtype=bool)
        for _ in range(steps):
            active &= np.linalg.norm(x - self.attractors[win], axis=1) > stop_rel * tol
            idx = np.flatnonzero(active)
            if not len(idx):
                break
            xa = x[idx]
            a1 = k1[idx]
            a2 = self.velocity(xa + 0.5 * dt * a1)
            a3 = self.velocity(xa + 0.5 * dt * a2)
            a4 = self.velocity(xa + dt * a3)
            xn = xa + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
            assert np.isfinite(xn).all()
            x[idx] = xn
            # The winner after the step, and the next step's first slope (the same evaluation).
            win[idx], k1[idx] = self.evaluate(xn)
            taken[idx] += 1
        converged = np.linalg.norm(x - self.attractors[win], axis=1) <= tol
        return start_win, win, converged, taken, x


def modulate(v0: np.ndarray, g: np.ndarray, eps: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """ẋ = v0 − d·n + max(ε_eff, d)·n, n = ∇h/‖∇h‖, d = nᵀv0; v0 unchanged where ∇h is below the
    floor (largest component) or not finite."""
    gmax = np.abs(g).max(axis=1)
    ok = (gmax >= floor) & np.isfinite(gmax) & (gmax > 0)
    out = v0.copy()
    gs = g[ok] / gmax[ok, None]
    nrm = gs / np.linalg.norm(gs, axis=1, keepdims=True)
    d = np.einsum("nd,nd->n", nrm, v0[ok])
    out[ok] = v0[ok] + (np.maximum(eps[ok], d) - d)[:, None] * nrm
    return out


def grid(lo, hi, k: int) -> np.ndarray:
    """k points per axis from lo to hi inclusive (k^N points, axis 0 varying fastest), as
    Region::grid."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    axes = [lo[i] + np.arange(k) / (k - 1) * (hi[i] - lo[i]) for i in range(len(lo))]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel(order="F") for m in mesh], axis=1)


def per_class_fraction(start_win, end_win, converged, m_classes: int) -> List[Optional[float]]:
    """Per class m: of the starts won by m, the fraction whose flow ends converged at x*_m with m
    winning (the certificate's ``fraction``; None for a class that wins no start)."""
    out: List[Optional[float]] = []
    for m in range(m_classes):
        sel = start_win == m
        out.append(float((converged[sel] & (end_win[sel] == m)).mean()) if sel.any() else None)
    return out
