"""Figures for the sharing experiments (headless, Agg backend).

* :func:`plot_share_vs_period` -- the paper's Figure 5: share % against
  sharing period, one line per team size (mean over seeds, markers) with error
  bars of its interval within [0, 100] (:func:`share_band`, from
  :func:`team.experiments.stats.bounded_mean_ci`) from 5 seeds on, side by side
  (:func:`dodge`); with fewer seeds, each seed's value as a dot and no interval;
  the legend says which.
* :func:`plot_fits` -- data points plus each fitted curve from
  :func:`team.fits.fit_curves`, legend ranked by R^2.
* :func:`plot_series` -- generic multi-line plot (e.g. node count or share %
  over rounds per robot).

Every function writes its PNG atomically (temporary ``.png`` file in the
target directory, then ``os.replace``), creates the parent directory if
needed, and returns the path it wrote.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from common.files import write_figure
from team.experiments import fits as _fits
from team.experiments import stats as _stats

__all__ = ["plot_share_vs_period", "share_band", "band_label", "dodge", "plot_fits", "plot_series", "pyplot",
           "save_atomic"]

_DPI = 120


@functools.cache
def pyplot():
    """``matplotlib.pyplot`` on the Agg backend, imported on first use: a command that draws
    nothing (``--help``, a refusal, a robot's process, a sweep's worker) does not pay for
    matplotlib's import (about 0.7 s of CPU). The backend is chosen once, at that first use,
    as importing this module chose it before."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_atomic(fig, path) -> str:
    """Save ``fig`` as PNG to ``path`` (the project's atomic writer) and close it; return path."""
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    try:
        write_figure(path, fig, dpi=_DPI, bbox_inches="tight")
    finally:
        pyplot().close(fig)
    return path


#: The plots' own random stream (bootstrap bands): fixed, so a figure is reproducible.
PLOT_SEED = 2013


def _plot_rng():
    return np.random.default_rng(np.random.SeedSequence(PLOT_SEED))


def share_band(share, level: float = 0.95, method: str = "auto", bounds=_stats.SHARE_BOUNDS,
               rng=None) -> list:
    """One :class:`team.experiments.stats.Interval` per period (column) of ``share``
    [n_seeds, P]: the band of Figure 5, within ``bounds``."""
    share = np.asarray(share, dtype=float)
    if share.ndim == 1:
        share = share[None, :]
    gen = _plot_rng() if rng is None else _stats.as_generator(rng)
    return [_stats.bounded_mean_ci(share[:, j], level=level, method=method, bounds=bounds, rng=gen)
            for j in range(share.shape[1])]


def band_label(intervals, level: float = 0.95, bounds=_stats.SHARE_BOUNDS) -> str:
    """What the marks around each mean are, in words: error bars of the interval (its
    method, whether it was clipped) from :data:`team.experiments.stats.SMALL_SAMPLE`
    seeds on; below that no interval is drawn, only each seed's value, and the label
    says so."""
    ns = [iv.n for iv in intervals]
    methods = sorted({iv.method for iv in intervals if iv.method != "single"})
    if not methods:
        return "mean over seeds (one seed: no interval)"
    small = min(n for n in ns if n > 1)
    if small < _stats.SMALL_SAMPLE:
        return (f"n = {small} seed{'s' if small != 1 else ''}, fewer than {_stats.SMALL_SAMPLE}:\n"
                f"no interval drawn; dots: each seed")
    names = {"t": "t-interval", "bootstrap": "percentile bootstrap"}
    text = f"bars = {level:.0%} CI of the mean\n({', '.join(names[m] for m in methods)})"
    if any(iv.clipped for iv in intervals) and bounds is not None:
        text += f"\nclipped to [{bounds[0]:g}, {bounds[1]:g}]"
    return text


def dodge(k: int, count: int, periods) -> float:
    """The x offset of series ``k`` of ``count``, so that their error bars and dots at the
    same period stand side by side instead of on top of each other."""
    periods = np.asarray(periods, dtype=float)
    step = float(np.min(np.diff(np.unique(periods)))) if np.unique(periods).size > 1 else 1.0
    width = 0.4 * step  # the series share 40% of the gap between two periods
    return 0.0 if count <= 1 else (k - (count - 1) / 2) * width / (count - 1)


def plot_share_vs_period(
    curves,
    path,
    title: str = "Share of memory from other robots vs sharing period",
    ylabel: str = "share % (memory from other robots)",
    xlabel: str = "sharing period (rounds between broadcasts)",
    level: float = 0.95,
    method: str = "auto",
    bounds=_stats.SHARE_BOUNDS,
    rng=None,
) -> str:
    """Figure 5: mean share % over seeds against period, with its interval.

    ``curves`` maps a label (e.g. ``"2 robots"``) to ``(periods, share)``
    with periods of shape [P] and share of shape [n_seeds, P] (a 1-D share
    of length P counts as one seed).  Points are sorted by period.  From
    :data:`team.experiments.stats.SMALL_SAMPLE` seeds on, error bars at the points
    show the ``level`` interval of the mean over seeds of
    :func:`team.experiments.stats.bounded_mean_ci` with ``method`` ("auto":
    t-interval clipped to ``bounds`` under 5 seeds, percentile bootstrap from 5 on;
    "t"; "bootstrap") and ``bounds`` (default [0, 100]: a share), the series side by
    side (:func:`dodge`) so that no bar hides another or a line; with fewer seeds no
    interval is drawn (so few seeds give none worth drawing), but each seed's value as a
    dot; one seed, the mean alone.  ``rng`` (Generator or int) feeds the bootstrap; by
    default a fixed SeedSequence, so the figure is reproducible.  The legend says which
    it is.
    """
    if not curves:
        raise ValueError("curves is empty")
    gen = _plot_rng() if rng is None else _stats.as_generator(rng)
    prepared = []
    for label, value in curves.items():
        try:
            periods, share = value
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"curves[{label!r}] must be a (periods, share) pair"
            ) from exc
        periods = np.asarray(periods, dtype=float)
        share = np.asarray(share, dtype=float)
        if share.ndim == 1:
            share = share[None, :]
        if periods.ndim != 1 or periods.size == 0:
            raise ValueError(f"curves[{label!r}]: periods must be non-empty 1-D")
        if share.ndim != 2 or share.shape[1] != periods.size or share.shape[0] < 1:
            raise ValueError(
                f"curves[{label!r}]: share must have shape [n_seeds, "
                f"{periods.size}]; got {share.shape}"
            )
        order = np.argsort(periods, kind="stable")
        periods, share = periods[order], share[:, order]
        intervals = share_band(share, level=level, method=method, bounds=bounds, rng=gen)
        prepared.append((str(label), periods, share, intervals))

    fig, ax = pyplot().subplots(figsize=(7.5, 4.8))
    every = []
    for k, (label, periods, share, ivs) in enumerate(prepared):
        n_seeds = share.shape[0]
        x = periods + dodge(k, len(prepared), periods)
        mean = np.array([iv.mean for iv in ivs])
        line, = ax.plot(x, mean, marker="o", lw=1.8,
                        label=f"{label} (n={n_seeds} seed{'s' if n_seeds != 1 else ''})")
        if n_seeds >= _stats.SMALL_SAMPLE:
            every += ivs
            ax.errorbar(x, mean, yerr=[mean - [iv.lo for iv in ivs], [iv.hi for iv in ivs] - mean], fmt="none",
                        ecolor=line.get_color(), elinewidth=1.1, capsize=3, alpha=0.85)
        elif n_seeds > 1:
            every += ivs
            ax.plot(np.tile(x, n_seeds), share.ravel(), ls="none", marker=".", ms=5, color=line.get_color(),
                    alpha=0.55)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if bounds is not None:
        # the axis no further than just past the scale (markers at 0 stay whole)
        lo, hi = ax.get_ylim()
        pad = 0.02 * (bounds[1] - bounds[0])
        ax.set_ylim(max(lo, bounds[0] - pad), min(hi, bounds[1] + pad))
    legend_title = ("mean over seeds\n" + band_label(every, level, bounds)) if every else "mean over seeds"
    # beside the axes, so that it hides no mark
    ax.legend(title=legend_title, fontsize="small", title_fontsize="small",
              loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return save_atomic(fig, path)


def plot_fits(x, y_mean, fits, path, title: str = "Fitted curves: share % vs sharing period",
              xlabel: str = "sharing period (rounds between broadcasts)",
              ylabel: str = "share % (memory from other robots)",
              yerr=None, samples=None) -> str:
    """Data points plus every fitted curve; legend ranked by R^2.

    ``fits`` is the dict returned by :func:`team.fits.fit_curves` for (x,
    y_mean).  Optional ``yerr`` (scalar, [N] or [2, N]) draws error bars;
    optional ``samples`` [n, N] draws each sample's value as a dot (where too few
    samples give no interval worth drawing).
    The legend lists rank, model, R^2 and the fitted formula.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y_mean, dtype=float)
    if x.ndim != 1 or x.shape != y.shape or x.size == 0:
        raise ValueError(
            f"x and y_mean must be non-empty 1-D of equal length; got "
            f"{x.shape} and {y.shape}"
        )
    if not fits:
        raise ValueError("fits is empty")
    ranked = _fits.rank_fits(fits)

    lo, hi = float(np.min(x)), float(np.max(x))
    grid = np.linspace(lo, hi, 300) if hi > lo else np.array([lo])
    fig, ax = pyplot().subplots(figsize=(7.5, 5.2))
    if samples is not None:
        samples = np.atleast_2d(np.asarray(samples, dtype=float))
        ax.plot(np.tile(x, samples.shape[0]), samples.ravel(), ls="none", marker=".", ms=5, color="0.45",
                label=f"each of the {samples.shape[0]} seeds", zorder=4)
    if yerr is not None:
        ax.errorbar(x, y, yerr=yerr, fmt="o", color="black", ms=5,
                    capsize=3, label="data (mean over seeds)", zorder=5)
    else:
        ax.plot(x, y, "o", color="black", ms=5, label="data (mean over seeds)",
                zorder=5)
    styles = ["-", "--", "-.", ":", (0, (5, 1))]
    for i, name in enumerate(ranked):
        res = fits[name]
        with np.errstate(all="ignore"):
            yy = _fits.predict(name, res["params"], grid)
        r2 = res["r2"]
        r2_txt = "nan" if not np.isfinite(r2) else f"{r2:.3f}"
        k = _fits.MODELS.index(name) if name in _fits.MODELS else i
        # colour and line style fixed per model, so figures are comparable
        ax.plot(grid, yy, ls=styles[k % len(styles)], color=f"C{k % 10}", lw=1.6,
                label=f"{i + 1}. {name}  R\u00b2={r2_txt}:  {res.get('formula', '')}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    # keep the data in view even if an extrapolating fit runs away
    shown = y if samples is None else np.concatenate([y, samples.ravel()])
    span = float(np.ptp(shown)) or max(1.0, abs(float(np.mean(shown))))
    ax.set_ylim(float(np.min(shown)) - 0.35 * span, float(np.max(shown)) + 0.35 * span)
    handles, labels = ax.get_legend_handles_labels()
    data_first = sorted(range(len(labels)),
                        key=lambda i: not labels[i].startswith(("data", "each of")))
    ax.legend([handles[i] for i in data_first], [labels[i] for i in data_first],
              loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=1,
              fontsize="small", title="ranked by R\u00b2",
              title_fontsize="small", frameon=False)
    return save_atomic(fig, path)


def plot_series(series, path, xlabel: str, ylabel: str, title: str) -> str:
    """Several named lines.

    ``series`` maps a name to either ``y`` (x = 0..len-1) or ``(x, y)``.
    With more than 8 lines the legend goes outside the axes on the right.
    """
    if not series:
        raise ValueError("series is empty")
    fig, ax = pyplot().subplots(figsize=(7.5, 4.5))
    for name, value in series.items():
        if isinstance(value, tuple) and len(value) == 2:
            xv = np.asarray(value[0], dtype=float)
            yv = np.asarray(value[1], dtype=float)
        else:
            yv = np.asarray(value, dtype=float)
            xv = np.arange(yv.size, dtype=float)
        if yv.ndim != 1 or xv.shape != yv.shape:
            raise ValueError(
                f"series[{name!r}]: x and y must be 1-D of equal length; got "
                f"{xv.shape} and {yv.shape}"
            )
        ax.plot(xv, yv, lw=1.5, marker="." if yv.size <= 60 else None,
                label=str(name))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if len(series) > 8:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  fontsize="small", frameon=False)
    else:
        ax.legend(loc="best", fontsize="small")
    return save_atomic(fig, path)
