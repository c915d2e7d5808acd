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
    kind: str = ""   # the Area class it is built from (its name on the five-area campus)
    block: int = 0   # which translated copy of the five-area campus holds it (0: the first)

    def __post_init__(self):
        if not self.kind:
            object.__setattr__(self, "kind", self.name)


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

# ------------------------------------------------------------------ a campus of N areas
#
# A campus of N areas (``robot-team dataset --areas N``) is the first N of an endless
# sequence: block b (0, 1, ...) is a translated copy of the five areas above, its areas
# named ``corridor_a``, ... for block 0 and ``corridor_a_<b+1>``, ... after it, robot
# 5b + k patrolling the k-th. A robot's area, name and route depend on its id alone, never
# on N (sim.campus has the blocks' layout; N = 5 is exactly the five-area campus).

DEFAULT_AREAS = len(AREA_SPECS)  # the campus without --areas
MAX_AREAS = 50                   # --areas N: N from 1 to this
BLOCK_SIZE = len(AREA_SPECS)
# Block b is the five-area campus moved by b times this (metres): south-east, so that its
# corridor_b's north wall is the car park's south edge of block b - 1 (sim.campus).
BLOCK_STEP = (20.0, -53.8)


def area_count(n) -> int:
    """``n`` (None: the default campus) as a number of areas, checked to be 1..MAX_AREAS."""
    if n is None:
        return DEFAULT_AREAS
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_AREAS:
        raise ValueError(f"a campus has 1 to {MAX_AREAS} areas, got {n!r}")
    return n


def block_offset(block: int) -> tuple[float, float]:
    return (BLOCK_STEP[0] * block, BLOCK_STEP[1] * block)


def area_name(kind: str, block: int) -> str:
    return kind if block == 0 else f"{kind}_{block + 1}"


def _spec_of_robot(robot_id: int) -> AreaSpec:
    block, k = divmod(robot_id - 1, BLOCK_SIZE)
    base = AREA_SPECS[k]
    if block == 0:
        return base
    dx, dy = block_offset(block)
    return AreaSpec(area_name(base.kind, block), robot_id, (base.origin[0] + dx, base.origin[1] + dy), base.group,
                    base.shade_bgr, base.colour_bgr, tuple(area_name(s, block) for s in base.sees),
                    kind=base.kind, block=block)


_ALL = tuple(_spec_of_robot(r) for r in range(1, MAX_AREAS + 1))
_ALL_BY_NAME = {spec.name: spec for spec in _ALL}


def area_specs(n=None) -> tuple[AreaSpec, ...]:
    """The specs of a campus of ``n`` areas (None: the default five), robot ids 1..n."""
    return _ALL[:area_count(n)]


def robot_ids(n=None) -> tuple[int, ...]:
    return tuple(range(1, area_count(n) + 1))


def area_by_name(name: str) -> AreaSpec:
    """The spec of area ``name`` (any of the MAX_AREAS); KeyError naming the areas otherwise."""
    try:
        return _ALL_BY_NAME[name]
    except (KeyError, TypeError):
        raise KeyError(f"no area {name!r}: areas are {', '.join(_BY_NAME)} and, on a campus of more than "
                       f"{DEFAULT_AREAS} areas, the same names with _2, _3, ... (up to {MAX_AREAS} areas)") from None


def render_groups(name: str) -> tuple[int, ...]:
    """The geom groups the camera in area ``name`` draws on the five-area campus: its own,
    then those it sees into (sim.simulation culls by area, for any N: :func:`sees`)."""
    spec = area_by_name(name)
    return (spec.group, *(area_by_name(n).group for n in spec.sees))


def area_of_robot(robot_id: int, n=None) -> AreaSpec:
    """The spec of the area robot ``robot_id`` patrols on a campus of ``n`` areas (None: any
    campus, robots 1..MAX_AREAS); KeyError naming the robots otherwise."""
    import operator

    limit = MAX_AREAS if n is None else area_count(n)
    try:
        rid = None if isinstance(robot_id, bool) else operator.index(robot_id)
    except TypeError:
        rid = None
    if rid is None or not 1 <= rid <= limit:
        raise KeyError(f"no robot {robot_id!r}: robots are {robots_text(limit)}")
    return _ALL[rid - 1]


def robots_text(n=None) -> str:
    """'1-5 (1=corridor_a, 2=corridor_b, ...)', for messages (a long campus: its range and kinds)."""
    specs = area_specs(n) if n is not None else AREA_SPECS
    if len(specs) <= DEFAULT_AREAS:
        return f"{specs[0].robot}-{specs[-1].robot} ({', '.join(f'{s.robot}={s.name}' for s in specs)})"
    return (f"1-{len(specs)} (1=corridor_a, 2=corridor_b, ..., 5=road, 6=corridor_a_2, ...: "
            f"{len(specs)} areas)")
