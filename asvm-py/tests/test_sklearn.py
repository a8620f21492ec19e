"""`ASVMRegressor` behaves as a scikit-learn estimator: clone, get/set_params, GridSearchCV over σ
with folds split by demonstration, pickling."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

sklearn = pytest.importorskip("sklearn")
from sklearn.base import clone  # noqa: E402
from sklearn.model_selection import GridSearchCV, GroupKFold  # noqa: E402

import asvm  # noqa: E402
from asvm import ASVMRegressor  # noqa: E402


def test_params_round_trip():
    est = ASVMRegressor(sigma=0.7, C=20.0, base_ds="linear")
    p = est.get_params()
    assert p["sigma"] == 0.7 and p["C"] == 20.0 and p["base_ds"] == "linear" and p["scalar"] == "f32"
    c = clone(est).set_params(sigma=0.9)
    assert c.sigma == 0.9 and est.sigma == 0.7
    assert p["certify"] is False and p["workspace"] is None
    w = ASVMRegressor(certify=True, workspace=([-1, -1], [1, 1]))
    assert clone(w).get_params()["certify"] is True and clone(w).workspace == ([-1, -1], [1, 1])


def test_certify_and_workspace_reach_fit(small2d):
    X, V, labels, demo = small2d
    # The workspace is checked before anything is fitted: its errors show it was passed on.
    with pytest.raises(ValueError, match="it needs certify=True"):
        ASVMRegressor(sigma=0.8, workspace=([-1, -1], [1, 1])).fit(X, V, labels=labels, demo=demo)
    with pytest.raises(ValueError, match="axis 0: lo 1 is not below hi 1"):
        ASVMRegressor(sigma=0.8, certify=True, workspace=([1, -1], [1, 1])).fit(X, V, labels=labels, demo=demo)


def test_fit_predict_score(small2d, model2d):
    X, V, labels, demo = small2d
    est = ASVMRegressor(sigma=0.8).fit(X, V, labels=labels, demo=demo)
    assert est.model_ == model2d  # asvm.fit(X, V, labels, demo=demo, sigma=0.8)
    assert list(est.classes_) == ["a", "b", "c", "d"] and est.n_features_in_ == 2
    assert np.array_equal(est.predict(X), est.model_.velocity(X))
    s = est.score(X, V)
    assert s == pytest.approx(-asvm.velocity_error(est.model_, X, V))
    assert -100 < s < 0
    with pytest.raises(ValueError, match="needs labels"):
        ASVMRegressor().fit(X, V)
    with pytest.raises(sklearn.exceptions.NotFittedError):
        ASVMRegressor().predict(X)
    again = pickle.loads(pickle.dumps(est))
    assert np.array_equal(again.predict(X), est.predict(X))


def test_grid_search_over_sigma(small2d):
    X, V, labels, demo = small2d
    groups = np.array([d for d in demo])
    search = GridSearchCV(ASVMRegressor(), {"sigma": [0.5, 0.8, 1.1]}, cv=GroupKFold(n_splits=3), error_score="raise")
    search.fit(X, V, groups=groups, labels=np.array(labels, dtype=object), demo=np.array(demo, dtype=object))
    assert search.best_params_["sigma"] in (0.5, 0.8, 1.1)
    scores = search.cv_results_["mean_test_score"]
    assert scores.shape == (3,) and np.all(np.isfinite(scores)) and np.all(scores < 0)
    assert search.best_estimator_.model_.sigma == pytest.approx(search.best_params_["sigma"], rel=1e-6)
