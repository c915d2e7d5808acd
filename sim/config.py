"""Plain frozen configs of the simulation, serialisable to the JSON of a manifest.

A dataset's manifest holds ``SimConfig.to_dict()``; ``SimConfig.from_dict`` rebuilds the
exact run from it, which is how ``robot-team verify`` regenerates a dataset.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

ROBOT_AREAS = {1: "corridor_a", 2: "corridor_b", 3: "passageway", 4: "car_park", 5: "road"}
PREPROCESSED_SHAPE = (60, 80)  # (height, width) of the grey frames the memories learn
GL_BACKENDS = ("egl", "osmesa")


class ConfigError(ValueError):
    """A configuration value is out of range; the message names it and the fix."""


@dataclass(frozen=True)
class CameraConfig:
    width: int = 320          # render size in pixels, before preprocessing to 80x60
    height: int = 240
    fovy: float = 60.0        # vertical field of view, degrees
    mount_height: float = 0.5  # metres above the ground
    tilt: float = 8.0         # degrees below the horizon
    shadows: bool = False     # shadows and multisampling cost 25-30x on a software renderer
    multisample: bool = False
    gl: str = "egl"

    def validate(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ConfigError(f"render size {self.width}x{self.height} must be positive (e.g. --size 320x240)")
        if self.width > 640 or self.height > 480:
            raise ConfigError(f"render size {self.width}x{self.height} exceeds the offscreen buffer 640x480")
        if self.gl not in GL_BACKENDS:
            raise ConfigError(f"unknown GL backend {self.gl!r}: choose one of {', '.join(GL_BACKENDS)}")


@dataclass(frozen=True)
class PatrolConfig:
    speed: float = 0.5            # nominal forward speed, m/s
    speed_jitter: float = 0.1     # per-robot nominal speed drawn in speed * (1 +- jitter)
    speed_wobble: float = 0.08    # slow multiplicative speed noise (std of an OU process)
    pause_prob: float = 0.15      # chance of pausing on reaching a waypoint
    pause_range: tuple = (1.0, 3.0)  # seconds
    heading_noise: float = 0.15   # rad/s std of an OU disturbance of the turn rate
    lookahead: float = 0.7        # pure pursuit look-ahead distance, m
    control_hz: float = 25.0


@dataclass(frozen=True)
class SimConfig:
    seed: int = 0
    robots: tuple = (1, 2, 3, 4, 5)
    frames: int = 2500
    fps: float = 10.0
    timestep: float = 0.005
    light_jitter: float = 0.12    # light intensity drawn in (1 +- jitter) per run
    camera: CameraConfig = field(default_factory=CameraConfig)
    patrol: PatrolConfig = field(default_factory=PatrolConfig)

    def validate(self) -> None:
        if self.frames <= 0:
            raise ConfigError(f"--frames must be a positive number of frames, got {self.frames}")
        if self.fps <= 0:
            raise ConfigError(f"--fps must be positive, got {self.fps}")
        if not self.robots:
            raise ConfigError("no robots selected: pass e.g. --robots 1,2,3")
        unknown = [r for r in self.robots if r not in ROBOT_AREAS]
        if unknown:
            raise ConfigError(f"unknown robot {unknown[0]}: robots are 1-5 ({', '.join(f'{k}={v}' for k, v in ROBOT_AREAS.items())})")
        if len(set(self.robots)) != len(self.robots):
            raise ConfigError(f"robot listed twice in {list(self.robots)}")
        steps = 1.0 / (self.fps * self.timestep)
        if abs(steps - round(steps)) > 1e-6:
            raise ConfigError(f"1/fps must be a whole number of {self.timestep}s physics steps (fps {self.fps})")
        self.camera.validate()

    @property
    def steps_per_frame(self) -> int:
        return int(round(1.0 / (self.fps * self.timestep)))

    def seed_sequence(self) -> np.random.SeedSequence:
        """The simulation's stream: child 0 of the run seed (the team's learning is child 1)."""
        return np.random.SeedSequence(self.seed).spawn(2)[0]

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["robots"] = list(self.robots)
        d["patrol"]["pause_range"] = list(self.patrol.pause_range)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SimConfig":
        d = dict(d)
        camera = CameraConfig(**d.pop("camera", {}))
        patrol = dict(d.pop("patrol", {}))
        if "pause_range" in patrol:
            patrol["pause_range"] = tuple(patrol["pause_range"])
        d["robots"] = tuple(int(r) for r in d.get("robots", ()))
        return cls(camera=camera, patrol=PatrolConfig(**patrol), **d)


def parse_robots(text: str) -> tuple:
    """'1,2,3' -> (1, 2, 3), with a clear error for anything else."""
    try:
        robots = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise ConfigError(f"robots must be a comma-separated list of ids 1-5, got {text!r}") from None
    return robots


def parse_size(text: str) -> tuple:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--size must look like 320x240, got {text!r}") from None
    return w, h
