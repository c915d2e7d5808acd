"""How long a command takes to start: the CPU and wall seconds of a fresh process, side by
side with the interpreter alone and with ``import numpy`` in the same run.

    .venv/bin/python benchmarks/bench_startup.py [--repeats 5] [--against OTHER_CHECKOUT]

Every command of the suite's subprocesses, of a user's shell and of ``net``'s robots pays
this before its first line of work. It times, each ``--repeats`` times interleaved (one of
each in turn, so that the machine's swings fall on all alike), the best of each kept:

* ``python -c pass`` and ``python -c "import numpy"``: the floor and the baseline;
* ``python -m team --help``: the whole command line (every command's parser);
* ``python -m team verify MISSING``: a refusal (its one line, exit 2), as the suite's
  bad-input subprocesses and a user's slip run; ``python -m team learn MISSING`` the same
  for a command that runs a team (it loads the team and the runs' modules);
* ``python -m team.commands.net --help``: what ``net`` starts for each robot.

``--against DIR``: the same commands run in another checkout too (for example the commit
before a change, ``git worktree add /tmp/before HEAD~1``), with this checkout's
interpreter, interleaved with these: the ratio of the two is printed per command. CPU is
the child's user + system time (``resource.getrusage(RUSAGE_CHILDREN)``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from timing import child_cpu_wall  # benchmarks/timing.py, beside this script

ROOT = Path(__file__).resolve().parent.parent

COMMANDS = {
    "python -c pass": ["-c", "pass"],
    "import numpy": ["-c", "import numpy"],
    "robot-team --help": ["-m", "team", "--help"],
    "robot-team verify MISSING (a refusal)": ["-m", "team", "verify", "/nonexistent/robot-team-bench"],
    "robot-team learn MISSING (a refusal)": ["-m", "team", "learn", "/nonexistent/robot-team-bench", "--out",
                                             "/nonexistent/robot-team-bench-run"],
    "a robot's process (--help)": ["-m", "team.commands.net", "--help"],
}


def run_once(args: list, cwd: Path) -> tuple[float, float]:
    """(CPU s, wall s) of one fresh process running ``python ARGS`` in ``cwd``."""
    env = {**os.environ, "PYTHONPATH": str(cwd), "OPENBLAS_NUM_THREADS": "1"}
    return child_cpu_wall([sys.executable, *args], cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL, timeout=300)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs of each command, interleaved; the best kept")
    ap.add_argument("--against", type=Path, default=None, help="another checkout to time beside this one")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    trees = {"here": ROOT}
    if args.against is not None:
        if not (args.against / "team" / "cli.py").is_file():
            ap.error(f"--against {args.against}: not a robot-team checkout (no team/cli.py): give the folder of one")
        trees["against"] = args.against.resolve()
    best = {(t, name): (float("inf"), float("inf")) for t in trees for name in COMMANDS}
    for _ in range(args.repeats):
        for name, cmd in COMMANDS.items():
            for t, tree in trees.items():
                cpu, wall = run_once(cmd, tree)
                b = best[(t, name)]
                best[(t, name)] = (min(b[0], cpu), min(b[1], wall))
    load = os.getloadavg()[0]
    base_cpu = best[("here", "import numpy")][0]
    print(f"start-up, best of {args.repeats} (interleaved), load average {load:.1f} at the end:")
    head = f"  {'command':40s} {'CPU s':>7s} {'wall s':>7s} {'/numpy':>7s}"
    if "against" in trees:
        head += f"   {'against: CPU s':>14s} {'wall s':>7s} {'here/against':>12s}"
    print(head)
    for name in COMMANDS:
        cpu, wall = best[("here", name)]
        line = f"  {name:40s} {cpu:7.2f} {wall:7.2f} {cpu / base_cpu:6.2f}x"
        if "against" in trees:
            a_cpu, a_wall = best[("against", name)]
            line += f"   {a_cpu:14.2f} {a_wall:7.2f} {cpu / a_cpu:11.2f}x"
        print(line)
    if "against" in trees:
        print(f"  (against: {trees['against']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
