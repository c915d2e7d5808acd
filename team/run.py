"""One team run, start to finish: learn, measure, write memories, result and figures.

Outputs in the run directory (DESIGN.md, "File formats"):

- ``robot<i>_memory.npz`` per robot (``robot6_memory.npz`` is the blind robot's);
- ``result.json``: team, period, seed, blind, per robot id, area, nodes (z), not_own
  (x), share_percent and the late-window mean, appearance labels of every node and
  their agreement with provenance; ``team_share_percent`` (the paper's final snapshot)
  and ``team_share_percent_late`` (mean over the last 20% of rounds); the trace over
  the rounds. Written last and atomically: a directory with a valid result.json is a
  complete run;
- figures (unless disabled): each robot's memory graph, a montage of its keyframes,
  node count and share % over the rounds.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from sim.config import ROBOT_AREAS
from team.team import BLIND_ID, NOISE, Team, TeamConfig, share_percent

RESULT_FORMAT_VERSION = 1
APPEARANCE_STRIDE = 5  # reference frames for appearance labels: every 5th (0.5 s apart)


def write_json_atomic(path: Path, obj, sort_keys: bool = True) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=sort_keys) + "\n")
    os.replace(tmp, path)


class AppearanceReference:
    """The recorded frames that appearance labels are taken from (every 5th of each robot),
    flattened to float32 once per run, with their areas and squared norms."""

    def __init__(self, recorded: dict):
        refs, areas = [], []
        for rid, frames in sorted(recorded.items()):
            sub = np.asarray(frames)[::APPEARANCE_STRIDE]
            refs.append(sub.reshape(len(sub), -1).astype(np.float32) / np.float32(255.0))
            areas += [ROBOT_AREAS[rid]] * len(sub)
        self.frames = np.vstack(refs)
        self.areas = areas
        self.sq = np.einsum("ij,ij->i", self.frames, self.frames)

    def labels(self, weights: np.ndarray) -> tuple[list[str], np.ndarray]:
        """Area of the nearest recorded frame for each node, and the RMS pixel distance to it."""
        d2 = self.sq[None, :] - 2.0 * weights @ self.frames.T + np.einsum("ij,ij->i", weights, weights)[:, None]
        nearest = np.argmin(d2, axis=1)
        rms = np.sqrt(np.maximum(d2[np.arange(len(weights)), nearest], 0.0) / weights.shape[1])
        return [self.areas[k] for k in nearest], rms


def provenance_area(source: str) -> str:
    if source == NOISE:
        return NOISE
    return ROBOT_AREAS[int(source.removeprefix("robot"))]


def robot_summary(robot, team: Team, reference: AppearanceReference) -> dict:
    x, z = robot.share()
    mem = robot.memory
    prov = mem.provenance_
    dominant = mem.dominant_source()
    appearance, rms = reference.labels(mem.weights_)
    labels, agree, counted = [], 0, 0
    for i in range(z):
        src = robot.sources[dominant[i]]
        area = provenance_area(src)
        labels.append({"node": i, "provenance": src, "provenance_weight": round(float(prov[i, dominant[i]]), 4),
                       "provenance_area": area, "appearance": appearance[i], "rms_distance": round(float(rms[i]), 4)})
        if src != NOISE:
            counted += 1
            agree += area == appearance[i]
    composition = {s: int(np.sum(dominant == k)) for k, s in enumerate(robot.sources)}
    trace = team.trace["robots"][robot.name]["share_percent"]
    return {
        "id": robot.id,
        "name": robot.name,
        "area": None if robot.blind else ROBOT_AREAS[robot.id],
        "blind": robot.blind,
        "nodes": z,
        "not_own": x,
        "share_percent": 100.0 * x / z,
        "share_percent_late": team.late_mean(trace),
        "clusters": len(mem.clusters()),
        "composition": composition,
        "keyframes_received": robot.received,
        "appearance_agreement": (agree / counted) if counted else None,
        "appearance_counted": counted,
        "node_labels": labels,
    }


def run_team(config: TeamConfig, source, out: Path, figures: bool = True, progress: bool = True,
             extra: dict | None = None, instrument: bool = False, log_messages: bool = False) -> dict:
    """Run the team on ``source`` and write everything into ``out``; returns the result.

    ``instrument`` adds per-robot counts of foreign nodes gained and lost per input;
    ``log_messages`` writes every broadcast keyframe to ``messages.npz``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stale = out / "result.json"
    if stale.exists():
        stale.unlink()  # a run being redone is incomplete until its new result is written
    team = Team(config, instrument=instrument, log_messages=log_messages).run(source, progress=progress, desc=f"team {','.join(map(str, config.team))} p{config.period}")
    reference = AppearanceReference(source.recorded())  # built once, used for every robot
    robots = [robot_summary(r, team, reference) for r in team.robots]
    sighted = [r for r in robots if not r["blind"]]
    result = {
        "format": "robot-team-result",
        "format_version": RESULT_FORMAT_VERSION,
        "team": list(config.team),
        "period": config.period,
        "seed": config.seed,
        "blind": config.blind,
        "rounds": config.rounds,
        "source": source.kind,
        "config": config.to_dict(),
        "robots": robots,
        "team_share_percent": share_percent(team.robots),
        "team_share_percent_late": team.late_mean(team.trace["team_share_percent"]),
        "appearance_agreement": _pooled_agreement(sighted),
        "keyframes_sent": team.bus.sent,
        "trace": team.trace,
        **(extra or {}),
    }
    if instrument:
        for summary, robot in zip(robots, team.robots):
            summary["dynamics"] = dict(robot.stats)
    if log_messages:
        write_messages(out / "messages.npz", team.messages)
    for robot in team.robots:
        robot.memory.save(out / f"{robot.name}_memory.npz", own=robot.own)
    if figures:
        write_figures(team, result, out)
    write_json_atomic(out / "result.json", result)
    return result


def write_messages(path: Path, messages) -> None:
    """Every broadcast of a run as plain arrays: sender, round, image, provenance."""
    from sim.dataset import write_npz

    write_npz(path, {
        "sender": np.array([m.sender for m in messages], dtype="U16"),
        "round": np.array([m.round for m in messages], dtype=np.int64),
        "image": np.array([m.vector() for m in messages], dtype=np.float32).reshape(len(messages), -1),
        "provenance": np.array([m.provenance for m in messages], dtype=np.float64).reshape(len(messages), -1),
        "sources": np.array(messages[0].sources if messages else [], dtype="U16"),
    })


def _pooled_agreement(robots) -> float | None:
    counted = sum(r["appearance_counted"] for r in robots)
    if not counted:
        return None
    return sum(r["appearance_agreement"] * r["appearance_counted"] for r in robots if r["appearance_counted"]) / counted


def write_figures(team: Team, result: dict, out: Path) -> None:
    from memory import draw_memory
    from team.figures import keyframe_montage
    from team.plots import plot_series

    for robot in team.robots:
        label = "blind robot" if robot.blind else f"{robot.name} ({ROBOT_AREAS[robot.id]})"
        draw_memory(robot.memory, out / f"{robot.name}_memory.png", own=robot.own or None,
                    title=f"{label}: {robot.memory.n_nodes_} nodes, team {result['team']}, period {result['period']}")
        keyframe_montage(robot.memory, out / f"{robot.name}_keyframes.png", title=f"{label}: one keyframe per cluster")
    rounds = team.trace["round"]
    plot_series({r.name + (" (blind)" if r.blind else ""): (rounds, team.trace["robots"][r.name]["nodes"]) for r in team.robots},
                out / "nodes_over_rounds.png", "round", "nodes in memory", "Memory size over the rounds")
    series = {r.name + (" (blind)" if r.blind else ""): (rounds, team.trace["robots"][r.name]["share_percent"]) for r in team.robots}
    series["team (sighted mean)"] = (rounds, team.trace["team_share_percent"])
    plot_series(series, out / "share_over_rounds.png", "round", "share % (nodes not from own camera)",
                f"Share percentage over the rounds (period {result['period']})")


def load_result(run_dir: Path) -> dict | None:
    """The result of a complete run, or None for a missing or half-written one."""
    path = Path(run_dir) / "result.json"
    try:
        result = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    if result.get("format") != "robot-team-result" or result.get("format_version") != RESULT_FORMAT_VERSION:
        return None
    for r in result.get("robots", []):
        if not (Path(run_dir) / f"{r['name']}_memory.npz").exists():
            return None
    return result


__all__ = ["run_team", "load_result", "BLIND_ID"]
