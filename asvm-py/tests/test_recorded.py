"""The recorded-like example set (``asvm example recorded``, issue 20) from Python."""

from __future__ import annotations

import numpy as np
import pytest

import asvm


def test_recorded_example_subsampled_ends_every_demo_at_rest():
    """points=1372 keeps 49 samples of each of the 4 × 7 demonstrations; every demonstration
    ends at rest (zero velocity) on its class's attractor."""
    assert "recorded" in asvm.datasets.example_names()
    X, V, labels, demo = asvm.datasets.example("recorded", points=1372)
    assert X.shape == (1372, 2) and V.shape == (1372, 2) and len(labels) == len(demo) == 1372
    assert X.dtype == np.float64 and X.flags.c_contiguous
    names = list(dict.fromkeys(demo))
    assert len(names) == 4 * 7 and len(set(labels)) == 4
    demo = np.array(demo)
    ends = {}
    for d in names:
        rows = np.flatnonzero(demo == d)
        assert len(rows) == 49 and np.array_equal(rows, np.arange(rows[0], rows[0] + 49)), d
        (label,) = {labels[i] for i in rows}
        last = rows[-1]
        assert np.array_equal(V[last], [0.0, 0.0]), f"{d}: last velocity {V[last]}"
        # The same end point (the attractor) for every demonstration of a class.
        assert np.array_equal(X[last], ends.setdefault(label, X[last])), d
    with pytest.raises(ValueError, match="only the recorded example"):
        asvm.datasets.example("curved-2d", points=100)
    with pytest.raises(ValueError, match="--points 5"):
        asvm.datasets.example("recorded", points=5)
