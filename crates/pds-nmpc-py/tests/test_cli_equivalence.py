"""pds_nmpc gives the `pds-bench dm` tools' results bit for bit on the same inputs."""

import json

import numpy as np
import pytest

import pds_nmpc
from conftest import banana, bits


def floats(values):
    return ",".join(repr(float(v)) for v in np.ravel(values))


SAMPLE_CASES = [
    # dim, count, kind, mean, cov (None: identity, 1-D: variances, 2-D: full)
    (1, 5, "moment-matched", [2.5], [[0.25]]),
    (2, 12, "moment-matched", [3.0, -1.0], [[2.0, 0.5], [0.5, 1.0]]),
    (3, 25, "moment-matched", [300.0, 0.0, 0.1], [12.25, 12.25, (np.pi / 180) ** 2]),
    (3, 20, "optimal", [0.0, 1.0, 2.0], [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]]),
    (6, 9, "moment-matched", [0.5] * 6, list(np.linspace(0.5, 3.0, 6))),
]


@pytest.mark.parametrize("dim,count,kind,mean,cov", SAMPLE_CASES)
def test_sample_gaussian_equals_cli(cli, dim, count, kind, mean, cov):
    ours = pds_nmpc.sample_gaussian(np.array(mean), np.array(cov), count, kind=kind)
    out = cli.run("dm", "sample", "--dim", dim, "--count", count, "--kind", kind, f"--mean={floats(mean)}", f"--cov={floats(cov)}")
    theirs, weights = cli.mixture(out.stdout)
    assert weights is None
    assert ours.shape == theirs.shape == (count, dim)
    assert np.array_equal(bits(ours), bits(theirs))


@pytest.mark.parametrize("dim,count,kind", [(1, 4, "optimal"), (2, 7, "moment-matched"), (3, 25, "moment-matched"), (5, 11, "optimal")])
def test_standard_normal_set_equals_cli(cli, dim, count, kind):
    ours = pds_nmpc.standard_normal_set(dim, count, kind=kind)
    theirs, _ = cli.mixture(cli.run("dm", "sample", "--dim", dim, "--count", count, "--kind", kind).stdout)
    # The CLI maps the set through mean 0 and the identity, which can only flip the sign of a zero.
    assert np.array_equal(ours, theirs)
    assert np.array_equal(ours, pds_nmpc.sample_gaussian(np.zeros(dim), np.eye(dim), count, kind=kind))


REDUCE_CASES = [
    # (n, count, dim, weighted, seed)
    (500, 25, 3, True, 1),
    (250, 20, 3, True, 2),
    (250, 20, 3, False, 3),
    (100, 14, 3, True, 4),
    (40, 8, 1, False, 5),
    (60, 9, 2, True, 6),
    (80, 10, 6, True, 7),
]


def reduce_input(n, dim, weighted, seed):
    if dim == 3:
        return banana(n, seed, weighted)
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, dim)) * np.linspace(1.0, 5.0, dim)
    return x, (rng.uniform(0.1, 1.0, size=n) if weighted else None)


@pytest.mark.parametrize("n,count,dim,weighted,seed", REDUCE_CASES)
def test_reduce_equals_cli(cli, n, count, dim, weighted, seed):
    x, w = reduce_input(n, dim, weighted, seed)
    ours, report = pds_nmpc.reduce(x, count, w, return_report=True)
    out = cli.run("dm", "reduce", "--input", cli.write(x, w), "--count", count)
    theirs, weights = cli.mixture(out.stdout)
    cli_report = json.loads(out.stderr.strip().splitlines()[-1])
    assert weights is None  # equally weighted
    assert ours.shape == theirs.shape == (count, dim)
    assert np.array_equal(bits(ours), bits(theirs))
    assert bits(report["distance"]) == bits(cli_report["distance"])
    assert report["iterations"] == cli_report["iterations"]
    assert report["converged"] == cli_report["converged"]
    assert report["input_components"] == cli_report["input_components"] == n
    assert report["count"] == cli_report["count"] == count


def test_reduce_count_at_least_input_returns_input_like_cli(cli):
    x, w = banana(12, 9)
    ours, report = pds_nmpc.reduce(x, 12, w, return_report=True)
    theirs, weights = cli.mixture(cli.run("dm", "reduce", "--input", cli.write(x, w), "--count", 12).stdout)
    assert np.array_equal(bits(ours), bits(theirs))
    assert np.array_equal(bits(report["weights"]), bits(weights))
    assert report["iterations"] == 0 and report["distance"] == 0.0


@pytest.mark.parametrize("b_max", [None, 2.0, 100.0])
@pytest.mark.parametrize("weighted", [False, True])
def test_distance_equals_cli(cli, b_max, weighted):
    x, w = banana(120, 11, weighted)
    y = pds_nmpc.reduce(x, 14, w)  # same mean, so the b_max-free form applies
    args = ["dm", "distance", cli.write(x, w), cli.write(y)]
    if b_max is not None:
        args += ["--b-max", repr(b_max)]
    theirs = json.loads(cli.run(*args).stdout)
    ours = pds_nmpc.distance(x, y, weights_a=w, b_max=b_max)
    assert theirs["form"] == ("mean_matched" if b_max is None else "exact")
    assert bits(ours) == bits(theirs["distance"])


def test_distance_unequal_means_with_b_max_equals_cli(cli):
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(30, 2)), rng.normal(size=(10, 2)) + 1.0
    theirs = json.loads(cli.run("dm", "distance", cli.write(a), cli.write(b), "--b-max", "5.0").stdout)
    assert bits(pds_nmpc.distance(a, b, b_max=5.0)) == bits(theirs["distance"])


def test_messages_are_the_cli_messages(cli):
    """The library errors carry the text the CLI prints for the same input."""
    x, w = banana(20, 1)
    x_nan = x.copy()
    x_nan[3, 1] = np.nan
    w_neg = w.copy()
    w_neg[2] = -0.5
    cases = [
        (lambda: pds_nmpc.reduce(np.zeros((4, 7)), 2), ["dm", "reduce", "--input", cli.write(np.zeros((4, 7))), "--count", 2]),
        (
            lambda: pds_nmpc.sample_gaussian([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]], 5),
            ["dm", "sample", "--dim", 2, "--count", 5, "--cov=1.0,2.0,2.0,1.0"],
        ),
        (lambda: pds_nmpc.standard_normal_set(3, 3), ["dm", "sample", "--dim", 3, "--count", 3]),
    ]
    for call, args in cases:
        with pytest.raises(ValueError) as err:
            call()
        out = cli.run(*args, check=False)
        assert out.returncode != 0
        # The same facts; advice that names an argument names it as Python code would
        # (`kind="optimal"`), where the CLI repeats the library's Rust name.
        facts, _, advice = str(err.value).partition("; use ")
        assert facts in out.stderr, (str(err.value), out.stderr)
        assert advice in ("", 'kind="optimal"'), str(err.value)
    # A negative weight: the library names the component; the CLI checks the file while
    # reading it and names the file and the weight's position in its own words.
    with pytest.raises(ValueError, match=r"^weight of component 2 is -0\.5; weights must be finite and non-negative$"):
        pds_nmpc.reduce(x, 5, w_neg)
    out = cli.run("dm", "reduce", "--input", cli.write(x, w_neg), "--count", 5, check=False)
    assert out.returncode == 3 and "weight 2 is -0.5" in out.stderr, out.stderr
    # NaN cannot be written as JSON; the mixture's own message (component and coordinate).
    with pytest.raises(ValueError, match=r"^position of component 3 is not finite \(coordinate 1\)$"):
        pds_nmpc.reduce(x_nan, 5)
