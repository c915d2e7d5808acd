"""Memory files as users meet them: saved deterministically, and refused with one clear
ValueError when corrupt (a real learned memory, one array edited with numpy, re-saved)."""

from __future__ import annotations

import ast
import json
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from common.errors import InputError
from memory import (
    FRAME_SHAPE,
    NOISE_SOURCE,
    GNGParams,
    GrowingNeuralGas,
    MemoryFileError,
    load_memory_arrays,
)

SOURCES = ("robot1", "robot2", NOISE_SOURCE)
DIM = 24
PARAMS = GNGParams(max_nodes=20, insert_every=3)  # the paper's rates and max_edge_age 2


def stream(seed: int, n: int):
    """(x, provenance) pairs: two robots' inputs and some keyframe-like mixtures."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
    centres = rng.random((6, DIM))
    for t in range(n):
        x = centres[t % 6] + 0.05 * rng.standard_normal(DIM)
        if t % 7 == 6:
            q = rng.dirichlet([1.0, 1.0, 0.2])
        else:
            q = "robot1" if t % 2 else "robot2"
        yield x, q


def learned(n: int = 600, seed: int = 0) -> GrowingNeuralGas:
    gng = GrowingNeuralGas(DIM, SOURCES, PARAMS, random_state=seed)
    for x, q in stream(seed, n):
        gng.partial_fit(x, q)
    return gng


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("memory") / "robot1_memory.npz"
    gng = learned()
    assert gng.n_nodes_ >= 10 and len(gng.edges_) >= 10 and gng.edge_ages_.max() > 0
    gng.save(path, own="robot1")
    return path


def resave(src: Path, dst: Path, edit) -> Path:
    """Load every array of ``src`` with numpy, apply ``edit`` to the dict, save with
    ``np.savez`` as a user would."""
    with np.load(src, allow_pickle=False) as f:
        arrays = dict(f)
    edit(arrays)
    with open(dst, "wb") as f:
        np.savez(f, **arrays)
    return dst


def assert_refused(path: Path, message: str) -> str:
    """Both loaders refuse ``path`` with one MemoryFileError naming it and ``message``."""
    texts = []
    for load in (GrowingNeuralGas.load, load_memory_arrays):
        with pytest.raises(MemoryFileError, match=message) as info:
            load(path)
        assert isinstance(info.value, ValueError) and isinstance(info.value, InputError)
        text = str(info.value)
        assert text.startswith(f"{path}: ") and "\n" not in text, text
        texts.append(text)
    assert texts[0] == texts[1]
    return texts[0]


# ---------------------------------------------------------------- edits of one array


def set_item(key, index, value):
    def edit(a):
        a[key][index] = value
    return edit


def replace(key, fn):
    def edit(a):
        a[key] = fn(a[key])
    return edit


def set_params(**changes):
    def edit(a):
        doc = json.loads(str(a["params"]))
        for k, v in changes.items():
            if v is DELETE:
                del doc[k]
            else:
                doc[k] = v
        a["params"] = np.array(json.dumps(doc))
    return edit


DELETE = object()


def row_to(row, values):
    def edit(a):
        a["provenance"][row] = values
    return edit


def float_with_nan(key):
    def fn(v):
        v = v.astype(np.float64)
        v.flat[1] = np.nan
        return v
    return replace(key, fn)


def self_loop(a):
    a["edges"][1, 1] = a["edges"][1, 0]


def edge_twice(a):
    """The first edge again, its ends swapped (with an age, so that lengths agree)."""
    a["edges"] = np.vstack([a["edges"], a["edges"][:1, ::-1]])
    a["edge_ages"] = np.append(a["edge_ages"], 0)


def one_node(a):
    for key in ("weights", "provenance", "errors"):
        a[key] = a[key][:1]
    a["edges"] = np.zeros((0, 2), np.int64)
    a["edge_ages"] = np.zeros(0, np.int64)
    for key in [k for k in a if k.startswith("state_")]:
        del a[key]


CORRUPTIONS = {
    # NaN and inf anywhere
    "weights NaN": (set_item("weights", (3, 5), np.nan), r"'weights' contains NaN or inf \(at index \(3, 5\)\)"),
    "weights inf": (set_item("weights", (0, 0), np.inf), r"'weights' contains NaN or inf"),
    "weights -inf": (set_item("weights", (2, 1), -np.inf), r"'weights' contains NaN or inf"),
    "weights beyond float32": (replace("weights", lambda w: np.where(np.arange(DIM) == 4, 1e39, w.astype(np.float64))),
                               r"'weights' has values too large for float32"),
    "provenance NaN": (set_item("provenance", (1, 0), np.nan), r"'provenance' contains NaN or inf \(at index \(1, 0\)\)"),
    "provenance inf": (set_item("provenance", (4, 2), np.inf), r"'provenance' contains NaN or inf"),
    "errors NaN": (set_item("errors", 2, np.nan), r"'errors' contains NaN or inf \(at index 2\)"),
    "errors inf": (set_item("errors", 0, np.inf), r"'errors' contains NaN or inf"),
    "norms NaN": (set_item("state_sq_norms", 1, np.nan), r"'state_sq_norms' contains NaN or inf"),
    "norms inf": (set_item("state_sq_norms", 0, np.inf), r"'state_sq_norms' contains NaN or inf"),
    "edge ages NaN": (float_with_nan("edge_ages"), r"'edge_ages' contains NaN or inf \(at index 1\)"),
    "edges NaN": (float_with_nan("edges"), r"'edges' contains NaN or inf"),
    # provenance off the simplex
    "provenance negative": (row_to(2, [1.25, -0.25, 0.0]), r"'provenance' row 2 has a negative component"),
    "provenance sums below 1": (row_to(3, [0.5, 0.49, 0.0]), r"'provenance' row 3 sums to 0.99, not 1"),
    "provenance sums above 1": (row_to(0, [0.5, 0.502, 0.0]), r"'provenance' row 0 sums to 1.002, not 1"),
    "provenance all zero": (row_to(1, [0.0, 0.0, 0.0]), r"'provenance' row 1 sums to 0, not 1"),
    # dtype kinds and shapes
    "weights integer": (replace("weights", lambda w: (w * 100).astype(np.int64)),
                        r"'weights' must be a float array of shape \[\*, \*\], got int64"),
    "weights 1-d": (replace("weights", lambda w: w.ravel()), r"'weights' must be a float array of shape \[\*, \*\], got float32 of shape \[\d+\]"),
    "weights 3-d": (replace("weights", lambda w: w.reshape(len(w), 4, 6)), r"'weights' must be a float array"),
    "provenance extra column": (replace("provenance", lambda p: np.hstack([p, np.zeros((len(p), 1), p.dtype)])),
                                r"'provenance' must be a float array of shape \[\d+, 3\]"),
    "provenance missing row": (replace("provenance", lambda p: p[:-1]), r"'provenance' must be a float array of shape"),
    "provenance strings": (replace("provenance", lambda p: p.astype(str)), r"'provenance' must be a float array"),
    "errors 2-d": (replace("errors", lambda e: e[:, None]), r"'errors' must be a float array of shape \[\d+\]"),
    "errors too short": (replace("errors", lambda e: e[:-1]), r"'errors' must be a float array of shape"),
    "edges float": (replace("edges", lambda e: e.astype(np.float64)), r"'edges' must be an integer array of shape \[\*, 2\], got float64"),
    "edges 3 columns": (replace("edges", lambda e: np.hstack([e, e[:, :1]])), r"'edges' must be an integer array of shape \[\*, 2\]"),
    "edge ages float": (replace("edge_ages", lambda e: e.astype(np.float64)),
                        r"'edge_ages' must be an integer array of shape \[\d+\], got float64"),
    "edge ages too short": (replace("edge_ages", lambda e: e[:-1]), r"'edge_ages' must be an integer array of shape"),
    "format version float": (replace("format_version", lambda v: np.array(1.0)), r"'format_version' must be a single integer \(a 0-d array\), got float64"),
    "format version 1-d": (replace("format_version", lambda v: np.array([1])), r"'format_version' must be a single integer"),
    "sources integer": (replace("sources", lambda s: np.arange(len(s))), r"'sources' must be a unicode array"),
    "own 1-d": (replace("own", lambda o: np.array(["robot1"])), r"'own' must be a single unicode"),
    "params 1-d": (replace("params", lambda p: np.array([str(p)])), r"'params' must be a single unicode"),
    "prev winner 1-d": (replace("state_prev_winner", lambda p: np.array([3, 4])), r"'state_prev_winner' must be a single integer"),
    "prev winner float": (replace("state_prev_winner", lambda p: np.array(1.5)), r"'state_prev_winner' must be a single integer"),
    "counters float": (replace("state_counters", lambda c: c.astype(np.float64)), r"'state_counters' must be an integer array of shape \[3\]"),
    "counters too short": (replace("state_counters", lambda c: c[:2]), r"'state_counters' must be an integer array of shape \[3\]"),
    "slots float": (replace("state_slots", lambda s: s.astype(np.float64)), r"'state_slots' must be an integer array"),
    "slots too short": (replace("state_slots", lambda s: s[:-1]), r"'state_slots' must be an integer array of shape"),
    "wins too long": (replace("state_wins", lambda w: np.append(w, 0)), r"'state_wins' must be an integer array of shape"),
    "norms 2-d": (replace("state_sq_norms", lambda n: n[None, :]), r"'state_sq_norms' must be a float array of shape"),
    "norms integer": (replace("state_sq_norms", lambda n: n.astype(np.int64)), r"'state_sq_norms' must be a float array"),
    # values out of range, inconsistent with each other
    "edge beyond the nodes": (replace("edges", lambda e: np.vstack([e, [[0, 999]]])), r"'edges' refers to a node outside 0\.\.\d+ \(edge \d+: \[0, 999\]\)"),
    "edge negative": (set_item("edges", (0, 0), -1), r"'edges' refers to a node outside"),
    "edge self-loop": (self_loop, r"'edges' has a self-loop \(edge 1\)"),
    "edge twice": (edge_twice, r"'edges' has the same edge twice"),
    "edge age beyond max": (set_item("edge_ages", 0, 3), r"'edge_ages' must be in 0\.\.2 \(params max_edge_age\), got 0\.\.3"),
    "edge age negative": (set_item("edge_ages", 1, -1), r"'edge_ages' must be in 0\.\.2"),
    "errors negative": (set_item("errors", 4, -1.0), r"'errors' has a negative error \(at index 4\)"),
    "one node": (one_node, r"a memory has at least 2 nodes, the file has 1"),
    "more nodes than max_nodes": (set_params(max_nodes=5), r"\d+ nodes but params max_nodes is 5"),
    "sources duplicate": (replace("sources", lambda s: np.array(["robot1", "robot1", NOISE_SOURCE])), r"'sources' has duplicate names"),
    "sources without noise": (replace("sources", lambda s: np.array(["robot1", "robot2", "robot3"])), r"'sources' lacks 'noise'"),
    "sources empty name": (replace("sources", lambda s: np.array(["robot1", "", NOISE_SOURCE])), r"'sources' must be non-empty names"),
    "own unknown": (replace("own", lambda o: np.array("robot9")), r"'own' is 'robot9': it must be '' or a robot source"),
    "own noise": (replace("own", lambda o: np.array(NOISE_SOURCE)), r"'own' is 'noise'"),
    "slots descending": (replace("state_slots", lambda s: s[::-1].copy()), r"'state_slots' must be \d+ ascending slots in 0\.\.19"),
    "slot beyond max_nodes": (set_item("state_slots", -1, 20), r"'state_slots' must be \d+ ascending slots"),
    "wins negative": (set_item("state_wins", 0, -3), r"'state_wins' has a negative count \(at index 0\)"),
    "counters negative": (set_item("state_counters", 0, -1), r"'state_counters' \(inputs, skipped, steps\) = \(-1, "),
    "counters steps off": (set_item("state_counters", 2, 7), r"'state_counters' .* are inconsistent"),
    "prev winner beyond": (replace("state_prev_winner", lambda p: np.array(999)), r"'state_prev_winner' is 999: it must be -1 or a node index"),
    "prev winner below -1": (replace("state_prev_winner", lambda p: np.array(-2)), r"'state_prev_winner' is -2"),
    # cached norms that disagree with the weights
    "weights edited, norms kept": (lambda a: a["weights"].__setitem__(0, a["weights"][0] + 0.5),
                                   r"'state_sq_norms' disagree with the weights \(node 0: cached .*remove 'state_sq_norms'"),
    "norms off by 1%": (replace("state_sq_norms", lambda n: n * np.where(np.arange(len(n)) == 3, 1.01, 1.0)),
                        r"'state_sq_norms' disagree with the weights \(node 3"),
    # the parameters document
    "params unknown key": (set_params(lambda_=3), r"'params': GNGParams: unknown key 'lambda_' \(known: max_nodes"),
    "params missing key": (set_params(eps_n=DELETE), r"'params': GNGParams: missing key 'eps_n'"),
    "params string count": (set_params(max_nodes="20"), r"'params': GNGParams: key 'max_nodes' must be an integer, got '20'"),
    "params bool rate": (set_params(eps_b=True), r"'params': GNGParams: key 'eps_b' must be a number, got True"),
    "params out of range": (set_params(eps_b=1.5), r"'params': GNGParams: key 'eps_b' must be in \(0.0, 1.0\]"),
    "params not JSON": (replace("params", lambda p: np.array("{max_nodes: 20")), r"'params' is not valid JSON"),
    "params not an object": (replace("params", lambda p: np.array("[20, 3]")), r"'params': GNGParams: expected a JSON object"),
}


def test_an_unedited_resave_loads(saved, tmp_path):
    """The harness itself (np.load, np.savez) leaves a loadable memory: every refusal
    below is the edit's doing."""
    path = resave(saved, tmp_path / "same.npz", lambda a: None)
    copy = GrowingNeuralGas.load(path, dim=DIM)
    original = GrowingNeuralGas.load(saved, dim=DIM)
    for name in ("weights_", "provenance_", "errors_", "edges_", "edge_ages_"):
        np.testing.assert_array_equal(getattr(copy, name), getattr(original, name))
    assert load_memory_arrays(path)["own"] == "robot1"


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_a_corrupt_memory_file_is_refused_with_one_clear_value_error(saved, tmp_path, case):
    edit, message = CORRUPTIONS[case]
    path = resave(saved, tmp_path / "edited.npz", edit)
    assert_refused(path, message)


def test_provenance_within_the_file_tolerance_loads(saved, tmp_path):
    path = resave(saved, tmp_path / "close.npz", row_to(0, [0.5, 0.5004, 0.0]))
    gng = GrowingNeuralGas.load(path)
    assert abs(float(gng.provenance_[0].sum()) - 1.0004) < 1e-6


def test_edited_weights_load_once_the_cached_norms_are_dropped(saved, tmp_path):
    def edit(a):
        a["weights"][0] += 0.5
        del a["state_sq_norms"]
    gng = GrowingNeuralGas.load(resave(saved, tmp_path / "edited.npz", edit))
    w = gng.weights_[0].astype(np.float64)
    assert 2 * gng._half_sq[gng._slots()[0]] == pytest.approx(float(w @ w), rel=1e-12)


def test_damaged_archives_are_refused_as_not_memory_files(saved, tmp_path):
    data = saved.read_bytes()
    (tmp_path / "truncated.npz").write_bytes(data[: len(data) // 2])
    assert_refused(tmp_path / "truncated.npz", r"not a memory file")
    with np.load(saved, allow_pickle=False) as f:
        arrays = dict(f)
    arrays["errors"] = np.array([None] * len(arrays["errors"]), dtype=object)
    with open(tmp_path / "object.npz", "wb") as f:
        np.savez(f, **arrays)  # numpy pickles an object array; the loader never unpickles
    assert_refused(tmp_path / "object.npz", r"not a memory file \(array 'errors' is unreadable")


# ---------------------------------------------------------------- a failed load harms nothing


def test_partial_fit_after_a_failed_load_is_not_affected(saved, tmp_path):
    bad = resave(saved, tmp_path / "bad.npz", CORRUPTIONS["weights NaN"][0])
    before = bad.read_bytes()
    a, b = learned(300), learned(300)  # twins
    for case in ("weights NaN", "norms off by 1%", "params missing key", "edge twice"):
        path = resave(saved, tmp_path / f"{case}.npz", CORRUPTIONS[case][0])
        with pytest.raises(ValueError):
            GrowingNeuralGas.load(path)
    with pytest.raises(ValueError):
        GrowingNeuralGas.load(bad)
    assert bad.read_bytes() == before  # a load writes nothing
    for x, q in stream(5, 300):
        a.partial_fit(x, q)
        b.partial_fit(x, q)
    for name in ("weights_", "provenance_", "errors_", "edges_", "edge_ages_"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # and a good load right after a failed one continues exactly as the saved memory
    good = GrowingNeuralGas.load(saved)
    original = learned()
    for x, q in stream(6, 200):
        good.partial_fit(x, q)
        original.partial_fit(x, q)
    np.testing.assert_array_equal(good.weights_, original.weights_)
    np.testing.assert_array_equal(good.edges_, original.edges_)


# ---------------------------------------------------------------- deterministic files


def test_equal_memories_give_byte_identical_files(tmp_path, monkeypatch):
    a, b = learned(), learned()
    a.save(tmp_path / "a.npz", own="robot1")
    # Another wall-clock time for the second save: a writer stamping the time (as
    # np.savez does) would give other bytes.
    later = time.localtime(time.time() + 3 * 86400 + 7)
    monkeypatch.setattr(time, "localtime", lambda *args: later)
    b.save(tmp_path / "b.npz", own="robot1")
    a.save(tmp_path / "a_again.npz", own="robot1")
    monkeypatch.undo()
    data = (tmp_path / "a.npz").read_bytes()
    assert (tmp_path / "b.npz").read_bytes() == data
    assert (tmp_path / "a_again.npz").read_bytes() == data
    with zipfile.ZipFile(tmp_path / "a.npz") as zf:
        assert {info.date_time for info in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    # save -> load -> save reproduces the file, byte for byte
    GrowingNeuralGas.load(tmp_path / "a.npz").save(tmp_path / "reloaded.npz", own="robot1")
    assert (tmp_path / "reloaded.npz").read_bytes() == data
    # and another memory gives another file
    learned(seed=1).save(tmp_path / "other.npz", own="robot1")
    assert (tmp_path / "other.npz").read_bytes() != data


def test_saved_scalars_stay_scalars_and_no_temporary_file_is_left(tmp_path):
    gng = learned(100)
    gng.save(tmp_path / "m.npz", own="robot2")
    gng.save(tmp_path / "m.npz", own="robot2")  # over an existing file
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]
    with np.load(tmp_path / "m.npz", allow_pickle=False) as f:
        for key in ("format_version", "own", "params", "state_prev_winner"):
            assert f[key].shape == (), key
        assert GNGParams.from_dict(json.loads(str(f["params"])), strict=True) == PARAMS


def test_draw_memory_writes_through_the_atomic_writer(tmp_path):
    from memory import draw_memory

    gng = learned(100)
    arrays = {"weights": np.tile(gng.weights_, (1, 4)), "provenance": gng.provenance_,
              "sources": gng.sources, "edges": gng.edges_}
    (tmp_path / "m.png").write_bytes(b"old")
    draw_memory(arrays, tmp_path / "m.png", image_shape=(8, 12))
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["m.png"]


# ---------------------------------------------------------------- one definition of each constant


def _constants(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and not isinstance(node.value, bool):
            yield node, node.value
        elif isinstance(node, ast.Tuple) and all(isinstance(e, ast.Constant) for e in node.elts):
            yield node, tuple(e.value for e in node.elts)


def test_the_frame_shape_and_noise_source_are_defined_once_and_no_file_is_written_by_hand():
    root = Path(__file__).resolve().parent.parent
    found = {"noise": [], "frame": []}
    for package in ("common", "sim", "memory", "team"):
        for source in sorted((root / package).rglob("*.py")):
            tree = ast.parse(source.read_text())
            where_file = str(source.relative_to(root))
            for node, value in _constants(tree):
                where = f"{where_file}:{node.lineno}"
                if value == NOISE_SOURCE:
                    found["noise"].append(where)
                if value in (FRAME_SHAPE, FRAME_SHAPE[::-1], FRAME_SHAPE[0] * FRAME_SHAPE[1]):
                    found["frame"].append(where)
            if package == "common":
                continue  # the one atomic writer lives there
            for node in ast.walk(tree):
                if not isinstance(node, ast.Attribute):
                    continue
                owner = node.value.id if isinstance(node.value, ast.Name) else None
                by_hand = {("os", "replace"), ("os", "rename"), ("np", "savez"), ("np", "savez_compressed"),
                           ("cv2", "imwrite"), ("tempfile", "mkstemp"), ("tempfile", "NamedTemporaryFile")}
                assert (owner, node.attr) not in by_hand and (owner != "files" and node.attr in ("write_text", "write_bytes")) is False, \
                    f"{where_file}:{node.lineno}: {owner}.{node.attr} writes a file by hand"
    assert len(found["noise"]) == 1 and found["noise"][0].startswith("memory/params.py"), found
    assert len(found["frame"]) == 1 and found["frame"][0].startswith("common/frames.py"), found
