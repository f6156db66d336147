"""Properties of the numpy API: shapes, layouts, moments, determinism, docstring examples."""

import doctest

import numpy as np
import pytest

import pds_nmpc
from conftest import banana, bits


def test_reduce_preserves_mean_and_returns_equal_weights():
    x, w = banana(500, 21)
    r, report = pds_nmpc.reduce(x, 25, w, return_report=True)
    assert r.shape == (25, 3) and r.dtype == np.float64
    mean = (w[:, None] * x).sum(axis=0) / w.sum()
    assert np.allclose(r.mean(axis=0), mean, rtol=1e-12, atol=1e-9)
    assert np.array_equal(report["weights"], np.full(25, 1 / 25))
    assert report["converged"] and report["iterations"] > 0 and report["distance"] > 0
    assert 0 < report["time"] < 10


def test_every_memory_layout_gives_the_same_bits():
    x, w = banana(250, 22)
    expected = pds_nmpc.reduce(x, 20, w)
    fortran = np.asfortranarray(x)
    strided = np.empty((250, 6))
    strided[:, ::2] = x
    reversed_rows = x[::-1].copy()[::-1]  # negative row stride, same logical order
    assert reversed_rows.strides[0] < 0
    as_list = x.tolist()
    for variant in (fortran, strided[:, ::2], reversed_rows, as_list):
        got = pds_nmpc.reduce(variant, 20, list(w))
        assert np.array_equal(bits(got), bits(expected))
    # Integer input is converted like numpy.asarray(x, dtype=float64).
    xi = np.round(x).astype(np.int64)
    assert np.array_equal(bits(pds_nmpc.reduce(xi, 20)), bits(pds_nmpc.reduce(xi.astype(np.float64), 20)))


def test_input_is_not_modified_and_read_only_input_is_fine():
    x, w = banana(100, 23)
    x0, w0 = x.copy(), w.copy()
    x.setflags(write=False)
    pds_nmpc.reduce(x, 10, w)
    assert np.array_equal(x, x0) and np.array_equal(w, w0)


def test_reused_reducer_changes_no_result():
    """The reducer's workspace is cached per thread; results must not depend on earlier calls."""
    a, wa = banana(300, 24)
    b, _ = banana(120, 25, weighted=False)
    first = pds_nmpc.reduce(a, 20, wa)
    pds_nmpc.reduce(b, 7)
    pds_nmpc.reduce(a, 25, wa, thorough=True)
    again = pds_nmpc.reduce(a, 20, wa)
    assert np.array_equal(bits(first), bits(again))


def test_thorough_is_no_worse():
    x, w = banana(250, 26)
    _, single = pds_nmpc.reduce(x, 20, w, return_report=True)
    _, thorough = pds_nmpc.reduce(x, 20, w, thorough=True, return_report=True)
    assert thorough["distance"] <= single["distance"]


def test_reduced_set_is_closer_than_a_random_subset():
    x, _ = banana(500, 27, weighted=False)
    r = pds_nmpc.reduce(x, 25)
    subset = x[np.random.default_rng(0).choice(500, 25, replace=False)]
    subset = subset - subset.mean(axis=0) + x.mean(axis=0)  # same mean: the b_max-free form applies
    assert pds_nmpc.distance(x, r) < pds_nmpc.distance(x, subset)


def test_distance_properties():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(40, 2))
    b = rng.normal(size=(15, 2))
    d_ab = pds_nmpc.distance(a, b, b_max=10.0)
    assert d_ab > 0
    assert d_ab == pytest.approx(pds_nmpc.distance(b, a, b_max=10.0), rel=1e-12)
    assert abs(pds_nmpc.distance(a, a, b_max=10.0)) < 1e-10
    # Duplicating every point (equal weights) is the same mixture.
    assert pds_nmpc.distance(a, np.vstack([a, a]), b_max=10.0) == pytest.approx(0.0, abs=1e-10)
    # Weights matter: moving mass changes the distance.
    w = np.ones(40)
    w[:20] = 3.0
    assert pds_nmpc.distance(a, b, weights_a=w, b_max=10.0) != pytest.approx(d_ab)


@pytest.mark.parametrize("dim", range(1, 7))
def test_sampling_moments_every_dimension(dim):
    rng = np.random.default_rng(dim)
    m = rng.normal(size=dim)
    q = rng.normal(size=(dim, dim))
    cov = q @ q.T + dim * np.eye(dim)
    count = 2 * dim + 3
    x = pds_nmpc.sample_gaussian(m, cov, count)
    assert x.shape == (count, dim)
    assert np.allclose(x.mean(axis=0), m, atol=1e-10)
    assert np.allclose((x - m).T @ (x - m) / count, cov, atol=1e-9)
    opt = pds_nmpc.sample_gaussian(m, cov, count, kind="optimal")
    assert np.allclose(opt.mean(axis=0), m, atol=1e-10)
    # The optimal set's covariance is slightly below the requested one.
    assert np.trace((opt - m).T @ (opt - m) / count) < np.trace(cov)
    z = pds_nmpc.standard_normal_set(dim, count)
    assert np.allclose(z.T @ z / count, np.eye(dim), atol=1e-10)
    # Diagonal covariance given as variances equals the full diagonal matrix.
    v = np.diag(cov).copy()
    assert np.array_equal(bits(pds_nmpc.sample_gaussian(m, v, count)), bits(pds_nmpc.sample_gaussian(m, np.diag(v), count)))


def test_sampling_is_deterministic():
    a = pds_nmpc.sample_gaussian([1.0, 2.0, 3.0], np.eye(3) * 4.0, 25)
    b = pds_nmpc.sample_gaussian([1.0, 2.0, 3.0], np.eye(3) * 4.0, 25)
    assert np.array_equal(bits(a), bits(b))
    z = pds_nmpc.standard_normal_set(3, 25)
    assert np.allclose(a, 1.0 * np.array([1.0, 2.0, 3.0]) + 2.0 * z, atol=1e-12)


def test_numpy_integer_counts_are_accepted():
    x, _ = banana(60, 28)
    assert pds_nmpc.reduce(x, np.int64(6)).shape == (6, 3)
    assert pds_nmpc.standard_normal_set(np.int32(2), np.uint8(5)).shape == (5, 2)


@pytest.mark.parametrize("name", ["sample_gaussian", "standard_normal_set", "reduce", "distance", "compare", "System", "Controller", "experiment"])
def test_docstring_examples_run(name):
    fn = getattr(pds_nmpc, name)
    assert fn.__doc__ and ">>>" in fn.__doc__
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in doctest.DocTestFinder().find(fn, name, globs={}):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.attempted > 0 and result.failed == 0


def test_module_docstring_example_runs():
    finder = doctest.DocTestFinder(recurse=False)
    runner = doctest.DocTestRunner()
    for test in finder.find(pds_nmpc, "pds_nmpc", globs={}):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.attempted > 0 and result.failed == 0


def test_signatures_and_stub_are_shipped():
    import inspect
    import pathlib

    assert str(inspect.signature(pds_nmpc.reduce)) == "(points, count, weights=None, *, thorough=False, return_report=False)"
    assert str(inspect.signature(pds_nmpc.distance)) == "(a, b, weights_a=None, weights_b=None, b_max=None)"
    package = pathlib.Path(pds_nmpc.__file__).parent
    assert (package / "__init__.pyi").exists() and (package / "py.typed").exists()
