"""``ASVMRegressor``: ``asvm.fit`` as a scikit-learn estimator, so that ``GridSearchCV``,
``cross_val_score`` and pipelines work on it.

X are positions, y the demonstrated velocities; the class of each row (and optionally its
demonstration) are fit parameters, which scikit-learn splits with the rows::

    from sklearn.model_selection import GridSearchCV, GroupKFold
    search = GridSearchCV(ASVMRegressor(), {"sigma": [0.5, 0.8, 1.1]}, cv=GroupKFold(3))
    search.fit(X, V, groups=demo_ids, labels=labels, demo=demo)

Split by demonstration (``GroupKFold`` with the demonstration as group), as ``asvm gridsearch``
does: a fold that holds out rows of a demonstration whose other rows were trained on measures
interpolation, not generalisation.

``predict`` is the modulated velocity. ``score`` is **minus** the velocity error e_m in percent
(``asvm.velocity_error``), so that scikit-learn's "greater is better" picks the least e_m, as its
own ``neg_*`` scorers do.
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin

from . import Model, fit, velocity_error

__all__ = ["ASVMRegressor"]


class ASVMRegressor(RegressorMixin, BaseEstimator):
    """A-SVM as a scikit-learn regressor of velocity on position.

    The parameters are those of ``asvm.fit`` (None: the trainer's defaults; ``certify=True``
    certifies every fit, which in a grid search multiplies its cost). After ``fit``:
    ``model_`` (the ``asvm.Model``), ``classes_`` (its labels), ``n_features_in_``.
    """

    def __init__(
        self,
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
    ) -> None:
        self.sigma = sigma
        self.C = C
        self.epsilon = epsilon
        self.fade_radius = fade_radius
        self.attractors = attractors
        self.base_ds = base_ds
        self.solver = solver
        self.scalar = scalar
        self.strict = strict
        self.certify = certify
        self.workspace = workspace
        self.hessian_margin = hessian_margin

    def fit(self, X: Any, y: Any, labels: Optional[Sequence[Any]] = None, demo: Optional[Sequence[Any]] = None) -> "ASVMRegressor":
        """Fits on positions X (n×N) and velocities y (n×N); ``labels`` (required) gives each
        row's class, ``demo`` its demonstration."""
        if labels is None:
            raise ValueError("ASVMRegressor.fit needs labels=...: the class (attractor) of each row")
        # The estimator's parameters are fit's keyword options, by name.
        self.model_: Model = fit(X, y, labels, demo, **self.get_params())
        self.classes_ = np.array(self.model_.labels, dtype=object)
        self.n_features_in_ = self.model_.dim
        return self

    def _model(self) -> Model:
        m = getattr(self, "model_", None)
        if m is None:
            from sklearn.exceptions import NotFittedError

            raise NotFittedError("this ASVMRegressor is not fitted yet; call fit first")
        return m

    def predict(self, X: Any) -> np.ndarray:
        """The modulated velocity at the rows of X (n×N)."""
        return self._model().velocity(X)

    def score(self, X: Any, y: Any, sample_weight: Any = None) -> float:
        """−e_m: minus the mean relative velocity error in percent over the rows of y with a
        non-zero speed (``sample_weight`` is not supported and must be None)."""
        if sample_weight is not None:
            raise ValueError("ASVMRegressor.score does not take sample_weight")
        return -float(velocity_error(self._model(), X, y))

    def _more_tags(self) -> Dict[str, Any]:
        return {"multioutput": True, "requires_y": True}

    def __sklearn_tags__(self):  # scikit-learn >= 1.6
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.required = True
        return tags
