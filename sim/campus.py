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


def campus_block() -> dict:
    """The manifest's ``campus`` block: every area's polygon, the adjacent pairs, the
    openings where they meet and the buildings (world metres)."""
    return {
        "areas": {name: {"polygon": [list(p) for p in poly]} for name, poly in AREA_POLYGONS.items()},
        "adjacent": [list(pair) for pair in ADJACENT],
        "openings": [{"areas": [o.a, o.b], "kind": o.kind, "segment": [list(p) for p in o.segment]}
                     for o in OPENINGS],
        "buildings": [{"name": b.name, "polygon": [list(p) for p in b.polygon], "height": b.height}
                      for b in BUILDINGS],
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
