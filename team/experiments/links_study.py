"""What links between robots cost the team (``robot-team links``): share and teammate
percentages, recognition of the areas a robot never saw (held-out queries) and the bytes
sent, against the link's range R and its loss P, by team size, with and without relaying.

Every run is a team run on a recorded dataset with ``--comms`` (:mod:`team.links`), its
held-out query dataset (another seed, the same places) and the no-sharing baseline
(:mod:`team.experiments.baselines`). The unlimited link (no ``--comms``: the paper's
all-to-all, instant, lossless bus) is the end of both axes: R = infinity and P = 0; it is
one run per team size and seed, shared by both axes and by both relay settings (a relay
on a link that reaches everyone only makes duplicates, which are dropped, so the
memories are those of the unlimited link). ``walls=on`` (the path-loss model with walls
counted by ray between the cameras) is one more point per team size and relay setting.

Intervals are 95% over samples (a learning seed on one dataset; t-intervals under 5
samples, else bootstrap), from :func:`team.experiments.compare.sample_interval`. The report's
sentences are chosen by the computed numbers: a direction is claimed only where the
paired difference (same seed and dataset) has an interval that excludes 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from team.experiments.compare import sample_interval
from team.experiments.plots import pyplot, save_atomic
from team.experiments.queries import QUERY_STRIDE, QuerySet
from team.experiments.report import jsonable
from team.experiments.wording import LEVEL, fmt, signed
from team.experiments.reproduce import ensure_training_datasets
from team.experiments.study import Plan, Study, run_study
from team.experiments.sweep import RunSpec, SweepError, team_of
from team.experiments.worth import run_measures
from team.links import CommsError, parse_comms

STUDY_SEED = 2011  # the study's own bootstrap stream: fixed, so the report is reproducible
UNLIMITED = math.inf

# Per-run measures: (name in the report, bounded to [0, 100]?)
MEASURES = {
    "share": ("share %", True),
    "teammate": ("teammate %", True),
    "unseen": ("recognition of unseen areas %", True),
    "team": ("team recognition %", True),
    "delivered": ("deliveries delivered %", True),
    "kbps": ("kB/s sent per robot", False),
}


@dataclass(frozen=True)
class LinksScale:
    teams: tuple = (2, 3, 5)
    ranges: tuple = (10.0, 20.0, 30.0, 50.0)
    losses: tuple = (0.25, 0.5, 0.75, 1.0)
    relays: tuple = (0, 2)
    walls: bool = True
    period: int = 15
    seeds: int = 3
    datasets: int = 1
    frames: int = 2500
    dataset_seed: int = 0

    def validate(self) -> None:
        if not self.teams or not self.relays or not (self.ranges or self.losses):
            raise SweepError("give at least one team size, one relay setting and one range or loss")
        for n in self.teams:
            team_of(n)
            if n < 2:
                raise SweepError(f"--teams {n}: a link needs two robots, give sizes of 2 to 5")
        for name, values in (("--teams", self.teams), ("--ranges", self.ranges), ("--losses", self.losses),
                             ("--relays", self.relays)):
            if len(set(values)) != len(values):
                raise SweepError(f"{name} lists a value twice: give each once")
        for option, key, values in (("--ranges", "range", self.ranges), ("--losses", "loss", self.losses),
                                    ("--relays", "relay", self.relays)):
            for v in values:
                try:
                    parse_comms(f"{key}={v}")
                except CommsError as exc:
                    raise SweepError(f"{option} {v:g}: {str(exc).split(': ', 1)[1]}") from None
        if self.period <= 0 or self.seeds <= 0 or self.datasets <= 0 or self.frames <= 0:
            raise SweepError("--period, --seeds, --datasets and --frames must be positive")


def _comms(term: str, relay: int) -> str:
    if term == "relay=0":
        return parse_comms(f"relay={relay}").text()
    return parse_comms(f"{term},relay={relay}" if relay else term).text()


def plan(scale: LinksScale, queries: dict) -> list:
    """Every run; ``queries``: per dataset index, its query dataset's path; ``tags``:
    dataset, axis (``none``, ``range``, ``loss``, ``walls``), value, relay."""
    specs = []
    for k, q in sorted(queries.items()):
        queries_path = str(q)
        for n in scale.teams:
            for s in range(scale.seeds):
                def add(name, comms, axis, value, relay):
                    specs.append(RunSpec(f"{name}_d{k}_n{n}_s{s}", team_of(n), scale.period, s, scale.frames,
                                         queries=queries_path, comms=comms,
                                         tags={"dataset": k, "axis": axis, "value": value, "relay": relay}))
                for h in scale.relays:
                    # the unlimited link: no --comms, or only relaying (all its relays are duplicates)
                    add("unlimited" if h == 0 else f"unlimited_h{h}", _comms("relay=0", h) if h else "", "none",
                        None, h)
                    for r in scale.ranges:
                        add(f"range{_tag(r)}_h{h}", _comms(f"range={r}", h), "range", float(r), h)
                    for p in scale.losses:
                        add(f"loss{_tag(p)}_h{h}", _comms(f"loss={p}", h), "loss", float(p), h)
                    if scale.walls:
                        add(f"walls_h{h}", _comms("walls=on", h), "walls", None, h)
    return specs


def _tag(v: float) -> str:
    return parse_comms(f"range={v}").text().removeprefix("range=").replace(".", "p")


def run_numbers(result: dict) -> dict:
    """The per-run measures of :data:`MEASURES`."""
    m = run_measures(result)
    sighted = [r for r in result["robots"] if not r["blind"]]
    bw = [result["bandwidth"]["robots"][r["name"]] for r in sighted]
    links = result.get("links")
    if links is None:  # the unlimited bus: everything reaches every living teammate
        delivered = 100.0
    else:
        total = sum(links["totals"].values()) - links["totals"]["pending"] - links["totals"]["duplicate"]
        delivered = 100.0 * links["totals"]["delivered"] / total if total else 0.0
    return {"share": result["team_share_percent"], "teammate": result["team_teammate_percent"],
            "unseen": m["unseen"], "team": m["team"], "delivered": delivered,
            "kbps": float(np.mean([b["bytes_per_s"] for b in bw])) / 1000.0}


def study_numbers(results: dict, specs, scale: LinksScale, rng=None) -> dict:
    """Per axis, value, team size and relay: each measure's mean and interval over
    samples; the paired directions along each axis and of relaying."""
    rng = np.random.default_rng(np.random.SeedSequence(STUDY_SEED)) if rng is None else rng
    per = {}  # (axis, value, n, relay) -> {sample: measures}
    base = {}  # (n, relay) -> {sample: measures} of the unlimited link
    for spec in specs:
        t = spec.tags
        sample = (t["dataset"], spec.seed)
        m = run_numbers(results[spec.name])
        if t["axis"] == "none":
            base.setdefault((len(spec.team), t["relay"]), {})[sample] = m
        else:
            per.setdefault((t["axis"], t["value"], len(spec.team), t["relay"]), {})[sample] = m
    for (n, h), samples in base.items():  # the unlimited link is R = infinity and P = 0
        per[("range", UNLIMITED, n, h)] = samples
        per[("loss", 0.0, n, h)] = samples
    cells = []
    for (axis, value, n, h), samples in sorted(per.items(), key=lambda kv: (kv[0][0], kv[0][2], kv[0][3],
                                                                            -1 if kv[0][1] is None else kv[0][1])):
        row = {"axis": axis, "value": value, "team_size": n, "relay": h, "samples": len(samples)}
        for key, (_, bounded) in MEASURES.items():
            row[key] = sample_interval([s[key] for s in samples.values()], bounded, rng)
        cells.append(row)

    def paired(a, b, key):
        common = sorted(set(a) & set(b))
        return sample_interval([a[s][key] - b[s][key] for s in common], False, rng)

    directions = []  # along each axis: its worst end against the unlimited bus
    for n in scale.teams:
        for h in scale.relays:
            for axis, worst in (("range", min(scale.ranges, default=None)), ("loss", max(scale.losses, default=None))):
                if worst is None:
                    continue
                worst = float(worst)
                for key in ("share", "teammate", "unseen"):
                    directions.append({"axis": axis, "team_size": n, "relay": h, "measure": key, "worst": worst,
                                       "diff": paired(per[(axis, worst, n, h)], base[(n, h)], key)})
    relaying = []  # relay h > 0 against none, cell by cell, per team size
    for h in [h for h in scale.relays if h]:
        if 0 not in scale.relays:
            break
        for n in scale.teams:
            for key in ("teammate", "unseen", "kbps"):
                counts = {"higher": 0, "lower": 0, "unclear": 0}
                ratio, largest = [], None
                for (axis, value, nn, hh), samples in per.items():
                    if hh != h or nn != n or (axis, value) in (("range", UNLIMITED), ("loss", 0.0)):
                        continue
                    plain = per[(axis, value, n, 0)]
                    iv = paired(samples, plain, key)
                    counts["higher" if iv["lo"] > 0 else "lower" if iv["hi"] < 0 else "unclear"] += 1
                    if largest is None or abs(iv["mean"]) > abs(largest["diff"]["mean"]):
                        largest = {"axis": axis, "value": value, "diff": iv}
                    if key == "kbps":
                        ratio += [samples[s]["kbps"] / plain[s]["kbps"] for s in samples if plain[s]["kbps"] > 0]
                relaying.append({"relay": h, "team_size": n, "measure": key, **counts, "largest": largest,
                                 "kbps_ratio": float(np.mean(ratio)) if ratio else None})
    return {"teams": list(scale.teams), "ranges": [float(r) for r in scale.ranges],
            "losses": [float(p) for p in scale.losses], "relays": list(scale.relays), "walls": scale.walls,
            "period": scale.period, "seeds": scale.seeds, "datasets": scale.datasets, "frames": scale.frames,
            "level": LEVEL, "cells": cells, "directions": directions, "relaying": relaying,
            "measures": {k: v[0] for k, v in MEASURES.items()}}


# ------------------------------------------------------------------ words


def _value_text(axis, value) -> str:
    if axis == "range":
        return "unlimited" if value == UNLIMITED else f"{value:g} m"
    if axis == "loss":
        return f"{value:g}"
    return "walls=on"


def _cell(nb, axis, value, n, h):
    for c in nb["cells"]:
        if c["axis"] == axis and c["value"] == value and c["team_size"] == n and c["relay"] == h:
            return c
    return None


def _iv(x, digits=1) -> str:
    return f"{fmt(x['mean'], digits)} ({fmt(x['lo'], digits)}-{fmt(x['hi'], digits)})"


def render_study(nb: dict) -> str:
    samples = nb["seeds"] * nb["datasets"]
    L = ["# Links between robots: what range, loss and relaying cost the team\n",
         f"Generated by `robot-team links` from the runs under `runs/`: teams of "
         f"{', '.join(map(str, nb['teams']))}; period {nb['period']}; {nb['frames']} rounds; {nb['seeds']} learning "
         f"seed(s) on each of {nb['datasets']} dataset(s): n = {samples} samples per cell, {nb['level']:.0%} "
         f"intervals over them (t-intervals under 5 samples, else bootstrap). Each run has its held-out queries "
         f"(another seed, the same places); 'unseen' areas are those a robot never patrols. The unlimited link "
         f"(no `--comms`) is both R = unlimited and P = 0. Relay H: a robot forwards what it receives, at most H "
         f"hops. Bytes are the keyframe messages as encoded (relays included).\n",
         "![links](links.png)\n"]
    for axis, values in (("range", nb["ranges"] + [UNLIMITED]), ("loss", [0.0] + nb["losses"])):
        L.append(f"## Against {'range R' if axis == 'range' else 'loss P'}\n")
        keys = list(MEASURES)
        L.append(f"| team | relay | {axis} | " + " | ".join(nb["measures"][k] for k in keys) + " |")
        L.append("|---" * (len(keys) + 3) + "|")
        for n in nb["teams"]:
            for h in nb["relays"]:
                for v in values:
                    c = _cell(nb, axis, v, n, h)
                    if c is None:
                        continue
                    L.append(f"| {n} | {h} | {_value_text(axis, v)} | " +
                             " | ".join(_iv(c[k], 2 if k == "kbps" else 1) for k in keys) + " |")
        L.append("")
    if nb["walls"]:
        L.append("## Walls (path-loss model, walls counted by ray between the cameras)\n")
        keys = list(MEASURES)
        L.append("| team | relay | " + " | ".join(nb["measures"][k] for k in keys) + " |")
        L.append("|---" * (len(keys) + 2) + "|")
        for n in nb["teams"]:
            for h in nb["relays"]:
                c = _cell(nb, "walls", None, n, h)
                if c is not None:
                    L.append(f"| {n} | {h} | " + " | ".join(_iv(c[k], 2 if k == "kbps" else 1) for k in keys) + " |")
        L.append("")
    L.append("## What the numbers say\n")
    for d in nb["directions"]:
        x = d["diff"]
        name = nb["measures"][d["measure"]]
        worst = f"R = {d['worst']:g} m" if d["axis"] == "range" else f"P = {d['worst']:g}"
        if x["hi"] < 0:
            way = f"is lower at {worst} than on the unlimited link, by {fmt(-x['mean'])} points " \
                  f"(interval {fmt(-x['hi'])} to {fmt(-x['lo'])})"
        elif x["lo"] > 0:
            way = f"is higher at {worst} than on the unlimited link, by {fmt(x['mean'])} points " \
                  f"(interval {fmt(x['lo'])} to {fmt(x['hi'])})"
        else:
            way = f"is not clearly different at {worst} from the unlimited link (difference {fmt(x['mean'])}, " \
                  f"interval {fmt(x['lo'])} to {fmt(x['hi'])})"
        L.append(f"- Team of {d['team_size']}, relay {d['relay']}: {name} {way}.")
    for r in nb["relaying"]:
        name = nb["measures"][r["measure"]]
        cells = r["higher"] + r["lower"] + r["unclear"]
        digits = 2 if r["measure"] == "kbps" else 1
        way = (f"clearly higher in {r['higher']} of {cells} limited-link cells, lower in {r['lower']} "
               f"(the rest not clearly different)")
        big = r["largest"]
        if big is not None:
            where = f"range {big['value']:g} m" if big["axis"] == "range" else (
                f"loss {big['value']:g}" if big["axis"] == "loss" else "walls=on")
            d = big["diff"]
            way += (f"; the largest difference is at {where}: {signed(d['mean'], digits)} (interval "
                    f"{signed(d['lo'], digits)} to {signed(d['hi'], digits)})")
        ratio = (f"; it sends {r['kbps_ratio']:.2f}x the bytes on average" if r["measure"] == "kbps"
                 and r["kbps_ratio"] else "")
        L.append(f"- Relaying (H = {r['relay']}), team of {r['team_size']}, {name}: {way}{ratio}.")
    L.append("")
    return "\n".join(L) + "\n"


# ------------------------------------------------------------------ files

_PANELS = {"share": "share %", "teammate": "teammate %", "unseen": "recognition of\nunseen areas %",
           "kbps": "kB/s sent\nper robot"}


def plot_study(nb: dict, path: Path) -> str:
    axes_spec = (("range", "range R (m); right end: unlimited"), ("loss", "loss P"))
    fig, axes = pyplot().subplots(len(_PANELS), 2, figsize=(10, 2.4 * len(_PANELS)), sharex="col", sharey="row",
                             squeeze=False)
    finite = [r for r in nb["ranges"]]
    unlimited_x = (max(finite) * 1.4) if finite else 1.0
    for col, (axis, label) in enumerate(axes_spec):
        for row, key in enumerate(_PANELS):
            ax = axes[row][col]
            for k, n in enumerate(nb["teams"]):
                for h in nb["relays"]:
                    cells = sorted([c for c in nb["cells"] if c["axis"] == axis and c["team_size"] == n
                                    and c["relay"] == h], key=lambda c: c["value"])
                    xs = [unlimited_x if c["value"] == UNLIMITED else c["value"] for c in cells]
                    style = "-" if h == 0 else "--"
                    ax.plot(xs, [c[key]["mean"] for c in cells], style, marker="o", ms=3, color=f"C{k}",
                            label=f"team of {n}, relay {h}")
                    ax.fill_between(xs, [c[key]["lo"] for c in cells], [c[key]["hi"] for c in cells],
                                    color=f"C{k}", alpha=0.08, lw=0)
            ax.grid(True, alpha=0.3)
            if col == 0:
                ax.set_ylabel(_PANELS[key])
            if row == len(_PANELS) - 1:
                ax.set_xlabel(label)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), frameon=False, fontsize=8,
               title=f"mean over n = {nb['seeds'] * nb['datasets']} samples; bands: {nb['level']:.0%} CI")
    fig.suptitle(f"Links between robots (period {nb['period']}, {nb['frames']} rounds)")
    fig.tight_layout(rect=(0, 0.1, 1, 0.97))
    return save_atomic(fig, path)


CELL_COLUMNS = ["axis", "value", "team_size", "relay", "samples"] + [f"{k}_{x}" for k in MEASURES
                                                                      for x in ("mean", "lo", "hi")]


def cell_rows(nb: dict) -> list:
    """The rows of ``links_cells.csv`` (:data:`CELL_COLUMNS`)."""
    return [{"axis": c["axis"], "value": "" if c["value"] is None else ("inf" if c["value"] == UNLIMITED
                                                                          else f"{c['value']:g}"),
             "team_size": c["team_size"], "relay": c["relay"], "samples": c["samples"],
             **{f"{k}_{x}": f"{c[k][x]:.4f}" for k in MEASURES for x in ("mean", "lo", "hi")}} for c in nb["cells"]]


class LinksStudy(Study):
    """The links study (:class:`team.experiments.study.Study`): ``scale``'s runs on its
    training datasets, recorded in ``--out`` (or reused), or on the given ``dataset`` with
    its held-out ``queries`` (both opened datasets)."""

    command = "links"
    report_name = "links_report.md"

    def __init__(self, scale: LinksScale, dataset=None, queries=None):
        self.scale, self.dataset, self.queries = scale, dataset, queries

    def validate(self) -> None:
        self.scale.validate()
        if (self.dataset is None) != (self.queries is None):
            raise SweepError("--dataset and --queries go together: a study needs held-out queries for its dataset")

    def plan(self, out: Path, progress: bool) -> Plan:
        scale, dataset, queries = self.scale, self.dataset, self.queries
        timings = {"datasets": 0.0}
        if dataset is not None:
            if scale.frames > dataset.frames:
                raise SweepError(f"--frames {scale.frames}: the dataset {dataset.path} has {dataset.frames} frames")
            for n in scale.teams:
                QuerySet(queries, team_of(n), QUERY_STRIDE, training=dataset)  # held out, with every robot: checked now
            training, query_dirs = {0: dataset}, {0: queries.path}
        else:
            training, query_dirs, timings["datasets"] = ensure_training_datasets(out, scale.datasets,
                                                                                 scale.dataset_seed, scale.frames,
                                                                                 progress)
        specs = plan(scale, query_dirs)
        return Plan({"runs": [(ds, [s for s in specs if s.tags["dataset"] == k]) for k, ds in training.items()]},
                    timings=timings)

    def numbers(self, out: Path, plan: Plan, results: dict) -> dict:
        nb = study_numbers(results, plan.specs("runs"), self.scale)
        nb["datasets"] = len(plan.stages["runs"])
        return nb

    def figures(self, out: Path, nb: dict) -> list:
        return [plot_study(nb, out / "links.png")]

    def tables(self, nb: dict) -> dict:
        return {"links_cells.csv": (CELL_COLUMNS, cell_rows(nb))}

    def documents(self, nb: dict) -> dict:
        summary = {**nb, "cells": [{**c, "value": "unlimited" if c["value"] == UNLIMITED else c["value"]}
                                   for c in nb["cells"]]}
        return {"links_summary.json": jsonable(summary)}

    def report(self, nb: dict) -> str:
        return render_study(nb)


def links_study(out: Path, scale: LinksScale, jobs: int = 2, progress: bool = True, dataset=None,
                queries=None, engine=None) -> Path:
    """Record (or reuse) ``scale.datasets`` training datasets and their query datasets in
    ``out`` (or use the given ``dataset`` and its held-out ``queries``, both opened
    datasets), run every spec (resumably), write the CSV, figure, summary and report
    (:func:`team.experiments.study.run_study`)."""
    return run_study(LinksStudy(scale, dataset, queries), out, jobs=jobs, progress=progress, engine=engine)
