"""``robot-team``: the command line of the project (also ``python -m team``).

Every command turns bad input into one line on stderr naming the problem and the fix,
and a non-zero exit; never a traceback.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

# One BLAS thread per process: the GNG's matrix-vector products are small, and
# multi-threaded OpenBLAS stalls badly when the sweep's processes share the cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


class UsageError(Exception):
    """Bad input: printed as one line, exit code 2."""


def _positive_int(name):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a whole number, got {text!r}") from None
        if value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be positive, got {value}")
        return value
    return parse


def _int_list(name):
    def parse(text):
        try:
            values = [int(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a comma-separated list of whole numbers, got {text!r}") from None
        if not values:
            raise argparse.ArgumentTypeError(f"{name} is empty: give at least one value, e.g. 1,2,3")
        return values
    return parse


# ------------------------------------------------------------------ sim commands


def _sim_config(args):
    from sim.config import CameraConfig, SimConfig, parse_size

    w, h = parse_size(args.size)
    camera = CameraConfig(width=w, height=h, gl=args.gl, shadows=args.shadows, multisample=args.multisample)
    config = SimConfig(seed=args.seed, robots=tuple(args.robots), frames=args.frames, fps=args.fps, camera=camera)
    config.validate()
    return config


def cmd_dataset(args) -> int:
    from sim.dataset import record

    config = _sim_config(args)
    out = record(config, Path(args.out), jobs=args.jobs, force=args.force, progress=not args.quiet)
    print(f"dataset written to {out}: {config.frames} frames x {len(config.robots)} robots "
          f"(look at {out / 'contact_sheet.png'} and {out / 'map.png'})")
    return 0


def cmd_verify(args) -> int:
    from sim.dataset import verify

    problems = verify(Path(args.dir), jobs=args.jobs, progress=not args.quiet)
    if problems:
        for line in problems:
            print(line, file=sys.stderr)
        print(f"verify failed: {len(problems)} robot stream(s) differ from their regeneration", file=sys.stderr)
        return 1
    print(f"{args.dir}: every robot's frames are identical to a fresh regeneration from the manifest")
    return 0


def add_sim_options(p, frames_default=2500):
    p.add_argument("--seed", type=int, default=0, help="run seed: derives every random stream (default 0)")
    p.add_argument("--frames", type=int, default=frames_default, help=f"frames per robot (default {frames_default})")
    p.add_argument("--robots", type=_int_list("--robots"), default=[1, 2, 3, 4, 5], help="robot ids, e.g. 1,2,3 (default all five)")
    p.add_argument("--size", default="320x240", help="render size WxH before preprocessing to 80x60 (default 320x240)")
    p.add_argument("--fps", type=float, default=10.0, help="frames per second of simulated time (default 10)")
    p.add_argument("--gl", default="egl", choices=["egl", "osmesa"], help="headless GL backend (default egl)")
    p.add_argument("--shadows", action="store_true", help="render shadows (25-30x slower on a software renderer)")
    p.add_argument("--multisample", action="store_true", help="multisampled rendering (slower)")


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line naming the problem (and --help for more)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="robot-team", description=(
        "A team of simulated wheeled robots building and sharing Growing Neural Gas visual memories "
        "(Grech et al., Robot Teams: Sharing Visual Memories)."))
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("dataset", help="record the headless patrol into a dataset directory")
    p.add_argument("--out", required=True, help="dataset directory to create")
    add_sim_options(p)
    p.add_argument("--jobs", type=_positive_int("--jobs"), default=None, help="processes to render with (default: up to 2)")
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_dataset)

    p = sub.add_parser("verify", help="regenerate a dataset from its manifest and compare")
    p.add_argument("dir", help="dataset directory")
    p.add_argument("--jobs", type=_positive_int("--jobs"), default=None)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_verify)

    try:
        from team import commands
    except ImportError:  # the team commands are optional while the package grows
        commands = None
    if commands is not None:
        commands.add_commands(sub)
    return parser


def known_errors() -> tuple:
    from sim.config import ConfigError
    from sim.dataset import DatasetError
    from sim.gl import GLUnavailable

    return (UsageError, ConfigError, DatasetError, GLUnavailable, ValueError, FloatingPointError, OSError)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)

    def terminate(signum, frame):  # SIGTERM cleans up like Ctrl-C: no half-written output
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted: nothing incomplete was left behind", file=sys.stderr)
        return 130
    except known_errors() as exc:  # bad input or a missing library: one line, no traceback
        print(f"robot-team {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
