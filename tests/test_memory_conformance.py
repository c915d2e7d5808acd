"""One conformance suite that every memory model passes (as scikit-learn's check_estimator).

Each model of ``MODELS`` (a spec ``NAME[:key=value,...]``; a new model is one line there) is
run through the same checks, on a small synthetic stream and on a recorded one (the
session's small dataset, 4800 grey pixels): provenance rows on the simplex, share % from
provenance, clusters and keyframes, ``match`` equal to a brute-force nearest node on centred
and offset data, save then load equal (and learning on identically), the same seed the same
memory, the protocol's members, the spec's round trip.
"""

from __future__ import annotations

import numpy as np
import pytest

from memory import Memory, MemorySpec, load_memory, make_memory, parse_memory_spec
from team.team import Robot

MODELS = [
    "gng",
    "gng:max_nodes=20,insert_every=2",
    "gng-u",
    "gng-u:max_nodes=20,insert_every=3,utility_k=2.0",
    "frames",
    "frames:max_nodes=12,rule=reservoir",
    "kcenter:max_nodes=15",
    "split:own=10,team=8",
    "split:own=6,team=6,model=kcenter",
    "split:own=6,team=5,model=frames,rule=reservoir",
    "split:own=12,team=6,model=gng-u",
]
SOURCES = ("robot1", "robot2", "robot3", "noise")


def synthetic(n: int = 400, dim: int = 24, offset: float = 0.0, seed: int = 3):
    """Inputs around a few centres (centred at 0, or offset), with mixed provenance: own
    frames, teammates' keyframes and blends, as a robot's memory gets them."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
    centres = rng.random((6, dim)) + offset
    X = np.array([centres[rng.integers(6)] + rng.normal(0, 0.05, dim) for _ in range(n)], dtype=np.float32)
    prov = []
    for t in range(n):
        kind = t % 4
        prov.append("robot1" if kind < 2 else ("robot2" if kind == 2 else tuple(rng.dirichlet([1, 1, 1, 0.2]))))
    return X, prov


@pytest.fixture(scope="module")
def recorded(small_dataset):
    """A recorded stream: robots 1-3's frames of the small dataset, interleaved with
    robot 2's and 3's as keyframes, 4800-d in [0, 1]."""
    from sim.simulation import to_float

    frames = {r: to_float(small_dataset.load(r)["frames"][:120]) for r in (1, 2, 3)}
    X, prov = [], []
    for t in range(120):
        X.append(frames[1][t])
        prov.append("robot1")
        if t % 5 == 4:
            X.append(frames[2 + (t // 5) % 2][t])
            prov.append((0.1, 0.9, 0.0, 0.0) if (t // 5) % 2 == 0 else "robot3")
    return np.array(X, dtype=np.float32), prov


def learned(spec_text: str, X, prov, seed: int = 7):
    memory = make_memory(parse_memory_spec(spec_text), X.shape[1], SOURCES, random_state=seed, own="robot1")
    for x, q in zip(X, prov):
        memory.partial_fit(x, q)
    return memory


def stream(kind, recorded_stream):
    return synthetic() if kind == "synthetic" else recorded_stream


@pytest.fixture(params=["synthetic", "recorded"])
def data(request, recorded):
    return stream(request.param, recorded)


@pytest.mark.parametrize("spec", MODELS)
def test_fulfils_the_protocol_and_its_spec_round_trips(spec):
    X, prov = synthetic(60)
    m = learned(spec, X, prov)
    assert isinstance(m, Memory)
    assert m.spec() == parse_memory_spec(spec)
    assert parse_memory_spec(m.spec().text()) == m.spec()
    assert MemorySpec(m.spec().model, m.params) == m.spec()
    assert m.nbytes_held() >= m.weights_.nbytes + m.provenance_.nbytes > 0
    assert 2 <= m.n_nodes_ <= m.spec().budget()
    assert m.weights_.shape == (m.n_nodes_, X.shape[1]) and m.weights_.dtype == np.float32


@pytest.mark.parametrize("spec", MODELS)
def test_provenance_rows_are_on_the_simplex_and_share_comes_from_provenance(spec, data):
    X, prov = data
    m = learned(spec, X, prov)
    p = m.provenance_
    assert p.shape == (m.n_nodes_, len(SOURCES)) and p.dtype == np.float32
    assert p.min() >= 0.0
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-5)
    dominant = m.dominant_source()
    np.testing.assert_array_equal(dominant, np.argmax(p, axis=1))
    # The robot's share measures are the memory's provenance, counted.
    robot = Robot(1, SOURCES, parse_memory_spec(spec), np.random.default_rng(0), np.random.default_rng(0),
                  dim=X.shape[1])
    robot.memory = m
    x, z = robot.share()
    assert z == m.n_nodes_ and x == int(np.sum(dominant != SOURCES.index("robot1")))
    shares = robot.shares()
    assert shares["share_percent"] == pytest.approx(100.0 * x / z)
    assert shares["noise_nodes"] == int(np.sum(dominant == SOURCES.index("noise")))


@pytest.mark.parametrize("spec", MODELS)
def test_clusters_cover_every_node_once_and_keyframes_are_their_means(spec, data):
    X, prov = data
    m = learned(spec, X, prov)
    clusters = m.clusters()
    assert clusters, "a memory has at least one cluster to share"
    flat = np.concatenate(clusters)
    assert sorted(flat.tolist()) == list(range(m.n_nodes_))
    assert [int(c[0]) for c in clusters] == sorted(int(c[0]) for c in clusters)
    W, P = m.weights_, m.provenance_
    for c, members in enumerate(clusters):
        assert list(members) == sorted(members)
        vector, prov_k = m.keyframe(c)
        assert vector.dtype == np.float32 and vector.shape == (X.shape[1],)
        np.testing.assert_allclose(vector, W[members].mean(axis=0, dtype=np.float64), rtol=1e-6, atol=1e-6)
        expected = P[members].mean(axis=0, dtype=np.float64)
        np.testing.assert_allclose(prov_k, expected / expected.sum(), atol=1e-6)
        assert prov_k.min() >= 0 and abs(float(prov_k.sum()) - 1.0) < 1e-5
    edges = m.edges_
    assert edges.shape[1] == 2 and (len(edges) == 0 or edges.max() < m.n_nodes_)
    with pytest.raises(IndexError):
        m.keyframe(len(clusters))


def brute_force(X, W):
    d = ((X.astype(np.float64)[:, None, :] - W.astype(np.float64)[None, :, :]) ** 2).sum(axis=2)
    return np.argmin(d, axis=1), d.min(axis=1)  # argmin: ties to the lowest index


@pytest.mark.parametrize("spec", MODELS)
@pytest.mark.parametrize("offset", [0.0, 100.0, 1e4])
def test_match_is_the_brute_force_nearest_node_on_centred_and_offset_data(spec, offset):
    X, prov = synthetic(300, dim=10, offset=offset)
    m = learned(spec, X, prov)
    queries, _ = synthetic(200, dim=10, offset=offset, seed=11)
    index, d2 = m.match(queries)
    best, dist = brute_force(queries, m.weights_)
    np.testing.assert_array_equal(index, best)
    np.testing.assert_allclose(d2, dist, rtol=1e-6, atol=1e-12)
    np.testing.assert_array_equal(m.match(queries[3])[0], best[3:4])


@pytest.mark.parametrize("spec", MODELS)
@pytest.mark.parametrize("offset", [0.0, 1e4])
def test_query_vectors_checked_once_match_bit_for_bit_as_the_array(spec, offset):
    from memory import QueryVectors

    X, prov = synthetic(300, dim=10, offset=offset)
    m = learned(spec, X, prov)
    queries, _ = synthetic(200, dim=10, offset=offset, seed=11)
    for q in (queries.astype(np.float32), queries):
        index, d2 = m.match(QueryVectors.of(q, 10))
        want_index, want_d2 = m.match(q)
        np.testing.assert_array_equal(index, want_index)
        assert d2.tobytes() == want_d2.tobytes()   # the same bits, not only close
    with pytest.raises(ValueError, match="shape"):
        m.match(QueryVectors.of(np.zeros((3, 5)), 5))
    with pytest.raises(ValueError, match="NaN or inf"):
        QueryVectors.of(np.full((2, 10), np.inf), 10)


@pytest.mark.parametrize("spec", MODELS)
def test_match_is_exact_for_near_ties_far_from_the_origin(spec):
    # Two stored vectors almost equidistant from each query, at a large common offset: the
    # fast form |w|^2 - 2 w.x cancels (1e8-sized terms for differences of 1e-2) and may pick
    # either; the memory's match picks the truly nearest, as the brute force does.
    X, prov = synthetic(300, dim=10, offset=1e4)
    m = learned(spec, X, prov)
    W = m.weights_.astype(np.float64)
    rng = np.random.default_rng(5)
    a, b = 0, 1
    mid = (W[a] + W[b]) / 2
    queries = (mid + rng.normal(0, 1e-3, (100, 10))).astype(np.float64)
    index, _ = m.match(queries)
    best, _ = brute_force(queries, W)
    np.testing.assert_array_equal(index, best)


@pytest.mark.parametrize("spec", MODELS)
def test_save_then_load_gives_the_same_memory_and_the_same_further_learning(spec, data, tmp_path):
    X, prov = data
    half = len(X) // 2
    m = learned(spec, X[:half], prov[:half])
    m.save(tmp_path / "m.npz", own="robot1")
    again = load_memory(tmp_path / "m.npz", dim=X.shape[1])
    assert type(again) is type(m) and again.spec() == m.spec()
    for name in ("weights_", "provenance_", "edges_"):
        np.testing.assert_array_equal(getattr(again, name), getattr(m, name), err_msg=name)
    assert [c.tolist() for c in again.clusters()] == [c.tolist() for c in m.clusters()]
    for x, q in zip(X[half:], prov[half:]):
        m.partial_fit(x, q)
        again.partial_fit(x, q)
    for name in ("weights_", "provenance_", "edges_"):
        np.testing.assert_array_equal(getattr(again, name), getattr(m, name), err_msg=name)
    m.save(tmp_path / "a.npz", own="robot1")
    again.save(tmp_path / "b.npz", own="robot1")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


@pytest.mark.parametrize("spec", MODELS)
def test_the_same_seed_gives_the_same_memory_and_another_seed_another_start(spec, data):
    X, prov = data
    a, b = learned(spec, X, prov, seed=3), learned(spec, X, prov, seed=3)
    np.testing.assert_array_equal(a.weights_, b.weights_)
    np.testing.assert_array_equal(a.provenance_, b.provenance_)
    np.testing.assert_array_equal(a.edges_, b.edges_)
    fresh = [make_memory(parse_memory_spec(spec), X.shape[1], SOURCES, random_state=s, own="robot1").weights_
             for s in (3, 4)]
    assert not np.array_equal(fresh[0], fresh[1])  # the start: two noise vectors per memory (or part), drawn


@pytest.mark.parametrize("spec", MODELS)
def test_bad_input_is_refused_with_value_error(spec):
    X, prov = synthetic(30)
    m = learned(spec, X, prov)
    for x, q, words in [(X[0][:5], "robot1", "shape"), (np.full(24, np.nan), "robot1", "NaN"),
                        (X[0], "robot9", "unknown source"), (X[0], (0.5, 0.6, 0.0, 0.0), "sums to"),
                        (X[0], (-0.5, 1.5, 0.0, 0.0), "negative")]:
        with pytest.raises(ValueError, match=words):
            m.partial_fit(x, q)
    with pytest.raises(ValueError, match="shape"):
        m.match(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="NaN or inf"):
        m.match(np.full((2, 24), np.inf))
