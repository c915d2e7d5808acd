"""Section 4 from one command: sweep (resumable), reproduce's outputs, bad input."""

import csv
import json
import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import cli, popen_cli, run_cli
from team.experiments.reproduce import Scale, reproduce
from team.experiments.sweep import ROBOT_COLUMNS, prepare_out


def _sweep(dataset, out, *extra):
    return run_cli("sweep", dataset.path, "--out", out, "--teams", "2,3", "--periods", "5,25",
                   "--seeds", 2, "--rounds", 200, "--jobs", 2, "--quiet", *extra)


def test_sweep_writes_one_row_per_robot_per_run(small_dataset, tmp_path):
    res = _sweep(small_dataset, tmp_path)
    assert res.returncode == 0, res.stderr
    with open(tmp_path / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ROBOT_COLUMNS
    assert len(rows) == 2 * 2 * (2 + 3)  # periods x seeds x robots
    for row in rows:
        assert 0 <= int(row["not_own"]) <= int(row["nodes"]) <= 50
        assert float(row["share_percent"]) == pytest.approx(100 * int(row["not_own"]) / int(row["nodes"]), abs=1e-3)
    with open(tmp_path / "teams.csv") as f:
        teams = list(csv.DictReader(f))
    assert len(teams) == 8
    for t in teams:
        mine = [float(r["share_percent"]) for r in rows
                if (r["seed"], r["team_size"], r["period"]) == (t["seed"], t["team_size"], t["period"])]
        assert float(t["team_share_percent"]) == pytest.approx(np.mean(mine), abs=1e-3)


def test_interrupted_sweep_resumes_without_redoing_runs(small_dataset, tmp_path):
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    # 24 runs one after another, against a wait for the third result: far more work left.
    grid = ["--teams", "2,3", "--periods", "5,25", "--seeds", 6, "--rounds", 200]
    assert run_cli("sweep", small_dataset.path, "--out", whole, *grid, "--jobs", 2, "--quiet").returncode == 0
    proc = popen_cli("sweep", small_dataset.path, "--out", cut, *grid, "--jobs", 1, "--quiet")
    deadline = time.time() + 120
    while time.time() < deadline and len(list(cut.glob("runs/*/result.json"))) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    done = {p.parent.name: p.stat().st_mtime_ns for p in cut.glob("runs/*/result.json")}
    assert 3 <= len(done) < 24, "the sweep was not interrupted part-way"
    # A half-written result does not count as done.
    half = sorted(done)[0]
    (cut / "runs" / half / "result.json").write_text('{"format": "robot-team-result", "format_')
    res = run_cli("sweep", small_dataset.path, "--out", cut, *grid, "--jobs", 2, "--quiet")
    assert res.returncode == 0, res.stderr
    for name, mtime in done.items():
        if name != half:
            assert (cut / "runs" / name / "result.json").stat().st_mtime_ns == mtime, f"{name} was redone"
    assert json.loads((cut / "runs" / half / "result.json").read_text())["format"] == "robot-team-result"
    assert (cut / "results.csv").read_bytes() == (whole / "results.csv").read_bytes()
    assert (cut / "teams.csv").read_bytes() == (whole / "teams.csv").read_bytes()


@pytest.mark.parametrize("args, words", [
    (["--teams", "2,7"], "unknown team size 7"),
    (["--periods", ""], "empty"),
    (["--periods", "5,0"], "--periods must be at least 1, got 0"),
    (["--rounds", "5000"], "too short"),
])
def test_bad_sweep_input_gets_one_line(small_dataset, tmp_path, args, words):
    res = cli("sweep", small_dataset.path, "--out", tmp_path / "s", "--quiet", *args)
    assert res.returncode != 0
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], res.stderr


def test_reproduce_writes_figures_fits_and_report(small_dataset, tmp_path, monkeypatch):
    import shutil

    from team.experiments import plots
    from test_figure_labels import drawn_labels, overlapping

    # Every figure the report draws (in this process) from these real numbers keeps its labels apart.
    checked, write = [], plots.write_figure

    def check_then_write(path, fig, **savefig):
        bad = overlapping(drawn_labels(fig))
        assert not bad, f"{path}: labels overlap: {bad[:5]}"
        checked.append(str(path).rsplit("/", 1)[-1])
        return write(path, fig, **savefig)

    monkeypatch.setattr(plots, "write_figure", check_then_write)

    prepare_out(tmp_path, "reproduce")
    shutil.copytree(small_dataset.path, tmp_path / "dataset")  # reused, not re-recorded
    scale = Scale(frames=200, dataset_seed=3, seeds=2, teams=(2, 3), periods=(5, 10, 15, 20, 25), fine_periods=(2, 4, 6, 8, 10, 12),
                  study_teams=(3,), study_periods=(5, 25), study_seeds=2, study_lengths=(200, 400), datasets=2,
                  event_teams=(3,), event_periods=(5, 25), event_seeds=2, one_pass=False)
    reproduce(tmp_path, scale, jobs=2, progress=False)
    for name in ("figure5.png", "figure5_late.png", "fine_sweep.png", "figure4_sharing.png", "memory_robot3.png",
                 "memory_blind_robot.png", "report.md", "results.csv", "fine_sweep_results.csv", "timings.json",
                 "worth_vs_period.png", "recognition_matrix.png", "retention.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    # The grid ran on both training datasets, each measured on its own held-out query dataset.
    from team.experiments.worth import run_measures
    worth = json.loads((tmp_path / "summary.json").read_text())["worth"]
    assert worth["datasets"] == 2 and worth["seeds"] == 2
    for d, seed in ((0, 3), (1, 4)):
        infix = "" if d == 0 else f"_d{d}"
        for s in (0, 1):
            r = json.loads((tmp_path / "runs" / f"grid{infix}_n3_p5_s{s}" / "result.json").read_text())
            assert r["dataset"]["seed"] == seed and r["queries"]["dataset"].endswith(f"queries_d{d}")
    values = [run_measures(json.loads((tmp_path / "runs" / name / "result.json").read_text()))["unseen"]
              for name in ("grid_n3_p10_s0", "grid_n3_p10_s1", "grid_d1_n3_p10_s0", "grid_d1_n3_p10_s1")]
    cell = worth["curves"]["unseen"]["3"]["cells"][1]
    assert cell["n"] == 4 and cell["mean"] == pytest.approx(np.mean(values), abs=1e-9)
    # The paper's expert comparison, asked anew of the saved memories, gives the expert the
    # share of its area's queries that the runs' own expert rate says.
    for c in worth["expert_vs_others"]["cells"]:
        if c["team_size"] == 3 and c["period"] == 10:
            rates = [100 * json.loads((tmp_path / "runs" / name / "result.json").read_text())["queries"]["expert_rate"]
                     [c["area"]] for name in ("grid_n3_p10_s0", "grid_n3_p10_s1", "grid_d1_n3_p10_s0",
                                              "grid_d1_n3_p10_s1")]
            assert c["share"][c["expert"]] == pytest.approx(np.mean(rates), abs=1e-9)
            assert sum(c["share"].values()) == pytest.approx(100.0)
    deaths = {(r["team_size"], r["period"]): r for r in worth["deaths"]}
    assert set(deaths) == {(3, 5), (3, 25)} and deaths[(3, 5)]["samples"] == 4 and deaths[(3, 5)]["round"] == 100
    fits = json.loads((tmp_path / "fits.json").read_text())
    assert set(fits) == {"fine_sweep", "team_2", "team_3"}
    for curve_set, models in fits.items():
        assert set(models) == {"poly3", "log", "power", "exp", "linear"}
        for fit in models.values():
            assert set(fit) >= {"params", "r2"}
    # The fine sweep's fit is the fit of its mean curve, recomputed from the run table.
    from team.experiments.fits import fit_curves
    with open(tmp_path / "fine_sweep_teams.csv") as f:
        rows = list(csv.DictReader(f))
    periods = sorted({int(r["period"]) for r in rows})
    mean = [np.mean([float(r["team_share_percent"]) for r in rows if int(r["period"]) == p]) for p in periods]
    again = fit_curves(np.array(periods, float), np.array(mean))
    for model in ("log", "linear", "poly3"):
        assert fits["fine_sweep"][model]["r2"] == pytest.approx(again[model]["r2"], abs=1e-3)
    rankings = json.loads((tmp_path / "summary.json").read_text())["fit_rankings"]
    assert sorted(rankings["fine_sweep"]) == sorted(["poly3", "log", "power", "exp", "linear"])
    report = (tmp_path / "report.md").read_text()
    for words in ("Spearman", "bootstrap", "log R^2", "blind robot", "Where we differ", "replay the recorded patrol",
                  "What sharing is worth", "n = 4 samples", "A robot's death", "A late joiner", "Bandwidth"):
        assert words in report, words
    assert set(checked) >= {"figure5.png", "figure5_late.png", "figure5_teammates.png", "fine_sweep.png",
                            "worth_vs_period.png", "recognition_matrix.png", "retention.png"}
    timings = json.loads((tmp_path / "timings.json").read_text())
    assert set(timings) >= {"dataset", "grid", "fine sweep", "study"} and timings["dataset"] == 0.0
    # docs/results.md is written from such a directory (docs/make_results.py), never typed: the
    # report whole under a header naming commit and machine, every figure it shows beside it.
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_results", Path(__file__).parent.parent / "docs" / "make_results.py")
    make_results = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_results)
    page = tmp_path / "site" / "results.md"
    page.parent.mkdir()
    assert make_results.main([str(tmp_path), "--out", str(page), "--commit", "0123abc"]) == 0
    text = page.read_text()
    assert "commit `0123abc`" in text and f"{os.cpu_count()} cores" in text
    body = report.split("\n", 1)[1]          # the report's sections, one level down, in order
    assert [line[1:] for line in text.splitlines() if line.startswith("##")] == \
        [line for line in body.splitlines() if line.startswith("#")]
    for name in re.findall(r"!\[[^\]]*\]\(results/([^)]+)\)", text):
        assert (page.parent / "results" / name).read_bytes() == (tmp_path / name).read_bytes()
    assert "results/figure5.png" in text and "results/worth_vs_period.png" in text
    assert make_results.main([str(tmp_path / "runs"), "--out", str(page)]) == 2     # not a reproduce directory
    # --memories: the memories study on the reproduction's own datasets, its headline table
    # the last section of report.md (once, however often it is run), the rest of it unchanged.
    from team.commands.experiments import memories_stage
    from team.experiments.memories import DEMO, HEADLINE_TITLE
    study = memories_stage(tmp_path, DEMO, 2, 3, jobs=2, progress=False)
    doc = json.loads((study / "cells.json").read_text())
    assert [d["training"] for d in doc["datasets"]] == [str(tmp_path / "dataset"), str(tmp_path / "dataset_d1")]
    assert {c["samples"] for c in doc["cells"]} == {2}
    with_table = (tmp_path / "report.md").read_text()
    assert with_table.startswith(report.rstrip("\n")) and with_table.count(HEADLINE_TITLE) == 1
    assert "| pixels | gng | 50 |" in with_table and "| pixels | frames | 50 |" in with_table
    memories_stage(tmp_path, DEMO, 2, 3, jobs=2, progress=False)   # resumed: the same section, once
    assert (tmp_path / "report.md").read_text() == with_table
