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

from sim.dataset import open_dataset
from team.experiments.queries import QuerySet, raw_frame_bound
from team.experiments.report import (LEVEL, SHARE_TOL, SHORT_VERDICT, _and, _fmt, _interval, _portion, compare,
                                     direction, trend_rows)
from team.experiments.sweep import curves, team_of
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
}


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
    return out


def measure_curves(results: dict, specs, key: str) -> dict:
    """{team size: (periods [P], values [samples, P])} of one run measure, as
    :func:`team.experiments.sweep.curves` gives for a result key; runs without the measure
    (a central-memory measure of a run without one) are left out."""
    measures = {s.name: run_measures(results[s.name]) for s in specs}
    return curves(measures, [s for s in specs if key in measures[s.name]], key)


# ------------------------------------------------------------------ numbers


def _cells(curve_set: dict, rng) -> dict:
    return {n: {"periods": periods.astype(int).tolist(),
                "cells": [_interval(np.clip(v[:, k], 0, 100), rng) for k in range(v.shape[1])]}
            for n, (periods, v) in curve_set.items()}


def _bounds(out: Path, training: dict, dirs, sizes, stride: int) -> dict:
    """The raw-frame bound per team size, averaged over the datasets."""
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
                "rms": _mean(_mean(b["rms"].values()) for b in bs), "datasets": len(bs)}
            for n, bs in per.items()}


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
    groups = {}
    for s in specs:
        groups.setdefault((len(s.team), s.period), []).append(results[s.name]["event_measures"]["deaths"][0])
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
                     "halved": len(halved), "median_half_life": float(np.median(halved)) if halved else None})
    return rows


def _join_numbers(results: dict, specs) -> list[dict]:
    groups, resolution = {}, {}
    for s in specs:
        groups.setdefault((len(s.team), s.period), []).append(results[s.name]["event_measures"]["joins"][0])
        resolution[(len(s.team), s.period)] = results[s.name]["queries"]["every"]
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
                     "threshold": joins[0]["threshold"], "resolution": resolution[(n, p)]})
    return rows


def _bandwidth(results: dict, grid) -> list[dict]:
    by_period = {}
    for s in grid:
        bw = results[s.name]["bandwidth"]
        for entry in bw["robots"].values():
            if "vs_raw_video" in entry:
                by_period.setdefault(s.period, []).append(entry)
    return [{"period": p, "bytes_per_s": _mean(e["bytes_per_s"] for e in es),
             "raw_video_bytes_per_s": _mean(e["raw_video_bytes_per_s"] for e in es),
             "png_video_bytes_per_s": _mean(e["png_video_bytes_per_s"] for e in es),
             "vs_raw": _mean(e["vs_raw_video"] for e in es), "vs_png": _mean(e["vs_png_video"] for e in es)}
            for p, es in sorted(by_period.items())]


WORTH_SEED = 2014  # this part's own bootstrap stream: fixed, so the report is reproducible


def worth_numbers(out: Path, results: dict, runs: dict, training: dict, dirs, rng=None) -> dict:
    """Every number of the report's 'what sharing is worth' sections (and its figures)."""
    out = Path(out)
    rng = np.random.default_rng(np.random.SeedSequence(WORTH_SEED)) if rng is None else rng
    grid = runs["grid"]
    sizes = sorted({len(s.team) for s in grid})
    periods = sorted({s.period for s in grid})
    stride = grid[0].query_stride
    nb = {"datasets": len(dirs), "seeds": len({s.seed for s in grid}), "level": LEVEL,
          "query_frames": results[grid[0].name]["queries"]["frames"], "stride": stride,
          "queries_per_area": results[grid[0].name]["queries"]["frames"] // len(grid[0].team),
          "place": results[grid[0].name]["queries"]["place_threshold"],
          "query_datasets": [{"dir": d["queries"], "seed": d["query_seed"]} for d in dirs]}
    nb["curves"] = {key: _cells(measure_curves(results, grid, key), rng) for key in MEASURES}
    nb["trends"] = {key: trend_rows(measure_curves(results, grid, key), rng) for key in ("unseen", "team", "expert")}
    nb["bound"] = _bounds(out, training, dirs, sizes, stride)
    shown = sorted({periods[0], periods[len(periods) // 2], periods[-1]})
    nb["matrix"] = {"team_size": sizes[-1], "periods": shown, "by_period": _matrix(results, grid, sizes[-1], shown)}
    nb["deaths"] = _death_numbers(results, runs["deaths"]) if runs["deaths"] else []
    nb["joins"] = _join_numbers(results, runs["joins"]) if runs["joins"] else []
    nb["bandwidth"] = _bandwidth(results, grid)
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


def render_worth(nb: dict) -> list[str]:
    """The markdown of the 'what sharing is worth' sections."""
    L = ["## 9. What sharing is worth: queries, a death, a late joiner\n"]
    samples = nb["seeds"] * nb["datasets"]
    qdirs = _and(f"`{q['dir']}/` (seed {q['seed']})" for q in nb["query_datasets"])
    L.append(f"Held-out queries: every {nb['stride']}th frame of a query dataset recorded with another seed for "
             f"each training dataset ({qdirs}): "
             f"the same places seen anew, never a training frame; {nb['queries_per_area']} queries of each area. "
             f"A query of area k is **recognised** by a memory when its best node's dominant "
             f"provenance is area k's robot; it is **placed** when, beside that, the node's place (the pose of its "
             f"nearest training frame from that robot) is within {nb['place']['metres']:g} m and "
             f"{nb['place']['degrees']:g} degrees of the query's pose. The team answers with the robot whose best "
             f"node is nearest; the **expert rate** is the share of area-k queries it answers through area k's "
             f"robot. Intervals: {LEVEL:.0%} over n = {samples} samples ({nb['seeds']} learning seeds x "
             f"{nb['datasets']} training dataset{'s' if nb['datasets'] != 1 else ''}), so they include the "
             f"world's variation between recordings. Baselines, learned in the same runs: **no sharing** (each "
             f"robot's memory fed only its own frames, from the same start nodes) and a **central** memory fed "
             f"every broadcast keyframe; the **raw-frame bound** answers with the nearest training frame of all "
             f"of the team's robots.\n")
    L.append("![what sharing is worth](worth_vs_period.png)\n")
    L.append("| team | period | " + " | ".join(MEASURES[k] for k in ("unseen", "team", "ns_team", "central",
                                                                      "expert", "ns_expert")) + " |")
    L.append("|---" * 8 + "|")
    for n, c in nb["curves"]["unseen"].items():
        for k, p in enumerate(c["periods"]):
            row = [_cell(nb["curves"][key][n]["cells"][k]) if n in nb["curves"][key] else "n/a"
                   for key in ("unseen", "team", "ns_team", "central", "expert", "ns_expert")]
            L.append(f"| {n} | {p} | " + " | ".join(row) + " |")
    L.append("")
    # What the numbers say, team size by team size.
    for n in nb["curves"]["unseen"]:
        unseen, ns_unseen = _mean_over_periods(nb, "unseen", n), _mean_over_periods(nb, "ns_unseen", n)
        team, ns_team = _mean_over_periods(nb, "team", n), _mean_over_periods(nb, "ns_team", n)
        central = _mean_over_periods(nb, "central", n) if n in nb["curves"]["central"] else float("nan")
        expert, ns_expert = _mean_over_periods(nb, "expert", n), _mean_over_periods(nb, "ns_expert", n)
        bound = nb["bound"][n]
        L.append(f"- Team of {n}, means over periods: each robot recognises {_fmt(unseen)}% of its teammates' "
                 f"areas' queries with sharing and {_fmt(ns_unseen)}% without (a lone memory has no node of a "
                 f"teammate's provenance, so it cannot recognise their areas). The team recognises {_fmt(team)}%, "
                 f"{compare(team, ns_team, 'more than', 'less than', 'about as much as', rel_tol=0, abs_tol=SHARE_TOL)} "
                 f"the lone robots' {_fmt(ns_team)}%, and "
                 f"{compare(team, central, 'more than', 'less than', 'about as much as', rel_tol=0, abs_tol=SHARE_TOL)} "
                 f"the central memory's {_fmt(central)}%; the raw-frame bound is {_fmt(bound['recognition'])}% "
                 f"(place recall {_fmt(bound['place_recall'])}%, against the team's "
                 f"{_fmt(_mean_over_periods(nb, 'team_place', n))}%). The expert answers "
                 f"{_fmt(expert)}% of the queries of its area with sharing and {_fmt(ns_expert)}% without: sharing "
                 + ("leaves the expert's answer as it was" if abs(expert - ns_expert) <= SHARE_TOL else
                    "takes answers away from the expert" if expert < ns_expert else
                    "gives the expert more of its area's answers")
                 + ".")
    for key, label in (("unseen", "Recognition of teammates' areas"), ("team", "Team recognition"),
                       ("expert", "The expert rate")):
        rows = nb["trends"][key]
        parts = [f"{SHORT_VERDICT[r['direction']]} for a team of {r['team_size']} (rho {_fmt(r['rho'], 2)}, "
                 f"{LEVEL:.0%} interval {_fmt(r['lo'], 2)} to {_fmt(r['hi'], 2)})" for r in rows]
        L.append(f"- {label} against period: " + "; ".join(parts) + ".")
    falls = [r["team_size"] for r in nb["trends"]["unseen"] if r["direction"] == "falls"]
    rises = [r["team_size"] for r in nb["trends"]["unseen"] if r["direction"] == "rises"]
    if falls:
        L.append(f"\nWhy, from the memories (teams of {_and(falls)}, where recognition of teammates' areas falls "
                 "with period): a memory holds a bounded number of nodes, and each keyframe it accepts moves its "
                 "winner towards a teammate's view and hands it that teammate's provenance; the more often keyframes "
                 "come, the more teammate-dominated nodes a memory holds when it is asked (the teammate % of "
                 "section 1), and those nodes are the only ones that can recognise an area the robot never saw.")
    if rises:
        L.append(f"\nFor teams of {_and(rises)} recognition of teammates' areas rises with period, against the "
                 "teammate %: the keyframes received at long periods are fewer but survive longer in memory.")
    L.append("")
    m = nb["matrix"]
    L.append(f"![recognition matrix](recognition_matrix.png)\n\nRecognition matrix of a team of {m['team_size']} "
             f"(rows: the robot asked; columns: the area of the query; mean over {samples} samples), at periods "
             f"{_and(m['periods'])}, with sharing. Off the diagonal it is the team's knowledge of areas a robot "
             f"never saw; without sharing it is 0 there.\n")
    L += _death_section(nb)
    L += _join_section(nb)
    L += _bandwidth_section(nb)
    L += _one_pass_section(nb)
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
        L.append(f"| {r['team_size']} | {r['period']} | {_fmt(r['own_at_death'])}% | {_fmt(r['at_death'])}% | "
                 f"{_fmt(r['at_end'])}% | {_fmt(r['rms_at_death'], 3)} / {_fmt(r['rms_at_end'], 3)} "
                 f"({_fmt(r['own_rms_at_death'], 3)}) | {r['halved']} of {r['samples']} | {half} |")
    halved = sum(r["halved"] for r in nb["deaths"])
    total = sum(r["samples"] for r in nb["deaths"])
    L.append("")
    L.append(f"The survivors' recognition of the dead robot's area falls to half of its value at the death before "
             f"the run ends in {halved} of {total} samples ({_portion(halved, total)}); in the others what the team "
             f"knew of the area outlives the robot to the end of the run.")
    by_team = {}
    for r in nb["deaths"]:
        by_team.setdefault(r["team_size"], []).append(r)
    faster = []
    for n, rows in sorted(by_team.items()):
        short, long_ = rows[0], rows[-1]
        if len(rows) < 2:
            continue
        how = compare(short["halved"] / short["samples"], long_["halved"] / long_["samples"], "more often",
                      "less often", "about as often", rel_tol=0, abs_tol=0.15)
        L.append(f"In a team of {n} it halves {how} at period {short['period']} ({short['halved']} of "
                 f"{short['samples']}) than at period {long_['period']} ({long_['halved']} of {long_['samples']}).")
        if how == "more often":
            faster.append(n)
    if faster:
        L.append(f"Why, from the memories (teams of {_and(faster)}): after the death nobody sends fresh keyframes of "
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
    joiners = _and(sorted({f"{r['robot']} in a team of {r['team_size']}" for r in nb["joins"]}))
    L.append(f"The last robot of the team ({joiners}) joins at round {j0['round']} from two noise nodes; rounds "
             f"until it first recognises at "
             f"least {j0['threshold']:.0%} of a teammate's area's queries (the queries are asked every "
             f"{j0['resolution']} rounds, so that is the resolution):\n")
    L.append("| team | period | areas learned (of area x sample pairs) | median rounds |")
    L.append("|---|---|---|---|")
    for r in nb["joins"]:
        med = f"{r['median_rounds']:.0f}" if r["median_rounds"] is not None else "n/a"
        L.append(f"| {r['team_size']} | {r['period']} | {r['learned']} of {r['pairs']} | {med} |")
    by_team = {}
    for r in nb["joins"]:
        by_team.setdefault(r["team_size"], []).append(r)
    for n, rows in by_team.items():
        fast, slow = rows[0], rows[-1]
        if fast["median_rounds"] is not None and slow["median_rounds"] is not None and len(rows) > 1:
            L.append(f"\nTeam of {n}: the joiner needs a median of {fast['median_rounds']:.0f} rounds at period "
                     f"{fast['period']} and {slow['median_rounds']:.0f} at period {slow['period']}: "
                     + compare(slow["median_rounds"], fast["median_rounds"], "rarer keyframes make it slower",
                               "rarer keyframes make it faster", "about the same",
                               abs_tol=fast["resolution"]) + ".")
    L.append("")
    return L


def _bandwidth_section(nb) -> list[str]:
    L = ["### Bandwidth\n",
         "Bytes a robot sends per second of simulated time (its keyframe messages as encoded), against streaming "
         "its 80x60 grey video at the dataset's frame rate, raw and as PNG frames:\n",
         "| period | bytes/s sent | raw video bytes/s | PNG video bytes/s | vs raw | vs PNG |", "|---|---|---|---|---|---|"]
    for r in nb["bandwidth"]:
        L.append(f"| {r['period']} | {r['bytes_per_s']:.0f} | {r['raw_video_bytes_per_s']:.0f} | "
                 f"{r['png_video_bytes_per_s']:.0f} | {r['vs_raw']:.3f} | {r['vs_png']:.3f} |")
    L.append("")
    return L


def _one_pass_section(nb) -> list[str]:
    op = nb["one_pass"]
    if not op:
        return []
    L = ["### The paper's walk: one pass of the route\n",
         "![one pass](figure5_one_pass.png)\n",
         "The paper's videos were single walks; our patrols drive their route about twice in a recording. The grid "
         f"again on recordings of the same seeds that drive the route {op['laps']:g} time(s):\n",
         "| team | share % trend, two laps | share % trend, one pass | teammates' areas recognised, one pass |",
         "|---|---|---|---|"]
    same = 0
    for two, one, unseen in zip(op["share_two_laps"], op["share"], op["unseen"]):
        L.append(f"| {two['team_size']} | {SHORT_VERDICT[two['direction']]} (rho {_fmt(two['rho'], 2)}) | "
                 f"{SHORT_VERDICT[one['direction']]} (rho {_fmt(one['rho'], 2)}) | "
                 f"{SHORT_VERDICT[unseen['direction']]} (rho {_fmt(unseen['rho'], 2)}) |")
        same += two["direction"] == one["direction"]
    n = len(op["share"])
    L.append("")
    L.append(("One pass leaves the direction of the share trend as it was for every team size." if same == n else
              f"One pass changes the direction of the share trend for {n - same} of {n} team sizes.") + "\n")
    return L


__all__ = ["worth_numbers", "render_worth", "run_measures", "measure_curves", "direction"]
