"""Augmented-SVM multi-attractor dynamical systems (Shukla & Billard, NIPS 2012) from numpy.

From demonstrated trajectories toward several attractors, ``fit`` learns one modulation function
h_m per attractor (an exact convex QP per class) and a stable base dynamical system f_m per
attractor; the modulated flow follows its own region's dynamics, deflected to always climb h, so
it never leaves its region and converges to that region's attractor.

Everything runs in the Rust trainer and evaluator of the ``asvm`` project: a model fitted here is
byte for byte the model ``asvm fit`` writes for the same data and options, ``Model.save`` writes
the file the firmware flashes, and ``Model.evaluate`` runs the evaluator the firmware runs, in the
model's own scalar type (f32 by default).

    >>> import asvm
    >>> X, V, labels, demo = asvm.datasets.example("curved-2d")
    >>> model = asvm.fit(X, V, labels, demo=demo, sigma=0.8)
    >>> h, winner, grad, velocity = model.evaluate(X[:5])

Errors: ``ValueError`` for bad data or options (the message is the CLI's one-line message),
``OSError`` (``FileNotFoundError``, ...) for files, ``asvm.SolverError`` (a ``RuntimeError``) when
the QP solver stops short of the optimum, ``KeyboardInterrupt`` on Ctrl-C during a fit or a
simulation.
"""

from __future__ import annotations

import os
import sys
import warnings as _warnings
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import _asvm
from ._asvm import SolverError, __version__
from . import datasets

__all__ = [
    "ASVMRegressor",
    "ASVMWarning",
    "Evaluation",
    "Model",
    "Simulation",
    "SolverError",
    "datasets",
    "fit",
    "from_bytes",
    "load",
    "velocity_error",
    "__version__",
]

PathLike = Union[str, "os.PathLike[str]"]


class ASVMWarning(UserWarning):
    """A fit check that failed without ``strict=True`` (what ``asvm fit`` prints as a warning)."""


class Evaluation(NamedTuple):
    """What ``Model.evaluate`` returns for n points of a model with M classes in N dimensions."""

    h: np.ndarray
    """h_m(x) of every class, n×M."""
    winner: np.ndarray
    """argmax_m h_m(x), n (an index into ``Model.labels``)."""
    grad: np.ndarray
    """∇h_m(x) of every class, n×M×N."""
    velocity: np.ndarray
    """The modulated velocity, n×N."""


@dataclass(frozen=True)
class Simulation:
    """Where the modulated flow went from each of n starts (``Model.simulate``)."""

    end: np.ndarray
    """Final positions, n×N."""
    winner: np.ndarray
    """Winning class at the end, n (an index into ``Model.labels``)."""
    start_winner: np.ndarray
    """Winning class at the start, n."""
    converged: np.ndarray
    """Ended within 1e-3 × the model's scale of the final winner's attractor, n (bool)."""
    steps: np.ndarray
    """Steps taken (the integration stops early close to the attractor), n."""
    non_finite: np.ndarray
    """A non-finite value stopped the integration, n (bool)."""
    end_speed: np.ndarray
    """‖ẋ‖ at the end, n."""
    paths: Optional[List[np.ndarray]]
    """Recorded positions of each start (k_i×N, the start first, the end last); None when
    ``record_every=0``."""
    times: Optional[List[np.ndarray]]
    """The time of each recorded position."""


def _matrix(a: Any, name: str, dim: Optional[int] = None) -> np.ndarray:
    """``a`` as a float64 n×N array (C- or F-ordered, lists, integers accepted)."""
    if np.iscomplexobj(a):
        raise ValueError(f"{name} is complex; real coordinates are required")
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1 and dim is not None and arr.shape[0] == dim:
        arr = arr[None, :]
    if arr.ndim != 2:
        want = f"n×{dim}" if dim is not None else "n×N"
        raise ValueError(f"{name} must be a 2-D array ({want}), got shape {arr.shape}")
    if dim is not None and arr.shape[1] != dim:
        raise ValueError(f"{name} has {arr.shape[1]} columns; the model has dimension {dim}")
    return arr


def _labels(a: Any, name: str, n: int) -> List[str]:
    """``a`` as n strings (labels may be strings or numbers; numbers become their str())."""
    if isinstance(a, (str, bytes)):
        raise ValueError(f"{name} must be a sequence with one entry per row, not a single string")
    arr = np.asarray(a, dtype=object)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D (one entry per row), got shape {arr.shape}")
    if arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} entries, X {n} rows: one per row")
    out = []
    for i, v in enumerate(arr):
        if isinstance(v, bytes):
            v = v.decode("utf-8", "replace")
        if isinstance(v, float) and not np.isfinite(v):
            raise ValueError(f"{name} row {i}: {v} is not a label")
        out.append(str(v))
    return out


def _corner(c: Any, name: str) -> List[float]:
    """A corner of ``workspace`` as a list of floats (the native fit checks its length, that it
    is finite and below the other corner)."""
    if np.iscomplexobj(c):
        raise ValueError(f"workspace {name} is complex; real coordinates are required")
    arr = np.asarray(c, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"workspace {name} must be a sequence of N numbers, got shape {arr.shape}")
    return [float(t) for t in arr]


def _print_progress(label: str, message: str) -> None:
    print(f"asvm: class '{label}': {message}", file=sys.stderr, flush=True)


class Model:
    """A trained A-SVM model: one h per class and its base dynamics, as stored in a model file.

    Obtain one from ``asvm.fit``, ``asvm.load`` or ``asvm.from_bytes``. Evaluation runs the
    ``asvm-core`` evaluator in the model's own scalar type (``Model.scalar``), as the firmware
    does; results are returned as float64 arrays. Models pickle (as their file bytes).
    """

    __slots__ = ("_m",)

    def __init__(self, native: "_asvm.Model") -> None:
        if not isinstance(native, _asvm.Model):
            raise TypeError("use asvm.fit, asvm.load or asvm.from_bytes to make a Model")
        self._m = native

    # --- what the model is ------------------------------------------------------------------
    @property
    def dim(self) -> int:
        """State dimension N."""
        return self._m.dim

    @property
    def n_classes(self) -> int:
        """Number of classes (attractors) M."""
        return self._m.n_classes

    @property
    def labels(self) -> List[str]:
        """Class labels in the model's order; winner indices refer to it."""
        return self._m.labels

    @property
    def attractors(self) -> np.ndarray:
        """Attractors x*_m, M×N."""
        return self._m.attractors

    @property
    def scalar(self) -> str:
        """Scalar type of the stored model and its evaluator: ``"f32"`` or ``"f64"``."""
        return self._m.scalar

    @property
    def sigma(self) -> float:
        """Kernel width σ."""
        return self._m.sigma

    @property
    def epsilon(self) -> float:
        """Deflection floor ε of the modulation."""
        return self._m.epsilon

    @property
    def fade_radius(self) -> float:
        """Radius around each attractor within which ε fades to 0."""
        return self._m.fade_radius

    @property
    def signed(self) -> bool:
        """True when read from a signed image (``asvm sign``)."""
        return self._m.signed

    @property
    def report(self) -> Optional[Dict[str, Any]]:
        """The fit report (what ``asvm fit`` writes to MODEL.report.json): per class the solve
        statistics and checks (margins, Lyapunov violations, ‖∇h(x*)‖, Hessian eigenvalues at
        x*), ``"preprocessing"``: what pre-processing did to the samples (counts of demo ends,
        samples at rest on them, duplicates, merged, kept; docs/preprocessing.md), and
        ``"certificate"``: what the certification search (``fit(certify=True)``) tried and found,
        None without it. None for a model that was loaded rather than fitted."""
        return self._m.report

    @property
    def warnings(self) -> List[Tuple[str, str]]:
        """The fit's warnings as (class, message) pairs (also issued as ``ASVMWarning``)."""
        return self._m.warnings

    def to_dict(self) -> Dict[str, Any]:
        """Everything in the model, as ``asvm inspect --json`` prints it: enough to recompute h,
        ∇h and the modulated velocity independently."""
        return self._m.to_dict()

    # --- files ------------------------------------------------------------------------------
    def to_bytes(self) -> bytes:
        """The model file's bytes (unsigned)."""
        return self._m.to_bytes()

    def save(self, path: PathLike) -> None:
        """Writes the model file atomically (temporary file, then rename); ``asvm inspect``,
        ``asvm sign`` and the firmware read it."""
        self._m.save(os.fspath(path))

    # --- evaluation -------------------------------------------------------------------------
    def evaluate(self, points: Any) -> Evaluation:
        """h of every class (n×M), the winner (n), ∇h of every class (n×M×N) and the modulated
        velocity (n×N) at ``points`` (n×N; a single point of length N is taken as 1×N)."""
        p = _matrix(points, "points", self.dim)
        return Evaluation(*self._m.evaluate(p))

    def velocity(self, points: Any) -> np.ndarray:
        """The modulated velocity ẋ (n×N) at ``points`` (n×N)."""
        return self._m.velocity(_matrix(points, "points", self.dim))

    def simulate(self, starts: Any, dt: float = 0.01, steps: int = 2000, record_every: int = 1) -> Simulation:
        """Integrates the modulated flow from each row of ``starts`` (RK4, fixed step ``dt``, at
        most ``steps`` steps, stopping early within 1e-5 × the model's scale of the winner's
        attractor), as ``asvm simulate`` does. ``record_every`` > 0 keeps every that many steps
        of each path; 0 keeps none."""
        s = _matrix(starts, "starts", self.dim)
        for name, v in (("steps", steps), ("record_every", record_every)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name} must be a non-negative integer (got {v!r})")
        d = self._m.simulate(s, float(dt), int(steps), int(record_every))
        return Simulation(
            end=d["end"],
            winner=d["winner"],
            start_winner=d["start_winner"],
            converged=d["converged"],
            steps=d["steps"],
            non_finite=d["non_finite"],
            end_speed=d["end_speed"],
            paths=d.get("paths"),
            times=d.get("times"),
        )

    def __repr__(self) -> str:
        return repr(self._m)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Model) and self.to_bytes() == other.to_bytes()

    def __hash__(self) -> int:
        return hash(self.to_bytes())


def fit(
    X: Any,
    V: Any,
    labels: Sequence[Any],
    demo: Optional[Sequence[Any]] = None,
    *,
    sigma: Optional[float] = None,
    C: Optional[float] = None,
    epsilon: Optional[float] = None,
    fade_radius: Optional[float] = None,
    attractors: Optional[Mapping[Any, Sequence[float]]] = None,
    base_ds: str = "lpv",
    solver: str = "auto",
    scalar: str = "f32",
    strict: bool = False,
    certify: bool = False,
    workspace: Optional[Tuple[Sequence[float], Sequence[float]]] = None,
    hessian_margin: Optional[float] = None,
    progress: Union[bool, Callable[[str, str], Any]] = False,
) -> Model:
    """Trains a model from demonstrations, as ``asvm fit`` does.

    Parameters
    ----------
    X, V : array-like, n×N
        Positions and demonstrated velocities, one row per sample.
    labels : sequence of n labels
        The class (attractor) of each row; str() of each entry is the class label (at most 16
        bytes, at most 8 classes, at least 2).
    demo : sequence of n labels, optional
        The demonstration of each row. Rows of one demonstration are in time order. None: each
        class is one demonstration, its rows in order. The default attractor of a class is the
        mean of its demonstrations' last points.
    sigma, C : float, optional
        RBF kernel width σ (data units) and the upper bound C of the Lyapunov multipliers;
        None: the trainer's defaults, as ``asvm fit`` takes them: σ from the data (half the
        distance between the two closest attractors, within the demonstrations' reach and
        spacing, so it follows the data's units: ``asvm_train::scale`` in the Rust crate has
        the rule; ``Model.sigma`` and ``Model.report["sigma"]`` hold the value), C = 10.
    epsilon, fade_radius : float, optional
        Deflection floor ε [default: 5% of the median demonstrated speed] and the radius around
        each attractor within which it fades to 0 [default: 10% of the median distance of the
        samples to their attractor].
    attractors : mapping label -> coordinates, optional
        Attractors given explicitly.
    base_ds : str
        ``"linear"``, ``"lpv"`` (K by BIC) or ``"lpv:K"``.
    solver : str
        ``"auto"`` (= ``"smo"``: the decomposition solver, then the exact polish or
        clarabel's working set from its point), ``"working-set"`` or ``"full"`` (clarabel).
    scalar : str
        Scalar type of the model (``"f32"``: the target's; ``"f64"``).
    strict : bool
        Raise ``ValueError`` instead of warning when x* is not a strict maximum of its h or lies
        outside its own region, or (with ``certify=True``) when the model is not certified.
    certify : bool
        Run the certification search after the fit, as ``asvm fit`` does by default (False here,
        as ``asvm fit --no-certify``; pass True for the CLI's default model): the flow of the
        model as written (in ``scalar``) is simulated from a grid of starts over ``workspace``,
        and starts that miss their attractor, and other maxima of h, are removed with virtual
        constraints and a re-solve. The certificate is ``Model.report["certificate"]``
        (None without certification); a model that is not certified is a warning. It costs
        about a second to a few tens of seconds more than the fit.
    workspace : (lo, hi), optional
        The box the certification searches, its lower and upper corners (N numbers each, finite,
        lo < hi on every axis), as ``asvm fit --workspace``; only with ``certify=True``. None:
        the bounding box of the data and the attractors, its half-widths × 1.5.
    hessian_margin : float, optional
        δ·σ² of the Hessian constraint H(x*) ≼ −δI that makes every x* a strict maximum of its h,
        as ``asvm fit --hessian-margin`` (0 ..= 1e3; 0 keeps only H ≼ 0). None: the default, 0.01.
    progress : bool or callable(label, message)
        True prints progress to stderr; a callable receives each message (the certification's
        with label ``"certify"``).

    Training releases the GIL and stops with ``KeyboardInterrupt`` on Ctrl-C. The fit report is
    ``Model.report``; failed checks are issued as ``ASVMWarning``.
    """
    x = _matrix(X, "X")
    v = _matrix(V, "V")
    if v.shape != x.shape:
        raise ValueError(f"X is {x.shape[0]}×{x.shape[1]} but V is {v.shape[0]}×{v.shape[1]}: one velocity per position")
    lab = _labels(labels, "labels", x.shape[0])
    dem = None if demo is None else _labels(demo, "demo", x.shape[0])
    att = None
    if attractors is not None:
        att = []
        for k, c in dict(attractors).items():
            coords = np.asarray(c, dtype=np.float64).ravel()
            att.append((str(k), [float(t) for t in coords]))
    ws = None
    if workspace is not None:
        if isinstance(workspace, (str, bytes)) or len(workspace) != 2:
            raise ValueError("workspace must be a pair (lo, hi) of corners with one coordinate per dimension")
        ws = tuple(_corner(c, name) for c, name in zip(workspace, ("lo", "hi")))
    if progress is True:
        cb: Optional[Callable[[str, str], Any]] = _print_progress
    elif progress is False or progress is None:
        cb = None
    elif callable(progress):
        cb = progress
    else:
        raise ValueError("progress must be True, False or a callable(label, message)")
    native = _asvm.fit(
        x,
        v,
        lab,
        dem,
        sigma=None if sigma is None else float(sigma),
        c=None if C is None else float(C),
        epsilon=None if epsilon is None else float(epsilon),
        fade_radius=None if fade_radius is None else float(fade_radius),
        attractors=att,
        base_ds=base_ds,
        solver=solver,
        scalar=scalar,
        strict=bool(strict),
        certify=bool(certify),
        workspace=ws,
        hessian_margin=None if hessian_margin is None else float(hessian_margin),
        progress=cb,
    )
    for cls, msg in native.warnings:
        _warnings.warn(f"class '{cls}': {msg}", ASVMWarning, stacklevel=2)
    return Model(native)


def load(path: PathLike, key: Optional[PathLike] = None) -> Model:
    """Reads a model file (``asvm fit``'s output, or a signed image from ``asvm sign``). With
    ``key`` (a public key file from ``asvm keygen``) the file must be signed and verify."""
    return Model(_asvm.load(os.fspath(path), None if key is None else os.fspath(key)))


def from_bytes(data: bytes, key: Optional[PathLike] = None) -> Model:
    """A model from the bytes of a model file or a signed image (with ``key``: must verify)."""
    return Model(_asvm.from_bytes(bytes(data), None if key is None else os.fspath(key)))


def velocity_error(model: Model, X: Any, V: Any, labels: Optional[Sequence[Any]] = None) -> Union[float, Dict[str, float]]:
    """The paper's velocity error e_m in percent: the mean over the rows with a non-zero
    demonstrated speed of ‖V_i − ẋ(X_i)‖ / ‖V_i‖ × 100. With ``labels``, a dict of e_m per class
    (as ``asvm report`` gives it); NaN where a class has no moving row."""
    x = _matrix(X, "X", model.dim)
    v = _matrix(V, "V", model.dim)
    if v.shape != x.shape:
        raise ValueError(f"X is {x.shape[0]}×{x.shape[1]} but V is {v.shape[0]}×{v.shape[1]}")
    speed = np.linalg.norm(v, axis=1)
    err = np.linalg.norm(v - model.velocity(x), axis=1)
    moving = speed > 0
    rel = np.full(len(x), np.nan)
    rel[moving] = err[moving] / speed[moving] * 100.0
    if labels is None:
        return float(np.mean(rel[moving])) if moving.any() else float("nan")
    lab = np.asarray(_labels(labels, "labels", len(x)), dtype=object)
    out: Dict[str, float] = {}
    for c in dict.fromkeys(lab.tolist()):
        sel = (lab == c) & moving
        out[c] = float(np.mean(rel[sel])) if sel.any() else float("nan")
    return out


def __getattr__(name: str) -> Any:
    # The scikit-learn estimator is imported on first use: scikit-learn is optional.
    if name == "ASVMRegressor":
        from .estimator import ASVMRegressor

        return ASVMRegressor
    raise AttributeError(f"module 'asvm' has no attribute {name!r}")
