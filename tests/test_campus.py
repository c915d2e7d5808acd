"""The campus world, the patrols and the cameras (issue: headless campus)."""

import numpy as np

from sim.areas import AREA_SPECS, area_by_name, area_of_robot
from sim.config import ROBOT_AREAS, SimConfig
from sim.textures import check_textures, render_textures


def test_textures_regenerate_byte_for_byte():
    assert check_textures() == [], "assets/ differs from its generator: run python -m sim.textures"
    assert render_textures() == render_textures()


def _nearest_neighbour(train_x, train_y, test_x):
    norms = np.einsum("ij,ij->i", train_x, train_x)
    out = []
    for i in range(0, len(test_x), 500):
        d = norms[None, :] - 2.0 * test_x[i:i + 500] @ train_x.T
        out.append(train_y[np.argmin(d, axis=1)])
    return np.concatenate(out)


def _stack(ds):
    xs, ys, blocks = [], [], []
    for r in ds.robots:
        d = ds.load(r)
        xs.append(d["frames"].reshape(len(d["frames"]), -1).astype(np.float32) / 255.0)
        ys.append(np.full(len(d["frames"]), r))
        blocks.append((d["t"] // 5.0).astype(int) % 2)  # alternate 5-second blocks
    return np.vstack(xs), np.concatenate(ys), np.concatenate(blocks)


def test_areas_told_apart_by_1nn_on_alternate_5s_blocks(dataset_2500):
    x, y, block = _stack(dataset_2500)
    pred = _nearest_neighbour(x[block == 0], y[block == 0], x[block == 1])
    accuracy = float(np.mean(pred == y[block == 1]))
    assert accuracy >= 0.95, accuracy


def test_areas_told_apart_across_seeds(dataset_2500, dataset_other_seed):
    x, y, _ = _stack(dataset_2500)
    x2, y2, _ = _stack(dataset_other_seed)
    accuracy = float(np.mean(_nearest_neighbour(x, y, x2) == y2))
    assert accuracy >= 0.90, accuracy


def test_views_along_each_route_vary(dataset_2500):
    x, y, _ = _stack(dataset_2500)
    means = np.array([x[y == r].mean(axis=0) for r in dataset_2500.robots])
    between = np.mean([np.linalg.norm(means[i] - means[j]) for i in range(5) for j in range(i + 1, 5)])
    for k, r in enumerate(dataset_2500.robots):
        spread = np.linalg.norm(x[y == r] - means[k], axis=1).mean()
        assert spread >= 0.3 * between, (r, spread / between)


def test_other_seed_gives_other_frames(dataset_2500, dataset_other_seed):
    a = dataset_2500.load(4)["frames"][:1000]
    b = dataset_other_seed.load(4)["frames"]
    assert np.mean(a != b) > 0.05  # other parked cars, light and jitter


def test_robots_drive_their_routes():
    """Physics only (no cameras): a loop of every route, driven by the wheels."""
    from sim.patrol import Route
    from sim.simulation import CampusSim

    sim = CampusSim(SimConfig(seed=11, frames=2600), render=())
    poses = {r: [] for r in sim.robot_ids}
    for _ in range(2600):
        for r in sim.robot_ids:
            poses[r].append(sim.pose(r))
        sim.advance()
        assert sim.physics_ok()
    for r in sim.robot_ids:
        p = np.array(poses[r])
        route = Route(sim.campus.route(r))
        ctrl = sim.controllers[r]
        assert ctrl.s >= route.length, f"robot {r} did not complete a loop ({ctrl.s:.1f} of {route.length:.1f} m)"
        steps = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)
        driven = np.sum(steps) * route.length / ctrl.s  # path length per loop
        assert abs(driven - route.length) <= 0.10 * route.length, (r, driven, route.length)
        dist = np.array([route.distance(q[:2]) for q in p])
        assert np.median(dist) < 0.3, (r, np.median(dist))
        x0, x1, y0, y1 = sim.campus.bounds(r)
        assert np.all((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)), f"robot {r} left its area"
        assert sim.upright(r) > 0.99


def test_patrol_is_driven_not_teleported():
    """Wheels turning is what moves a robot: with zero wheel commands it stays put."""
    from sim.simulation import CampusSim

    sim = CampusSim(SimConfig(seed=0, robots=(1,)), render=())
    start = sim.pose(1)
    for rid in sim.robot_ids:
        sim.controllers[rid].command = lambda *a, **k: (0.0, 0.0)
    for _ in range(20):
        sim.advance()
    assert np.linalg.norm(sim.pose(1)[:2] - start[:2]) < 0.01


def test_frames_are_preprocessed_grey_80x60():
    from sim.simulation import CampusSim, preprocess

    sim = CampusSim(SimConfig(seed=0, robots=(3,)))
    frame = sim.capture()[0]
    assert frame.rgb.shape == (240, 320, 3) and frame.rgb.dtype == np.uint8
    grey = preprocess(frame.rgb)
    assert grey.shape == (60, 80) and grey.dtype == np.uint8
    assert grey.std() > 10  # a real picture, not a blank buffer
    sim.close()


def test_robot_areas_are_the_papers():
    papers = {1: "corridor_a", 2: "corridor_b", 3: "passageway", 4: "car_park", 5: "road"}
    assert {spec.robot: spec.name for spec in AREA_SPECS} == papers
    assert ROBOT_AREAS == papers  # the derived mapping other packages use
    for robot, name in papers.items():
        assert area_of_robot(robot) is area_by_name(name)


def test_every_area_spec_has_its_area_class_and_its_own_render_group():
    from sim.areas import HIDDEN_GROUP
    from sim.world import AREA_CLASSES

    assert set(AREA_CLASSES) == {spec.name for spec in AREA_SPECS}
    assert all(AREA_CLASSES[spec.name].name == spec.name for spec in AREA_SPECS)
    groups = [spec.group for spec in AREA_SPECS]
    assert len(set(groups)) == len(groups) and HIDDEN_GROUP not in groups


def test_each_camera_draws_only_its_own_area_and_robot():
    """The render group of every geom comes from its area's spec (culling: DESIGN.md)."""
    from sim.world import Campus

    campus = Campus(SimConfig(seed=0), np.random.default_rng(0))
    for spec in AREA_SPECS:
        for part in (campus.areas[spec.name].mjcf_model, campus.robots[spec.robot].mjcf_model):
            assert {g.group for g in part.find_all("geom")} == {spec.group}
        np.testing.assert_array_equal(campus.to_world(spec.name, [[0.0, 0.0]])[0], spec.origin)


def test_reading_a_dataset_loads_neither_the_importer_nor_the_export_and_sim_exports_every_name():
    import subprocess
    import sys

    import sim

    code = ("import sys, sim.dataset, team.experiments.sweep; "
            "bad = [m for m in ('sim.importer', 'sim.export', 'sim.rosbag', 'mujoco') if m in sys.modules]; "
            "import team.commands.net; bad += [m for m in ('sim.importer', 'sim.rosbag') if m in sys.modules]; "
            "assert not bad, bad")
    from conftest import ROOT

    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert dir(sim) == sorted(sim.__all__)
    for name in sim.__all__:  # each exported name is there, a sim module's own
        value = getattr(sim, name)
        assert getattr(value, "__module__", "sim.").startswith("sim."), name
    from sim import SimConfig, open_dataset  # noqa: F401  (a from-import of a lazy name)


def test_config_validation_does_not_load_the_simulator():
    import subprocess
    import sys

    code = ("import sys; from sim.config import SimConfig; SimConfig(robots=(1, 4)).validate(); "
            "bad = [m for m in ('mujoco', 'dm_control') if m in sys.modules]; assert not bad, bad")
    from conftest import ROOT

    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
