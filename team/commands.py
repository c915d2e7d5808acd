"""The team's commands: learn, live (and, from team.experiments, sweep, reproduce, demo)."""

from __future__ import annotations

import time
from pathlib import Path

from team.cli import _int_list as _ints


def _gng_params(args) -> dict:
    from memory import GNGParams

    params = GNGParams()
    if getattr(args, "frame_skip", False):
        params = GNGParams(**{**params.to_dict(), "skip_same_winner": True})
    return params.to_dict()


def _say_where(out: Path, result: dict, seconds: float) -> None:
    sighted = [r for r in result["robots"] if not r["blind"]]
    per_robot = ", ".join(f"{r['name']} {r['share_percent']:.1f}%" for r in sighted)
    print(f"{result['rounds']} rounds in {seconds:.1f} s; share %: team {result['team_share_percent']:.1f} "
          f"(late-window mean {result['team_share_percent_late']:.1f}); {per_robot}")
    for r in result["robots"]:
        if r["blind"]:
            print(f"blind robot: {r['nodes']} nodes, composition {r['composition']}")
    print(f"results in {out}/result.json; figures: {out}/robot<i>_memory.png, robot<i>_keyframes.png, share_over_rounds.png")


def cmd_learn(args) -> int:
    from sim.dataset import open_dataset
    from team.run import run_team
    from team.sources import DatasetSource
    from team.team import TeamConfig

    ds = open_dataset(args.dataset)
    rounds = args.rounds if args.rounds is not None else ds.frames
    config = TeamConfig(team=tuple(args.team), period=args.period, blind=args.blind, seed=args.seed,
                        rounds=rounds, gng=_gng_params(args))
    config.validate()
    source = DatasetSource(ds, config.team, rounds, loop=args.loop)
    start = time.perf_counter()
    result = run_team(config, source, Path(args.out), figures=not args.no_figures, progress=not args.quiet,
                      extra={"dataset": {"path": str(ds.path), "seed": ds.manifest["seed"], "frames": ds.frames,
                                         "loop": args.loop}})
    _say_where(Path(args.out), result, time.perf_counter() - start)
    return 0


def cmd_live(args) -> int:
    from sim.config import CameraConfig, parse_size
    from sim.gl import setup_gl
    from team.run import run_team
    from team.sources import LiveSource
    from team.team import TeamConfig

    config = TeamConfig(team=tuple(args.team), period=args.period, blind=args.blind, seed=args.seed,
                        rounds=args.frames, gng=_gng_params(args))
    config.validate()
    w, h = parse_size(args.size)
    camera = CameraConfig(width=w, height=h, gl=args.gl)
    camera.validate()
    setup_gl(args.gl)
    source = LiveSource(config.team, args.seed, args.frames, camera)
    start = time.perf_counter()
    try:
        result = run_team(config, source, Path(args.out), figures=not args.no_figures, progress=not args.quiet,
                          extra={"live": {"seed": args.seed, "frames": args.frames, "size": [w, h]}})
    finally:
        source.close()
    _say_where(Path(args.out), result, time.perf_counter() - start)
    return 0


def _team_options(p):
    p.add_argument("--team", type=_ints("--team"), default=[1, 2, 3, 4, 5], help="sighted robots, e.g. 1,2,3 (default all five)")
    p.add_argument("--period", type=int, default=15, help="rounds between keyframe broadcasts (default 15)")
    p.add_argument("--blind", action="store_true", help="add a blind robot (no camera) to the team")
    p.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    p.add_argument("--frame-skip", action="store_true", help="the paper's optional frame skipping")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, help="run directory to write")


def add_commands(sub) -> None:
    p = sub.add_parser("learn", help="replay a recorded dataset into a team (Algorithm 2)")
    p.add_argument("dataset", help="dataset directory (from 'robot-team dataset')")
    _team_options(p)
    p.add_argument("--rounds", type=int, default=None, help="rounds to run (default: the dataset's frames)")
    p.add_argument("--loop", action="store_true", help="replay the recorded patrol again for runs longer than it")
    p.set_defaults(func=cmd_learn)

    p = sub.add_parser("live", help="learn from the running simulation")
    _team_options(p)
    p.add_argument("--frames", type=int, default=2500, help="rounds (one camera frame each) to run (default 2500)")
    p.add_argument("--size", default="320x240", help="render size (default 320x240)")
    p.add_argument("--gl", default="egl", choices=["egl", "osmesa"])
    p.set_defaults(func=cmd_live)

    try:
        from team import experiments
    except ImportError as exc:
        if "experiments" not in str(exc):
            raise
        return
    experiments.add_commands(sub)

