"""Figures, fits and ``report.md`` of a reproduction: our numbers beside the paper's.

Everything here is computed from the run results of ``team.experiments``; nothing is
tuned and no number is written by hand except the paper's own, quoted for comparison.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from team.experiments import PAPER_LOG_R2, PAPER_RANKING, curves
from team.fits import FIT_METHOD_NOTE, fit_curves, rank_fits
from team.plots import plot_fits, plot_share_vs_period
from team.run import write_json_atomic
from team.stats import bootstrap_spearman_ci, mean_ci, spearman

BOOTSTRAP = 2000


def _rng():
    # The report's own stream (bootstrap): fixed, so a report is reproducible.
    return np.random.default_rng(np.random.SeedSequence(2012).spawn(1)[0])


def verdict(rho, lo, hi) -> str:
    if np.isnan(rho):
        return "no trend (constant)"
    if hi < 0:
        return "falls with period: the paper's trend holds"
    if lo > 0:
        return "rises with period: the paper's trend is reversed"
    return "no clear trend (interval includes 0)"


def _fmt(x, digits=1):
    return "n/a" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.{digits}f}"


def trend_rows(curve_set: dict, rng) -> list[dict]:
    rows = []
    for n, (periods, share) in curve_set.items():
        rho, p = spearman(periods, share.mean(axis=0))
        point, lo, hi = bootstrap_spearman_ci(periods, share, n_boot=BOOTSTRAP, rng=rng)
        rows.append({"team_size": n, "rho": rho, "p": p, "lo": lo, "hi": hi, "verdict": verdict(point, lo, hi),
                     "first": share.mean(axis=0)[0], "last": share.mean(axis=0)[-1],
                     "periods": periods, "mean": share.mean(axis=0), "seeds": share.shape[0]})
    return rows


def write_fits(out: Path, results, grid, fine) -> dict:
    fits = {}
    fine_curve = curves(results, fine)[3]
    x, share = fine_curve
    fits["fine_sweep"] = fit_curves(x, share.mean(axis=0))
    plot_fits(x, share.mean(axis=0), fits["fine_sweep"], out / "fine_sweep.png",
              title=f"Fine sweep: team of 3, share % vs period (mean of {share.shape[0]} seeds)",
              yerr=share.std(axis=0, ddof=1) if share.shape[0] > 1 else None)
    for n, (x, share) in curves(results, grid).items():
        if len(x) >= 5:
            fits[f"team_{n}"] = fit_curves(x, share.mean(axis=0))
    # fits.json maps each curve set to its models, each with params and r2 (the contract);
    # the rankings and the method go to summary.json and the report.
    doc = {name: {m: {"params": v["params"], "r2": v["r2"], "formula": v["formula"]} for m, v in f.items()}
           for name, f in fits.items()}
    write_json_atomic(out / "fits.json", doc)
    return fits


def figure4(run_dir: Path, path: Path) -> str:
    """Keyframe sharing as the paper's Figure 4: an original keyframe, its relay by another
    robot, and a relay of the relay, each with its provenance and distance to the original."""
    from team.figures import sharing_picture

    with np.load(run_dir / "messages.npz", allow_pickle=False) as z:
        sender, rnd, image, prov = z["sender"], z["round"], z["image"], z["provenance"]
        sources = [str(s) for s in z["sources"]]
    dominant = np.array([sources[k] for k in np.argmax(prov, axis=1)])
    # A relay: a keyframe whose dominant source is not its sender. Prefer robot 3 relaying
    # robot 1 (the paper's Figure 4 has robots 1 and 2 sharing with robot 3), late in the run.
    relays = np.flatnonzero((dominant != sender) & (dominant != "noise"))
    preferred = [k for k in relays if sender[k] == "robot3" and dominant[k] == "robot1" and rnd[k] >= rnd.max() * 0.3]
    if not len(relays):
        return "no keyframe was relayed in this run (it is too short for a teammate's keyframe to win a cluster)"
    relay = preferred[0] if preferred else relays[0]
    origin, relayer = str(dominant[relay]), str(sender[relay])
    originals = np.flatnonzero((sender == origin) & (rnd < rnd[relay]))
    if not len(originals):
        originals = np.flatnonzero(sender == origin)
    orig = originals[np.argmin(np.sum((image[originals] - image[relay]) ** 2, axis=1))]
    o, r_ = sources.index(origin), sources.index(relayer)
    rows = [(f"{origin} r{rnd[orig]}", image[orig], dict(zip(sources, prov[orig]))),
            (f"{relayer} r{rnd[relay]}", image[relay], dict(zip(sources, prov[relay])))]
    text = [f"{origin}'s keyframe of round {rnd[orig]} ({origin} {prov[orig][o]:.2f})",
            f"relayed by {relayer} in round {rnd[relay]}: RMS difference {np.sqrt(np.mean((image[relay] - image[orig]) ** 2)):.3f}, "
            f"provenance {origin} {prov[relay][o]:.2f}, {relayer} {prov[relay][r_]:.2f}"]
    later = np.flatnonzero((sender != origin) & (sender != relayer) & (dominant == origin) & (rnd > rnd[relay]))
    if len(later):
        nxt = later[np.argmin(np.sum((image[later] - image[relay]) ** 2, axis=1))]
        rows.append((f"{sender[nxt]} r{rnd[nxt]}", image[nxt], dict(zip(sources, prov[nxt]))))
        text.append(f"and passed on by {sender[nxt]} in round {rnd[nxt]}: RMS difference to the original "
                    f"{np.sqrt(np.mean((image[nxt] - image[orig]) ** 2)):.3f}")
    sharing_picture(rows, path, "Keyframe sharing (cf. paper Fig. 4): original, relay, relay of the relay")
    return "; ".join(text)


def disagreement_analysis(results, specs) -> dict:
    agree = disagree = mixed = asphalt = 0
    rms_agree, rms_disagree = [], []
    for spec in specs:
        for rob in results[spec.name]["robots"]:
            for lab in rob["node_labels"]:
                if lab["provenance"] == "noise":
                    continue
                if lab["provenance_area"] == lab["appearance"]:
                    agree += 1
                    rms_agree.append(lab["rms_distance"])
                else:
                    disagree += 1
                    rms_disagree.append(lab["rms_distance"])
                    mixed += lab["provenance_weight"] < 0.8
                    asphalt += {lab["provenance_area"], lab["appearance"]} == {"car_park", "road"}
    total = agree + disagree
    return {"rate": agree / total if total else float("nan"), "nodes": total, "disagree": disagree,
            "mixed": mixed, "asphalt": asphalt,
            "rms_agree": float(np.mean(rms_agree)) if rms_agree else float("nan"),
            "rms_disagree": float(np.mean(rms_disagree)) if rms_disagree else float("nan")}


def study_rows(results, study, rng) -> list[dict]:
    groups = {}
    for spec in study:
        key = (spec.tags["length"], spec.tags["skip"], len(spec.team))
        groups.setdefault(key, []).append(spec)
    rows = []
    for (length, skip, n), specs in sorted(groups.items()):
        row = {"length": length, "skip": skip, "team_size": n, "loop": specs[0].loop}
        for measure, key in (("final", "team_share_percent"), ("late", "team_share_percent_late")):
            periods, share = curves(results, specs, key=key)[n]
            point, lo, hi = bootstrap_spearman_ci(periods, share, n_boot=BOOTSTRAP, rng=rng)
            row[measure] = {"rho": point, "lo": lo, "hi": hi, "verdict": verdict(point, lo, hi),
                            "by_period": dict(zip(periods.astype(int).tolist(), share.mean(axis=0).tolist()))}
        taken = over = won = kf = own = structural = 0
        per_teammate = []
        for spec in specs:
            for rob in results[spec.name]["robots"]:
                per_teammate.append(rob["not_own"] / max(1, n - 1))
                if not spec.instrument:
                    continue
                d = rob.get("dynamics")
                if d and not rob["blind"]:
                    taken += d["own_taken_over"]
                    over += d["foreign_overwritten"]
                    kf += d["keyframe_inputs"]
                    won += d["foreign_won_back"]
                    own += d["own_inputs"]
                    structural += d["foreign_net_structural"]
        row["gain_per_keyframe"] = taken / kf if kf else float("nan")
        row["foreign_overwritten_per_keyframe"] = over / kf if kf else float("nan")
        row["loss_per_own_frame"] = won / own if own else float("nan")
        row["flows_by_period"] = {}
        for spec in specs:
            if not spec.instrument:
                continue
            res = results[spec.name]
            ds_ = [r["dynamics"] for r in res["robots"] if r.get("dynamics") and not r["blind"]]
            scale_ = 1000.0 / (len(ds_) * spec.rounds)
            row["flows_by_period"][spec.period] = {
                "taken_over": scale_ * sum(d["own_taken_over"] for d in ds_),
                "won_back": scale_ * sum(d["foreign_won_back"] for d in ds_),
                "echo": scale_ * sum(d.get("foreign_won_back_by_echo", 0) for d in ds_),
                "structural": scale_ * sum(d["foreign_net_structural"] for d in ds_),
                "keyframes": scale_ * sum(d["keyframe_inputs"] for d in ds_),
                "share": res["team_share_percent_late"]}
        instrumented = [s_ for s_ in specs if s_.instrument] or specs
        robot_rounds = len(instrumented) * n * specs[0].rounds
        row["takeovers_per_1000_rounds"] = 1000 * taken / robot_rounds
        row["won_back_per_1000_rounds"] = 1000 * won / robot_rounds
        row["structural_per_1000_rounds"] = 1000 * structural / robot_rounds
        row["foreign_per_teammate"] = float(np.mean(per_teammate))
        rows.append(row)
    return rows


def _mechanism(study_table) -> str:
    """The explanation of section 5, with the numbers of the flows table."""
    rows = [r for r in study_table if not r["skip"] and r["flows_by_period"]]
    if not rows:
        return ""
    n = max(r["team_size"] for r in rows)
    by_len = {r["length"]: r["flows_by_period"] for r in rows if r["team_size"] == n}
    short, long_ = min(by_len), max(by_len)
    f0, f1 = by_len[short], by_len[long_]
    p_lo, p_hi = min(f0), max(f0)
    def net(f):
        return f["taken_over"] - f["won_back"] - f["echo"] + f["structural"]

    text = (f"In a team of {n}, keyframes arrive {f0[p_lo]['keyframes']:.0f} times per 1000 rounds at period {p_lo} "
            f"and {f0[p_hi]['keyframes']:.0f} times at period {p_hi}, and take over {f0[p_lo]['taken_over']:.1f} "
            f"against {f0[p_hi]['taken_over']:.1f} own nodes: takeovers grow with the sharing rate, but much more slowly "
            f"than it, because most keyframes land on foreign nodes already there. Two flows work against the rate. "
            f"Echoes: with frequent sharing, teammates relay this robot's own keyframes back, provenance and all, and "
            f"turn {f0[p_lo]['echo']:.1f} (period {p_lo}) against {f0[p_hi]['echo']:.1f} (period {p_hi}) foreign nodes "
            f"back into own ones. Births: a rarely refreshed foreign node has drifted far from its teammate's newer "
            f"keyframe, the keyframe adds that large squared distance to the node's error, and Algorithm 1 inserts the "
            f"next node beside the largest error, born foreign from foreign parents ({f0[p_hi]['structural']:+.1f} at "
            f"period {p_hi} against {f0[p_lo]['structural']:+.1f} at period {p_lo}, births minus deaths). Over the first "
            f"{short} rounds the net gain of foreign nodes is {net(f0[p_lo]):+.1f} per 1000 rounds at period {p_lo} and "
            f"{net(f0[p_hi]):+.1f} at period {p_hi}, and the late share {f0[p_lo]['share']:.1f}% against "
            f"{f0[p_hi]['share']:.1f}%. ")
    if long_ != short:
        text += (f"Over {long_} rounds: net {net(f1[p_lo]):+.1f} at period {p_lo} against {net(f1[p_hi]):+.1f} at "
                 f"period {p_hi} (births {f1[p_lo]['structural']:+.1f} and {f1[p_hi]['structural']:+.1f}, echoes "
                 f"{f1[p_lo]['echo']:.1f} and {f1[p_hi]['echo']:.1f}), and the late share {f1[p_lo]['share']:.1f}% "
                 f"against {f1[p_hi]['share']:.1f}%. A memory starts from two noise nodes and fills in the first few "
                 f"hundred rounds; the share at {short} rounds still carries that transient, and the longer runs show "
                 f"where the balance of these flows settles for each period. ")
    return text


def _noise_mass(run: Path, team) -> float:
    """Total provenance mass on the noise source in the sighted robots' memories of a run."""
    from memory import load_memory_arrays

    mass = 0.0
    for r in team:
        m = load_memory_arrays(run / f"robot{r}_memory.npz")
        mass += float(m["provenance"][:, [str(x) for x in m["sources"]].index("noise")].sum())
    return mass


def fill_round(result) -> int | None:
    """First traced round at which every sighted memory had reached its node limit."""
    limit = result["config"]["gng"]["max_nodes"]
    rounds = result["trace"]["round"]
    full = None
    for k in range(len(rounds)):
        if all(result["trace"]["robots"][r["name"]]["nodes"][k] >= limit for r in result["robots"] if not r["blind"]):
            full = rounds[k]
            break
    return full


def write_report(out: Path, ds, scale, results, grid, fine, showcase, blind, study, timings, name="reproduce"):
    out = Path(out)
    rng = _rng()
    grid_curves = curves(results, grid)
    grid_late = curves(results, grid, key="team_share_percent_late")
    labels = {f"{n} robots": c for n, c in grid_curves.items()}
    plot_share_vs_period(labels, out / "figure5.png",
                         title=f"Share % vs sharing period (final snapshot at round {scale.frames}; mean of {scale.seeds} seeds, 95% CI)")
    plot_share_vs_period({f"{n} robots": c for n, c in grid_late.items()}, out / "figure5_late.png",
                         title=f"Share % vs sharing period (mean over the last 20% of rounds; {scale.seeds} seeds, 95% CI)")
    fits = write_fits(out, results, grid, fine)
    trends = trend_rows(grid_curves, rng)
    trends_late = trend_rows(grid_late, rng)
    fine_trend = trend_rows(curves(results, fine), rng)[0]
    study_table = study_rows(results, study, rng)
    agreement = disagreement_analysis(results, grid)

    # Figures of a few memories (Figure 1 style), the blind robot (Figure 3) and Figure 4.
    fig_dir = out / "runs" / showcase[0].name
    blind_dir = out / "runs" / showcase[1].name
    for r in (1, 3, 5):
        shutil.copyfile(fig_dir / f"robot{r}_memory.png", out / f"memory_robot{r}.png")
    shutil.copyfile(blind_dir / "robot6_memory.png", out / "memory_blind_robot.png")
    shutil.copyfile(blind_dir / "share_over_rounds.png", out / "blind_share_over_rounds.png")
    shutil.copyfile(fig_dir / "share_over_rounds.png", out / "share_over_rounds_n5_p15.png")
    fig4_text = figure4(fig_dir, out / "figure4_sharing.png")

    # Team size effect and seed variation.
    by_size = {n: share.mean(axis=1) for n, (_, share) in grid_curves.items()}  # per seed, mean over periods
    size_rho, _ = spearman(np.repeat(list(by_size), [len(v) for v in by_size.values()]),
                           np.concatenate(list(by_size.values())))
    seed_sd = np.mean([share.std(axis=0, ddof=1).mean() for _, share in grid_curves.values()]) if scale.seeds > 1 else float("nan")

    blind_res = [results[s.name] for s in blind]
    blind_rob = [next(r for r in res["robots"] if r["blind"]) for res in blind_res]
    noise_nodes = [b["composition"]["noise"] for b in blind_rob]
    first_blind = blind_rob[0]
    noise_in_team = [_noise_mass(out / "runs" / s.name, s.team) for s in blind]
    # Control: the same sighted team and period without the blind robot, from the grid.
    control = [_noise_mass(out / "runs" / f"grid_n4_p15_s{s.seed}", s.team) for s in blind
               if (out / "runs" / f"grid_n4_p15_s{s.seed}" / "result.json").exists()]
    full_at = [fill_round(results[s.name]) for s in grid]
    full_at = [f for f in full_at if f is not None]

    L = []
    add = L.append
    add(f"# Robot teams sharing visual memories: {name} report\n")
    add("Generated by `robot-team " + name + "` from the runs under `runs/`; every number below is computed from "
        "the saved results, the paper's are quoted from its section 4. Nothing was tuned towards the paper's curve.\n")
    add("## Set-up\n")
    add(f"- Dataset: `dataset/` (seed {ds.manifest['seed']}), {ds.frames} frames per robot at {ds.manifest['fps']:.0f} fps, "
        f"five robots in corridor_a, corridor_b, passageway, car_park, road; 80x60 grey frames.")
    add(f"- GNG: the paper's parameters (max 50 nodes, insert every 5 inputs, eps_b 0.95, eps_n 0.001, max edge age 2, "
        f"error decay 0.005, alpha 0.5); start from two random noise nodes.")
    add(f"- Grid: teams of {', '.join(map(str, scale.teams))} robots (robots 1..n), periods {', '.join(map(str, scale.periods))}, "
        f"{scale.seeds} learning seed(s) each: {len(grid)} runs, {sum(len(s.team) for s in grid)} memories "
        f"({sum(len(s.team) for s in grid) // scale.seeds} per seed; the paper: 24 runs, 84 memories, once).")
    add(f"- A learning seed sets the start nodes and each robot's random choice of cluster; the dataset is the same for all seeds.")
    add(f"- Share % = 100/n sum x(i)/z(i), x(i) the nodes whose largest provenance component is not robot i's camera, "
        f"computed from provenance at the last round (the paper's snapshot) and, beside it, averaged over the last 20% of rounds.\n")

    add("## 1. Share % against sharing period (Figure 5)\n")
    add("![Figure 5](figure5.png)\n")
    add("| team | " + " | ".join(f"p{int(p)}" for p in trends[0]["periods"]) + " | Spearman rho (95% bootstrap CI over seeds) | verdict |")
    add("|---|" + "---|" * (len(trends[0]["periods"]) + 2))
    for row in trends:
        _, share = grid_curves[row["team_size"]]
        cells = []
        for k in range(share.shape[1]):
            m, lo, hi = mean_ci(share[:, k])
            cells.append(f"{m:.1f} ±{(hi - lo) / 2:.1f}" if share.shape[0] > 1 else f"{m:.1f}")
        add(f"| {row['team_size']} | " + " | ".join(cells) + f" | {row['rho']:+.2f} ({row['lo']:+.2f}, {row['hi']:+.2f}) | {row['verdict']} |")
    add("\nThe same with the late-window mean (last 20% of rounds), which removes the noise of a single snapshot "
        "([figure5_late.png](figure5_late.png)):\n")
    add("| team | Spearman rho (95% CI) | verdict | share % at the shortest / longest period |")
    add("|---|---|---|---|")
    for row in trends_late:
        add(f"| {row['team_size']} | {row['rho']:+.2f} ({row['lo']:+.2f}, {row['hi']:+.2f}) | {row['verdict']} | "
            f"{row['first']:.1f} / {row['last']:.1f} |")
    holds = [r["team_size"] for r in trends if r["hi"] < 0]
    add(f"\n**The paper** reports that share % falls as the period grows (more frequent sharing, more shared memory), "
        f"a monotonic curve with negative gradient, for every team size. **Here**, at {scale.frames} rounds, the trend "
        f"holds (falls with a bootstrap interval below 0) for team sizes: {', '.join(map(str, holds)) or 'none'}; "
        f"see section 5 for what it depends on.\n")

    add("## 2. Effect of team size\n")
    add("| team size | mean share % over periods and seeds (95% CI over seeds) |")
    add("|---|---|")
    for n, v in by_size.items():
        m, lo, hi = mean_ci(v)
        add(f"| {n} | {m:.1f} ({lo:.1f}, {hi:.1f}) |")
    add(f"\nSpearman rho of share % against team size: {size_rho:+.2f}. The paper: larger teams share more and "
        f"'some robots could be overwhelmed with information coming from other robots', more acutely as the team grows. "
        f"With more teammates each robot receives n-1 keyframes per period, so more of its nodes are taken over.\n")

    add("## 3. Fitted curves\n")
    add(f"![fine sweep](fine_sweep.png)\n")
    add(f"Fine sweep (team of 3, periods {scale.fine_periods[0]}-{scale.fine_periods[-1]} step "
        f"{scale.fine_periods[1] - scale.fine_periods[0]}, mean of {scale.seeds} seeds): Spearman rho "
        f"{fine_trend['rho']:+.2f} ({fine_trend['lo']:+.2f}, {fine_trend['hi']:+.2f}): {fine_trend['verdict']}.\n")
    add("| curve set | " + " | ".join(f"{m} R^2" for m in PAPER_RANKING) + " | our ranking | log slope b | log R^2, paper |")
    add("|---|" + "---|" * (len(PAPER_RANKING) + 3))
    for name_, f in fits.items():
        paper = "poly3 > log > power > exp > linear" if name_ == "fine_sweep" else f"> {PAPER_LOG_R2[int(name_.split('_')[1])]}"
        add(f"| {name_} | " + " | ".join(_fmt(f[m]['r2'], 2) for m in PAPER_RANKING) + f" | {' > '.join(rank_fits(f))} | "
            f"{f['log']['params']['b']:+.2f} | {paper} |")
    add("\n" + FIT_METHOD_NOTE)
    add("\nThe log slope b (y = a + b ln x) gives the direction: the paper's curves fall (b < 0); an R^2 alone does "
        "not say whether a curve falls or rises.")
    add("\nA polynomial of order 3 always fits at least as well as a line (it contains it), and with 6 periods it has "
        "only 2 residual degrees of freedom, so 'poly3 best' says little on the grid; the fine sweep's 20 points are the "
        "fairer test. When share % does not change with period, every model's R^2 is small: a good fit needs a trend.\n")

    add("## 4. How much the results vary between seeds\n")
    add(f"Mean standard deviation of the team share % between seeds, over the grid's configurations: "
        f"{_fmt(seed_sd)} percentage points (the paper ran each configuration once and notes that "
        f"'Figure 5 cannot be reproduced exactly for every run'). The confidence bands of Figure 5 show it per point.\n")

    add("## 5. What the trend depends on\n")
    add(f"Teams of {', '.join(map(str, scale.study_teams))}, periods {', '.join(map(str, scale.study_periods))}, "
        f"{scale.study_seeds} seed(s); run lengths {', '.join(map(str, scale.study_lengths))} rounds. Runs longer than "
        f"the {scale.frames}-frame recording **replay the recorded patrol in loops** (`--loop`: each robot drives its "
        f"route again), they do not record longer. Frame skipping is the paper's optional rule (skip an input whose "
        f"winner is the previous input's winner, within a squared distance of 1.0).\n")
    add("| rounds | frame skip | team | share % by period (final) | rho final (CI) | verdict (final) | rho late (CI) | verdict (late) | keyframes taking over an own node | own frames winning back a foreign node |")
    add("|---|---|---|---|---|---|---|---|---|---|")
    for row in study_table:
        by = ", ".join(f"p{p} {v:.1f}" for p, v in row["final"]["by_period"].items())
        add(f"| {row['length']}{' (loop)' if row['loop'] else ''} | {'on' if row['skip'] else 'off'} | {row['team_size']} | {by} | "
            f"{row['final']['rho']:+.2f} ({row['final']['lo']:+.2f}, {row['final']['hi']:+.2f}) | {row['final']['verdict']} | "
            f"{row['late']['rho']:+.2f} ({row['late']['lo']:+.2f}, {row['late']['hi']:+.2f}) | {row['late']['verdict']} | "
            f"{_fmt(100 * row['gain_per_keyframe'], 0)}% | {_fmt(100 * row['loss_per_own_frame'], 1)}% |")
    add("\nThe flows of foreign nodes by period (seed 0, no frame skipping), per 1000 rounds of one robot: keyframes "
        "received, own nodes taken over by them, foreign nodes won back by own frames, foreign nodes won back by "
        "echoes (a teammate relaying this robot's own keyframe, provenance and all), and the structural rest "
        "(born foreign by insertion minus died isolated); they add up to the change in foreign nodes. Last, the "
        "late-window share %:\n")
    add("| rounds | team | period | keyframes | taken over | won back | echoes | born - died | share % (late) |")
    add("|---|---|---|---|---|---|---|---|---|")
    for row in study_table:
        if row["skip"]:
            continue
        for period, f in sorted(row["flows_by_period"].items()):
            add(f"| {row['length']} | {row['team_size']} | {period} | {f['keyframes']:.0f} | {f['taken_over']:.1f} | "
                f"{f['won_back']:.1f} | {f['echo']:.1f} | {f['structural']:+.1f} | {f['share']:.1f} |")
    holding = [f"{r['length']} rounds, skip {'on' if r['skip'] else 'off'}, team {r['team_size']}"
               for r in study_table if r["late"]["hi"] < 0]
    not_holding = [f"{r['length']} rounds, skip {'on' if r['skip'] else 'off'}, team {r['team_size']}"
                   for r in study_table if not r["late"]["hi"] < 0]
    add(f"\nBy the late-window mean the paper's trend holds under: {'; '.join(holding) or 'none of these settings'}; "
        f"it does not under: {'; '.join(not_holding) or 'none'}.\n")
    gains = [r["gain_per_keyframe"] for r in study_table if not np.isnan(r["gain_per_keyframe"])]
    losses = [r["loss_per_own_frame"] for r in study_table if not np.isnan(r["loss_per_own_frame"])]
    overwritten = [r["foreign_overwritten_per_keyframe"] for r in study_table if not np.isnan(r["foreign_overwritten_per_keyframe"])]
    add("**Why, from the memories themselves.** With eps_b = 0.95 every input, an incoming keyframe included, "
        "overwrites its nearest node almost completely, provenance with it. Of the incoming keyframes, "
        f"{_fmt(100 * np.mean(gains) if gains else float('nan'), 0)}% take over an own node (range "
        f"{_fmt(100 * min(gains) if gains else float('nan'), 0)}-{_fmt(100 * max(gains) if gains else float('nan'), 0)}% over the settings above) "
        f"and {_fmt(100 * np.mean(overwritten) if overwritten else float('nan'), 0)}% land on a node that is already foreign "
        f"(usually an earlier keyframe of the same teammate, which it refreshes); "
        f"{_fmt(100 * np.mean(losses) if losses else float('nan'), 2)}% of own frames win a foreign node back. ")
    add(_mechanism(study_table))
    add(f"The memories fill to 50 nodes by round {int(np.median(full_at)) if full_at else 'n/a'} (median over the grid runs). "
        "A single snapshot at the last round is a draw from a fluctuating balance (see "
        "[share_over_rounds_n5_p15.png](share_over_rounds_n5_p15.png)); the late-window mean averages the fluctuation.\n")

    add("## 6. The blind robot (paper Figure 3)\n")
    add("![blind robot's memory](memory_blind_robot.png)\n")
    add(f"Four sighted robots and one blind robot (robot 6, no camera), period 15. The blind robot's memory holds no node "
        f"of its own (it has none); its composition by dominant source: "
        f"{', '.join(f'{k} {v}' for k, v in sorted(first_blind['composition'].items()))} "
        f"({first_blind['nodes']} nodes, {first_blind['clusters']} clusters, {first_blind['keyframes_received']} keyframes received). "
        f"Over {len(blind_rob)} seed(s) it ended with {', '.join(map(str, noise_nodes))} node(s) dominated by its start noise, "
        f"and the sighted teammates' memories held a total noise provenance mass of "
        f"{', '.join(_fmt(m, 2) for m in noise_in_team)} node-equivalents"
        + (f", against {', '.join(_fmt(m, 2) for m in control)} for the same four robots without the blind robot "
           f"(grid runs of the same seeds)" if control else "")
        + ". Every memory starts from two noise nodes; the blind robot has nothing else to share in its first periods, "
        "so it broadcasts its noise, and a noise cluster lingers in its memory as the paper's 'noise cluster 5' does; "
        "provenance shows how much of it the sighted robots still carry.\n")

    add("## 7. Provenance against appearance\n")
    add(f"Over the grid's memories, {agreement['nodes']} nodes not dominated by noise: the area of the dominant provenance "
        f"source equals the area of the nearest recorded frame (the paper's manual check, automated) for "
        f"**{100 * agreement['rate']:.1f}%**. Of the {agreement['disagree']} disagreeing nodes, {agreement['mixed']} "
        f"have mixed provenance (largest component under 0.8: blends of keyframes from several robots, whose mean image "
        f"looks like a third area or like none), and {agreement['asphalt']} are car park against road (both asphalt "
        f"under trees and sky, the two most alike areas in grey). Disagreeing nodes are further from any recorded frame "
        f"(mean RMS pixel distance {agreement['rms_disagree']:.3f} against {agreement['rms_agree']:.3f} for agreeing "
        f"ones): they are the blurred relays the paper describes ('the outcome fidelity is reduced').\n")

    add("## 8. Keyframe sharing (paper Figure 4) and memory graphs (Figure 1)\n")
    add(f"![sharing](figure4_sharing.png)\n\n{fig4_text}.\n")
    add("Memory graphs of a team of 5 at period 15 (node images, edges, clusters; frames coloured by dominant source): "
        "[robot 1](memory_robot1.png), [robot 3](memory_robot3.png), [robot 5](memory_robot5.png).\n")

    add("## 9. Where we differ from the paper, and why\n")
    add("- **Data.** The paper filmed five real places with a digital camera; here five simulated areas are rendered by "
        "MuJoCo. They are cleaner and more regular (repeated textures, no people, steady light), which makes own frames "
        "more alike and raises provenance-appearance agreement.")
    add("- **Repetitions.** The paper ran each configuration once ('not repeatable'); we run every configuration with "
        "several seeds and give intervals, and the spread between seeds is of the order of the differences between "
        "periods, so a single run can show a trend, none, or the reverse.")
    add("- **Measure.** The paper judged each node by eye against the ground truth; we count provenance exactly and "
        "report appearance beside it. The two agree for most nodes; where they do not, provenance is the one that "
        "knows where a blended node came from.")
    add("- **Snapshot.** The paper's share % is one look at the memory at the end; with eps_b = 0.95 the memory keeps "
        "changing to the last input, so we also give the late-window mean.")
    add("- **What is unspecified.** The paper does not give the error cut alpha (we use Fritzke's 0.5), the frame-skip "
        "threshold, nor when within a round keyframes are learned (we follow DESIGN.md: own frame first, then last "
        "round's keyframes).\n")

    add("## Time of each stage\n")
    add("| stage | seconds |")
    add("|---|---|")
    for k, v in timings.items():
        add(f"| {k} | {v:.1f} |")
    (out / "report.md").write_text("\n".join(L) + "\n")
    write_json_atomic(out / "summary.json", {
        "trends": [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()} for r in trends],
        "trends_late": [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()} for r in trends_late],
        "fine_sweep_trend": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in fine_trend.items()},
        "study": study_table, "appearance": agreement, "blind_noise_nodes": noise_nodes,
        "team_size_rho": size_rho, "seed_sd": seed_sd,
        "fit_rankings": {name: rank_fits(f) for name, f in fits.items()}, "fit_method": FIT_METHOD_NOTE,
    })
