"""The package and the `asvm` CLI are one trainer and one evaluator: the same data and options
give the same model file bytes, report and evaluations."""

from __future__ import annotations

import json

import numpy as np
import pytest

import asvm

TIMINGS = {"seconds", "solver_seconds"}


def strip_timings(report):
    for c in report["classes"]:
        for k in TIMINGS:
            c["solve"].pop(k, None)
    if report.get("certificate"):
        report["certificate"].pop("seconds", None)
    return report


def write_points(path, P, header=None):
    """CSV of the rows of P with the shortest round-trip digits (repr of each float)."""
    lines = ([header] if header else []) + [",".join(repr(float(v)) for v in row) for row in P]
    path.write_text("\n".join(lines) + "\n")


def test_example_is_what_the_cli_writes(cli, tmp, small2d):
    cli("example", "curved-2d", "--demos", 3, "--samples", 40, "-o", tmp / "d.csv")
    X, V, labels, demo = asvm.datasets.read_csv(tmp / "d.csv")
    assert np.array_equal(X, small2d.X) and np.array_equal(V, small2d.V)
    assert labels == small2d.labels and demo == small2d.demo


# `asvm fit` certifies unless told --no-certify; `asvm.fit` only with certify=True.
@pytest.mark.parametrize(
    "cli_args, kwargs",
    [
        (["--sigma", "0.8"], dict(sigma=0.8)),
        (["--sigma", "0.6", "--C", "100", "--scalar", "f64", "--base-ds", "linear"],
         dict(sigma=0.6, C=100.0, scalar="f64", base_ds="linear")),
        (["--sigma", "0.8", "--epsilon", "0.02", "--fade-radius", "0.05", "--attractor", "a=1.0,0.02",
          "--solver", "working-set"],
         dict(sigma=0.8, epsilon=0.02, fade_radius=0.05, attractors={"a": [1.0, 0.02]}, solver="working-set")),
    ],
    ids=["defaults", "f64-linear-C100", "attractor-epsilon-working-set"],
)
def test_fit_gives_the_cli_model_bytes_and_report(cli, tmp, small2d, cli_args, kwargs):
    X, V, labels, demo = small2d
    cli("example", "curved-2d", "--demos", 3, "--samples", 40, "-o", tmp / "d.csv")
    cli("fit", tmp / "d.csv", "-o", tmp / "m.asvm", "--no-certify", *cli_args)
    model = asvm.fit(X, V, labels, demo=demo, **kwargs)
    assert model.to_bytes() == (tmp / "m.asvm").read_bytes()
    cli_report = json.loads((tmp / "m.asvm.report.json").read_text())
    assert model.report["certificate"] is None and cli_report["certificate"] is None
    assert strip_timings(model.report) == strip_timings(cli_report)


@pytest.mark.filterwarnings("ignore::asvm.ASVMWarning")
@pytest.mark.parametrize(
    "cli_args, kwargs",
    [
        ([], {}),
        (["--workspace", "-2,-1.5:2.5,2"], dict(workspace=([-2, -1.5], np.array([2.5, 2.0])))),
    ],
    ids=["default-workspace", "workspace"],
)
def test_certified_fit_gives_the_cli_model_and_certificate(cli, tmp, cli_args, kwargs):
    """certify=True is plain `asvm fit` (which certifies): the same model bytes, report and
    certificate (but for the time it took), whether the model came out certified or not."""
    X, V, labels, demo = asvm.datasets.example("curved-2d", demos=2, samples=20)
    cli("example", "curved-2d", "--demos", 2, "--samples", 20, "-o", tmp / "d.csv")
    cli("fit", tmp / "d.csv", "-o", tmp / "m.asvm", "--sigma", "0.8", *cli_args)
    model = asvm.fit(X, V, labels, demo=demo, sigma=0.8, certify=True, **kwargs)
    cli_report = json.loads((tmp / "m.asvm.report.json").read_text())
    mine, theirs = model.report["certificate"], cli_report["certificate"]
    assert mine is not None and theirs is not None
    assert mine.pop("seconds") >= 0 and theirs.pop("seconds") >= 0
    assert mine == theirs
    if "workspace" in kwargs:
        assert mine["workspace"] == {"lo": [-2.0, -1.5], "hi": [2.5, 2.0]}
    assert model.to_bytes() == (tmp / "m.asvm").read_bytes()
    assert strip_timings(model.report) == strip_timings(cli_report)


def test_a_saved_model_is_what_the_cli_inspects(cli, tmp, model2d):
    model2d.save(tmp / "py.asvm")
    shown = json.loads(cli("inspect", tmp / "py.asvm", "--json").stdout)
    assert shown == model2d.to_dict()


def test_evaluate_equals_asvm_eval(cli, tmp, model2d, small2d):
    model2d.save(tmp / "m.asvm")
    rng = np.random.default_rng(3)
    lo, hi = small2d.X.min(0), small2d.X.max(0)
    P = rng.uniform(lo - 0.5, hi + 0.5, size=(200, 2))
    write_points(tmp / "p.csv", P, header="x0,x1")
    out = cli("eval", tmp / "m.asvm", tmp / "p.csv").stdout.strip().splitlines()
    M = model2d.n_classes
    # The winner is printed as its label, the values in the digits of the model's own f32.
    cells = [line.split(",") for line in out[1:]]
    winner = np.array([model2d.labels.index(f[M]) for f in cells])
    rows = np.array([[np.float32(v) for i, v in enumerate(f) if i != M] for f in cells], dtype=np.float64)
    e = model2d.evaluate(P)
    assert np.array_equal(e.h, rows[:, :M])
    assert np.array_equal(e.winner, winner)
    assert np.array_equal(e.grad[np.arange(len(P)), e.winner], rows[:, M:M + 2])
    assert np.array_equal(e.velocity, rows[:, M + 2:M + 4])
    assert np.array_equal(model2d.velocity(P), e.velocity)


def test_simulate_equals_asvm_simulate(cli, tmp, model2d, small2d):
    model2d.save(tmp / "m.asvm")
    starts = small2d.X[::37] + 0.05
    write_points(tmp / "s.csv", starts)
    out = cli("simulate", tmp / "m.asvm", tmp / "s.csv", "--dt", "0.02", "--steps", "500").stdout.strip().splitlines()
    sim = model2d.simulate(starts, dt=0.02, steps=500)
    assert len(out) == len(starts) + 1
    for k, line in enumerate(out[1:]):
        f = line.split(",")
        assert int(f[0]) == k
        assert f[1] == model2d.labels[sim.winner[k]]
        assert (f[2] == "true") == bool(sim.converged[k])
        assert int(f[3]) == sim.steps[k]
        assert np.array_equal(np.array(f[4:], dtype=float), sim.end[k])
    assert sim.converged.mean() > 0.9


def test_a_cli_signed_model_loads_and_verifies(cli, tmp, model2d):
    model2d.save(tmp / "m.asvm")
    cli("keygen", "-o", tmp / "key")
    cli("keygen", "-o", tmp / "other")
    cli("sign", tmp / "m.asvm", "--key", tmp / "key", "-o", tmp / "m.signed")
    signed = asvm.load(tmp / "m.signed", key=tmp / "key.pub")
    assert signed.signed and signed.to_bytes() == model2d.to_bytes()
    assert asvm.load(tmp / "m.signed").signed
    assert asvm.from_bytes((tmp / "m.signed").read_bytes(), key=tmp / "key.pub") == model2d
    with pytest.raises(ValueError, match="signature does not verify"):
        asvm.load(tmp / "m.signed", key=tmp / "other.pub")
    with pytest.raises(ValueError, match="not a signed model image"):
        asvm.load(tmp / "m.asvm", key=tmp / "key.pub")


def test_memory_order_and_dtype_do_not_change_the_model(small2d, model2d):
    X, V, labels, demo = small2d
    F = asvm.fit(np.asfortranarray(X), np.asfortranarray(V), labels, demo=demo, sigma=0.8)
    assert F.to_bytes() == model2d.to_bytes()
    lists = asvm.fit(X.tolist(), V.tolist(), tuple(labels), demo=np.array(demo), sigma=0.8)
    assert lists.to_bytes() == model2d.to_bytes()
    P = np.asfortranarray(X[:50])
    assert np.array_equal(model2d.velocity(P), model2d.velocity(np.ascontiguousarray(P)))
    assert np.array_equal(model2d.velocity(P[::2]), model2d.velocity(np.ascontiguousarray(P[::2])))
    assert np.array_equal(model2d.velocity(np.array([[1, 0], [0, 1]])), model2d.velocity([[1.0, 0.0], [0.0, 1.0]]))
