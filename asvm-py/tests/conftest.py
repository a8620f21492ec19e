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


@pytest.fixture
def tmp(tmp_path):
    return tmp_path
