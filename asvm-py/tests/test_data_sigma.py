"""sigma=None is the σ of the data, as `asvm fit` without --sigma takes it: the same value, the
same model bytes, and 1000 times the σ for the same demonstrations in mm."""

from __future__ import annotations

import json

import pytest

import asvm
from asvm import _asvm


def test_sigma_none_is_the_cli_default(cli, tmp):
    X, V, labels, demo = asvm.datasets.example("curved-2d", demos=2, samples=20)
    cli("example", "curved-2d", "--demos", 2, "--samples", 20, "-o", tmp / "d.csv")
    r = cli("fit", tmp / "d.csv", "-o", tmp / "m.asvm", "--no-certify")
    model = asvm.fit(X, V, labels, demo=demo)
    assert r.stderr.startswith(f"asvm: sigma = {model.report['sigma']!r} (from the data: "), r.stderr
    report = json.loads((tmp / "m.asvm.report.json").read_text())
    assert model.report["sigma"] == report["sigma"]
    assert model.to_bytes() == (tmp / "m.asvm").read_bytes()
    assert _asvm.fit_defaults() == {"sigma": None, "C": 10.0}


def test_sigma_follows_the_units():
    X, V, labels, demo = asvm.datasets.example("curved-2d", demos=2, samples=20)
    m = asvm.fit(X, V, labels, demo=demo)
    mm = asvm.fit(X * 1000, V * 1000, labels, demo=demo)
    # The report has σ as trained (f64); Model.sigma is the stored f32 model's.
    assert mm.report["sigma"] == pytest.approx(1000 * m.report["sigma"], rel=1e-12)
    assert mm.sigma == pytest.approx(1000 * m.sigma, rel=1e-6)
    assert [len(c["alpha"]) for c in mm.to_dict()["classes"]] == [len(c["alpha"]) for c in m.to_dict()["classes"]]


def test_sigma_zero_is_refused():
    X, V, labels, demo = asvm.datasets.example("curved-2d", demos=2, samples=20)
    with pytest.raises(ValueError, match=r"--sigma must be a positive number \(got 0\)"):
        asvm.fit(X, V, labels, demo=demo, sigma=0.0)
