"""Shared fixtures: the `asvm` command-line tool (to compare against), small data sets and the
models fitted on them (session-scoped: each fit once)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import asvm

ROOT = Path(__file__).resolve().parents[2]


def cli_path() -> Path:
    """The `asvm` binary: $ASVM_CLI, else the newest of target/{release,debug}/asvm."""
    env = os.environ.get("ASVM_CLI")
    if env:
        return Path(env)
    found = [p for p in (ROOT / "target/release/asvm", ROOT / "target/debug/asvm") if p.exists()]
    if not found:
        pytest.fail("the asvm CLI is not built: cargo build --release -p asvm-train --bin asvm (or set ASVM_CLI)")
    return max(found, key=lambda p: p.stat().st_mtime)


@pytest.fixture(scope="session")
def cli():
    exe = cli_path()

    def run(*args, cwd=None, check=True):
        r = subprocess.run([str(exe), *map(str, args)], cwd=cwd, capture_output=True, text=True)
        if check and r.returncode != 0:
            raise AssertionError(f"asvm {' '.join(map(str, args))} exited {r.returncode}: {r.stderr}")
        return r

    return run


@pytest.fixture(scope="session")
def small2d():
    """curved-2d with 3 demonstrations of 40 samples per class: 480 points, 4 classes."""
    return asvm.datasets.example("curved-2d", demos=3, samples=40)


@pytest.fixture(scope="session")
def small3d():
    """curved-3d with 3 demonstrations of 40 samples per class: 360 points, 3 classes."""
    return asvm.datasets.example("curved-3d", demos=3, samples=40)


@pytest.fixture(scope="session")
def model2d(small2d):
    X, V, labels, demo = small2d
    return asvm.fit(X, V, labels, demo=demo, sigma=0.8)


@pytest.fixture(scope="session")
def model2d_f64(small2d):
    X, V, labels, demo = small2d
    return asvm.fit(X, V, labels, demo=demo, sigma=0.8, scalar="f64")


@pytest.fixture(scope="session")
def model3d_f64(small3d):
    X, V, labels, demo = small3d
    return asvm.fit(X, V, labels, demo=demo, sigma=1.0, scalar="f64")


def planted_saddle() -> asvm.datasets.Demonstrations:
    """Two classes side by side, each demonstrated by two straight demos meeting head-on at its
    attractor: class a (0,1)→(0,0) and (0,-1)→(0,0), class b (1,1)→(1,0) and (1,-1)→(1,0), 6
    samples each (5 steps of 0.2 at unit speed toward the end, the last at rest). At σ = 0.1,
    without the trainer's Hessian constraint, x*_a is a saddle of h_a; with it (the default)
    h_a has a non-zero curvature Z, whose term makes x*_a a strict maximum."""
    X, V, labels, demo = [], [], [], []
    for cls, x0 in (("a", 0.0), ("b", 1.0)):
        for d, s in (("1", 1.0), ("2", -1.0)):
            for i in range(6):
                X.append([x0, s * (1.0 - 0.2 * i)])
                V.append([0.0, -s if i < 5 else 0.0])
                labels.append(cls)
                demo.append(d)
    return asvm.datasets.Demonstrations(np.array(X), np.array(V), labels, demo)


def write_demonstrations(path: Path, data: asvm.datasets.Demonstrations) -> None:
    """The demonstrations CSV (docs/data-format.md): class,demo,x0..,v0.., floats by repr."""
    n = data.X.shape[1]
    head = ",".join(["class", "demo"] + [f"x{i}" for i in range(n)] + [f"v{i}" for i in range(n)])
    rows = [",".join([c, d] + [repr(float(v)) for v in (*x, *v)]) for c, d, x, v in zip(data.labels, data.demo, data.X, data.V)]
    path.write_text("\n".join([head, *rows]) + "\n")


@pytest.fixture(scope="session")
def saddle2d():
    return planted_saddle()


@pytest.fixture(scope="session")
def saddle_f64(saddle2d):
    """The planted saddle at σ = 0.1 in f64: the Hessian constraint is active (Z ≠ 0)."""
    X, V, labels, demo = saddle2d
    return asvm.fit(X, V, labels, demo=demo, sigma=0.1, scalar="f64")


@pytest.fixture
def tmp(tmp_path):
    return tmp_path
