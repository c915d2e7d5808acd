"""The figures of the report's 'what sharing is worth' sections (headless, Agg backend):
the query measures against period beside their baselines, the recognition matrix, the
retention curves after a death, and Figure 5 on one-pass recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from team.experiments.plots import dodge, plot_share_vs_period, pyplot, save_atomic
from team.experiments.sweep import curves
from team.experiments.wording import MIN_SAMPLES

# Rows of worth_vs_period.png: the measure with sharing, without, the central memory's,
# the equal-budget baseline's, the raw-frame bound's key, and the axis label.
_ROWS = (("unseen", "ns_unseen", None, None, None, "recognition of\nteammates' areas (%)"),
         ("team", "ns_team", "central", "equal", "recognition", "team recognition (%)"),
         ("team_place", "ns_team_place", "central_place", "equal_place", "place_recall",
          "team place recall@1 (%)"),
         ("expert", "ns_expert", None, None, None, "expert rate (%)"))


def _series(ax, cell_set, colour, label, k, count, style="-") -> list:
    """One measure against period: the mean with, from the minimum of samples on, error
    bars of its interval; below it, each sample's value as a dot. Series ``k`` of
    ``count`` is shifted a little along x (:func:`team.experiments.plots.dodge`), so that
    no bar or dot hides another. Returns the y values drawn (for the axis range)."""
    periods = np.asarray(cell_set["periods"], dtype=float)
    cells = cell_set["cells"]
    x = periods + dodge(k, count, periods)
    mean = np.array([c["mean"] for c in cells])
    ax.plot(x, mean, style, marker="o", ms=3, color=colour, label=label)
    shown = list(mean)
    n = cells[0]["n"] if cells else 0
    if n >= MIN_SAMPLES:
        lo, hi = np.array([c["lo"] for c in cells]), np.array([c["hi"] for c in cells])
        ax.errorbar(x, mean, yerr=[mean - lo, hi - mean], fmt="none", ecolor=colour, elinewidth=1.0, capsize=2,
                    alpha=0.8)
        shown += list(lo) + list(hi)
    elif n > 1 and cell_set.get("values"):
        values = np.asarray(cell_set["values"], dtype=float)  # [P, samples]
        ax.plot(np.repeat(x, values.shape[1]), values.ravel(), ls="none", marker=".", ms=4, color=colour, alpha=0.5)
        shown += list(values.ravel())
    return shown


def plot_worth(nb: dict, path: Path) -> str:
    sizes = list(nb["curves"]["unseen"])
    samples = nb.get("samples", nb["seeds"] * nb["datasets"])
    fig, axes = pyplot().subplots(len(_ROWS), len(sizes), figsize=(3.2 * len(sizes), 2.5 * len(_ROWS)), sharex=True,
                             sharey="row", squeeze=False)
    # The baselines' budgets in the legend (section 9's table has them by team size).
    budget = next(iter(nb.get("budgets", {}).values()), {})
    central_label = (f"central memory (one, at most {budget['central_limit']} nodes)" if budget.get("central_limit")
                     else "central memory")
    equal_label = (f"equal-budget baseline ({budget['equal_model']})" if budget.get("equal_model")
                   else "equal-budget baseline")
    for row, (key, ns, central, equal, bound, ylabel) in enumerate(_ROWS):
        shown = []
        for col, n in enumerate(sizes):
            ax = axes[row][col]
            series = [(key, "C0", "sharing", "-"), (ns, "C1", "no sharing", "--"),
                      (central, "C2", central_label, "-."), (equal, "C4", equal_label, ":")]
            series = [s_ for s_ in series if s_[0] and n in nb["curves"].get(s_[0], {})]
            for k, (measure, colour, label, style) in enumerate(series):
                shown += _series(ax, nb["curves"][measure][n], colour, label, k, len(series), style)
            if bound and n in nb["bound"] and np.isfinite(nb["bound"][n][bound]):
                ax.axhline(nb["bound"][n][bound], color="black", lw=1, ls=":",
                           label="raw-frame bound (every training frame)")
                shown.append(nb["bound"][n][bound])
            ax.grid(True, alpha=0.3)
            if row == 0:
                ax.set_title(f"team of {n}")
            if col == 0:
                ax.set_ylabel(ylabel)
            if row == len(_ROWS) - 1:
                ax.set_xlabel("sharing period")
        # Each row's axis spans its own numbers (within the 0-100 scale), so lines close
        # together stay apart.
        finite = [v for v in shown if np.isfinite(v)]
        if finite:
            lo, hi = min(finite), max(finite)
            pad = max(2.0, 0.08 * (hi - lo))
            axes[row][0].set_ylim(max(-3.0, lo - pad), min(103.0, hi + pad))
    handles, labels = [], []
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    marks = ("bars: 95% CI of the mean" if samples >= MIN_SAMPLES else
             f"fewer than {MIN_SAMPLES} samples: no interval drawn; dots: each sample")
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False,
               title=f"mean over n = {samples} samples ({nb['seeds']} seeds x {nb['datasets']} "
                     f"dataset{'s' if nb['datasets'] != 1 else ''}); {marks}")
    fig.suptitle("Held-out queries against sharing period")
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    return save_atomic(fig, path)


def plot_matrix(matrix: dict, path: Path) -> str:
    periods = matrix["periods"]
    fig, axes = pyplot().subplots(1, len(periods), figsize=(3.9 * len(periods), 4.2), squeeze=False, sharey=True)
    fig.subplots_adjust(left=0.07, right=0.86, top=0.84, bottom=0.24, wspace=0.08)
    image = None
    for col, (ax, p) in enumerate(zip(axes[0], periods)):
        m = matrix["by_period"][p]
        values = np.asarray(m["mean"])
        image = ax.imshow(values, vmin=0, vmax=100, cmap="viridis")
        # Area names upright, so that long ones ("passageway", "corridor b") do not run into
        # each other; the robots named once, on the left panel.
        ax.set_xticks(range(len(m["areas"])), [a.replace("_", " ") for a in m["areas"]], fontsize=7, rotation=90)
        ax.set_yticks(range(len(m["robots"])), m["robots"], fontsize=7)
        ax.tick_params(axis="y", labelleft=col == 0)
        for i in range(values.shape[0]):
            for j in range(values.shape[1]):
                ax.text(j, i, f"{values[i, j]:.0f}", ha="center", va="center", fontsize=7,
                        color="white" if values[i, j] < 50 else "black")
        ax.set_title(f"period {p}", fontsize=9, pad=8)
        ax.set_xlabel("area of the query", fontsize=8)
    axes[0][0].set_ylabel("robot asked")
    fig.colorbar(image, cax=fig.add_axes((0.89, 0.24, 0.015, 0.6)), label="recognised (%)")
    fig.suptitle(f"Recognition matrix, team of {matrix['team_size']}, with sharing", y=0.98)
    return save_atomic(fig, path)


def plot_retention(deaths: list, path: Path) -> str:
    sizes = sorted({r["team_size"] for r in deaths})
    fig, axes = pyplot().subplots(2, len(sizes), figsize=(4.2 * len(sizes), 6), sharex=True, squeeze=False)
    for col, n in enumerate(sizes):
        rows = [r for r in deaths if r["team_size"] == n]
        for k, r in enumerate(rows):
            colour = f"C{k}"
            axes[0][col].plot(r["rounds_after"], r["survivors"], color=colour, label=f"period {r['period']}")
            axes[0][col].axhline(r["own_at_death"], color=colour, ls=":", lw=1)
            axes[1][col].plot(r["rounds_after"], r["survivors_rms"], color=colour, label=f"period {r['period']}")
            axes[1][col].axhline(r["own_rms_at_death"], color=colour, ls=":", lw=1)
        axes[0][col].set_title(f"team of {n}: {rows[0]['robot']} ({rows[0]['area']}) dies")
        axes[0][col].set_ylim(-3, 103)
        axes[1][col].set_xlabel("rounds after the death")
        for ax in axes[:, col]:
            ax.grid(True, alpha=0.3)
        axes[0][col].legend(fontsize="small", title="dotted: the dead robot\nat its death", title_fontsize="small")
    axes[0][0].set_ylabel("survivors' recognition\nof its area (%)")
    axes[1][0].set_ylabel("survivors' RMS distance\nto its area's queries")
    fig.suptitle(f"Retention after a death (mean over {deaths[0]['samples']} samples)")
    fig.tight_layout()
    return save_atomic(fig, path)


def draw_worth(out: Path, nb: dict, results: dict, runs: dict, rng) -> list[str]:
    """Draw every figure of the sections; returns their file names."""
    out = Path(out)
    names = ["worth_vs_period.png", "recognition_matrix.png"]
    plot_worth(nb, out / names[0])
    plot_matrix(nb["matrix"], out / names[1])
    if nb["deaths"]:
        plot_retention(nb["deaths"], out / "retention.png")
        names.append("retention.png")
    if runs["one_pass"]:
        samples = nb["seeds"] * nb["datasets"]
        plot_share_vs_period({f"{n} robots": c for n, c in curves(results, runs["one_pass"]).items()},
                             out / "figure5_one_pass.png",
                             title=f"Share % vs sharing period on one-pass recordings (the route driven once)\n"
                                   f"mean of n = {samples} samples (seeds x datasets)",
                             ylabel="share % (nodes not from own camera)", rng=rng)
        names.append("figure5_one_pass.png")
    return names
