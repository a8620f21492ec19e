"""`asvm.datasets`: the LASA reader on files written in the data set's layout (a 1×K cell array
`demos` of structs with pos, t, vel, acc, dt; no LASA data is shipped), the built-in examples."""

from __future__ import annotations

import numpy as np
import pytest

import asvm

scipy_io = pytest.importorskip("scipy.io")


def shape_demos(kind, k=3, T=200, seed=0):
    """K demonstrations of a 2-D shape ending at rest at the origin, in mm and mm/s."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4, T)
    demos = []
    for i in range(k):
        s = 1 - t / t[-1]
        a0 = rng.uniform(0, np.pi) + (0 if kind == "Angle" else np.pi / 2)
        r = 40 + 5 * i
        pos = np.vstack([r * s * np.cos(a0 + 2 * s), r * s * np.sin(a0 + 2 * s)])
        vel = np.gradient(pos, t, axis=1)
        vel[:, -1] = 0
        demos.append({"pos": pos, "t": t[None, :], "vel": vel, "acc": np.gradient(vel, t, axis=1), "dt": t[1] - t[0]})
    return demos


def write_lasa(path, kind, **kw):
    cells = np.empty((1, kw.get("k", 3)), dtype=object)
    for i, d in enumerate(shape_demos(kind, **kw)):
        cells[0, i] = d
    scipy_io.savemat(path, {"demos": cells, "dt": 0.02})


def test_load_lasa_folder(tmp):
    write_lasa(tmp / "Angle.mat", "Angle")
    write_lasa(tmp / "Sshape.mat", "Sshape", seed=1)
    d = asvm.datasets.load_lasa(tmp)
    assert sorted(set(d.labels)) == ["Angle", "Sshape"]
    assert d.X.shape == (2 * 3 * 200, 2) and d.V.shape == d.X.shape
    assert d.demo[0] == "Angle-1" and d.demo[-1] == "Sshape-3"
    raw = shape_demos("Angle")[0]
    assert np.allclose(d.X[:200], raw["pos"].T * 1e-3)
    assert np.allclose(d.V[:200], raw["vel"].T * 1e-3)
    # The second shape is moved along x by 1.1 × the largest extent; both end at rest on their attractor.
    ends = d.X[[199, 3 * 200 + 199]]
    assert ends[0] == pytest.approx([0, 0]) and ends[1][1] == pytest.approx(0) and ends[1][0] > 0
    model = asvm.fit(d.X, d.V, d.labels, demo=d.demo, sigma=0.02)
    assert model.labels == ["Angle", "Sshape"]
    assert np.allclose(model.attractors, ends, atol=1e-12)


def test_load_lasa_options(tmp):
    write_lasa(tmp / "Angle.mat", "Angle")
    write_lasa(tmp / "Sshape.mat", "Sshape", seed=1)
    d = asvm.datasets.load_lasa(tmp, ["Sshape"], scale=1.0, every=10)
    assert set(d.labels) == {"Sshape"} and len(d.X) == 3 * 21  # samples 0, 10, ..., 190 and 199
    assert np.allclose(d.X[20], 0.0)  # the last sample is always kept
    d = asvm.datasets.load_lasa(tmp, ["Angle", "Sshape"], offsets=[[0, 0], [0.5, 0.5]])
    assert d.X[-1] == pytest.approx([0.5, 0.5])
    one = asvm.datasets.load_lasa(tmp / "Angle.mat")
    assert set(one.labels) == {"Angle"}


def test_load_lasa_errors(tmp):
    with pytest.raises(FileNotFoundError):
        asvm.datasets.load_lasa(tmp / "missing.mat")
    with pytest.raises(FileNotFoundError, match="no .mat files"):
        asvm.datasets.load_lasa(tmp)
    write_lasa(tmp / "Angle.mat", "Angle")
    with pytest.raises(FileNotFoundError, match="Worm.mat"):
        asvm.datasets.load_lasa(tmp, ["Angle", "Worm"])
    scipy_io.savemat(tmp / "Nodemos.mat", {"x": np.zeros(3)})
    with pytest.raises(ValueError, match="no variable 'demos'"):
        asvm.datasets.load_lasa(tmp, ["Nodemos"])
    cells = np.empty((1, 1), dtype=object)
    cells[0, 0] = {"pos": np.zeros((3, 10))}
    scipy_io.savemat(tmp / "Bad.mat", {"demos": cells})
    with pytest.raises(ValueError, match=r"demos\{1\}.pos has shape \(3, 10\)"):
        asvm.datasets.load_lasa(tmp, ["Bad"])
    (tmp / "Text.mat").write_text("not matlab")
    with pytest.raises(ValueError, match="not a readable MATLAB file"):
        asvm.datasets.load_lasa(tmp, ["Text"])
    with pytest.raises(ValueError, match="offsets must be"):
        asvm.datasets.load_lasa(tmp, ["Angle"], offsets=[[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="every must be"):
        asvm.datasets.load_lasa(tmp, ["Angle"], every=0)


def test_examples():
    assert asvm.datasets.example_names() == ["curved-2d", "straight-2d", "curved-3d", "straight-3d", "recorded"]
    X, V, labels, demo = asvm.datasets.example("curved-3d", demos=2, samples=10)
    assert X.shape == (3 * 2 * 10, 3) and X.dtype == np.float64 and X.flags.c_contiguous
    assert labels[:10] == ["a"] * 10 and demo[0] != demo[10]
