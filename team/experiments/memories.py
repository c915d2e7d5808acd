"""``robot-team memories``: one study of what each memory design is worth to the team.

A grid of team runs (the sweep's machinery, resumable, on local processes or a dask
cluster: :func:`team.experiments.engine.run_groups`) over memory models x features x node
budgets x sharing periods, for teams of the given sizes, over learning seeds x datasets,
each run measured on held-out queries. The sharing ``none`` of a cell is the no-sharing
baseline learned in the same run (each robot's memory had it never shared), so sharing
and not sharing are paired sample by sample. Every finished run's memories are then asked
again under every answer rule (:mod:`team.answers`), and the familiarity verdict is
calibrated on each robot's own training inputs at :data:`team.answers.DEFAULT_PERCENTILE`
and measured on queries of areas no team member saw (the robots outside the team).

For every cell (feature, model, budget, sharing, rule, team size), over the samples
(dataset x seed): team place recall@1, recognition of teammates' areas, team recognition,
expert rate, unfamiliar precision and recall, bytes sent per robot per second (as encoded,
:mod:`team.messages`), memory bytes per robot (``nbytes_held``), each with its 95% interval
(:func:`team.experiments.wording.share_interval`; numbers without a verdict below
:data:`team.experiments.wording.MIN_SAMPLES` samples), and microseconds per input (timed
apart: the one number of ``cells.json`` that is not a function of the inputs).

Outputs in ``--out``: ``runs/`` (the runs), ``cells.json`` and ``cells.csv``, ``report.md``
(every direction chosen by the numbers: :func:`render_report`), and the figures
``recall_vs_bytes.png`` (place recall against bytes sent, the Pareto front per feature),
``recall_vs_memory.png`` and ``sharing_effect.png`` (does sharing help or cost, per model
and budget).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from common.files import write_figure
from memory import load_memory, make_memory
from sim.config import SimConfig
from sim.dataset import MANIFEST, open_dataset, record
from team.answers import DEFAULT_PERCENTILE, familiar, own_threshold
from team.experiments.answer import load_run
from team.experiments.baselines import Asker
from team.experiments.queries import NodePlaces, QueryError, QuerySet, memory_measures, own_inputs, unseen_queries
from team.experiments.study import Plan, Study
from team.experiments.study import run_study as study_driver
from team.experiments.sweep import RunPool, RunSpec, prepare_out, team_of
from team.experiments.wording import MIN_SAMPLES, difference, difference_text, fmt, say, share_interval
from team.sources import DatasetSource
from team.team import match_memories, query_memories

MODELS = ("gng", "gng-u", "frames", "kcenter", "split")
NONE = "none"


@dataclass(frozen=True)
class StudyScale:
    """The study's grid."""
    models: tuple = MODELS
    features: tuple = ("pixels", "hog", "phog")
    budgets: tuple = (50, 200)
    periods: tuple = (5, 15, 55)
    rules: tuple = ("nearest", "vote:5", "expert")
    teams: tuple = (3,)
    seeds: int = 3
    rounds: int | None = None        # None: the dataset's frames
    stride: int = 5
    extra: dict = field(default_factory=dict)


#: A scale that finishes in well under 3 minutes here (two models, one feature, one budget).
DEMO = StudyScale(models=("gng", "frames"), features=("pixels",), budgets=(50,), periods=(5,),
                  rules=("nearest", "expert"), teams=(3,), seeds=1)
SCALES = {"default": StudyScale(), "demo": DEMO}
#: The study at ``reproduce --memories``'s scale: every model on pixels at 50 nodes, period 5,
#: nearest and expert, 2 seeds on each of the reproduction's datasets (6 samples at 3 datasets).
REPRODUCE = StudyScale(features=("pixels",), budgets=(50,), periods=(5,), rules=("nearest", "expert"), seeds=2)
HEADLINE_TITLE = "## What each memory is worth to the team (robot-team memories)"


def with_headline(report: str, doc: dict, where: str) -> str:
    """``report`` (a reproduction's report.md) with the memories study's headline table as
    its last section (replacing one there already), pointing at the study's own report."""
    if HEADLINE_TITLE in report:
        report = report[:report.index(HEADLINE_TITLE)].rstrip("\n") + "\n"
    lines = ["", HEADLINE_TITLE, "", f"{doc['runs']} runs of the memories study on this reproduction's datasets "
             f"({len(doc['datasets'])}), with its held-out queries; the whole study, every cell and its figures: "
             f"{where}.", "", *headline(doc), ""]
    return report.rstrip("\n") + "\n" + "\n".join(lines)


def memory_text(model: str, budget: int) -> str:
    """A model's spec at a node budget per robot (split: half own, half team)."""
    if model == "split":
        return f"split:own={budget // 2},team={budget - budget // 2}"
    return "" if model == "gng" and budget == 50 else f"{model}:max_nodes={budget}"


def study_specs(scale: StudyScale, dataset_index: int, queries: str, rounds: int) -> list:
    specs = []
    for feature in scale.features:
        for model in scale.models:
            for budget in scale.budgets:
                for n in scale.teams:
                    for period in scale.periods:
                        for seed in range(scale.seeds):
                            name = f"d{dataset_index}_{feature}_{model}_b{budget}_n{n}_p{period}_s{seed}"
                            specs.append(RunSpec(name, team_of(n), period, seed, rounds, queries=queries,
                                                 query_stride=scale.stride, memory=memory_text(model, budget),
                                                 feature=feature,
                                                 tags={"dataset": dataset_index, "model": model, "budget": budget}))
    return specs


# ------------------------------------------------------------------ measuring a run


def _askers(run_dir: Path, run, shared: bool) -> list:
    if shared:
        return list(run.team.living)
    return [Asker(r.name, load_memory(run_dir / "no_sharing" / f"{r.name}_memory.npz", dim=run.config.dim),
                  r.sources, own=r.name) for r in run.team.living]


def measure_context(training, qds, team, stride: int, feature: str, rounds: int) -> dict:
    """What every run of one (training, queries, team, stride, feature, rounds) is measured
    against, made once for all of them: the held-out queries of the team's areas, the
    queries of the areas no member saw, the training frames' places and each robot's own
    training inputs (the familiarity calibration's)."""
    queries = QuerySet(qds, team, stride, training=training, feature=feature)
    unseen = unseen_queries(training, qds, team, stride, feature)
    source = DatasetSource(training, team, rounds, feature=feature)
    vectors = source.recorded_vectors()
    places = NodePlaces(source.recorded(), source.poses(), vectors=vectors)
    return {"queries": queries, "unseen": unseen, "places": places, "vectors": vectors,
            "recorded": source.recorded()}


def _context_key(config, stride: int) -> tuple:
    return tuple(config.team), int(stride), config.feature, int(config.rounds)


class _PlacesOnce:
    """A :class:`NodePlaces` whose places of each asker's nodes are found once, however many
    answer rules ask (the same places: the asker's memory does not change)."""

    def __init__(self, places):
        self.places, self.posed, self._of = places, places.posed, {}

    def of(self, asker):
        if id(asker) not in self._of:
            self._of[id(asker)] = (asker, self.places.of(asker))  # the asker kept: its id stays its own
        return self._of[id(asker)][1]


def cell_measures(run_dir: Path, training, qds, rules, percentile: float = DEFAULT_PERCENTILE,
                  contexts: dict | None = None, variants=("shared", NONE)) -> dict:
    """{sharing ("shared" / "none"): {rule: measures}} of one finished run. ``contexts``, a
    dict kept across calls, holds each :func:`measure_context` once (the same numbers).
    ``variants``: which of the two to measure (the study takes the no-sharing baseline of
    one period's runs only: it does not depend on the period). Each memory matches the
    seen and the unseen queries once, whatever the number of rules that answer them."""
    run = load_run(run_dir)
    config = run.config
    stride = run.result["queries"]["stride"]
    key = _context_key(config, stride)
    contexts = {} if contexts is None else contexts
    if key not in contexts:
        contexts[key] = measure_context(training, qds, config.team, stride, config.feature, config.rounds)
    ctx = contexts[key]
    queries, unseen = ctx["queries"], ctx["unseen"]
    inputs = own_inputs(config, ctx["recorded"], ctx["vectors"])
    own_area = {r["name"]: r["area"] for r in run.result["robots"]}
    bandwidth = run.result["bandwidth"]["robots"]
    out = {}
    for variant in ("shared", NONE):
        if variant not in variants:
            continue
        shared = variant == "shared"
        askers = _askers(run_dir, run, shared)
        places = _PlacesOnce(ctx["places"])
        limits = [own_threshold(a.memory, inputs[int(a.name.removeprefix("robot"))], percentile) for a in askers]
        memory_bytes = float(np.mean([a.memory.nbytes_held() for a in askers]))
        sent = float(np.mean([bandwidth[a.name]["bytes_per_s"] for a in askers])) if shared else 0.0
        seen_match = match_memories(askers, queries.vectors)
        unseen_match = match_memories(askers, unseen.vectors)
        by_rule = {}
        for rule in rules:
            seen_ans = query_memories(askers, queries.vectors, rule, matched=seen_match)
            unseen_ans = query_memories(askers, unseen.vectors, rule, matched=unseen_match)
            m = memory_measures(askers, queries, places, answers=seen_ans, rule=rule)
            seen_odd = ~familiar(seen_ans.answer_sq, seen_ans.answer, limits)
            unseen_odd = ~familiar(unseen_ans.answer_sq, unseen_ans.answer, limits)
            called = seen_odd.sum() + unseen_odd.sum()
            teammates = [np.mean([v for a, v in m["robots"][name]["recognition"].items() if a != own_area[name]])
                         for name in m["robots"]]
            place = list(m["team"]["place_recall"].values())
            by_rule[rule] = {
                "place_recall": 100 * float(np.mean(place)) if None not in place else float("nan"),
                "teammates_recognition": 100 * float(np.mean(teammates)),
                "team_recognition": 100 * float(np.mean(list(m["team"]["recognition"].values()))),
                "expert_rate": 100 * float(np.mean(list(m["expert_rate"].values()))),
                "unfamiliar_precision": 100 * float(unseen_odd.sum() / called) if called else float("nan"),
                "unfamiliar_recall": 100 * float(np.mean(unseen_odd)),
                "messages_per_query": float(np.mean(seen_ans.messages)),
                "bytes_per_robot_per_s": sent, "memory_bytes": memory_bytes}
        out[variant] = by_rule
    return out


def measure_group(training_path: str, queries_path: str, run_dirs, rules, percentile: float = DEFAULT_PERCENTILE,
                  variants=None) -> list:
    """:func:`cell_measures` of each run of ``run_dirs`` (runs of one dataset pair), their
    contexts made once: what one worker process measures of the study. ``variants``: each
    run's (None: both)."""
    training, qds = open_dataset(training_path), open_dataset(queries_path)
    contexts = {}
    variants = [("shared", NONE)] * len(run_dirs) if variants is None else variants
    return [cell_measures(Path(d), training, qds, rules, percentile, contexts=contexts, variants=v)
            for d, v in zip(run_dirs, variants)]


#: Runs measured by one call of a worker: their context is made once per call (a few seconds),
#: and the progress bar moves once per call.
MEASURE_CHUNK = 30


def measure_runs(out: Path, groups, datasets, rules, jobs: int = 2, progress: bool = True,
                 none_period: int | None = None) -> dict:
    """Every run's :func:`cell_measures`, by spec name: the runs of one dataset, feature and
    team size go to a worker together, up to :data:`MEASURE_CHUNK` at a time (their queries,
    places and calibration inputs are made once per call), on ``jobs`` local processes.
    ``none_period``: measure the no-sharing baseline of the runs of that period only (the
    study's samples of "none"; the others' baseline is the same memories); None: of every run."""
    batches = {}
    for k, (_training, specs) in enumerate(groups):
        for spec in specs:
            both = none_period is None or spec.period == none_period
            batches.setdefault((k, spec.feature, len(spec.team)), []).append(
                (spec.name, ("shared", NONE) if both else ("shared",)))
    calls = [(measure_group, (str(datasets[k][0].path), str(datasets[k][1].path),
                              [str(out / "runs" / name) for name, _ in chunk], tuple(rules), DEFAULT_PERCENTILE,
                              [v for _, v in chunk]), [name for name, _ in chunk])
             for (k, _f, _n), runs in batches.items()
             for chunk in (runs[i:i + MEASURE_CHUNK] for i in range(0, len(runs), MEASURE_CHUNK))]
    measured = {}
    bar = tqdm(total=sum(len(runs) for runs in batches.values()), desc="measuring", unit="run",
               disable=not progress, dynamic_ncols=True, leave=False)

    def done(names, values) -> None:
        measured.update(zip(names, values))
        bar.update(len(names))

    try:
        if jobs <= 1:
            for fn, args, names in calls:
                done(names, fn(*args))
        else:
            with RunPool(jobs) as pool:
                pool.call(calls, done)
    finally:
        bar.close()
    return measured


def time_per_input(spec: RunSpec, training, inputs: int = 200) -> float:
    """Microseconds per ``partial_fit`` of a fresh memory of the run's model on robot 1's
    first frames (best of three passes; wall time, so not a function of the inputs)."""
    config = spec.config()
    source = DatasetSource(training, config.team, min(inputs, training.frames), feature=config.feature)
    frames = [source(t)[config.team[0]] for t in range(min(inputs, training.frames))]
    best = float("inf")
    for _ in range(3):
        memory = make_memory(config.memory_spec, config.dim, list(config.sources),
                             random_state=np.random.default_rng(0), own="robot1")
        start = time.perf_counter()
        for x in frames:
            memory.partial_fit(x, provenance="robot1")
        best = min(best, (time.perf_counter() - start) / len(frames) * 1e6)
    return best


# ------------------------------------------------------------------ the study

MEASURE_NAMES = {
    "place_recall": "team place recall@1 (%)",
    "teammates_recognition": "recognition of teammates' areas (%)",
    "team_recognition": "team recognition (%)",
    "expert_rate": "expert rate (%)",
    "unfamiliar_precision": "unfamiliar precision (%)",
    "unfamiliar_recall": "unfamiliar recall (%)",
    "bytes_per_robot_per_s": "bytes sent per robot per second",
    "memory_bytes": "memory bytes per robot",
    "messages_per_query": "messages per query",
}
PERCENT = ("place_recall", "teammates_recognition", "team_recognition", "expert_rate", "unfamiliar_precision",
           "unfamiliar_recall")


def _interval(values, rng, percent: bool) -> dict:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    if percent:
        return {**share_interval(v, rng), "samples": [float(x) for x in v]}
    return {"mean": float(v.mean()) if v.size else float("nan"), "samples": [float(x) for x in v]}


def cells(samples: dict, rng) -> list:
    """One row per cell from ``samples`` {(feature, model, budget, n, sharing, rule): [measures
    of each sample]}: each measure's mean and interval, and the samples themselves (in
    sample order, so that paired differences can be taken)."""
    rows = []
    for (feature, model, budget, n, sharing, rule), ms in sorted(samples.items(), key=lambda kv: str(kv[0])):
        row = {"feature": feature, "model": model, "budget": budget, "team": n, "sharing": sharing, "rule": rule,
               "samples": len(ms)}
        for key in MEASURE_NAMES:
            row[key] = _interval([m[key] for m in ms], rng, key in PERCENT)
        rows.append(row)
    return rows


CELL_COLUMNS = ["feature", "model", "budget", "team", "sharing", "rule", "samples", *MEASURE_NAMES, "us_per_input"]


class MemoriesStudy(Study):
    """The memories study (:class:`team.experiments.study.Study`): ``scale``'s grid over
    ``datasets`` [(training, queries)], opened datasets. Its numbers are ``cells.json``'s
    document; it writes no ``timings.json``."""

    command = "memories"
    timings_name = None

    def __init__(self, scale: StudyScale, datasets, jobs: int = 2, progress: bool = True):
        self.scale, self.datasets = scale, list(datasets)
        self.jobs, self.progress = jobs, progress

    def validate(self) -> None:
        for training, _qds in self.datasets:
            if len(training.robots) <= max(self.scale.teams):
                raise QueryError(f"a team of {max(self.scale.teams)} on {training.path} ({len(training.robots)} "
                                 f"robots) leaves no area unseen, and the familiarity verdict is measured on one: give "
                                 f"datasets with more robots (dataset --areas N --robots 1,...,N) or smaller --teams")

    def plan(self, out: Path, progress: bool) -> Plan:
        groups = []
        for k, (training, qds) in enumerate(self.datasets):
            rounds = self.scale.rounds or training.frames
            groups.append((training, study_specs(self.scale, k, str(qds.path), rounds)))
        return Plan({"memories": groups})

    def numbers(self, out: Path, plan: Plan, results: dict) -> dict:
        scale = self.scale
        groups = plan.stages["memories"]
        measured_runs = measure_runs(out, groups, self.datasets, scale.rules, jobs=self.jobs, progress=self.progress,
                                     none_period=scale.periods[0])
        samples, timing = {}, {}
        for k, (training, specs) in enumerate(groups):
            for spec in specs:
                measured = measured_runs[spec.name]
                tags = spec.tags
                for period_or_none, key in ((spec.period, "shared"), (NONE, NONE)):
                    if key == NONE and spec.period != scale.periods[0]:
                        continue  # the no-sharing baseline does not depend on the period: once per sample
                    for rule, m in measured[key].items():
                        samples.setdefault((spec.feature, tags["model"], tags["budget"], len(spec.team),
                                            str(period_or_none), rule), []).append(m)
                cell = (spec.feature, tags["model"], tags["budget"])
                if cell not in timing:
                    timing[cell] = time_per_input(spec, training)
        rng = np.random.default_rng(np.random.SeedSequence(2024))
        rows = cells(samples, rng)
        for row in rows:
            row["us_per_input"] = timing[(row["feature"], row["model"], row["budget"])]
        return {"format": "robot-team-memories", "scale": {k: (list(v) if isinstance(v, tuple) else v)
                                                           for k, v in scale.__dict__.items() if k != "extra"},
                "percentile": DEFAULT_PERCENTILE, "datasets": [{"training": str(t.path), "queries": str(q.path)}
                                                               for t, q in self.datasets],
                "runs": len(results), "cells": rows}

    def documents(self, doc: dict) -> dict:
        return {"cells.json": doc}

    def tables(self, doc: dict) -> dict:
        return {"cells.csv": (CELL_COLUMNS, [{h: r[h]["mean"] if isinstance(r.get(h), dict) else r[h]
                                              for h in CELL_COLUMNS} for r in doc["cells"]])}

    def figures(self, out: Path, doc: dict) -> list:
        draw_figures(out, doc["cells"])
        return [out / name for name in ("recall_vs_bytes.png", "recall_vs_memory.png", "sharing_effect.png")]

    def report(self, doc: dict) -> str:
        return render_report(doc)


def run_study(out: Path, scale: StudyScale, datasets, jobs: int = 2, progress: bool = True, engine=None) -> Path:
    """Run (or resume) the study over ``datasets`` [(training, queries)] and write its outputs
    (:func:`team.experiments.study.run_study`)."""
    return study_driver(MemoriesStudy(scale, datasets, jobs=jobs, progress=progress), out, jobs=jobs,
                        progress=progress, engine=engine)


# ------------------------------------------------------------------ the report


def _ci(d: dict, digits: int = 1) -> str:
    if len(d.get("samples", ())) >= MIN_SAMPLES and np.isfinite(d.get("lo", np.nan)):
        return f"{fmt(d['mean'], digits)} [{fmt(d['lo'], digits)}, {fmt(d['hi'], digits)}]"
    return fmt(d["mean"], digits)


def sharing_effects(rows: list, rule: str = "nearest") -> list:
    """Per (feature, model, budget, team, period): the paired difference in team place
    recall between sharing at that period and not sharing, over the samples."""
    index = {(r["feature"], r["model"], r["budget"], r["team"], r["sharing"], r["rule"]): r for r in rows}
    out = []
    for (f, m, b, n, sharing, rl), r in index.items():
        if sharing == NONE or rl != rule:
            continue
        none = index.get((f, m, b, n, NONE, rl))
        if none is None:
            continue
        d = difference(r["place_recall"]["samples"], none["place_recall"]["samples"], np.random.default_rng(7))
        out.append({"feature": f, "model": m, "budget": b, "team": n, "period": sharing, "difference": d})
    return out


def headline(doc: dict, rule: str = "nearest") -> list[str]:
    """The study's headline table (markdown lines): for the smallest team under ``rule``,
    one row per feature, model and budget: team place recall without sharing and at each
    sharing period (mean and 95% interval), the paired difference of the first period
    against none in words chosen by its interval, the bytes each robot sends at that
    period, the memory bytes per robot and the unfamiliar recall (the share of queries of
    unseen areas called unfamiliar) at that period."""
    rows = [r for r in doc["cells"] if r["rule"] == rule]
    if not rows:
        return []
    team = min(r["team"] for r in rows)
    rows = [r for r in rows if r["team"] == team]
    periods = sorted({r["sharing"] for r in rows if r["sharing"] != NONE}, key=int)
    index = {(r["feature"], r["model"], r["budget"], r["sharing"]): r for r in rows}
    effects = {(e["feature"], e["model"], e["budget"], e["period"]): e["difference"]
               for e in sharing_effects(doc["cells"], rule) if e["team"] == team}
    first = periods[0] if periods else None
    head = ["feature", "model", "nodes/robot", "no sharing", *[f"period {p}" for p in periods]]
    if first is not None:
        head += [f"period {first} vs none", f"bytes/robot/s (period {first})"]
    head += ["memory bytes/robot", "unfamiliar recall"]
    L = [f"Team of {team}, rule {rule}: team place recall@1 (%), mean [95% interval] over the samples.", "",
         "| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for feature, model, budget in sorted({k[:3] for k in index}, key=lambda k: (str(k[0]), MODELS.index(k[1])
                                                                               if k[1] in MODELS else 99, k[2])):
        none = index.get((feature, model, budget, NONE))
        cols = [feature, model, str(budget), _ci(none["place_recall"]) if none else "n/a"]
        cols += [_ci(index[(feature, model, budget, p)]["place_recall"]) if (feature, model, budget, p) in index
                 else "n/a" for p in periods]
        at = index.get((feature, model, budget, first)) if first is not None else None
        if first is not None:
            d = effects.get((feature, model, budget, first))
            cols.append("n/a" if d is None else say(d, more="helps", less="costs", same="no clear difference",
                                                    few_words="no verdict (too few samples)") +
                        f" ({difference_text(d)})")
            cols.append(fmt(at["bytes_per_robot_per_s"]["mean"], 0) if at else "n/a")
        base = at or none
        cols += [fmt(base["memory_bytes"]["mean"], 0) if base else "n/a",
                 _ci(base["unfamiliar_recall"]) if base else "n/a"]
        L.append("| " + " | ".join(cols) + " |")
    return L


def render_report(doc: dict) -> str:
    """The study's report: every sentence that says which way a result goes is chosen by
    the numbers (a paired difference's interval; below MIN_SAMPLES samples, numbers only)."""
    rows = doc["cells"]
    L = ["# What each memory is worth to the team", "",
         f"{doc['runs']} runs over {len(doc['datasets'])} dataset(s). Every number is a mean over the samples "
         f"(dataset x learning seed) with its 95% interval in brackets where there are at least {MIN_SAMPLES} "
         f"samples; below that, numbers and no verdict. The familiarity threshold is the "
         f"{doc['percentile']:g}th percentile of each robot's own training inputs' squared distances to its "
         f"memory (stated before any run, not tuned); unfamiliar recall is the share of queries of areas no team "
         f"member saw that are called unfamiliar, precision the share of queries called unfamiliar that are such. "
         f"Sharing 'none' is each robot's memory had it never shared, learned in the same run. Budgets are nodes "
         f"per robot; the team holds the budget times its robots.", "",
         "## Headline", "", *headline(doc), "", "## Cells", "",
         "| feature | model | budget | team | sharing | rule | n | place recall | teammates' areas | team recognition "
         "| expert rate | unfamiliar precision | unfamiliar recall | bytes/robot/s | memory bytes | us/input |",
         "|---" * 16 + "|"]
    for r in rows:
        L.append(f"| {r['feature']} | {r['model']} | {r['budget']} | {r['team']} | {r['sharing']} | {r['rule']} | "
                 f"{r['samples']} | {_ci(r['place_recall'])} | {_ci(r['teammates_recognition'])} | "
                 f"{_ci(r['team_recognition'])} | {_ci(r['expert_rate'])} | {_ci(r['unfamiliar_precision'])} | "
                 f"{_ci(r['unfamiliar_recall'])} | {fmt(r['bytes_per_robot_per_s']['mean'], 0)} | "
                 f"{fmt(r['memory_bytes']['mean'], 0)} | {fmt(r.get('us_per_input', float('nan')), 0)} |")
    L += ["", "## Does sharing help or cost? (team place recall, nearest rule)", ""]
    for e in sharing_effects(rows):
        d = e["difference"]
        words = say(d, more="sharing helps the team place queries", less="sharing costs the team place recall",
                    same="no clear difference between sharing and not")
        L.append(f"- {e['model']} ({e['budget']} nodes per robot, {e['feature']}, team of {e['team']}, period "
                 f"{e['period']}): {words} ({difference_text(d)}).")
    best = max((r for r in rows if r["rule"] == "nearest" and np.isfinite(r["place_recall"]["mean"])),
               key=lambda r: r["place_recall"]["mean"], default=None)
    if best is not None:
        L += ["", f"The highest mean team place recall is {fmt(best['place_recall']['mean'])}%: {best['model']} with "
                  f"{best['budget']} nodes per robot on {best['feature']}, sharing {best['sharing']}; a mean alone, "
                  f"not a verdict: compare the intervals above."]
    L += ["", "Figures: recall_vs_bytes.png (place recall against bytes sent; the Pareto front per feature), "
              "recall_vs_memory.png (against memory bytes), sharing_effect.png (sharing minus none, per model and "
              "budget).", ""]
    return "\n".join(L)


# ------------------------------------------------------------------ figures


def pareto(points: list) -> list:
    """The points (x, y) not beaten by another with x no larger and y no smaller, by x."""
    front, best = [], -np.inf
    for x, y in sorted(points, key=lambda p: (p[0], -p[1])):
        if y > best:
            front.append((x, y))
            best = y
    return front


def draw_figures(out: Path, rows: list) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    near = [r for r in rows if r["rule"] == "nearest"]
    for name, key, label in (("recall_vs_bytes.png", "bytes_per_robot_per_s", "bytes sent per robot per second"),
                             ("recall_vs_memory.png", "memory_bytes", "memory bytes per robot")):
        fig = Figure(figsize=(7, 4.5), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        for k, feature in enumerate(sorted({r["feature"] for r in near})):
            pts = [(r[key]["mean"], r["place_recall"]["mean"], r) for r in near if r["feature"] == feature]
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], color=f"C{k}", label=feature, s=18)
            for x, y, r in pts:
                ax.annotate(f"{r['model']} {r['budget']} {r['sharing']}", (x, y), fontsize=6)
            if key == "bytes_per_robot_per_s":
                front = pareto([(p[0], p[1]) for p in pts if np.isfinite(p[1])])
                ax.plot([p[0] for p in front], [p[1] for p in front], color=f"C{k}", lw=1)
        ax.set_xlabel(label)
        ax.set_ylabel("team place recall@1 (%)")
        ax.legend(fontsize=7)
        write_figure(out / name, fig, dpi=100)
    effects = sorted(sharing_effects(rows), key=lambda e: (e["feature"], e["model"], e["budget"], int(e["period"])))
    fig = Figure(figsize=(7, max(4.5, 1.2 + 0.14 * len(effects))), dpi=100)  # a readable row per bar
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    labels = [f"{e['model']} {e['budget']} {e['feature']} p{e['period']}" for e in effects]
    means = [e["difference"]["mean"] for e in effects]
    lo = [e["difference"]["mean"] - e["difference"]["lo"] if np.isfinite(e["difference"]["lo"]) else 0 for e in effects]
    hi = [e["difference"]["hi"] - e["difference"]["mean"] if np.isfinite(e["difference"]["hi"]) else 0 for e in effects]
    ax.barh(range(len(means)), means, xerr=[lo, hi], color=["C2" if m >= 0 else "C3" for m in means])
    ax.set_yticks(range(len(means)), labels, fontsize=7)
    ax.set_ylim(-0.7, len(means) - 0.3)
    ax.invert_yaxis()
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("sharing minus no sharing: team place recall (points)")
    fig.tight_layout()
    write_figure(out / "sharing_effect.png", fig, dpi=100)


def open_pairs(training_dirs, query_dirs) -> list:
    return [(open_dataset(t), open_dataset(q)) for t, q in zip(training_dirs, query_dirs)]


#: Datasets the study records when none are given: (training seed, query seed) pairs, frames.
STUDY_DATASETS = {"demo": ([(31, 32)], 200), "default": ([(41, 42), (43, 44)], 1000)}


def study_areas(teams) -> int | None:
    """The campus areas of the study's own datasets: the paper's five (None) while every team
    leaves an area unseen, else one more than the largest team (the familiarity verdict is
    measured on an area no member saw)."""
    need = max(teams) + 1
    return None if need <= 5 else need


def recorded_pairs(out: Path, scale_name: str, progress: bool = True, teams=(3,), jobs: int | None = 1) -> list:
    """The study's own datasets under ``out/datasets`` (recorded once; a resumed study reuses
    them), with every robot of :func:`study_areas` areas recorded, on ``jobs`` processes
    (:func:`sim.record`'s)."""
    seeds, frames = STUDY_DATASETS[scale_name]
    areas = study_areas(teams)
    prepare_out(Path(out), "memories")  # the directory is the study's before a dataset is recorded in it
    pairs = []
    for train_seed, query_seed in seeds:
        paths = []
        for seed in (train_seed, query_seed):
            name = f"seed{seed}_{frames}" + (f"_areas{areas}" if areas else "")
            path = Path(out) / "datasets" / name
            if not (path / MANIFEST).is_file():
                config = SimConfig(seed=seed, frames=frames)
                if areas:
                    config = SimConfig(seed=seed, frames=frames, areas=areas, robots=tuple(range(1, areas + 1)))
                record(config, path, jobs=jobs, previews=False, progress=progress)
            paths.append(path)
        pairs.append((open_dataset(paths[0]), open_dataset(paths[1])))
    return pairs


__all__ = ["CELL_COLUMNS", "DEMO", "HEADLINE_TITLE", "MODELS", "MemoriesStudy", "REPRODUCE", "SCALES", "STUDY_DATASETS",
           "StudyScale", "cell_measures", "cells", "draw_figures", "headline", "measure_context", "measure_group",
           "measure_runs", "memory_text", "open_pairs", "pareto", "recorded_pairs", "render_report", "run_study",
           "sharing_effects", "study_areas", "study_specs", "time_per_input", "with_headline"]
