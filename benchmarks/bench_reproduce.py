"""Time of each stage of the paper's reproduction, from nothing (the datasets included), on
this machine, against the GNG floor of the inputs its runs learned and the wall-time targets.

    .venv/bin/python benchmarks/bench_reproduce.py [--scale small|default|tiny] [--seeds 5] [--datasets N]
                                                   [--frames 2500] [--jobs 2] [--out DIR] [--repeats 3]
    .venv/bin/python benchmarks/bench_reproduce.py --from DIR      # count a finished reproduction, run nothing

Runs ``reproduce`` into a fresh directory (default a temporary one) and prints what it
recorded in ``timings.json``: every recording and every stage's runs (grid, fine sweep,
blind runs and figures, study, death and join, one-pass grid) in CPU seconds (they share
one pool of workers, so their wall times overlap), the datasets and the runs as a whole,
the worth numbers and the figures and report in wall seconds; then the wall and CPU
seconds of the whole (this process and its workers). The CPU seconds add up across the
cores: on 2 cores the wall time is at least half of them.

Then the runs against their floor. The GNG inputs of every run are counted from its
``result.json`` (:func:`run_inputs`): each sighted robot's own frames in the rounds it was
alive (the rounds, less those before its join or from its death), every keyframe it was
fed (``keyframes_received``), its no-sharing memory's own frames (a run with queries) and
the central memory's keyframes (``central.keyframes_received``). A memory's ``partial_fit``
sees exactly these (frame skipping skips an input after its nearest-node search, so a
skipped input still costs the search). What was learned once for several runs is counted
once (:func:`learned_inputs`): ``reproduce`` hands a worker the runs that differ only in
their period as one bundle, whose first run learns the no-sharing baseline the others
reuse, and the study's shorter runs are read off the longest (``sweep.bundles``, from the
specs the result.json files record; this assumes that every run was done in this
reproduction, none resumed from an earlier one). The floor per input is
``bench_gng.time_floor`` (the nearest-node search over 50 nodes: a GEMV with cached norms
and an argmin, best of ``--repeats``) on the first 2500 frames of the reproduction's own
``dataset/robot1.npz``, in this process, in CPU seconds (``time.process_time``, as the
stages' figures are; the wall figure beside); the compiled GNG step (``bench_gng.time_ours``)
is measured beside it. Per stage: CPU seconds, inputs, inputs x floor, CPU / (inputs x floor);
the runs as a whole against the target of 2.0x; and where the rest goes: the GNG step above
the floor, the flow counters' extra nearest-node search per input (instrumented runs), the
query matching (query frames x memories asked, priced by a measured batched search), the
start-up and imports of each worker (``python -c "import team.experiments.sweep"``, best of
``--repeats``), the remainder; the load average beside each measured figure.

Scales (target 3 of issue 26): ``--scale small`` is ``reproduce --datasets 1`` (5 seeds,
2500 frames), wall time against 240 s; ``--scale default`` is ``reproduce`` (3 datasets),
against 12 minutes. ``--scale tiny`` (200 frames, one seed, a few runs per stage: seconds)
only checks the benchmark itself. ``--seeds``, ``--datasets`` and ``--frames`` change a
named scale (the wall time is then shown beside no target).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_gng  # noqa: E402
from timing import child_cpu_wall  # noqa: E402  (benchmarks/timing.py, beside this script)
from common.errors import InputError  # noqa: E402
from memory import GNGParams, QueryVectors  # noqa: E402
from team.experiments import RunSpec, open_run  # noqa: E402
from team.experiments.reproduce import Scale, reproduce  # noqa: E402
from team.experiments.sweep import bundles  # noqa: E402

#: Target 3's named scales: (Scale, wall-time target in seconds).
SCALES = {
    "small": (Scale(datasets=1), 240.0),
    "default": (Scale(datasets=3), 12 * 60.0),
    # A check of the benchmark only (tests/test_defaults_identical.py's small reproduction).
    "tiny": (Scale(frames=200, seeds=1, teams=(2, 3), periods=(5, 10, 15, 20, 25), fine_periods=(2, 4, 6, 8, 10),
                   study_teams=(3,), study_periods=(5, 25), study_seeds=1, study_lengths=(200, 400), datasets=1,
                   event_teams=(3,), event_periods=(5,), event_seeds=1, one_pass=False), None),
}
FLOOR_TARGET = 2.0   # the runs' CPU seconds against their inputs at the floor (target 1)
FLOOR_NODES = 50     # the paper's memory size
FLOOR_FRAMES = 2500
QUERY_FRAMES = 1250

#: The stages of timings.json, by the prefixes of their runs' names (team.experiments.reproduce.plan).
STAGES = (("grid", ("grid_",)), ("fine sweep", ("fine_",)), ("blind and figures", ("figures_", "blind_")),
          ("study", ("study_",)), ("death and join", ("death_", "join_")), ("one-pass grid", ("onepass_",)))


def stage_of(name: str) -> str:
    for stage, prefixes in STAGES:
        if name.startswith(prefixes):
            return stage
    return "other"


def own_frames(robot: dict, rounds: int) -> int:
    """The own frames a robot's memory learned: one a round while it was alive (0 for the blind)."""
    if robot["blind"]:
        return 0
    if "joined_round" not in robot:  # a run without events: alive throughout
        return rounds
    if robot["joined_round"] is None:  # a joiner whose round never came
        return 0
    end = robot["died_round"] if robot["died_round"] is not None else rounds
    return max(0, end - robot["joined_round"])


def run_inputs(result: dict) -> dict:
    """What each memory of a run was fed (its ``partial_fit`` calls), from its result.json:
    ``own`` frames and ``keyframes`` of the team's memories, the ``no_sharing`` baseline's
    own frames (a run with queries), the ``central`` memory's keyframes; ``total``."""
    rounds = result["rounds"]
    own = sum(own_frames(r, rounds) for r in result["robots"])
    keyframes = sum(r["keyframes_received"] for r in result["robots"])
    # The no-sharing memories: every sighted robot of the team, fed its own frames while alive.
    no_sharing = sum(own_frames(r, rounds) for r in result["robots"] if not r["blind"]) if "queries" in result else 0
    central = result["central"]["keyframes_received"] if "central" in result else 0
    return {"own": own, "keyframes": keyframes, "no_sharing": no_sharing, "central": central,
            "total": own + keyframes + no_sharing + central}


def spec_of(result: dict) -> RunSpec:
    """The RunSpec a sweep's run recorded (its ``spec``)."""
    d = dict(result["spec"])
    d["team"] = tuple(d["team"])
    if "events" in d:
        d["events"] = tuple(tuple(e) for e in d["events"])
    return RunSpec(**d)


def learned_inputs(results: dict) -> dict:
    """:func:`run_inputs` of each run (``results``: run name -> result.json), less what was
    learned once for several runs: in a bundle of runs that differ only in their period
    the no-sharing baseline is learned by the first only; a run read off a longer one
    learned nothing of its own. The bundles are ``sweep.bundles`` of each dataset's runs,
    as ``reproduce`` formed them (every run done in this reproduction). Each value gains
    ``shared``: None, ``"no_sharing"`` (its baseline reused) or ``"read off"``."""
    out = {name: {**run_inputs(r), "shared": None} for name, r in results.items()}
    by_dataset = {}
    for name, r in results.items():
        if "spec" in r:
            by_dataset.setdefault(r["dataset"]["manifest_sha256"], []).append(spec_of(r))
    for specs in by_dataset.values():
        for mode, bundle in bundles(specs):
            for spec in bundle[1:]:
                counts = out[spec.name]
                if mode == "prefix":
                    out[spec.name] = {**dict.fromkeys(("own", "keyframes", "no_sharing", "central", "total"), 0),
                                      "shared": "read off"}
                elif counts["no_sharing"]:
                    counts["total"] -= counts["no_sharing"]
                    counts["no_sharing"] = 0
                    counts["shared"] = "no_sharing"
    return out


def read_runs(out: Path) -> dict:
    """Every run's result.json under ``out/runs`` (team.experiments.open_run), by name."""
    return {p.name: open_run(p).result for p in sorted((out / "runs").iterdir())
            if p.is_dir() and (p / "result.json").is_file()}


def query_matches(result: dict, learned: dict) -> int:
    """Query frames x memories asked in a run: each sample of its query trace asks every
    living robot; the end asks the no-sharing memories (unless reused) and the central one."""
    if "queries" not in result:
        return 0
    frames = result["queries"]["frames"]
    trace = result.get("query_trace") or []
    asked = sum(len(t["robots"]) for t in trace)
    if not trace or trace[-1]["round"] != result["rounds"]:  # the end's answers are asked anew
        asked += sum(1 for r in result["robots"] if r.get("alive", True))
    if learned["no_sharing"]:
        asked += len(result["queries"]["no_sharing"].get("robots", {}))
    asked += "central" in result["queries"]
    return asked * frames


def flow_inputs(result: dict) -> int:
    """Inputs whose winner the flow counters searched for again (instrumented runs)."""
    return sum(r["dynamics"]["own_inputs"] + r["dynamics"]["keyframe_inputs"] for r in result["robots"]
               if "dynamics" in r)


def load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


def measure_floor(dataset: Path, repeats: int) -> dict:
    """Per input, on the dataset's robot1 frames, best of ``repeats`` (interleaved, as
    bench_gng does): the floor and the compiled GNG step in CPU seconds (``time.process_time``,
    as the stages' figures are) and in wall seconds (bench_gng's own figures), and a query
    frame's match against a learned memory (CPU)."""
    stream = bench_gng.dataset_stream(dataset, FLOOR_FRAMES)
    params = GNGParams()
    bench_gng.time_ours(stream[:10], params)  # the compiled kernel loaded before any timing
    runs = {"floor": [], "step": [], "floor_wall": [], "step_wall": [], "match": []}
    cpu = time.process_time
    for _ in range(repeats):
        runs["floor"].append(bench_gng.time_floor(stream, FLOOR_NODES, clock=cpu))
        seconds, _, gng = bench_gng.time_ours(stream, params, clock=cpu)
        runs["step"].append(seconds)
        runs["floor_wall"].append(bench_gng.time_floor(stream, FLOOR_NODES))
        runs["step_wall"].append(bench_gng.time_ours(stream, params)[0])
        # A query sample: every query frame (a QuerySet's vectors, checked and their norms
        # taken once per run; as many as a team of 5's query set on a 2500-frame
        # reproduction: 250 of each robot) matched at once against the memory just learned
        # (memory.match, as team.query_memories asks it).
        frames = QueryVectors.of(stream[:QUERY_FRAMES], stream.shape[1])
        t0 = cpu()
        gng.match(frames)
        runs["match"].append((cpu() - t0) / len(frames))
    return {**{k: min(v) for k, v in runs.items()}, "frames": len(stream), "nodes": gng.n_nodes_, "load": load()}


def measure_imports(repeats: int, module: str = "team.experiments.sweep") -> dict:
    """A worker's start-up and imports: ``python -c "import MODULE"``, wall and CPU, best of ``repeats``."""
    walls, cpus = [], []
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    for _ in range(repeats):
        cpu, wall = child_cpu_wall([sys.executable, "-c", f"import {module}"], check=True, env=env,
                                   cwd=Path(__file__).resolve().parent.parent)
        cpus.append(cpu)
        walls.append(wall)
    return {"wall": min(walls), "cpu": min(cpus), "module": module, "load": load()}


def floor_report(out: Path, timings: dict, jobs: int, repeats: int) -> float:
    """Print the stages against the floor and where the rest goes; returns the whole's ratio."""
    results = read_runs(out)
    learned = learned_inputs(results)
    m = measure_floor(out / "dataset", repeats)
    imports = measure_imports(repeats)
    floor = m["floor"]
    print()
    print(f"the floor per input: {floor * 1e6:.1f} us CPU ({m['floor_wall'] * 1e6:.1f} us wall; the nearest-node "
          f"search over {FLOOR_NODES} nodes, bench_gng.time_floor on {m['frames']} frames of "
          f"{out / 'dataset'}/robot1.npz, best of {repeats}; load average {m['load']}); the compiled GNG step "
          f"{m['step'] * 1e6:.1f} us CPU, {m['step'] / floor:.2f}x ({m['step_wall'] * 1e6:.1f} us wall)")
    print(f"inputs from {len(results)} runs' result.json; learned once where runs share it (sweep.bundles; "
          f"assumed: every run done in this reproduction, none resumed)")
    fed_total = sum(run_inputs(r)["total"] for r in results.values())
    print(f"  {'stage':<20} {'CPU s':>8} {'inputs':>11} {'x floor s':>10} {'CPU/floor':>9}   "
          f"(own + keyframes + no-sharing + central)")
    total_cpu = total_inputs = 0
    rest = {"flows": 0, "matches": 0}
    for stage, _ in STAGES + (("other", ()),):
        names = [n for n in results if stage_of(n) == stage]
        if not names:
            continue
        parts = {k: sum(learned[n][k] for n in names) for k in ("own", "keyframes", "no_sharing", "central", "total")}
        rest["flows"] += sum(flow_inputs(results[n]) for n in names)
        rest["matches"] += sum(query_matches(results[n], learned[n]) for n in names)
        cpu = timings.get(stage)
        at_floor = parts["total"] * floor
        ratio = f"{cpu / at_floor:9.2f}" if cpu is not None and at_floor else f"{'-':>9}"
        shown = f"{cpu:8.1f}" if cpu is not None else f"{'-':>8}"
        print(f"  {stage:<20} {shown} {parts['total']:11,d} {at_floor:10.1f} {ratio}   ({parts['own']:,} + "
              f"{parts['keyframes']:,} + {parts['no_sharing']:,} + {parts['central']:,})")
        total_cpu += cpu or 0.0
        total_inputs += parts["total"]
    at_floor = total_inputs * floor
    whole = total_cpu / at_floor if at_floor else float("nan")
    print(f"  {'runs as a whole':<20} {total_cpu:8.1f} {total_inputs:11,d} {at_floor:10.1f} {whole:9.2f}   "
          f"target <= {FLOOR_TARGET:.1f}x: {'met' if whole <= FLOOR_TARGET else 'not met'}; against the compiled "
          f"step {total_cpu / (total_inputs * m['step']):.2f}x")
    print(f"  (fed to the memories, counting every reuse again: {fed_total:,} inputs)")
    print()
    above = total_inputs * (m["step"] - floor)
    flows = rest["flows"] * floor
    matches = rest["matches"] * m["match"]
    startup = jobs * imports["cpu"]
    remainder = total_cpu - at_floor - above - flows - matches
    print(f"where the runs' {total_cpu:.1f} CPU seconds go (estimates from the counts and the figures measured here):")
    print(f"  {'part':<44} {'CPU s':>8} {'share':>6}  {'from':<58} {'load':>5}")
    rows = [
        ("GNG inputs at the floor", at_floor, f"{total_inputs:,} inputs x {floor * 1e6:.1f} us", m["load"]),
        ("GNG step above the floor", above, f"{total_inputs:,} x ({m['step'] * 1e6:.1f} - {floor * 1e6:.1f}) us",
         m["load"]),
        ("flow counters (a 2nd search per input)", flows, f"{rest['flows']:,} inputs x {floor * 1e6:.1f} us",
         m["load"]),
        ("query matching", matches, f"{rest['matches']:,} frame x memory x {m['match'] * 1e6:.2f} us (match, {m['nodes']} nodes)", m["load"]),
        ("the rest: observers, labels, files, reads", remainder,
         "the stages' CPU less the rows above (not measured apart)", "-"),
    ]
    for name, seconds, how, avg in rows:
        share = f"{100 * seconds / total_cpu:5.1f}%" if total_cpu else "-"
        print(f"  {name:<44} {seconds:8.1f} {share:>6}  {how:<58} {avg:>5}")
    how = f"{jobs} workers x {imports['cpu']:.2f} s CPU ({imports['wall']:.2f} s wall) of {imports['module']}"
    print(f"  {'worker start-up and imports (outside them)':<44} {startup:8.1f} {'':>6}  {how:<58} "
          f"{imports['load']:>5}")
    if remainder < 0:
        print("  (the rest is negative: the parts are priced at this moment's load, the stages' CPU seconds at the "
              "reproduction's; compare a run whose figures were measured at the same load)")
    return whole


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", choices=sorted(SCALES), default="default")
    parser.add_argument("--seeds", type=int, default=None)
    parser.add_argument("--datasets", type=int, default=None)
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--repeats", type=int, default=3, help="best of this many for the floor and the imports")
    parser.add_argument("--out", default=None, help="keep the outputs here (default: a temporary directory)")
    parser.add_argument("--from", dest="source", default=None,
                        help="count a finished reproduction in this directory (its timings.json), run nothing")
    args = parser.parse_args(argv)
    if args.repeats <= 0:
        print(f"--repeats must be positive, got {args.repeats}", file=sys.stderr)
        return 2
    if args.source is not None:
        out = Path(args.source)
        if not (out / "timings.json").is_file() or not (out / "runs").is_dir():
            print(f"{out} holds no finished reproduction (timings.json and runs/)", file=sys.stderr)
            return 2
        timings = json.loads((out / "timings.json").read_text())
        print(f"reproduction in {out}, as its timings.json recorded it (load average now: {load()}):")
        print_timings(timings)
        walls = sum(v for k, v in timings.items() if "wall" in k or k in ("worth numbers", "figures and report"))
        datasets = 1 + sum(1 for p in out.glob("dataset_d*") if p.is_dir())
        grid = [open_run(p).result for p in sorted((out / "runs").glob("grid_n*_p*_s*"))]
        seeds, rounds = len({r["seed"] for r in grid}), {r["rounds"] for r in grid}
        named = {1: "small", 3: "default"}.get(datasets) if (seeds, rounds) == (5, {2500}) else None
        beside = (f"target 3, scale {named} ({datasets} datasets): <= {SCALES[named][1]:.0f} s, "
                  f"{walls / SCALES[named][1]:.2f}x of it" if named
                  else f"{seeds} seeds x {datasets} datasets of {sorted(rounds)} rounds: no named scale")
        print(f"  {'wall, its stages summed':<28} {walls:7.1f} s  ({beside})")
        floor_report(out, timings, args.jobs, args.repeats)
        return 0
    scale, target = SCALES[args.scale]
    changed = {k: v for k, v in (("seeds", args.seeds), ("datasets", args.datasets), ("frames", args.frames))
               if v is not None}
    if changed:
        scale, target = replace(scale, **changed), None
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        if args.out and out.exists() and any(out.iterdir()):
            print(f"{out} is not empty: stages already done there would not be timed", file=sys.stderr)
            return 2
        start, cpu0 = time.perf_counter(), time.process_time()
        try:
            reproduce(out, scale, jobs=args.jobs, progress=False)
        except InputError as exc:  # a scale reproduce refuses (e.g. too few frames for the one-pass recordings)
            print(exc, file=sys.stderr)
            return 2
        total = time.perf_counter() - start
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu_self = time.process_time() - cpu0
        cpu_children = children.ru_utime + children.ru_stime
        timings = json.loads((out / "timings.json").read_text())
        name = args.scale + (" (changed: " + ", ".join(f"{k} {v}" for k, v in changed.items()) + ")" if changed else "")
        print(f"reproduce, scale {name}: {scale.seeds} seeds x {scale.datasets} datasets of {scale.frames} frames, "
              f"{args.jobs} processes (load average before the end: {load()}):")
        print_timings(timings)
        print(f"  {'CPU, this process + workers':<28} {cpu_self + cpu_children:7.1f} s  "
              f"({cpu_self:.1f} + {cpu_children:.1f})")
        beside = (f"target 3, scale {args.scale}: <= {target:.0f} s, {total / target:.2f}x of it" if target
                  else "no target at this scale (target 3: small <= 240 s, default <= 720 s)")
        print(f"  {'total (wall)':<28} {total:7.1f} s  ({beside})")
        floor_report(out, timings, args.jobs, args.repeats)
    return 0


def print_timings(timings: dict) -> None:
    for stage, seconds in timings.items():
        unit = "wall" if "wall" in stage or stage in ("worth numbers", "figures and report") else "CPU "
        print(f"  {stage:<28} {seconds:7.1f} s {unit}")


if __name__ == "__main__":
    sys.exit(main())
