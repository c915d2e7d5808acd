"""The campus as one place (issue 11, section 1): the plan, the manifest's campus block, and
what each camera sees of its neighbours."""

import copy
import itertools
import math

import numpy as np
import pytest

from common.errors import SchemaError
from conftest import place_robot
from sim.areas import AREA_SPECS, HIDDEN_GROUP, area_by_name, area_of_robot, render_groups
from sim.campus import ADJACENT, AREA_POLYGONS, BUILDINGS, OPENINGS, boundary_distance, campus_block, connected, \
    inside, overlap_area, polygon_area

NAMES = [spec.name for spec in AREA_SPECS]


def test_the_plans_geometry_helpers_measure_what_they_say():
    square = ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0))
    shifted = tuple((x + 1.0, y + 1.0) for x, y in square)
    beside = tuple((x + 2.0, y) for x, y in square)
    assert polygon_area(square) == 4.0
    assert overlap_area(square, square) == pytest.approx(4.0)
    assert overlap_area(square, shifted) == pytest.approx(1.0)
    assert overlap_area(square, beside) == 0.0  # touching is not overlapping
    assert list(inside(square, [(1, 1), (3, 1), (-0.1, 1)])) == [True, False, False]
    assert connected("abc", [("a", "b"), ("b", "c")]) and not connected("abc", [("a", "b")])


def test_the_adjacency_graph_is_connected_and_neighbours_meet_at_their_openings():
    assert set(AREA_POLYGONS) == set(NAMES)
    assert connected(NAMES, ADJACENT)
    assert {frozenset(p) for p in ADJACENT} == {frozenset((o.a, o.b)) for o in OPENINGS}
    for o in OPENINGS:
        a, b = (np.asarray(p) for p in o.segment)
        assert o.kind in ("door", "opening", "gate") and np.linalg.norm(b - a) >= 0.9, o
        for name in (o.a, o.b):  # the doorway lies on both areas' boundaries: they touch there
            for point in (a, (a + b) / 2, b):
                assert boundary_distance(AREA_POLYGONS[name], point) < 1e-9, (o, name, point)


def test_polygons_do_not_overlap_and_each_route_lies_inside_its_area():
    from sim.config import SimConfig
    from sim.world import Campus

    for (n1, p1), (n2, p2) in itertools.combinations(AREA_POLYGONS.items(), 2):
        assert overlap_area(p1, p2) == 0.0, (n1, n2)
    for b1, b2 in itertools.combinations(BUILDINGS, 2):
        assert overlap_area(b1.polygon, b2.polygon) == 0.0, (b1.name, b2.name)
    campus = Campus(SimConfig(seed=0), np.random.default_rng(0))
    for spec in AREA_SPECS:
        poly = AREA_POLYGONS[spec.name]
        assert polygon_area(poly) > 0, f"{spec.name}'s polygon is not counter-clockwise"
        route = campus.route(spec.robot)
        assert np.all(inside(poly, route)), spec.name
        # The whole drivable floor (the route checks' bounds), not only the waypoints.
        x0, x1, y0, y1 = campus.bounds(spec.robot)
        assert np.all(inside(poly, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])), spec.name
        for other in NAMES:
            if other != spec.name:
                assert not np.any(inside(AREA_POLYGONS[other], route)), (spec.name, other)


def test_robots_come_within_30_m_of_each_other_and_stay_in_their_areas(small_dataset):
    """From the recorded poses (5 robots, 200 frames)."""
    poses = {r: small_dataset.load(r)["poses"][:, :2] for r in small_dataset.robots}
    closest = {(i, j): float(np.min(np.linalg.norm(poses[i] - poses[j], axis=1)))
               for i, j in itertools.combinations(poses, 2)}
    near = [pair for pair, d in closest.items() if d <= 30.0]
    assert len(near) >= 1, closest
    assert closest[(1, 2)] < 10.0, closest  # the two wings, either side of one wall
    for r, p in poses.items():
        assert np.all(inside(AREA_POLYGONS[area_of_robot(r).name], p)), r


def test_the_manifest_campus_block_validates_and_a_wrong_one_is_refused(small_dataset):
    from sim.dataset import DatasetError, validate_manifest

    m = small_dataset.manifest
    assert m["campus"] == campus_block()
    assert set(m["campus"]["areas"]) == set(NAMES)
    assert m["campus"]["adjacent"] == [list(p) for p in ADJACENT]
    validate_manifest(m)
    cases = {
        "no campus": (lambda c: None, SchemaError, "campus is missing"),
        "a polygon of words": (lambda c: c["areas"]["road"].update(polygon="square"), SchemaError,
                               "campus.areas.road.polygon must be a JSON list"),
        "a point of three": (lambda c: c["areas"]["road"]["polygon"][0].append(0.0), SchemaError,
                             "campus.areas.road.polygon[0] must hold 2 values"),
        "an unknown area": (lambda c: c["adjacent"].append(["road", "moon"]), SchemaError,
                            "campus.adjacent[4][1] 'moon' is not an area"),
        "a self pair": (lambda c: c["adjacent"].append(["road", "road"]), SchemaError, "with itself"),
        "a NaN": (lambda c: c["areas"]["road"]["polygon"][0].__setitem__(0, math.nan), SchemaError,
                  "must be a finite number"),
        "another layout": (lambda c: c["areas"]["road"]["polygon"][0].__setitem__(0, 60.0), DatasetError,
                           "another layout"),
    }
    for case, (edit, error, words) in cases.items():
        bad = copy.deepcopy(m)
        if edit(bad["campus"]) is None and case == "no campus":
            del bad["campus"]
        with pytest.raises(error) as exc:
            validate_manifest(bad)
        assert words in str(exc.value) and "\n" not in str(exc.value), (case, str(exc.value))


def _render(sim, rid, groups):
    import mujoco

    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 0
    for g in groups:
        opt.geomgroup[g] = 1
    sim.renderer.update_scene(sim.data, camera=f"robot{rid}/eye", scene_option=opt)
    return sim.renderer.render().copy()


def test_each_camera_draws_all_it_can_see_walls_hide_the_rest():
    """At 6 places along every route, facing along it and to either side, a camera's render
    groups give exactly the picture that drawing every area's group gives: the culling hides
    nothing a camera could see. The corridors and the passageway see nothing of their
    neighbours (walls, closed doors); the car park and the road do see each other."""
    from sim.config import SimConfig
    from sim.patrol import Route
    from sim.simulation import CampusSim

    sim = CampusSim(SimConfig(seed=0))
    every = [spec.group for spec in AREA_SPECS]
    assert HIDDEN_GROUP not in every
    own_differs = {}
    try:
        for rid in sim.robot_ids:
            name = area_of_robot(rid).name
            route = Route(sim.campus.route(rid))
            own_differs[name] = 0.0
            for k in range(6):
                p, q = route.point_at(route.length * (k + 0.5) / 6), route.point_at(route.length * (k + 0.5) / 6 + 0.5)
                for turn in (0.0, math.pi / 2, -math.pi / 2):
                    place_robot(sim, rid, p[0], p[1], math.atan2(q[1] - p[1], q[0] - p[0]) + turn)
                    seen = _render(sim, rid, render_groups(name))
                    everything = _render(sim, rid, every)
                    assert np.array_equal(seen, everything), (name, k, turn, np.mean(np.any(seen != everything, 2)))
                    alone = _render(sim, rid, [area_by_name(name).group])
                    own_differs[name] = max(own_differs[name], float(np.mean(np.any(alone != everything, 2))))
    finally:
        sim.close()
    assert own_differs["corridor_a"] == own_differs["corridor_b"] == own_differs["passageway"] == 0.0, own_differs
    assert own_differs["car_park"] > 0.01 and own_differs["road"] > 0.01, own_differs  # over the hedge and gate


def test_the_shells_and_the_lane_gate_are_drawn_by_the_cameras_outside():
    from sim.campus import SHELL_AREA
    from sim.config import SimConfig
    from sim.world import Campus

    campus = Campus(SimConfig(seed=0), np.random.default_rng(0))
    shells = [g for g in campus.mjcf_model.find_all("geom") if g.full_identifier.startswith("shells/")]
    assert len(shells) >= 8 and {g.group for g in shells} == {area_by_name(SHELL_AREA).group}
    assert {SHELL_AREA} | set(area_by_name(SHELL_AREA).sees) == {"car_park", "road"}
    assert area_by_name("road").sees == ("car_park",)


def test_no_wall_of_another_area_or_building_stands_on_a_robots_floor():
    """Walls are seen, never touched (only the ground plane collides), so a wall in a robot's
    way would not stop it: no geom of another area or of the shells rises from the floor a
    robot drives (its bounds, which the route checks hold its centre to)."""
    import mujoco

    from sim.config import SimConfig
    from sim.world import Campus

    campus = Campus(SimConfig(seed=0), np.random.default_rng(0))
    model = campus.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    half = np.empty((model.ngeom, 3))
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            half[g] = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_size[g]
        else:
            half[g] = model.geom_rbound[g]
    lo, hi = data.geom_xpos - half, data.geom_xpos + half
    # In a robot's way: rising above the floor (floors, lawns and the ground lie at or below
    # z = 0) and coming down below the top of its mast (ceilings and roofs do not).
    in_the_way = (hi[:, 2] > 0.01) & (lo[:, 2] < 0.6)
    for spec in AREA_SPECS:
        x0, x1, y0, y1 = campus.bounds(spec.robot)
        others = (model.geom_group != spec.group) & in_the_way & (model.geom_group != HIDDEN_GROUP)
        hits = others & (lo[:, 0] < x1) & (hi[:, 0] > x0) & (lo[:, 1] < y1) & (hi[:, 1] > y0)
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in np.flatnonzero(hits)]
        assert not names, (spec.name, names)
