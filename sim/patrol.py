"""Patrol: a pure-pursuit controller that turns a closed route into wheel speeds.

The seed (through ``rng``) sets the robot's nominal speed, a slow speed wobble, pauses at
waypoints and a small turn-rate disturbance, so that two runs of one route differ the
way two patrols of a real robot do, while the same seed repeats them exactly.

On a schedule (``SimConfig.laps``: so many laps in the recording), the nominal speed is
the schedule's instead of ``PatrolConfig.speed`` (still times the robot's jitter and
wobble), and the robot keeps to it: its speed is scaled by how far it is behind or ahead
of where the schedule puts it (``PACE_HORIZON``), so pauses, turns and heading noise,
which slow a robot by about 10% at 0.5 m/s and up to a quarter at 0.1 m/s (measured on
these routes), are caught up rather than estimated; the jitter then only sets how far
(under a metre) the robot runs behind or ahead of its schedule.
"""

from __future__ import annotations

import math

import numpy as np

from sim.config import PatrolConfig


# On a schedule: a robot PACE_HORIZON metres behind where the schedule puts it drives at
# twice its nominal speed, one that far ahead at half (the factor is held within PACE_RANGE).
PACE_HORIZON = 1.0
PACE_RANGE = (0.5, 2.0)
# Of the wheels' top rim speed, a patrol on a schedule asks for at most STEER_ROOM (the rest
# is the outer wheel's when steering), and a schedule may need at most SCHEDULE_HEADROOM of
# that on average (the rest catches up pauses, turns on the spot and heading noise).
STEER_ROOM = 0.85
SCHEDULE_HEADROOM = 0.7


def top_speed(wheel_radius: float, max_wheel_speed: float) -> float:
    """The fastest forward speed (m/s) a patrol on a schedule commands."""
    return STEER_ROOM * wheel_radius * max_wheel_speed


def max_schedule_speed(wheel_radius: float, max_wheel_speed: float) -> float:
    """The fastest mean speed along its route (m/s) a schedule may ask of a robot."""
    return SCHEDULE_HEADROOM * top_speed(wheel_radius, max_wheel_speed)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class Route:
    """A closed polyline with arc-length parametrisation."""

    def __init__(self, waypoints: np.ndarray):
        pts = np.asarray(waypoints, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
            raise ValueError(f"a route needs at least 3 (x, y) waypoints, got shape {pts.shape}")
        self.points = pts
        self.segments = np.roll(pts, -1, axis=0) - pts
        self.seg_len = np.linalg.norm(self.segments, axis=1)
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])  # arc length at each waypoint
        self.length = float(self.cum[-1])

    def point_at(self, s):
        """Route point(s) at arc length(s) ``s`` (wrapping round the loop): (2,) or (n, 2)."""
        s = np.asarray(s, dtype=np.float64) % self.length
        k = np.minimum(np.searchsorted(self.cum, s, side="right") - 1, len(self.seg_len) - 1)
        return self.points[k] + self.segments[k] * ((s - self.cum[k]) / self.seg_len[k])[..., None]

    def project(self, p: np.ndarray, s_hint: float, window: float) -> float:
        """Arc length of the route point nearest ``p`` within ``[s_hint - window/4, s_hint + window]``.

        The window keeps the projection on the current leg: the two legs of a corridor loop
        are only 1.2 m apart, and a global nearest point could jump between them.
        """
        candidates = s_hint + np.arange(-window / 4, window, 0.04)
        d = np.sum((self.point_at(candidates) - p) ** 2, axis=1)
        return float(candidates[int(np.argmin(d))])

    def progress(self, points, s0: float = 0.0) -> np.ndarray:
        """Unwrapped arc length (laps counted) of each of a sequence of ``points`` (n, 2),
        e.g. a recorded trajectory, from ``s0`` at the first: each point is projected near
        the previous one (:meth:`project`), as the controller tracks its own progress."""
        pts = np.asarray(points, dtype=np.float64)[:, :2]
        out = np.empty(len(pts))
        s = s0
        steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        window = max(2.0, 3.0 * float(steps.max())) if len(steps) else 2.0
        for k, p in enumerate(pts):
            s = self.project(p, s, window)
            out[k] = s
        return out

    def distance(self, p: np.ndarray) -> float:
        """Distance of ``p`` from the nearest point of the whole route."""
        a = self.points
        t = np.clip(np.einsum("ij,ij->i", p - a, self.segments) / self.seg_len**2, 0.0, 1.0)
        nearest = a + self.segments * t[:, None]
        return float(np.min(np.linalg.norm(nearest - p, axis=1)))


class PurePursuit:
    """Pure pursuit on a closed route for a differential-drive robot.

    ``schedule`` (m/s along the route, None for none) puts the robot on a schedule: its
    nominal speed is ``schedule`` times its jitter, in place of ``config.speed``, and it
    keeps to ``s = schedule * t`` (see the module), never commanding more than
    ``max_speed`` forward. Without one it drives exactly as it always did."""

    def __init__(self, route: np.ndarray, config: PatrolConfig, rng: np.random.Generator,
                 wheel_radius: float, track: float, schedule: float | None = None,
                 max_speed: float | None = None):
        self.route = Route(route)
        self.cfg = config
        self.rng = rng
        self.wheel_radius = wheel_radius
        self.track = track
        self.schedule = schedule
        self.max_speed = math.inf if max_speed is None else max_speed
        base = config.speed if schedule is None else schedule
        self.nominal_speed = base * (1.0 + rng.uniform(-config.speed_jitter, config.speed_jitter))
        self.s = 0.0                # progress along the route, unwrapped (counts laps)
        self.wobble = 0.0           # OU speed factor
        self.turn_noise = 0.0       # OU turn-rate disturbance, rad/s
        self.pause_until = -1.0
        self.next_waypoint = 1      # index (unwrapped) of the next waypoint to reach
        self.wheels = np.zeros(2)   # last commanded wheel speeds, rad/s
        self.max_accel = 1.0        # m/s^2 at the rim: gentle starts and stops keep it upright

    def command(self, t: float, dt: float, x: float, y: float, yaw: float) -> tuple[float, float]:
        """Wheel angular speeds (left, right) in rad/s for the pose at time ``t``."""
        cfg = self.cfg
        p = np.array([x, y])
        self.s = self.route.project(p, self.s, window=2.0)
        # Slow noises (Ornstein-Uhlenbeck, time constant tau): drawn every control step in a
        # fixed order so the stream of draws depends on the seed alone.
        tau = 2.0
        k = math.sqrt(2 * dt / tau)
        self.wobble += -self.wobble * dt / tau + cfg.speed_wobble * k * self.rng.standard_normal()
        self.turn_noise += -self.turn_noise * dt / tau + cfg.heading_noise * k * self.rng.standard_normal()
        n_wp = len(self.route.points)
        waypoint_s = (self.next_waypoint // n_wp) * self.route.length + self.route.cum[self.next_waypoint % n_wp]
        if self.s >= waypoint_s:
            self.next_waypoint += 1
            if self.rng.random() < cfg.pause_prob:
                self.pause_until = t + self.rng.uniform(*cfg.pause_range)
        if t < self.pause_until:
            return self._ramp(np.zeros(2), dt)
        target = self.route.point_at(self.s + cfg.lookahead)
        alpha = _wrap(math.atan2(target[1] - y, target[0] - x) - yaw)
        speed = self.nominal_speed * max(0.3, 1.0 + self.wobble)
        if self.schedule is not None:
            lo, hi = PACE_RANGE
            pace = min(hi, max(lo, 1.0 + (self.schedule * t - self.s) / PACE_HORIZON))
            speed = min(speed * pace, self.max_speed)
        if abs(alpha) > 1.0:
            v, omega = 0.0, math.copysign(1.2, alpha)  # turn on the spot towards the route
        else:
            v = speed * (1.0 - 0.5 * abs(alpha))
            omega = 2.0 * v * math.sin(alpha) / cfg.lookahead + self.turn_noise
        r, half = self.wheel_radius, self.track / 2
        return self._ramp(np.array([(v - omega * half) / r, (v + omega * half) / r]), dt)

    def _ramp(self, wanted: np.ndarray, dt: float) -> tuple[float, float]:
        """Limit the change of wheel speed to max_accel (a real motor controller's ramp)."""
        step = self.max_accel / self.wheel_radius * dt
        self.wheels = self.wheels + np.clip(wanted - self.wheels, -step, step)
        return float(self.wheels[0]), float(self.wheels[1])
