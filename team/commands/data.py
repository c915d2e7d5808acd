"""``robot-team dataset`` and ``robot-team verify``: record a patrol, check it regenerates."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from common.errors import InputError
from sim.config import CameraConfig, SimConfig, parse_size
from sim.dataset import record, verify
from team.commands.options import add_quiet, areas_option, finite, id_list, positive, positive_number, whole


def sim_config(args) -> SimConfig:
    w, h = parse_size(args.size)
    camera = CameraConfig(width=w, height=h, gl=args.gl, shadows=args.shadows, multisample=args.multisample)
    areas = getattr(args, "areas", None)
    robots = tuple(args.robots) if args.robots is not None else tuple(range(1, (areas or 5) + 1))
    config = SimConfig(seed=args.seed, robots=robots, frames=args.frames, fps=args.fps, camera=camera,
                       laps=getattr(args, "laps", None), areas=areas)
    config.validate()
    return config


def cmd_dataset(args) -> int:
    config = sim_config(args)
    out = record(config, Path(args.out), jobs=args.jobs, force=args.force, progress=not args.quiet)
    print(f"dataset written to {out}: {config.frames} frames x {len(config.robots)} robots "
          f"(look at {out / 'contact_sheet.png'} and {out / 'map.png'})")
    if config.laps is not None:
        from sim.dataset import open_dataset
        from sim.simulation import laps_driven

        ds = open_dataset(out)
        driven = ", ".join(f"robot {r} {laps_driven(r, ds.load(r)['poses']):.2f}" for r in ds.robots)
        print(f"laps driven (asked {config.laps:g}): {driven}")
    return 0


def cmd_verify(args) -> int:
    from sim.dataset import open_dataset

    imported = open_dataset(Path(args.dir)).imported
    problems = verify(Path(args.dir), jobs=args.jobs, progress=not args.quiet)
    if problems:
        for line in problems:
            print(line, file=sys.stderr)
        if imported:
            print(f"verify failed: {len(problems)} robot stream(s) do not match their files' checksums or their "
                  f"sources (an imported dataset is checked against the footage it came from)", file=sys.stderr)
        else:
            print(f"verify failed: {len(problems)} robot stream(s) differ from their regeneration", file=sys.stderr)
        return 1
    ds = open_dataset(Path(args.dir))
    if ds.imported:
        print(f"{args.dir} is an imported dataset, which cannot be regenerated (its frames come from footage, not "
              f"a seed): its {len(ds.robots)} robot file(s) match their checksums, and its "
              f"{len(ds.manifest['sources'])} source(s), still at their paths, match their size and sha256")
        return 0
    print(f"{args.dir}: every robot's frames are identical to a fresh regeneration from the manifest")
    return 0


def cmd_import(args) -> int:
    from sim.importer import import_dataset

    manifest = import_dataset(args.area, Path(args.out), fps=args.fps, frames=args.frames, force=args.force,
                              progress=not args.quiet, pose_topics=args.pose_topic or ())
    areas = ", ".join(f"robot {r['id']} = {r['area']} ({s['name']}{'#' + s['topic'] if s['topic'] else ''}, "
                      f"{s['frames_read']} frames read)" for r, s in zip(manifest["robots"], manifest["sources"]))
    posed = [s["area"] for s in manifest["sources"] if "pose_topic" in s]
    if not posed:
        poses = "no poses (place recall is skipped on it; name a pose topic with --pose-topic NAME=TOPIC)"
    elif len(posed) < len(manifest["sources"]):
        poses = f"poses for {', '.join(posed)} only (place recall is skipped on it)"
    else:
        from sim.dataset import open_dataset

        ds = open_dataset(args.out)
        missing = sum(int(np.isnan(ds.load(r)["poses"][:, 0]).sum()) for r in ds.robots)
        poses = "poses from " + ", ".join(s["pose_topic"] for s in manifest["sources"]) + (
            f" ({missing} frames outside the poses' time range have none)" if missing else "")
    print(f"dataset imported to {args.out}: {manifest['frames']} frames at {manifest['fps']:g} fps x "
          f"{len(manifest['robots'])} robots: {areas}; {poses}")
    return 0


def export_profile(args) -> str:
    """The export's profile: ``--profile``, else ros2 with ``--bag`` and foxglove with ``--mcap``;
    one line when the options do not fit together."""
    profile = args.profile or ("ros2" if args.bag and not args.mcap else "foxglove")
    if profile == "ros2":
        if args.mcap or not args.bag:
            raise InputError("--profile ros2 writes a ROS 2 bag directory: give --bag DIR (not --mcap)")
    elif args.bag or not args.mcap:
        raise InputError("the foxglove profile (the default) writes an MCAP file: give --mcap FILE, or "
                         "--profile ros2 --bag DIR for a ROS 2 bag")
    return profile


def cmd_export(args) -> int:
    import os
    import time

    from sim.rosbag import iso, parse_start_time
    from team.experiments.export import export, export_ros2
    from team.view import LAYOUT_FILE

    profile = export_profile(args)
    start_ns = parse_start_time(args.start_time) if args.start_time is not None else None
    start = time.perf_counter()
    if profile == "ros2":
        kind, counts, first = export_ros2(args.source, args.bag, previews=args.previews, force=args.force,
                                          start=start_ns, progress=not args.quiet)
        size = sum(p.stat().st_size for p in Path(args.bag).iterdir() if p.is_file())
        topics = ", ".join(f"{t} {n}" for t, n in sorted(counts.items()))
        print(f"{kind} {args.source} exported to the ROS 2 bag {args.bag}: {sum(counts.values())} messages, "
              f"{size / 2**20:.1f} MiB in {time.perf_counter() - start:.1f} s, stamps from {iso(first)} ({topics}); "
              f"play it with 'ros2 bag play {args.bag}'")
        return 0
    kind, counts = export(args.source, args.mcap, previews=args.previews, force=args.force, progress=not args.quiet,
                          start=start_ns, with_dataset=args.with_dataset, every=args.every)
    size = os.path.getsize(args.mcap)
    topics = ", ".join(f"{t} {n}" for t, n in sorted(counts.items()))
    print(f"{kind} {args.source} exported to {args.mcap}: {sum(counts.values())} messages, {size / 2**20:.1f} MiB "
          f"in {time.perf_counter() - start:.1f} s ({topics}); open it in Foxglove (File > Open local file) "
          f"with the layout {LAYOUT_FILE}")
    return 0


def add_sim_options(p, frames_default=2500):
    p.add_argument("--seed", type=whole("--seed", 0), default=0, help="run seed: derives every random stream (default 0)")
    p.add_argument("--frames", type=positive("--frames"), default=frames_default,
                   help=f"frames per robot (default {frames_default})")
    p.add_argument("--robots", type=id_list("--robots"), default=None,
                   help="robot ids, e.g. 1,2,3 or 1-3,7 (default every robot of the campus)")
    areas_option(p)
    p.add_argument("--size", default="320x240", help="render size WxH before preprocessing to 80x60 (default 320x240)")
    p.add_argument("--fps", type=finite("--fps"), default=10.0, help="frames per second of simulated time (default 10)")
    p.add_argument("--gl", default="egl", choices=["egl", "osmesa"], help="headless GL backend (default egl)")
    p.add_argument("--shadows", action="store_true", help="render shadows (25-30x slower on a software renderer)")
    p.add_argument("--multisample", action="store_true", help="multisampled rendering (slower)")


def add_commands(sub) -> None:
    p = sub.add_parser("dataset", help="record the headless patrol into a dataset directory")
    p.add_argument("--out", required=True, help="dataset directory to create")
    add_sim_options(p)
    p.add_argument("--laps", type=positive_number("--laps"), default=None,
                   help="laps of its route each robot drives over the recording, e.g. 1 or 0.5 (default: "
                        "the patrol's own speed, 0.5 m/s)")
    p.add_argument("--jobs", type=positive("--jobs"), default=None, help="processes to render with (default: up to 2)")
    p.add_argument("--force", action="store_true", help="replace an existing dataset at --out (only a dataset)")
    add_quiet(p)
    p.set_defaults(func=cmd_dataset, paths=("out",))

    p = sub.add_parser("verify", help="regenerate a dataset from its manifest and compare")
    p.add_argument("dir", help="dataset directory")
    p.add_argument("--jobs", type=positive("--jobs"), default=None)
    add_quiet(p)
    p.set_defaults(func=cmd_verify, paths=("dir",))

    p = sub.add_parser("import", help="make a dataset of your own footage: one robot per --area NAME=SOURCE")
    p.add_argument("--out", required=True, help="dataset directory to create")
    p.add_argument("--area", action="append", required=True, metavar="NAME=SOURCE",
                   help="an area and its footage: a video file (mp4, avi, mkv), a ROS 2 bag's BAG_DIR#/topic or "
                        "FILE.mcap#/topic of sensor_msgs/Image, CompressedImage or foxglove.RawImage, "
                        "CompressedImage; repeat per robot")
    p.add_argument("--pose-topic", action="append", default=None, metavar="NAME=TOPIC",
                   help="the topic of area NAME's bag or MCAP file with its robot's pose: nav_msgs/Odometry, "
                        "PoseStamped, PoseWithCovarianceStamped, foxglove.PoseInFrame, or a tf topic and the "
                        "robot's frame, NAME=/tf@base_link (default: no poses)")
    p.add_argument("--fps", type=finite("--fps"), default=None,
                   help="resample every source to this many frames per second (default: their common rate)")
    p.add_argument("--frames", type=positive("--frames"), default=None,
                   help="keep the first N frames of each source (default: all; they must then be as long)")
    p.add_argument("--force", action="store_true", help="replace an existing dataset at --out (only a dataset)")
    add_quiet(p)
    p.set_defaults(func=cmd_import, paths=("out",))

    p = sub.add_parser("export", help="write a dataset or a run as an MCAP file for Foxglove, or a dataset as a "
                                      "ROS 2 bag")
    p.add_argument("source", help="a dataset directory (robot-team dataset) or a run directory (robot-team learn)")
    p.add_argument("--profile", choices=("foxglove", "ros2"), default=None,
                   help="foxglove (the default): an MCAP file of Foxglove's messages (--mcap); ros2: a ROS 2 bag "
                        "directory of sensor_msgs, nav_msgs and tf2_msgs (--bag), for a dataset")
    p.add_argument("--mcap", default=None, help="the MCAP file to write (the foxglove profile)")
    p.add_argument("--bag", default=None, help="the ROS 2 bag directory to write (the ros2 profile)")
    p.add_argument("--start-time", default=None, metavar="TIME",
                   help="the first frame's stamp: a date-time (2024-05-01T12:00:00Z) or seconds since 1970 "
                        "(default: ros2, the dataset's recording time, else 2025-01-01T00:00:00Z; foxglove, the "
                        "dataset's own time from 0)")
    p.add_argument("--with-dataset", default=None, metavar="DATASET",
                   help="a run's dataset, for its cameras, poses and memories over time (default: the one its "
                        "result.json names; checked by its checksum)")
    p.add_argument("--every", type=positive("--every"), default=None, metavar="N",
                   help="rounds between a run's memory snapshots (/robot<i>/memory/nodes; default 10)")
    p.add_argument("--previews", action="store_true",
                   help="a dataset's render-size RGB too, decoded from its preview videos")
    p.add_argument("--force", action="store_true", help="replace an existing --mcap file or --bag directory")
    add_quiet(p)
    p.set_defaults(func=cmd_export, paths=("source", "mcap", "bag", "with_dataset"))
