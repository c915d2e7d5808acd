"""The campus's areas, one :class:`AreaSpec` each: the single table of who patrols where.

An area is its geometry (an ``Area`` class in :mod:`sim.world`, registered by its
``name``) and this spec: the robot that patrols it, where its frame sits on the campus,
the geom group its camera draws, and the colours of the map. Adding an area is one new
``Area`` class and one line below.

This module imports neither mujoco nor dm_control, so validating a config (which robot
ids exist) stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

HIDDEN_GROUP = 3   # geoms in this group are never rendered (the collision plane)
N_GEOM_GROUPS = 6  # MuJoCo's mjNGROUP: a camera draws a subset of groups 0-5


@dataclass(frozen=True)
class AreaSpec:
    """One area of the campus and its robot.

    ``name`` is the area's name and also the ``name`` its ``Area`` class in
    :mod:`sim.world` registers under; ``origin`` is where the area's local frame sits
    on the campus (metres); ``group`` the MuJoCo geom group of the area's geoms and of
    its robot (its camera draws that group, and those of the areas in ``sees``);
    ``shade_bgr`` the area's fill on the map, ``colour_bgr`` its robot's trajectory on the
    map; ``sees`` the neighbouring areas its camera can see into (over a hedge, past a
    gate), whose groups it draws too (sim.campus has the plan; README, "The campus")."""

    name: str
    robot: int
    origin: tuple[float, float]
    group: int
    shade_bgr: tuple[int, int, int]
    colour_bgr: tuple[int, int, int]
    sees: tuple[str, ...] = ()


# In this order the campus builds its areas and attaches its robots (and each area draws
# its seed from the campus stream in this order): append, never reorder.
# The origins lay the areas out as one campus (sim.campus: the plan, polygons, openings).
AREA_SPECS: tuple[AreaSpec, ...] = (
    AreaSpec("corridor_a", 1, (0.0, 0.0), 0, (225, 225, 225), (200, 80, 30)),
    AreaSpec("corridor_b", 2, (-1.0, 3.4), 1, (150, 120, 110), (40, 160, 40)),
    AreaSpec("passageway", 3, (-5.0, -8.0), 2, (175, 175, 175), (30, 30, 210)),
    AreaSpec("car_park", 4, (20.0, -36.0), 4, (95, 95, 95), (180, 40, 170), sees=("road",)),
    AreaSpec("road", 5, (54.0, -36.0), 5, (80, 80, 80), (20, 150, 220), sees=("car_park",)),
)

ROBOT_IDS: tuple[int, ...] = tuple(spec.robot for spec in AREA_SPECS)
_BY_NAME = {spec.name: spec for spec in AREA_SPECS}
_BY_ROBOT = {spec.robot: spec for spec in AREA_SPECS}


def _check_specs() -> None:
    """The table's invariants (the simulation's seed streams and render groups rely on them)."""
    if len(_BY_NAME) != len(AREA_SPECS):
        raise AssertionError("two AreaSpecs share a name")
    if ROBOT_IDS != tuple(range(1, len(AREA_SPECS) + 1)):
        raise AssertionError(f"robot ids must be 1..{len(AREA_SPECS)} in order, got {ROBOT_IDS}")
    groups = [spec.group for spec in AREA_SPECS]
    if len(set(groups)) != len(groups) or any(g == HIDDEN_GROUP or not 0 <= g < N_GEOM_GROUPS for g in groups):
        raise AssertionError(f"area geom groups must be distinct, in 0-{N_GEOM_GROUPS - 1} and not "
                             f"{HIDDEN_GROUP}, got {groups}")
    for spec in AREA_SPECS:
        unknown = [n for n in spec.sees if n not in _BY_NAME or n == spec.name]
        if unknown:
            raise AssertionError(f"{spec.name} sees {unknown}: not another area")


_check_specs()


def area_by_name(name: str) -> AreaSpec:
    """The spec of area ``name``; KeyError naming the known areas otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"no area {name!r}: areas are {', '.join(_BY_NAME)}") from None


def render_groups(name: str) -> tuple[int, ...]:
    """The geom groups the camera in area ``name`` draws: its own, then those it sees into."""
    spec = area_by_name(name)
    return (spec.group, *(area_by_name(n).group for n in spec.sees))


def area_of_robot(robot_id: int) -> AreaSpec:
    """The spec of the area robot ``robot_id`` patrols; KeyError naming the robots otherwise."""
    try:
        return _BY_ROBOT[robot_id]
    except (KeyError, TypeError):
        raise KeyError(f"no robot {robot_id!r}: robots are {robots_text()}") from None


def robots_text() -> str:
    """'1-5 (1=corridor_a, 2=corridor_b, ...)', for messages."""
    return f"{ROBOT_IDS[0]}-{ROBOT_IDS[-1]} ({', '.join(f'{s.robot}={s.name}' for s in AREA_SPECS)})"
