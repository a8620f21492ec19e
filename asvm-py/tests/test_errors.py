"""Bad input raises the right exception with the CLI's one-line message, and never crashes the
interpreter (a crash would end this test run)."""

from __future__ import annotations

import numpy as np
import pytest

import asvm


def two_classes(n=40):
    t = np.linspace(0, 1, n)[:, None]
    Xa = np.hstack([1 - t, 0 * t + 0.1])
    Xb = np.hstack([-1 + t, 0 * t - 0.1])
    X = np.vstack([Xa, Xb])
    V = np.vstack([np.tile([-1.0, 0.0], (n, 1)), np.tile([1.0, 0.0], (n, 1))])
    V[n - 1] = V[-1] = 0
    return X, V, ["a"] * n + ["b"] * n


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda X, V, L: (np.where(np.arange(X.size).reshape(X.shape) == 7, np.nan, X), V, L), r"X row 3: column 1: NaN is not finite"),
        (lambda X, V, L: (X, np.where(np.arange(V.size).reshape(V.shape) == 4, np.inf, V), L), r"V row 2: column 0: inf is not finite"),
        (lambda X, V, L: (X, V[:-1], L), r"X is 80×2 but V is 79×2"),
        (lambda X, V, L: (X, V, L[:-1]), r"labels has 79 entries, X 80 rows"),
        (lambda X, V, L: (X[:, 0], V, L), r"X must be a 2-D array"),
        (lambda X, V, L: (X[None], V, L), r"X must be a 2-D array"),
        (lambda X, V, L: (X, V, ["a"] * len(L)), r"only one class \('a'\): A-SVM needs at least two"),
        (lambda X, V, L: (X, V, [""] + L[1:]), r"labels row 0: empty class label"),
        (lambda X, V, L: (X, V, "ab"), r"single string"),
        (lambda X, V, L: (X, np.zeros_like(V), L), r"class 'a': all velocities are zero"),
        (lambda X, V, L: (X + 1j, V, L), r"complex"),
        (lambda X, V, L: (np.random.default_rng(1).normal(size=(len(L), 7)), np.ones((len(L), 7)), L), r"dimension 7"),
    ],
    ids=["nan-X", "inf-V", "V-rows", "labels-rows", "X-1d", "X-3d", "one-class", "empty-label",
         "labels-str", "zero-velocity", "complex", "dim-7"],
)
def test_bad_data_is_a_value_error(mutate, match):
    X, V, L = mutate(*two_classes())
    with pytest.raises(ValueError, match=match):
        asvm.fit(X, V, L, sigma=0.5)


def test_ragged_input_is_a_value_error():
    with pytest.raises(ValueError):
        asvm.fit([[0.0, 1.0], [1.0]], [[0.0, 1.0], [1.0, 0.0]], ["a", "b"])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(sigma=-1.0), r"--sigma must be a positive number \(got -1\)"),
        (dict(sigma=float("nan")), r"--sigma must be a positive number"),
        (dict(sigma=1e-300), r"--sigma must be within 1e-5 \.\.= 1e8 \(got 1e-300\)"),
        (dict(C=0.0), r"--C must be a positive number"),
        (dict(C=1e11), r"--C must be within"),
        (dict(epsilon=-0.1), r"--epsilon must be ≥ 0"),
        (dict(solver="fast"), r"--solver 'fast': expected smo, full, working-set or auto"),
        (dict(scalar="f16"), r"--scalar 'f16': expected f32 or f64"),
        (dict(base_ds="lpv:99"), r"--base-ds 'lpv:99'"),
        (dict(progress=3), r"progress must be"),
    ],
)
def test_bad_options_are_value_errors(kwargs, match):
    X, V, L = two_classes()
    with pytest.raises(ValueError, match=match):
        asvm.fit(X, V, L, **kwargs)


def test_a_raising_progress_callable_stops_the_fit():
    X, V, L = two_classes()

    def boom(label, msg):
        raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        asvm.fit(X, V, L, sigma=0.5, progress=boom)


def test_progress_reaches_the_callable():
    X, V, L = two_classes()
    seen = []
    # Class a's attractor given at class b's end point lies in b's region: the fit's check says so
    # as a warning. (This data's attractors were saddles of h before the Hessian constraint; now
    # they are strict maxima.)
    with pytest.warns(asvm.ASVMWarning, match="class 'a': class 'b' has a higher h at this class's attractor"):
        m = asvm.fit(X, V, L, sigma=0.5, attractors={"a": [-1.0, -0.1]}, progress=lambda label, msg: seen.append((label, msg)))
    assert {label for label, _ in seen} == {"a", "b"}
    assert any(msg.startswith("done:") for _, msg in seen)
    assert m.warnings and m.warnings[0][0] == "a"
    assert m.report["classes"][0]["checks"]["strict_maximum"] is True
    assert m.report["certificate"] is None


def test_strict_turns_a_failed_check_into_an_error():
    X, V, L = two_classes()
    with pytest.raises(ValueError, match="class 'a': class 'b' has a higher h at this class's attractor"):
        asvm.fit(X, V, L, sigma=0.5, attractors={"a": [-1.0, -0.1]}, strict=True)


def test_strict_refuses_a_model_that_is_not_certified():
    # Head-on classes 0.2 apart at σ = 0.5: about half the starts of the search miss their
    # attractor, and the rounds do not repair that.
    X, V, L = two_classes()
    seen = []
    with pytest.raises(ValueError, match=r"^not certified after \d+ round\(s\) over 1681 starts: 'a' \d+/\d+ starts converge"):
        asvm.fit(X, V, L, sigma=0.5, certify=True, strict=True, progress=lambda label, msg: seen.append((label, msg)))
    assert any(label == "certify" for label, _ in seen)


@pytest.mark.parametrize(
    "workspace, match",
    [
        (([0, 0], [1]), r"workspace: lo has 2 and hi 1 coordinates, but the data has dimension 2"),
        (([0, 0, 0], [1, 1, 1]), r"workspace: lo has 3 and hi 3 coordinates, but the data has dimension 2"),
        (([0, float("nan")], [1, 1]), r"workspace: lo\[1\] = NaN is not a number within ±1e10"),
        (([0, 0], [1, float("inf")]), r"workspace: hi\[1\] = inf is not a number within ±1e10"),
        (([0, 0], [1, 1e11]), r"workspace: hi\[1\] = 100000000000 is not a number"),
        (([0, 1], [1, 1]), r"workspace: axis 1: lo 1 is not below hi 1"),
        (([2, 0], [1, 1]), r"workspace: axis 0: lo 2 is not below hi 1"),
        (([0, 0],), r"workspace must be a pair \(lo, hi\)"),
        ("0,0:1,1", r"workspace must be a pair \(lo, hi\)"),
        (([[0, 0]], [1, 1]), r"workspace lo must be a sequence of N numbers"),
        (([0, 1j], [1, 1]), r"workspace lo is complex"),
    ],
    ids=["hi-short", "dim-3", "nan", "inf", "huge", "empty-axis", "reversed", "one-corner", "string", "2-d", "complex"],
)
def test_bad_workspace_is_a_value_error(workspace, match):
    X, V, L = two_classes()
    with pytest.raises(ValueError, match=match):
        asvm.fit(X, V, L, sigma=0.5, certify=True, workspace=workspace)


def test_workspace_needs_certify():
    X, V, L = two_classes()
    with pytest.raises(ValueError, match=r"workspace is the box the certification searches: it needs certify=True"):
        asvm.fit(X, V, L, sigma=0.5, workspace=([-1, -1], [1, 1]))


def test_files(tmp, model2d):
    with pytest.raises(FileNotFoundError, match=r"\[Errno 2\] No such file or directory: .*nope.asvm"):
        asvm.load(tmp / "nope.asvm")
    with pytest.raises(FileNotFoundError) as e:
        asvm.datasets.read_csv(tmp / "nope.csv")
    assert e.value.errno == 2 and e.value.filename.endswith("nope.csv")
    with pytest.raises(OSError):
        model2d.save(tmp / "no-such-dir" / "m.asvm")
    assert not (tmp / "no-such-dir").exists()
    (tmp / "latin1.csv").write_bytes(b"class,demo,x0,v0\n\xe9,1,0,1\n")
    with pytest.raises(ValueError, match="latin1.csv:2: not UTF-8 text"):
        asvm.datasets.read_csv(tmp / "latin1.csv")
    (tmp / "bad.csv").write_text("class,demo,x0,x1,v0,v1\na,1,0,0,1\n")
    with pytest.raises(ValueError, match=r"bad.csv:2: expected 6 fields, found 5"):
        asvm.datasets.read_csv(tmp / "bad.csv")


def test_corrupt_model_bytes_are_value_errors(model2d):
    b = bytearray(model2d.to_bytes())
    for cut in (0, 3, 16, len(b) // 2, len(b) - 1):
        with pytest.raises(ValueError):
            asvm.from_bytes(bytes(b[:cut]))
    rng = np.random.default_rng(0)
    for _ in range(200):
        c = bytearray(b)
        c[rng.integers(len(c))] ^= 1 << rng.integers(8)
        with pytest.raises(ValueError):
            asvm.from_bytes(bytes(c))
    assert asvm.from_bytes(bytes(b)) == model2d


def test_bad_points(model2d):
    with pytest.raises(ValueError, match="points has 3 columns; the model has dimension 2"):
        model2d.evaluate(np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"points row 1: column 0: NaN is not finite"):
        model2d.evaluate([[0.0, 0.0], [np.nan, 0.0]])
    with pytest.raises(ValueError, match="dt must be a positive number"):
        model2d.simulate([[0.0, 0.5]], dt=0.0)
    with pytest.raises(ValueError, match="steps must be from 1"):
        model2d.simulate([[0.0, 0.5]], steps=0)
    with pytest.raises(ValueError, match="non-negative integer"):
        model2d.simulate([[0.0, 0.5]], steps=-3)
    with pytest.raises(ValueError, match="raise record_every"):
        model2d.simulate(np.zeros((100000, 2)), steps=100_000_000)
    # A single point of the model's dimension is one row; huge coordinates are clamped, not NaN.
    e = model2d.evaluate([1e300, -1e300])
    assert e.h.shape == (1, 4) and np.all(np.isfinite(e.h)) and np.all(np.isfinite(e.velocity))


def test_example_arguments():
    with pytest.raises(ValueError, match="unknown example 'curved-4d': expected one of curved-2d"):
        asvm.datasets.example("curved-4d")
    with pytest.raises(ValueError, match="more than 10000000 points"):
        asvm.datasets.example("curved-2d", demos=10**9, samples=10**9)
    with pytest.raises(ValueError, match="non-negative integer"):
        asvm.datasets.example("curved-2d", demos=-1)
    with pytest.raises(ValueError, match="samples ≥ 2"):
        asvm.datasets.example("curved-2d", samples=1)


@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf"), 1e4])
def test_bad_hessian_margin_is_a_value_error(value):
    X, V, L = two_classes()
    with pytest.raises(ValueError, match=r"--hessian-margin must be within 0 \.\.= 1e3"):
        asvm.fit(X, V, L, sigma=0.5, hessian_margin=value)


def test_hessian_margin_reaches_the_fit():
    # δ = hessian_margin/σ² is in the fit report's checks, and bounds the Hessian at x*.
    X, V, L = two_classes()
    for rel in (0.01, 0.5):
        m = asvm.fit(X, V, L, sigma=0.5, hessian_margin=rel)
        for c in m.report["classes"]:
            assert c["checks"]["hessian_margin"] == pytest.approx(rel / 0.25, rel=1e-12)
            assert max(c["checks"]["hessian_eigenvalues"]) <= -0.99 * rel / 0.25
