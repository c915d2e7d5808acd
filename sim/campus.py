"""The campus as one place: the plan of where the areas lie, what joins them, and the buildings.

World metres, x east, y north (the campus frame of ``sim.world.Campus``; each area's
local frame is translated to its ``AreaSpec.origin``, never rotated, so that the sun
lights every area from the same side as it always did)::

      y
      5   +-----------------------------+            building_1: corridor_b (north wing)
          |  corridor_b                 |            and corridor_a (south wing), joined by
     1.7  +--door x=4-------------------+            a door in their shared wall
          |  corridor_a                 |
    -3.7  +---------door x=9------------+--------------------------------+
  bldg W  |  passageway  (brick walls 6 m; building_1 north, building_2 south) | bldg E
   -12.3  +-----------------------------------------------------+ lane +
          |  building_2                                          |      | E wing
   -18.3  +------------------------------------------------------+-gate-+
            car park (x 18 .. 51.4, y -48.5 .. -18.3)   hedge+gate | road (x 51.4 .. 105.6)
     -36                                                           | ==================

- ``corridor_a`` and ``corridor_b`` are the two wings of ``building_1``, side by side,
  joined by a door in their shared wall (corridor_a's door at x = 4 is corridor_b's
  first door: both leaves are the closed door seen from either side).
- The ``passageway`` runs between ``building_1`` (its north wall) and ``building_2``
  (its south wall); corridor_a's door at x = 9 opens through a vestibule onto a door in
  the passageway's north wall.
- The passageway's far (east) end gives through a lane beside ``building_east``, closed by
  a gate, onto the ``car_park``, which lies south of building_2.
- The ``road`` leads into the car park through the gate (the gatehouse and barrier at the
  car park's hedge).

Area polygons are the ground each area holds, walls to the middle of a shared wall; they
do not overlap, and two adjacent areas' polygons share the segment where they meet
(``OPENINGS``). This module imports neither mujoco nor dm_control.

**A campus of N areas** (``--areas N``, N up to 50; :func:`plan`): block b = 0, 1, ... is
the five-area campus above moved by b times ``sim.areas.BLOCK_STEP`` (20 m east, 53.8 m
south), its areas and buildings named with ``_<b+1>`` after the first block, and the
campus is the first N areas of that sequence of blocks. Consecutive blocks are joined by a
door: block b's corridor_b (the north wing of its building_1) lies with its outer north
wall on the south edge of block b-1's car park, and its door at x = 11 (closed, like every
door of the campus) opens onto that car park, so the adjacency graph is a chain of the
blocks' own graphs, connected. On a campus of more than five areas corridor_b's polygon
runs to that outer wall face (5.3 m, not 5.1 m, north of the wing's axis) in every block,
so that it shares the door's segment with the car park's polygon; one lawn under the whole
campus replaces the areas' own lawns (sim.world). A campus of fewer than five areas is the
first N of the five, on the same plan.

What a camera sees on such a campus (``sim.simulation.camera_geoms``, the rule ``sees``
generalised): of its own block, exactly what it sees on the five-area campus (its area, the
neighbours in ``AreaSpec.sees``, the shells for the car park and the road); of the other
blocks, nothing from a corridor (closed all round), and from an outdoor camera (passageway,
car park, road) their outdoor areas and shells, the geoms of them that come within the far
clip plane (300 m) of its route. A block's corridors are closed off by its building_1
shells (with footings below the ground, in every block after the first, where the previous
block's car park looks at them); its passageway is not (the ends of its walls and its
corner gaps show), so it counts as outdoor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Opening:
    """Where two adjacent areas meet: a ``door``, an ``opening`` or a ``gate``, as the
    segment (world metres) of their polygons' shared boundary that one passes through."""

    a: str
    b: str
    kind: str
    segment: tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class Building:
    """A building of the campus: its footprint (world metres) and height (m), for the plan.
    The walls a camera can see are geometry (sim.world), in its area or in the shells."""

    name: str
    polygon: tuple[tuple[float, float], ...]
    height: float


def _rect(x0, x1, y0, y1):
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


# Each area's ground (counter-clockwise). See the module's plan.
AREA_POLYGONS: dict[str, tuple[tuple[float, float], ...]] = {
    "corridor_a": _rect(-0.1, 30.1, -3.7, 1.7),      # the wing and its rooms down to the passageway
    "corridor_b": _rect(-1.1, 29.1, 1.7, 5.1),
    "passageway": ((-8.5, -12.3), (37.0, -12.3), (37.0, -18.3), (38.5, -18.3), (38.5, -3.7), (-8.5, -3.7)),
    "car_park": _rect(18.0, 51.4, -48.5, -18.3),     # from its building's face to its hedge
    "road": _rect(51.4, 105.6, -43.5, -28.5),        # from the hedge (the gate) to its far hedge
}

ADJACENT: tuple[tuple[str, str], ...] = (
    ("corridor_a", "corridor_b"),
    ("corridor_a", "passageway"),
    ("passageway", "car_park"),
    ("car_park", "road"),
)

OPENINGS: tuple[Opening, ...] = (
    Opening("corridor_a", "corridor_b", "door", ((3.5, 1.7), (4.5, 1.7))),
    Opening("corridor_a", "passageway", "door", ((8.5, -3.7), (9.5, -3.7))),
    Opening("passageway", "car_park", "gate", ((37.0, -18.3), (38.5, -18.3))),
    Opening("car_park", "road", "gate", ((51.4, -41.0), (51.4, -31.0))),
)

BUILDINGS: tuple[Building, ...] = (
    Building("building_1", _rect(-1.4, 30.4, -3.7, 5.3), 6.0),        # the corridors' building
    Building("building_2", _rect(-7.0, 37.0, -18.3, -12.3), 6.0),     # south of the passageway
    Building("building_east", _rect(38.5, 46.0, -15.0, -1.0), 10.0),  # the passageway's far facade
    Building("building_east_wing", _rect(38.5, 46.0, -18.3, -15.0), 6.0),
    Building("building_west", _rect(-16.0, -8.5, -15.1, -1.0), 8.0),  # the passageway's near facade
    Building("car_park_building", _rect(8.0, 18.0, -50.0, -22.0), 12.0),  # west of the car park
    Building("gatehouse", _rect(52.2, 53.8, -41.0, -31.0), 3.0),       # the road's, at the gate
)

# Every outdoor area's lawn (300 m square) is centred here: where the car park's always was.
LAWN_CENTRE = (35.0, -36.0)

# The buildings' outer walls that a camera outside sees (from the car park and the road)
# are geometry in this area's render group; sim.world builds them.
SHELL_AREA = "car_park"


# Block b's corridor_b door onto block b-1's car park: corridor_b's door at x = 11 (its
# north wall, local frame), 0.9 m wide, on the wing's outer north wall (y = 5.3 on the plan).
BLOCK_DOOR_X = (9.55, 10.45)   # x on the plan of block 0 (corridor_b's origin x is -1)
BLOCK_DOOR_Y = 5.3
BIG_CORRIDOR_B = _rect(-1.1, 29.1, 1.7, BLOCK_DOOR_Y)  # corridor_b on a campus of more than 5 areas


@dataclass(frozen=True)
class Plan:
    """The plan of a campus of ``n`` areas (world metres): what :func:`campus_block` writes."""

    n: int
    polygons: dict            # area name -> polygon
    adjacent: tuple           # (a, b) pairs
    openings: tuple           # Opening
    buildings: tuple          # Building

    def opening(self, a: str, b: str) -> Opening:
        for o in self.openings:
            if {o.a, o.b} == {a, b}:
                return o
        raise KeyError(f"no opening between {a} and {b}")


def _moved(points, dx, dy):
    return tuple((round(x + dx, 6), round(y + dy, 6)) for x, y in points)


def blocks_of(n: int) -> int:
    """The number of blocks (copies of the five-area campus) ``n`` areas occupy."""
    from sim.areas import BLOCK_SIZE

    return (n + BLOCK_SIZE - 1) // BLOCK_SIZE


_PLANS: dict = {}


def plan(n=None) -> Plan:
    """The plan of a campus of ``n`` areas (None: the five-area campus, exactly the tables above)."""
    from sim.areas import area_count, area_name, area_specs, block_offset

    n = area_count(n)
    if n in _PLANS:
        return _PLANS[n]
    specs = area_specs(n)
    names = {s.name for s in specs}
    polygons, adjacent, openings, buildings = {}, [], [], []
    for b in range(blocks_of(n)):
        dx, dy = block_offset(b)
        for spec in specs:
            if spec.block != b:
                continue
            poly = BIG_CORRIDOR_B if (n > 5 and spec.kind == "corridor_b") else AREA_POLYGONS[spec.kind]
            polygons[spec.name] = _moved(poly, dx, dy)
        for a, c in ADJACENT:
            if area_name(a, b) in names and area_name(c, b) in names:
                adjacent.append((area_name(a, b), area_name(c, b)))
        for o in OPENINGS:
            if area_name(o.a, b) in names and area_name(o.b, b) in names:
                openings.append(Opening(area_name(o.a, b), area_name(o.b, b), o.kind, _moved(o.segment, dx, dy)))
        if b > 0 and area_name("corridor_b", b) in names:
            prev, here = area_name("car_park", b - 1), area_name("corridor_b", b)
            adjacent.append((prev, here))
            seg = ((BLOCK_DOOR_X[0], BLOCK_DOOR_Y), (BLOCK_DOOR_X[1], BLOCK_DOOR_Y))
            openings.append(Opening(prev, here, "door", _moved(seg, dx, dy)))
        buildings.extend(Building(area_name(bd.name, b), _moved(bd.polygon, dx, dy), bd.height) for bd in BUILDINGS)
    if n == 5:  # the five-area campus is the tables above, as they always were
        polygons, adjacent, openings, buildings = dict(AREA_POLYGONS), list(ADJACENT), list(OPENINGS), list(BUILDINGS)
    result = _PLANS[n] = Plan(n, polygons, tuple(adjacent), tuple(openings), tuple(buildings))
    return result


def campus_block(n=None) -> dict:
    """The manifest's ``campus`` block: every area's polygon, the adjacent pairs, the
    openings where they meet and the buildings (world metres), of a campus of ``n`` areas."""
    p = plan(n)
    return {
        "areas": {name: {"polygon": [list(q) for q in poly]} for name, poly in p.polygons.items()},
        "adjacent": [list(pair) for pair in p.adjacent],
        "openings": [{"areas": [o.a, o.b], "kind": o.kind, "segment": [list(q) for q in o.segment]}
                     for o in p.openings],
        "buildings": [{"name": b.name, "polygon": [list(q) for q in b.polygon], "height": b.height}
                      for b in p.buildings],
    }


# ------------------------------------------------------------------ geometry of the plan


def polygon_area(poly) -> float:
    """Signed area (positive counter-clockwise)."""
    p = np.asarray(poly, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def inside(poly, points) -> np.ndarray:
    """Whether each of ``points`` (n, 2) lies strictly inside ``poly`` (even-odd rule;
    points on the boundary may go either way)."""
    p = np.asarray(poly, dtype=np.float64)
    q = np.atleast_2d(np.asarray(points, dtype=np.float64))
    x, y = q[:, 0][:, None], q[:, 1][:, None]
    x0, y0 = p[:, 0][None, :], p[:, 1][None, :]
    x1, y1 = np.roll(p[:, 0], -1)[None, :], np.roll(p[:, 1], -1)[None, :]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.sum(crosses & (x < xs), axis=1) % 2 == 1


def boundary_distance(poly, point) -> float:
    """Distance from ``point`` to the nearest edge of ``poly``."""
    p = np.asarray(poly, dtype=np.float64)
    a, b = p, np.roll(p, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", np.asarray(point) - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + d * t[:, None] - np.asarray(point), axis=1)))


def overlap_area(p, q, cell: float = 0.05) -> float:
    """Area (m^2) common to two polygons, measured on a grid of ``cell``-metre squares
    sampled at their centres (the plan's corners lie on a 0.1 m grid, so no centre falls on
    an edge: polygons that only touch give exactly 0)."""
    pa, qa = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    lo = np.maximum(pa.min(axis=0), qa.min(axis=0))
    hi = np.minimum(pa.max(axis=0), qa.max(axis=0))
    if np.any(hi <= lo):
        return 0.0
    xs = np.arange(np.floor(lo[0] / cell) * cell + cell / 2, hi[0], cell)
    ys = np.arange(np.floor(lo[1] / cell) * cell + cell / 2, hi[1], cell)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    return float(np.sum(inside(pa, pts) & inside(qa, pts))) * cell * cell


def connected(names, pairs) -> bool:
    """Whether the graph of ``names`` with edges ``pairs`` is connected."""
    names = list(names)
    if not names:
        return True
    seen, todo = {names[0]}, [names[0]]
    while todo:
        n = todo.pop()
        for a, b in pairs:
            for u, v in ((a, b), (b, a)):
                if u == n and v not in seen:
                    seen.add(v)
                    todo.append(v)
    return seen == set(names)
