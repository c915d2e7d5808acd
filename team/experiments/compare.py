"""Which keyframe to share, and with whom: every sharing strategy (:mod:`team.strategies`)
compared at the paper's team sizes and periods (``robot-team strategies``).

Each strategy runs the same grid (team sizes x periods x learning seeds) on every training
dataset, with held-out queries and the no-sharing baseline (:mod:`team.experiments.runner`),
and a robot's death (robot 1 at half the run) in one team size at three periods. Per run
it measures the share and teammate percentages, recognition and place recall@1 of the
areas each robot never saw, the team's place recall beside that of the same robots
never sharing, the expert rate, the bytes each robot sends (digests included), unseen
place recall per kB/s sent, and, after the death, the survivors' recognition of the dead
robot's area. Intervals are over samples: a learning seed on one dataset.

The hypothesis the issue asks to test, not to force: strategies that look at what the
receiver lacks (``targeted``, ``novel``) buy more place recall of unseen areas per byte
than ``random``, without lowering the team's place recall below that of robots that never
share. It is tested cell by cell (team size x period) on paired differences (the same
seed and dataset); the report says how many cells go which way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from team.experiments.plots import pyplot, save_atomic
from team.experiments.report import jsonable
from team.experiments.wording import LEVEL, and_list, fmt
from team.experiments.reproduce import PAPER_PERIODS, PAPER_TEAMS, ensure_training_datasets, training_dirs
from team.experiments.stats import bounded_mean_ci
from team.experiments.study import Plan, Study, run_study
from team.experiments.sweep import RunSpec, SweepError, team_of
from team.experiments.worth import run_measures
from team.strategies import STRATEGIES

BOOTSTRAP = 2000
COMPARE_SEED = 2015  # the comparison's own bootstrap stream: fixed, so the report is reproducible
HYPOTHESIS = ("targeted", "novel")

# Per-run measures: (name in the report, bounded to [0, 100]?)
MEASURES = {
    "share": ("share %", True),
    "teammate": ("teammate %", True),
    "unseen": ("recognition of unseen areas %", True),
    "unseen_place": ("place recall@1 of unseen areas %", True),
    "team_place": ("team place recall@1 %", True),
    "ns_team_place": ("no sharing: team place recall@1 %", True),
    "expert": ("expert rate %", True),
    "kbps": ("kB/s sent per robot", False),
    "messages": ("messages per robot per period", False),
    "place_per_kb": ("unseen place recall per kB/s", False),
}


@dataclass(frozen=True)
class CompareScale:
    strategies: tuple = tuple(STRATEGIES)
    teams: tuple = PAPER_TEAMS
    periods: tuple = PAPER_PERIODS
    seeds: int = 2
    datasets: int = 2
    frames: int = 2500
    dataset_seed: int = 0
    death_team: int = 5
    death_periods: tuple = (5, 25, 55)

    def validate(self) -> None:
        unknown = [s for s in self.strategies if s not in STRATEGIES]
        if unknown or not self.strategies:
            raise SweepError(f"unknown strategy {unknown[0] if unknown else '(none given)'}: --strategies takes "
                             f"some of {', '.join(STRATEGIES)}")
        if len(set(self.strategies)) != len(self.strategies):
            raise SweepError("a strategy is listed twice in --strategies: give each once")
        if "random" not in self.strategies:
            raise SweepError("--strategies must include random: every strategy is compared with it")
        if self.seeds <= 0 or self.datasets <= 0:
            raise SweepError(f"--seeds and --datasets must be positive, got {self.seeds} and {self.datasets}")
        for n in (*self.teams, self.death_team):
            team_of(n)


def plan(scale: CompareScale, out: Path) -> dict:
    rounds = scale.frames
    grid, deaths = [], []
    for d in training_dirs(scale.datasets, scale.dataset_seed):
        k = d["index"]
        queries = str(Path(out) / d["queries"])
        for strategy in scale.strategies:
            tags = {"dataset": k, "strategy": strategy}
            for n in scale.teams:
                for p in scale.periods:
                    for s in range(scale.seeds):
                        grid.append(RunSpec(f"{strategy}_d{k}_n{n}_p{p}_s{s}", team_of(n), p, s, rounds,
                                            queries=queries, strategy=strategy, tags=tags))
            for p in scale.death_periods:
                for s in range(scale.seeds):
                    deaths.append(RunSpec(f"death_{strategy}_d{k}_n{scale.death_team}_p{p}_s{s}",
                                          team_of(scale.death_team), p, s, rounds,
                                          events=((rounds // 2, 1, "kill"),), queries=queries,
                                          query_every=max(1, rounds // 20), strategy=strategy, tags=tags))
    return {"grid": grid, "deaths": deaths}


def strategy_measures(result: dict) -> dict:
    """The per-run measures of :data:`MEASURES`."""
    m = run_measures(result)
    sighted = [r for r in result["robots"] if not r["blind"]]
    bw = [result["bandwidth"]["robots"][r["name"]] for r in sighted]
    kbps = float(np.mean([b["bytes_per_s"] for b in bw])) / 1000.0
    periods = result["rounds"] / result["period"]
    out = {"share": result["team_share_percent"], "teammate": result["team_teammate_percent"],
           "unseen": m["unseen"], "unseen_place": m["unseen_place"], "team_place": m["team_place"],
           "ns_team_place": m["ns_team_place"], "expert": m["expert"], "kbps": kbps,
           "messages": float(np.mean([b["messages"] for b in bw])) / periods,
           "place_per_kb": m["unseen_place"] / kbps if kbps > 0 else float("nan")}
    return out


def sample_interval(values, bounded: bool, rng) -> dict:
    """The mean of a measure over samples with its interval (within [0, 100] when ``bounded``);
    NaN and n = 0 when no sample has it."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"mean": float("nan"), "lo": float("nan"), "hi": float("nan"), "n": 0}
    if bounded:
        v = np.clip(v, 0.0, 100.0)
    iv = bounded_mean_ci(v, level=LEVEL, method="auto", bounds=(0.0, 100.0) if bounded else None, rng=rng,
                         n_boot=BOOTSTRAP)
    return {"mean": iv.mean, "lo": iv.lo, "hi": iv.hi, "n": iv.n}


def compare_numbers(results: dict, runs: dict, scale: CompareScale, rng=None) -> dict:
    """Every number of the comparison: per strategy, team size and period, each measure's
    mean and interval over samples; the paired tests of the hypothesis; retention."""
    rng = np.random.default_rng(np.random.SeedSequence(COMPARE_SEED)) if rng is None else rng
    per = {}  # (strategy, n, p) -> {sample: measures}
    for spec in runs["grid"]:
        key = (spec.strategy, len(spec.team), spec.period)
        per.setdefault(key, {})[(spec.tags["dataset"], spec.seed)] = strategy_measures(results[spec.name])
    cells = []
    for (strategy, n, p), samples in sorted(per.items(), key=lambda kv: (scale.strategies.index(kv[0][0]),
                                                                          kv[0][1], kv[0][2])):
        row = {"strategy": strategy, "team_size": n, "period": p, "samples": len(samples)}
        for key, (_, bounded) in MEASURES.items():
            row[key] = sample_interval([m[key] for m in samples.values()], bounded, rng)
        cells.append(row)

    def paired(a, b, key):
        common = sorted(set(a) & set(b))
        return [a[s][key] - b[s][key] for s in common]

    tests = []
    for strategy in scale.strategies:
        if strategy == "random":
            continue
        counts = {"per_kb": {"higher": 0, "lower": 0, "unclear": 0},
                  "unseen_place": {"higher": 0, "lower": 0, "unclear": 0},
                  "team_vs_alone": {"higher": 0, "lower": 0, "unclear": 0}}
        for n in scale.teams:
            for p in scale.periods:
                mine, base = per[(strategy, n, p)], per[("random", n, p)]
                for name, diffs in (("per_kb", paired(mine, base, "place_per_kb")),
                                    ("unseen_place", paired(mine, base, "unseen_place")),
                                    ("team_vs_alone", [m["team_place"] - m["ns_team_place"]
                                                       for m in mine.values()])):
                    iv = sample_interval(diffs, False, rng)
                    way = "higher" if iv["lo"] > 0 else "lower" if iv["hi"] < 0 else "unclear"
                    counts[name][way] += 1
        tests.append({"strategy": strategy, "cells": len(scale.teams) * len(scale.periods), **counts})

    retention = []
    groups = {}
    for spec in runs["deaths"]:
        d = results[spec.name]["event_measures"]["deaths"][0]
        groups.setdefault((spec.strategy, spec.period), []).append(d)
    for (strategy, p), ds in sorted(groups.items(), key=lambda kv: (scale.strategies.index(kv[0][0]), kv[0][1])):
        retention.append({"strategy": strategy, "period": p, "team_size": scale.death_team, "samples": len(ds),
                          "at_death": sample_interval([100 * d["curve"][0]["survivors_recognition"] for d in ds], True, rng),
                          "at_end": sample_interval([100 * d["curve"][-1]["survivors_recognition"] for d in ds], True, rng),
                          "halved": sum(d["half_life_rounds"] is not None for d in ds)})
    return {"strategies": list(scale.strategies), "teams": list(scale.teams), "periods": list(scale.periods),
            "seeds": scale.seeds, "datasets": scale.datasets, "level": LEVEL, "cells": cells, "tests": tests,
            "retention": retention, "measures": {k: v[0] for k, v in MEASURES.items()}}


# ------------------------------------------------------------------ words


def _overall(nb, strategy, key) -> float:
    vals = [c[key]["mean"] for c in nb["cells"] if c["strategy"] == strategy and np.isfinite(c[key]["mean"])]
    return float(np.mean(vals)) if vals else float("nan")


def render_compare(nb: dict) -> str:
    samples = nb["seeds"] * nb["datasets"]
    L = ["# Sharing strategies compared\n",
         f"Generated by `robot-team strategies` from the runs under `runs/`. Strategies {and_list(nb['strategies'])}; "
         f"teams of {and_list(nb['teams'])}; periods {', '.join(map(str, nb['periods']))}; {nb['seeds']} learning "
         f"seed(s) on each of {nb['datasets']} training dataset(s): n = {samples} samples per cell, "
         f"{nb['level']:.0%} intervals over them (t-intervals under 5 samples, else bootstrap). Queries are held "
         f"out (another seed, the same places); 'unseen' areas are those a robot never patrols; bytes are the "
         f"messages as encoded, digests included. The strategies are described in `team/strategies.py`.\n",
         "![strategies](strategies.png)\n",
         "## Means over every team size and period\n"]
    keys = ["share", "teammate", "unseen", "unseen_place", "team_place", "ns_team_place", "expert", "kbps",
            "messages", "place_per_kb"]
    L.append("| strategy | " + " | ".join(nb["measures"][k] for k in keys) + " |")
    L.append("|---" * (len(keys) + 1) + "|")
    for s in nb["strategies"]:
        L.append(f"| {s} | " + " | ".join(fmt(_overall(nb, s, k), 2 if k in ("kbps", "messages",
                                                                            "place_per_kb") else 1)
                                          for k in keys) + " |")
    L.append("\nEvery cell with its interval is in `strategies_cells.csv`.\n")
    L.append("## The hypothesis\n")
    L.append("Strategies that look at what the receiver lacks (`targeted`, `novel`) buy more place recall of unseen "
             "areas per byte than `random`, without lowering the team's place recall below that of the same robots "
             "never sharing. Tested per cell (team size x period) on the paired difference with `random` (same "
             "seed, same dataset); a cell counts as higher or lower when the interval of the mean difference "
             "excludes 0.\n")
    L.append("| strategy | unseen place recall per kB/s vs random: higher / lower / unclear | unseen place recall vs "
             "random | team place recall vs the robots alone |")
    L.append("|---|---|---|---|")
    for t in nb["tests"]:
        def c(name):
            x = t[name]
            return f"{x['higher']} / {x['lower']} / {x['unclear']}"
        L.append(f"| {t['strategy']} | {c('per_kb')} | {c('unseen_place')} | {c('team_vs_alone')} |")
    L.append("")
    for t in nb["tests"]:
        if t["strategy"] not in HYPOTHESIS:
            continue
        s, cells = t["strategy"], t["cells"]
        pk = t["per_kb"]
        if pk["higher"] > pk["lower"] and pk["higher"] >= cells / 2:
            first = f"`{s}` buys more unseen place recall per kB/s than `random` in {pk['higher']} of {cells} cells"
            holds = True
        elif pk["lower"] > pk["higher"] and pk["lower"] >= cells / 2:
            first = f"`{s}` buys less unseen place recall per kB/s than `random` in {pk['lower']} of {cells} cells"
            holds = False
        else:
            first = (f"`{s}` buys neither clearly more nor less unseen place recall per kB/s than `random` "
                     f"({pk['higher']} cells higher, {pk['lower']} lower, {pk['unclear']} unclear)")
            holds = False
        tv = t["team_vs_alone"]
        second = (f"its team place recall is below that of the robots alone in {tv['lower']} of {cells} cells"
                  if tv["lower"] else "its team place recall is below that of the robots alone in no cell")
        verdict = "the hypothesis holds for it" if holds and not tv["lower"] else "the hypothesis does not hold for it"
        L.append(f"- {first}; {second}: {verdict}.")
        kb_me, kb_rand = _overall(nb, s, "kbps"), _overall(nb, "random", "kbps")
        msg_me, msg_rand = _overall(nb, s, "messages"), _overall(nb, "random", "messages")
        up_me, up_rand = _overall(nb, s, "unseen_place"), _overall(nb, "random", "unseen_place")
        tm_me, tm_rand = _overall(nb, s, "teammate"), _overall(nb, "random", "teammate")
        why = [f"it sends {fmt(msg_me, 2)} messages per robot per period against random's {fmt(msg_rand, 2)} "
               f"({fmt(kb_me, 2)} against {fmt(kb_rand, 2)} kB/s)"]
        why.append(f"its receivers' memories end with {fmt(tm_me)}% teammate nodes against {fmt(tm_rand)}%, and "
                   f"their unseen place recall is {fmt(up_me)}% against {fmt(up_rand)}%")
        L.append(f"  From the memories: {'; '.join(why)}.")
    L.append("")
    if nb["retention"]:
        L.append(f"## Retention after a death (team of {nb['retention'][0]['team_size']}, robot 1 dies half-way)\n")
        L.append("| strategy | period | survivors' recognition of its area at the death | at the end | samples "
                 "whose recognition halved |")
        L.append("|---|---|---|---|---|")
        for r in nb["retention"]:
            L.append(f"| {r['strategy']} | {r['period']} | {fmt(r['at_death']['mean'])} "
                     f"({fmt(r['at_death']['lo'])}-{fmt(r['at_death']['hi'])}) | {fmt(r['at_end']['mean'])} "
                     f"({fmt(r['at_end']['lo'])}-{fmt(r['at_end']['hi'])}) | {r['halved']} of {r['samples']} |")
        L.append("")
    return "\n".join(L) + "\n"


# ------------------------------------------------------------------ files

_PANELS = {"unseen_place": "unseen areas:\nplace recall@1 (%)", "team_place": "team:\nplace recall@1 (%)",
           "kbps": "kB/s sent\nper robot", "place_per_kb": "unseen place recall\nper kB/s"}


def plot_compare(nb: dict, path: Path) -> str:
    teams = nb["teams"]
    fig, axes = pyplot().subplots(len(_PANELS), len(teams), figsize=(3.3 * len(teams), 2.5 * len(_PANELS)),
                             sharex=True, sharey="row", squeeze=False)
    for col, n in enumerate(teams):
        for row, key in enumerate(_PANELS):
            ax = axes[row][col]
            for k, s in enumerate(nb["strategies"]):
                cells = [c for c in nb["cells"] if c["strategy"] == s and c["team_size"] == n]
                ps = [c["period"] for c in cells]
                ax.plot(ps, [c[key]["mean"] for c in cells], marker="o", ms=3, color=f"C{k}", label=s)
                ax.fill_between(ps, [c[key]["lo"] for c in cells], [c[key]["hi"] for c in cells], color=f"C{k}",
                                alpha=0.1, lw=0)
            if key == "team_place":
                cells = [c for c in nb["cells"] if c["strategy"] == "random" and c["team_size"] == n]
                ax.plot([c["period"] for c in cells], [c["ns_team_place"]["mean"] for c in cells], "k:",
                        label="no sharing")
            ax.grid(True, alpha=0.3)
            if row == 0:
                ax.set_title(f"team of {n}")
            if col == 0:
                ax.set_ylabel(_PANELS[key])
            if row == len(_PANELS) - 1:
                ax.set_xlabel("sharing period")
    handles, labels = axes[1][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False,
               title=f"mean over n = {nb['seeds'] * nb['datasets']} samples; bands: {nb['level']:.0%} CI")
    fig.suptitle("Sharing strategies against period")
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    return save_atomic(fig, path)


CELL_COLUMNS = ["strategy", "team_size", "period", "samples"] + [f"{k}_{x}" for k in MEASURES for x in
                                                                 ("mean", "lo", "hi")]


class StrategiesStudy(Study):
    """The strategies study (:class:`team.experiments.study.Study`): the grid and the death
    runs of ``scale`` on its training datasets, recorded in ``--out`` (or reused)."""

    command = "strategies"
    report_name = "strategies_report.md"

    def __init__(self, scale: CompareScale):
        self.scale = scale

    def validate(self) -> None:
        self.scale.validate()

    def plan(self, out: Path, progress: bool) -> Plan:
        scale = self.scale
        runs = plan(scale, out)
        training, _, seconds = ensure_training_datasets(out, scale.datasets, scale.dataset_seed, scale.frames,
                                                        progress)
        return Plan({stage: [(ds, [s for s in runs[stage] if s.tags["dataset"] == k]) for k, ds in training.items()]
                     for stage in ("grid", "deaths")}, timings={"datasets": seconds})

    def numbers(self, out: Path, plan: Plan, results: dict) -> dict:
        return compare_numbers(results, {stage: plan.specs(stage) for stage in plan.stages}, self.scale)

    def figures(self, out: Path, nb: dict) -> list:
        return [plot_compare(nb, out / "strategies.png")]

    def tables(self, nb: dict) -> dict:
        rows = [{"strategy": c["strategy"], "team_size": c["team_size"], "period": c["period"],
                 "samples": c["samples"], **{f"{k}_{x}": f"{c[k][x]:.4f}" for k in MEASURES for x in ("mean", "lo", "hi")}}
                for c in nb["cells"]]
        return {"strategies_cells.csv": (CELL_COLUMNS, rows)}

    def documents(self, nb: dict) -> dict:
        return {"strategies_summary.json": jsonable(nb)}

    def report(self, nb: dict) -> str:
        return render_compare(nb)


def compare_strategies(out: Path, scale: CompareScale, jobs: int = 2, progress: bool = True, engine=None) -> Path:
    """The strategies study into ``out`` (:func:`team.experiments.study.run_study`);
    ``engine``: None for local processes, or a :class:`team.experiments.engine.DaskEngine`."""
    return run_study(StrategiesStudy(scale), out, jobs=jobs, progress=progress, engine=engine)
