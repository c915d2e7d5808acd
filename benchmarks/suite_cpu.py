"""Where the test suite's CPU goes: the per-test CPU seconds that ``pytest --cpu-times FILE``
(tests/conftest.py) appended, summed per file, the costliest files and tests first.

    MUJOCO_GL=egl .venv/bin/python -m pytest -n 3 --dist loadfile --no-loadscope-reorder --cpu-times /tmp/cpu.jsonl
    .venv/bin/python benchmarks/suite_cpu.py /tmp/cpu.jsonl

A test's CPU is its worker's own (user + system, every thread) and that of the child
processes it started and waited for (robot processes, sweep workers, ``robot-team`` runs),
over its setup, call and teardown: a session fixture is counted in the first test that asks
for it. On 2 cores a suite cannot take less wall time than its CPU seconds over 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from pathlib import Path


def read(path: Path) -> list[dict]:
    try:
        lines = path.read_text().splitlines()
    except OSError as e:
        sys.exit(f"suite_cpu: cannot read {path}: {e.strerror}; give the FILE of a `pytest --cpu-times FILE` run")
    rows = []
    for n, line in enumerate(lines, 1):
        try:
            row = json.loads(line)
            rows.append({"test": str(row["test"]), "self": float(row["self"]), "children": float(row["children"]),
                         "wall": float(row["wall"])})
        except (ValueError, KeyError, TypeError):
            sys.exit(f"suite_cpu: line {n} of {path} is not a test's CPU line; run pytest with --cpu-times again")
    if not rows:
        sys.exit(f"suite_cpu: {path} holds no test; run pytest with --cpu-times {path}")
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("file", type=Path, help="the JSON lines of `pytest --cpu-times FILE`")
    parser.add_argument("--top", type=int, default=20, help="files and tests listed (default 20)")
    args = parser.parse_args(argv)
    rows = read(args.file)
    per_file = defaultdict(lambda: {"self": 0.0, "children": 0.0, "wall": 0.0, "tests": 0})
    for row in rows:
        f = per_file[row["test"].split("::")[0]]
        for key in ("self", "children", "wall"):
            f[key] += row[key]
        f["tests"] += 1
    total = sum(r["self"] + r["children"] for r in rows)
    mine = sum(r["self"] for r in rows)
    wall = sum(r["wall"] for r in rows)
    print(f"{len(rows)} tests: {total:.1f} CPU s ({mine:.1f} in the workers, {total - mine:.1f} in their children), "
          f"{wall:.1f} worker-seconds; on 2 cores at least {total / 2:.1f} s of wall time")
    print(f"\n{'CPU s':>8} {'share':>6} {'children':>9} {'wall s':>8} {'tests':>5}  file")
    for name, f in sorted(per_file.items(), key=lambda kv: -(kv[1]["self"] + kv[1]["children"]))[:args.top]:
        cpu = f["self"] + f["children"]
        print(f"{cpu:8.1f} {cpu / total:6.1%} {f['children']:9.1f} {f['wall']:8.1f} {f['tests']:5d}  {name}")
    print(f"\n{'CPU s':>8} {'children':>9} {'wall s':>8}  test")
    for r in sorted(rows, key=lambda r: -(r["self"] + r["children"]))[:args.top]:
        print(f"{r['self'] + r['children']:8.1f} {r['children']:9.1f} {r['wall']:8.1f}  {r['test']}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:  # `| head`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(0)
