"""``robot-team memories``: the study at its demo scale from the command line (resumable),
and its report's words chosen by its numbers."""

import json

import numpy as np

from conftest import cli, run_cli
from sim.dataset import open_dataset
from team.experiments.memories import MEASURE_NAMES, cell_measures, headline, pareto, render_report


def test_the_demo_study_runs_and_resumes(small_dataset, query_dataset, tmp_path):
    out = tmp_path / "study"
    args = ("memories", "--scale", "demo", "--dataset", small_dataset.path, "--queries", query_dataset.path,
            "--out", out, "--jobs", 2, "--quiet")
    res = run_cli(*args, timeout=600)
    assert res.returncode == 0, res.stderr
    for name in ("report.md", "cells.csv", "cells.json", "recall_vs_bytes.png", "recall_vs_memory.png",
                 "sharing_effect.png"):
        assert (out / name).is_file(), name
    doc = json.loads((out / "cells.json").read_text())
    cells = doc["cells"]
    assert {(c["model"], c["sharing"], c["rule"]) for c in cells} == {
        (m, s, r) for m in ("gng", "frames") for s in ("5", "none") for r in ("nearest", "expert")}
    for c in cells:
        assert c["samples"] == 1 and 0 <= c["place_recall"]["mean"] <= 100
        assert (c["bytes_per_robot_per_s"]["mean"] > 0) == (c["sharing"] != "none")
        # unseen areas: robots 4 and 5 of the training dataset, seen by no member of the team 1,2,3
        assert 0 <= c["unfamiliar_recall"]["mean"] <= 100
    # expert without sharing answers as nearest (tests/test_answer_rules.py): the same numbers
    by = {(c["model"], c["sharing"], c["rule"]): c for c in cells}
    for m in ("gng", "frames"):
        assert by[(m, "none", "expert")]["place_recall"] == by[(m, "none", "nearest")]["place_recall"]
    report = (out / "report.md").read_text()
    assert "too few samples for a verdict" in report  # one sample per cell: numbers, no verdict
    runs = sorted((out / "runs").iterdir())
    stamps = {p.name: (p / "result.json").stat().st_mtime_ns for p in runs}
    again = run_cli(*args, timeout=600)  # resumed: every run is complete, none is redone
    assert again.returncode == 0, again.stderr
    assert {p.name: (p / "result.json").stat().st_mtime_ns for p in sorted((out / "runs").iterdir())} == stamps
    # A run measured for its shared memories only (the study's runs of a later period) gives
    # the same shared numbers as measured with its no-sharing baseline, and the study's cells
    # hold the numbers of its runs.
    training, qds = open_dataset(small_dataset.path), open_dataset(query_dataset.path)
    both = cell_measures(runs[0], training, qds, ("nearest", "expert"))
    shared = cell_measures(runs[0], training, qds, ("nearest", "expert"), variants=("shared",))
    assert set(both) == {"shared", "none"} and set(shared) == {"shared"}
    assert json.dumps(shared["shared"]) == json.dumps(both["shared"])
    spec = json.loads((runs[0] / "result.json").read_text())["spec"]
    model = spec["tags"]["model"]
    for sharing, key in (("5", "shared"), ("none", "none")):
        assert by[(model, sharing, "nearest")]["place_recall"]["mean"] == both[key]["nearest"]["place_recall"]


def _row(sharing: str, place: list) -> dict:
    row = {"feature": "pixels", "model": "gng", "budget": 50, "team": 3, "sharing": sharing, "rule": "nearest",
           "samples": len(place), "us_per_input": 70.0}
    for key in MEASURE_NAMES:
        row[key] = {"mean": 50.0, "lo": 40.0, "hi": 60.0, "samples": [50.0] * len(place)}
    row["place_recall"] = {"mean": float(np.mean(place)), "lo": min(place), "hi": max(place), "samples": place}
    return row


def _words(shared: list, none: list) -> str:
    doc = {"runs": 12, "datasets": [{}, {}], "percentile": 95.0, "cells": [_row("5", shared), _row("none", none)]}
    return render_report(doc)


def test_the_reports_words_flip_with_its_numbers():
    low, high = [40.0, 42.0, 41.0, 43.0, 40.5, 41.5], [60.0, 61.0, 62.0, 60.5, 61.5, 63.0]
    assert "sharing helps the team place queries" in _words(high, low)
    assert "sharing costs the team place recall" in _words(low, high)
    mixed = [50.0, 55.0, 45.0, 52.0, 48.0, 50.0]
    assert "no clear difference between sharing and not" in _words(mixed, list(reversed(mixed)))
    assert "too few samples for a verdict" in _words(high[:2], low[:2])
    # the headline table's verdict column follows the same numbers
    head = "\n".join(headline({"cells": [_row("5", high), _row("none", low)]}))
    assert "| pixels | gng | 50 | 60.0 [40.0, 60.0] | " not in head and "| helps (+" in head
    assert "| costs (-" in "\n".join(headline({"cells": [_row("5", low), _row("none", high)]}))
    assert "no verdict (too few samples)" in "\n".join(headline({"cells": [_row("5", high[:2]), _row("none", low[:2])]}))


def test_the_pareto_front_keeps_the_points_no_other_beats():
    assert pareto([(1, 10), (2, 5), (3, 20), (0, 1), (4, 20)]) == [(0, 1), (1, 10), (3, 20)]


def test_the_study_records_its_own_datasets_into_a_new_directory(tmp_path, monkeypatch):
    # Without --dataset the study records its own pair into --out/datasets first: the
    # directory must be taken as the study's, not refused as "holds files of another kind".
    from team.experiments import memories
    monkeypatch.setitem(memories.STUDY_DATASETS, "demo", ([(31, 32)], 20))
    out = tmp_path / "study"
    res = cli("memories", "--scale", "demo", "--out", out, "--jobs", 1, "--quiet")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in (out / "datasets").iterdir()) == ["seed31_20", "seed32_20"]
    doc = json.loads((out / "cells.json").read_text())
    assert doc["datasets"] == [{"training": str(out / "datasets" / "seed31_20"),
                                "queries": str(out / "datasets" / "seed32_20")}]
    assert {c["model"] for c in doc["cells"]} == {"gng", "frames"}


def test_a_team_that_leaves_no_area_unseen_is_refused_before_any_run(small_dataset, query_dataset, tmp_path):
    out = tmp_path / "study"
    res = cli("memories", "--scale", "demo", "--teams", 5, "--dataset", small_dataset.path, "--queries",
              query_dataset.path, "--out", out, "--quiet")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "leaves no area unseen" in res.stderr and "--teams" in res.stderr
    assert not (out / "runs").exists() or not any((out / "runs").iterdir())


def test_a_team_of_five_records_a_campus_of_six_areas():
    from team.experiments.memories import study_areas
    assert study_areas((3,)) is None and study_areas((3, 4)) is None
    assert study_areas((3, 5)) == 6 and study_areas((7,)) == 8
