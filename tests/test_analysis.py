"""Statistics and figures of a controller comparison (gebt.analysis, comparison plots)."""

import numpy as np
import pytest

from gebt import analysis as A
from gebt.views import plots
from gebt.errors import GebtError
from gebt.fileio import save_figure


def _loop_bootstrap(a, b, n_resamples, seed):
    """The thesis's procedure written out one resample at a time, drawing from the same generator."""
    rng = np.random.default_rng(seed)
    pooled = list(a) + list(b)
    null = []
    for _ in range(n_resamples):
        u = rng.random(len(a) + len(b))
        idx = [int(x * len(pooled)) for x in u]
        first = [pooled[i] for i in idx[:len(a)]]
        second = [pooled[i] for i in idx[len(a):]]
        null.append(sum(second) / len(second) - sum(first) / len(first))
    observed = sum(b) / len(b) - sum(a) / len(a)
    tol = 1e-12 * max(1.0, max(abs(v) for v in pooled))  # float ties count as "at least as large"
    p = sum(1 for d in null if d >= observed - tol) / n_resamples
    return p, np.array(null)


def _loop_ci(a, b, n_resamples, seed, level):
    rng = np.random.default_rng(seed)
    diffs = []
    for _ in range(n_resamples):
        u = rng.random(len(a) + len(b))
        ra = [a[int(x * len(a))] for x in u[:len(a)]]
        rb = [b[int(x * len(b))] for x in u[len(a):]]
        diffs.append(sum(rb) / len(rb) - sum(ra) / len(ra))
    return tuple(np.quantile(diffs, [(1 - level) / 2, (1 + level) / 2]))


def test_bootstrap_matches_a_direct_loop_on_small_samples():
    a = [1.0, 2.5, -0.5, 3.0, 0.25]
    b = [2.0, 4.0, 3.5, 1.0, 5.0, 2.75, 3.25]
    p, null = A.bootstrap_test(a, b, n_resamples=3000, seed=7)
    p_loop, null_loop = _loop_bootstrap(a, b, 3000, 7)
    np.testing.assert_allclose(null, null_loop, rtol=0, atol=1e-12)
    assert p == p_loop
    assert 0.0 < p < 0.2


def test_ci_matches_a_direct_loop_on_small_samples():
    a = [1.0, 2.5, -0.5, 3.0, 0.25]
    b = [2.0, 4.0, 3.5, 1.0, 5.0, 2.75, 3.25]
    lo, hi = A.bootstrap_ci(a, b, n_resamples=2000, seed=3, level=0.9)
    np.testing.assert_allclose((lo, hi), _loop_ci(a, b, 2000, 3, 0.9), atol=1e-12)


def test_resamples_do_not_depend_on_chunking(monkeypatch):
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 1, 40), rng.normal(0.3, 1, 60)
    _, whole = A.bootstrap_test(a, b, 5000, seed=11)
    monkeypatch.setattr(A, "_CHUNK_VALUES", 333)  # odd chunks of 3 resamples
    _, chunked = A.bootstrap_test(a, b, 5000, seed=11)
    np.testing.assert_array_equal(whole, chunked)


def test_clearly_better_controller_gives_small_p_and_positive_difference():
    rng = np.random.default_rng(1)
    reference, better = rng.normal(4.0, 4.0, 100), rng.normal(10.0, 4.0, 100)
    p, null = A.bootstrap_test(reference, better, n_resamples=20_000)
    assert p < 0.01
    assert A.mean_difference(reference, better) > 5.0
    # the null distribution centres on zero, the observed difference far in its upper tail
    assert abs(np.mean(null)) < 0.1
    # the other way round the controller is worse: the one-sided p is near one
    p_rev, _ = A.bootstrap_test(better, reference, n_resamples=20_000)
    assert p_rev > 0.99
    assert A.mean_difference(better, reference) < -5.0


def test_identical_distributions_give_a_large_p():
    rng = np.random.default_rng(2)
    a, b = rng.normal(5.0, 3.0, 100), rng.normal(5.0, 3.0, 100)
    p, _ = A.bootstrap_test(a, b, n_resamples=20_000)
    assert 0.05 < p < 0.95
    p_same, _ = A.bootstrap_test(a, a.copy(), n_resamples=20_000)
    assert 0.4 < p_same < 0.6  # observed difference exactly zero, ties count


def test_ci_contains_the_true_difference_and_excludes_zero():
    rng = np.random.default_rng(3)
    a, b = rng.normal(2.0, 1.0, 200), rng.normal(3.0, 1.0, 200)
    lo, hi = A.bootstrap_ci(a, b, n_resamples=20_000, seed=0)
    assert lo < 1.0 < hi
    assert lo > 0.0
    lo80, hi80 = A.bootstrap_ci(a, b, n_resamples=20_000, seed=0, level=0.8)
    assert lo < lo80 < hi80 < hi


def test_deterministic_from_seed():
    rng = np.random.default_rng(4)
    a, b = rng.normal(0, 1, 30), rng.normal(0, 1, 30)
    p1, n1 = A.bootstrap_test(a, b, 4000, seed=5)
    p2, n2 = A.bootstrap_test(a, b, 4000, seed=5)
    _, n3 = A.bootstrap_test(a, b, 4000, seed=6)
    assert p1 == p2 and np.array_equal(n1, n2)
    assert not np.array_equal(n1, n3)


def test_bad_samples_are_refused():
    with pytest.raises(GebtError, match="empty"):
        A.bootstrap_test([], [1.0])
    with pytest.raises(GebtError, match="NaN"):
        A.bootstrap_ci([1.0, float("nan")], [1.0])
    with pytest.raises(GebtError, match="level"):
        A.bootstrap_ci([1.0], [2.0], 10, level=1.5)
    with pytest.raises(GebtError, match="n_resamples"):
        A.bootstrap_test([1.0], [2.0], 0)


def test_summary_and_pairwise():
    s = A.summarize([1.0, 2.0, 6.0], collisions=[0, 3, 0], coverage=[0.5, 0.25, 0.75])
    assert s["mean"] == 3.0 and s["median"] == 2.0 and s["min"] == 1.0 and s["max"] == 6.0
    assert s["std"] == pytest.approx(np.std([1.0, 2.0, 6.0], ddof=1))
    assert s["mean_collisions"] == 1.0 and s["collision_share"] == pytest.approx(1 / 3)
    assert s["mean_coverage"] == 0.5
    assert A.summarize([4.0])["std"] == 0.0
    d = A.pairwise([0.0, 1.0, 2.0], [3.0, 4.0, 5.0], n_resamples=2000)
    assert d["mean_difference"] == 3.0 and d["ci_low"] <= 3.0 <= d["ci_high"]
    assert A.format_p(0.0, 100_000) == "< 1e-05"
    assert A.format_p(0.99501, 100_000) == "0.995" and A.format_p(0.013412, 100_000) == "0.0134"
    assert A.format_p(0.995, 1000, label=True) == "p = 0.995" and A.format_p(0.0, 1000, label=True) == "p < 1e-03"


def test_fitness_bins_cover_every_value():
    edges = plots.fitness_bins([-12.3, 0.0, 15.2])
    assert edges[0] <= -12.3 and edges[-1] > 15.2
    widths = np.diff(edges)
    assert np.allclose(widths, widths[0]) and widths[0] == 5.0
    assert list(plots.fitness_bins([1.0, 1.0], bin_width=2.0)) == [0.0, 2.0]
    for same in ([1.0, 1.0], [-58.48] * 5, [0.0]):  # a single value still gets one bin of positive width
        edges = plots.fitness_bins(same)
        assert len(edges) == 2 and edges[0] <= same[0] < edges[1]


def test_figures_are_written(tmp_path):
    rng = np.random.default_rng(5)
    fitness = {"baseline": rng.normal(4, 5, 50), "evolved": rng.normal(10, 4, 50)}
    p, null = A.bootstrap_test(fitness["baseline"], fitness["evolved"], 5000)
    figs = {
        "scatter.png": plots.scatter(fitness, map_seeds=np.arange(50)),
        "distribution.png": plots.distribution(fitness),
        "boot.png": plots.bootstrap_figure(null, A.mean_difference(fitness["baseline"], fitness["evolved"]),
                                           p, "baseline", "evolved"),
    }
    for name, fig in figs.items():
        path = save_figure(fig, tmp_path / name, dpi=60)
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_objective_space_puts_each_controller_at_its_means_with_its_bootstrap_cis():
    rng = np.random.default_rng(2)
    fitness = {"a": rng.normal(20, 5, 40), "b": rng.normal(40, 5, 40)}
    collisions = {"a": rng.integers(0, 3, 40), "b": rng.integers(0, 6, 40)}
    fig = plots.objective_space(fitness, collisions, n_resamples=2000)
    ax = fig.axes[0]
    for container, name in zip(ax.containers, ("a", "b")):
        line, caps, (xbar, ybar) = container.lines[0], container.lines[1], container.lines[2]
        assert line.get_xdata()[0] == pytest.approx(fitness[name].mean())
        assert line.get_ydata()[0] == pytest.approx(collisions[name].mean())
        lo, hi = A.bootstrap_mean_ci(fitness[name], 2000, 0)
        (x0, _), (x1, _) = xbar.get_segments()[0]
        assert (x0, x1) == pytest.approx((lo, hi))
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["a", "b"]
