"""What sharing is worth, in the report: held-out queries against period beside the
no-sharing and central baselines and the raw-frame bound, the recognition matrix, a
robot's death, a late joiner, the bandwidth, and the grid on one-pass recordings.

As in :mod:`team.experiments.report`, :func:`worth_numbers` computes every number (and
draws the figures), and :func:`render_worth` turns them into markdown whose every
direction and comparison is chosen by the numbers. Recognition, place recall and expert
rates are in percent of an area's queries, averaged over areas.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.frames import FRAME_DIM
from sim.dataset import open_dataset
from team.experiments.rundir import open_run
from team.experiments.queries import QuerySet, raw_frame_bound
from team.experiments.report_numbers import paired, sample_of, trend_rows
from team.experiments.sweep import curves, team_of
from team.experiments.wording import (FEW, LEVEL, MIN_SAMPLES, SHORT_VERDICT, and_list, difference,
                                      difference_text, enough, few, fmt, plural, portion, say, share_interval, teams)
from team.experiments.worth_figures import draw_worth

# The per-run measures (percent; RMS in grey levels of [0, 1]) and their names in the report.
MEASURES = {
    "unseen": "robots' recognition of their teammates' areas",
    "own": "robots' recognition of their own area",
    "team": "team recognition (the nearest answer)",
    "team_place": "team place recall@1",
    "expert": "expert rate",
    "ns_unseen": "no sharing: robots' recognition of teammates' areas",
    "ns_team": "no sharing: team recognition",
    "ns_team_place": "no sharing: team place recall@1",
    "ns_expert": "no sharing: expert rate",
    "central": "central memory: recognition",
    "central_place": "central memory: place recall@1",
    "equal": "equal-budget baseline: recognition",
    "equal_place": "equal-budget baseline: place recall@1",
    "central_total": "central memory at the team's budget: recognition",
    "central_total_place": "central memory at the team's budget: place recall@1",
}

#: The key under a run's ``queries`` of an equal-budget baseline (a memory of another model
#: holding the team's total budget), when the run measured one: per area ``recognition``,
#: ``place_recall`` and ``rms``, as ``queries.central`` has them, and beside them its
#: ``model`` and its budget in ``nodes``. Runs without it leave its row out.
EQUAL_BUDGET = "equal_budget"

# Section 9's table: the columns, in order.
TABLE = ("unseen", "team", "ns_team", "central", "equal", "central_total", "team_place", "ns_team_place",
         "central_place", "equal_place", "central_total_place", "expert", "ns_expert")

#: The key under a run's ``queries`` of the central memory at the team's total budget
#: (``learn --equal-budget``), beside the 50-node-per-robot ``central``.
CENTRAL_TOTAL = "central_total_budget"


def _mean(values) -> float:
    values = list(values)
    return float(np.mean(values)) if values else float("nan")


def _robot_measures(robots: dict, own_area: dict, key: str = "recognition") -> tuple[float, float]:
    unseen = [_mean(v for a, v in m[key].items() if a != own_area[name]) for name, m in robots.items()
              if len(m[key]) > 1]
    own = [m[key][own_area[name]] for name, m in robots.items() if own_area[name] in m[key]]
    return 100 * _mean(unseen), 100 * _mean(own)


def run_measures(result: dict) -> dict:
    """The scalar query measures of one run (see :data:`MEASURES`)."""
    q = result["queries"]
    own_area = {r["name"]: r["area"] for r in result["robots"]}
    out = {}
    out["unseen"], out["own"] = _robot_measures(q["robots"], own_area)
    out["unseen_place"], out["own_place"] = _robot_measures(q["robots"], own_area, "place_recall")
    out["team"] = 100 * _mean(q["team"]["recognition"].values())
    out["team_place"] = 100 * _mean(q["team"]["place_recall"].values())
    out["team_rms"] = _mean(q["team"]["rms"].values())
    out["expert"] = 100 * _mean(q["expert_rate"].values())
    ns = q["no_sharing"]
    out["ns_unseen"], _ = _robot_measures(ns["robots"], own_area)
    out["ns_team"] = 100 * _mean(ns["team"]["recognition"].values())
    out["ns_team_place"] = 100 * _mean(ns["team"]["place_recall"].values())
    out["ns_team_rms"] = _mean(ns["team"]["rms"].values())
    out["ns_expert"] = 100 * _mean(ns["expert_rate"].values())
    if "central" in q:
        out["central"] = 100 * _mean(q["central"]["recognition"].values())
        out["central_place"] = 100 * _mean(q["central"]["place_recall"].values())
        out["central_rms"] = _mean(q["central"]["rms"].values())
    if EQUAL_BUDGET in q:
        out["equal"] = 100 * _mean(q[EQUAL_BUDGET]["recognition"].values())
        out["equal_place"] = 100 * _mean(q[EQUAL_BUDGET]["place_recall"].values())
        out["equal_rms"] = _mean(q[EQUAL_BUDGET]["rms"].values())
    if CENTRAL_TOTAL in q:
        out["central_total"] = 100 * _mean(q[CENTRAL_TOTAL]["recognition"].values())
        out["central_total_place"] = 100 * _mean(q[CENTRAL_TOTAL]["place_recall"].values())
    return out


def measure_curves(results: dict, specs, key: str) -> dict:
    """{team size: (periods [P], values [samples, P])} of one run measure, as
    :func:`team.experiments.sweep.curves` gives for a result key; runs without the measure
    (a central-memory measure of a run without one) are left out."""
    measures = {s.name: run_measures(results[s.name]) for s in specs}
    return curves(measures, [s for s in specs if key in measures[s.name]], key)


def sample_measures(results: dict, specs, key: str) -> dict:
    """{team size: {sample: [one run measure at each period]}}, the samples (dataset,
    learning seed) that have the measure at every period; for paired differences."""
    measures = {s.name: run_measures(results[s.name]) for s in specs}
    table = {}
    for s in specs:
        if key in measures[s.name]:
            table.setdefault(len(s.team), {}).setdefault(sample_of(s), {})[s.period] = measures[s.name][key]
    periods = {n: sorted({s.period for s in specs if len(s.team) == n}) for n in table}
    return {n: {smp: [v[p] for p in periods[n]] for smp, v in sorted(by.items()) if set(v) == set(periods[n])}
            for n, by in table.items()}


# ------------------------------------------------------------------ numbers


def _cells(curve_set: dict, rng) -> dict:
    """Per team size: the periods, each period's interval of the mean over samples, and the
    samples' own values (the figure shows them where too few give no interval)."""
    return {n: {"periods": periods.astype(int).tolist(),
                "cells": [share_interval(np.clip(v[:, k], 0, 100), rng) for k in range(v.shape[1])],
                "values": np.clip(v, 0, 100).T.tolist()}
            for n, (periods, v) in curve_set.items()}


def _bounds(out: Path, training: dict, dirs, sizes, stride: int) -> dict:
    """The raw-frame bound per team size, averaged over the datasets, with the number of
    training frames it holds (its budget)."""
    per = {n: [] for n in sizes}
    for d in dirs:
        ds = training[d["index"]]
        qds = open_dataset(out / d["queries"])
        loaded = {r: ds.load(r) for r in team_of(max(sizes))}
        for n in sizes:
            team = team_of(n)
            qs = QuerySet(qds, team, stride, training=ds)
            b = raw_frame_bound({r: loaded[r]["frames"] for r in team}, {r: loaded[r]["poses"] for r in team}, qs)
            per[n].append(b)
    return {n: {"recognition": 100 * _mean(_mean(b["recognition"].values()) for b in bs),
                "place_recall": 100 * _mean(_mean(b["place_recall"].values()) for b in bs),
                "rms": _mean(_mean(b["rms"].values()) for b in bs), "datasets": len(bs),
                "frames": _mean(b["training_frames"] for b in bs)}
            for n, bs in per.items()}


def _budgets(results: dict, grid, bound: dict) -> dict:
    """Per team size, the memory each comparison holds: the team's nodes (the sum over its
    robots at the end, mean over runs) and its limit, the central memory's, the raw-frame
    bound's frames, and an equal-budget baseline's when the runs measured one."""
    out = {}
    for n in sorted({len(s.team) for s in grid}):
        runs = [results[s.name] for s in grid if len(s.team) == n]
        limit = runs[0]["config"]["gng"]["max_nodes"]
        entry = {"team_nodes": _mean(sum(r["nodes"] for r in run["robots"] if not r["blind"]) for run in runs),
                 "team_limit": limit * n, "robot_limit": limit, "robots": n,
                 "central_nodes": _mean(run["central"]["nodes"] for run in runs if "central" in run),
                 "central_limit": limit if any("central" in run for run in runs) else None,
                 "bound_frames": bound[n]["frames"] if n in bound else float("nan")}
        equal = [run["queries"][EQUAL_BUDGET] for run in runs if EQUAL_BUDGET in run["queries"]]
        if equal:
            entry["equal_nodes"] = _mean(e.get("nodes", float("nan")) for e in equal)
            entry["equal_model"] = str(equal[0].get("model", "equal budget"))
        out[n] = entry
    return out


def _over_periods(table: dict) -> dict:
    """{sample: mean over periods} of :func:`sample_measures`' rows of one team size."""
    return {smp: float(np.mean(v)) for smp, v in table.items()}


def _comparisons(results: dict, grid, rng) -> dict:
    """Per team size, the paired differences (means over periods, per sample) behind the
    sentences: the team against the lone robots and against the central memory (and the
    equal-budget baseline) in recognition and place recall, and the expert rate with and
    without sharing."""
    pairs = {"team_vs_lone": ("team", "ns_team"), "team_vs_central": ("team", "central"),
             "team_vs_equal": ("team", "equal"), "place_vs_lone": ("team_place", "ns_team_place"),
             "place_vs_central": ("team_place", "central_place"), "place_vs_equal": ("team_place", "equal_place"),
             "expert_vs_lone": ("expert", "ns_expert")}
    tables = {k: sample_measures(results, grid, k) for k in {m for ab in pairs.values() for m in ab}}
    out = {}
    for n in sorted({len(s.team) for s in grid}):
        out[n] = {}
        for name, (a, b) in pairs.items():
            if n in tables[a] and n in tables[b]:
                out[n][name] = difference(*paired(_over_periods(tables[a][n]), _over_periods(tables[b][n])), rng)
    return out


def expert_numbers(out: Path, results: dict, grid, training: dict, dirs, rng) -> dict:
    """The paper's expert claim as the paper states it ('in the case of a general scene
    identification query sent to all the robots, the one with the original data (the
    expert) is more likely to respond with the best match'): per team size, period and
    area, the share of the area's queries the team answers through each robot (its best
    node nearest of all), asked anew of each run's saved memories; the expert (the area's
    own robot) against each other robot, paired by sample."""
    by_dataset = {d["index"]: d for d in dirs}
    query_sets = {}
    shares = {}  # (n, period, area) -> {sample: {robot: share}}
    for spec in grid:
        k = spec.tags.get("dataset", 0)
        n = len(spec.team)
        if (k, n) not in query_sets:
            qds = open_dataset(out / by_dataset[k]["queries"])
            query_sets[(k, n)] = QuerySet(qds, spec.team, spec.query_stride, training=training[k])
        qs = query_sets[(k, n)]
        ans = open_run(out / "runs" / spec.name).team.query(qs.vectors)
        who = ans.answering_robot()
        for area in qs.areas:
            mine = who[qs.area == area]
            shares.setdefault((n, spec.period, area), {})[sample_of(spec)] = {
                r: float(np.mean(mine == r)) for r in ans.robots}
    expert_of = {}
    for (k, n), qs in query_sets.items():
        expert_of.update({qs.area_of[r]: f"robot{r}" for r in qs.area_of})
    cells = []
    for (n, period, area), by_sample in sorted(shares.items()):
        expert = expert_of[area]
        robots = sorted(next(iter(by_sample.values())))
        others = [r for r in robots if r != expert]
        mean = {r: 100 * float(np.mean([v[r] for v in by_sample.values()])) for r in robots}
        diffs = {r: difference([100 * (v[expert] - v[r]) for v in by_sample.values()], rng=rng) for r in others}
        nxt = max(others, key=lambda r: mean[r]) if others else None
        beats = all(d["direction"] == "more" for d in diffs.values())
        beaten = any(d["direction"] == "less" for d in diffs.values())
        cells.append({"team_size": n, "period": period, "area": area, "expert": expert, "samples": len(by_sample),
                      "share": mean, "next": nxt, "next_share": mean[nxt] if nxt else float("nan"),
                      "differences": diffs,
                      "verdict": ("few" if not enough(len(by_sample)) else "beats" if beats else
                                  "beaten" if beaten else "unclear")})
    return {"cells": cells, "samples": min((c["samples"] for c in cells), default=0)}


def _matrix(results: dict, grid, n: int, periods) -> dict:
    out = {}
    for p in periods:
        runs = [results[s.name] for s in grid if len(s.team) == n and s.period == p]
        robots = [f"robot{r}" for r in team_of(n)]
        areas = runs[0]["queries"]["areas"]
        m = np.array([[[run["queries"]["robots"][r]["recognition"][a] for a in areas] for r in robots]
                      for run in runs])
        ns = np.array([[[run["queries"]["no_sharing"]["robots"][r]["recognition"][a] for a in areas]
                        for r in robots] for run in runs])
        out[p] = {"robots": robots, "areas": areas, "mean": (100 * m.mean(axis=0)).tolist(),
                  "no_sharing": (100 * ns.mean(axis=0)).tolist(), "samples": len(runs)}
    return out


def _death_numbers(results: dict, specs) -> list[dict]:
    groups, samples = {}, {}
    for s in specs:
        death = results[s.name]["event_measures"]["deaths"][0]
        groups.setdefault((len(s.team), s.period), []).append(death)
        samples.setdefault((len(s.team), s.period), {})[sample_of(s)] = float(death["half_life_rounds"] is not None)
    rows = []
    for (n, p), deaths in sorted(groups.items()):
        start = deaths[0]["round"]
        rounds = [c["round"] - start for c in deaths[0]["curve"]]
        curve = np.array([[c["survivors_recognition"] for c in d["curve"]] for d in deaths]) * 100
        rms = np.array([[c["survivors_rms"] for c in d["curve"]] for d in deaths])
        halves = [d["half_life_rounds"] for d in deaths]
        halved = [h for h in halves if h is not None]
        own = [d["own_recognition_at_death"] for d in deaths if d["own_recognition_at_death"] is not None]
        own_rms = [d["own_rms_at_death"] for d in deaths if d.get("own_rms_at_death") is not None]
        rows.append({"team_size": n, "period": p, "robot": deaths[0]["robot"], "area": deaths[0]["area"],
                     "round": start, "samples": len(deaths), "rounds_after": rounds,
                     "survivors": curve.mean(axis=0).tolist(), "survivors_rms": rms.mean(axis=0).tolist(),
                     "at_death": float(curve[:, 0].mean()), "at_end": float(curve[:, -1].mean()),
                     "rms_at_death": float(rms[:, 0].mean()), "rms_at_end": float(rms[:, -1].mean()),
                     "own_at_death": 100 * _mean(own), "own_rms_at_death": _mean(own_rms),
                     "halved": len(halved), "median_half_life": float(np.median(halved)) if halved else None,
                     "halved_by_sample": samples[(n, p)]})
    return rows


def death_comparisons(deaths: list, rng) -> dict:
    """Per team size: whether the survivors' recognition halves more often at the shortest
    period than at the longest, as the paired difference of the halved indicators (1 if it
    halved in that sample)."""
    out = {}
    for n in sorted({r["team_size"] for r in deaths}):
        rows = [r for r in deaths if r["team_size"] == n]
        if len(rows) >= 2:
            short, long_ = rows[0], rows[-1]
            d = difference(*paired(short["halved_by_sample"], long_["halved_by_sample"]), rng)
            out[n] = {"short": short["period"], "long": long_["period"], "difference": d}
    return out


def _join_numbers(results: dict, specs) -> list[dict]:
    groups, resolution, samples = {}, {}, {}
    for s in specs:
        join = results[s.name]["event_measures"]["joins"][0]
        groups.setdefault((len(s.team), s.period), []).append(join)
        resolution[(len(s.team), s.period)] = results[s.name]["queries"]["every"]
        got = list(join["rounds_to_recognise"].values())
        # A sample's rounds: the median over the teammates' areas, when it learned every one.
        samples.setdefault((len(s.team), s.period), {})[sample_of(s)] = (
            float(np.median(got)) if got and all(g is not None for g in got) else float("nan"))
    rows = []
    for (n, p), joins in sorted(groups.items()):
        areas = list(joins[0]["rounds_to_recognise"])
        per_area = {}
        for a in areas:
            got = [j["rounds_to_recognise"][a] for j in joins if j["rounds_to_recognise"][a] is not None]
            per_area[a] = {"learned": len(got), "median_rounds": float(np.median(got)) if got else None}
        all_got = [j["rounds_to_recognise"][a] for j in joins for a in areas if j["rounds_to_recognise"][a] is not None]
        rows.append({"team_size": n, "period": p, "robot": joins[0]["robot"], "round": joins[0]["round"],
                     "samples": len(joins), "areas": per_area, "pairs": len(joins) * len(areas),
                     "learned": len(all_got), "median_rounds": float(np.median(all_got)) if all_got else None,
                     "threshold": joins[0]["threshold"], "resolution": resolution[(n, p)],
                     "rounds_by_sample": samples[(n, p)]})
    return rows


def join_comparisons(joins: list, rng) -> dict:
    """Per team size: the joiner's rounds at the longest period minus at the shortest,
    paired by sample, with the trace step as the resolution (a smaller difference is
    'about the same')."""
    out = {}
    for n in sorted({r["team_size"] for r in joins}):
        rows = [r for r in joins if r["team_size"] == n]
        if len(rows) >= 2:
            fast, slow = rows[0], rows[-1]
            d = difference(*paired(slow["rounds_by_sample"], fast["rounds_by_sample"]), rng,
                           resolution=max(fast["resolution"], slow["resolution"]))
            out[n] = {"short": fast["period"], "long": slow["period"], "difference": d}
    return out


def _bandwidth(results: dict, grid) -> list[dict]:
    by_period = {}
    for s in grid:
        bw = results[s.name]["bandwidth"]
        for entry in bw["robots"].values():
            if "vs_raw_video" in entry:
                by_period.setdefault(s.period, []).append(entry)
    seconds = {s.period: results[s.name]["bandwidth"]["seconds"] for s in grid}
    rows = []
    for p, es in sorted(by_period.items()):
        messages = sum(e["messages"] for e in es)
        per_message = sum(e["bytes_sent"] for e in es) / messages if messages else float("nan")
        raw = _mean(e["raw_video_bytes_per_s"] for e in es)
        # The keyframe's pixels alone, without header, provenance or text encoding.
        rate = _mean(e["messages"] for e in es) / seconds[p]
        rows.append({"period": p, "bytes_per_s": _mean(e["bytes_per_s"] for e in es),
                     "raw_video_bytes_per_s": raw,
                     "png_video_bytes_per_s": _mean(e["png_video_bytes_per_s"] for e in es),
                     "vs_raw": _mean(e["vs_raw_video"] for e in es), "vs_png": _mean(e["vs_png_video"] for e in es),
                     "bytes_per_message": per_message, "messages_per_s": rate,
                     "float32_pixels_bytes_per_s": rate * 4 * FRAME_DIM, "uint8_pixels_bytes_per_s": rate * FRAME_DIM,
                     "float32_pixels_vs_raw": rate * 4 * FRAME_DIM / raw, "uint8_pixels_vs_raw": rate * FRAME_DIM / raw})
    return rows


def _encoding(results: dict, grid) -> str:
    """The keyframes' encoding as the runs name it (``bandwidth.encoding`` of result.json)."""
    names = sorted({results[s.name]["bandwidth"].get("encoding", "not recorded") for s in grid})
    return " / ".join(names)


WORTH_SEED = 2014  # this part's own bootstrap stream: fixed, so the report is reproducible


def worth_numbers(out: Path, results: dict, runs: dict, training: dict, dirs, rng=None) -> dict:
    """Every number of the report's 'what sharing is worth' sections (and its figures)."""
    out = Path(out)
    rng = np.random.default_rng(np.random.SeedSequence(WORTH_SEED)) if rng is None else rng
    # The paired differences draw from a stream of their own, so that the intervals of the
    # cells and trends keep drawing what they drew.
    rng_diff = np.random.default_rng(np.random.SeedSequence(WORTH_SEED).spawn(1)[0])
    grid = runs["grid"]
    sizes = sorted({len(s.team) for s in grid})
    periods = sorted({s.period for s in grid})
    stride = grid[0].query_stride
    nb = {"datasets": len(dirs), "seeds": len({s.seed for s in grid}), "level": LEVEL,
          "min_samples": MIN_SAMPLES,
          "query_frames": results[grid[0].name]["queries"]["frames"], "stride": stride,
          "queries_per_area": results[grid[0].name]["queries"]["frames"] // len(grid[0].team),
          "place": results[grid[0].name]["queries"]["place_threshold"],
          "query_datasets": [{"dir": d["queries"], "seed": d["query_seed"]} for d in dirs]}
    nb["samples"] = len({sample_of(s) for s in grid})
    nb["curves"] = {key: _cells(measure_curves(results, grid, key), rng) for key in MEASURES}
    for key in ("central_total", "central_total_place"):  # a study without them keeps the numbers it had
        if not nb["curves"][key]:
            del nb["curves"][key]
    nb["trends"] = {key: trend_rows(measure_curves(results, grid, key), rng) for key in ("unseen", "team", "expert")}
    nb["bound"] = _bounds(out, training, dirs, sizes, stride)
    nb["budgets"] = _budgets(results, grid, nb["bound"])
    nb["comparisons"] = _comparisons(results, grid, rng_diff)
    nb["expert_vs_others"] = expert_numbers(out, results, grid, training, dirs, rng_diff)
    shown = sorted({periods[0], periods[len(periods) // 2], periods[-1]})
    nb["matrix"] = {"team_size": sizes[-1], "periods": shown, "by_period": _matrix(results, grid, sizes[-1], shown)}
    nb["deaths"] = _death_numbers(results, runs["deaths"]) if runs["deaths"] else []
    nb["death_comparisons"] = death_comparisons(nb["deaths"], rng_diff)
    nb["joins"] = _join_numbers(results, runs["joins"]) if runs["joins"] else []
    nb["join_comparisons"] = join_comparisons(nb["joins"], rng_diff)
    nb["bandwidth"] = _bandwidth(results, grid)
    nb["encoding"] = _encoding(results, grid)
    if runs["one_pass"]:
        nb["one_pass"] = {"share": trend_rows(curves(results, runs["one_pass"]), rng),
                          "share_two_laps": trend_rows(curves(results, grid), rng),
                          "unseen": trend_rows(measure_curves(results, runs["one_pass"], "unseen"), rng),
                          "laps": 1.0}
    else:
        nb["one_pass"] = None
    nb["figures"] = draw_worth(out, nb, results, runs, rng)
    return nb


# ------------------------------------------------------------------ words


def _mean_over_periods(nb, key, n) -> float:
    return _mean(c["mean"] for c in nb["curves"][key][n]["cells"])


def _cell(iv) -> str:
    if iv["n"] <= 1:
        return f"{iv['mean']:.0f}"
    return f"{iv['mean']:.0f} ({iv['lo']:.0f}-{iv['hi']:.0f})"


def _cell_or_na(nb, key, n, k) -> str:
    return _cell(nb["curves"][key][n]["cells"][k]) if n in nb["curves"].get(key, {}) else "n/a"


def _budget_words(nb, n) -> dict:
    """How much memory each comparison of a team of ``n`` holds, in words."""
    b = nb.get("budgets", {}).get(n)
    if not b:
        return {"team": "", "central": "", "bound": "", "equal": ""}
    out = {"team": f" ({fmt(b['team_nodes'], 0)} nodes in all, {b['robots']} x {b['robot_limit']} at most)"}
    out["central"] = (f" (one memory of {fmt(b['central_nodes'], 0)} nodes, at most {b['central_limit']}: "
                      f"{fmt(b['central_limit'] / b['team_limit'] * 100, 0)}% of the team's budget)"
                      if b.get("central_limit") else "")
    out["bound"] = f" (every training frame of the team's robots: {fmt(b['bound_frames'], 0)} frames)"
    out["equal"] = (f" ({b['equal_model']}, {fmt(b['equal_nodes'], 0)} nodes: the team's budget)"
                    if "equal_nodes" in b else "")
    return out


def _against(d: dict, what: str) -> str:
    """``more than WHAT (difference)`` or ``less than WHAT (...)`` only when the paired
    difference's interval excludes 0 (rule 2); ``against WHAT (no clear difference: ...)``
    otherwise; ``against WHAT`` alone below the minimum of samples (the sentence says so)."""
    if d["direction"] == "more":
        return f"more than {what} ({difference_text(d)})"
    if d["direction"] == "less":
        return f"less than {what} ({difference_text(d)})"
    if d["direction"] == "same":
        return f"against {what} (no clear difference: {difference_text(d)})"
    return f"against {what}"


def render_worth(nb: dict) -> list[str]:
    """The markdown of the 'what sharing is worth' sections."""
    L = ["## 9. What sharing is worth: queries, a death, a late joiner\n"]
    samples = nb.get("samples", nb["seeds"] * nb["datasets"])
    qdirs = and_list(f"`{q['dir']}/` (seed {q['seed']})" for q in nb["query_datasets"])
    budgets = nb.get("budgets", {})
    sizes = list(nb["curves"]["unseen"])
    b_any = budgets.get(sizes[-1]) if sizes else None
    budget_note = ""
    if b_any:
        budget_note = (f" Their budgets (in the table below by team size): a robot's memory holds at most "
                       f"{b_any['robot_limit']} nodes, so a team of n at most n x {b_any['robot_limit']}; the central "
                       f"memory is one memory of at most {b_any['central_limit']} nodes whatever the team's size, so "
                       f"it holds a fraction of the team's budget; the raw-frame bound holds every training frame.")
    L.append(f"Held-out queries: every {nb['stride']}th frame of a query dataset recorded with another seed for "
             f"each training dataset ({qdirs}): "
             f"the same places seen anew, never a training frame; {nb['queries_per_area']} queries of each area. "
             f"A query of area k is **recognised** by a memory when its best node's dominant "
             f"provenance is area k's robot; it is **placed** when, beside that, the node's place (the pose of its "
             f"nearest training frame from that robot) is within {nb['place']['metres']:g} m and "
             f"{nb['place']['degrees']:g} degrees of the query's pose. The team answers with the robot whose best "
             f"node is nearest; the **expert rate** is the share of area-k queries it answers through area k's "
             f"robot. Intervals: {LEVEL:.0%} over n = {samples} samples ({plural(nb['seeds'], 'learning seed')} x "
             f"{plural(nb['datasets'], 'training dataset')}), so they include the world's variation between "
             f"recordings. Baselines, learned in the same runs: **no sharing** (each robot's memory fed only its own "
             f"frames, from the same start nodes) and a **central** memory fed every broadcast keyframe; the "
             f"**raw-frame bound** answers with the nearest training frame of all of the team's robots."
             f"{budget_note} A comparison below says more or less only where the {LEVEL:.0%} interval of the "
             f"paired difference (same seed, same dataset; means over periods) excludes 0; with fewer than "
             f"{nb.get('min_samples', MIN_SAMPLES)} samples it gives the numbers and no verdict.\n")
    if budgets:
        equal = any("equal_nodes" in b for b in budgets.values())
        L.append("| team | the team's nodes (limit) | central memory's nodes (limit) | raw-frame bound's frames |"
                 + (" equal-budget baseline |" if equal else ""))
        L.append("|---|---|---|---|" + ("---|" if equal else ""))
        for n, b in budgets.items():
            row = (f"| {n} | {fmt(b['team_nodes'], 0)} ({b['team_limit']}) | "
                   + (f"{fmt(b['central_nodes'], 0)} ({b['central_limit']})" if b.get("central_limit") else "n/a")
                   + f" | {fmt(b['bound_frames'], 0)} |")
            if equal:
                row += (f" {b['equal_model']}, {fmt(b['equal_nodes'], 0)} nodes |" if "equal_nodes" in b else " n/a |")
            L.append(row)
        L.append("")
    L.append("![what sharing is worth](worth_vs_period.png)\n")
    cols = [k for k in TABLE if any(nb["curves"].get(k) or ())]
    L.append("| team | period | " + " | ".join(MEASURES[k] for k in cols) + " |")
    L.append("|---" * (len(cols) + 2) + "|")
    for n, c in nb["curves"]["unseen"].items():
        for k, p in enumerate(c["periods"]):
            L.append(f"| {n} | {p} | " + " | ".join(_cell_or_na(nb, key, n, k) for key in cols) + " |")
    L.append("")
    # What the numbers say, team size by team size.
    for n in nb["curves"]["unseen"]:
        unseen, ns_unseen = _mean_over_periods(nb, "unseen", n), _mean_over_periods(nb, "ns_unseen", n)
        team, ns_team = _mean_over_periods(nb, "team", n), _mean_over_periods(nb, "ns_team", n)
        central = _mean_over_periods(nb, "central", n) if n in nb["curves"]["central"] else float("nan")
        expert, ns_expert = _mean_over_periods(nb, "expert", n), _mean_over_periods(nb, "ns_expert", n)
        place, ns_place = _mean_over_periods(nb, "team_place", n), _mean_over_periods(nb, "ns_team_place", n)
        central_place = (_mean_over_periods(nb, "central_place", n) if n in nb["curves"].get("central_place", {})
                         else float("nan"))
        bound = nb["bound"][n]
        cmp = nb.get("comparisons", {}).get(n, {})
        bw = _budget_words(nb, n)
        text = (f"- Team of {n}, means over periods: each robot recognises {fmt(unseen)}% of its teammates' "
                f"areas' queries with sharing and {fmt(ns_unseen)}% without (a lone memory has no node of a "
                f"teammate's provenance, so it cannot recognise their areas). The team{bw['team']} recognises "
                f"{fmt(team)}%, ")
        na = {"direction": "unknown", "n": 0}
        lone = f"the lone robots' {fmt(ns_team)}%"
        cen = f"the central memory's{bw['central']} {fmt(central)}%"
        text += f"{_against(cmp.get('team_vs_lone', na), lone)}, and {_against(cmp.get('team_vs_central', na), cen)}"
        if "team_vs_equal" in cmp:
            eq = f"the equal-budget baseline's{bw['equal']} {fmt(_mean_over_periods(nb, 'equal', n))}%"
            text += f", and {_against(cmp['team_vs_equal'], eq)}"
        text += f"; the raw-frame bound{bw['bound']} recognises {fmt(bound['recognition'])}%. "
        lone = f"the lone robots' {fmt(ns_place)}%"
        cen = f"the central memory's {fmt(central_place)}%"
        text += (f"Place recall: the team {fmt(place)}%, {_against(cmp.get('place_vs_lone', na), lone)}, and "
                 f"{_against(cmp.get('place_vs_central', na), cen)}")
        if "place_vs_equal" in cmp:
            eq = f"the equal-budget baseline's {fmt(_mean_over_periods(nb, 'equal_place', n))}%"
            text += f", and {_against(cmp['place_vs_equal'], eq)}"
        text += f"; the raw-frame bound's {fmt(bound['place_recall'])}%."
        fewest = min((c["n"] for c in cmp.values()), default=0)
        if cmp and not enough(fewest):
            text += f" On these differences: {few(fewest)}."
        d = cmp.get("expert_vs_lone", na)
        text += (f" With and without sharing: the expert answers {fmt(expert)}% of the queries of its area with "
                 f"sharing and {fmt(ns_expert)}% without; ")
        text += {"less": f"sharing takes answers away from the expert ({difference_text(d)})",
                 "more": f"sharing gives the expert more of its area's answers ({difference_text(d)})",
                 "same": f"no clear difference ({difference_text(d)})",
                 "few": f"{few(d.get('n'))}", "about": "about the same",
                 "unknown": "not measured"}[d["direction"]]
        L.append(text + ".")
    for key, label in (("unseen", "Recognition of teammates' areas"), ("team", "Team recognition"),
                       ("expert", "The expert rate")):
        rows = nb["trends"][key]
        if rows and all(r["direction"] == "few" for r in rows):
            L.append(f"- {label} against period: rho " + ", ".join(f"{fmt(r['rho'], 2)} ({teams([r['team_size']])})"
                                                                   for r in rows)
                     + f"; {few(min(r.get('n', 0) for r in rows))}.")
            continue
        parts = [f"{SHORT_VERDICT[r['direction']]} for a team of {r['team_size']} (rho {fmt(r['rho'], 2)}, "
                 f"{LEVEL:.0%} interval {fmt(r['lo'], 2)} to {fmt(r['hi'], 2)})" for r in rows]
        L.append(f"- {label} against period: " + "; ".join(parts) + ".")
    falls = [r["team_size"] for r in nb["trends"]["unseen"] if r["direction"] == "falls"]
    rises = [r["team_size"] for r in nb["trends"]["unseen"] if r["direction"] == "rises"]
    if falls:
        L.append(f"\nWhy, from the memories ({teams(falls)}, where recognition of teammates' areas falls "
                 "with period): a memory holds a bounded number of nodes, and each keyframe it accepts moves its "
                 "winner towards a teammate's view and hands it that teammate's provenance; the more often keyframes "
                 "come, the more teammate-dominated nodes a memory holds when it is asked (the teammate % of "
                 "section 1), and those nodes are the only ones that can recognise an area the robot never saw.")
    if rises:
        L.append(f"\nFor {teams(rises)} recognition of teammates' areas rises with period, against the "
                 "teammate %: the keyframes received at long periods are fewer but survive longer in memory.")
    L.append("")
    L += _expert_section(nb)
    m = nb["matrix"]
    L.append(f"![recognition matrix](recognition_matrix.png)\n\nRecognition matrix of a team of {m['team_size']} "
             f"(rows: the robot asked; columns: the area of the query; mean over {plural(samples, 'sample')}), at "
             f"periods {and_list(m['periods'])}, with sharing. Off the diagonal it is the team's knowledge of areas a "
             f"robot never saw; without sharing it is 0 there.\n")
    L += _death_section(nb)
    L += _join_section(nb)
    L += _bandwidth_section(nb)
    L += _one_pass_section(nb)
    return L


def _expert_section(nb) -> list[str]:
    """The paper's expert claim, measured as the paper states it."""
    ev = nb.get("expert_vs_others")
    if not ev or not ev["cells"]:
        return []
    L = ["### The expert, as the paper states it\n",
         "The paper: 'in the case of a general scene identification query sent to all the robots, the one with the "
         "original data (the expert) is more likely to respond with the best match'. Measured that way (the "
         "team's answer is the robot whose best node is nearest, asked anew of each run's saved memories), per "
         "team size, period and area: the share of the area's queries answered by its expert against each other "
         "robot, paired by sample. This is the paper's comparison; the with/without-sharing comparison above "
         "(the expert rate with sharing against the lone robots') is another, named as such.\n",
         "| team | period | areas | expert's share (range over areas) | the next robot's share (range) | "
         "areas where the expert leads every other robot (each interval above 0) |", "|---|---|---|---|---|---|"]
    groups = {}
    for c in ev["cells"]:
        groups.setdefault((c["team_size"], c["period"]), []).append(c)
    for (n, p), cells in sorted(groups.items()):
        ex = [c["share"][c["expert"]] for c in cells]
        nx = [c["next_share"] for c in cells]
        beats = sum(c["verdict"] == "beats" for c in cells)
        judged = [c for c in cells if c["verdict"] != "few"]
        verdict = (f"{beats} of {len(cells)}" if judged else FEW)
        L.append(f"| {n} | {p} | {len(cells)} | {fmt(np.mean(ex), 0)} ({fmt(min(ex), 0)}-{fmt(max(ex), 0)}) | "
                 f"{fmt(np.mean(nx), 0)} ({fmt(min(nx), 0)}-{fmt(max(nx), 0)}) | {verdict} |")
    cells = ev["cells"]
    judged = [c for c in cells if c["verdict"] != "few"]
    text = (f"\nOver the {plural(len(cells), 'cell')} (team size x period x area) the expert answers "
            f"{fmt(min(c['share'][c['expert']] for c in cells), 0)}-"
            f"{fmt(max(c['share'][c['expert']] for c in cells), 0)}% of its area's queries, the other robot that "
            f"answers most {fmt(min(c['next_share'] for c in cells), 0)}-"
            f"{fmt(max(c['next_share'] for c in cells), 0)}%. ")
    if not judged:
        text += f"Whether the expert is more likely to answer: {few(ev['samples'])} in every cell."
    else:
        beats = sum(c["verdict"] == "beats" for c in judged)
        beaten = sum(c["verdict"] == "beaten" for c in judged)
        unclear = len(judged) - beats - beaten
        text += (f"By the rule (each difference's interval above 0), the expert answers more often than every other "
                 f"robot in {beats} of {plural(len(judged), 'cell')} with a verdict")
        if beats == len(judged):
            text += ": the paper's claim holds in every cell, with sharing"
        text += (f"; another robot answers more often in {beaten}" if beaten else "")
        text += (f"; no clear difference with at least one robot in {unclear}" if unclear else "")
        text += "."
    L.append(text + "\n")
    return L


def _death_section(nb) -> list[str]:
    if not nb["deaths"]:
        return []
    L = ["### A robot's death\n", "![retention](retention.png)\n"]
    d0 = nb["deaths"][0]
    L.append(f"{d0['robot']} ({d0['area']}) dies at round {d0['round']}. From then on it sends nothing and receives "
             f"nothing; the survivors' recognition of its area (and their RMS distance to its queries) is traced "
             f"against its own memory at death. Half-life: rounds until the survivors' mean recognition first "
             f"falls to half of its value at the death.\n")
    L.append("| team | period | dead robot's own recognition at death | survivors at death | survivors at the end "
             "| survivors' RMS at death / end (dead robot's own) | halved | median half-life |")
    L.append("|---|---|---|---|---|---|---|---|")
    for r in nb["deaths"]:
        half = f"{r['median_half_life']:.0f} rounds" if r["median_half_life"] is not None else "never"
        L.append(f"| {r['team_size']} | {r['period']} | {fmt(r['own_at_death'])}% | {fmt(r['at_death'])}% | "
                 f"{fmt(r['at_end'])}% | {fmt(r['rms_at_death'], 3)} / {fmt(r['rms_at_end'], 3)} "
                 f"({fmt(r['own_rms_at_death'], 3)}) | {r['halved']} of {r['samples']} | {half} |")
    halved = sum(r["halved"] for r in nb["deaths"])
    total = sum(r["samples"] for r in nb["deaths"])
    L.append("")
    if halved:
        L.append(f"The survivors' recognition of the dead robot's area falls to half of its value at the death before "
                 f"the run ends in {halved} of {plural(total, 'sample')} ({portion(halved, total)}); in the others "
                 f"what the team knew of the area outlives the robot to the end of the run.")
    else:
        L.append(f"The survivors' recognition of the dead robot's area does not fall to half of its value at the "
                 f"death before the run ends in any of the {plural(total, 'sample')}: what the team knew of the area "
                 f"outlives the robot to the end of every run.")
    faster = []
    for n, c in sorted(nb.get("death_comparisons", {}).items()):
        rows = [r for r in nb["deaths"] if r["team_size"] == n]
        short, long_ = rows[0], rows[-1]
        d = c["difference"]
        counts = (f"{short['halved']} of {short['samples']} at period {short['period']}, {long_['halved']} of "
                  f"{long_['samples']} at period {long_['period']}")
        if d["direction"] == "few":
            L.append(f"In a team of {n} it halves in {counts}: {few(d['n'])}.")
            continue
        if not short["halved"] and not long_["halved"]:
            L.append(f"In a team of {n} it halves in none of the samples at either period.")
            continue
        how = {"more": "more often at the shortest period than at the longest",
               "less": "less often at the shortest period than at the longest",
               "same": "with no clear difference between the shortest and the longest period"}.get(
            d["direction"], "with no clear difference")
        L.append(f"In a team of {n} it halves {how} ({counts}; the difference of the shares, paired by sample, "
                 f"{difference_text(d, 2, unit='')}).")
        if d["direction"] == "more":
            faster.append(n)
    if faster:
        L.append(f"Why, from the memories ({teams(faster)}): after the death nobody sends fresh keyframes of "
                 f"the area, and every input a survivor learns moves its winner by eps_b; at a short period the "
                 f"survivors learn more keyframes of each other per round, so the dead robot's nodes are taken over "
                 f"sooner, while at a long period they are relayed and overwritten rarely and live longer.")
    L.append("")
    return L


def _join_section(nb) -> list[str]:
    if not nb["joins"]:
        return []
    L = ["### A late joiner\n"]
    j0 = nb["joins"][0]
    joiners = and_list(sorted({f"{r['robot']} in a team of {r['team_size']}" for r in nb["joins"]}))
    L.append(f"The last robot of the team ({joiners}) joins at round {j0['round']} from two noise nodes; rounds "
             f"until it first recognises at "
             f"least {j0['threshold']:.0%} of a teammate's area's queries (the queries are asked every "
             f"{j0['resolution']} rounds, so that is the resolution: a smaller difference is about the same):\n")
    L.append("| team | period | areas learned (of area x sample pairs) | median rounds |")
    L.append("|---|---|---|---|")
    for r in nb["joins"]:
        med = f"{r['median_rounds']:.0f}" if r["median_rounds"] is not None else "n/a"
        L.append(f"| {r['team_size']} | {r['period']} | {r['learned']} of {r['pairs']} | {med} |")
    for n, c in sorted(nb.get("join_comparisons", {}).items()):
        rows = [r for r in nb["joins"] if r["team_size"] == n]
        fast, slow = rows[0], rows[-1]
        if fast["median_rounds"] is None or slow["median_rounds"] is None:
            continue
        d = c["difference"]
        word = say(d, more="rarer keyframes make it slower", less="rarer keyframes make it faster",
                   same="no clear difference", about=f"about the same (a difference under the {j0['resolution']}-round "
                                                     f"resolution)", few_words=few(d["n"]))
        L.append(f"\nTeam of {n}: the joiner needs a median of {fast['median_rounds']:.0f} rounds at period "
                 f"{fast['period']} and {slow['median_rounds']:.0f} at period {slow['period']} (per sample, the "
                 f"longer period minus the shorter: {difference_text(d, 0, unit=' rounds')}): {word}.")
    L.append("")
    return L


def _bandwidth_section(nb) -> list[str]:
    enc = nb.get("encoding", "not recorded")
    L = ["### Bandwidth\n",
         f"Bytes a robot sends per second of simulated time, its keyframe messages **as encoded: {enc}**, against "
         "streaming its 80x60 grey video at the dataset's frame rate, raw and as PNG frames. Beside them, the "
         "same keyframes' pixels alone, as binary float32 and as uint8, without header or provenance: what a "
         "binary encoding would cost at least (references computed here, not an encoding the runs used):\n",
         "| period | bytes per message | bytes/s sent | raw video bytes/s | PNG video bytes/s | vs raw | vs PNG | "
         "float32 pixels vs raw | uint8 pixels vs raw |", "|---|---|---|---|---|---|---|---|---|"]
    for r in nb["bandwidth"]:
        L.append(f"| {r['period']} | {fmt(r.get('bytes_per_message'), 0)} | {r['bytes_per_s']:.0f} | "
                 f"{r['raw_video_bytes_per_s']:.0f} | {r['png_video_bytes_per_s']:.0f} | {r['vs_raw']:.3f} | "
                 f"{r['vs_png']:.3f} | {fmt(r.get('float32_pixels_vs_raw'), 3)} | {fmt(r.get('uint8_pixels_vs_raw'), 3)} |")
    L.append("")
    return L


def _one_pass_section(nb) -> list[str]:
    op = nb["one_pass"]
    if not op:
        return []
    L = ["### The paper's walk: one pass of the route\n",
         "![one pass](figure5_one_pass.png)\n",
         "The paper's videos were single walks; our patrols drive their route about twice in a recording. The grid "
         f"again on recordings of the same seeds that drive the route {op['laps']:g} time{'s' if op['laps'] != 1 else ''}:\n",
         "| team | share % trend, two laps | share % trend, one pass | teammates' areas recognised, one pass |",
         "|---|---|---|---|"]
    same = changed = 0
    for two, one, unseen in zip(op["share_two_laps"], op["share"], op["unseen"]):
        L.append(f"| {two['team_size']} | {SHORT_VERDICT[two['direction']]} (rho {fmt(two['rho'], 2)}) | "
                 f"{SHORT_VERDICT[one['direction']]} (rho {fmt(one['rho'], 2)}) | "
                 f"{SHORT_VERDICT[unseen['direction']]} (rho {fmt(unseen['rho'], 2)}) |")
        if "few" not in (two["direction"], one["direction"]):
            same += two["direction"] == one["direction"]
            changed += two["direction"] != one["direction"]
    n = same + changed
    L.append("")
    if not n:
        L.append(f"Whether one pass turns the share trend around: {FEW}.\n")
    else:
        L.append((f"One pass leaves the direction of the share trend as it was for every team size with a verdict "
                  f"({n})." if not changed else
                  f"One pass changes the direction of the share trend for {changed} of {plural(n, 'team size')} "
                  f"with a verdict.") + "\n")
    return L


__all__ = ["worth_numbers", "render_worth", "run_measures", "measure_curves", "sample_measures", "expert_numbers",
           "MEASURES", "EQUAL_BUDGET"]
