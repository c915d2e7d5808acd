"""``robot-team``: the command line of the project (also ``python -m team``).

On top of everything: nothing imports it. A command loads only its own module of
:mod:`team.commands` (and what that needs): ``robot-team dataset`` does not pay for the team,
the sweeps and the report; ``--help``, a mistyped command or none load every module to list
them. Bad input
(the project's own :class:`common.errors.InputError`, or an ``OSError`` on a path the
user gave) is printed as one line naming the problem and the fix, exit 2; anything else
is a bug and shows its traceback, exit 1. Ctrl-C (or SIGTERM) is one line and exit 130,
also in the first seconds while the libraries load, and no thread left behind holds the
exit (:func:`_leave_if_held`); once a command has finished, it exits 0 whatever signal
comes while Python shuts down. A closed standard output (``| head -1``)
does not stop a run (:mod:`common.console`).
"""

import os
import signal
import sys
import time


def _as_program() -> bool:
    """Whether this process is the command line (``python -m team``, ``robot-team``), not a
    program that imports it (the tests): only then are its signals ours to set."""
    if "--multiprocessing-fork" in getattr(sys, "orig_argv", ()):
        # A sweep's worker, started by multiprocessing: it is given the parent's sys.argv, and
        # re-runs the ``robot-team`` script (so imports this module) as it starts; its signals
        # are the pool's (team.experiments.sweep), not the command line's.
        return False
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    return (spec is not None and spec.name == "team.__main__") or os.path.basename(sys.argv[0]) == "robot-team"


def _interrupted_while_loading(signum, frame):
    # Before any command runs (scipy, matplotlib, mujoco load for seconds): nothing was written.
    os.write(2, b"robot-team: interrupted while starting: nothing was written\n")
    os._exit(130)


if _as_program():
    signal.signal(signal.SIGINT, _interrupted_while_loading)
    signal.signal(signal.SIGTERM, _interrupted_while_loading)

# One BLAS thread per process, before numpy loads: the GNG's matrix-vector products are
# small, and multi-threaded OpenBLAS stalls badly when the sweep's processes share the cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# OpenCV decodes no image over 64 megapixels (its own default, 1 gigapixel, lets a 50 kB PNG whose
# header claims 30000x30000 ask for 2.7 GB): read once, when OpenCV loads.
os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", str(1 << 26))

import argparse  # noqa: E402
import errno  # noqa: E402
from pathlib import Path  # noqa: E402

from common.console import guard_stdout  # noqa: E402
from common.errors import InputError  # noqa: E402

#: The command modules of team.commands, in the order ``--help`` lists their commands.
COMMAND_MODULES = ("data", "learn", "experiments", "query", "links", "net")
#: Each command and the module that defines it (a test checks it against the modules).
COMMANDS = {
    "dataset": "data", "verify": "data", "import": "data", "export": "data",
    "learn": "learn", "live": "learn", "rerun": "learn",
    "sweep": "experiments", "reproduce": "experiments", "strategies": "experiments", "memories": "experiments",
    "demo": "experiments",
    "query": "query",
    "links": "links",
    "robot": "net", "net": "net", "certs": "net",
}


POSITIONAL = ("dataset", "dir", "source", "run_dir", "run", "query")  # path arguments given without a flag


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line naming the problem (and --help for more)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see '{self.prog} --help')\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or of ``command``'s module only (its commands parse
    exactly as in the whole parser: same options, help and errors)."""
    import importlib

    parser = OneLineParser(prog="robot-team", description=(
        "A team of simulated wheeled robots building and sharing Growing Neural Gas visual memories "
        "(Grech et al., Robot Teams: Sharing Visual Memories)."))
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for name in (COMMAND_MODULES if command not in COMMANDS else (COMMANDS[command],)):
        importlib.import_module(f"team.commands.{name}").add_commands(sub)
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
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv else None)
    args = parser.parse_args(argv)

    def terminate(signum, frame):  # SIGTERM stops like Ctrl-C: outputs are whole or absent
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, terminate)
    guard_stdout()
    prog = f"robot-team {args.command}"
    for name in getattr(args, "paths", ()):
        if getattr(args, name, None) == "":        # Path("") is "." (the current directory): never that
            flag = f"--{name.replace('_', '-')}" if name not in POSITIONAL else name.replace("_", " ")
            print(f"{prog}: {flag} is an empty path (''): give the path", file=sys.stderr)
            return 2
    try:
        code = int(args.func(args) or 0)
        if _as_program():
            _finished(code)
        return code
    except KeyboardInterrupt:
        print(f"{prog}: interrupted. Every output is written whole or not at all: what was complete is kept, "
              f"nothing half-written was left behind; run the same command again to go on", file=sys.stderr)
        if _as_program():
            _finished(130)
            _leave_if_held(130)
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


#: After an interrupt, how long the threads that Python joins at exit have to end.
THREADS_GRACE = 10.0


def _leave_if_held(code: int) -> None:
    """After the interrupted line, every output is whole or absent (the interrupt has
    unwound every staging of the main thread): a thread that Python would join at exit and
    that does not end soon (one waiting on a process that is gone, say) must not hold the
    exit. Such threads get ``THREADS_GRACE`` seconds in all; then the process exits at once
    with ``code``, its standard streams flushed."""
    import threading

    deadline = time.monotonic() + THREADS_GRACE
    for t in threading.enumerate():
        if t is not threading.current_thread() and not t.daemon:
            t.join(max(0.0, deadline - time.monotonic()))
    if any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.current_thread()):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


def _finished(code: int) -> None:
    """The command is done and its outputs are written: a signal from now on (while Python
    shuts down: threads, pools, finalizers) ends the process at once with the command's own
    status, never a traceback or 130."""
    def done(signum, frame):
        try:
            sys.stdout.flush()
        finally:
            os._exit(code)

    signal.signal(signal.SIGINT, done)
    signal.signal(signal.SIGTERM, done)


if __name__ == "__main__":
    sys.exit(main())
