"""Summary statistics for share-percentage experiments over seeds.

* :func:`spearman` -- Spearman rank correlation (scipy), ties get average
  ranks.  If either input is constant the correlation is undefined and
  ``(nan, nan)`` is returned (no warning).  With n = 2 the p-value is nan.
* :func:`mean_ci` -- mean with a Student-t confidence interval over seeds
  (``mean +/- t_{(1+level)/2, n-1} * s / sqrt(n)``, s with ddof=1); n = 1
  gives ``lo = hi = mean``.
* :func:`bootstrap_spearman_ci` -- percentile bootstrap over seeds of the
  Spearman rho between period and the seed-averaged share curve.
* :func:`bootstrap_mean_ci` -- percentile bootstrap of a mean.
* :func:`bounded_mean_ci` -- the interval of a mean share % over seeds that
  respects the scale: never outside ``bounds`` (default [0, 100]).  For fewer
  than :data:`SMALL_SAMPLE` seeds it is the t-interval clipped to the bounds
  (marked ``clipped``); from :data:`SMALL_SAMPLE` seeds on, the percentile
  bootstrap (inside the range of the values, so inside the bounds).

Randomness only comes from the ``rng`` argument (a ``numpy.random.Generator``
or an int seed for ``numpy.random.default_rng``); it is required, so results
are always reproducible.  Inputs must be finite; empty inputs or wrong shapes
raise ``ValueError``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass

import numpy as np


def _sps():
    """``scipy.stats``, imported on first use (about 0.7 s of CPU a command that computes no
    interval does not pay)."""
    from scipy import stats

    return stats


__all__ = [
    "spearman",
    "mean_ci",
    "bootstrap_spearman_ci",
    "bootstrap_mean_ci",
    "bounded_mean_ci",
    "Interval",
    "SMALL_SAMPLE",
    "SHARE_BOUNDS",
    "as_generator",
]

#: Below this many seeds a percentile bootstrap of the mean is not used: it can
#: only span the range of so few values (for 2 seeds, the two values, which hold
#: the mean about half the time, not 95%), so the t-interval is used, clipped.
SMALL_SAMPLE = 5

#: A share is a percentage of a memory's nodes.
SHARE_BOUNDS = (0.0, 100.0)


def as_generator(rng) -> np.random.Generator:
    """Return a Generator from a Generator or an int seed (required)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        raise ValueError(
            "rng is required: pass a numpy.random.Generator or an int seed"
        )
    if isinstance(rng, numbers.Integral) and not isinstance(rng, bool):
        if int(rng) < 0:
            raise ValueError(f"seed must be non-negative; got {rng}")
        return np.random.default_rng(int(rng))
    raise TypeError(
        f"rng must be a numpy.random.Generator or an int seed; got {type(rng)!r}"
    )


def _check_level(level: float) -> float:
    level = float(level)
    if not (0.0 < level < 1.0):
        raise ValueError(f"level must be in (0, 1); got {level}")
    return level


def _check_n_boot(n_boot) -> int:
    if (not isinstance(n_boot, numbers.Integral) or isinstance(n_boot, bool)
            or n_boot < 1):
        raise ValueError(f"n_boot must be a positive integer; got {n_boot!r}")
    return int(n_boot)


def _as_1d(values, name: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric: {exc}") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D; got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def spearman(x, y) -> tuple[float, float]:
    """Spearman rho and two-sided p-value; ``(nan, nan)`` for constant input."""
    x = _as_1d(x, "x")
    y = _as_1d(y, "y")
    if x.size != y.size:
        raise ValueError(
            f"x and y must have the same length; got {x.size} and {y.size}"
        )
    if x.size < 2:
        raise ValueError(f"need at least 2 points; got {x.size}")
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan"), float("nan")
    res = _sps().spearmanr(x, y)
    rho = float(np.clip(res.statistic, -1.0, 1.0))
    return rho, float(res.pvalue)


def mean_ci(values, level: float = 0.95) -> tuple[float, float, float]:
    """Mean and t-based confidence interval ``(mean, lo, hi)`` over seeds."""
    level = _check_level(level)
    v = _as_1d(values, "values")
    m = float(v.mean())
    n = v.size
    if n == 1:
        return m, m, m
    se = float(v.std(ddof=1)) / math.sqrt(n)
    h = float(_sps().t.ppf(0.5 + level / 2.0, n - 1)) * se
    return m, m - h, m + h


def _rank_rows(a: np.ndarray) -> np.ndarray:
    return _sps().rankdata(a, axis=-1)


def _spearman_rows(x_rank: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Spearman rho of each row of ``rows`` against x (already ranked).

    Rows that are constant give nan.
    """
    r = _rank_rows(rows)
    xc = x_rank - x_rank.mean()
    rc = r - r.mean(axis=1, keepdims=True)
    num = rc @ xc
    den = np.sqrt(np.sum(rc**2, axis=1) * np.sum(xc**2))
    out = np.full(rows.shape[0], np.nan)
    ok = den > 0
    out[ok] = np.clip(num[ok] / den[ok], -1.0, 1.0)
    return out


def _percentile_interval(samples: np.ndarray, level: float):
    finite = samples[np.isfinite(samples)]
    if finite.size == 0:
        return float("nan"), float("nan")
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(finite, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def bootstrap_spearman_ci(periods, share_by_seed, n_boot: int = 2000,
                          level: float = 0.95, rng=None
                          ) -> tuple[float, float, float]:
    """Percentile-bootstrap CI for Spearman rho(period, mean share curve).

    Parameters
    ----------
    periods : array [P]
        Sharing periods (need at least 2 distinct values).
    share_by_seed : array [n_seeds, P]
        Share % per seed (row) and period (column).  A 1-D array of length P
        is treated as a single seed.
    n_boot, level :
        Number of bootstrap resamples and interval level.
    rng : numpy.random.Generator or int
        Required source of randomness.

    Returns ``(rho_point, lo, hi)``: rho_point is Spearman rho of the mean
    over ALL seeds against period; each bootstrap replicate draws n_seeds
    seeds with replacement, averages them per period and computes rho; lo/hi
    are the (1-level)/2 and (1+level)/2 quantiles of the replicates.
    Replicates whose mean curve is constant (rho undefined) are dropped; if
    all are, lo = hi = nan.  With one seed every replicate equals the point
    estimate, so lo = hi = rho_point.
    """
    level = _check_level(level)
    n_boot = _check_n_boot(n_boot)
    gen = as_generator(rng)
    p = _as_1d(periods, "periods")
    try:
        s = np.asarray(share_by_seed, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"share_by_seed must be numeric: {exc}") from exc
    if s.ndim == 1:
        s = s[None, :]
    if s.ndim != 2:
        raise ValueError(
            f"share_by_seed must be 2-D [n_seeds, n_periods]; got shape {s.shape}"
        )
    if s.size == 0:
        raise ValueError("share_by_seed is empty")
    if s.shape[1] != p.size:
        raise ValueError(
            f"share_by_seed has {s.shape[1]} columns but there are "
            f"{p.size} periods; expected shape [n_seeds, {p.size}]"
        )
    if p.size < 2:
        raise ValueError(f"need at least 2 periods; got {p.size}")
    if not np.all(np.isfinite(s)):
        raise ValueError("share_by_seed contains NaN or infinite values")

    if np.ptp(p) == 0:
        return float("nan"), float("nan"), float("nan")

    n_seeds = s.shape[0]
    p_rank = _sps().rankdata(p)
    # same computation as the replicates (equals spearman(p, mean) up to
    # rounding), so a one-seed input gives lo == hi == rho_point exactly
    rho_point = float(_spearman_rows(p_rank, s.mean(axis=0)[None, :])[0])
    rhos = np.empty(n_boot)
    chunk = max(1, min(n_boot, 2_000_000 // max(1, n_seeds * p.size)))
    for start in range(0, n_boot, chunk):
        stop = min(n_boot, start + chunk)
        idx = gen.integers(0, n_seeds, size=(stop - start, n_seeds))
        means = s[idx].mean(axis=1)  # [chunk, P]
        rhos[start:stop] = _spearman_rows(p_rank, means)
    lo, hi = _percentile_interval(rhos, level)
    return float(rho_point), lo, hi


def bootstrap_mean_ci(values, n_boot: int = 2000, level: float = 0.95,
                      rng=None) -> tuple[float, float, float]:
    """Percentile-bootstrap CI of the mean: ``(mean, lo, hi)``.

    ``rng`` (Generator or int seed) is required.  n = 1 gives lo = hi = mean.
    """
    level = _check_level(level)
    n_boot = _check_n_boot(n_boot)
    gen = as_generator(rng)
    v = _as_1d(values, "values")
    m = float(v.mean())
    n = v.size
    boot = np.empty(n_boot)
    chunk = max(1, min(n_boot, 2_000_000 // n))
    for start in range(0, n_boot, chunk):
        stop = min(n_boot, start + chunk)
        idx = gen.integers(0, n, size=(stop - start, n))
        boot[start:stop] = v[idx].mean(axis=1)
    lo, hi = _percentile_interval(boot, level)
    return m, lo, hi


@dataclass(frozen=True)
class Interval:
    """A mean over seeds with its confidence interval.

    ``method`` is ``"t"`` (Student-t over seeds), ``"bootstrap"`` (percentile
    bootstrap of the mean) or ``"single"`` (one seed: no interval, lo = hi =
    mean); ``clipped`` says that the t-interval reached past the bounds and was
    cut to them; ``n`` is the number of seeds.
    """
    mean: float
    lo: float
    hi: float
    n: int
    method: str
    clipped: bool
    level: float

    @property
    def small(self) -> bool:
        """Fewer than :data:`SMALL_SAMPLE` seeds (but more than one): a wide band."""
        return 1 < self.n < SMALL_SAMPLE

    def to_dict(self) -> dict:
        return asdict(self)


def bounded_mean_ci(values, level: float = 0.95, method: str = "auto",
                    bounds=SHARE_BOUNDS, rng=None, n_boot: int = 2000) -> Interval:
    """Mean and confidence interval of a quantity bounded to ``bounds``.

    ``method``: ``"t"`` -- the t-interval of :func:`mean_ci`, clipped to the
    bounds; ``"bootstrap"`` -- :func:`bootstrap_mean_ci` (needs ``rng``);
    ``"auto"`` -- ``"t"`` for fewer than :data:`SMALL_SAMPLE` values, else
    ``"bootstrap"``.  ``bounds`` is ``(lo, hi)`` or None (no clipping); values
    outside the bounds raise ``ValueError`` (a share % below 0 is a bug, not a
    sample).  The returned interval always lies within the bounds.
    """
    level = _check_level(level)
    v = _as_1d(values, "values")
    if method not in ("auto", "t", "bootstrap"):
        raise ValueError(f"method must be 'auto', 't' or 'bootstrap'; got {method!r}")
    if bounds is not None:
        b_lo, b_hi = (float(b) for b in bounds)
        if not b_lo < b_hi:
            raise ValueError(f"bounds must be (lo, hi) with lo < hi; got {bounds!r}")
        if v.min() < b_lo or v.max() > b_hi:
            raise ValueError(f"values must lie within bounds {bounds!r}; got "
                             f"[{v.min()}, {v.max()}]")
    n = v.size
    if n == 1:
        return Interval(float(v[0]), float(v[0]), float(v[0]), 1, "single", False, level)
    if method == "auto":
        method = "t" if n < SMALL_SAMPLE else "bootstrap"
    if method == "bootstrap":
        m, lo, hi = bootstrap_mean_ci(v, n_boot=n_boot, level=level, rng=rng)
    else:
        m, lo, hi = mean_ci(v, level)
    clipped = False
    if bounds is not None:
        clipped = method == "t" and (lo < b_lo or hi > b_hi)
        lo, hi = max(lo, b_lo), min(hi, b_hi)
    return Interval(m, float(lo), float(hi), int(n), method, bool(clipped), level)
