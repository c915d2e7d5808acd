"""A campus of N areas (issue 13): the plan of N = 12, culling beyond MuJoCo's six geom
groups, `dataset --areas 7` and a team on it (the blind robot is 8), and bad --areas and
--team ranges."""

import itertools
import math

import numpy as np
import pytest

from conftest import place_robot, run_cli
from sim.areas import BLOCK_SIZE, HIDDEN_GROUP, area_of_robot, area_specs
from sim.campus import boundary_distance, campus_block, connected, inside, overlap_area, plan

N = 12


def test_a_campus_of_12_areas_is_one_connected_plan():
    p = plan(N)
    specs = area_specs(N)
    names = [s.name for s in specs]
    assert names[:5] == ["corridor_a", "corridor_b", "passageway", "car_park", "road"]
    assert names[5:7] == ["corridor_a_2", "corridor_b_2"] and names[-1] == "corridor_b_3"
    assert [s.robot for s in specs] == list(range(1, N + 1))
    assert set(p.polygons) == set(names)
    assert connected(names, p.adjacent)
    assert not connected(names, [pair for pair in p.adjacent if "corridor_b_2" not in pair])  # the door joins blocks
    assert {frozenset(pair) for pair in p.adjacent} == {frozenset((o.a, o.b)) for o in p.openings}
    for o in p.openings:  # each opening lies on both neighbours' boundaries
        for name in (o.a, o.b):
            for point in o.segment:
                assert boundary_distance(p.polygons[name], point) < 1e-9, (o, name, point)
    between = [o for o in p.openings if {o.a, o.b} == {"car_park", "corridor_b_2"}]
    assert len(between) == 1 and between[0].kind == "door"
    for (n1, p1), (n2, p2) in itertools.combinations(p.polygons.items(), 2):
        assert overlap_area(p1, p2) == 0.0, (n1, n2)
    for b1, b2 in itertools.combinations(p.buildings, 2):
        assert overlap_area(b1.polygon, b2.polygon) == 0.0, (b1.name, b2.name)
    from sim.world import patrol_route

    for spec in specs:  # each robot's route inside its own area, in no other
        route = patrol_route(spec.robot)
        assert np.all(inside(p.polygons[spec.name], route)), spec.name
        for other, poly in p.polygons.items():
            if other != spec.name:
                assert not np.any(inside(poly, route)), (spec.name, other)
    # Block 3 is block 1 moved twice by the block step: translated copies.
    offset = np.asarray(p.polygons["road_2"][0]) - np.asarray(p.polygons["road"][0])
    assert np.allclose(np.asarray(p.polygons["corridor_a_3"]) - np.asarray(p.polygons["corridor_a"]), 2 * offset)


def test_the_manifest_campus_block_of_n_areas_validates_and_names_its_size():
    from common.errors import SchemaError
    from sim.dataset import DatasetError, validate_campus

    block = campus_block(N)
    validate_campus(block, N)
    assert campus_block(5) == campus_block() and campus_block(7) != campus_block()
    with pytest.raises(DatasetError, match="another layout"):
        validate_campus(campus_block(7), N)  # a plan of another size is another layout
    with pytest.raises(SchemaError, match="'road_3' is not an area of the campus"):
        validate_campus({**block, "adjacent": [*block["adjacent"], ["road", "road_3"]]}, N)


def test_culled_renders_equal_drawing_every_area_on_a_12_area_campus():
    """More areas than MuJoCo's six geom groups: each camera's geoms are written into
    model.geom_group before its scene is made. For cameras of every kind, in the first
    and later blocks, at 2 places on their routes facing along them and to either side,
    the culled picture is the picture of every geom, pixel for pixel; and culling draws
    a small part of the campus (the corridors their own area only)."""
    import mujoco

    from sim.config import SimConfig
    from sim.patrol import Route
    from sim.simulation import CampusSim

    cameras = (3, 4, 5, 7, 9, 10)  # passageway, car park, road, corridor_b_2 (the door), car_park_2, road_2
    sim = CampusSim(SimConfig(seed=1, areas=N, robots=cameras, frames=1, camera=SimConfig().camera))
    every = mujoco.MjvOption()
    every.geomgroup[:] = 1
    every.geomgroup[HIDDEN_GROUP] = 0
    drawn_share = {}
    try:
        assert sim.model.ngeom > 600
        for rid in cameras:
            drawn_share[rid] = float(np.mean(sim.draw_groups[rid] == 0))
            route = Route(sim.campus.route(rid))
            for k in range(2):
                s = route.length * (k + 0.3) / 2
                p, q = route.point_at(s), route.point_at(s + 0.5)
                for turn in (0.0, math.pi / 2, -math.pi / 2):
                    place_robot(sim, rid, p[0], p[1], math.atan2(q[1] - p[1], q[0] - p[0]) + turn)
                    culled = sim.capture()[cameras.index(rid)].rgb
                    sim.renderer.update_scene(sim.data, camera=f"robot{rid}/eye", scene_option=every)
                    everything = sim.renderer.render().copy()
                    assert np.array_equal(culled, everything), (rid, k, turn, np.mean(np.any(culled != everything, 2)))
        groups = np.array(sim.model.geom_group)
    finally:
        sim.close()
    assert np.array_equal(groups, sim._groups)  # put back after every scene
    assert drawn_share[7] < 0.08, drawn_share   # a corridor: itself
    assert drawn_share[3] < drawn_share[4] < 0.8, drawn_share


def test_a_camera_outside_draws_the_next_blocks_exterior_in_range():
    """The road of block 1 draws block 2's shells (over the hedge: its building_1 with the
    door), and none of block 2's corridors; a corridor draws no other block."""
    import mujoco

    from sim.config import SimConfig
    from sim.simulation import camera_geoms, geom_owners
    from sim.world import Campus

    config = SimConfig(seed=0, areas=N, robots=(5,), frames=1)
    campus = Campus(config, np.random.default_rng(0))
    model = campus.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    owners = geom_owners(model)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(model.ngeom)]
    road = camera_geoms(model, data, owners, 5, campus.route(5))
    drawn = {names[g] for g in np.flatnonzero(road)}
    assert "shells_2/door_car_park" in drawn and "robot9/body" in drawn and "road_2/floor" in drawn
    assert not any(n.startswith(("corridor_a", "corridor_b", "passageway/")) for n in drawn)
    corridor = camera_geoms(model, data, owners, 7, campus.route(7))
    assert {names[g].split("/")[0] for g in np.flatnonzero(corridor)} == {"corridor_b_2", "robot7"}
    from sim.simulation import in_view  # and, tick by tick, what lies in the camera's view

    view = in_view(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "robot5/eye"), 4 / 3)
    ahead = {names[g] for g in np.flatnonzero(road & view)}
    assert 0 < len(ahead) < 0.7 * len(drawn) and "road/hedge_far" in ahead  # it starts facing east
    assert "road/gatehouse" not in ahead and "road/gatehouse" in drawn      # behind it, at the west end


@pytest.fixture(scope="module")
def dataset_7(tmp_path_factory):
    out = tmp_path_factory.mktemp("areas") / "d7"
    res = run_cli("dataset", "--out", out, "--areas", "7", "--frames", "8", "--size", "160x120", "--seed", "4",
                  "--jobs", "2", "--quiet", timeout=300)
    assert res.returncode == 0, res.stderr
    from sim.dataset import open_dataset

    return open_dataset(out)


def test_dataset_of_7_areas_is_deterministic_by_seed_and_split(dataset_7, tmp_path):
    from sim.dataset import generate, sha256_file

    ds = dataset_7
    assert ds.robots == list(range(1, 8)) and ds.config.areas == 7
    assert [e["area"] for e in ds.manifest["robots"]][5:] == ["corridor_a_2", "corridor_b_2"]
    assert ds.manifest["campus"] == campus_block(7)
    again = tmp_path / "again"
    again.mkdir()
    generate(ds.config, again, jobs=1, previews=False, progress=False)  # one process against two
    for r in ds.robots:
        assert sha256_file(again / f"robot{r}.npz") == ds.manifest["robots"][r - 1]["sha256"], r
    frames = {r: ds.load(r)["frames"] for r in ds.robots}
    assert not np.array_equal(frames[1], frames[6])  # corridor_a_2 is a varied copy, not the same pictures
    assert len({int(f.mean()) for f in frames.values()}) > 2


def test_learn_on_7_areas_with_the_blind_robot_8(dataset_7, tmp_path, capsys):
    import json

    from team.cli import main

    assert main(["learn", str(dataset_7.path), "--team", "1-7", "--blind", "--period", "3", "--out",
                 str(tmp_path / "run"), "--quiet", "--no-figures"]) == 0
    capsys.readouterr()
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    assert [r["id"] for r in result["robots"]] == [1, 2, 3, 4, 5, 6, 7, 8]
    blind = [r for r in result["robots"] if r["blind"]]
    assert [(r["id"], r["area"]) for r in blind] == [(8, None)]
    assert result["config"]["areas"] == 7 and result["team"] == [1, 2, 3, 4, 5, 6, 7]
    assert (tmp_path / "run" / "robot8_memory.npz").is_file()
    assert main(["rerun", str(tmp_path / "run"), "--out", str(tmp_path / "again"), "--quiet"]) == 0
    capsys.readouterr()
    for name in ("result.json", "robot8_memory.npz", "robot7_memory.npz"):
        assert (tmp_path / "run" / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name

    for options, words in ((["--team", "1-9"], "robot 8 is the blind robot of the campus of 7 areas"),
                           (["--team", "1-7,9", "--blind"], "robot 9 is not in dataset")):
        code = main(["learn", str(dataset_7.path), *options, "--out", str(tmp_path / "bad"), "--quiet"])
        lines = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and words in lines[0], lines
        assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("args, words", [
    (["dataset", "--areas", "0"], "--areas must be a whole number of areas from 1 to 50"),
    (["dataset", "--areas", "51"], "got 51"),
    (["dataset", "--areas", "x"], "got 'x'"),
    (["live", "--areas", "0", "--frames", "2"], "--areas must be"),
    (["dataset", "--robots", "3-1"], "the range '3-1' runs backwards"),
    (["live", "--team", "1-"], "'1-' is not a robot id or a range"),
    (["live", "--team", "a-b"], "'a-b' is not a robot id or a range"),
    (["learn", "DATASET", "--team", "1-3,2"], "--team lists 2 twice"),
    (["dataset", "--areas", "7", "--robots", "1-8"], "unknown robot 8 in --robots: robots are 1-7"),
])
def test_bad_areas_and_ranges_get_one_line(args, words, tmp_path, capsys):
    from team.cli import main

    args = [str(tmp_path) if a == "DATASET" else a for a in args]
    try:
        code = main([*args, "--out", str(tmp_path / "out"), "--quiet"])
    except SystemExit as exc:
        code = exc.code
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and words in lines[0], lines
    assert not (tmp_path / "out").exists()


def test_ranges_parse_in_order():
    from team.commands.options import parse_ids

    assert parse_ids("--team", "1-20") == list(range(1, 21))
    assert parse_ids("--team", "1-3,7") == [1, 2, 3, 7]
    assert parse_ids("--team", "5,1-2") == [5, 1, 2]
    assert parse_ids("--team", "4-4") == [4]


def test_a_robots_area_depends_on_its_id_alone():
    assert area_of_robot(12).name == "corridor_b_3" and area_of_robot(12).block == 2
    assert area_of_robot(12).kind == "corridor_b" and area_of_robot(9).sees == ("road_2",)
    assert len(area_specs(50)) == 50 and area_specs(50)[-1].name == f"road_{50 // BLOCK_SIZE}"
    with pytest.raises(KeyError, match="robots are 1-7"):
        area_of_robot(8, 7)
