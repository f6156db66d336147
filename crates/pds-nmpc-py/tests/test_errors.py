"""Bad input raises ValueError / TypeError with the library's message (numbers as Python writes them);
nothing crashes."""

import numpy as np
import pytest

import pds_nmpc
from conftest import banana

X, W = banana(50, 31)


@pytest.mark.parametrize(
    "call,exc,message",
    [
        # shapes
        (lambda: pds_nmpc.reduce(X[:, 0], 5), ValueError, r"^points must be a 2-D array of shape \(count, dim\), got shape \(50,\)"),
        (lambda: pds_nmpc.reduce(X.reshape(5, 10, 3), 5), ValueError, r"got shape \(5, 10, 3\)$"),
        (lambda: pds_nmpc.reduce([[1.0, 2.0], [3.0]], 1), ValueError, r"^points: .*inhomogeneous"),
        (lambda: pds_nmpc.reduce([[1.0, 2.0], "ab"], 1), ValueError, r"^points: "),
        (lambda: pds_nmpc.reduce({"a": 1}, 1), TypeError, r"^points: "),
        (lambda: pds_nmpc.reduce(np.zeros((5, 7)), 2), ValueError, r"^points have dimension 7; supported dimensions are 1\.\.=6$"),
        (lambda: pds_nmpc.reduce(np.zeros((5, 0)), 2), ValueError, r"^points have dimension 0; supported"),
        (lambda: pds_nmpc.reduce(np.zeros((0, 3)), 2), ValueError, r"^a Dirac mixture needs at least one component$"),
        (lambda: pds_nmpc.reduce(X, 5, W[:3]), ValueError, r"^50 positions but 3 weights$"),
        (lambda: pds_nmpc.reduce(X, 5, W.reshape(5, 10)), ValueError, r"^weights must be a 1-D array, got shape \(5, 10\)$"),
        # values
        (lambda: pds_nmpc.reduce(np.where(np.arange(150).reshape(50, 3) == 7, np.inf, X), 5), ValueError, r"^position of component 2 is not finite \(coordinate 1\)$"),
        (lambda: pds_nmpc.reduce(X, 5, -W), ValueError, r"^weight of component 0 is -[0-9.]+; weights must be finite and non-negative$"),
        (lambda: pds_nmpc.reduce(X, 5, np.where(np.arange(50) == 4, np.nan, W)), ValueError, r"^weight of component 4 is nan;"),
        (lambda: pds_nmpc.reduce(X, 5, np.zeros(50)), ValueError, r"^the weights sum to 0, which cannot be normalised$"),
        (lambda: pds_nmpc.reduce(X, 0), ValueError, r"^cannot reduce to zero components$"),
        (lambda: pds_nmpc.reduce(X, -3), ValueError, r"^count must be a non-negative integer, got -3$"),
        (lambda: pds_nmpc.reduce(X, 2**70), ValueError, r"out of range"),
        # types
        (lambda: pds_nmpc.reduce(X, 5.0), TypeError, r"^count must be an integer, got float$"),
        (lambda: pds_nmpc.reduce(X, True), TypeError, r"^count must be an integer, got bool$"),
        (lambda: pds_nmpc.reduce(X, "5"), TypeError, r"^count must be an integer, got str$"),
        (lambda: pds_nmpc.reduce(X, 5, thorough="yes"), TypeError, r"thorough"),
        (lambda: pds_nmpc.reduce(X, 5, bogus=1), TypeError, r"bogus"),
        # sampling
        (lambda: pds_nmpc.sample_gaussian([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]], 5), ValueError, r"^covariance is not symmetric positive definite$"),
        (lambda: pds_nmpc.sample_gaussian([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]], 5), ValueError, r"^cov is not symmetric$"),
        (lambda: pds_nmpc.sample_gaussian([0.0, 0.0], [-1.0, 1.0], 5), ValueError, r"^covariance is not symmetric positive definite$"),
        (lambda: pds_nmpc.sample_gaussian([0.0, np.nan], np.eye(2), 5), ValueError, r"^mean or covariance contains non-finite entries$"),
        (lambda: pds_nmpc.sample_gaussian([0.0, 0.0], np.eye(3), 5), ValueError, r"^cov must have shape \(2, 2\) or \(2,\) for a mean of length 2, got shape \(3, 3\)$"),
        (lambda: pds_nmpc.sample_gaussian(np.zeros(7), np.eye(7), 9), ValueError, r"^mean and cov have dimension 7; supported dimensions are 1\.\.=6$"),
        (lambda: pds_nmpc.sample_gaussian([0.0], [1.0], 0), ValueError, r"^invalid count: must be at least 1$"),
        (lambda: pds_nmpc.sample_gaussian([0.0], [1.0], 3, kind="best"), ValueError, r'^kind must be "moment-matched" or "optimal", got "best"$'),
        (lambda: pds_nmpc.sample_gaussian([0.0], [1.0], 3, kind=1), TypeError, r"kind"),
        (lambda: pds_nmpc.standard_normal_set(7, 10), ValueError, r"^dimension 7 is not supported; supported dimensions are 1\.\.=6$"),
        (lambda: pds_nmpc.standard_normal_set(0, 10), ValueError, r"^dimension 0 is not supported"),
        (lambda: pds_nmpc.standard_normal_set(3, 2), ValueError, r"^invalid count: 2 points cannot have identity covariance in 3 dimensions \(need at least 4\); use kind=\"optimal\"$"),
        # distance
        (lambda: pds_nmpc.distance(X, X[:, :2]), ValueError, r"^dimensions differ: 3 and 2$"),
        (lambda: pds_nmpc.distance(X, X + 1.0), ValueError, r"^the means differ by 1\.732050807\d*; the b_max-free distance is only defined for equal means: pass b_max$"),
        (lambda: pds_nmpc.distance(X, X, b_max=-1.0), ValueError, r"^b_max = -1\.0 must be finite and > 0$"),
        (lambda: pds_nmpc.distance(X, X, b_max=float("nan")), ValueError, r"^b_max = nan must be finite and > 0$"),
        (lambda: pds_nmpc.distance(X, X, b_max="big"), TypeError, r"b_max"),
        (lambda: pds_nmpc.distance(X, X, weights_b=-W), ValueError, r"^weight of component 0 is"),
    ],
)
def test_bad_input_raises(call, exc, message):
    with pytest.raises(exc, match=message):
        call()


def test_degenerate_and_extreme_inputs_raise_or_succeed_but_never_crash():
    """Inputs at the edges: each either returns a finite result or raises ValueError."""
    same = np.ones((30, 3))
    line = np.column_stack([np.arange(30.0), np.zeros(30), np.zeros(30)])
    huge = banana(30, 1)[0] * 1e200
    tiny = banana(30, 2)[0] * 1e-200
    for x in (same, line, huge, tiny):
        for count in (1, 5):
            try:
                r = pds_nmpc.reduce(x, count)
            except ValueError:
                continue
            assert r.shape == (count, 3) and np.all(np.isfinite(r))
            assert np.allclose(r.mean(axis=0), x.mean(axis=0), rtol=1e-9, atol=1e-9 * np.abs(x).max())
