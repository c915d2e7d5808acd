"""Speed of the headless campus: physics, cameras, real-time factor, a whole dataset.

    .venv/bin/python benchmarks/bench_sim.py [--frames 2500] [--skip-dataset] [--areas 5,20,50 [--areas-only]]

Prints, for the 5-robot patrol: physics steps per second (bare mj_step and with the
patrol controllers), camera frames per second at 320x240 and at 80x60 render size, each
camera's render time with its render groups against its own area's group alone,
the real-time factor, and the wall time of recording a dataset on one process and on
two (the baseline and the ratio, measured in the same run).

A recording against its floor (issue 26, target 2; ``--floor-frames``, best of ``--repeats``,
interleaved): the floor is the CPU seconds per tick of the patrol itself (physics, patrol
control, the 5 cameras at the dataset's render size and their preprocessing to 80x60 grey:
``CampusSim.frames`` and ``preprocess``, in this process); beside it, ``sim.dataset.record``
of the same config on one process (in this process: its CPU clock) with and without its H.264
previews. The ratios recording / floor are printed against the target of 1.3x, with the load
average.

For campuses of N areas (``--areas``, one robot each): the build (MJCF, compile with and
without the areas' textures shared, renderer), the textures on the GPU, one tick's physics
and patrol control, and each tick's rendering at 320x240 with the culling against drawing
every area, frame by frame alternated on the same patrol (``bench_areas``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim.gl import setup_gl  # noqa: E402

setup_gl("egl")

from sim.config import CameraConfig, SimConfig  # noqa: E402
from sim.dataset import record  # noqa: E402
from sim.simulation import CampusSim, preprocess  # noqa: E402


def bench_physics(ticks: int = 200) -> tuple[float, float]:
    import mujoco

    sim = CampusSim(SimConfig(seed=0), render=())
    n = ticks * sim.config.steps_per_frame
    start = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(sim.model, sim.data)
    bare = n / (time.perf_counter() - start)
    start = time.perf_counter()
    for _ in range(ticks):
        sim.advance()
    controlled = n / (time.perf_counter() - start)
    return bare, controlled


def bench_cameras(width: int, height: int, ticks: int = 40) -> float:
    sim = CampusSim(SimConfig(seed=0, camera=CameraConfig(width=width, height=height)))
    sim.capture()
    start = time.perf_counter()
    for _ in range(ticks):
        for f in sim.capture():
            preprocess(f.rgb)
    fps = ticks * len(sim.robot_ids) / (time.perf_counter() - start)
    sim.close()
    return fps


def bench_render_sets(ticks: int = 40) -> dict:
    """Per camera, render seconds per frame at 320x240 with its own area's group only (the
    culling of the walled-off boxes before the campus was one place), with its render
    groups (its own and the neighbours' it sees into) and with every area's group,
    alternated frame by frame along the patrol so that all three see the same load."""
    import mujoco

    from sim.areas import area_by_name, area_of_robot, render_groups

    sim = CampusSim(SimConfig(seed=0))
    options = {}
    for rid in sim.robot_ids:
        name = area_of_robot(rid).name
        every = [area_by_name(a).group for a in ("corridor_a", "corridor_b", "passageway", "car_park", "road")]
        for kind, groups in (("own", [area_by_name(name).group]), ("set", render_groups(name)), ("all", every)):
            opt = mujoco.MjvOption()
            opt.geomgroup[:] = 0
            for g in groups:
                opt.geomgroup[g] = 1
            options[rid, kind] = opt
    spent = {key: 0.0 for key in options}
    kinds = ("own", "set", "all")
    for tick in range(ticks):
        for rid in sim.robot_ids:
            for i in range(3):  # the order rotates: the first render after a step is the slowest
                kind = kinds[(tick + i) % 3]
                start = time.perf_counter()
                sim.renderer.update_scene(sim.data, camera=f"robot{rid}/eye", scene_option=options[rid, kind])
                sim.renderer.render()
                spent[rid, kind] += time.perf_counter() - start
        sim.advance()
    sim.close()
    return {rid: tuple(spent[rid, kind] / ticks for kind in ("own", "set", "all")) for rid in sim.robot_ids}


def _patrol_seconds(ticks: int, clock=time.perf_counter, config: SimConfig | None = None) -> float:
    """Seconds (by ``clock``) of ``ticks`` ticks of the 5-robot patrol of ``config`` (default
    ``SimConfig(seed=0)``): physics, control, 5 cameras and their preprocessing, nothing
    written (the campus's build not counted)."""
    sim = CampusSim(config or SimConfig(seed=0))
    start = clock()
    for tick in sim.frames(ticks):
        for f in tick:
            preprocess(f.rgb)
    elapsed = clock() - start
    sim.close()
    return elapsed


def _record_seconds(frames: int, jobs: int, previews: bool = True, clock=time.perf_counter) -> float:
    """Seconds (by ``clock``) of ``sim.dataset.record`` of a 5-robot ``frames``-frame dataset."""
    with tempfile.TemporaryDirectory() as tmp:
        start = clock()
        record(SimConfig(seed=0, frames=frames), Path(tmp) / "ds", jobs=jobs, previews=previews, progress=False)
        return clock() - start


def bench_pipeline(ticks: int = 100) -> float:
    """Simulated seconds per wall second: physics, control, 5 cameras and preprocessing."""
    return ticks / SimConfig(seed=0).fps / _patrol_seconds(ticks)


def bench_dataset(frames: int, jobs: int) -> float:
    return _record_seconds(frames, jobs)


def _floor_tick(frames: int) -> float:
    """CPU seconds per tick of the patrol a recording films: physics, control, 5 cameras
    and their preprocessing, nothing written."""
    return _patrol_seconds(frames, time.process_time, SimConfig(seed=0, frames=frames)) / frames


def _recording_tick(frames: int, previews: bool) -> float:
    """CPU seconds per tick of ``record`` on one process (this one), with or without previews."""
    return _record_seconds(frames, 1, previews, time.process_time) / frames


def bench_recording_floor(frames: int, repeats: int) -> dict:
    """Best of ``repeats`` (interleaved) CPU seconds per tick: the floor, a recording with
    previews and one without."""
    best = {"floor": float("inf"), "previews": float("inf"), "data": float("inf")}
    for _ in range(repeats):
        best["floor"] = min(best["floor"], _floor_tick(frames))
        best["previews"] = min(best["previews"], _recording_tick(frames, True))
        best["data"] = min(best["data"], _recording_tick(frames, False))
    return best


def print_recording_floor(frames: int, repeats: int, target: float = 1.3) -> None:
    load = os.getloadavg()[0]
    b = bench_recording_floor(frames, repeats)
    floor = b["floor"]
    print(f"recording against its floor ({frames} ticks of 5 robots, one process, CPU seconds, best of {repeats}, "
          f"load average {load:.1f} before, {os.getloadavg()[0]:.1f} after):")
    print(f"  floor (physics, control, 5 cameras, preprocessing): {floor * 1e3:.1f} ms per tick")
    for key, what in (("data", "recorded without previews"), ("previews", "recorded with H.264 previews")):
        ratio = b[key] / floor
        print(f"  {what}: {b[key] * 1e3:.1f} ms per tick, {ratio:.2f}x the floor "
              f"(target <= {target}x: {'met' if ratio <= target else 'not met'})")


def bench_areas(n: int, ticks: int = 6) -> dict:
    """A campus of ``n`` areas: build times (s), textures, physics per tick, and render ms per
    tick (all ``n`` cameras, 320x240) culled and drawing everything, alternated."""
    import mujoco
    import numpy as np

    from sim.areas import HIDDEN_GROUP
    from sim.simulation import simulation_streams
    from sim.world import Campus

    config = SimConfig(seed=0, areas=None if n == 5 else n, robots=tuple(range(1, n + 1)), frames=ticks)
    out = {"n": n}
    start = time.perf_counter()
    campus = Campus(config, simulation_streams(config)["campus"])
    out["mjcf"] = time.perf_counter() - start
    for share in (False, True):
        start = time.perf_counter()
        model = campus.compile(share_textures=share)
        out["compile_shared" if share else "compile_copies"] = time.perf_counter() - start
        texture_bytes = int(np.sum(model.tex_width * model.tex_height * model.tex_nchannel))
        out["textures_shared" if share else "textures_copies"] = (model.ntex, texture_bytes)
    start = time.perf_counter()
    sim = CampusSim(config)
    out["sim"] = time.perf_counter() - start  # the whole build: MJCF, compile, controllers, renderer, culling
    out["ngeom"] = sim.model.ngeom
    every = mujoco.MjvOption()
    every.geomgroup[:] = 1
    every.geomgroup[HIDDEN_GROUP] = 0
    out["drawn"] = float(np.mean([np.mean(g == 0) for g in sim.draw_groups.values()]))
    from sim.simulation import in_view

    physics = 0.0
    spent = {"all": 0.0, "areas": 0.0, "view": 0.0}
    modes = tuple(spent)
    in_sight = []
    for tick in range(ticks):
        for i, rid in enumerate(sim.robot_ids):
            cam = sim._cam_ids[rid]
            for k in range(3):  # the order rotates tick by tick
                mode = modes[(k + tick) % 3]
                start = time.perf_counter()
                if mode == "all":
                    sim.renderer.update_scene(sim.data, camera=f"robot{rid}/eye", scene_option=every)
                else:
                    if mode == "areas":  # culled by area only (what each camera may ever see)
                        sim.model.geom_group[:] = sim.draw_groups[rid]
                    else:  # and by its view this tick (CampusSim.capture)
                        drawn = sim.draw_masks[rid] & in_view(sim.model, sim.data, cam, sim._aspect)
                        sim.model.geom_group[:] = np.where(drawn, 0, HIDDEN_GROUP)
                        in_sight.append(float(np.mean(drawn)))
                    sim.renderer.update_scene(sim.data, camera=f"robot{rid}/eye", scene_option=sim.scene_option)
                    sim.model.geom_group[:] = sim._groups
                sim.renderer.render()
                spent[mode] += time.perf_counter() - start
        start = time.perf_counter()
        sim.advance()
        physics += time.perf_counter() - start
    sim.close()
    out["physics_tick"] = physics / ticks
    out["areas_tick"] = spent["areas"] / ticks
    out["culled_tick"] = spent["view"] / ticks
    out["all_tick"] = spent["all"] / ticks
    out["in_sight"] = float(np.mean(in_sight))
    return out


def print_areas(ns) -> None:
    for n in ns:
        r = bench_areas(n)
        (nt_c, b_c), (nt_s, b_s) = r["textures_copies"], r["textures_shared"]
        print(f"campus of {n} areas ({r['ngeom']} geoms): build {r['sim']:.2f} s (MJCF {r['mjcf']:.2f} s, compile "
              f"{r['compile_shared']:.2f} s with textures shared against {r['compile_copies']:.2f} s with a copy "
              f"per area); textures {nt_s} ({b_s / 2**20:.1f} MiB) against {nt_c} ({b_c / 2**20:.1f} MiB)")
        print(f"  one tick (0.1 s): physics and patrol control {r['physics_tick'] * 1e3:.1f} ms; rendering {n} cameras "
              f"at 320x240 {r['culled_tick'] * 1e3:.0f} ms culled by area and view ({100 * r['in_sight']:.0f}% of the "
              f"geoms drawn on average), {r['areas_tick'] * 1e3:.0f} ms by area only ({100 * r['drawn']:.0f}%), "
              f"{r['all_tick'] * 1e3:.0f} ms drawing every area: {r['all_tick'] / r['culled_tick']:.2f}x and "
              f"{r['all_tick'] / r['areas_tick']:.2f}x; {r['culled_tick'] / n * 1e3:.2f} ms per frame culled against "
              f"{r['all_tick'] / n * 1e3:.2f}; real time needs the tick under 100 ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2500, help="frames per robot of the dataset timing")
    parser.add_argument("--skip-dataset", action="store_true")
    parser.add_argument("--areas", default="5,20,50", help="campus sizes of the areas benchmark (default 5,20,50)")
    parser.add_argument("--areas-only", action="store_true", help="only the campuses of --areas")
    parser.add_argument("--floor-frames", type=int, default=500,
                        help="ticks of the recording-against-its-floor timing (default 500)")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many for the floor timing (default 3)")
    parser.add_argument("--floor-only", action="store_true", help="only the recording against its floor")
    args = parser.parse_args()
    ns = [int(v) for v in args.areas.split(",") if v]
    if args.areas_only:
        print_areas(ns)
        return 0
    if args.floor_only:
        print_recording_floor(args.floor_frames, args.repeats)
        return 0

    bare, controlled = bench_physics()
    print(f"physics, 5 robots + campus: {bare:,.0f} mj_step/s bare, {controlled:,.0f} steps/s with patrol control "
          f"(timestep 5 ms: real-time factor {controlled * 0.005:.0f}x without cameras)")
    big = bench_cameras(320, 240)
    small = bench_cameras(80, 60)
    print(f"cameras: {big:.0f} frames/s at 320x240, {small:.0f} frames/s at 80x60 "
          f"(80x60 is {small / big:.2f}x faster), one process")
    from sim.areas import area_of_robot

    sets = bench_render_sets()
    for rid, (own, full, every) in sets.items():
        print(f"  robot {rid} ({area_of_robot(rid).name}): {own * 1e3:.2f} ms/frame drawing its own area only, "
              f"{full * 1e3:.2f} ms with the neighbours it sees into ({full / own:.2f}x), "
              f"{every * 1e3:.2f} ms drawing every area ({every / own:.2f}x)")
    own, full, every = (sum(t[k] for t in sets.values()) for k in range(3))
    print(f"cameras' render groups: {full / own:.2f}x the cost of drawing each camera's own area only, "
          f"drawing every area {every / full:.2f}x the render groups' (5 cameras, 320x240, alternated frame by frame)")
    rtf = bench_pipeline()
    print(f"whole patrol (physics + 5 cameras at 320x240 + preprocessing), one process: real-time factor {rtf:.2f}x "
          f"({rtf * 10:.1f} ticks/s)")
    print_areas(ns)
    print_recording_floor(args.floor_frames, args.repeats)
    if not args.skip_dataset:
        one = bench_dataset(args.frames, jobs=1)
        two = bench_dataset(args.frames, jobs=2)
        print(f"dataset of 5 robots x {args.frames} frames (npz, mp4, sheet, map): {one:.1f} s on 1 process, "
              f"{two:.1f} s on 2 processes (speed-up {one / two:.2f}x; target <= 90 s for 2500 frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
