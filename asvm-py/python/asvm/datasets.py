"""Demonstration sets as arrays ``(X, V, labels, demo)``, ready for ``asvm.fit``.

- ``example(name)``: the built-in synthetic sets (what ``asvm example NAME`` writes);
- ``read_csv(path)``: a demonstrations CSV file (the format ``asvm fit`` reads);
- ``load_lasa(path, names)``: shapes of the LASA handwriting data set from the ``.mat`` files a
  user has downloaded (no data is shipped; scipy is needed), placed side by side as a
  multi-attractor scene.
"""

from __future__ import annotations

import os
from typing import Any, List, NamedTuple, Optional, Sequence, Union

import numpy as np

from . import _asvm

__all__ = ["Demonstrations", "example", "example_names", "load_lasa", "read_csv"]

PathLike = Union[str, "os.PathLike[str]"]


class Demonstrations(NamedTuple):
    """Demonstrations as arrays, one row per sample (unpacks as ``X, V, labels, demo``)."""

    X: np.ndarray
    """Positions, n×N."""
    V: np.ndarray
    """Velocities, n×N."""
    labels: List[str]
    """The class (attractor) of each row."""
    demo: List[str]
    """The demonstration of each row (rows of one demonstration in time order)."""


def example_names() -> List[str]:
    """The names of the built-in example sets."""
    return list(_asvm.example_names())


def example(
    name: str,
    demos: Optional[int] = None,
    samples: Optional[int] = None,
    noise: Optional[float] = None,
    seed: int = 1,
    *,
    points: Optional[int] = None,
) -> Demonstrations:
    """A built-in demonstration set: ``curved-2d`` (4 attractors), ``straight-2d``,
    ``curved-3d`` (3 attractors), ``straight-3d`` or ``recorded`` (tablet-like handwriting: 4
    shapes in m, 1000 samples per demonstration at 200 Hz, quantised to 0.01 mm, at rest on the
    attractors); the same rows as ``asvm example NAME`` with the same options.

    ``demos``, ``samples`` and ``noise`` default to the set's defaults (5, 100, 0; recorded: 7,
    1000, and a per-demonstration variation of 1, which ``noise`` scales, at most 3).
    ``points`` (recorded only, ``--points``) keeps that many points in all, evenly spaced samples
    of every demonstration with its first and last (e.g. 1372 = 49 per demonstration).
    """
    for n, v in (("demos", demos), ("samples", samples), ("seed", seed), ("points", points)):
        if v is None and n != "seed":
            continue
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{n} must be a non-negative integer (got {v!r})")
    demos, samples, points = (None if v is None else int(v) for v in (demos, samples, points))
    noise = None if noise is None else float(noise)
    return Demonstrations(*_asvm.example(str(name), demos, samples, noise, int(seed), points))


def read_csv(path: PathLike) -> Demonstrations:
    """Reads a demonstrations CSV file (header ``class,demo[,t],x0..,v0..``), with the checks and
    messages of ``asvm fit``."""
    return Demonstrations(*_asvm.read_csv(os.fspath(path)))


def _field(obj: Any, name: str) -> Any:
    if isinstance(obj, dict):
        return obj.get(name)
    if hasattr(obj, "dtype") and getattr(obj.dtype, "names", None):
        return obj[name] if name in obj.dtype.names else None
    return getattr(obj, name, None)


def _lasa_demos(path: str) -> List[tuple]:
    """(pos 2×T, vel 2×T) of each demonstration in one LASA ``.mat`` file."""
    try:
        from scipy.io import loadmat
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("asvm.datasets.load_lasa needs scipy (pip install scipy)") from e
    try:
        from scipy.io.matlab import MatReadError
    except ImportError:  # pragma: no cover - older scipy
        from scipy.io.matlab.miobase import MatReadError
    try:
        m = loadmat(path, squeeze_me=True, struct_as_record=False)
    except (MatReadError, ValueError, TypeError, NotImplementedError, EOFError) as e:
        raise ValueError(f"{path}: not a readable MATLAB file ({e})") from None
    if "demos" not in m:
        raise ValueError(f"{path}: no variable 'demos' (a LASA shape file has a 1×K cell array 'demos')")
    demos = np.atleast_1d(np.asarray(m["demos"], dtype=object)).ravel()
    out = []
    for k, d in enumerate(demos):
        pos = _field(d, "pos")
        if pos is None:
            raise ValueError(f"{path}: demos{{{k + 1}}} has no field 'pos'")
        pos = np.asarray(pos, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[0] != 2 or pos.shape[1] < 2:
            raise ValueError(f"{path}: demos{{{k + 1}}}.pos has shape {pos.shape}; expected 2×T with T ≥ 2")
        vel = _field(d, "vel")
        if vel is not None:
            vel = np.asarray(vel, dtype=np.float64)
            if vel.shape != pos.shape:
                raise ValueError(f"{path}: demos{{{k + 1}}}.vel has shape {vel.shape}, pos {pos.shape}")
        else:
            t = _field(d, "t")
            if t is None:
                raise ValueError(f"{path}: demos{{{k + 1}}} has neither 'vel' nor 't'")
            t = np.asarray(t, dtype=np.float64).ravel()
            if t.shape[0] != pos.shape[1] or not np.all(np.diff(t) > 0):
                raise ValueError(f"{path}: demos{{{k + 1}}}.t is not increasing with one entry per sample")
            vel = np.gradient(pos, t, axis=1)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            raise ValueError(f"{path}: demos{{{k + 1}}} has non-finite values")
        out.append((pos, vel))
    if not out:
        raise ValueError(f"{path}: 'demos' is empty")
    return out


def load_lasa(
    path: PathLike,
    names: Optional[Sequence[str]] = None,
    *,
    scale: float = 1e-3,
    offsets: Optional[Any] = None,
    spacing: Optional[float] = None,
    every: int = 1,
) -> Demonstrations:
    """Shapes of the LASA handwriting data set as a multi-attractor scene.

    ``path`` is a folder with the data set's ``NAME.mat`` files (``Angle.mat``, ``Sshape.mat``,
    ...) or one such file; ``names`` picks the shapes (default: every ``.mat`` file of the folder,
    sorted). Each shape becomes one class labelled by its name; its demonstrations are
    ``NAME-1``, ``NAME-2``, ... Positions and velocities (the files' ``pos`` and ``vel``, in mm
    and mm/s) are multiplied by ``scale`` (default 1e-3: metres).

    Every LASA shape ends at the origin, so the shapes are moved apart: shape i's attractor is
    ``offsets[i]`` (len(names)×2, in the scaled units), by default on the x axis ``spacing``
    apart (default: 1.1 × the largest extent of any shape), the first at the origin.
    ``every`` keeps every that many samples of each demonstration (its last sample always).
    """
    p = os.fspath(path)
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every must be a positive integer (got {every!r})")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number (got {scale!r})")
    if os.path.isdir(p):
        if names is None:
            names = sorted(f[:-4] for f in os.listdir(p) if f.endswith(".mat"))
            if not names:
                raise FileNotFoundError(f"{p}: no .mat files")
        files = [os.path.join(p, f"{n}.mat") for n in names]
    else:
        if not os.path.exists(p):
            raise FileNotFoundError(f"{p}: No such file or directory")
        stem = os.path.splitext(os.path.basename(p))[0]
        if names is not None and list(names) != [stem]:
            raise ValueError(f"{p} is one file ('{stem}'); pass its folder to choose names {list(names)}")
        names, files = [stem], [p]
    names = [str(n) for n in names]
    if len(set(names)) != len(names):
        raise ValueError(f"names has duplicates: {names}")
    shapes = []
    for f in files:
        if not os.path.exists(f):
            raise FileNotFoundError(f"{f}: No such file or directory")
        shapes.append([(pos * scale, vel * scale) for pos, vel in _lasa_demos(f)])
    if offsets is None:
        extent = max(float(np.ptp(np.concatenate([pos for pos, _ in s], axis=1), axis=1).max()) for s in shapes)
        gap = 1.1 * extent if spacing is None else float(spacing)
        if not (np.isfinite(gap) and gap > 0):
            raise ValueError(f"spacing must be a positive number (got {spacing!r})")
        off = np.array([[i * gap, 0.0] for i in range(len(shapes))])
    else:
        off = np.asarray(offsets, dtype=np.float64)
        if off.shape != (len(shapes), 2) or not np.all(np.isfinite(off)):
            raise ValueError(f"offsets must be finite and {len(shapes)}×2, got shape {off.shape}")
    X, V, labels, demo = [], [], [], []
    for i, (name, s) in enumerate(zip(names, shapes)):
        for k, (pos, vel) in enumerate(s):
            keep = np.unique(np.append(np.arange(0, pos.shape[1], every), pos.shape[1] - 1))
            X.append(pos[:, keep].T + off[i])
            V.append(vel[:, keep].T)
            labels += [name] * len(keep)
            demo += [f"{name}-{k + 1}"] * len(keep)
    return Demonstrations(np.concatenate(X), np.concatenate(V), labels, demo)
