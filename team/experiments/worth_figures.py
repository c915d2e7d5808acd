"""The figures of the report's 'what sharing is worth' sections (headless, Agg backend):
the query measures against period beside their baselines, the recognition matrix, the
retention curves after a death, and Figure 5 on one-pass recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from team.experiments.plots import plot_share_vs_period, plt, save_atomic
from team.experiments.sweep import curves

_ROWS = (("unseen", "ns_unseen", None, "recognition of\nteammates' areas (%)"),
         ("team", "ns_team", "central", "team recognition (%)"),
         ("expert", "ns_expert", None, "expert rate (%)"))


def _band(ax, cell_set, colour, label, style="-"):
    periods = cell_set["periods"]
    cells = cell_set["cells"]
    mean = [c["mean"] for c in cells]
    ax.plot(periods, mean, style, marker="o", ms=3, color=colour, label=label)
    if cells and cells[0]["n"] > 1:
        ax.fill_between(periods, [c["lo"] for c in cells], [c["hi"] for c in cells], color=colour, alpha=0.15, lw=0)


def plot_worth(nb: dict, path: Path) -> str:
    sizes = list(nb["curves"]["unseen"])
    fig, axes = plt.subplots(len(_ROWS), len(sizes), figsize=(3.2 * len(sizes), 2.6 * len(_ROWS)), sharex=True,
                             sharey="row", squeeze=False)
    for col, n in enumerate(sizes):
        for row, (key, ns, central, ylabel) in enumerate(_ROWS):
            ax = axes[row][col]
            _band(ax, nb["curves"][key][n], "C0", "sharing")
            _band(ax, nb["curves"][ns][n], "C1", "no sharing", "--")
            if central and n in nb["curves"][central]:
                _band(ax, nb["curves"][central][n], "C2", "central memory", "-.")
            if key == "team":
                ax.axhline(nb["bound"][n]["recognition"], color="black", lw=1, ls=":", label="raw-frame bound")
            ax.set_ylim(-3, 103)
            ax.grid(True, alpha=0.3)
            if row == 0:
                ax.set_title(f"team of {n}")
            if col == 0:
                ax.set_ylabel(ylabel)
            if row == len(_ROWS) - 1:
                ax.set_xlabel("sharing period")
    handles, labels = [], []
    for ax in axes[1]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    samples = nb["seeds"] * nb["datasets"]
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False,
               title=f"mean over n = {samples} samples ({nb['seeds']} seeds x {nb['datasets']} datasets); "
                     f"bands: {nb['level']:.0%} CI of the mean")
    fig.suptitle("Held-out queries against sharing period")
    fig.tight_layout(rect=(0, 0.08, 1, 0.97))
    return save_atomic(fig, path)


def plot_matrix(matrix: dict, path: Path) -> str:
    periods = matrix["periods"]
    fig, axes = plt.subplots(1, len(periods), figsize=(3.6 * len(periods), 3.4), squeeze=False)
    image = None
    for ax, p in zip(axes[0], periods):
        m = matrix["by_period"][p]
        values = np.asarray(m["mean"])
        image = ax.imshow(values, vmin=0, vmax=100, cmap="viridis")
        ax.set_xticks(range(len(m["areas"])), [a.replace("_", "\n") for a in m["areas"]], fontsize=7)
        ax.set_yticks(range(len(m["robots"])), m["robots"], fontsize=7)
        for i in range(values.shape[0]):
            for j in range(values.shape[1]):
                ax.text(j, i, f"{values[i, j]:.0f}", ha="center", va="center", fontsize=7,
                        color="white" if values[i, j] < 50 else "black")
        ax.set_title(f"period {p}", fontsize=9)
        ax.set_xlabel("area of the query", fontsize=8)
    axes[0][0].set_ylabel("robot asked")
    fig.colorbar(image, ax=list(axes[0]), shrink=0.8, label="recognised (%)")
    fig.suptitle(f"Recognition matrix, team of {matrix['team_size']}, with sharing")
    return save_atomic(fig, path)


def plot_retention(deaths: list, path: Path) -> str:
    sizes = sorted({r["team_size"] for r in deaths})
    fig, axes = plt.subplots(2, len(sizes), figsize=(4.2 * len(sizes), 6), sharex=True, squeeze=False)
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
