"""The words of a reproduction's report: ``report.md`` from :func:`report_numbers`' dict.

:func:`render_report` is pure: every sentence that states a direction or a comparison is
chosen by the numbers (the rules of :mod:`team.experiments.wording`: :func:`compare`,
:func:`direction`, :func:`order_of`, :func:`difference`), every parameter it quotes is read
from the dict, and an explanation (a mechanism) is given only when the numbers go its way.
One function a section, in the report's order.
"""

from __future__ import annotations

import numpy as np

from team.experiments.report_numbers import FRITZKE_ALPHA, PAPER_LOG_R2_OVER, PAPER_RANKING
from team.experiments.wording import (FEW, MIN_SAMPLES, R2_TOL, SHARE_TOL, SHORT_VERDICT, and_list, by_direction,
                                      difference, difference_text, enough, few, finite, fmt, interval_cell,
                                      order_of, plural, portion, ratio, rho_text, say, signed, teams)


def _interval_note(iv: dict) -> str:
    n, level = iv["seeds"], iv["level"]
    lo, hi = iv["bounds"]
    need = iv.get("min_samples", MIN_SAMPLES)
    if n <= 1:
        return "One seed per configuration: no interval, and no verdict.\n"
    few_words = (f" With n = {n}, fewer than {need} samples, no verdict is written (the verdict columns say so) "
                 f"and no bootstrap is computed: a percentile bootstrap of {n} samples can only span their range, "
                 f"which holds the mean far less often than {level:.0%} of the time.")
    if iv.get("datasets", 1) > 1:
        return (f"In brackets: the {level:.0%} percentile-bootstrap interval of the mean over n = {n} samples "
                f"(every learning seed on each of {iv['datasets']} training datasets recorded with different seeds, "
                f"so the intervals include the world's variation between recordings; {iv['bootstrap']} resamples "
                f"from a fixed seed), which stays within [{lo:g}, {hi:g}]. Below, 'over seeds' means over these "
                f"samples.\n") if not iv["small"] else (
                f"In brackets: the {level:.0%} t-interval of the mean over n = {n} samples (every learning seed on "
                f"each of {iv['datasets']} training datasets), clipped to [{lo:g}, {hi:g}] where marked *. **The "
                f"bands are wide because n is only {n}**.{few_words} Below, 'over seeds' means over these "
                f"samples.\n")
    if iv["small"]:
        return (f"In brackets: the {level:.0%} confidence interval of the mean over n = {n} seeds, a t-interval "
                f"with {plural(n - 1, 'degree')} of freedom, clipped to [{lo:g}, {hi:g}] where marked * (a share "
                f"cannot leave that range). **The bands are wide because n is only {n}**.{few_words}\n")
    return (f"In brackets: the {level:.0%} percentile-bootstrap interval of the mean over n = {n} seeds "
            f"({iv['bootstrap']} resamples from a fixed seed), which stays within [{lo:g}, {hi:g}].\n")


def _trend_sentence(rows, measure: str) -> str:
    """Which team sizes follow the paper's trend, by one measure; a team size with fewer
    samples than the minimum gets no verdict."""
    d = by_direction(rows)
    parts = []
    if d["falls"]:
        parts.append(f"falls with period (bootstrap interval of rho below 0, the paper's trend) for "
                     f"{teams(d['falls'])}")
    if d["rises"]:
        parts.append(f"rises with period (interval above 0, the reverse of the paper's trend) for "
                     f"{teams(d['rises'])}")
    if d["unclear"] or d["flat"]:
        parts.append(f"shows no clear trend for {teams(sorted(d['unclear'] + d['flat']))}")
    if d["few"]:
        ns = sorted({r["n"] for r in rows if r["direction"] == "few"})
        parts.append(f"has {FEW} for {teams(d['few'])} (n = {and_list(ns)}; the rule needs "
                     f"{MIN_SAMPLES})")
    judged = len(rows) - len(d["few"])
    k = len(d["falls"])
    if not judged:
        tail = "so this report says nothing of the paper's trend from these runs"
    elif k == judged:
        tail = ("so the paper's trend holds for every team size" if judged == len(rows) else
                f"so the paper's trend holds for every team size with a verdict ({judged} of {len(rows)})")
    elif k == 0:
        tail = ("so the paper's trend holds for no team size" if judged == len(rows) else
                f"so the paper's trend holds for none of the {plural(judged, 'team size')} with a verdict")
    else:
        tail = f"so the paper's trend holds for {k} of {plural(judged, 'team size')} with a verdict"
    return f"{measure} " + "; ".join(parts) + f": {tail}"


def _setup_section(nb) -> list[str]:
    s = nb["setup"]
    g = s["gng"]
    w, h = s["frame_shape"][1], s["frame_shape"][0]
    L = ["## Set-up\n"]
    if s.get("datasets", 1) > 1:
        L.append(f"- Training datasets: {s['datasets']}, `dataset/` (seed {s['dataset_seed']}) and "
                 f"`dataset_d1/`... (seeds {s['dataset_seed'] + 1}-{s['dataset_seed'] + s['datasets'] - 1}): the grid "
                 f"and the fine sweep run on each of them; the blind-robot runs, the study and the figures of single "
                 f"runs use `dataset/` only.")
    L.append(f"- Dataset: `dataset/` (seed {s['dataset_seed']}), {s['dataset_frames']} frames per robot at "
             f"{s['fps']:.0f} fps, {len(s['areas'])} robots in {', '.join(s['areas'])}; {w}x{h} grey frames.")
    desc = (f"max {g['max_nodes']} nodes, insert every {g['insert_every']} inputs, eps_b {g['eps_b']:g}, "
            f"eps_n {g['eps_n']:g}, max edge age {g['max_edge_age']}, error decay {g['error_decay']:g}, "
            f"alpha {g['alpha']:g}")
    alpha = ("alpha is not given in the paper; " +
             (f"{FRITZKE_ALPHA:g} is Fritzke's default" if np.isclose(g["alpha"], FRITZKE_ALPHA)
              else f"Fritzke's default would be {FRITZKE_ALPHA:g}"))
    if s["gng_differs"]:
        diff = ", ".join(f"{k} {ours:g} (paper {paper:g})" for k, (ours, paper) in s["gng_differs"].items())
        gng = f"- GNG: {desc}; **not the paper's parameters**: they differ in {diff}; {alpha}"
    else:
        gng = f"- GNG: the paper's parameters ({desc}; {alpha})"
    gng += (f"; frame skipping on (squared distance {g['skip_distance']:g})" if g["skip_same_winner"]
            else "; frame skipping off")
    if s["gng_varies"]:
        gng += f" (those of the first grid run: the runs differ in {', '.join(s['gng_varies'])})"
    L.append(gng + "; each memory starts from two random noise nodes.")
    per_seed = s["memories"] // max(1, s["seeds"])
    on = f" on each of {s['datasets']} datasets" if s.get("datasets", 1) > 1 else ""
    L.append(f"- Grid: teams of {and_list(s['teams'])} robots (robots 1..n), periods {', '.join(map(str, s['periods']))}, "
             f"{plural(s.get('learning_seeds', s['seeds']), 'learning seed')} each{on}, {s['rounds']} rounds: {s['runs']} "
             f"runs, {s['memories']} memories ({per_seed} per sample; the paper: 24 runs, 84 memories, once).")
    if s.get("datasets", 1) > 1:
        L.append("- A learning seed sets the start nodes and each robot's random choice of cluster; a dataset's seed "
                 "sets the world (speeds, light, wobble, parked cars). A sample is one learning seed on one dataset.")
    else:
        L.append("- A learning seed sets the start nodes and each robot's random choice of cluster; the dataset is "
                 "the same for all seeds.")
    late = s["late_fraction"]
    L.append("- Share measures, each the mean over a team's sighted robots, computed from provenance at the last "
             f"round (the paper's snapshot) and, beside it, averaged over the last {late:.0%} of rounds:")
    L.append("  - **share %** (`team_share_percent`, the paper's formula): 100/n sum x(i)/z(i), x(i) the nodes whose "
             "largest provenance component is not robot i's camera, so nodes of the random start (noise) count as "
             "shared. Figures 5 and 5-late show it.")
    L.append("  - **teammate %** (`team_teammate_percent`): nodes whose largest provenance component is a teammate "
             "(figure5_teammates.png).")
    L.append("  - **noise %** (`team_noise_percent`): nodes whose largest component is the random start; share % = "
             "teammate % + noise %.\n")
    return L


def _figure5_section(nb) -> list[str]:
    s, tr = nb["setup"], nb["trends"]
    L = ["## 1. Share % against sharing period (Figure 5)\n"]
    L.append("![Figure 5](figure5.png)\n")
    L.append("Figure 5 shows **share %**, the paper's formula (nodes not from the robot's own camera, the "
             "random-start noise included), at the last round.\n")
    periods = tr[0]["periods"]
    L.append("| team | " + " | ".join(f"p{int(p)}" for p in periods) +
             " | Spearman rho (95% bootstrap CI over seeds) | verdict |")
    L.append("|---|" + "---|" * (len(periods) + 2))
    for row in tr:
        L.append(f"| {row['team_size']} | " + " | ".join(interval_cell(c) for c in row["cells"]) +
                 f" | {rho_text(row)} | {row['verdict']} |")
    L.append("\n" + _interval_note(nb["intervals"]))
    late = s["late_fraction"]
    L.append(f"The same with the late-window mean (last {late:.0%} of rounds), which averages out the fluctuation "
             "of a single snapshot ([figure5_late.png](figure5_late.png)):\n")
    L.append("| team | Spearman rho (95% CI) | verdict | share % at the shortest / longest period |")
    L.append("|---|---|---|---|")
    for row in nb["trends_late"]:
        L.append(f"| {row['team_size']} | {rho_text(row)} | {row['verdict']} | {row['first']:.1f} / {row['last']:.1f} |")
    L.append(f"\n**The paper** reports that share % falls as the period grows (more frequent sharing, more shared "
             f"memory), a monotonic curve with negative gradient, for every team size. **Here**, at {s['rounds']} "
             f"rounds, {_trend_sentence(tr, 'share %')}. By the late-window mean, "
             f"{_trend_sentence(nb['trends_late'], 'share %')}. See section 5 for what it depends on.\n")

    L.append("**Teammate %** against period (nodes whose largest provenance component is a teammate, the random "
             "start excluded; [figure5_teammates.png](figure5_teammates.png)):\n")
    L.append("![Teammate % against period](figure5_teammates.png)\n")
    L.append("| team | " + " | ".join(f"p{int(p)}" for p in nb["trends_teammate"][0]["periods"]) +
             " | Spearman rho (95% CI) | verdict |")
    L.append("|---|" + "---|" * (len(nb["trends_teammate"][0]["periods"]) + 2))
    for row in nb["trends_teammate"]:
        L.append(f"| {row['team_size']} | " + " | ".join(interval_cell(c) for c in row["cells"]) +
                 f" | {rho_text(row)} | {row['verdict']} |")
    pairs = [(a, b) for a, b in zip(tr, nb["trends_teammate"]) if "few" not in (a["direction"], b["direction"])]
    same = [a["team_size"] for a, b in pairs if a["direction"] == b["direction"]]
    differ = [a["team_size"] for a, b in pairs if a["direction"] != b["direction"]]
    if not pairs:
        agree = "neither measure has enough samples for a verdict, so they are not compared"
    elif not differ:
        agree = ("the same verdict as share % for every team size" if len(pairs) == len(tr)
                 else f"the same verdict as share % for {teams(same)}")
    elif same:
        agree = f"the same verdict as share % for {teams(same)} and another for {teams(differ)}"
    else:
        agree = ("another verdict than share % for every team size" if len(differ) == len(tr)
                 else f"another verdict than share % for {teams(differ)}")
    L.append(f"\nBy teammate %, {_trend_sentence(nb['trends_teammate'], 'the share')}; {agree}.\n")

    no = nb["noise_percent"]
    L.append("**Noise %** (nodes dominated by the random start; mean over seeds), the part of share % that "
             "teammate % leaves out:\n")
    L.append("| team | " + " | ".join(f"p{p}" for p in no["periods"]) + " |")
    L.append("|---|" + "---|" * len(no["periods"]))
    for n, vals in no["by_team"].items():
        L.append(f"| {n} | " + " | ".join(f"{v:.1f}" for v in vals) + " |")
    d = no.get("shortest_minus_longest")
    text = (f"\nNoise makes up {no['mean']:.1f} percentage points of share % on average (at most "
            f"{no['max']['value']:.1f}, team of {no['max']['team_size']} at period {no['max']['period']}); averaged "
            f"over team sizes it is {no['shortest_period']:.1f} at the shortest period and "
            f"{no['longest_period']:.1f} at the longest")
    if d is not None:
        word = say(d, more="larger at the shortest period", less="smaller at the shortest period",
                   same=f"no clear difference (beyond {SHARE_TOL:g} point)")
        text += f" ({difference_text(d)}, paired by sample): {word}"
    L.append(text + ".\n")
    return L


def _team_size_section(nb) -> list[str]:
    ts = nb["team_size"]
    L = ["## 2. Effect of team size\n"]
    L.append("| team size | mean share % over periods and seeds (95% CI over seeds) |")
    L.append("|---|---|")
    for n, iv in ts["by_size"].items():
        L.append(f"| {n} | {interval_cell(iv)} |")
    d = ts["direction"]
    n = ts.get("samples")
    said = {"rises": "larger teams share more", "falls": "larger teams share less",
            "unclear": "no clear difference between team sizes (the interval includes 0)",
            "flat": "no trend (share % does not change with team size, or there is one team size only)",
            "few": few(n)}[d]
    L.append(f"\nSpearman rho of share % (mean over periods, per seed) against team size: "
             f"{rho_text({**ts, 'n': n})}: {said}. The paper: larger teams share more and 'some robots could be "
             f"overwhelmed with information coming from other robots', more acutely as the team grows. "
             + {"rises": "Here the same holds. ", "falls": "Here it is the reverse. ",
                "unclear": "Here the data do not decide. ", "flat": "", "few": ""}[d])
    flows = ts["flows"]
    if len(flows) >= 2:
        a, b = min(flows), max(flows)
        fa, fb = flows[a], flows[b]
        kf = (f"{fa['keyframes']:.0f} keyframes per 1000 rounds in a team of {a} against {fb['keyframes']:.0f} in a "
              f"team of {b}")
        to = f"{fa['taken_over']:.1f} against {fb['taken_over']:.1f} own nodes taken over per 1000 rounds"
        diff = ts.get("taken_over_difference") or {"direction": "few", "n": 0}
        taken = diff["direction"]
        if d == "rises" and taken == "more":
            text = (f"With more teammates each robot receives n-1 keyframes per period ({kf}), so more of its own "
                    f"nodes are taken over ({to}; {difference_text(diff, unit='')}).")
        elif d == "rises" and taken in ("less", "same"):
            how = "yet fewer" if taken == "less" else "yet not clearly more"
            text = (f"Each robot receives n-1 keyframes per period ({kf}), {how} of its own nodes are taken "
                    f"over ({to}; {difference_text(diff, unit='')}): the difference lies elsewhere (births minus "
                    f"deaths of foreign nodes: {fa['structural']:+.1f} against {fb['structural']:+.1f} per 1000 "
                    f"rounds).")
        else:
            text = (f"Each robot receives n-1 keyframes per period ({kf}), and {to} in the smaller and the larger "
                    f"team" + (f" (on the flows, n = {diff['n']}: {FEW}, the rule needs {MIN_SAMPLES})"
                               if taken == "few" else
                               f" ({difference_text(diff, unit='')})") + ".")
        inst = ts.get("flow_samples", 0)
        L[-1] += text + (f" (Flows of the study's {fa['rounds']}-round runs without frame skipping, "
                         f"{plural(inst, 'instrumented seed')}.)")
    tp = ts["teammate_per_teammate"]
    if len(tp) >= 2:
        a, b = min(tp), max(tp)
        diff = ts["teammate_per_teammate_difference"]
        word = say(diff, more="more per teammate in the larger team", less="less per teammate in the larger team",
                   same=f"no clear difference (beyond {SHARE_TOL:g} point)")
        L[-1] += (f" Per teammate, a memory holds {tp[a]:.1f}% of its nodes from each teammate in a team of {a} and "
                  f"{tp[b]:.1f}% in a team of {b} ({difference_text(diff)}): {word}.")
    L[-1] += "\n"
    return L


def _fits_section(nb) -> list[str]:
    s, fine = nb["setup"], nb["fine_sweep_trend"]
    fits = nb["fits"]
    L = ["## 3. Fitted curves\n", "![fine sweep](fine_sweep.png)\n"]
    ps = [int(p) for p in fine["periods"]]
    step = f" step {fine['step']:g}" if fine["step"] else ""
    L.append(f"Fine sweep (team of {fine['team_size']}, periods {ps[0]}-{ps[-1]}{step}, mean of "
             f"{plural(fine['seeds'], 'seed')}): Spearman rho {rho_text(fine)}: {fine['verdict']}.\n")
    L.append("| curve set | " + " | ".join(f"{m} R^2" for m in PAPER_RANKING) +
             " | our ranking | log slope b (95% CI) | log R^2 (95% CI) | log R^2, paper | ours against the paper's |")
    L.append("|---|" + "---|" * (len(PAPER_RANKING) + 5))

    def ci(x, lo, hi):
        return f"{signed(x)} ({signed(lo)}, {signed(hi)})" if finite(lo, hi) else f"{signed(x)} ({no_ci})"

    def r2ci(x, lo, hi):
        return f"{fmt(x, 2)} ({fmt(lo, 2)}, {fmt(hi, 2)})" if finite(lo, hi) else f"{fmt(x, 2)} ({no_ci})"

    against_words = {"more": "higher", "less": "lower", "same": "no clear difference", "few": FEW,
                     "unknown": "n/a", "about": "about the same"}
    for name_, f in fits.items():
        no_ci = f"no interval: n = {f['samples']}" if not enough(f["samples"]) else "no interval"
        if name_ == "fine_sweep":
            paper, against = " > ".join(PAPER_RANKING), ("the same ranking" if f["ranking"] == PAPER_RANKING
                                                         else "another ranking")
        elif f["paper_log_r2"] is not None:
            p = f["paper_log_r2"]
            paper = f"over {p:g}" if f["team_size"] in PAPER_LOG_R2_OVER else f"{p:g}"
            against = against_words[f["against_paper"]]
        else:
            paper, against = "not given", "n/a"
        L.append(f"| {name_} | " + " | ".join(fmt(f['r2'][m], 2) for m in PAPER_RANKING) +
                 f" | {' > '.join(f['ranking'])} | {ci(f['log_b'], f['log_b_lo'], f['log_b_hi'])} | "
                 f"{r2ci(f['r2']['log'], f['log_r2_lo'], f['log_r2_hi'])} | {paper} | {against} |")
    L.append("\n" + nb["fit_method"] + " The intervals are percentile bootstraps over samples of the fits of the "
             f"resampled mean curve; 'ours against the paper's' is higher or lower only when the interval of our "
             f"log R^2 lies beyond the paper's value by more than {R2_TOL:g}. With fewer than {MIN_SAMPLES} samples "
             f"no interval is computed and no verdict is written.")
    grid_fits = {k: v for k, v in fits.items() if k != "fine_sweep"}
    fine_fit = fits["fine_sweep"]
    by_sign = {"less": [], "more": [], "same": [], "few": [], "about": [], "unknown": []}
    for v in grid_fits.values():
        by_sign[v["log_b_sign"]].append(v["team_size"])
    fine_sign = {"less": "negative (its interval lies below 0: the curve falls)",
                 "more": "positive (its interval lies above 0: the curve rises)",
                 "same": "of no clear sign (its interval includes 0)", "about": "of no clear sign",
                 "unknown": "not measured",
                 "few": f"{signed(fine_fit['log_b'])}, with {few(fine_fit['samples'])} on its sign"}[
        fine_fit["log_b_sign"]]
    parts = []
    if by_sign["less"]:
        parts.append(f"negative for {teams(by_sign['less'])}")
    if by_sign["more"]:
        parts.append(f"positive for {teams(by_sign['more'])}")
    if by_sign["same"] or by_sign["about"] or by_sign["unknown"]:
        parts.append(f"of no clear sign for {teams(sorted(by_sign['same'] + by_sign['about'] + by_sign['unknown']))}")
    if by_sign["few"]:
        values = ", ".join(signed(grid_fits[f'team_{n}']['log_b']) for n in by_sign["few"])
        parts.append(f"{values} for {teams(by_sign['few'])}, with {FEW} on its sign")
    L.append(f"\nThe log slope b (y = a + b ln x) gives the direction: the paper's curves fall (b < 0); an R^2 alone "
             f"does not say whether a curve falls or rises. Here b is {fine_sign} for the fine sweep"
             + (f"; on the grid it is {'; '.join(parts)}." if parts else "."))
    if grid_fits:
        better = [v["team_size"] for v in grid_fits.values() if v["log_over_linear"] == "more"]
        worse = [v["team_size"] for v in grid_fits.values() if v["log_over_linear"] == "less"]
        judged = [v["team_size"] for v in grid_fits.values() if v["log_over_linear"] not in ("few", "unknown")]
        if judged:
            text = (f"The paper found the log curve better than the straight line for every team size; here its "
                    f"R^2 is higher than the line's (the interval of the difference above 0) for "
                    f"{len(better)} of {plural(len(judged), 'team size')} with a verdict ({teams(better)})")
            text += f" and lower for {teams(worse)}." if worse else "."
        else:
            text = (f"The paper found the log curve better than the straight line for every team size; whether it "
                    f"is here: {few(min(v['samples'] for v in grid_fits.values()))} (the R^2 of both are in the "
                    f"table).")
        L.append(text)
    fine_rank = fits["fine_sweep"]["ranking"]
    same_rank = "is the paper's" if fine_rank == PAPER_RANKING else "differs from the paper's"
    L.append(f"On the fine sweep our ranking {same_rank} "
             f"({' > '.join(PAPER_RANKING)}); our best model is {fine_rank[0]} with R^2 "
             f"{fmt(fits['fine_sweep']['r2'].get(fine_rank[0]), 2)}: the ranking of the mean curve's fits, which "
             f"has no interval.")
    P, F = len(s["periods"]), len(ps)
    dof = P - 4
    fair = (f"the fine sweep's {F} points are the fairer test" if F > P else
            f"the fine sweep, with {F} points, is no fairer a test")
    L.append(f"\nA polynomial of order 3 always fits at least as well as a line (it contains it), and with {P} "
             f"periods it has only {plural(dof, 'residual degree')} of freedom, so 'poly3 best' says "
             f"little on the grid; {fair}. When share % does not change with period, every model's R^2 is small: "
             f"a good fit needs a trend.\n")
    return L


def _seed_section(nb) -> list[str]:
    sv = nb["seed_variation"]
    several = sv.get("datasets", 1) > 1
    L = ["## 4. How much the results vary between seeds" + (" and datasets" if several else "") + "\n"]
    if sv["seeds"] > 1:
        rel = order_of(sv["seed_sd"], sv["period_sd"])
        what = f"{sv['seeds']} samples (seeds x datasets)" if several else f"{sv['seeds']} seeds"
        L.append(f"Mean standard deviation of the team share % between {what}, over the grid's "
                 f"configurations: {fmt(sv['seed_sd'])} percentage points; the differences between periods "
                 f"(standard deviation over periods of the seed-mean share %, averaged over team sizes): "
                 f"{fmt(sv['period_sd'])} points. The spread between seeds is {rel} the differences between "
                 f"periods. The paper ran each configuration once and notes that 'Figure 5 cannot be reproduced "
                 f"exactly for every run'. The confidence bands of Figure 5 show the spread per point.\n")
    else:
        L.append("One seed per configuration: the spread between seeds is not measured (the paper, too, ran each "
                 "configuration once and notes that 'Figure 5 cannot be reproduced exactly for every run').\n")
    return L


def _mechanism(nb) -> str:
    """The explanation of section 5. Each mechanism is said to work only when the paired
    differences of its flows (over instrumented samples) go its way; with fewer samples
    than the minimum, the flows are given as numbers, with what each one is, and no way."""
    m = nb["mechanism"]
    if m is None:
        return ""
    n, short, long_, lo, hi = m["team_size"], m["short"], m["long"], m["p_lo"], m["p_hi"]
    f0 = m["flows"][short]
    a, b = f0[lo], f0[hi]
    k = m["samples"][short]
    dif = m["differences"][short]
    text = (f"In a team of {n}, keyframes arrive {a['keyframes']:.0f} times per 1000 rounds at period {lo} and "
            f"{b['keyframes']:.0f} times at period {hi}, and take over {a['taken_over']:.1f} against "
            f"{b['taken_over']:.1f} own nodes")
    fill = nb["fill"]
    if not enough(k):
        text += (f" (on the flows of {plural(k, 'instrumented seed')}, {FEW}: the rule needs {MIN_SAMPLES} samples, "
                 f"so what follows gives the flows and what each one is, not which way they go). ")
        text += (f"Echoes, teammates relaying this robot's own keyframes back with their provenance, turn "
                 f"{a['echo']:.1f} foreign nodes back into own ones at period {lo} and {b['echo']:.1f} at period "
                 f"{hi}. Births minus deaths of foreign nodes (Algorithm 1 inserts each new node beside the largest "
                 f"error, and a keyframe adds its squared distance to the error of the node it lands on) are "
                 f"{a['structural']:+.1f} at period {lo} and {b['structural']:+.1f} at period {hi}. ")
        for length in (short, long_) if long_ != short else (short,):
            f = m["flows"][length]
            if lo in f and hi in f:
                text += (f"Over {length} rounds the net gain of foreign nodes is {f[lo]['net']:+.1f} per 1000 rounds "
                         f"at period {lo} and {f[hi]['net']:+.1f} at period {hi}, and the late share "
                         f"{f[lo]['share']:.1f}% and {f[hi]['share']:.1f}%. ")
        if fill["median_round"] is not None:
            text += (f"A memory starts from two noise nodes and is full by round {fill['median_round']:.0f} (median "
                     f"over the grid runs, {fill['median_round'] / short:.0%} of the shorter run). ")
        return text
    text += f" ({difference_text(dif['taken_over'], unit='')}, over {plural(k, 'instrumented seed')}): "
    kr, tr = ratio(a["keyframes"], b["keyframes"]), ratio(a["taken_over"], b["taken_over"])
    grows = dif["taken_over"]["direction"]
    over = m["overwritten"][short]
    if grows == "more":
        if finite(tr, kr) and tr <= kr / 2:
            pace = "but much more slowly than it"
        elif finite(tr, kr) and tr < kr / 1.2:
            pace = "but more slowly than it"
        elif finite(tr, kr) and tr > kr * 1.2:
            pace = "faster than it"
        else:
            pace = "about in proportion to it"
        text += f"takeovers grow with the sharing rate, {pace} ({fmt(tr)} times against {fmt(kr)} times)"
        if "slowly" in pace and finite(over) and over > 0.5:
            text += (f", because most keyframes ({100 * over:.0f}%) land on foreign nodes already there")
        text += ". "
    elif grows == "less":
        text += "takeovers shrink as sharing grows more frequent. "
    else:
        text += "takeovers do not clearly change with the sharing rate. "
    echo_against = dif["echo"]["direction"] == "more"
    births_against = dif["structural"]["direction"] == "less"
    text += {2: "Two flows work against the rate. ", 1: "One flow works against the rate. ",
             0: "Neither echoes nor births clearly work against the rate. "}[echo_against + births_against]
    if echo_against:
        text += (f"Echoes: with frequent sharing, teammates relay this robot's own keyframes back, provenance and "
                 f"all, and turn {a['echo']:.1f} (period {lo}) against {b['echo']:.1f} (period {hi}) foreign nodes "
                 f"back into own ones ({difference_text(dif['echo'], unit='')}). ")
    else:
        text += (f"Echoes (teammates relaying this robot's own keyframes back) turn {a['echo']:.1f} foreign nodes "
                 f"back into own ones at period {lo} and {b['echo']:.1f} at period {hi} "
                 f"({difference_text(dif['echo'], unit='')}): not clearly more with frequent sharing, so they are "
                 f"not shown to work against the rate. ")
    if births_against:
        text += (f"Births: a rarely refreshed foreign node has drifted far from its teammate's newer keyframe, the "
                 f"keyframe adds that large squared distance to the node's error, and Algorithm 1 inserts the next "
                 f"node beside the largest error, born foreign from foreign parents ({b['structural']:+.1f} at "
                 f"period {hi} against {a['structural']:+.1f} at period {lo}, births minus deaths; "
                 f"{difference_text(dif['structural'], unit='')}). ")
    else:
        text += (f"Births of foreign nodes do not clearly favour rare sharing here: {b['structural']:+.1f} at period "
                 f"{hi} against {a['structural']:+.1f} at period {lo} (births minus deaths; "
                 f"{difference_text(dif['structural'], unit='')}). ")

    def balance(f, length):
        x, y = f[lo], f[hi]
        d = m["differences"][length]
        net = say(d["net"], "larger", "smaller", "not clearly different")
        share = say(d["share"], "higher", "lower", "not clearly different")
        way = {"higher": "the paper's direction", "lower": "the reverse of the paper's",
               "not clearly different": "no clear difference"}.get(share, FEW)
        return (f"Over {length} rounds the net gain of foreign nodes is {x['net']:+.1f} per 1000 rounds at period "
                f"{lo} and {y['net']:+.1f} at period {hi} ({net} with frequent sharing), and the late share "
                f"{x['share']:.1f}% against {y['share']:.1f}% ({difference_text(d['share'])}): {share} with "
                f"frequent sharing, {way}. ")

    text += balance(f0, short)
    if long_ != short:
        f1 = m["flows"][long_]
        if lo in f1 and hi in f1 and enough(m["samples"][long_]):
            text += (f"Echoes over {long_} rounds: {f1[lo]['echo']:.1f} and {f1[hi]['echo']:.1f}; births "
                     f"{f1[lo]['structural']:+.1f} and {f1[hi]['structural']:+.1f}. ")
            text += balance(f1, long_)
        d0, d1 = m["direction"][short], m["direction"][long_]
        if "few" in (d0, d1):
            pass
        elif d0 != d1:
            text += (f"The direction of the late share changes between {short} rounds ({SHORT_VERDICT[d0]}) and "
                     f"{long_} rounds ({SHORT_VERDICT[d1]}). ")
            if fill["median_round"] is not None:
                text += (f"A memory starts from two noise nodes and is full by round {fill['median_round']:.0f} "
                         f"(median over the grid runs, {fill['median_round'] / short:.0%} of the shorter run); the "
                         f"share at {short} rounds still carries that transient, and the longer runs show where the "
                         f"balance of these flows settles for each period. ")
        else:
            text += (f"The direction of the late share is the same at {short} and {long_} rounds "
                     f"({SHORT_VERDICT[d0]}). ")
    return text


def _study_section(nb) -> list[str]:
    st, ke = nb["study"], nb["keyframe_effect"]
    rows = st["rows"]
    L = ["## 5. What the trend depends on\n"]
    if st["loop"]:
        loop = (f"Runs longer than the {st['recording_frames']}-frame recording **replay the recorded patrol in "
                f"loops** (`--loop`: each robot drives its route again), they do not record longer.")
    else:
        loop = (f"No run is longer than the {st['recording_frames']}-frame recording, so none has to replay the "
                f"recorded patrol in loops.")
    skip = (f" Frame skipping is the paper's optional rule (skip an input whose winner is the previous input's "
            f"winner, within a squared distance of {st['skip_distance']:g})." if st["skip_distance"] is not None else "")
    L.append(f"Teams of {and_list(st['teams'])}, periods {', '.join(map(str, st['periods']))}, "
             f"{plural(st['seeds'], 'seed')}; "
             f"run lengths {', '.join(map(str, st['lengths']))} rounds. {loop}{skip}\n")
    L.append("| rounds | frame skip | team | share % by period (final) | rho final (CI) | verdict (final) | rho late (CI) | verdict (late) | keyframes taking over an own node | own frames winning back a foreign node |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        by = ", ".join(f"p{p} {v:.1f}" for p, v in row["final"]["by_period"].items())
        fi, la = row["final"], row["late"]
        L.append(f"| {row['length']}{' (loop)' if row['loop'] else ''} | {'on' if row['skip'] else 'off'} | "
                 f"{row['team_size']} | {by} | {rho_text(fi)} | {fi['verdict']} | {rho_text(la)} | {la['verdict']} | "
                 f"{fmt(100 * row['gain_per_keyframe'], 0)}% | {fmt(100 * row['loss_per_own_frame'], 1)}% |")
    inst = st["instrumented_seeds"]
    seeds = f"{'seed' if len(inst) == 1 else 'seeds'} {and_list(inst)}" if inst else "no seed"
    L.append(f"\nThe flows of foreign nodes by period ({seeds}, no frame skipping), per 1000 rounds of one "
             "robot: keyframes received, own nodes taken over by them, foreign nodes won back by own frames, foreign "
             "nodes won back by echoes (a teammate relaying this robot's own keyframe, provenance and all), and the "
             "structural rest (born foreign by insertion minus died isolated); they add up to the change in foreign "
             "nodes. Last, the late-window share %:\n")
    L.append("| rounds | team | period | keyframes | taken over | won back | echoes | born - died | share % (late) |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        if row["skip"]:
            continue
        for period, f in sorted(row["flows_by_period"].items()):
            L.append(f"| {row['length']} | {row['team_size']} | {period} | {f['keyframes']:.0f} | "
                     f"{f['taken_over']:.1f} | {f['won_back']:.1f} | {f['echo']:.1f} | {f['structural']:+.1f} | "
                     f"{f['share']:.1f} |")
    label = lambda r: f"{r['length']} rounds, skip {'on' if r['skip'] else 'off'}, team {r['team_size']}"  # noqa: E731
    holding = [label(r) for r in rows if r["late"]["direction"] == "falls"]
    reversed_ = [label(r) for r in rows if r["late"]["direction"] == "rises"]
    unclear = [label(r) for r in rows if r["late"]["direction"] in ("unclear", "flat")]
    few_rows = [r for r in rows if r["late"]["direction"] == "few"]
    if len(few_rows) == len(rows):
        L.append(f"\nBy the late-window mean: {few(min(r['late']['n'] for r in rows))} in every setting, so this "
                 f"section gives the numbers and says of none of them which way the trend goes.\n")
    else:
        text = (f"\nBy the late-window mean the paper's trend holds under: "
                f"{'; '.join(holding) or 'none of these settings'}; it is reversed under: {'; '.join(reversed_) or 'none'}; "
                f"it is unclear under: {'; '.join(unclear) or 'none'}")
        if few_rows:
            text += f"; {FEW} under: {'; '.join(label(r) for r in few_rows)}"
        L.append(text + ".\n")

    eps = ke["eps_b"]
    how = "almost completely" if eps >= 0.9 else f"{eps:.0%} of the way"
    switch = ("so a single input makes the input's source the node's dominant one" if eps > 0.5 else
              "so a single input does not always make the input's source the node's dominant one")
    text = (f"**Why, from the memories themselves.** With eps_b = {eps:g} every input, an incoming keyframe "
            f"included, moves its nearest node {how} onto it, provenance with it, {switch}. ")
    g, o, lo_ = ke["gain"], ke["overwritten"], ke["loss"]
    if g and o and lo_:
        most = "most" if o["mean"] > 0.5 else "a minority"
        text += (f"Of the incoming keyframes, {fmt(100 * g['mean'], 0)}% take over an own node (range "
                 f"{fmt(100 * g['min'], 0)}-{fmt(100 * g['max'], 0)}% over the settings above) and "
                 f"{fmt(100 * o['mean'], 0)}% ({most}) land on a node that is already foreign (a teammate's node "
                 f"refreshed or replaced); {fmt(100 * lo_['mean'], 2)}% of own frames win a foreign node back (the "
                 f"keyframes' rate is {fmt(ratio(g['mean'], lo_['mean']))} times the own frames'). ")
    L.append(text)
    L.append(_mechanism(nb))
    fill, snap = nb["fill"], nb["snapshot"]
    if fill["filled"]:
        full = (f"The memories fill to {fill['max_nodes']} nodes by round {fill['median_round']:.0f} (median over "
                f"the {fill['filled']} grid runs that filled"
                + (f"; {fill['runs'] - fill['filled']} of {fill['runs']} never did" if fill["filled"] < fill["runs"]
                   else "") + "). ")
    else:
        full = f"No grid run's memories all reached {fill['max_nodes']} nodes. "
    fluct = ("A single snapshot at the last round is a draw from a fluctuating balance" if snap["mean_abs_diff"] >= 1.0
             else "A single snapshot at the last round is close to the late-window mean here")
    L.append(full + f"{fluct}: it differs from the late-window mean by {snap['mean_abs_diff']:.1f} percentage points "
             f"on average (at most {snap['max_abs_diff']:.1f}; see "
             f"[{nb['showcase']['share_figure']}]({nb['showcase']['share_figure']})).\n")
    return L


def _blind_section(nb) -> list[str]:
    b = nb["blind"]
    L = ["## 6. The blind robot (paper Figure 3)\n", "![blind robot's memory](memory_blind_robot.png)\n"]
    comp = ", ".join(f"{k} {v}" for k, v in b["composition"].items())
    text = (f"{b['sighted']} sighted robots and one blind robot (robot {b['blind_id']}, no camera), period "
            f"{b['period']}. The blind robot's memory holds no node of its own (it has none); its composition by "
            f"dominant source: {comp} ({b['nodes']} nodes, {b['clusters']} clusters, {b['keyframes_received']} "
            f"keyframes received). Over {plural(b['seeds'], 'seed')} it ended with {and_list(b['noise_nodes'])} "
            f"{'node' if b['noise_nodes'] == [1] else 'nodes'} dominated by its start noise. Every memory starts from two noise nodes; the blind robot has "
            f"nothing else to share in its first periods, so it broadcasts its noise. ")
    kept = sum(1 for k in b["noise_nodes"] if k > 0)
    if kept == len(b["noise_nodes"]):
        text += (f"A noise cluster lingers in its memory in {'the one seed' if kept == 1 else 'every seed'}, as the "
                 f"paper's 'noise cluster 5' does. ")
    elif kept:
        text += (f"A noise cluster lingers in its memory in {kept} of {plural(len(b['noise_nodes']), 'seed')}, as the paper's "
                 f"'noise cluster 5' does; in the others none is left. ")
    else:
        text += "Unlike the paper's 'noise cluster 5', no noise node is left in its memory at the end. "
    if b["noise_mass"] is not None:
        text += (f"The sighted teammates' memories held a total noise provenance mass of "
                 f"{and_list(fmt(m, 2) for m in b['noise_mass'])} node-equivalents")
        ctrl = b["control"]
        if ctrl:
            d = b["difference"]
            text += (f", against {and_list(fmt(c['without'], 2) for c in ctrl)} for the same {b['sighted']} "
                     f"robots without the blind robot (grid runs of the same seeds; with minus without "
                     f"{difference_text(d, 2, unit='')}): ")
            text += say(d, more="more with the blind robot, so provenance shows the blind robot's noise still "
                               "carried by its teammates",
                        less="less with the blind robot, so provenance does not show its noise lasting in its "
                             "teammates",
                        same="no clear difference, so provenance does not show its noise lasting in its teammates",
                        few_words=few(d["n"]))
        text += "."
    L.append(text + "\n")
    return L


def _appearance_section(nb) -> list[str]:
    a = nb["appearance"]
    L = ["## 7. Provenance against appearance\n"]
    text = (f"Over the grid's memories, {a['nodes']} nodes not dominated by noise: the area of the dominant "
            f"provenance source equals the area of the nearest recorded frame (the paper's manual check, automated) "
            f"for **{fmt(100 * a['rate'])}%**. ")
    if a["disagree"]:
        text += (f"Of the {a['disagree']} disagreeing nodes, {a['mixed']} ({portion(a['mixed'], a['disagree'])}) "
                 f"have mixed provenance (largest component under {a['mixed_below']:g}: blends of keyframes from "
                 f"several robots, whose mean image can look like a third area or like none), and {a['asphalt']} "
                 f"are car park against road (both asphalt under trees and sky). ")
        if a["most_common_pair"]:
            p, q = a["most_common_pair"]
            text += f"The most common confusion is {p} against {q} ({a['most_common_pair_nodes']} nodes). "
        d = a.get("rms_gap") or difference([], rng=None)
        text += (f"Disagreeing nodes are at a mean RMS pixel distance of {fmt(a['rms_disagree'], 3)} from the "
                 f"nearest recorded frame, agreeing ones at {fmt(a['rms_agree'], 3)} (per sample, disagreeing minus "
                 f"agreeing: {difference_text(d, 3, unit='')})")
        if d["direction"] == "more":
            text += (": disagreeing nodes are further from any recorded frame, the blurred relays the paper "
                     "describes ('the outcome fidelity is reduced').")
        elif d["direction"] == "less":
            text += (": disagreeing nodes are nearer to a recorded frame, not blurred relays but sharp images that "
                     "look like another area than the one they came from.")
        elif d["direction"] == "few":
            text += f": {few(d['n'])}."
        else:
            text += ": no clear difference, so distance does not tell them apart."
    else:
        text += "No node disagrees."
    L.append(text + "\n")
    return L


def _figure4_text(f4) -> str:
    if f4 is None:
        return "(not drawn)"
    if not f4["relayed"]:
        return "no keyframe was relayed in this run (it is too short for a teammate's keyframe to win a cluster)"
    o, r = f4["origin"], f4["relayer"]
    text = (f"{o}'s keyframe of round {f4['origin_round']} ({o} {f4['origin_weight']:.2f}); relayed by {r} in round "
            f"{f4['relay_round']}: RMS difference {f4['relay_rms']:.3f}, provenance {o} {f4['relay_origin_weight']:.2f}, "
            f"{r} {f4['relay_relayer_weight']:.2f}")
    if f4["next"]:
        nx = f4["next"]
        text += (f"; and passed on by {nx['sender']} in round {nx['round']}: RMS difference to the original "
                 f"{nx['rms']:.3f}")
        text += (" (further from it than the first relay)" if nx["rms"] > f4["relay_rms"] else
                 " (no further from it than the first relay)")
    return text


def _differ_section(nb) -> list[str]:
    a, sv, g = nb["appearance"], nb["seed_variation"], nb["setup"]["gng"]
    snap, st = nb["snapshot"], nb["study"]
    L = ["## 10. Where we differ from the paper, and why\n"]
    L.append(f"- **Data.** The paper filmed five real places with a digital camera; here {len(nb['setup']['areas'])} "
             f"simulated areas are rendered by MuJoCo (procedural textures, no people, steady light). The paper "
             f"gives no figure for how often its nodes match their ground truth; here provenance and appearance "
             f"agree for {fmt(100 * a['rate'])}% of nodes.")
    if sv["seeds"] > 1:
        rel = order_of(sv["seed_sd"], sv["period_sd"])
        so = ("so a single run can show a trend, none, or the reverse" if rel in ("larger than", "of the order of")
              else "so a single run would mostly show the trend of the mean")
        L.append(f"- **Repetitions.** The paper ran each configuration once ('not repeatable'); we run every "
                 f"configuration with {sv['seeds']} seeds and give intervals, and the spread between seeds "
                 f"({fmt(sv['seed_sd'])} points) is {rel} the differences between periods ({fmt(sv['period_sd'])} "
                 f"points), {so}.")
    else:
        L.append("- **Repetitions.** Like the paper, this reproduction ran each configuration once, so it cannot "
                 "say how much a single run varies.")
    rate = a["rate"]
    agree = ("for most nodes" if finite(rate) and rate > 0.5 else "for fewer than half of the nodes")
    L.append(f"- **Measure.** The paper judged each node by eye against the ground truth; we count provenance "
             f"exactly and report appearance beside it. The two agree {agree} ({fmt(100 * rate)}%); where they do "
             f"not, provenance is the one that knows where a blended node came from.")
    moves = ("keeps changing to the last input" if snap["mean_abs_diff"] >= 1.0 else
             "changes little by the end of the run")
    L.append(f"- **Snapshot.** The paper's share % is one look at the memory at the end; with eps_b = {g['eps_b']:g} "
             f"the memory {moves} (the last snapshot differs from the late-window mean by "
             f"{snap['mean_abs_diff']:.1f} points on average), so we also give the late-window mean.")
    alpha = (f"we use Fritzke's {FRITZKE_ALPHA:g}" if np.isclose(g["alpha"], FRITZKE_ALPHA)
             else f"we use {g['alpha']:g}, not Fritzke's {FRITZKE_ALPHA:g}")
    skip = (f"the frame-skip threshold (we use a squared distance of {st['skip_distance']:g})"
            if st["skip_distance"] is not None else "the frame-skip threshold")
    L.append(f"- **What is unspecified.** The paper does not give the error cut alpha ({alpha}), {skip}, nor when "
             f"within a round keyframes are learned (we follow DESIGN.md: own frame first, then last round's "
             f"keyframes).\n")
    return L


def render_report(numbers: dict) -> str:
    """The markdown of ``report.md`` from :func:`report_numbers`' dict (pure: no files, no
    randomness); every direction and comparison in it is chosen by the numbers."""
    nb = numbers
    name = nb["name"]
    L = [f"# Robot teams sharing visual memories: {name} report\n",
         "Generated by `robot-team " + name + "` from the runs under `runs/`; every number below is computed from "
         "the saved results, the paper's are quoted from its section 4. Nothing was tuned towards the paper's curve.\n"]
    if nb.get("memory_line"):
        L.append(nb["memory_line"] + "\n")
    L += _setup_section(nb)
    L += _figure5_section(nb)
    L += _team_size_section(nb)
    L += _fits_section(nb)
    L += _seed_section(nb)
    L += _study_section(nb)
    L += _blind_section(nb)
    L += _appearance_section(nb)
    sc = nb["showcase"]
    L.append("## 8. Keyframe sharing (paper Figure 4) and memory graphs (Figure 1)\n")
    L.append(f"![sharing](figure4_sharing.png)\n\n{_figure4_text(nb['figure4'])}.\n")
    L.append(f"Memory graphs of a team of {sc['team_size']} at period {sc['period']} (node images, edges, clusters; "
             f"frames coloured by dominant source): "
             + ", ".join(f"[robot {r}](memory_robot{r}.png)" for r in sc["robots"]) + ".\n")
    L += nb.get("worth_markdown") or []  # section 9, rendered by team.experiments.worth from its numbers
    L += _differ_section(nb)
    L.append("## Time of each stage\n")
    L.append("The datasets, `runs (wall)` and the report in wall-clock seconds; every stage's runs "
             "(they share one pool of workers, so their wall times overlap) in CPU seconds.\n")
    L.append("| stage | seconds |")
    L.append("|---|---|")
    for k, v in nb["timings"].items():
        L.append(f"| {k} | {v:.1f} |")
    return "\n".join(L) + "\n"


__all__ = ["render_report"]
