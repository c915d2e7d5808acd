"""The numbers of a reproduction's report: every number ``report.md`` states, from the runs.

:func:`report_numbers` computes them from the run results (and, where a number needs them,
the run directories) into a plain dict: trends, team-size effect, share measures, fits,
flows of foreign nodes, agreement of provenance and appearance, the blind robot, fill
rounds, the GNG parameters of the runs' own config. The report's words are in
:mod:`team.experiments.report_sections`, its figures and files in
:mod:`team.experiments.report`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from memory import FRAME_SHAPE, NOISE_SOURCE, GNGParams, load_memory_arrays
from team.experiments.fits import FIT_METHOD_NOTE, fit_curves, rank_fits
from team.experiments.observers import LATE_FRACTION
from team.experiments.stats import SHARE_BOUNDS
from team.experiments.runner import config_memory_spec, memory_label
from team.experiments.sweep import curves
from team.experiments.wording import (BOOTSTRAP, LEVEL, MIN_SAMPLES, R2_TOL, SHARE_TOL, difference,
                                      difference_direction, enough, finite, share_interval, trend)

# The paper's own numbers (section 4), quoted for comparison.
PAPER_LOG_R2 = {2: 0.8, 3: 0.6, 4: 0.2, 5: 0.8}  # log fits' R^2 by team size
PAPER_LOG_R2_OVER = {2, 5}  # "over 0.8 for the 2 and 5 robot case"
PAPER_RANKING = ["poly3", "log", "power", "exp", "linear"]  # the paper's ranking of the fitted models
PAPER_GNG = {"max_nodes": 50, "insert_every": 5, "eps_b": 0.95, "eps_n": 0.001, "max_edge_age": 2,
             "error_decay": 0.005}  # the paper gives no alpha and no frame-skip threshold
FRITZKE_ALPHA = 0.5  # Fritzke's default error cut on insertion

MIXED_BELOW = 0.8  # a node whose largest provenance component is under this is "mixed"
MEMORY_FIGURES = (1, 3, 5)  # robots whose memory graphs the report shows


def report_rngs():
    """The report's two generators: (the numbers' bootstraps, the figures' bands)."""
    # The report's own streams (bootstrap of numbers, then of figure bands): fixed, so a
    # report is reproducible; never numpy's global generator.
    numbers, figures = np.random.SeedSequence(2012).spawn(2)
    return np.random.default_rng(numbers), np.random.default_rng(figures)


def sample_of(spec) -> tuple:
    """The sample a run belongs to: (training dataset, learning seed)."""
    return (spec.tags.get("dataset", 0), spec.seed)


def sample_curves(results, specs, key: str = "team_share_percent") -> dict:
    """{team size: (periods [P], samples [S], values [S, P])}, as
    :func:`team.experiments.sweep.curves` gives them but with each row's sample named
    (:func:`sample_of`), so that two measures are paired sample by sample."""
    table = {}
    for spec in specs:
        table.setdefault(len(spec.team), {}).setdefault(spec.period, {})[sample_of(spec)] = results[spec.name][key]
    out = {}
    for n, by_period in sorted(table.items()):
        periods = sorted(by_period)
        samples = sorted(set.intersection(*(set(v) for v in by_period.values())))
        out[n] = (np.array(periods, dtype=float), samples,
                  np.array([[by_period[p][s] for p in periods] for s in samples], dtype=float))
    return out


def paired(a: dict, b: dict) -> tuple[np.ndarray, np.ndarray]:
    """Two {sample: value} maps as two arrays over the samples they share."""
    common = sorted(set(a) & set(b))
    return np.array([a[s] for s in common], dtype=float), np.array([b[s] for s in common], dtype=float)


def trend_rows(curve_set: dict, rng) -> list[dict]:
    """Per team size: Spearman rho of the sample-mean curve against period, its bootstrap
    interval over samples (from :data:`team.experiments.wording.MIN_SAMPLES` samples on),
    the direction, and the interval of the mean at each period."""
    rows = []
    for n, (periods, share) in curve_set.items():
        mean = share.mean(axis=0)
        rows.append({"team_size": n, **trend(periods, share, rng), "first": mean[0], "last": mean[-1],
                     "periods": periods, "mean": mean, "seeds": share.shape[0],
                     "cells": [share_interval(share[:, k], rng) for k in range(share.shape[1])]})
    return rows


def fit_sets(results, grid, fine) -> tuple[dict, dict]:
    """The fitted models of the fine sweep and of every grid curve with at least 5 periods,
    and the curves they were fitted to."""
    fits, fitted = {}, {}
    (fine_n, (x, share)), = curves(results, fine).items()
    fits["fine_sweep"] = fit_curves(x, share.mean(axis=0))
    fitted["fine_sweep"] = (fine_n, x, share)
    for n, (x, share) in curves(results, grid).items():
        if len(x) >= 5:
            fits[f"team_{n}"] = fit_curves(x, share.mean(axis=0))
            fitted[f"team_{n}"] = (n, x, share)
    return fits, fitted


def _least_squares(t: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slope and R^2 of the straight-line fit y = a + b t of each row of ``Y`` [B, P]."""
    X = np.column_stack([np.ones_like(t), t])
    coef = np.linalg.lstsq(X, Y.T, rcond=None)[0]  # [2, B]
    res = Y - (X @ coef).T
    tot = Y - Y.mean(axis=1, keepdims=True)
    ss_tot = np.sum(tot ** 2, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        r2 = np.where(ss_tot > 0, 1.0 - np.sum(res ** 2, axis=1) / ss_tot, np.nan)
    return coef[1], r2


def _quantiles(v: np.ndarray) -> tuple[float, float]:
    v = v[np.isfinite(v)]
    if not v.size:
        return float("nan"), float("nan")
    lo, hi = np.quantile(v, [(1 - LEVEL) / 2, (1 + LEVEL) / 2])
    return float(lo), float(hi)


def fit_spread(x, values, rng) -> dict:
    """Percentile-bootstrap intervals over samples of the log fit's slope b, its R^2, and
    its R^2 minus the straight line's, each of the resampled sample-mean curve (the fits
    are linear least squares, as :func:`team.experiments.fits.fit_curves` makes them).
    NaN below :data:`team.experiments.wording.MIN_SAMPLES` samples: not computed."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    n = int(values.shape[0])
    out = {"n": n, "log_b": (float("nan"),) * 2, "log_r2": (float("nan"),) * 2,
           "log_minus_linear": (float("nan"),) * 2}
    if not enough(n):
        return out
    x = np.asarray(x, dtype=float)
    means = values[rng.integers(0, n, size=(BOOTSTRAP, n))].mean(axis=1)  # [B, P]
    b, r2_log = _least_squares(np.log(x), means)
    _, r2_lin = _least_squares(x, means)
    out.update(log_b=_quantiles(b), log_r2=_quantiles(r2_log), log_minus_linear=_quantiles(r2_log - r2_lin))
    return out


def fit_numbers(fits: dict, fitted: dict, rng=None) -> dict:
    """Per curve set: R^2 of every model, the ranking, the log slope b, and (from
    :data:`team.experiments.wording.MIN_SAMPLES` samples on) the intervals of b, of the log
    R^2 and of the log R^2 over the line's, with the directions they support."""
    rng = np.random.default_rng(np.random.SeedSequence(2012).spawn(3)[2]) if rng is None else rng
    out = {}
    for name, f in fits.items():
        n, x, share = fitted[name]
        ranking = rank_fits(f)
        spread = fit_spread(x, share, rng)
        b, r2_log, r2_lin = f["log"]["params"]["b"], f["log"]["r2"], f["linear"]["r2"]
        paper = PAPER_LOG_R2.get(n) if name != "fine_sweep" else None
        k = spread["n"]
        (b_lo, b_hi), (r_lo, r_hi), (d_lo, d_hi) = spread["log_b"], spread["log_r2"], spread["log_minus_linear"]
        out[name] = {"team_size": n, "points": len(x), "r2": {m: f[m]["r2"] for m in PAPER_RANKING},
                     "ranking": ranking, "log_b": b, "paper_log_r2": paper, "samples": k,
                     "log_b_lo": b_lo, "log_b_hi": b_hi, "log_b_sign": difference_direction(b, b_lo, b_hi, k),
                     "log_r2_lo": r_lo, "log_r2_hi": r_hi,
                     "log_minus_linear": r2_log - r2_lin, "log_minus_linear_lo": d_lo, "log_minus_linear_hi": d_hi,
                     "log_over_linear": difference_direction(r2_log - r2_lin, d_lo, d_hi, k),
                     "against_paper": (difference_direction(r2_log - paper, r_lo - paper, r_hi - paper, k,
                                                            tolerance=R2_TOL) if paper is not None else None)}
    return out


def disagreement_analysis(results, specs) -> dict:
    """Provenance against appearance over the memories of ``specs`` (nodes not dominated by noise)."""
    agree = disagree = mixed = asphalt = 0
    rms_agree, rms_disagree = [], []
    by_sample = {}  # sample: ([agreeing nodes' RMS], [disagreeing nodes' RMS])
    pairs = {}
    for spec in specs:
        mine = by_sample.setdefault(sample_of(spec), ([], []))
        for rob in results[spec.name]["robots"]:
            for lab in rob["node_labels"]:
                if lab["provenance"] == NOISE_SOURCE:
                    continue
                if lab["provenance_area"] == lab["appearance"]:
                    agree += 1
                    rms_agree.append(lab["rms_distance"])
                    mine[0].append(lab["rms_distance"])
                else:
                    disagree += 1
                    rms_disagree.append(lab["rms_distance"])
                    mine[1].append(lab["rms_distance"])
                    mixed += lab["provenance_weight"] < MIXED_BELOW
                    pair = tuple(sorted((lab["provenance_area"], lab["appearance"])))
                    pairs[pair] = pairs.get(pair, 0) + 1
                    asphalt += set(pair) == {"car_park", "road"}
    total = agree + disagree
    common = max(pairs.items(), key=lambda kv: (kv[1], kv[0])) if pairs else None
    return {"rate": agree / total if total else float("nan"), "nodes": total, "disagree": disagree,
            "mixed": mixed, "mixed_below": MIXED_BELOW, "asphalt": asphalt,
            "most_common_pair": list(common[0]) if common else None,
            "most_common_pair_nodes": common[1] if common else 0,
            "rms_agree": float(np.mean(rms_agree)) if rms_agree else float("nan"),
            "rms_disagree": float(np.mean(rms_disagree)) if rms_disagree else float("nan"),
            # per sample, the mean RMS of its disagreeing nodes minus that of its agreeing ones
            "rms_gap_by_sample": {s: float(np.mean(d) - np.mean(a)) for s, (a, d) in sorted(by_sample.items())
                                  if a and d}}


def _flows(ds_, rounds) -> dict:
    """Flows of foreign nodes per 1000 rounds of one robot, from instrumented robots' dynamics."""
    scale_ = 1000.0 / (len(ds_) * rounds)
    f = {"taken_over": scale_ * sum(d["own_taken_over"] for d in ds_),
         "won_back": scale_ * sum(d["foreign_won_back"] for d in ds_),
         "echo": scale_ * sum(d.get("foreign_won_back_by_echo", 0) for d in ds_),
         "structural": scale_ * sum(d["foreign_net_structural"] for d in ds_),
         "keyframes": scale_ * sum(d["keyframe_inputs"] for d in ds_)}
    f["net"] = f["taken_over"] - f["won_back"] - f["echo"] + f["structural"]
    return f


def study_rows(results, study, rng) -> list[dict]:
    """Per (run length, frame skip, team size) of the study: trends of the final and late
    share, and the flows of foreign nodes of its instrumented runs."""
    groups = {}
    for spec in study:
        key = (spec.tags["length"], spec.tags["skip"], len(spec.team))
        groups.setdefault(key, []).append(spec)
    rows = []
    for (length, skip, n), specs in sorted(groups.items()):
        row = {"length": length, "skip": skip, "team_size": n, "loop": specs[0].loop}
        for measure, key in (("final", "team_share_percent"), ("late", "team_share_percent_late")):
            periods, share = curves(results, specs, key=key)[n]
            row[measure] = {**trend(periods, share, rng),
                            "by_period": dict(zip(periods.astype(int).tolist(), share.mean(axis=0).tolist()))}
        taken = over = won = kf = own = structural = 0
        per_teammate = []
        by_sample = {}  # per instrumented sample: its robots' flows over all its runs
        for spec in specs:
            mine = by_sample.setdefault(sample_of(spec), [0, 0, 0, 0]) if spec.instrument else None
            for rob in results[spec.name]["robots"]:
                if rob["blind"]:
                    continue
                per_teammate.append(rob["not_own"] / max(1, n - 1))
                d = rob.get("dynamics")
                if spec.instrument and d:
                    taken += d["own_taken_over"]
                    over += d["foreign_overwritten"]
                    kf += d["keyframe_inputs"]
                    won += d["foreign_won_back"]
                    own += d["own_inputs"]
                    structural += d["foreign_net_structural"]
                    mine[0] += d["keyframe_inputs"]
                    mine[1] += d["own_taken_over"]
                    mine[2] += d["foreign_net_structural"]
                    mine[3] += spec.rounds
        row["gain_per_keyframe"] = taken / kf if kf else float("nan")
        row["foreign_overwritten_per_keyframe"] = over / kf if kf else float("nan")
        row["loss_per_own_frame"] = won / own if own else float("nan")
        # Per 1000 rounds of one robot, per instrumented sample (the unit of the intervals).
        row["flows_by_sample"] = {smp: {"keyframes": 1000 * v[0] / v[3], "taken_over": 1000 * v[1] / v[3],
                                        "structural": 1000 * v[2] / v[3]}
                                  for smp, v in sorted(by_sample.items()) if v[3]}
        row["flow_samples"] = {}  # period: {sample: flows of that run}
        for spec in specs:
            if not spec.instrument:
                continue
            res = results[spec.name]
            ds_ = [r["dynamics"] for r in res["robots"] if r.get("dynamics") and not r["blind"]]
            if ds_:
                row["flow_samples"].setdefault(spec.period, {})[sample_of(spec)] = {
                    **_flows(ds_, spec.rounds), "share": res["team_share_percent_late"]}
        # The flows by period: the mean over the instrumented samples.
        row["flows_by_period"] = {p: {k: float(np.mean([f[k] for f in fs.values()])) for k in next(iter(fs.values()))}
                                  for p, fs in sorted(row["flow_samples"].items())}
        instrumented = [s_ for s_ in specs if s_.instrument] or specs
        robot_rounds = len(instrumented) * n * specs[0].rounds
        row["keyframes_per_1000_rounds"] = 1000 * kf / robot_rounds
        row["takeovers_per_1000_rounds"] = 1000 * taken / robot_rounds
        row["won_back_per_1000_rounds"] = 1000 * won / robot_rounds
        row["structural_per_1000_rounds"] = 1000 * structural / robot_rounds
        row["foreign_per_teammate"] = float(np.mean(per_teammate))
        rows.append(row)
    return rows


def mechanism_numbers(study_table) -> dict | None:
    """The flows of section 5's explanation: the largest instrumented team without frame
    skipping, its shortest and longest runs, its most and least frequent sharing."""
    rows = [r for r in study_table if not r["skip"] and r["flows_by_period"]]
    if not rows:
        return None
    n = max(r["team_size"] for r in rows)
    by_len = {r["length"]: r for r in rows if r["team_size"] == n}
    short, long_ = min(by_len), max(by_len)
    periods = sorted(by_len[short]["flows_by_period"])
    return {"team_size": n, "short": short, "long": long_, "p_lo": periods[0], "p_hi": periods[-1],
            "flows": {length: r["flows_by_period"] for length, r in by_len.items()},
            "flow_samples": {length: r["flow_samples"] for length, r in by_len.items()},
            "samples": {length: len(set(r["flow_samples"].get(periods[0], {}))
                                    & set(r["flow_samples"].get(periods[-1], {}))) for length, r in by_len.items()},
            "overwritten": {length: r["foreign_overwritten_per_keyframe"] for length, r in by_len.items()},
            "direction": {length: r["late"]["direction"] for length, r in by_len.items()}}


def flow_difference(m: dict, length, key: str, rng, first: str = "lo", tolerance: float = 0.0) -> dict:
    """The paired difference (over instrumented samples) of one flow between the most and
    the least frequent sharing of :func:`mechanism_numbers` (``first="lo"``: period p_lo
    minus period p_hi)."""
    fs = m["flow_samples"][length]
    a, b = fs.get(m["p_lo"], {}), fs.get(m["p_hi"], {})
    x, y = paired({s: v[key] for s, v in a.items()}, {s: v[key] for s, v in b.items()})
    return difference(x, y, rng, tolerance=tolerance) if first == "lo" else difference(y, x, rng, tolerance=tolerance)


def _noise_mass(run: Path, team) -> float:
    """Total provenance mass on the noise source in the sighted robots' memories of a run."""
    mass = 0.0
    for r in team:
        m = load_memory_arrays(run / f"robot{r}_memory.npz")
        mass += float(m["provenance"][:, [str(x) for x in m["sources"]].index(NOISE_SOURCE)].sum())
    return mass


def fill_round(result) -> int | None:
    """First traced round at which every sighted memory had reached its node limit."""
    limit = config_memory_spec(result["config"]).budget()
    rounds = result["trace"]["round"]
    full = None
    for k in range(len(rounds)):
        if all(result["trace"]["robots"][r["name"]]["nodes"][k] >= limit for r in result["robots"] if not r["blind"]):
            full = rounds[k]
            break
    return full


def _gng_of(results, specs) -> tuple[dict, list]:
    """The GNG parameters of a set of runs (from their own config), and the keys that vary."""
    params = [results[s.name]["config"].get("gng", _DEFAULT_GNG) for s in specs]  # another model: no GNG's
    varies = sorted(k for k in params[0] if any(p.get(k) != params[0][k] for p in params))
    return dict(params[0]), varies


def blind_numbers(results, blind, grid, runs: Path | None, rng=None) -> dict:
    spec = blind[0]
    blind_rob = [next(r for r in results[s.name]["robots"] if r["blind"]) for s in blind]
    first = blind_rob[0]
    out = {"period": spec.period, "sighted": len(spec.team), "blind_id": first["id"], "seeds": len(blind),
           "composition": dict(sorted(first["composition"].items())), "nodes": first["nodes"],
           "clusters": first["clusters"], "keyframes_received": first["keyframes_received"],
           "noise_nodes": [b["composition"].get(NOISE_SOURCE, 0) for b in blind_rob],
           "noise_mass": None, "control": []}
    if runs is not None:
        out["noise_mass"] = [_noise_mass(runs / s.name, s.team) for s in blind]
        # Control: the same sighted team, period and seed without the blind robot, from the grid.
        same = {(tuple(g.team), g.period, g.seed): g for g in grid}
        for s, with_blind in zip(blind, out["noise_mass"]):
            g = same.get((tuple(s.team), s.period, s.seed))
            if g is not None and (runs / g.name / "result.json").exists():
                out["control"].append({"seed": s.seed, "with_blind": with_blind,
                                       "without": _noise_mass(runs / g.name, g.team)})
        # With against without the blind robot, paired by seed.
        out["difference"] = difference([c["with_blind"] for c in out["control"]],
                                       [c["without"] for c in out["control"]], rng)
    return out


def team_size_numbers(grid_curves, teammate_curves, study_table, rng, rng_diff=None) -> dict:
    """Share % by team size (mean over periods, per sample), its trend against team size,
    teammate % per teammate, and the flows of the study's instrumented runs by team size;
    ``grid_curves`` and ``teammate_curves`` as :func:`sample_curves` gives them."""
    sizes = sorted(grid_curves)
    per_seed = {n: share.mean(axis=1) for n, (_, _, share) in grid_curves.items()}  # per sample, mean over periods
    out = {"by_size": {n: share_interval(v, rng) for n, v in per_seed.items()},
           "rho": float("nan"), "lo": float("nan"), "hi": float("nan"), "direction": "flat",
           "samples": min(len(v) for v in per_seed.values()),
           "teammate_per_teammate": {n: float(share.mean()) / max(1, n - 1)
                                     for n, (_, _, share) in teammate_curves.items()},
           "flows": {}, "flow_samples": 0}
    samples = {tuple(smp) for _, smp, _ in grid_curves.values()}
    if len(sizes) >= 2 and len(samples) == 1:
        # Spearman rho of the sample-mean share against team size, bootstrapped over samples.
        matrix = np.column_stack([per_seed[n] for n in sizes])
        t = trend(np.array(sizes, float), matrix, rng)
        out.update(rho=t["rho"], lo=t["lo"], hi=t["hi"], direction=t["direction"])
    if len(teammate_curves) >= 2:
        # Teammate % per teammate, the largest team minus the smallest, paired by sample.
        a, b = min(teammate_curves), max(teammate_curves)
        per = {n: {smp: float(v.mean()) / max(1, n - 1) for smp, v in zip(tc[1], tc[2])}
               for n, tc in teammate_curves.items()}
        out["teammate_per_teammate_difference"] = difference(*paired(per[b], per[a]), rng_diff,
                                                             tolerance=SHARE_TOL)
    # Flows by team size: the study's shortest runs without frame skipping.
    rows = [r for r in study_table if not r["skip"] and r["flows_by_period"]]
    if rows:
        short = min(r["length"] for r in rows)
        for r in rows:
            if r["length"] == short:
                out["flows"][r["team_size"]] = {"rounds": short, "keyframes": r["keyframes_per_1000_rounds"],
                                                "taken_over": r["takeovers_per_1000_rounds"],
                                                "structural": r["structural_per_1000_rounds"],
                                                "by_sample": r["flows_by_sample"]}
        if len(out["flows"]) >= 2:
            a, b = min(out["flows"]), max(out["flows"])
            fa, fb = out["flows"][a]["by_sample"], out["flows"][b]["by_sample"]
            x, y = paired({s: v["taken_over"] for s, v in fb.items()}, {s: v["taken_over"] for s, v in fa.items()})
            out["taken_over_difference"] = difference(x, y, rng_diff)  # the larger team minus the smaller
            out["flow_samples"] = len(x)
    return out


_DEFAULT_GNG = GNGParams().to_dict()


def memory_line(results, specs) -> str | None:
    """The header line naming the runs' memory model and feature when they are not the
    paper's GNG on pixels (None for it: its report reads as it always did)."""
    named = sorted({memory_label(results[s.name]["config"]) for s in specs})
    named = [n.removeprefix(", ") for n in named if n]
    if not named:
        return None
    return "Memories: " + "; ".join(named) + " (not the paper's GNG on raw pixels)."


def report_numbers(results, ds, grid, fine, showcase, blind, study, runs: Path | None = None, rng=None,
                   timings=None, name="reproduce", datasets: int = 1) -> dict:
    """Every number of the report, from the run results (and the run directories under
    ``runs``, for the noise carried by the blind robot's teammates; None skips them)."""
    rng = report_rngs()[0] if rng is None else rng
    # The paired differences and the fits' intervals draw from a stream of their own, so
    # that the older numbers' bootstraps keep drawing what they drew.
    rng_diff = np.random.default_rng(np.random.SeedSequence(2012).spawn(3)[2])
    gng, gng_varies = _gng_of(results, grid)
    areas = {rob["id"]: rob["area"] for s in grid for rob in results[s.name]["robots"] if not rob["blind"]}
    grid_curves = curves(results, grid)
    grid_late = curves(results, grid, key="team_share_percent_late")
    grid_teammate = curves(results, grid, key="team_teammate_percent")
    grid_noise = curves(results, grid, key="team_noise_percent")
    seeds = min(share.shape[0] for _, share in grid_curves.values())
    periods = sorted({s.period for s in grid})

    numbers = {"name": name, "timings": dict(timings or {})}
    line = memory_line(results, grid)
    if line is not None:  # the paper's GNG on pixels: the numbers it always had
        numbers["memory_line"] = line
    numbers["setup"] = {
        "dataset_seed": ds.manifest["seed"], "dataset_frames": ds.frames, "fps": ds.manifest["fps"],
        "areas": [areas[k] for k in sorted(areas)], "frame_shape": list(FRAME_SHAPE),
        "gng": gng, "gng_varies": gng_varies,
        "gng_differs": {k: [gng[k], v] for k, v in PAPER_GNG.items() if not np.isclose(gng[k], v)},
        "teams": sorted(grid_curves), "periods": periods, "seeds": seeds, "rounds": grid[0].rounds,
        "datasets": datasets, "learning_seeds": len({s.seed for s in grid}),
        "runs": len(grid), "memories": sum(len(s.team) for s in grid), "late_fraction": LATE_FRACTION}
    numbers["intervals"] = {"level": LEVEL, "bounds": list(SHARE_BOUNDS), "seeds": seeds, "datasets": datasets,
                            "small": 1 < seeds < MIN_SAMPLES, "small_below": MIN_SAMPLES,
                            "bootstrap": BOOTSTRAP, "min_samples": MIN_SAMPLES}

    numbers["trends"] = trend_rows(grid_curves, rng)
    numbers["trends_late"] = trend_rows(grid_late, rng)
    numbers["trends_teammate"] = trend_rows(grid_teammate, rng)
    noise_by_team = {n: share.mean(axis=0).tolist() for n, (_, share) in grid_noise.items()}
    flat = [(n, p, v) for n, (ps, share) in grid_noise.items() for p, v in zip(ps.astype(int), share.mean(axis=0))]
    top = max(flat, key=lambda t: t[2])
    numbers["noise_percent"] = {"periods": periods, "by_team": noise_by_team,
                        "mean": float(np.mean([v for _, _, v in flat])),
                        "max": {"team_size": int(top[0]), "period": int(top[1]), "value": float(top[2])},
                        "shortest_period": float(np.mean([v[0] for v in noise_by_team.values()])),
                        "longest_period": float(np.mean([v[-1] for v in noise_by_team.values()]))}
    # Per sample, averaged over team sizes: noise % at the shortest period minus at the longest.
    noise_samples = sample_curves(results, grid, key="team_noise_percent")
    by_sample = {}
    for _, smp, values in noise_samples.values():
        for s_, row in zip(smp, values):
            by_sample.setdefault(s_, []).append(row[0] - row[-1])
    numbers["noise_percent"]["shortest_minus_longest"] = difference(
        [np.mean(v) for v in by_sample.values() if len(v) == len(noise_samples)], rng=rng_diff, tolerance=SHARE_TOL)

    fits, fitted = fit_sets(results, grid, fine)
    numbers["fits"] = fit_numbers(fits, fitted, rng_diff)
    numbers["fit_rankings"] = {k: v["ranking"] for k, v in numbers["fits"].items()}
    numbers["fit_method"] = FIT_METHOD_NOTE
    fine_n, fine_x, fine_share = fitted["fine_sweep"]
    fine_row = trend_rows({fine_n: (fine_x, fine_share)}, rng)[0]
    steps = np.unique(np.diff(fine_x))
    numbers["fine_sweep_trend"] = {**fine_row, "step": float(steps[0]) if len(steps) == 1 else None}

    study_table = study_rows(results, study, rng)
    numbers["team_size"] = team_size_numbers(sample_curves(results, grid), sample_curves(results, grid,
                                             key="team_teammate_percent"), study_table, rng, rng_diff)

    if seeds > 1:
        seed_sd = float(np.mean([share.std(axis=0, ddof=1).mean() for _, share in grid_curves.values()]))
    else:
        seed_sd = float("nan")
    period_sd = float(np.mean([share.mean(axis=0).std(ddof=1) for _, share in grid_curves.values()])) \
        if len(periods) > 1 else float("nan")
    numbers["seed_variation"] = {"seeds": seeds, "seed_sd": seed_sd, "period_sd": period_sd, "datasets": datasets}

    skip_runs = [s for s in study if s.frame_skip]
    study_gng, _ = _gng_of(results, study) if study else (gng, [])
    numbers["study"] = {
        "rows": study_table, "teams": sorted({len(s.team) for s in study}),
        "periods": sorted({s.period for s in study}), "seeds": len({s.seed for s in study}),
        "lengths": sorted({s.tags["length"] for s in study}), "loop": any(s.loop for s in study),
        "recording_frames": ds.frames,
        "skip_distance": results[skip_runs[0].name]["config"]["gng"]["skip_distance"] if skip_runs else None,
        "instrumented_seeds": sorted({s.seed for s in study if s.instrument})}

    def spread(key):
        vals = [r[key] for r in study_table if finite(r[key])]
        return {"mean": float(np.mean(vals)), "min": float(min(vals)), "max": float(max(vals))} if vals else None

    numbers["keyframe_effect"] = {"eps_b": study_gng["eps_b"], "gain": spread("gain_per_keyframe"),
                                  "overwritten": spread("foreign_overwritten_per_keyframe"),
                                  "loss": spread("loss_per_own_frame")}
    numbers["mechanism"] = mechanism_numbers(study_table)
    m = numbers["mechanism"]
    if m is not None:
        # The flows' paired differences (period p_lo minus p_hi, over instrumented samples).
        m["differences"] = {length: {key: flow_difference(m, length, key, rng_diff)
                                     for key in ("keyframes", "taken_over", "echo", "structural", "net")}
                            for length in m["flows"]}
        for length in m["flows"]:
            m["differences"][length]["share"] = flow_difference(m, length, "share", rng_diff, tolerance=SHARE_TOL)

    full_at = [fill_round(results[s.name]) for s in grid]
    filled = [f for f in full_at if f is not None]
    numbers["fill"] = {"max_nodes": gng["max_nodes"], "median_round": float(np.median(filled)) if filled else None,
                       "filled": len(filled), "runs": len(grid)}
    diffs = [abs(results[s.name]["team_share_percent"] - results[s.name]["team_share_percent_late"]) for s in grid]
    numbers["snapshot"] = {"mean_abs_diff": float(np.mean(diffs)), "max_abs_diff": float(np.max(diffs))}

    numbers["blind"] = blind_numbers(results, blind, grid, runs, rng_diff)
    numbers["appearance"] = disagreement_analysis(results, grid)
    numbers["appearance"]["rms_gap"] = difference(list(numbers["appearance"]["rms_gap_by_sample"].values()),
                                                  rng=rng_diff)
    numbers["showcase"] = {"team_size": len(showcase[0].team), "period": showcase[0].period,
                           "robots": [r for r in MEMORY_FIGURES if r in showcase[0].team],
                           "share_figure": f"share_over_rounds_n{len(showcase[0].team)}_p{showcase[0].period}.png"}
    numbers["figure4"] = None  # drawn by write_report
    return numbers


__all__ = ["PAPER_LOG_R2", "PAPER_LOG_R2_OVER", "PAPER_RANKING", "PAPER_GNG", "FRITZKE_ALPHA", "MIXED_BELOW",
           "MEMORY_FIGURES", "report_rngs", "sample_of", "sample_curves", "paired", "trend_rows", "fit_sets",
           "fit_spread", "fit_numbers", "disagreement_analysis", "study_rows", "mechanism_numbers",
           "flow_difference", "fill_round", "blind_numbers", "team_size_numbers", "memory_line", "report_numbers"]
