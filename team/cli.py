"""``robot-team``: the command line of the project (also ``python -m team``).

On top of everything: it imports each command module, and nothing imports it. Bad input
(the project's own :class:`common.errors.InputError`, or an ``OSError`` on a path the
user gave) is printed as one line naming the problem and the fix, exit 2; anything else
is a bug and shows its traceback, exit 1.
"""

import os

# One BLAS thread per process, before numpy loads: the GNG's matrix-vector products are
# small, and multi-threaded OpenBLAS stalls badly when the sweep's processes share the cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import errno  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from common.errors import InputError  # noqa: E402
from team.commands import data, experiments, learn, links, net, query  # noqa: E402


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line naming the problem (and --help for more)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="robot-team", description=(
        "A team of simulated wheeled robots building and sharing Growing Neural Gas visual memories "
        "(Grech et al., Robot Teams: Sharing Visual Memories)."))
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    data.add_commands(sub)
    learn.add_commands(sub)
    experiments.add_commands(sub)
    query.add_commands(sub)
    links.add_commands(sub)
    net.add_commands(sub)
    return parser


def _user_paths(args) -> list[Path]:
    paths = []
    for name in getattr(args, "paths", ()):
        value = getattr(args, name, None)
        if value:
            paths.append(Path(value).resolve())
    return paths


def _on_user_path(exc: OSError, args) -> bool:
    """Whether an OSError concerns a path the user gave (or one inside it)."""
    for name in (exc.filename, exc.filename2):
        if not name:
            continue
        p = Path(os.fsdecode(name)).resolve()
        if any(p == u or u in p.parents or (p.parent == u.parent and p.name.startswith(f".{u.name}."))
               for u in _user_paths(args)):
            return True
    return False


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)

    def terminate(signum, frame):  # SIGTERM stops like Ctrl-C: outputs are whole or absent
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    prog = f"robot-team {args.command}"
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted. Every output is written whole or not at all: what was complete is kept, "
              f"nothing half-written was left behind; run the same command again to go on", file=sys.stderr)
        return 130
    except InputError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            where = f" writing {exc.filename}" if exc.filename else ""
            print(f"{prog}: the disk is full{where}: free some space or choose an output on another disk",
                  file=sys.stderr)
            return 2
        if _on_user_path(exc, args):
            print(f"{prog}: {exc.filename}: {exc.strerror}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
