"""Figures for the sharing experiments (headless, Agg backend).

* :func:`plot_share_vs_period` -- the paper's Figure 5: share % against
  sharing period, one line per team size (mean over seeds, markers) with a
  t-based confidence band (:func:`team.stats.mean_ci`) when there is more
  than one seed.
* :func:`plot_fits` -- data points plus each fitted curve from
  :func:`team.fits.fit_curves`, legend ranked by R^2.
* :func:`plot_series` -- generic multi-line plot (e.g. node count or share %
  over rounds per robot).

Every function writes its PNG atomically (temporary ``.png`` file in the
target directory, then ``os.replace``), creates the parent directory if
needed, and returns the path it wrote.
"""

from __future__ import annotations

import os
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from team import fits as _fits  # noqa: E402
from team import stats as _stats  # noqa: E402

__all__ = ["plot_share_vs_period", "plot_fits", "plot_series", "save_atomic"]

_DPI = 120


def _current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def save_atomic(fig, path) -> str:
    """Save ``fig`` as PNG to ``path`` atomically and close it; return path."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        dir=directory, prefix="." + os.path.basename(path) + ".", suffix=".png"
    )
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format="png", dpi=_DPI, bbox_inches="tight")
        # mkstemp creates the file 0600; give it the usual umask-based mode
        os.chmod(tmp, 0o666 & ~_current_umask())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    finally:
        plt.close(fig)
    return path


def plot_share_vs_period(
    curves,
    path,
    title: str = "Share of memory from other robots vs sharing period",
    ylabel: str = "share % (memory from other robots)",
    xlabel: str = "sharing period (rounds between broadcasts)",
    level: float = 0.95,
) -> str:
    """Figure 5: mean share % over seeds against period, with CI bands.

    ``curves`` maps a label (e.g. ``"2 robots"``) to ``(periods, share)``
    with periods of shape [P] and share of shape [n_seeds, P] (a 1-D share
    of length P counts as one seed).  Points are sorted by period.  The band
    is the ``level`` t-interval of the mean over seeds; no band for one seed.
    """
    if not curves:
        raise ValueError("curves is empty")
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
        stats = np.array([_stats.mean_ci(share[:, j], level)
                          for j in range(periods.size)])
        prepared.append((str(label), periods, share.shape[0], stats))

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    any_band = False
    for label, periods, n_seeds, st in prepared:
        line, = ax.plot(periods, st[:, 0], marker="o", lw=1.8,
                        label=f"{label} (n={n_seeds} seed{'s' if n_seeds != 1 else ''})")
        if n_seeds > 1:
            any_band = True
            ax.fill_between(periods, st[:, 1], st[:, 2],
                            color=line.get_color(), alpha=0.18, lw=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    legend_title = (f"mean over seeds; band = {level:.0%} t-CI"
                    if any_band else "mean over seeds")
    ax.legend(title=legend_title, fontsize="small", title_fontsize="small",
              loc="best")
    return save_atomic(fig, path)


def plot_fits(x, y_mean, fits, path, title: str = "Fitted curves: share % vs sharing period",
              xlabel: str = "sharing period (rounds between broadcasts)",
              ylabel: str = "share % (memory from other robots)",
              yerr=None) -> str:
    """Data points plus every fitted curve; legend ranked by R^2.

    ``fits`` is the dict returned by :func:`team.fits.fit_curves` for (x,
    y_mean).  Optional ``yerr`` (scalar, [N] or [2, N]) draws error bars.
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
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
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
    span = float(np.ptp(y)) or max(1.0, abs(float(np.mean(y))))
    ax.set_ylim(float(np.min(y)) - 0.35 * span, float(np.max(y)) + 0.35 * span)
    handles, labels = ax.get_legend_handles_labels()
    data_first = sorted(range(len(labels)),
                        key=lambda i: not labels[i].startswith("data"))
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
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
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
