"""benchmarks/bench_reproduce.py counts the GNG inputs of a reproduction's runs from their
result.json: the count must be what each memory's partial_fit saw (its saved input
counter), and what several runs share (a bundle's no-sharing baseline, a study run read off
a longer one) must be counted once."""

import importlib.util
import sys
from pathlib import Path

import pytest

from memory import load_memory
from team.experiments import RunSpec, run_specs

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_reproduce", ROOT / "benchmarks" / "bench_reproduce.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_reproduce", module)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def sweep(small_dataset, query_dataset, tmp_path_factory):
    """Runs of known rounds x team, as reproduce's stages make them, on a 200-frame dataset."""
    out = tmp_path_factory.mktemp("bench-count")
    q = str(query_dataset.path)
    team = (1, 2, 3)
    specs = [
        # Two periods of one team with queries: one bundle, the baseline learned once.
        RunSpec("grid_n3_p5_s0", team, 5, 0, 100, queries=q, central=True, tags={"dataset": 0}),
        RunSpec("grid_n3_p10_s0", team, 10, 0, 100, queries=q, central=True, tags={"dataset": 0}),
        RunSpec("fine_n3_p5_s0", team, 5, 0, 100),  # no queries: no baseline
        RunSpec("death_n3_p5_s0", team, 5, 0, 100, events=((50, 1, "kill"),), queries=q, query_every=10),
        RunSpec("join_n3_p5_s0", team, 5, 0, 100, events=((25, 3, "join"),), queries=q, query_every=10),
        RunSpec("blind_n2_p5_s0", (1, 2), 5, 0, 100, blind=True),
        # Two lengths: the shorter read off the longer; frame skipping and flow counters on.
        RunSpec("study_L200_n2_p5_s0", (1, 2), 5, 0, 200, frame_skip=True, instrument=True),
        RunSpec("study_L100_n2_p5_s0", (1, 2), 5, 0, 100, frame_skip=True, instrument=True),
    ]
    run_specs(small_dataset, out, specs, jobs=1, progress=False)
    return out


def _fed(run_dir: Path, result: dict) -> dict:
    """What the run's saved memories say they were fed (each memory's input counter)."""
    team = sum(load_memory(run_dir / f"{r['name']}_memory.npz").n_inputs_ for r in result["robots"])
    lone = sum(load_memory(p).n_inputs_ for p in sorted((run_dir / "no_sharing").glob("*.npz")))
    central = run_dir / "central_memory.npz"
    return {"team": team, "no_sharing": lone, "central": load_memory(central).n_inputs_ if central.is_file() else 0}


def test_each_runs_count_is_what_its_memories_were_fed(bench, sweep):
    results = bench.read_runs(sweep)
    assert len(results) == 8
    for name, result in results.items():
        counted = bench.run_inputs(result)
        assert _fed(sweep / "runs" / name, result) == {
            "team": counted["own"] + counted["keyframes"], "no_sharing": counted["no_sharing"],
            "central": counted["central"]}, name
        assert counted["total"] == counted["own"] + counted["keyframes"] + counted["no_sharing"] + counted["central"]
    count = {name: bench.run_inputs(r) for name, r in results.items()}
    # Rounds x team, with and without the no-sharing baseline; a death and a join shorten one robot's rounds.
    assert count["grid_n3_p5_s0"]["own"] == 300 and count["grid_n3_p5_s0"]["no_sharing"] == 300
    assert count["fine_n3_p5_s0"]["own"] == 300 and count["fine_n3_p5_s0"]["no_sharing"] == 0
    assert count["death_n3_p5_s0"]["own"] == 50 + 100 + 100 == count["death_n3_p5_s0"]["no_sharing"]
    assert count["join_n3_p5_s0"]["own"] == 100 + 100 + 75 == count["join_n3_p5_s0"]["no_sharing"]
    assert count["blind_n2_p5_s0"]["own"] == 200 and count["blind_n2_p5_s0"]["keyframes"] > 0  # the blind's too
    assert count["grid_n3_p5_s0"]["central"] == results["grid_n3_p5_s0"]["keyframes_sent"] > 0
    assert count["study_L200_n2_p5_s0"]["own"] == 400
    assert bench.flow_inputs(results["study_L200_n2_p5_s0"]) == (count["study_L200_n2_p5_s0"]["own"]
                                                                 + count["study_L200_n2_p5_s0"]["keyframes"])


def test_what_runs_share_is_counted_once(bench, sweep):
    results = bench.read_runs(sweep)
    fed = {name: bench.run_inputs(r) for name, r in results.items()}
    learned = bench.learned_inputs(results)
    # One of the two grid periods learned the baseline; the other reused it.
    grid = [learned[n] for n in ("grid_n3_p5_s0", "grid_n3_p10_s0")]
    assert sorted(g["no_sharing"] for g in grid) == [0, 300]
    assert sorted(str(g["shared"]) for g in grid) == ["None", "no_sharing"]
    assert learned["study_L100_n2_p5_s0"]["total"] == 0 and learned["study_L100_n2_p5_s0"]["shared"] == "read off"
    assert learned["study_L200_n2_p5_s0"]["total"] == fed["study_L200_n2_p5_s0"]["total"]
    for name in ("fine_n3_p5_s0", "death_n3_p5_s0", "join_n3_p5_s0", "blind_n2_p5_s0"):
        assert learned[name]["total"] == fed[name]["total"] and learned[name]["shared"] is None, name
    assert (sum(v["total"] for v in learned.values())
            == sum(v["total"] for v in fed.values()) - 300 - fed["study_L100_n2_p5_s0"]["total"])
    assert {bench.stage_of(n) for n in results} == {"grid", "fine sweep", "death and join", "blind and figures",
                                                    "study"}
