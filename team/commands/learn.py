"""``learn`` (replay a dataset into a team), ``live`` (learn from the running simulation)
and ``rerun`` (repeat a run from its own ``result.json``)."""

from __future__ import annotations

import json
import time
from pathlib import Path

from common.errors import InputError, SchemaError
from sim.config import CameraConfig, parse_size
from sim.dataset import open_dataset
from sim.gl import setup_gl
from team.commands.options import add_quiet, int_list, positive, whole
from team.experiments.run import RunOptions, check_result, run_team
from team.experiments.sweep import dataset_identity, dataset_record, gng_params
from team.sources import DatasetSource, LiveSource
from team.team import TeamConfig


def _say_where(out: Path, result: dict, seconds: float) -> None:
    sighted = [r for r in result["robots"] if not r["blind"]]
    per_robot = ", ".join(f"{r['name']} {r['share_percent']:.1f}%" for r in sighted)
    print(f"{result['rounds']} rounds in {seconds:.1f} s; share %: team {result['team_share_percent']:.1f} "
          f"(late-window mean {result['team_share_percent_late']:.1f}; from teammates "
          f"{result['team_teammate_percent']:.1f}, noise {result['team_noise_percent']:.1f}); {per_robot}")
    for r in result["robots"]:
        if r["blind"]:
            print(f"blind robot: {r['nodes']} nodes, composition {r['composition']}")
    figures = (f"; figures: {out}/robot<i>_memory.png, robot<i>_keyframes.png, share_over_rounds.png"
               if result["run"]["figures"] else "")
    print(f"results in {out}/result.json{figures}")


def _run(config: TeamConfig, source, args, extra: dict, options: RunOptions) -> int:
    start = time.perf_counter()
    result = run_team(config, source, Path(args.out), options=options, progress=not args.quiet,
                      replace=args.force, extra=extra)
    _say_where(Path(args.out), result, time.perf_counter() - start)
    return 0


def cmd_learn(args) -> int:
    ds = open_dataset(args.dataset)
    rounds = args.rounds if args.rounds is not None else ds.frames
    config = TeamConfig(team=tuple(args.team), period=args.period, blind=args.blind, seed=args.seed,
                        rounds=rounds, gng=gng_params(args.frame_skip))
    config.validate()
    source = DatasetSource(ds, config.team, rounds, loop=args.loop)
    return _run(config, source, args, {"dataset": dataset_record(ds, args.loop)},
                RunOptions(figures=not args.no_figures))


def _live_source(team, live: dict):
    w, h = live["size"]
    camera = CameraConfig(width=w, height=h, gl=live["gl"])
    camera.validate()
    setup_gl(live["gl"])
    return LiveSource(team, live["seed"], live["frames"], camera)


def cmd_live(args) -> int:
    config = TeamConfig(team=tuple(args.team), period=args.period, blind=args.blind, seed=args.seed,
                        rounds=args.frames, gng=gng_params(args.frame_skip))
    config.validate()
    w, h = parse_size(args.size)
    live = {"seed": args.seed, "frames": args.frames, "size": [w, h], "gl": args.gl}
    source = _live_source(config.team, live)
    try:
        return _run(config, source, args, {"live": live}, RunOptions(figures=not args.no_figures))
    finally:
        source.close()


def cmd_rerun(args) -> int:
    path = Path(args.run_dir) / "result.json"
    try:
        result = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path} does not exist: {args.run_dir} is not a complete run directory") from None
    except ValueError as exc:
        raise InputError(f"{path} is not valid JSON ({exc}): it cannot be rerun") from None
    check_result(result, path)
    config = TeamConfig.from_dict(result["config"], where=f"{path}: config")
    options = RunOptions.from_dict(result["run"], where=f"{path}: run")
    extra = {k: result[k] for k in ("spec",) if k in result}
    if result.get("source") == "dataset":
        recorded = result.get("dataset")
        if not isinstance(recorded, dict) or not {"path", "loop", "manifest_sha256"} <= set(recorded):
            raise SchemaError(f"{path}: dataset must hold path, loop and manifest_sha256")
        ds = open_dataset(args.dataset or recorded["path"])
        if dataset_identity(ds) != recorded["manifest_sha256"]:
            raise InputError(f"{ds.path} is not the dataset this run learned from (its manifest's checksum differs): "
                             f"pass --dataset with that dataset, or record it again from its seed")
        source = DatasetSource(ds, config.team, config.rounds, loop=recorded["loop"])
        extra["dataset"] = dataset_record(ds, recorded["loop"])
        return _run(config, source, args, extra, options)
    if result.get("source") == "live":
        if args.dataset:
            raise InputError(f"{path} is a live run: it reruns the simulation, --dataset does not apply")
        live = result.get("live")
        if not isinstance(live, dict) or set(live) != {"seed", "frames", "size", "gl"}:
            raise SchemaError(f"{path}: live must hold seed, frames, size and gl")
        source = _live_source(config.team, live)
        try:
            return _run(config, source, args, {"live": live}, options)
        finally:
            source.close()
    raise SchemaError(f"{path}: source must be 'dataset' or 'live', got {result.get('source')!r}")


def _team_options(p):
    p.add_argument("--team", type=int_list("--team"), default=[1, 2, 3, 4, 5], help="sighted robots, e.g. 1,2,3 (default all five)")
    p.add_argument("--period", type=positive("--period"), default=15, help="rounds between keyframe broadcasts (default 15)")
    p.add_argument("--blind", action="store_true", help="add a blind robot (no camera) to the team")
    p.add_argument("--seed", type=whole("--seed", 0), default=0, help="run seed (default 0)")
    p.add_argument("--frame-skip", action="store_true", help="the paper's optional frame skipping")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    _output_options(p)


def _output_options(p):
    add_quiet(p)
    p.add_argument("--out", required=True, help="run directory to write")
    p.add_argument("--force", action="store_true", help="replace an earlier run at --out (only a run directory)")


def add_commands(sub) -> None:
    p = sub.add_parser("learn", help="replay a recorded dataset into a team (Algorithm 2)")
    p.add_argument("dataset", help="dataset directory (from 'robot-team dataset')")
    _team_options(p)
    p.add_argument("--rounds", type=positive("--rounds"), default=None, help="rounds to run (default: the dataset's frames)")
    p.add_argument("--loop", action="store_true", help="replay the recorded patrol again for runs longer than it")
    p.set_defaults(func=cmd_learn, paths=("dataset", "out"))

    p = sub.add_parser("live", help="learn from the running simulation")
    _team_options(p)
    p.add_argument("--frames", type=positive("--frames"), default=2500, help="rounds (one camera frame each) to run (default 2500)")
    p.add_argument("--size", default="320x240", help="render size (default 320x240)")
    p.add_argument("--gl", default="egl", choices=["egl", "osmesa"])
    p.set_defaults(func=cmd_live, paths=("out",))

    p = sub.add_parser("rerun", help="repeat a run from its own result.json (identical memories and result)")
    p.add_argument("run_dir", help="a complete run directory (from learn, live, sweep or reproduce)")
    p.add_argument("--dataset", default=None, help="the run's dataset, if it has moved (checked by its checksum)")
    _output_options(p)
    p.set_defaults(func=cmd_rerun, paths=("run_dir", "dataset", "out"))
