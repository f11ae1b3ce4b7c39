"""Statistics of a controller comparison: per-controller summaries, the thesis's bootstrap test, a bootstrap CI.

Sign convention everywhere: a *difference* is "controller minus reference" (``mean(b) - mean(a)`` for the
arguments ``(a, b)``), so a positive difference means the controller scored higher than the reference.

Resampling draws come from one ``numpy.random.Generator`` (PCG64) per call, seeded explicitly. A resample of
``m`` values is ``m`` uniform doubles ``u`` turned into indices ``floor(u * n)``; doubles are drawn one 64-bit
word each, so the stream does not depend on how the work is chunked: resample ``i`` is the same whatever the
chunk size, and a plain loop that draws ``rng.random(m)`` once per resample reproduces it exactly.
"""

from __future__ import annotations


import numba
import numpy as np

from .sim import numba_cache
from .errors import GebtError

# uniform doubles held in memory at once (16 MB); bounds memory for any number of resamples
_CHUNK_VALUES = 1 << 21


def _sample(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64).ravel()
    if arr.size == 0:
        raise GebtError(f"{name}: an empty sample has no mean")
    if not np.all(np.isfinite(arr)):
        raise GebtError(f"{name}: the sample holds NaN or infinite values")
    return arr


def _check_resamples(n_resamples: int) -> int:
    n = int(n_resamples)
    if n < 1:
        raise GebtError(f"n_resamples must be at least 1, not {n_resamples}")
    return n


@numba.njit(cache=True)
def _mean(x):
    # one summation order for the observed and the resampled means, so equal samples give equal means
    s = 0.0
    for v in x:
        s += v
    return s / x.size


@numba.njit(cache=True)
def _resampled_differences(u, src_a, src_b, n_a, out):
    """out[i] = mean(src_b[idx]) - mean(src_a[idx']) with the first n_a columns of u indexing src_a."""
    m = u.shape[1]
    n_b = m - n_a
    len_a, len_b = src_a.size, src_b.size
    for i in range(u.shape[0]):
        sa = 0.0
        for j in range(n_a):
            sa += src_a[min(int(u[i, j] * len_a), len_a - 1)]
        sb = 0.0
        for j in range(n_a, m):
            sb += src_b[min(int(u[i, j] * len_b), len_b - 1)]
        out[i] = sb / n_b - sa / n_a


def _resample(src_a: np.ndarray, src_b: np.ndarray, n_a: int, n_b: int, n_resamples: int,
              seed: int) -> np.ndarray:
    """Differences of means of n_resamples pairs of resamples (n_a values from src_a, n_b from src_b)."""
    rng = np.random.default_rng(seed)
    m = n_a + n_b
    rows = max(1, _CHUNK_VALUES // m)
    out = np.empty(n_resamples)
    for start in range(0, n_resamples, rows):
        stop = min(start + rows, n_resamples)
        u = rng.random((stop - start, m))
        _resampled_differences(u, src_a, src_b, n_a, out[start:stop])
    return out


def mean_difference(a, b) -> float:
    """mean(b) - mean(a): controller minus reference."""
    a, b = _sample(a, "reference"), _sample(b, "controller")
    return float(_mean(b) - _mean(a))


def bootstrap_test(a, b, n_resamples: int = 100_000, seed: int = 0) -> tuple[float, np.ndarray]:
    """The thesis's bootstrap test (section III-E) that controller `b` scores higher than reference `a`.

    Both samples are pooled; each resample draws, with replacement from the pool, a sample of len(a) and
    one of len(b) and takes mean(second) - mean(first). These n_resamples differences form the null
    distribution (no difference between the controllers). p is the share of them at least as large as the
    observed mean(b) - mean(a) (one-sided; differences within floating-point rounding of the observed one
    count as ties, i.e. as "at least as large"). p == 0 means p < 1 / n_resamples.
    Returns (p, null_distribution).
    """
    a, b = _sample(a, "reference"), _sample(b, "controller")
    n = _check_resamples(n_resamples)
    pooled = np.concatenate([a, b])
    null = _resample(pooled, pooled, a.size, b.size, n, seed)
    observed = _mean(b) - _mean(a)
    tol = 1e-12 * max(1.0, float(np.max(np.abs(pooled))))
    p = float(np.count_nonzero(null >= observed - tol)) / n
    return p, null


def bootstrap_ci(a, b, n_resamples: int = 100_000, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of mean(b) - mean(a).

    Each resample draws len(a) values from a and len(b) from b (each sample separately, with
    replacement); the interval is the (1-level)/2 and (1+level)/2 quantiles of the resampled differences
    (numpy's default linear interpolation).
    """
    a, b = _sample(a, "reference"), _sample(b, "controller")
    n = _check_resamples(n_resamples)
    if not 0.0 < level < 1.0:
        raise GebtError(f"confidence level must lie strictly between 0 and 1, not {level}")
    diffs = _resample(a, b, a.size, b.size, n, seed)
    lo, hi = np.quantile(diffs, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return float(lo), float(hi)


def bootstrap_mean_ci(x, n_resamples: int = 100_000, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of mean(x): `bootstrap_ci` against a reference of one zero
    (every resample of it is zero), so one resampling scheme serves differences and single means."""
    return bootstrap_ci(np.zeros(1), x, n_resamples, seed, level)


def summarize(fitness, collisions=None, coverage=None) -> dict:
    """Per-controller summary over its maps.

    std is the sample standard deviation (ddof=1; 0 for a single map). `collision_share` is the share of
    maps with at least one collision. Missing columns give None.
    """
    f = _sample(fitness, "fitness")
    out = {
        "maps": int(f.size),
        "mean": float(np.mean(f)),
        "median": float(np.median(f)),
        "std": float(np.std(f, ddof=1)) if f.size > 1 else 0.0,
        "min": float(np.min(f)),
        "max": float(np.max(f)),
        "mean_collisions": None,
        "collision_share": None,
        "mean_coverage": None,
    }
    if collisions is not None:
        c = np.asarray(collisions, dtype=np.float64).ravel()
        out["mean_collisions"] = float(np.mean(c))
        out["collision_share"] = float(np.mean(c > 0))
    if coverage is not None:
        out["mean_coverage"] = float(np.mean(np.asarray(coverage, dtype=np.float64)))
    return out


def pairwise(reference, controller, n_resamples: int = 100_000, seed: int = 0, level: float = 0.95) -> dict:
    """A controller against a reference: mean difference (controller minus reference), the bootstrap test's
    one-sided p (controller higher) and the percentile CI of the difference."""
    p, _ = bootstrap_test(reference, controller, n_resamples, seed)
    lo, hi = bootstrap_ci(reference, controller, n_resamples, seed, level)
    return {
        "mean_difference": mean_difference(reference, controller),
        "p_value": p,
        "ci_level": level,
        "ci_low": lo,
        "ci_high": hi,
        "n_resamples": int(n_resamples),
        "seed": int(seed),
    }


def format_p(p: float, n_resamples: int, label: bool = False) -> str:
    """p for people, the one form of every table and figure: three significant digits ("0.995", "0.0134"),
    and a p of 0 from n resamples as below 1/n ("< 1e-05"). `label` prefixes "p = " / "p "."""
    text = f"< {1.0 / n_resamples:.0e}" if p == 0.0 else f"{p:.3g}"
    return ("p " if text.startswith("<") else "p = ") + text if label else text


numba_cache.key_on_imports(__name__)  # its cached kernels are keyed on the modules they inline too
