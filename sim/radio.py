"""What stands between two robots' cameras: wall crossings by ray, for the link model.

The team's link model (:mod:`team.links`, ``--comms walls=on``) prices each wall between
two cameras in its path-loss model; this module is the only part of it that touches
MuJoCo. :class:`WallCounter` builds the campus a dataset (or a live run) describes, from
its :class:`sim.config.SimConfig` exactly as the simulation builds it (the same campus
stream, so the same parked cars), compiles it once, and counts the geoms that a straight
segment between two points crosses, with ``mujoco.mj_ray`` cast again from just past
each hit. Robots are ignored (their chassis, masts and wheels are no walls), and so is
the hidden collision plane (its group is left out of the ray's groups). Whatever stands
in the way counts as one wall: a wall, a door, a parked car, a tree, a hedge. Geoms the
segment crosses within ``WALL_MERGE`` metres of each other count as one wall: the campus
builds many a physical wall from several boxes (a corridor wall and the next wing's, 0.2 m
apart; a building's facade drawn once with each area that sees it; a door in its frame).

Camera points come from recorded poses (x, y, yaw): the camera's offset on its chassis
is read from the compiled model (``robot<i>/eye``), so the counter follows the robot
that ``sim.world`` builds.
"""

from __future__ import annotations

import math

import numpy as np

from sim.areas import HIDDEN_GROUP, N_GEOM_GROUPS
from sim.config import SimConfig
from sim.gl import setup_gl

_STEP = 1e-3        # metres past a hit before casting again (walls are centimetres thick)
_MAX_HITS = 256     # a guard: no segment on the campus crosses this many geoms
WALL_MERGE = 0.5    # metres: surfaces closer than this along a segment are one wall


class WallCounter:
    """Wall crossings between camera points on the campus of ``config`` (MuJoCo, no renderer)."""

    def __init__(self, config: SimConfig):
        config.validate()
        setup_gl(config.camera.gl)  # before mujoco (and dm_control) load
        import mujoco

        from sim.simulation import simulation_streams
        from sim.world import Campus

        self._mujoco = mujoco
        campus = Campus(config, simulation_streams(config)["campus"])
        self.model = campus.compile()
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        m = self.model
        robot_bodies = set()
        self._eye = {}
        for rid in campus.robots:
            chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"robot{rid}/chassis")
            root = m.body_rootid[chassis]
            robot_bodies.update(b for b in range(m.nbody) if m.body_rootid[b] == root)
            cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, f"robot{rid}/eye")
            # The eye in the chassis frame, the chassis in the robot's attachment frame, and
            # the height of that frame at rest (its free joint's initial z).
            offset = np.array(m.cam_pos[cam], dtype=np.float64)
            if m.cam_bodyid[cam] != chassis:
                raise ValueError(f"robot{rid}/eye is not on robot{rid}/chassis: the camera offset is unknown")
            chassis_offset = np.array(m.body_pos[chassis], dtype=np.float64) if chassis != root else np.zeros(3)
            z0 = float(self.data.xpos[chassis][2])
            self._eye[rid] = (offset + chassis_offset, z0)
        self._robot_geom = np.array([m.geom_bodyid[g] in robot_bodies for g in range(m.ngeom)], dtype=bool)
        self._groups = np.ones(N_GEOM_GROUPS, dtype=np.uint8)
        self._groups[HIDDEN_GROUP] = 0
        self._geomid = np.zeros(1, dtype=np.int32)
        self.rays = 0

    def camera_point(self, robot_id: int, pose) -> np.ndarray:
        """World position of robot ``robot_id``'s camera at pose (x, y, yaw), chassis level."""
        offset, z0 = self._eye[robot_id]
        x, y, yaw = (float(v) for v in pose[:3])
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([x + c * offset[0] - s * offset[1], y + s * offset[0] + c * offset[1], z0 + offset[2]])

    def crossings(self, a, b) -> int:
        """Walls that the segment from point ``a`` to point ``b`` crosses: the non-robot
        geoms it enters, one entered within ``WALL_MERGE`` of the last surface crossed
        counting as the same wall as that one."""
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        vec = b - a
        length = float(np.linalg.norm(vec))
        if length == 0.0:
            return 0
        vec = vec / length
        walls, seen, last, travelled, start = 0, set(), -math.inf, 0.0, a.copy()
        for _ in range(_MAX_HITS):
            self.rays += 1
            d = self._mujoco.mj_ray(self.model, self.data, start, vec, self._groups, 1, -1, self._geomid)
            if d < 0 or travelled + d > length:
                break
            at = travelled + d  # a surface (entering or leaving a geom) at this distance from a
            gid = int(self._geomid[0])
            if not self._robot_geom[gid]:
                if gid not in seen and at - last >= WALL_MERGE:  # entering a new geom, not touching the last
                    walls += 1
                seen.add(gid)
                last = at
            travelled = at + _STEP
            start = a + travelled * vec
        return walls

    def between(self, id_a: int, pose_a, id_b: int, pose_b) -> int:
        """Walls between two robots' cameras at their poses."""
        return self.crossings(self.camera_point(id_a, pose_a), self.camera_point(id_b, pose_b))
