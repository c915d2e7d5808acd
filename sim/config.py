"""Plain frozen configs of the simulation, serialisable to the JSON of a manifest.

A dataset's manifest holds ``SimConfig.to_dict()``; ``SimConfig.from_dict`` rebuilds the
exact run from it (strictly: every key present, none unknown, each of its type), which is
how ``robot-team verify`` regenerates a dataset. The one optional key is ``laps``: it is
written only when set, so a config without it gives the manifest it always gave.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from common import seeds
from common.errors import InputError
from common.frames import FRAME_SHAPE
from common.numbers import to_int
from sim.areas import DEFAULT_AREAS, MAX_AREAS, ROBOT_IDS, area_count, area_specs, robots_text
from common.schema import OPTIONAL, dataclass_from_dict, dataclass_to_dict, is_int, is_number

# Robot id -> the name of the area it patrols on the five-area campus, derived from sim.areas;
# ALL_ROBOT_AREAS: every robot of a campus of up to MAX_AREAS (a robot's area depends on its
# id alone, sim.areas).
ROBOT_AREAS = {spec.robot: spec.name for spec in area_specs()}
ALL_ROBOT_AREAS = {spec.robot: spec.name for spec in area_specs(MAX_AREAS)}
PREPROCESSED_SHAPE = FRAME_SHAPE  # (height, width) of the grey frames the memories learn
GL_BACKENDS = ("egl", "osmesa")
FPS_RANGE = (1.0, 200.0)          # frames per second of simulated time
TIMESTEP_RANGE = (1e-4, 0.05)     # physics step, seconds
MAX_FRAMES = 1_000_000            # frames per robot: over a day of patrol at 10 fps
MAX_RENDER = (640, 480)           # the offscreen buffer


class ConfigError(InputError):
    """A configuration value is out of range; the message names it and the fix.

    ``key`` is the config field at fault (dotted, e.g. ``camera.width``)."""

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


def _finite(config, where: str = "") -> None:
    """Every float field of a config dataclass is a finite number."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                raise ConfigError(f"{where}{f.name} must be a finite number, got {v}", key=f"{where}{f.name}")


@dataclass(frozen=True)
class CameraConfig:
    width: int = 320          # render size in pixels, before preprocessing to the frame shape
    height: int = 240
    fovy: float = 60.0        # vertical field of view, degrees
    mount_height: float = 0.5  # metres above the ground
    tilt: float = 8.0         # degrees below the horizon
    shadows: bool = False     # shadows and multisampling cost 25-30x on a software renderer
    multisample: bool = False
    gl: str = "egl"

    def validate(self) -> None:
        if not (is_int(self.width) and is_int(self.height)) or self.width <= 0 or self.height <= 0:
            raise ConfigError(f"--size {self.width}x{self.height} must be a positive whole number of pixels "
                              f"each way (e.g. --size 320x240)", key="camera.width")
        if self.width > MAX_RENDER[0] or self.height > MAX_RENDER[1]:
            raise ConfigError(f"--size {self.width}x{self.height} exceeds the offscreen buffer "
                              f"{MAX_RENDER[0]}x{MAX_RENDER[1]}: choose a smaller size", key="camera.width")
        if self.gl not in GL_BACKENDS:
            raise ConfigError(f"unknown GL backend --gl {self.gl!r}: choose one of {', '.join(GL_BACKENDS)}",
                              key="camera.gl")
        _finite(self, "camera.")
        if not 1.0 <= self.fovy <= 170.0:
            raise ConfigError(f"camera.fovy must be from 1 to 170 degrees, got {self.fovy}", key="camera.fovy")
        if not 0.1 <= self.mount_height <= 3.0:
            raise ConfigError(f"camera.mount_height must be from 0.1 to 3 m, got {self.mount_height}",
                              key="camera.mount_height")


@dataclass(frozen=True)
class PatrolConfig:
    speed: float = 0.5            # nominal forward speed, m/s
    speed_jitter: float = 0.1     # per-robot nominal speed drawn in speed * (1 +- jitter)
    speed_wobble: float = 0.08    # slow multiplicative speed noise (std of an OU process)
    pause_prob: float = 0.15      # chance of pausing on reaching a waypoint
    pause_range: tuple[float, float] = (1.0, 3.0)  # seconds
    heading_noise: float = 0.15   # rad/s std of an OU disturbance of the turn rate
    lookahead: float = 0.7        # pure pursuit look-ahead distance, m
    control_hz: float = 25.0

    def validate(self) -> None:
        _finite(self, "patrol.")
        if not 0.0 <= self.pause_prob <= 1.0:
            raise ConfigError(f"patrol.pause_prob must be from 0 to 1, got {self.pause_prob}", key="patrol.pause_prob")
        lo, hi = self.pause_range
        if not 0.0 <= lo <= hi:
            raise ConfigError(f"patrol.pause_range must be [low, high] seconds with 0 <= low <= high, "
                              f"got {list(self.pause_range)}", key="patrol.pause_range")
        for key in ("speed", "lookahead", "control_hz"):
            if getattr(self, key) <= 0:
                raise ConfigError(f"patrol.{key} must be positive, got {getattr(self, key)}", key=f"patrol.{key}")


@dataclass(frozen=True)
class SimConfig:
    """One recording of the patrol.

    ``laps`` (``robot-team dataset --laps L``), when set, makes each robot drive ``L``
    laps of its route over the recording's ``frames / fps`` seconds: its nominal speed is
    ``L * route length / duration`` (instead of ``patrol.speed``), still times its jitter
    and wobble, and it keeps to that schedule (``sim.patrol.PurePursuit``), catching up
    pauses and turns: every robot ends within a few per cent of ``L``. Unset (None),
    the robots drive at ``patrol.speed`` exactly as before, and the key is not written.
    Whether a robot can drive that fast is checked against its routes by
    ``sim.simulation.lap_speeds``; here only that ``laps`` is a positive number."""

    seed: int = 0
    robots: tuple[int, ...] = ROBOT_IDS
    frames: int = 2500
    fps: float = 10.0
    timestep: float = 0.005
    light_jitter: float = 0.12    # light intensity drawn in (1 +- jitter) per run
    camera: CameraConfig = field(default_factory=CameraConfig)
    patrol: PatrolConfig = field(default_factory=PatrolConfig)
    laps: float | None = field(default=None, metadata=OPTIONAL)  # laps of each route per recording
    # Areas of the campus (--areas N, sim.areas): None is the five-area campus, and is not written.
    areas: int | None = field(default=None, metadata=OPTIONAL)

    @property
    def n_areas(self) -> int:
        """The number of areas (and robots, all driving) of this recording's campus."""
        try:
            return area_count(self.areas)
        except ValueError:
            raise ConfigError(areas_message(self.areas), key="areas") from None

    @property
    def robot_ids(self) -> tuple[int, ...]:
        """Every robot of the campus (all drive, whichever are recorded)."""
        return tuple(range(1, self.n_areas + 1))

    def validate(self) -> None:
        if not is_int(self.seed) or self.seed < 0:
            raise ConfigError(f"--seed must be a non-negative whole number, got {self.seed!r}", key="seed")
        if not is_int(self.frames) or not 1 <= self.frames <= MAX_FRAMES:
            raise ConfigError(f"--frames must be a whole number of frames from 1 to {MAX_FRAMES}, "
                              f"got {self.frames!r}", key="frames")
        self._validate_timing()
        if not self.robots:
            raise ConfigError("no robots selected: pass e.g. --robots 1,2,3", key="robots")
        if not isinstance(self.robots, (tuple, list)) or not all(is_int(r) for r in self.robots):
            raise ConfigError(f"--robots must be robot ids (whole numbers), got {self.robots!r}", key="robots")
        n = self.n_areas
        unknown = [r for r in self.robots if not 1 <= r <= n]
        if unknown:
            raise ConfigError(f"unknown robot {unknown[0]!r} in --robots: robots are "
                              f"{robots_text(None if self.areas is None else n)}"
                              + ("" if n >= MAX_AREAS else f" (a campus of more areas: --areas N, up to {MAX_AREAS})"),
                              key="robots")
        if len(set(self.robots)) != len(self.robots):
            twice = next(r for r in self.robots if list(self.robots).count(r) > 1)
            raise ConfigError(f"robot {twice} is listed twice in --robots {','.join(map(str, self.robots))}: "
                              f"list each robot once", key="robots")
        if self.laps is not None and (not is_number(self.laps) or not math.isfinite(self.laps) or self.laps <= 0):
            raise ConfigError(f"--laps must be a positive number of laps of each route over the recording "
                              f"(e.g. --laps 1), got {self.laps!r}", key="laps")
        if not is_number(self.light_jitter) or not 0.0 <= self.light_jitter < 1.0:
            raise ConfigError(f"light_jitter must be from 0 to below 1, got {self.light_jitter!r}", key="light_jitter")
        self.camera.validate()
        self.patrol.validate()

    def _validate_timing(self) -> None:
        lo, hi = TIMESTEP_RANGE
        if not is_number(self.timestep) or not math.isfinite(self.timestep) or not lo <= self.timestep <= hi:
            raise ConfigError(f"--timestep must be from {lo:g} to {hi:g} s, got {self.timestep!r}", key="timestep")
        lo, hi = FPS_RANGE
        if not is_number(self.fps) or not math.isfinite(self.fps) or not lo <= self.fps <= hi:
            raise ConfigError(f"--fps must be a number of frames per second from {lo:g} to {hi:g}, "
                              f"got {self.fps!r}", key="fps")
        steps = 1.0 / (self.fps * self.timestep)
        if abs(steps - round(steps)) > 1e-6:
            per_second = 1.0 / self.timestep
            good = [f for f in (1, 2, 4, 5, 8, 10, 20, 25, 40, 50, 100, 200)
                    if abs(per_second / f - round(per_second / f)) <= 1e-6 and lo <= f <= hi]
            raise ConfigError(f"--fps {self.fps:g} is not a whole number of {self.timestep:g} s physics steps "
                              f"per frame: choose an fps from {lo:g} to {hi:g} such as "
                              f"{', '.join(map(str, good[:6]))}", key="fps")

    @property
    def steps_per_frame(self) -> int:
        return int(round(1.0 / (self.fps * self.timestep)))

    def seed_sequence(self) -> np.random.SeedSequence:
        """The simulation's stream: child 0 of the run seed (the team's learning is child 1)."""
        return seeds.child(self.seed, seeds.WORLD)

    @property
    def duration(self) -> float:
        """Seconds of simulated time the recording covers (``frames / fps``)."""
        return self.frames / self.fps

    def to_dict(self) -> dict:
        """The JSON of a manifest's ``config``; ``areas`` and ``laps`` only when they are set."""
        d = dataclass_to_dict(self)
        if self.laps is not None:
            d["laps"] = float(self.laps)
        return d

    @classmethod
    def from_dict(cls, d, where: str = "config") -> "SimConfig":
        """The config of a manifest, strictly: every key present (``laps`` may be absent: the
        patrol at ``patrol.speed``), none unknown, each of its type; a
        :class:`common.errors.SchemaError` names the dotted key (``config.camera.widht``).
        Ranges are :meth:`validate`'s."""
        return dataclass_from_dict(cls, d, where)


def areas_message(value) -> str:
    return (f"--areas must be a whole number of areas from 1 to {MAX_AREAS} (default {DEFAULT_AREAS}), "
            f"got {value!r}")


def parse_areas(text) -> int | None:
    """``--areas N`` as a config's ``areas``: N = 5 is the default campus (None), so that
    ``--areas 5`` records exactly the dataset that no --areas does."""
    try:
        n = int(str(text).strip())
    except ValueError:
        raise ConfigError(areas_message(text), key="areas") from None
    if not 1 <= n <= MAX_AREAS:
        raise ConfigError(areas_message(n), key="areas")
    return None if n == DEFAULT_AREAS else n


def parse_size(text: str) -> tuple:
    try:
        w, h = (to_int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--size must look like 320x240, got {text!r}", key="camera.width") from None
    return w, h
