"""Defaults keep results: what today's default commands write, byte for byte.

The memory became a plug point (issue 21: memory models, features, node budgets beside
the paper's GNG). At the defaults (the paper's GNG on raw pixels) every output must stay
what it was: each memory's arrays, every number of ``result.json``, every CSV, report
and figure of ``learn``, ``rerun``, ``sweep``, ``net --lockstep`` and the reproduce
pipeline that ``demo`` runs. This test runs those commands on the session's small seeded
datasets (``small_dataset``: seed 3, 200 frames of robots 1-5; ``query_dataset``: seed 8,
robots 1-3) and compares the SHA-256 of every file they write with ``DIGESTS``, held in
``tests/defaults_digests.json``.

How the digests were recorded: BEFORE the change, with the code of main at f128ae1 (a
second worktree, ``git worktree add ../i21-base f128ae1``), by running this very file as
a script against that code::

    PYTHONPATH=../i21-base OPENBLAS_NUM_THREADS=1 MUJOCO_GL=egl .venv/bin/python \
        tests/test_defaults_identical.py DATASET_DIR QUERY_DATASET_DIR WORK_DIR OUT.json

which writes the digests as JSON (the datasets recorded by the same ``SimConfig`` as the
fixtures), copied to ``tests/defaults_digests.json``. Recorded again with 87fc588, main just
before the plug point was merged (the same way, ``git worktree add ../pre21 87fc588``): the
report's rules of issue 25 (intervals, paired differences, figures with error bars) reword the
reproduce report and redraw its figures on purpose. Against the f128ae1 digests exactly eight
files differ, all the report's (``reproduce/``: figure5.png, figure5_late.png,
figure5_teammates.png, fine_sweep.png, recognition_matrix.png, report.md, summary.json,
worth_vs_period.png); the other 304 are the same bytes. Recorded a third time from 87fc588
(``git worktree add ../pre21 87fc588``), with one BLAS thread (``OPENBLAS_NUM_THREADS=1``, as
``robot-team`` runs itself and as the suite now runs, tests/conftest.py): the earlier digests
were taken with numpy's default of two threads in the recording process, and 28 of them (the
result.json files and summary.json, by a 4-decimal rms distance) differ between one thread and
two; the memory files, CSVs, report and figures are the same bytes either way. Files whose bytes are not a function of the inputs are left out, or read
without their run-dependent parts: ``timings.json`` and the ``timings`` of
``summary.json`` (wall-clock seconds), the report's section of times, the directories
(the datasets' and the outputs' paths, named by their role), and the ``net`` section of a networked run's ``result.json`` (process ids,
ports, latencies); of ``net`` only the memories and the rest of ``result.json`` are kept.

The digests hold for this machine's renderer and kernels (the recorded frames, the GEMV's
summation order, the matrix products' and numpy's exp, log and power's last bits make the
bits). Elsewhere the frames or a kernel may differ in their last bits, and every digest with
them: the test then skips, saying which fingerprint differs (``FINGERPRINT``: the datasets'
frame checksums, the digest of a GNG learned on a fixed synthetic stream and those of the
kernels, ``kernels()``), rather than fail on a machine it was not recorded on. On a CPU with
AVX-512 numpy and OpenBLAS choose other kernels than on the AVX2 machine the digests were
recorded on (239 of the 312 differed on an AMD EPYC with AVX-512, and the GEMV's bits did
not show it); the suite sets ``OPENBLAS_CORETYPE`` and ``NPY_DISABLE_CPU_FEATURES`` there
(tests/conftest.py) so that it computes with the AVX2 kernels, and every digest holds. The
kernels' digests were added to ``FINGERPRINT`` on that machine with those two variables set. In an environment of other numpy or matplotlib versions (within the ranges
``pyproject.toml`` states) the memories and tables are still compared, byte for byte; the
numbers, report and figures only with the versions they were recorded with
(``RECORDED_WITH``), since their last digits and pixels follow those libraries.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

_TEXT = (".json", ".md", ".csv")


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _file_digest(path: Path, paths: dict) -> str:
    """The digest of one output; in text files, the given directories are named by their
    role (the datasets and the work directory sit elsewhere in each session), and what
    varies from run to run is left out (see the module docstring)."""
    if path.suffix not in _TEXT:
        return _sha(path.read_bytes())
    text = path.read_text()
    for where, name in sorted(paths.items(), key=lambda kv: -len(kv[0])):
        text = text.replace(where, name)
    if path.name == "report.md":  # its section of wall-clock times goes
        head, sep, rest = text.partition("## Time of each stage")
        text = head + (rest[rest.index("\n## "):] if sep and "\n## " in rest else "")
    elif path.suffix == ".json":
        doc = json.loads(text)
        if isinstance(doc, dict):
            if doc.get("transport") == "zenoh":  # a networked run: its process ids, ports, latencies
                doc.pop("net", None)
            doc.pop("timings", None)  # summary.json: wall-clock seconds
            text = json.dumps(doc, sort_keys=True)
    return _sha(text.encode())


def _tree(root: Path, prefix: str, paths: dict) -> dict:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.name != "timings.json" and not any(part.startswith(".") for part in p.parts[-3:]):
            out[f"{prefix}/{p.relative_to(root).as_posix()}"] = _file_digest(p, paths)
    return out


def fingerprint(ds: Path, qds: Path) -> dict:
    """What the digests depend on besides the code: the datasets' frames and the GEMV's bits."""
    from memory import GrowingNeuralGas

    frames = {}
    for d in (ds, qds):
        manifest = json.loads((d / "manifest.json").read_text())
        frames[d.name] = [r["sha256"] for r in manifest["robots"]]
    rng = np.random.default_rng(12345)
    stream = rng.random((600, 4800), dtype=np.float32)
    gng = GrowingNeuralGas(4800, ["robot1", "noise"], random_state=7)
    for x in stream:
        gng.partial_fit(x, "robot1")
    return {"frames": frames, "gng": _sha(gng.weights_.tobytes() + gng.edges_.tobytes()), "kernels": kernels()}


def kernels() -> dict:
    """The bits of the kernels whose choice follows the CPU (a GEMV's did not: a float32 and
    a float64 matrix product's and exp's, log's and power's did, between an AVX2 and an
    AVX-512 machine)."""
    rng = np.random.default_rng(12345)
    a, b = rng.random((64, 4800)), rng.random((50, 4800))
    x = rng.random(10_000) * 20 - 10
    return {"dgemm": _sha((a @ b.T).tobytes()),
            "sgemm": _sha((a.astype(np.float32) @ b.astype(np.float32).T).tobytes()),
            "exp": _sha(np.exp(x).tobytes()), "log": _sha(np.log(np.abs(x) + 1e-3).tobytes()),
            "pow": _sha((np.abs(x) ** 0.7).tobytes())}


def default_outputs(ds: Path, qds: Path, work: Path) -> dict:
    """Run the default commands on dataset ``ds`` (robots 1-5) with queries ``qds``
    (robots 1-3) in ``work``; the digest of every file they write."""
    from team.cli import main

    ds, qds, work = Path(ds), Path(qds), Path(work)
    work.mkdir(parents=True, exist_ok=True)
    runs = {
        "learn_default": ["learn", ds],
        "learn_queries": ["learn", ds, "--team", "1,2,3", "--period", "5", "--seed", "2", "--queries", qds,
                          "--central", "--log-messages", "--no-figures"],
        "learn_events": ["learn", ds, "--team", "1,2,3,4", "--blind", "--period", "7", "--kill", "2@120",
                         "--join", "4@40", "--strategy", "targeted", "--comms", "loss=0.2,latency=2",
                         "--no-figures"],
        "learn_skip": ["learn", ds, "--team", "1,2,3", "--period", "3", "--frame-skip", "--strategy", "novel",
                       "--comms", "range=30,walls=on,relay=1", "--log-messages", "--no-figures"],
        "learn_lru_own": ["learn", ds, "--team", "1,2", "--period", "4", "--strategy", "lru", "--rounds", "150",
                          "--no-figures"],
        "learn_own": ["learn", ds, "--team", "2,3", "--period", "4", "--strategy", "own", "--no-figures",
                      "--rounds", "100"],
        "learn_largest": ["learn", ds, "--team", "1,3", "--period", "6", "--strategy", "largest", "--no-figures",
                          "--rounds", "100", "--loop"],
    }
    for name, argv in runs.items():
        assert main([*map(str, argv), "--out", str(work / name), "--quiet"]) == 0, name
    assert main(["rerun", str(work / "learn_queries"), "--out", str(work / "rerun_queries"), "--quiet"]) == 0
    assert main(["sweep", str(ds), "--out", str(work / "sweep"), "--teams", "2,3", "--periods", "5,25",
                 "--seeds", "2", "--queries", str(qds), "--jobs", "1", "--quiet"]) == 0
    assert main(["net", str(ds), "--team", "1,2", "--period", "5", "--seed", "1", "--rounds", "120", "--lockstep",
                 "--out", str(work / "net"), "--quiet"]) == 0
    _mini_reproduce(ds, work / "reproduce")
    paths = {str(ds): "<DATASET>", str(qds): "<QUERIES>", str(work): "<WORK>"}
    out = {}
    for name in [*runs, "rerun_queries", "sweep", "net", "reproduce"]:
        out.update(_tree(work / name, name, paths))
    return out


def _mini_reproduce(ds: Path, out: Path) -> None:
    """The pipeline ``demo`` runs (team.experiments.reproduce), at a scale of seconds."""
    import shutil

    from team.experiments.reproduce import Scale, reproduce
    from team.experiments.sweep import prepare_out

    prepare_out(out, "reproduce")
    shutil.copytree(ds, out / "dataset")  # reused, not re-recorded
    scale = Scale(frames=200, dataset_seed=3, seeds=1, teams=(2, 3), periods=(5, 10, 15, 20, 25),
                  fine_periods=(2, 4, 6, 8, 10),
                  study_teams=(3,), study_periods=(5, 25), study_seeds=1, study_lengths=(200, 400), datasets=1,
                  event_teams=(3,), event_periods=(5,), event_seeds=1, one_pass=False)
    reproduce(out, scale, jobs=1, progress=False)
    shutil.rmtree(out / "dataset")  # the input, not an output
    shutil.rmtree(out / "queries_d0")  # recorded by the pipeline: frames, checked by the fingerprint's seed


#: Recorded with the code of f128ae1, before the change (see the module docstring).
_RECORDED = json.loads((Path(__file__).with_name("defaults_digests.json")).read_text())
FINGERPRINT: dict = _RECORDED["fingerprint"]
DIGESTS: dict = _RECORDED["digests"]


#: The libraries whose last bits the numbers and figures follow (not the memories): numpy's
#: reductions round ``result.json``'s 4-decimal rms distances (one in ten thousand flips in
#: numpy 2.3.5), matplotlib draws the figures. The digests were recorded with the versions
#: ``.ci/constraints.txt`` pins.
RECORDED_WITH = {"numpy": "2.4.6", "matplotlib": "3.11.2"}
#: What holds in any environment of the stated ranges (same frames, same GEMV bits): each
#: memory's arrays and the CSV tables.
EXACT_ANYWHERE = (".npz", ".csv")


def _differing(here: dict, recorded: dict) -> list:
    """The parts of a fingerprint (``frames seed3_200``, ``kernels exp``, ``gng``) that differ."""
    out = []
    for part, value in recorded.items():
        if isinstance(value, dict):
            out += [f"{part} {key}" for key in value if here.get(part, {}).get(key) != value[key]]
        elif here.get(part) != value:
            out.append(part)
    return out


@pytest.fixture(scope="module")
def outputs(small_dataset, query_dataset, tmp_path_factory):
    here = fingerprint(small_dataset.path, query_dataset.path)
    if here != FINGERPRINT:
        differ = _differing(here, FINGERPRINT)
        pytest.skip(f"the digests were recorded with other frames or kernels (here {', '.join(differ)} differ): "
                    "they hold on a machine that computes the same bits")
    got = default_outputs(small_dataset.path, query_dataset.path, tmp_path_factory.mktemp("defaults"))
    assert sorted(got) == sorted(DIGESTS), sorted(set(got) ^ set(DIGESTS))
    return got


def _changed(got: dict, names) -> list:
    return [name for name in names if got[name] != DIGESTS[name]]


def test_default_memories_and_tables_are_byte_identical_to_the_code_before_the_plug_point(outputs):
    names = [n for n in DIGESTS if n.endswith(EXACT_ANYWHERE)]
    assert len(names) == 207       # 201 memory files, 6 CSVs
    changed = _changed(outputs, names)
    assert not changed, f"{len(changed)} of {len(names)} memories and tables changed: {changed[:20]}"


def test_default_numbers_reports_and_figures_are_byte_identical_to_the_code_before_the_plug_point(outputs):
    import matplotlib

    here = {"numpy": np.__version__, "matplotlib": matplotlib.__version__}
    if here != RECORDED_WITH:
        pytest.skip(f"result.json's rounded digits and the figures' pixels were recorded with {RECORDED_WITH}, "
                    f"this environment has {here} (the memories and tables are compared all the same)")
    names = [n for n in DIGESTS if not n.endswith(EXACT_ANYWHERE)]
    changed = _changed(outputs, names)
    assert not changed, f"{len(changed)} of {len(names)} default outputs changed: {changed[:20]}"


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    dataset, queries, work, into = map(Path, sys.argv[1:5])
    doc = {"fingerprint": fingerprint(dataset, queries), "digests": default_outputs(dataset, queries, work)}
    into.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
