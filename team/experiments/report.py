"""Figures, fits and ``report.md`` of a reproduction: our numbers beside the paper's.

Three steps, so that the words can be checked without running robots, each in its module:

- :func:`report_numbers` (:mod:`team.experiments.report_numbers`) computes every number of
  the report from the run results (and, where a number needs them, the run directories)
  into a plain dict: trends, team-size effect, share measures, fits, flows of foreign
  nodes, agreement of provenance and appearance, the blind robot, fill rounds, the GNG
  parameters of the runs' own config.
- :func:`render_report` (:mod:`team.experiments.report_sections`) turns that dict into
  markdown. It is pure: every sentence that states a direction or a comparison is chosen
  by the numbers (the rules of :mod:`team.experiments.wording`), every parameter it quotes
  is read from the dict, and an explanation (a mechanism) is given only when the numbers
  go its way.
- :func:`write_report` (here) draws the figures and writes ``report.md``, ``summary.json``
  (the numbers, :func:`jsonable`) and ``fits.json``.

Every public name of the three is importable from here. Nothing is tuned and no number is
written by hand except the paper's own, quoted for comparison.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.files import copy_file, write_json, write_text
from memory import NOISE_SOURCE
from team.experiments.figures import sharing_picture
from team.experiments.plots import plot_fits, plot_share_vs_period
from team.experiments.stats import SHARE_BOUNDS, Interval, bounded_mean_ci
from team.experiments.sweep import curves
from team.experiments.report_numbers import (FRITZKE_ALPHA, MEMORY_FIGURES, MIXED_BELOW, PAPER_GNG, PAPER_LOG_R2,
                                             PAPER_LOG_R2_OVER, PAPER_RANKING, blind_numbers, disagreement_analysis,
                                             fill_round, fit_numbers, fit_sets, fit_spread, flow_difference,
                                             mechanism_numbers, memory_line, paired, report_numbers, report_rngs,
                                             sample_curves, sample_of, study_rows, team_size_numbers, trend_rows)
from team.experiments.report_sections import render_report
from team.experiments.wording import BOOTSTRAP, LEVEL, MIN_SAMPLES, band_title, enough, plural


# ------------------------------------------------------------------ figures and files


def figure4(run_dir: Path, path: Path) -> dict:
    """Keyframe sharing as the paper's Figure 4: an original keyframe, its relay by another
    robot, and a relay of the relay, drawn to ``path``; returns their rounds, provenance and
    distances to the original ({"relayed": False} when nothing was relayed)."""
    with np.load(run_dir / "messages.npz", allow_pickle=False) as z:
        sender, rnd, image, prov = z["sender"], z["round"], z["image"], z["provenance"]
        sources = [str(s) for s in z["sources"]]
    dominant = np.array([sources[k] for k in np.argmax(prov, axis=1)]) if len(prov) else np.array([])
    # A relay: a keyframe whose dominant source is not its sender. Prefer robot 3 relaying
    # robot 1 (the paper's Figure 4 has robots 1 and 2 sharing with robot 3), late in the run.
    relays = np.flatnonzero((dominant != sender) & (dominant != NOISE_SOURCE)) if len(prov) else []
    if not len(relays):
        return {"relayed": False}
    preferred = [k for k in relays if sender[k] == "robot3" and dominant[k] == "robot1" and rnd[k] >= rnd.max() * 0.3]
    relay = preferred[0] if preferred else relays[0]
    origin, relayer = str(dominant[relay]), str(sender[relay])
    originals = np.flatnonzero((sender == origin) & (rnd < rnd[relay]))
    if not len(originals):
        originals = np.flatnonzero(sender == origin)
    orig = originals[np.argmin(np.sum((image[originals] - image[relay]) ** 2, axis=1))]
    o, r_ = sources.index(origin), sources.index(relayer)
    rows = [(f"{origin} r{rnd[orig]}", image[orig], dict(zip(sources, prov[orig]))),
            (f"{relayer} r{rnd[relay]}", image[relay], dict(zip(sources, prov[relay])))]
    out = {"relayed": True, "origin": origin, "relayer": relayer, "origin_round": int(rnd[orig]),
           "origin_weight": float(prov[orig][o]), "relay_round": int(rnd[relay]),
           "relay_rms": float(np.sqrt(np.mean((image[relay] - image[orig]) ** 2))),
           "relay_origin_weight": float(prov[relay][o]), "relay_relayer_weight": float(prov[relay][r_]),
           "next": None}
    later = np.flatnonzero((sender != origin) & (sender != relayer) & (dominant == origin) & (rnd > rnd[relay]))
    if len(later):
        nxt = later[np.argmin(np.sum((image[later] - image[relay]) ** 2, axis=1))]
        rows.append((f"{sender[nxt]} r{rnd[nxt]}", image[nxt], dict(zip(sources, prov[nxt]))))
        out["next"] = {"sender": str(sender[nxt]), "round": int(rnd[nxt]),
                       "rms": float(np.sqrt(np.mean((image[nxt] - image[orig]) ** 2)))}
    sharing_picture(rows, path, "Keyframe sharing (cf. paper Fig. 4): original, relay, relay of the relay")
    return out



def jsonable(x):
    """The numbers' dict as JSON values: intervals as dicts, arrays as lists, NaN as null."""
    if isinstance(x, Interval):
        return jsonable(x.to_dict())
    if isinstance(x, dict):
        return {(k if isinstance(k, (str, int, float, bool)) or k is None else str(k)): jsonable(v)
                for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    return x



def write_figures(out: Path, results, grid, fine, numbers, rng) -> dict:
    """Figure 5 (share %), its late-window and teammate-% versions, the fine sweep with its
    fits; returns the fits (for fits.json)."""
    rounds, seeds = numbers["setup"]["rounds"], numbers["setup"]["seeds"]
    late = numbers["setup"]["late_fraction"]
    band = f"mean of n = {seeds} seed{'s' if seeds != 1 else ''}"  # the legend says which band
    plot_share_vs_period({f"{n} robots": c for n, c in curves(results, grid).items()}, out / "figure5.png",
                         title=f"Share % (paper's formula: nodes not from own camera, start noise included)\n"
                               f"vs sharing period, final snapshot at round {rounds}; {band}",
                         ylabel="share % (nodes not from own camera)", rng=rng)
    plot_share_vs_period({f"{n} robots": c for n, c in curves(results, grid, key="team_share_percent_late").items()},
                         out / "figure5_late.png",
                         title=f"Share % (paper's formula), mean over the last {late:.0%} of rounds,\n"
                               f"vs sharing period; {band}",
                         ylabel="share % (nodes not from own camera)", rng=rng)
    plot_share_vs_period({f"{n} robots": c for n, c in curves(results, grid, key="team_teammate_percent").items()},
                         out / "figure5_teammates.png",
                         title=f"Teammate % (nodes whose largest provenance component is a teammate)\n"
                               f"vs sharing period, final snapshot at round {rounds}; {band}",
                         ylabel="teammate % (nodes from teammates)", rng=rng)
    fits, fitted = fit_sets(results, grid, fine)
    n, x, share = fitted["fine_sweep"]
    ivs = [bounded_mean_ci(share[:, k], level=LEVEL, bounds=SHARE_BOUNDS, rng=rng, n_boot=BOOTSTRAP)
           for k in range(share.shape[1])]
    # Error bars from the minimum of samples on; below it each seed's value as a dot.
    yerr = (np.array([[iv.mean - iv.lo for iv in ivs], [iv.hi - iv.mean for iv in ivs]])
            if enough(share.shape[0]) else None)
    marks = (f"bars: {band_title(share.shape[0]).removeprefix('band: ')}" if yerr is not None else
             f"dots: each seed (n = {share.shape[0]}, fewer than {MIN_SAMPLES}: no interval)")
    plot_fits(x, share.mean(axis=0), fits["fine_sweep"], out / "fine_sweep.png",
              title=f"Fine sweep: team of {n}, share % (paper's formula) vs period\n"
                    f"mean of {plural(share.shape[0], 'seed')}; {marks}",
              ylabel="share % (nodes not from own camera)", yerr=yerr,
              samples=share if yerr is None and share.shape[0] > 1 else None)
    return fits


def write_report(out: Path, ds, scale, results, grid, fine, showcase, blind, study, timings, name="reproduce",
                 worth=None, worth_markdown=None, datasets: int = 1):
    """Figures, ``fits.json``, ``summary.json`` (the report's numbers) and ``report.md``.

    ``scale`` is not read: every setting the report quotes comes from the run specs and
    the runs' own config (kept in the signature for :func:`team.experiments.reproduce`)."""
    out = Path(out)
    rng_numbers, rng_figures = report_rngs()
    numbers = report_numbers(results, ds, grid, fine, showcase, blind, study, runs=out / "runs", rng=rng_numbers,
                             timings=timings, name=name, datasets=datasets)
    numbers["worth"] = worth
    numbers["worth_markdown"] = list(worth_markdown or [])
    fits = write_figures(out, results, grid, fine, numbers, rng_figures)
    # fits.json maps each curve set to its models, each with params and r2 (the contract);
    # the rankings and the method go to summary.json and the report.
    write_json(out / "fits.json", {nm: {m: {"params": v["params"], "r2": v["r2"], "formula": v["formula"]}
                                        for m, v in f.items()} for nm, f in fits.items()})

    # Figures of a few memories (Figure 1 style), the blind robot (Figure 3) and Figure 4.
    fig_dir = out / "runs" / showcase[0].name
    blind_dir = out / "runs" / showcase[1].name
    for r in numbers["showcase"]["robots"]:
        copy_file(fig_dir / f"robot{r}_memory.png", out / f"memory_robot{r}.png")
    copy_file(blind_dir / f"robot{numbers['blind']['blind_id']}_memory.png", out / "memory_blind_robot.png")
    copy_file(blind_dir / "share_over_rounds.png", out / "blind_share_over_rounds.png")
    copy_file(fig_dir / "share_over_rounds.png", out / numbers["showcase"]["share_figure"])
    numbers["figure4"] = figure4(fig_dir, out / "figure4_sharing.png")

    write_text(out / "report.md", render_report(numbers))
    write_json(out / "summary.json", jsonable(numbers))
    return numbers


__all__ = ["PAPER_LOG_R2", "PAPER_LOG_R2_OVER", "PAPER_RANKING", "PAPER_GNG", "FRITZKE_ALPHA", "MIXED_BELOW",
           "MEMORY_FIGURES", "report_rngs", "sample_of", "sample_curves", "paired", "trend_rows", "fit_sets",
           "fit_spread", "fit_numbers", "disagreement_analysis", "study_rows", "mechanism_numbers",
           "flow_difference", "fill_round", "blind_numbers", "team_size_numbers", "memory_line", "report_numbers",
           "render_report", "figure4", "jsonable", "write_figures", "write_report"]
