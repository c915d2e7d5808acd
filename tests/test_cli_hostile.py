"""The command line as a careful, hostile user tries it: outputs that must not be lost or
taken for another's, sweeps that must stop at once, settings that must be refused, and a
run repeated from its own result."""

import json
import os
import shutil
import signal
import time
from pathlib import Path

import pytest

from conftest import ROOT, cli, popen_cli, run_cli


@pytest.fixture(scope="module")
def other_dataset(tmp_path_factory):
    """Another seed of the same campus, robots 1-3: the same places seen anew."""
    from sim.config import SimConfig
    from sim.dataset import open_dataset, record

    out = tmp_path_factory.mktemp("datasets") / "seed4_200"
    record(SimConfig(seed=4, frames=200, robots=(1, 2, 3)), out, previews=False, progress=False)
    return open_dataset(out)


def one_line(res, *words):
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert len(lines) == 1, res.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def _learn(ds, out, *extra, cwd=ROOT):
    return run_cli("learn", ds.path, "--team", "1,2", "--period", 5, "--rounds", 100, "--out", out, "--quiet",
                   *extra, cwd=cwd)


def _snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): (p.read_bytes() if p.is_file() else None) for p in sorted(d.rglob("*"))}


# ------------------------------------------------------------------ outputs never lost


@pytest.mark.parametrize("out", [".", "", "..", "/", "~"])
def test_force_never_replaces_the_current_directory_or_its_parents(small_dataset, tmp_path, out):
    here = tmp_path / "work"
    (here / "sub").mkdir(parents=True)
    (here / "notes.txt").write_text("mine")
    (here / "sub" / "data.csv").write_text("1,2")
    before = _snapshot(here)
    out = os.path.expanduser(out)
    for cmd in (["learn", small_dataset.path, "--team", "1,2", "--rounds", 20, "--quiet"],
                ["sweep", small_dataset.path, "--teams", 2, "--periods", 5, "--rounds", 20, "--quiet"],
                ["reproduce", "--quiet"], ["demo", "--quiet"]):
        args = cmd + ["--out", out] + (["--force"] if cmd[0] == "learn" else [])
        res = cli(*args, cwd=here)      # refused before anything runs: in-process (conftest.cli)
        one_line(res, "--out")
    assert _snapshot(here) == before


def test_learn_into_a_directory_of_other_files_is_refused_untouched(small_dataset, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("chapter 1")
    one_line(_learn(small_dataset, out, "--force"), "not a run", "left untouched")
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]


def test_learn_replaces_a_run_only_with_force(small_dataset, tmp_path):
    out = tmp_path / "run"
    assert _learn(small_dataset, out, "--no-figures").returncode == 0
    before = _snapshot(out)
    one_line(_learn(small_dataset, out, "--no-figures", "--seed", 1), "already holds a run", "--force")
    assert _snapshot(out) == before
    res = _learn(small_dataset, out, "--no-figures", "--seed", 1, "--force")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "result.json").read_text())["seed"] == 1


def test_a_smaller_team_leaves_no_files_of_the_larger_one(small_dataset, tmp_path):
    out = tmp_path / "run"
    res = run_cli("learn", small_dataset.path, "--out", out, "--rounds", 60, "--quiet")
    assert res.returncode == 0, res.stderr
    assert (out / "robot5_memory.npz").exists() and (out / "robot5_memory.png").exists()
    res = _learn(small_dataset, out, "--force")
    assert res.returncode == 0, res.stderr
    memories = sorted(p.name for p in out.glob("robot*_memory.npz"))
    assert memories == ["robot1_memory.npz", "robot2_memory.npz"]
    assert not any(out.glob("robot[345]_*"))


def _wait_for_stderr(proc, text: str, limit: float = 300.0) -> str:
    """Read the process's stderr until ``text`` appears (a state the program prints)."""
    seen = b""
    deadline = time.monotonic() + limit
    while text.encode() not in seen:
        assert time.monotonic() < deadline and proc.poll() is None, seen.decode(errors="replace")
        chunk = os.read(proc.stderr.fileno(), 4096)
        if not chunk:
            break
        seen += chunk
    return seen.decode(errors="replace")


def test_interrupted_learn_keeps_the_previous_complete_run(small_dataset, tmp_path):
    out = tmp_path / "run"
    assert _learn(small_dataset, out, "--no-figures").returncode == 0
    before = _snapshot(out)
    # A run far longer than the wait: 200,000 rounds of a looped patrol.
    proc = popen_cli("learn", small_dataset.path, "--team", "1,2", "--rounds", 200000, "--loop", "--no-figures",
                     "--force", "--out", out)
    try:
        _wait_for_stderr(proc, "round")  # its progress bar: the team is learning
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130
    last = err.decode().strip().splitlines()[-1]
    assert "interrupted" in last and "Traceback" not in err.decode()
    assert _snapshot(out) == before
    assert not list(tmp_path.glob(".run.partial-*"))


def test_no_figures_lists_no_figures(small_dataset, tmp_path):
    res = _learn(small_dataset, tmp_path / "run", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert ".png" not in res.stdout
    res = _learn(small_dataset, tmp_path / "run2")
    assert ".png" in res.stdout


# ------------------------------------------------------------------ sweeps resumed only when they match


def _sweep(ds, out, *extra, jobs=2):
    return run_cli("sweep", ds.path, "--out", out, "--teams", "2,3", "--periods", "5,25", "--seeds", 1,
                   "--rounds", 120, "--jobs", jobs, "--quiet", *extra)


def test_a_finished_sweep_is_redone_for_another_dataset_or_setting(small_dataset, other_dataset, tmp_path):
    out, fresh = tmp_path / "sweep", tmp_path / "fresh"
    assert _sweep(small_dataset, out).returncode == 0
    first = (out / "results.csv").read_bytes()
    res = _sweep(other_dataset, out)
    assert res.returncode == 0, res.stderr
    assert _sweep(other_dataset, fresh).returncode == 0
    assert (out / "results.csv").read_bytes() == (fresh / "results.csv").read_bytes() != first
    for result in out.glob("runs/*/result.json"):
        assert json.loads(result.read_text())["dataset"]["path"] == str(other_dataset.path)
    # Frame skipping changes what is learned: the runs are redone with it.
    res = _sweep(other_dataset, out, "--frame-skip")
    assert res.returncode == 0, res.stderr
    for result in out.glob("runs/*/result.json"):
        doc = json.loads(result.read_text())
        assert doc["spec"]["frame_skip"] is True and doc["config"]["gng"]["skip_same_winner"] is True


def test_a_damaged_run_counts_as_incomplete_and_is_redone(small_dataset, tmp_path):
    out = tmp_path / "sweep"
    assert _sweep(small_dataset, out).returncode == 0
    tables = (out / "results.csv").read_bytes(), (out / "teams.csv").read_bytes()
    runs = sorted((out / "runs").iterdir())
    truncated, mistyped, kept = runs[0], runs[1], runs[2]
    memory = truncated / "robot1_memory.npz"
    memory.write_bytes(memory.read_bytes()[:1000])
    doc = json.loads((mistyped / "result.json").read_text())
    doc["robots"][0]["share_percent"] = "abc"
    (mistyped / "result.json").write_text(json.dumps(doc))
    stamp = (kept / "result.json").stat().st_mtime_ns
    res = _sweep(small_dataset, out)
    assert res.returncode == 0, res.stderr
    assert ((out / "results.csv").read_bytes(), (out / "teams.csv").read_bytes()) == tables
    assert (kept / "result.json").stat().st_mtime_ns == stamp  # a complete run is not redone
    assert json.loads((mistyped / "result.json").read_text())["robots"][0]["share_percent"] != "abc"
    assert (truncated / "robot1_memory.npz").stat().st_size > 1000


@pytest.mark.parametrize("args, words", [
    (["--teams", "2,2"], "--teams lists 2 twice"),
    (["--periods", "5,5"], "--periods lists 5 twice"),
    (["--rounds", "0"], "--rounds"),
    (["--jobs", "0"], "--jobs"),
    (["--jobs", "-1"], "--jobs"),
    (["--seeds", "0"], "--seeds"),
])
def test_bad_sweep_settings_are_refused(small_dataset, tmp_path, args, words):
    one_line(cli("sweep", small_dataset.path, "--out", tmp_path / "s", "--quiet", *args), words)
    assert not (tmp_path / "s").exists()


def test_reproduce_checks_its_arguments_before_any_work(tmp_path):
    one_line(cli("reproduce", "--out", tmp_path / "r", "--seeds", 0, "--quiet"), "--seeds")
    assert not (tmp_path / "r").exists()


def test_sweep_into_another_commands_output_is_refused(small_dataset, tmp_path):
    from team.experiments.sweep import prepare_out

    prepare_out(tmp_path / "r", "reproduce")
    one_line(cli("sweep", small_dataset.path, "--out", tmp_path / "r", "--teams", 2, "--periods", 5,
                 "--rounds", 20, "--quiet"), "robot-team reproduce")


# ------------------------------------------------------------------ sweeps stop at once


def _long_sweep(ds, out, **popen):
    """24 runs of 20,000 looped rounds: minutes of work, against a wait for the workers to start."""
    return popen_cli("sweep", ds.path, "--out", out, "--teams", "2,3", "--periods", "5,25", "--seeds", 6,
                     "--rounds", 20000, "--loop", "--jobs", 2, "--quiet", **popen)


def _children(pid: int) -> set:
    kids = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids |= {int(k) for k in (task / "children").read_text().split()}
    return kids


def _ignores_ctrl_c(pid: int) -> bool:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigIgn:"):
            return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))
    return False


def _wait_for_workers(proc, jobs: int = 2, limit: float = 300.0) -> set:
    """The pool's workers, once they are all up, and the main process takes Ctrl-C again
    (it ignores Ctrl-C only while it spawns them, and they start ignoring it)."""
    deadline = time.monotonic() + limit
    while True:
        assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read().decode()
        try:
            workers = {k for k in _children(proc.pid)
                       if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes() and _ignores_ctrl_c(k)}
        except OSError:  # a process ended while it was read: look again
            workers = set()
        if len(workers) >= jobs and not _ignores_ctrl_c(proc.pid):
            return workers
        time.sleep(0.05)


def _wait_gone(pids, limit: float = 120.0) -> set:
    deadline = time.monotonic() + limit
    alive = set(pids)
    while alive and time.monotonic() < deadline:
        alive = {p for p in alive if Path(f"/proc/{p}").exists()
                 and "Z" not in Path(f"/proc/{p}/stat").read_text().split(")")[-1].split()[0]}
        time.sleep(0.05)
    return alive


def test_workers_die_with_a_killed_sweep(small_dataset, tmp_path):
    proc = _long_sweep(small_dataset, tmp_path / "s")
    try:
        workers = _wait_for_workers(proc)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        assert _wait_gone(workers) == set(), "workers outlived their sweep"
    finally:
        proc.kill()
        for w in _children_safe(proc.pid):
            os.kill(w, signal.SIGKILL)


def _children_safe(pid):
    try:
        return _children(pid)
    except OSError:
        return set()


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "Ctrl-C to the group"])
def test_a_stopped_sweep_stops_at_once_with_one_line(small_dataset, tmp_path, how):
    out = tmp_path / "s"
    proc = _long_sweep(small_dataset, out, start_new_session=True)
    try:
        workers = _wait_for_workers(proc)
        if how == "Ctrl-C to the group":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(getattr(signal, how))
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    err = err.decode()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err
    assert len(list(out.glob("runs/*/result.json"))) < 24  # it did not run the queue to its end
    assert _wait_gone(workers) == set()
    # What was stopped half-way is hidden and removed by the next sweep, never taken for done.
    assert all(p.name.startswith(".") for p in (out / "runs").iterdir() if not (p / "result.json").exists())


def test_a_stopped_pool_kills_a_worker_deaf_to_sigterm_and_leaves_nothing_for_the_exit(monkeypatch):
    # The run ignores SIGTERM and then sends the pool's own process SIGTERM: the stop comes while it
    # runs, whatever the timing. The pool notes the signal, raises KeyboardInterrupt once the worker is
    # gone (killed when the grace is over) and leaves no thread that Python would wait for at exit: a
    # manager thread still waiting on a worker held the interpreter's exit for ever (issue 22).
    import multiprocessing
    import threading

    from team.experiments import sweep

    monkeypatch.setattr(sweep, "TERM_GRACE", 0.5)
    deaf = ("import os, signal; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
            "os.kill(os.getppid(), signal.SIGTERM); signal.pause()")  # deaf until SIGKILL
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with pytest.raises(KeyboardInterrupt):
        with sweep.RunPool(1) as pool:
            pool.call([(exec, (deaf,), "deaf")], lambda key, value: None)
    assert multiprocessing.active_children() == []
    assert [t.name for t in threading.enumerate() if t is not threading.main_thread() and not t.daemon] == []
    assert {s: signal.getsignal(s) for s in handlers} == handlers


def test_a_sweep_worker_does_not_take_the_command_lines_signals():
    # A worker of the installed robot-team script runs the script again as it starts (multiprocessing's
    # spawn, with the parent's sys.argv): it imported team.cli, which took Ctrl-C and SIGTERM as the
    # command line's, and a Ctrl-C while it started printed a second line
    import subprocess
    import sys

    code = ("import signal, sys; sys.argv = ['/usr/bin/robot-team', 'sweep']; import team.cli; "
            "print(signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM))")
    worker = subprocess.run([sys.executable, "-c", code, "--multiprocessing-fork"], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    program = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert worker.returncode == program.returncode == 0, (worker.stderr, program.stderr)
    assert "_interrupted_while_loading" in program.stdout and "_interrupted_while_loading" not in worker.stdout


# ------------------------------------------------------------------ a run repeated from its own output


def test_rerun_gives_identical_memories_and_result(small_dataset, tmp_path):
    first, again = tmp_path / "first", tmp_path / "again"
    res = run_cli("learn", small_dataset.path, "--team", "1,2,3", "--period", 4, "--rounds", 150, "--seed", 3,
                  "--blind", "--frame-skip", "--out", first, "--quiet")
    assert res.returncode == 0, res.stderr
    res = run_cli("rerun", first, "--out", again, "--quiet")
    assert res.returncode == 0, res.stderr
    names = sorted(p.name for p in first.iterdir() if p.suffix in (".npz", ".json"))
    assert "robot6_memory.npz" in names and "result.json" in names
    for name in names:
        assert (first / name).read_bytes() == (again / name).read_bytes(), name


def test_rerun_of_a_sweep_run_and_from_a_moved_dataset(small_dataset, tmp_path):
    out = tmp_path / "sweep"
    assert _sweep(small_dataset, out).returncode == 0
    run = out / "runs" / "sweep_n3_p5_s0"
    moved = tmp_path / "moved"
    shutil.copytree(small_dataset.path, moved)
    res = run_cli("rerun", run, "--dataset", moved, "--out", tmp_path / "again", "--quiet")
    assert res.returncode == 0, res.stderr
    for name in ("robot1_memory.npz", "robot2_memory.npz", "robot3_memory.npz"):
        assert (run / name).read_bytes() == (tmp_path / "again" / name).read_bytes()
    a = json.loads((run / "result.json").read_text())
    b = json.loads((tmp_path / "again" / "result.json").read_text())
    assert b["dataset"].pop("path") == str(moved) and a["dataset"].pop("path") == str(small_dataset.path)
    assert a == b


def test_rerun_refuses_another_dataset_and_a_damaged_result(small_dataset, other_dataset, tmp_path):
    run = tmp_path / "run"
    assert _learn(small_dataset, run, "--no-figures").returncode == 0
    one_line(cli("rerun", run, "--dataset", other_dataset.path, "--out", tmp_path / "x", "--quiet"),
         "not the dataset this run learned from")
    doc = json.loads((run / "result.json").read_text())
    doc["config"]["perod"] = doc["config"].pop("period")
    (run / "result.json").write_text(json.dumps(doc))
    one_line(cli("rerun", run, "--out", tmp_path / "y", "--quiet"), "config.perod")
    doc["config"]["period"] = "5"
    del doc["config"]["perod"]
    (run / "result.json").write_text(json.dumps(doc))
    one_line(cli("rerun", run, "--out", tmp_path / "z", "--quiet"), "config.period", "whole number")
    del doc["config"]["gng"]["eps_b"]
    doc["config"]["period"] = 5
    (run / "result.json").write_text(json.dumps(doc))
    one_line(cli("rerun", run, "--out", tmp_path / "w", "--quiet"), "eps_b")


# ------------------------------------------------------------------ bad input is one line, a bug a traceback


def test_a_bug_shows_its_traceback_and_bad_input_one_line(small_dataset, tmp_path, monkeypatch, capsys):
    from common.errors import InputError
    from team import cli
    from team.commands import learn

    def broken(*args, **kwargs):
        raise ValueError("a programming error")

    monkeypatch.setattr(learn, "run_team", broken)
    argv = ["learn", str(small_dataset.path), "--team", "1,2", "--rounds", "10", "--out", str(tmp_path / "a"), "--quiet"]
    with pytest.raises(ValueError, match="a programming error"):
        cli.main(argv)

    def refused(*args, **kwargs):
        raise InputError("--out is refused for a reason the user can fix")

    monkeypatch.setattr(learn, "run_team", refused)
    assert cli.main(argv) == 2
    assert capsys.readouterr().err.strip() == "robot-team learn: --out is refused for a reason the user can fix"

    def unreadable(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "a" / "result.json"))

    monkeypatch.setattr(learn, "run_team", unreadable)
    assert cli.main(argv) == 2  # an OSError on the user's own path: one line
    assert "Permission denied" in capsys.readouterr().err

    def elsewhere(*args, **kwargs):
        raise PermissionError(13, "Permission denied", "/usr/lib/some-library.so")

    monkeypatch.setattr(learn, "run_team", elsewhere)
    with pytest.raises(PermissionError):  # not the user's path: a bug or a broken install
        cli.main(argv)


def test_a_command_builds_only_its_own_module_and_parses_as_the_whole_parser_does():
    import argparse
    import subprocess
    import sys

    from conftest import ROOT

    from team import cli as team_cli

    def commands(parser):
        (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        return sub.choices

    whole = commands(team_cli.build_parser())
    assert set(whole) == set(team_cli.COMMANDS)
    for name, module in team_cli.COMMANDS.items():
        own = commands(team_cli.build_parser(name))
        assert {c for c, m in team_cli.COMMANDS.items() if m == module} == set(own), name
        assert own[name].format_help() == whole[name].format_help(), name  # every option, default and help
    # what `robot-team dataset` loads: not the team, the runs, the sweeps or the report
    code = ("import sys, team.cli; team.cli.build_parser('dataset'); "
            "print(sorted(m for m in ('team.team', 'team.view', 'team.experiments.runner', 'team.experiments.sweep', "
            "'team.experiments.report', 'team.commands.learn', 'team.commands.experiments') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stdout + done.stderr


def test_every_command_has_a_help_that_prints():
    # argparse formats help strings with %: a stray one breaks --help of every command.
    import argparse

    from team.cli import build_parser

    parser = build_parser()
    assert "dataset" in parser.format_help()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert {"dataset", "learn", "sweep", "links", "net", "robot"} <= set(sub.choices)
    for name, command in sub.choices.items():
        text = command.format_help()
        assert text.startswith("usage: robot-team " + name), name
