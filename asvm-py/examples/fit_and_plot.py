"""Fit the built-in curved 2-D demonstrations, plot the learned flow, save the model.

    python asvm-py/examples/fit_and_plot.py -o out/python

writes out/python/curved-2d.asvm (read it with `asvm inspect`, sign and flash it) and
out/python/flow.png: the regions of the four classes (where each h_m is the largest), their
borders, streamlines of the modulated flow, the demonstrations and the attractors.
Needs matplotlib (pip install matplotlib).
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import asvm


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="out/python", help="output folder (default out/python)")
    ap.add_argument("--sigma", type=float, default=0.8, help="kernel width (default 0.8)")
    args = ap.parse_args()
    os.makedirs(args.output, exist_ok=True)

    X, V, labels, demo = asvm.datasets.example("curved-2d")
    model = asvm.fit(X, V, labels, demo=demo, sigma=args.sigma, progress=True)
    path = os.path.join(args.output, "curved-2d.asvm")
    model.save(path)
    print(f"wrote {path}: {model}")
    for c in model.report["classes"]:
        chk = c["checks"]
        print(f"  class {c['label']}: {c['solve']['alpha_svs']} α-SVs, {c['solve']['beta_svs']} β-SVs, "
              f"min margin {chk['worst_margin']:.2e}, |∇h(x*)| {chk['grad_at_attractor']:.1e}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = X.min(0), X.max(0)
    pad = 0.25 * (hi - lo)
    xs = np.linspace(lo[0] - pad[0], hi[0] + pad[0], 300)
    ys = np.linspace(lo[1] - pad[1], hi[1] + pad[1], 300)
    gx, gy = np.meshgrid(xs, ys)
    P = np.column_stack([gx.ravel(), gy.ravel()])
    ev = model.evaluate(P)
    win = ev.winner.reshape(gx.shape)
    vel = ev.velocity.reshape(gx.shape + (2,))
    h = ev.h
    colours = plt.cm.tab10(np.arange(model.n_classes))

    fig, ax = plt.subplots(figsize=(7, 7), dpi=150)
    ax.contourf(gx, gy, win, levels=np.arange(model.n_classes + 1) - 0.5, colors=colours, alpha=0.18)
    # A class's region is where h_m − max_{k≠m} h_k > 0; its border is that function's zero level.
    for m in range(model.n_classes):
        others = np.max(np.delete(h, m, axis=1), axis=1)
        ax.contour(gx, gy, (h[:, m] - others).reshape(gx.shape), levels=[0.0], colors="k", linewidths=0.8)
    speed = np.linalg.norm(vel, axis=2)
    ax.streamplot(xs, ys, vel[..., 0], vel[..., 1], color="0.35", density=1.3, linewidth=0.6, arrowsize=0.7)
    from matplotlib.lines import Line2D

    lab = np.array(labels)
    handles = []
    for m, name in enumerate(model.labels):
        sel = lab == name
        ax.plot(X[sel, 0], X[sel, 1], ".", ms=1.5, color=colours[m])
        handles.append(Line2D([], [], ls="", marker="o", ms=4, color=colours[m], label=f"class {name} demonstrations"))
    ax.plot(model.attractors[:, 0], model.attractors[:, 1], "k*", ms=11)
    handles.append(Line2D([], [], ls="", marker="*", ms=9, color="k", label="attractors x*"))
    handles.append(Line2D([], [], color="k", lw=0.8, label="region borders"))
    handles.append(Line2D([], [], color="0.35", lw=0.6, label="modulated flow"))
    for m, name in enumerate(model.labels):
        ax.annotate(name, model.attractors[m], xytext=(6, 6), textcoords="offset points", fontsize=11, weight="bold")
    ax.set_xlim(xs[0], xs[-1])
    ax.set_ylim(ys[0], ys[-1])
    ax.set_aspect("equal")
    ax.set_xlabel("x0")
    ax.set_ylabel("x1")
    ax.set_title(f"A-SVM flow, curved-2d: σ = {model.sigma:g}, C = {model.report['C']:g}, {model.scalar}")
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=4, fontsize=7, frameon=False)
    fig.tight_layout()
    out = os.path.join(args.output, "flow.png")
    fig.savefig(out)
    print(f"wrote {out} (max speed {speed.max():.2f})")


if __name__ == "__main__":
    main()
