"""reproduce's speed-ups give the numbers of the plain path: a no-sharing baseline shared
by the runs of a bundle, the per-dataset caches of a worker, one pool for many datasets."""

import json
from dataclasses import replace

import team.experiments.runner as run_module
import team.experiments.sweep as sweep
from team.experiments.engine import LocalEngine
from team.experiments.engine import run_groups, run_specs
from team.experiments.sweep import bundles, execute, grid_specs


def _files(run_dir):
    return {p.relative_to(run_dir).as_posix(): p.read_bytes() for p in sorted(run_dir.rglob("*")) if p.is_file()}


class _Counting(run_module.NoSharing):
    made = 0

    def __init__(self, config):
        type(self).made += 1
        super().__init__(config)


def test_a_bundle_reuses_the_no_sharing_baseline_and_writes_what_separate_runs_write(
        small_dataset, query_dataset, tmp_path, monkeypatch):
    specs = grid_specs((3,), (5, 15, 40), 1, 200, queries=str(query_dataset.path), central=True)
    assert [(mode, len(b)) for mode, b in bundles(specs)] == [("lone", 3)]  # periods only differ: one bundle
    monkeypatch.setattr(run_module, "NoSharing", _Counting)
    bundled = run_specs(small_dataset, tmp_path / "bundled", specs, jobs=1, progress=False)
    assert _Counting.made == 1  # learned once, by the bundle's first run, reused by the two others
    # The plain path: each run alone, without any cache.
    monkeypatch.setattr(sweep, "WORKER_CACHE", None)
    for spec in specs:
        plain = execute(str(small_dataset.path), spec, str(tmp_path / "plain" / spec.name))
        assert json.dumps(plain, sort_keys=True) == json.dumps(bundled[spec.name], sort_keys=True)
        a, b = _files(tmp_path / "bundled" / "runs" / spec.name), _files(tmp_path / "plain" / spec.name)
        assert set(a) == set(b) and "no_sharing/robot3_memory.npz" in a
        for name in a:
            assert a[name] == b[name], f"{spec.name}/{name} differs"
    assert _Counting.made == 4
    # The baselines differ between periods in nothing, and the teams do differ.
    q = [bundled[s.name]["queries"] for s in specs]
    assert q[0]["no_sharing"] == q[1]["no_sharing"] == q[2]["no_sharing"]
    assert bundled[specs[0].name]["keyframes_sent"] != bundled[specs[2].name]["keyframes_sent"]


def test_runs_with_events_or_without_queries_are_not_bundled(small_dataset, query_dataset):
    plain = grid_specs((2,), (5, 15), 1, 200)
    events = [s.__class__(**{**s.__dict__, "events": ((100, 1, "kill"),)})
              for s in grid_specs((2,), (5, 15), 1, 200, queries=str(query_dataset.path))]
    assert sorted(len(b) for _, b in bundles(plain + events)) == [1, 1, 1, 1]


def test_shorter_runs_read_off_a_longer_one_are_the_separate_runs(small_dataset, tmp_path, monkeypatch):
    # The study's lengths: the recording's own length, then the patrol looped (200 frames).
    specs = [replace(s, instrument=True) for s in
             grid_specs((3,), (5,), 1, 100, prefix="L100") + grid_specs((3,), (5,), 1, 200, prefix="L200")
             + grid_specs((3,), (5,), 1, 600, prefix="L600", loop=True)]
    # 205 is not a multiple of the trace interval (10): it runs alone.
    specs.append(replace(grid_specs((3,), (5,), 1, 205, prefix="L205", loop=True)[0], instrument=True))
    plan = bundles(specs)
    assert sorted((mode, [s.rounds for s in b]) for mode, b in plan) == [("lone", [205]), ("prefix", [600, 200, 100])]
    read = run_specs(small_dataset, tmp_path / "read", specs, jobs=1, progress=False)
    monkeypatch.setattr(sweep, "WORKER_CACHE", None)
    for spec in specs:
        plain = execute(str(small_dataset.path), spec, str(tmp_path / "plain" / spec.name))
        assert json.dumps(plain, sort_keys=True) == json.dumps(read[spec.name], sort_keys=True), spec.name
        a, b = _files(tmp_path / "read" / "runs" / spec.name), _files(tmp_path / "plain" / spec.name)
        assert set(a) == set(b) and len(a) == 4
        for name in a:
            assert a[name] == b[name], f"{spec.name}/{name} differs"
    assert read["L100_n3_p5_s0"]["trace"]["round"][-1] == 100
    assert read["L100_n3_p5_s0"]["robots"] != read["L600_n3_p5_s0"]["robots"]


def test_one_pool_runs_two_datasets_longest_first_with_the_same_results(small_dataset, tmp_path):
    # The same dataset under two paths stands for two datasets (each run reads its own path).
    import shutil

    other = tmp_path / "copy"
    shutil.copytree(small_dataset.path, other)
    from sim.dataset import open_dataset

    second = open_dataset(other)
    a = grid_specs((2,), (5, 25), 1, 200, prefix="a")
    b = grid_specs((3,), (5,), 1, 200, prefix="b")
    cpu = {}
    with LocalEngine(2) as engine:
        together = run_groups(tmp_path / "out", [(small_dataset, a), (second, b)], progress=False, engine=engine,
                              cpu=cpu)
        again = run_specs(second, tmp_path / "out2", b, progress=False, engine=engine)  # the pool stays open
    assert set(cpu) == {s.name for s in a + b} and all(v > 0 for v in cpu.values())
    alone = run_specs(small_dataset, tmp_path / "alone", a, jobs=1, progress=False)
    for s in a:
        assert together[s.name]["trace"] == alone[s.name]["trace"]
        assert together[s.name]["robots"] == alone[s.name]["robots"]
    assert together[b[0].name]["dataset"]["path"] == str(other)
    # A result just done is the result a resumed sweep reads back, key order and all (the
    # report sums per-area dicts in their order).
    from team.experiments.rundir import complete_result

    for s in a:
        assert json.dumps(together[s.name]) == json.dumps(complete_result(tmp_path / "out" / "runs" / s.name))
    assert together[b[0].name]["robots"] == again[b[0].name]["robots"]
