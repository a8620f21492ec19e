"""`asvm eval` (the asvm-core f32 evaluator, the firmware's own code) against an independent f64
recomputation with numpy from `asvm inspect --json` (the formulas of asvm-math.md §2 and §4, and
the curvature term of docs/model-format.md).

Tolerances: the f32 evaluator agrees with the f64 reference to about 2e-7 of the sum of absolute
kernel terms (asvm-core's own tests measure this); here 4e-6 of that sum for h and ∇h, and 1e-4
(relative) for the modulated velocity, whose normal n = ∇h/‖∇h‖ amplifies the gradient's error
where ‖∇h‖ is small.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np

from asvm_hil.binaries import find_binary


def run(*args, cwd):
    return subprocess.run([str(find_binary("asvm")), *map(str, args)], cwd=cwd, check=True,
                          capture_output=True, text=True).stdout


def h_and_grad(c, x):
    lam = c["kernel_precision"]
    h, g, scale = c["bias"], np.zeros_like(x), abs(c["bias"])
    for a in c["alpha"]:
        d = x - np.array(a["x"])
        k = np.exp(-lam * d @ d)
        h += a["ay"] * k
        g += -2 * lam * a["ay"] * k * d
        scale += abs(a["ay"] * k)
    for b in c["beta"]:
        d = x - np.array(b["x"])
        v = np.array(b["v"])
        k = np.exp(-lam * d @ d)
        h += 2 * lam * b["b"] * k * (d @ v)
        g += 2 * lam * b["b"] * k * (v - 2 * lam * d * (d @ v))
        scale += abs(2 * lam * b["b"] * k * (d @ v)) + abs(2 * lam * b["b"] * k)
    d = x - np.array(c["attractor"])
    gam = np.array(c["gamma"])
    k = np.exp(-lam * d @ d)
    h -= 2 * lam * k * (d @ gam)
    g -= 2 * lam * k * (gam - 2 * lam * d * (d @ gam))
    scale += abs(2 * lam * k * (d @ gam))
    # curvature Z (model format 2): h -= k (4λ² dᵀZd − 2λ tr Z),
    # ∇h -= k [8λ² Zd − 2λ d (4λ² dᵀZd − 2λ tr Z)]
    z = np.array(c["curvature"])
    inner = 4 * lam**2 * (d @ z @ d) - 2 * lam * np.trace(z)
    h -= k * inner
    g -= k * (8 * lam**2 * (z @ d) - 2 * lam * d * inner)
    scale += abs(k * 4 * lam**2 * (d @ z @ d)) + abs(k * 2 * lam * np.trace(z))
    return h, g, scale


def base_velocity(c, x):
    ds = c["base_ds"]
    e = x - np.array(c["attractor"])
    comps = ds["components"]
    if ds["kind"] == "linear":
        return np.array(comps[0]["A"]) @ e
    logs = []
    for k in comps:
        cov = np.array(k["cov"])
        diff = x - np.array(k["mean"])
        _, logdet = np.linalg.slogdet(cov)
        logs.append(np.log(k["prior"]) - 0.5 * logdet - 0.5 * len(x) * np.log(2 * np.pi)
                    - 0.5 * diff @ np.linalg.solve(cov, diff))
    logs = np.array(logs)
    w = np.exp(logs - logs.max())
    w /= w.sum()
    return sum(wk * np.array(k["A"]) @ e for wk, k in zip(w, comps))


def modulated(model, x):
    hs = [h_and_grad(c, x) for c in model["classes"]]
    m = int(np.argmax([h for h, _, _ in hs]))
    c = model["classes"][m]
    g = hs[m][1]
    v0 = base_velocity(c, x)
    r = np.linalg.norm(x - np.array(c["attractor"]))
    eps = model["epsilon"] * min(1.0, r / model["fade_radius"])
    gn = np.linalg.norm(g)
    if gn == 0:
        return hs, m, v0
    n = g / gn
    d = n @ v0
    return hs, m, v0 - d * n + max(eps, d) * n


def test_eval_matches_numpy_recomputation(tmp_path, hil_metric):
    run("example", "curved-2d", "--demos", "2", "--samples", "30", "-o", "d.csv", cwd=tmp_path)
    # Without the certification search: inside the VM it costs minutes, and its virtual
    # constraints are β support vectors like the others (the Hessian constraint's Z is there).
    run("fit", "d.csv", "-o", "m.asvm", "--sigma", "0.4", "--base-ds", "lpv:2", "--no-certify", cwd=tmp_path)
    model = json.loads(run("inspect", "m.asvm", "--json", cwd=tmp_path))
    assert model["scalar"] == "f32" and model["dim"] == 2
    rng = np.random.default_rng(3)
    pts = np.vstack([rng.uniform(-2.2, 2.2, size=(300, 2)),
                     [c["attractor"] for c in model["classes"]],
                     [c["alpha"][0]["x"] for c in model["classes"]]])
    (tmp_path / "p.csv").write_text("x0,x1\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in pts))
    out = run("eval", "m.asvm", "p.csv", cwd=tmp_path).strip().splitlines()
    mc = len(model["classes"])
    assert out[0].split(",") == [f"h{i}" for i in range(mc)] + ["winner", "g0", "g1", "v0", "v1"]
    labels = [c["label"] for c in model["classes"]]
    worst_h = worst_g = worst_v = 0.0
    for line, x in zip(out[1:], pts):
        # The winner column is the class label.
        row = [labels.index(v) if i == mc else float(v) for i, v in enumerate(line.split(","))]
        hs, m, v = modulated(model, x.astype(np.float32).astype(np.float64))
        for i, (h, _, scale) in enumerate(hs):
            worst_h = max(worst_h, abs(row[i] - h) / (1 + scale))
        top = sorted(h for h, _, _ in hs)
        if top[-1] - top[-2] > 1e-4:
            assert int(row[mc]) == m, f"winner at {x}"
            g, gs = hs[m][1], hs[m][2]
            worst_g = max(worst_g, np.abs(np.array(row[mc + 1:mc + 3]) - g).max() / (1 + gs))
            if np.linalg.norm(g) > 1e-3:
                worst_v = max(worst_v, np.abs(np.array(row[mc + 3:mc + 5]) - v).max() / (1 + np.linalg.norm(v)))
    hil_metric("eval_vs_numpy_h", worst_h)
    hil_metric("eval_vs_numpy_grad", worst_g)
    hil_metric("eval_vs_numpy_velocity", worst_v)
    assert worst_h < 4e-6
    assert worst_g < 4e-6
    assert worst_v < 1e-4
