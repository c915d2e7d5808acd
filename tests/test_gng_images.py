"""The GNG memory on 80x60 image streams (4800-d) with the paper's parameters, and the
memory figure."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from memory import FRAME_SHAPE, GNGParams, GrowingNeuralGas, draw_memory, load_memory_arrays
from memory.figures import layout_memory, source_color_map

H, W = FRAME_SHAPE
assert (H, W) == (60, 80)  # the design's 80x60 grey frames
DIM = H * W
ROBOTS = ("robot1", "robot2", "robot3")
SOURCES = ROBOTS + ("noise",)


def camera(seed: int, n: int, sigma: float = 0.01, brightness: float = 0.5) -> np.ndarray:
    """float32 [n, 4800]: a robot's camera panning along a smooth panorama of its own
    area (each seed another area; values around ``brightness``), with a little sensor
    noise."""
    scene_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    coarse = brightness - 0.25 + 0.5 * scene_rng.random((7, 41))
    pano = cv2.resize(coarse, (5 * W, H), interpolation=cv2.INTER_CUBIC)
    frames = np.empty((n, DIM), dtype=np.float32)
    for t in range(n):
        cols = (np.arange(W) + t) % pano.shape[1]
        frame = pano[:, cols] + noise_rng.normal(0, sigma, (H, W))
        frames[t] = np.clip(frame, 0, 1).ravel()
    return frames


def dominant_names(gng: GrowingNeuralGas) -> np.ndarray:
    return np.array(gng.sources)[gng.dominant_source()]


def test_memory_fed_only_its_own_frames_holds_nothing_from_another_robot():
    gng = GrowingNeuralGas(DIM, SOURCES, GNGParams(), random_state=0)
    for x in camera(1, 1500):
        gng.partial_fit(x, "robot1")
    names = dominant_names(gng)
    assert gng.n_nodes_ >= 45
    assert set(names) <= {"robot1", "noise"}
    # A start node can linger as the parent of a node inserted early on, but the
    # memory is its own camera's.
    assert np.sum(names == "noise") <= 2
    assert np.sum(names == "robot1") >= gng.n_nodes_ - 2


def test_stream_alternating_two_sources_holds_nodes_of_both():
    # Two areas that look different (a bright one, a dark one), frames interleaved.
    a, b = camera(1, 1500, brightness=0.65), camera(2, 1500, brightness=0.35)
    gng = GrowingNeuralGas(DIM, SOURCES, GNGParams(), random_state=0)
    for t in range(1500):
        gng.partial_fit(a[t], "robot1")
        gng.partial_fit(b[t], "robot2")
    names = dominant_names(gng)
    assert np.sum(names == "robot1") >= 10 and np.sum(names == "robot2") >= 10
    # The nodes nearest each camera's latest frames came from that camera.
    for frames, source in ((a[-20:], "robot1"), (b[-20:], "robot2")):
        assert np.all(names[gng.predict(frames)] == source)


def prototypes() -> list[np.ndarray]:
    yy, xx = np.mgrid[0:H, 0:W]
    stripes = 0.5 + 0.4 * np.sin(2 * np.pi * xx / 26.7)
    bands = 0.5 + 0.4 * np.sin(2 * np.pi * yy / 20.0)
    checks = ((xx // 10 + yy // 10) % 2) * 0.8 + 0.1
    return [p.ravel().astype(np.float32) for p in (stripes, bands, checks)]


def test_three_image_prototypes_shown_in_turn_give_three_clusters_with_their_keyframes():
    protos = prototypes()
    separation = min(float(np.sum((a - b) ** 2)) for i, a in enumerate(protos)
                     for b in protos[i + 1:])
    rng = np.random.default_rng(np.random.SeedSequence(3).spawn(1)[0])
    gng = GrowingNeuralGas(DIM, SOURCES, GNGParams(), random_state=0)
    recent = []
    for t in range(3000):
        k = t % 3
        x = np.clip(protos[k] + rng.normal(0, 0.02, DIM), 0, 1)
        gng.partial_fit(x, ROBOTS[k])
        if t >= 2700:
            recent.append(x)
    clusters = gng.clusters()
    node_cluster = np.empty(gng.n_nodes_, dtype=int)
    for c, members in enumerate(clusters):
        node_cluster[members] = c
    # The clusters the inputs fall in: exactly three, one per prototype. (Nodes made
    # from the first few inputs, blends of the start noise and of prototypes, never
    # win again; Algorithm 1 ages only the winner's edges, so they keep each other
    # alive as clusters of their own, which no input falls in.)
    active = sorted(set(node_cluster[gng.predict(np.array(recent))].tolist()))
    assert len(active) == 3
    matched = set()
    for c in active:
        vector, provenance = gng.keyframe(c)
        distances = [float(np.sum((vector - p) ** 2)) for p in protos]
        k = int(np.argmin(distances))
        assert distances[k] < 0.01 * separation
        assert provenance[k] >= 0.99  # names the source that showed the prototype
        matched.add(k)
    assert matched == {0, 1, 2}


def test_provenance_stays_on_the_simplex_at_4800_dimensions():
    # Frames of two robots and keyframes of the memory itself fed back, as in sharing.
    a, b = camera(1, 1500), camera(2, 1500)
    gng = GrowingNeuralGas(DIM, SOURCES, GNGParams(), random_state=0)
    for t in range(3000):
        if t % 5 == 4:
            clusters = gng.clusters()
            vector, provenance = gng.keyframe(t % len(clusters))
            gng.partial_fit(vector, provenance)
        else:
            gng.partial_fit(a[t // 2] if t % 2 else b[t // 2], "robot1" if t % 2 else "robot2")
        if t % 100 == 99:
            p = gng.provenance_
            assert p.min() >= 0 and np.abs(p.sum(axis=1) - 1).max() <= 1e-5, t


def test_save_then_load_gives_identical_further_learning_at_4800_dimensions(tmp_path):
    frames = camera(1, 800)
    gng = GrowingNeuralGas(DIM, SOURCES, GNGParams(), random_state=0)
    for x in frames[:500]:
        gng.partial_fit(x, "robot1")
    gng.save(tmp_path / "robot1_memory.npz", own="robot1")
    copy = GrowingNeuralGas.load(tmp_path / "robot1_memory.npz", dim=DIM)
    assert load_memory_arrays(tmp_path / "robot1_memory.npz")["own"] == "robot1"
    for t, x in enumerate(frames[500:]):
        q = "robot1" if t % 4 else [0.2, 0.3, 0.5, 0.0]
        gng.partial_fit(x, q)
        copy.partial_fit(x, q)
    for name in ("weights_", "provenance_", "errors_", "edges_", "edge_ages_"):
        np.testing.assert_array_equal(getattr(gng, name), getattr(copy, name))


def test_cached_norms_track_the_weights():
    # The winner search relies on cached |w|^2 / 2 updated without passes over rows.
    gng = GrowingNeuralGas(DIM, SOURCES, GNGParams(), random_state=0)
    for t, x in enumerate(camera(4, 3000)):
        gng.partial_fit(x, "robot2")
    w = gng.weights_.astype(np.float64)
    cached = 2 * gng._half_sq[gng._slots()]
    np.testing.assert_allclose(cached, np.einsum("ij,ij->i", w, w), rtol=1e-5)


def test_black_pixels_do_not_decay_into_denormal_floats():
    # A pixel that is 0 in every frame a node wins shrinks by (1 - eps_b) per win;
    # float32 denormals would make every later step some 30 times slower.
    frames = camera(5, 400)
    frames[:, : DIM // 2] = 0.0
    gng = GrowingNeuralGas(DIM, SOURCES, GNGParams(), random_state=0)
    for x in frames:
        gng.partial_fit(x, "robot1")
    w = np.abs(gng.weights_)
    assert not np.any((w > 0) & (w < np.finfo(np.float32).tiny))


# ---------------------------------------------------------------- the figure


@pytest.fixture(scope="module")
def two_robot_memory():
    a, b = camera(1, 600, brightness=0.65), camera(2, 600, brightness=0.35)
    gng = GrowingNeuralGas(DIM, SOURCES, GNGParams(), random_state=0)
    for t in range(600):
        gng.partial_fit(a[t], "robot1")
        gng.partial_fit(b[t], "robot2")
    return gng


def test_draw_memory_writes_a_png_that_grows_with_the_node_count(tmp_path, two_robot_memory):
    small = GrowingNeuralGas(DIM, SOURCES, GNGParams(max_nodes=8), random_state=0)
    for x in camera(1, 100):
        small.partial_fit(x, "robot1")
    sizes = []
    for name, gng in (("small.png", small), ("large.png", two_robot_memory)):
        info = draw_memory(gng, tmp_path / name, own="robot1", title=name)
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
        image = cv2.imread(str(tmp_path / name))
        assert (image.shape[1], image.shape[0]) == info["size_px"]
        sizes.append(image.shape[0] * image.shape[1])
    assert small.n_nodes_ < two_robot_memory.n_nodes_ and sizes[0] < sizes[1]


def test_node_frames_take_the_colour_of_the_dominant_source(tmp_path, two_robot_memory):
    gng = two_robot_memory
    info = draw_memory(gng, tmp_path / "memory.png")
    image = cv2.imread(str(tmp_path / "memory.png"))[:, :, ::-1] / 255.0  # RGB
    palette = source_color_map(gng.sources)
    dominant = gng.dominant_source()
    assert {0, 1} <= set(dominant.tolist())  # both robots have nodes to check
    for i, (x0, y0, x1, y1) in enumerate(info["node_frames_px"]):
        expected = np.array(palette[gng.sources[dominant[i]]])
        left = image[int(round((y0 + y1) / 2)), int(round(x0))]
        top = image[int(round(y0)), int(round((x0 + x1) / 2))]
        np.testing.assert_allclose(left, expected, atol=0.1, err_msg=f"node {i}")
        np.testing.assert_allclose(top, expected, atol=0.1, err_msg=f"node {i}")


def test_draw_memory_accepts_the_arrays_of_a_memory_file(tmp_path, two_robot_memory):
    two_robot_memory.save(tmp_path / "m.npz", own="robot2")
    from_file = draw_memory(load_memory_arrays(tmp_path / "m.npz"), tmp_path / "file.png")
    direct = draw_memory(two_robot_memory, tmp_path / "direct.png", own="robot2")
    assert from_file["size_px"] == direct["size_px"]
    np.testing.assert_array_equal(from_file["node_frames_px"], direct["node_frames_px"])
    with np.load(tmp_path / "m.npz", allow_pickle=False) as raw:
        draw_memory(raw, tmp_path / "raw.png")
    with pytest.raises(ValueError, match="image_shape"):
        draw_memory(two_robot_memory, tmp_path / "bad.png", image_shape=(10, 10))
    assert not (tmp_path / "bad.png").exists()


def test_draw_memory_takes_its_default_image_shape_from_frame_shape():
    import inspect

    assert inspect.signature(draw_memory).parameters["image_shape"].default == FRAME_SHAPE


def test_draw_memory_refuses_a_corrupt_memory_file_through_the_loader(tmp_path, two_robot_memory):
    from memory import MemoryFileError

    two_robot_memory.save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as f:
        arrays = dict(f)
    arrays["weights"][0, 0] = np.nan
    with open(tmp_path / "nan.npz", "wb") as f:
        np.savez(f, **arrays)
    with pytest.raises(MemoryFileError, match=r"nan\.npz: 'weights' contains NaN or inf"):
        draw_memory(load_memory_arrays(tmp_path / "nan.npz"), tmp_path / "nan.png")
    assert not (tmp_path / "nan.png").exists()


def test_layout_puts_each_cluster_in_its_own_region_without_overlap():
    edges = np.array([[0, 1], [1, 2], [3, 4], [5, 6], [6, 7], [7, 5]])
    lay = layout_memory(9, edges)
    centers, boxes = lay["centers"], lay["boxes"]
    assert [c.tolist() for c in lay["clusters"]] == [[0, 1, 2], [3, 4], [5, 6, 7], [8]]
    for k, members in enumerate(lay["clusters"]):
        x0, y0, x1, y1 = boxes[k]
        inside = (centers[members, 0] > x0) & (centers[members, 0] < x1) & \
                 (centers[members, 1] > y0) & (centers[members, 1] < y1)
        assert inside.all()
    d = np.hypot(*(centers[:, None, :] - centers[None, :, :]).transpose(2, 0, 1))
    assert d[~np.eye(9, dtype=bool)].min() >= 0.8 - 1e-9  # one cell apart at least
    np.testing.assert_array_equal(layout_memory(9, edges)["centers"], centers)


def test_source_colours_noise_grey_robots_distinct():
    colors = source_color_map(SOURCES)
    assert colors["noise"] == (0.6, 0.6, 0.6)
    assert len({colors[r] for r in ROBOTS}) == 3
    assert source_color_map(SOURCES, {"robot1": "black"})["robot1"] == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="robot9"):
        source_color_map(SOURCES, {"robot9": "red"})
