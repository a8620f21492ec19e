"""The Python package's figures (BENCHMARKS.md, "Python package"): wheel size, import time,
per-point evaluation cost from Python against the Rust evaluator alone, and a 28,000-point fit
from Python against `asvm fit` on the same file.

    scripts/setup-python.sh && asvm-py/.venv/bin/python asvm-py/bench/bench.py [--skip-28k] [--runs 2]

Wall times on a shared machine: read the ratios, measured side by side in one run. Writes
target/bench-python/results.json.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import asvm

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "target" / "bench-python"


def sh(*args, **kw):
    return subprocess.run([str(a) for a in args], check=True, capture_output=True, text=True, **kw)


def import_time(reps=9):
    code = "import time; t = time.perf_counter(); import asvm; print(time.perf_counter() - t)"
    ts = [float(sh(sys.executable, "-c", code, cwd="/").stdout) for _ in range(reps)]
    return statistics.median(ts)


def best(f, reps):
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return min(ts)


def evaluation(cli, reps=20):
    X, V, labels, demo = asvm.datasets.example("curved-2d")
    model = asvm.fit(X, V, labels, demo=demo, sigma=0.8)
    svs = sum(c["solve"]["alpha_svs"] + c["solve"]["beta_svs"] for c in model.report["classes"])
    rng = np.random.default_rng(0)
    lo, hi = X.min(0), X.max(0)
    P = rng.uniform(lo - 0.25 * (hi - lo), hi + 0.25 * (hi - lo), size=(10_000, 2))
    OUT.mkdir(parents=True, exist_ok=True)
    model.save(OUT / "eval.asvm")
    (OUT / "points.csv").write_text("\n".join(f"{a!r},{b!r}" for a, b in P.tolist()) + "\n")
    sh("cargo", "build", "--release", "-q", "-p", "asvm-train", "--example", "eval_timing", cwd=ROOT)
    # Python and Rust in turns, the best of each: both see the same machine.
    py_vel = py_eval = rust_vel = rust_eval = float("inf")
    for _ in range(3):
        py_vel = min(py_vel, best(lambda: model.velocity(P), reps) / len(P) * 1e9)
        py_eval = min(py_eval, best(lambda: model.evaluate(P), reps) / len(P) * 1e9)
        r = json.loads(sh(ROOT / "target/release/examples/eval_timing", OUT / "eval.asvm", OUT / "points.csv", reps).stdout)
        rust_vel = min(rust_vel, r["velocity_ns_per_point"])
        rust_eval = min(rust_eval, r["evaluate_ns_per_point"])
    return {
        "model": f"curved-2d, 2000 points, sigma 0.8, f32, {model.n_classes} classes, {svs} support vectors",
        "points": len(P),
        "python_velocity_ns_per_point": py_vel,
        "rust_velocity_ns_per_point": rust_vel,
        "python_evaluate_ns_per_point": py_eval,
        "rust_evaluate_ns_per_point": rust_eval,
    }


def fit_28k(cli, runs):
    csv = OUT / "p28000.csv"
    sh(cli, "example", "curved-2d", "--demos", 70, "--samples", 100, "-o", csv)
    data = asvm.datasets.read_csv(csv)
    assert len(data.X) == 28_000
    rows = []
    for r in range(runs):
        # Alternate the order so that neither side always runs on a warmer machine.
        for side in (["cli", "python"] if r % 2 == 0 else ["python", "cli"]):
            t = time.perf_counter()
            if side == "cli":
                # asvm.fit certifies only with certify=True: the CLI's fit without its search.
                sh(cli, "fit", csv, "-o", OUT / "m28k-cli.asvm", "--base-ds", "linear", "--no-certify")
            else:
                m = asvm.fit(data.X, data.V, data.labels, demo=data.demo, base_ds="linear")
                m.save(OUT / "m28k-py.asvm")
            rows.append({"run": r, "side": side, "seconds": time.perf_counter() - t})
            print(f"  28k fit run {r} {side}: {rows[-1]['seconds']:.1f} s", flush=True)
    same = (OUT / "m28k-cli.asvm").read_bytes() == (OUT / "m28k-py.asvm").read_bytes()
    cli_s = statistics.median(x["seconds"] for x in rows if x["side"] == "cli")
    py_s = statistics.median(x["seconds"] for x in rows if x["side"] == "python")
    return {"runs": rows, "cli_median_s": cli_s, "python_median_s": py_s, "ratio": py_s / cli_s, "same_bytes": same}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-28k", action="store_true")
    ap.add_argument("--runs", type=int, default=2, help="28k fits per side (default 2)")
    a = ap.parse_args()
    sh("cargo", "build", "--release", "-q", "-p", "asvm-train", "--bin", "asvm", cwd=ROOT)
    cli = ROOT / "target/release/asvm"
    wheels = glob.glob(str(ROOT / "target/wheels/asvm-*.whl"))
    res = {
        "wheel": {os.path.basename(w): os.path.getsize(w) for w in wheels},
        "import_seconds_median_of_9": import_time(),
        "load_average_start": os.getloadavg(),
    }
    print(json.dumps(res, indent=1), flush=True)
    res["evaluation"] = evaluation(cli)
    print(json.dumps(res["evaluation"], indent=1), flush=True)
    if not a.skip_28k:
        res["fit_28000"] = fit_28k(cli, a.runs)
    res["load_average_end"] = os.getloadavg()
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "results.json").write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
