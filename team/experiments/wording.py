"""The rules of every verdict the reports write, in one place.

A sentence that says which way a result goes (falls, rises, more, less, slower, ...) is
chosen here, from the computed numbers, by four rules:

1. **Samples.** A sample is one learning seed on one training dataset (one run of a
   configuration). Below :data:`MIN_SAMPLES` samples no verdict is written, only the
   numbers and "too few samples for a verdict"; a bootstrap over fewer samples is not
   computed (a percentile bootstrap of 2 samples can only span their range, which holds
   the mean about half the time, not 95%).
2. **Intervals.** A direction or a comparison is stated only when its :data:`LEVEL`
   interval excludes zero, or the tolerance the sentence names; otherwise the sentence
   says "no clear difference" (or "no clear trend") and gives the interval. A trend is
   Spearman's rho of the sample-mean curve against period with a percentile bootstrap over
   samples (:func:`trend`); a comparison is the paired difference of two measures of the
   same samples (same seed, same dataset) with a percentile bootstrap of its mean
   (:func:`difference`).
3. **Resolution.** A difference finer than the measure's resolution (a joiner's rounds are
   traced every few rounds) is "about the same", whatever its interval.
4. **English.** Counts read as English whatever the number: :func:`plural`,
   :func:`teams`, :func:`and_list`.

:func:`compare` compares two single numbers with a stated tolerance, for what has no
sampling spread (one example keyframe against another); :func:`order_of` compares two
magnitudes by a stated factor (the spread between seeds against the differences between
periods, each pooled over every configuration). Neither is for a result's direction: that
goes through :func:`trend` or :func:`difference`.
"""

from __future__ import annotations

import numpy as np

from team.experiments.stats import (SHARE_BOUNDS, SMALL_SAMPLE, bootstrap_mean_ci, bootstrap_spearman_ci,
                                    bounded_mean_ci, spearman)

LEVEL = 0.95        # every interval of the reports
BOOTSTRAP = 2000    # resamples of every bootstrap
MIN_SAMPLES = SMALL_SAMPLE  # 5: below this many samples, numbers and no verdict

# Tolerances of comparisons between single numbers (rule-free descriptions, see the module doc).
REL_TOL = 0.1    # counts and rates: 10% of the larger
SHARE_TOL = 1.0  # share percentages: 1 percentage point
R2_TOL = 0.05    # R^2

FEW = "too few samples for a verdict"


def finite(*xs) -> bool:
    return all(x is not None and np.isfinite(x) for x in xs)


def enough(n) -> bool:
    """Whether ``n`` samples are enough for a verdict (rule 1)."""
    return n is not None and n >= MIN_SAMPLES


def few(n) -> str:
    """The words of rule 1 for ``n`` samples."""
    return f"{FEW} (n = {n}, the rule needs {MIN_SAMPLES})"


# ------------------------------------------------------------------ English


def fmt(x, digits=1) -> str:
    return "n/a" if not finite(x) else f"{x:.{digits}f}"


def signed(x, digits=2) -> str:
    return "n/a" if not finite(x) else f"{x:+.{digits}f}"


def and_list(items, none="none") -> str:
    """``a``, ``a and b``, ``a, b and c``; ``none`` for no item."""
    items = [str(i) for i in items]
    if not items:
        return none
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def plural(n, word: str, many: str | None = None) -> str:
    """``1 seed``, ``2 seeds``, ``0 seeds`` (``many`` for an irregular plural)."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def teams(sizes, none="no team size") -> str:
    """``a team of 5``, ``teams of 2 and 3``; ``none`` for no size."""
    sizes = list(sizes)
    if not sizes:
        return none
    return f"a team of {sizes[0]}" if len(sizes) == 1 else f"teams of {and_list(sizes)}"


def ratio(a, b) -> float:
    return a / b if finite(a, b) and b != 0 else float("nan")


def portion(k, n) -> str:
    """A word for k out of n."""
    if not n:
        return "none"
    if k == n:
        return "all"
    if k == 0:
        return "none"
    if 2 * k > n:
        return "most"
    if 2 * k == n:
        return "half"
    return "a minority"


# ------------------------------------------------------------------ single numbers


def compare(a, b, more="more", fewer="fewer", same="about as many", rel_tol=REL_TOL, abs_tol=0.0,
            unknown="(not measured)") -> str:
    """``more`` if ``a`` exceeds ``b`` by more than the tolerance, ``fewer`` if it falls
    short by more, ``same`` otherwise; the tolerance is ``max(abs_tol, rel_tol * max(|a|, |b|))``.
    ``unknown`` when either is missing or not finite. For single numbers (see the module
    doc), not for results measured over samples: those go through :func:`difference`."""
    if not finite(a, b):
        return unknown
    tol = max(abs_tol, rel_tol * max(abs(a), abs(b)))
    if a - b > tol:
        return more
    if b - a > tol:
        return fewer
    return same


def order_of(a, b, factor=1.5, larger="larger than", smaller="smaller than", same="of the order of",
             unknown="not comparable with") -> str:
    """How ``a`` compares with ``b`` in size: ``larger`` beyond ``factor`` times, ``smaller``
    below ``1/factor`` times, else ``same``."""
    if not finite(a, b) or b <= 0:
        return unknown
    r = a / b
    if r > factor:
        return larger
    if r < 1.0 / factor:
        return smaller
    return same


# ------------------------------------------------------------------ trends (rules 1 and 2)


def direction(rho, lo, hi, n=None) -> str:
    """The direction of a trend: ``"few"`` (fewer than :data:`MIN_SAMPLES` samples, when
    ``n`` is given), ``"flat"`` (rho undefined: the curve is constant), ``"falls"``
    (interval below 0), ``"rises"`` (above 0) or ``"unclear"`` (it includes 0)."""
    if n is not None and not enough(n):
        return "few"
    if not finite(rho):
        return "flat"
    if finite(hi) and hi < 0:
        return "falls"
    if finite(lo) and lo > 0:
        return "rises"
    return "unclear"


VERDICT = {"falls": "falls with period: the paper's trend holds",
           "rises": "rises with period: the paper's trend is reversed",
           "unclear": "no clear trend (interval includes 0)",
           "flat": "no trend (constant)",
           "few": FEW}

SHORT_VERDICT = {"falls": "it falls with period", "rises": "it rises with period", "unclear": "no clear trend",
                 "flat": "constant", "few": FEW}


def verdict(rho, lo, hi, n=None) -> str:
    return VERDICT[direction(rho, lo, hi, n)]


def trend(x, values, rng, n_boot: int = BOOTSTRAP, level: float = LEVEL) -> dict:
    """Spearman's rho of the sample-mean curve of ``values`` [samples, P] against ``x`` [P],
    its bootstrap interval over samples (only from :data:`MIN_SAMPLES` samples on: NaN
    below), the direction and its verdict."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    x = np.asarray(x, dtype=float)
    n = int(values.shape[0])
    rho, p = spearman(x, values.mean(axis=0))
    lo = hi = float("nan")
    if enough(n):
        _, lo, hi = bootstrap_spearman_ci(x, values, n_boot=n_boot, level=level, rng=rng)
    d = direction(rho, lo, hi, n)
    return {"rho": rho, "p": p, "lo": lo, "hi": hi, "n": n, "direction": d, "verdict": VERDICT[d]}


def rho_text(row, digits=2) -> str:
    """``+0.82 (+0.32, +0.91)``; without an interval, ``+0.82 (no interval: n = 2)``."""
    if finite(row.get("lo"), row.get("hi")):
        return f"{signed(row['rho'], digits)} ({signed(row['lo'], digits)}, {signed(row['hi'], digits)})"
    if not enough(row.get("n")):
        return f"{signed(row['rho'], digits)} (no interval: n = {row.get('n')})"
    return f"{signed(row['rho'], digits)} (no interval)"


# ------------------------------------------------------------------ comparisons (rules 1-3)


def difference(a, b=None, rng=None, tolerance: float = 0.0, resolution: float = 0.0, n_boot: int = BOOTSTRAP,
               level: float = LEVEL) -> dict:
    """The paired difference ``a - b`` over samples (``a`` alone when ``b`` is None; pairs
    with a missing or non-finite side are left out): its mean, its percentile-bootstrap
    interval (from :data:`MIN_SAMPLES` samples on; NaN below), and its direction by
    :func:`difference_direction`."""
    a = np.asarray(a, dtype=float).ravel()
    d = a if b is None else a - np.asarray(b, dtype=float).ravel()
    d = d[np.isfinite(d)]
    n = int(d.size)
    mean = float(d.mean()) if n else float("nan")
    lo = hi = float("nan")
    if enough(n):
        if np.allclose(d, d[0], rtol=0.0, atol=1e-12):
            # every sample the same difference: the bootstrap would only repeat it (and a
            # difference of rounding errors is none)
            mean = lo = hi = 0.0 if abs(mean) <= 1e-12 else mean
        else:
            _, lo, hi = bootstrap_mean_ci(d, n_boot=n_boot, level=level, rng=rng)
    return {"mean": mean, "lo": lo, "hi": hi, "n": n, "tolerance": tolerance, "resolution": resolution,
            "direction": difference_direction(mean, lo, hi, n, tolerance, resolution)}


def difference_direction(mean, lo, hi, n, tolerance: float = 0.0, resolution: float = 0.0) -> str:
    """``"few"`` below :data:`MIN_SAMPLES` samples; ``"about"`` when the mean difference is
    finer than ``resolution``; ``"more"`` when the interval lies above ``tolerance``,
    ``"less"`` when it lies below ``-tolerance``; ``"same"`` (no clear difference)
    otherwise; ``"unknown"`` when not measured."""
    if not enough(n):
        return "few"
    if not finite(mean):
        return "unknown"
    if resolution and abs(mean) < resolution:
        return "about"
    if finite(lo) and lo > tolerance:
        return "more"
    if finite(hi) and hi < -tolerance:
        return "less"
    return "same"


def say(d: dict, more: str, less: str, same: str = "no clear difference", about: str = "about the same",
        few_words: str = FEW, unknown: str = "not measured") -> str:
    """The words for a :func:`difference`."""
    return {"more": more, "less": less, "same": same, "about": about, "few": few_words,
            "unknown": unknown}[d["direction"]]


def difference_text(d: dict, digits: int = 1, unit: str = " points") -> str:
    """``+1.1 points, 95% interval -0.5 to +2.7``; below the minimum, ``+1.1 points, n = 2``."""
    if not finite(d["mean"]):
        return "not measured"
    if finite(d["lo"], d["hi"]):
        return (f"{signed(d['mean'], digits)}{unit}, {LEVEL:.0%} interval {signed(d['lo'], digits)} to "
                f"{signed(d['hi'], digits)}")
    return f"{signed(d['mean'], digits)}{unit}, n = {d['n']}"


def share_interval(values, rng) -> dict:
    """The interval of a mean share (or rate) in percent over samples, within [0, 100]: the
    t-interval clipped to the range below :data:`MIN_SAMPLES` samples, the percentile
    bootstrap from there on (:func:`team.experiments.stats.bounded_mean_ci`)."""
    return bounded_mean_ci(values, level=LEVEL, method="auto", bounds=SHARE_BOUNDS, rng=rng,
                           n_boot=BOOTSTRAP).to_dict()


def interval_cell(iv: dict) -> str:
    """A table cell of an interval (:func:`share_interval`'s dict): ``23.4 (18.1-28.0)``,
    ``*`` when it was clipped to its range; the mean alone for one sample."""
    if iv["n"] <= 1:
        return f"{iv['mean']:.1f}"
    return f"{iv['mean']:.1f} ({iv['lo']:.1f}-{iv['hi']:.1f}){'*' if iv['clipped'] else ''}"


def band_title(n: int) -> str:
    """What a figure's band of a mean over ``n`` seeds is, for its title."""
    if n <= 1:
        return "one seed: no band"
    note = f"band: {LEVEL:.0%} CI of the mean over n = {n} seeds, within [0, 100]"
    return note + (f" (wide: n is only {n})" if n < MIN_SAMPLES else "")


def by_direction(rows) -> dict:
    """The team sizes of ``rows`` (each with ``team_size`` and a :func:`direction`) by direction."""
    out = {"falls": [], "rises": [], "unclear": [], "flat": [], "few": []}
    for r in rows:
        out[r["direction"]].append(r["team_size"])
    return out


__all__ = ["LEVEL", "BOOTSTRAP", "MIN_SAMPLES", "REL_TOL", "SHARE_TOL", "R2_TOL", "FEW", "finite", "enough", "few",
           "fmt", "signed", "and_list", "plural", "teams", "ratio", "portion", "compare", "order_of", "direction",
           "VERDICT", "SHORT_VERDICT", "verdict", "trend", "rho_text", "difference", "difference_direction", "say",
           "difference_text", "share_interval", "interval_cell", "band_title", "by_direction"]
