"""A dataset as an MCAP recording for Foxglove (or any MCAP viewer), with foxglove-sdk.

Topics (every message's log time and header timestamp is the dataset's own time ``t``, in
nanoseconds from 0):

- ``/robot<i>/camera``: ``foxglove.RawImage`` ``mono8`` 80x60, the frames exactly as the
  memories learn them (byte for byte the npz's), frame ``robot<i>/camera``;
- ``/robot<i>/camera/preview`` (with ``previews=True``): ``foxglove.RawImage`` ``rgb8`` at
  render size, decoded from the ``robot<i>.mp4`` preview (the dataset keeps no other RGB:
  these are the lossy H.264 or mp4v frames, not the renderer's pixels);
- ``/robot<i>/pose``: ``foxglove.PoseInFrame`` in frame ``campus`` (x, y on the ground, yaw
  about z); a frame without a pose (an imported dataset's NaN) has none;
- ``/tf``: ``foxglove.FrameTransform`` ``campus -> robot<i>`` at every posed frame, and once
  ``robot<i> -> robot<i>/camera`` (the mount height, the optical axes: z forward, x right,
  y down; not for an imported dataset, whose mount is unknown);
- ``/campus``: one ``foxglove.SceneUpdate`` at the first time: each area's outline (the
  manifest's ``campus.areas.NAME.polygon`` when the manifest has that block, else the area's
  rectangular bounds from ``sim.areas`` and ``sim.world``), its route and its name. An
  imported dataset has no campus plan and no ``/campus``.

The manifest's identity (sha256) and seed go into the file's metadata record ``dataset``.
"""

from __future__ import annotations

import math

import numpy as np

from common.errors import InputError
from sim.config import PREPROCESSED_SHAPE
from sim.mcapio import McapOut, check_mcap_path, ns, timestamp, yaw_quaternion

CAMPUS_FRAME = "campus"
OPTICAL = (-0.5, 0.5, -0.5, 0.5)  # x, y, z, w: camera optical frame (z fwd, x right, y down) in the robot's


class ExportError(InputError):
    """Something that cannot be exported as asked (the message says why and what to do)."""


def is_imported(ds) -> bool:
    return ds.manifest.get("source") == "imported"


def area_outlines(manifest: dict) -> dict:
    """area name -> (outline [K, 2] campus x, y, route [M, 2] or None), for the campus plan."""
    from sim.areas import area_count, area_specs
    from sim.gl import setup_gl

    setup_gl()  # sim.world loads dm_control, and so mujoco: headless, not its default GLFW
    from sim.world import area_class

    out = {}
    campus = manifest.get("campus")  # validated by open_dataset: {"areas": {NAME: {"polygon": ...}}, ...}
    polygons = {}
    if isinstance(campus, dict):
        polygons = {name: np.asarray(entry["polygon"], dtype=float).reshape(-1, 2)
                    for name, entry in campus["areas"].items()}
    config = manifest.get("config")
    n = config.get("areas") if isinstance(config, dict) else None  # a campus of N areas (validated)
    try:
        area_count(n)
    except ValueError:
        n = None
    for spec in area_specs(n):
        cls = area_class(spec.kind)
        ox, oy = spec.origin
        route = cls.make_route() + np.asarray(spec.origin)
        if spec.name in polygons:
            outline = polygons[spec.name]
        else:
            w = cls.width / 2
            outline = np.array([(ox, oy - w), (ox + cls.length, oy - w), (ox + cls.length, oy + w), (ox, oy + w)])
        out[spec.name] = (outline, route)
    return out


def _campus_update(manifest: dict, t0: float):
    from foxglove.messages import (Color, LinePrimitive, LinePrimitiveLineType, Point3, Pose, Quaternion,
                                   SceneEntity, SceneUpdate, TextPrimitive, Vector3)
    from sim.areas import area_by_name

    def points(xy, z=0.02):
        return [Point3(x=float(x), y=float(y), z=z) for x, y in xy]

    ident = Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
    entities = []
    for name, (outline, route) in area_outlines(manifest).items():
        b, g, r = area_by_name(name).colour_bgr
        colour = Color(r=r / 255, g=g / 255, b=b / 255, a=1.0)
        centre = outline.mean(axis=0)
        entities.append(SceneEntity(
            timestamp=timestamp(t0), frame_id=CAMPUS_FRAME, id=f"area/{name}", frame_locked=False,
            lines=[LinePrimitive(type=LinePrimitiveLineType.LineLoop, pose=ident, thickness=0.15,
                                 scale_invariant=False, points=points(outline),
                                 color=Color(r=0.2, g=0.2, b=0.2, a=1.0)),
                   LinePrimitive(type=LinePrimitiveLineType.LineLoop, pose=ident, thickness=0.08,
                                 scale_invariant=False, points=points(route, 0.05), color=colour)],
            texts=[TextPrimitive(pose=Pose(position=Vector3(x=float(centre[0]), y=float(centre[1]), z=1.0),
                                           orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                                 billboard=True, font_size=14.0, scale_invariant=True,
                                 color=Color(r=0.0, g=0.0, b=0.0, a=1.0), text=name)]))
    return SceneUpdate(entities=entities)


def _preview_frames(ds, robot: int):
    """A generator of ``robot``'s preview frames (RGB at render size), checked to exist."""
    from sim.video import read_frames

    entry = ds._entry(robot)
    path = ds.path / entry.get("preview", f"robot{robot}.mp4")
    if not path.is_file():
        raise ExportError(f"--previews: {path} is missing (the dataset was recorded without previews): "
                          f"export without --previews, or record the dataset again")
    return read_frames(path)


def export_dataset(ds, path, previews: bool = False, force: bool = False, progress: bool = True) -> dict:
    """Write dataset ``ds`` (a :class:`sim.dataset.Dataset`) to the MCAP file ``path``;
    returns the number of messages per topic."""
    from foxglove.channels import FrameTransformChannel, PoseInFrameChannel, RawImageChannel, SceneUpdateChannel
    from foxglove.messages import FrameTransform, Pose, PoseInFrame, Quaternion, RawImage, Vector3
    from tqdm import tqdm

    path = check_mcap_path(path, force)
    imported = is_imported(ds)
    if previews and imported:
        raise ExportError(f"--previews: {ds.path} is an imported dataset, which keeps no previews: "
                          f"export without --previews")
    robots = ds.robots
    data = {r: ds.load(r) for r in robots}
    times = data[robots[0]]["t"]
    h, w = PREPROCESSED_SHAPE
    mount = None if imported else float(ds.config.camera.mount_height)  # footage: the mount is unknown
    counts = {}
    streams = {r: _preview_frames(ds, r) for r in robots} if previews else {}
    bar = tqdm(total=ds.frames * len(robots), desc=f"export {ds.path.name}", unit="frame",
               disable=not progress, dynamic_ncols=True, leave=False)

    def count(topic):
        counts[topic] = counts.get(topic, 0) + 1

    try:
        with McapOut(path) as out:
            out.metadata("dataset", {"path": str(ds.path), "manifest_sha256": ds.identity,
                                     "seed": ds.manifest.get("seed"), "frames": ds.frames,
                                     "fps": ds.manifest["fps"], "source": ds.manifest.get("source", "simulated")})
            tf = out.channel("/tf", FrameTransformChannel)
            t0 = float(times[0])
            if not imported:
                out.channel("/campus", SceneUpdateChannel).log(_campus_update(ds.manifest, t0), log_time=ns(t0))
                count("/campus")
            for r in robots if mount is not None else ():  # the static camera mount, at the first time
                tf.log(FrameTransform(timestamp=timestamp(t0), parent_frame_id=f"robot{r}",
                                      child_frame_id=f"robot{r}/camera",
                                      translation=Vector3(x=0.0, y=0.0, z=mount),
                                      rotation=Quaternion(x=OPTICAL[0], y=OPTICAL[1], z=OPTICAL[2], w=OPTICAL[3])),
                       log_time=ns(t0))
                count("/tf")
            cams = {r: out.channel(f"/robot{r}/camera", RawImageChannel) for r in robots}
            pose_ch = {r: out.channel(f"/robot{r}/pose", PoseInFrameChannel) for r in robots}
            prev_ch = {r: out.channel(f"/robot{r}/camera/preview", RawImageChannel) for r in streams}
            for k in range(ds.frames):
                t = float(times[k])
                stamp, when = timestamp(t), ns(t)
                for r in robots:
                    frame = data[r]["frames"][k]
                    cams[r].log(RawImage(timestamp=stamp, frame_id=f"robot{r}/camera", width=w, height=h,
                                         encoding="mono8", step=w, data=frame.tobytes()), log_time=when)
                    count(f"/robot{r}/camera")
                    if r in streams:
                        rgb = next(streams[r], None)
                        if rgb is None:
                            raise ExportError(f"--previews: robot{r}'s preview has {k} frames, the dataset "
                                              f"{ds.frames}: record the dataset again, or export without --previews")
                        rh, rw = rgb.shape[:2]
                        prev_ch[r].log(RawImage(timestamp=stamp, frame_id=f"robot{r}/camera", width=rw, height=rh,
                                                encoding="rgb8", step=3 * rw, data=rgb.tobytes()), log_time=when)
                        count(f"/robot{r}/camera/preview")
                    x, y, yaw = (float(v) for v in data[r]["poses"][k])
                    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
                        continue
                    q = yaw_quaternion(yaw)
                    pose_ch[r].log(PoseInFrame(timestamp=stamp, frame_id=CAMPUS_FRAME,
                                               pose=Pose(position=Vector3(x=x, y=y, z=0.0), orientation=q)),
                                   log_time=when)
                    count(f"/robot{r}/pose")
                    tf.log(FrameTransform(timestamp=stamp, parent_frame_id=CAMPUS_FRAME, child_frame_id=f"robot{r}",
                                          translation=Vector3(x=x, y=y, z=0.0), rotation=q), log_time=when)
                    count("/tf")
                bar.update(len(robots))
    finally:
        bar.close()
    return counts
