"""robot-team export --profile ros2: a dataset as a ROS 2 bag, read back with rosbags' AnyReader,
and imported back (with its poses) into a dataset equal to the original."""

import math

import cv2
import numpy as np
import pytest
import yaml

from conftest import run_cli


def _messages(bag):
    """{topic: (type, [(log time, message)])} of a bag, read with rosbags' AnyReader."""
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([bag]) as reader:
        for con in reader.connections:
            out[con.topic] = (con.msgtype, [])
        for con, t, raw in reader.messages():
            out[con.topic][1].append((t, reader.deserialize(raw, con.msgtype)))
    return out


def _ns(stamp):
    return stamp.sec * 10**9 + stamp.nanosec


def test_a_dataset_exports_as_a_ros2_bag_that_anyreader_reads_back(tmp_path, small_dataset):
    from sim.rosbag import DEFAULT_START, export_bag, optical_rotation
    from sim.export import OPTICAL

    bag = tmp_path / "campus_bag"
    counts, start = export_bag(small_dataset, bag, progress=False)
    assert start == DEFAULT_START  # 2025-01-01T00:00:00Z: a simulated dataset has no recording time
    assert sorted(p.name for p in bag.iterdir()) == ["campus_bag.mcap", "metadata.yaml"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 8 and meta["storage_identifier"] == "mcap"
    assert meta["starting_time"]["nanoseconds_since_epoch"] == DEFAULT_START
    robots, n = small_dataset.robots, small_dataset.frames
    got = _messages(bag)
    expected = {"/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage"}
    for r in robots:
        expected.update({f"/robot{r}/camera/image_raw": "sensor_msgs/msg/Image",
                         f"/robot{r}/camera/camera_info": "sensor_msgs/msg/CameraInfo",
                         f"/robot{r}/odom": "nav_msgs/msg/Odometry"})
    assert {t: kind for t, (kind, _) in got.items()} == expected
    assert {t: len(m) for t, (_, m) in got.items()} == counts == {
        **{t: n for t in expected}, "/tf_static": 1}
    assert {m["topic_metadata"]["name"]: m["message_count"] for m in meta["topics_with_message_count"]} == counts
    times = small_dataset.load(robots[0])["t"]
    stamps = [DEFAULT_START + int(round(t * 1e9)) for t in times]
    for topic, (_, msgs) in got.items():
        log = [t for t, _ in msgs]
        assert log == sorted(log), topic
        heads = [_ns(m.header.stamp) if hasattr(m, "header") else _ns(m.transforms[0].header.stamp) for _, m in msgs]
        assert heads == log, topic  # each header stamp is its log time
        if topic != "/tf_static":
            assert log == stamps, topic
    for r in robots:
        data = small_dataset.load(r)
        images = [m for _, m in got[f"/robot{r}/camera/image_raw"][1]]
        assert all((m.encoding, m.width, m.height, m.step, m.header.frame_id)
                   == ("mono8", 80, 60, 80, f"robot{r}/camera") for m in images)
        assert b"".join(m.data.tobytes() for m in images) == data["frames"].tobytes()  # byte for byte the npz
        odom = [m for _, m in got[f"/robot{r}/odom"][1]]
        xy = np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for m in odom])
        yaw = np.array([2 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w) for m in odom])
        assert np.array_equal(xy, data["poses"][:, :2])
        assert np.allclose(np.angle(np.exp(1j * (yaw - data["poses"][:, 2]))), 0, atol=1e-12)
        assert all((m.header.frame_id, m.child_frame_id) == ("map", f"robot{r}/base_link") for m in odom)
        # Forward speed from the poses: the patrol drives at about 0.5 m/s, never backwards fast.
        speeds = np.array([m.twist.twist.linear.x for m in odom])
        assert 0.2 < np.median(speeds) < 1.0 and speeds.min() > -0.2
    # CameraInfo: a pinhole of the camera's vertical field of view at 80x60.
    camera = small_dataset.config.camera
    info = got["/robot1/camera/camera_info"][1][0][1]
    f = 30 / math.tan(math.radians(camera.fovy) / 2)
    assert (info.width, info.height, info.distortion_model) == (80, 60, "plumb_bob")
    assert np.allclose(info.k, [f, 0, 39.5, 0, f, 29.5, 0, 0, 1])
    assert np.allclose(info.p[[0, 2, 5, 6, 10]], [f, 39.5, f, 29.5, 1])
    # /tf: every robot's pose in map at every frame; /tf_static: map's robots' camera mounts.
    tf = got["/tf"][1][10][1]
    assert [t.child_frame_id for t in tf.transforms] == [f"robot{r}/base_link" for r in robots]
    assert np.isclose(tf.transforms[2].transform.translation.x, small_dataset.load(robots[2])["poses"][10, 0])
    (_, static), = got["/tf_static"][1]
    mount = static.transforms[0]
    assert (mount.header.frame_id, mount.child_frame_id) == ("robot1/base_link", "robot1/camera")
    assert np.isclose(mount.transform.translation.z, camera.mount_height)
    q = mount.transform.rotation
    assert np.allclose(np.abs([q.x, q.y, q.z, q.w]), np.abs(optical_rotation(camera.tilt)))
    # Untilted, the optical frame is the Foxglove export's (z forward, x right, y down).
    assert np.allclose(np.abs(optical_rotation(0.0)), np.abs(OPTICAL))
    # /tf_static is offered latched (transient local), as tf2's static broadcaster does.
    qos = next(m for m in meta["topics_with_message_count"] if m["topic_metadata"]["name"] == "/tf_static")
    assert yaml.safe_load(qos["topic_metadata"]["offered_qos_profiles"])[0]["durability"] == 1


def test_the_bag_imports_back_to_the_same_frames_and_poses(tmp_path, small_dataset):
    from sim.dataset import open_dataset
    from sim.rosbag import parse_start_time

    bag = tmp_path / "bag"
    res = run_cli("export", small_dataset.path, "--profile", "ros2", "--bag", bag, "--start-time",
                  "2024-05-01T12:00:00Z", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "ROS 2 bag" in res.stdout and "2024-05-01T12:00:00Z" in res.stdout and "ros2 bag play" in res.stdout
    areas = ["corridor_a", "corridor_b", "passageway"]
    res = run_cli("import", "--out", tmp_path / "back", "--quiet",
                  *[a for r, name in enumerate(areas, 1)
                    for a in ("--area", f"{name}={bag}#/robot{r}/camera/image_raw")],
                  "--pose-topic", "corridor_a=/robot1/odom",
                  "--pose-topic", "corridor_b=/tf@robot2/base_link", "--pose-topic", "passageway=/robot3/odom")
    assert res.returncode == 0, res.stderr
    assert "poses from /robot1/odom, /tf@robot2/base_link, /robot3/odom" in res.stdout
    back = open_dataset(tmp_path / "back")
    assert back.frames == small_dataset.frames and back.manifest["fps"] == small_dataset.manifest["fps"]
    for r in (1, 2, 3):
        mine, theirs = back.load(r), small_dataset.load(r)
        assert np.array_equal(mine["frames"], theirs["frames"])  # byte for byte
        assert np.allclose(mine["poses"][:, :2], theirs["poses"][:, :2], rtol=0, atol=1e-12)
        assert np.allclose(np.angle(np.exp(1j * (mine["poses"][:, 2] - theirs["poses"][:, 2]))), 0, atol=1e-12)
        assert np.allclose(mine["t"], theirs["t"])
    src = back.manifest["sources"]
    assert src[0]["start_ns"] == parse_start_time("2024-05-01T12:00:00Z")
    assert src[1]["pose_topic"] == "/tf@robot2/base_link"
    assert src[0]["path"] == str((bag / "bag.mcap").resolve())
    # Exported again without --start-time: stamped from its recording time, the bag's.
    res = run_cli("export", tmp_path / "back", "--profile", "ros2", "--bag", tmp_path / "again", "--quiet")
    assert res.returncode == 0 and "stamps from 2024-05-01T12:00:00Z" in res.stdout, res.stderr
    # Place recall works on it: the imported robots have poses.
    res = run_cli("learn", tmp_path / "back", "--team", "1,2,3", "--period", 10, "--no-figures",
                  "--out", tmp_path / "run", "--quiet")
    assert res.returncode == 0, res.stderr


def test_imports_bayer_and_yuv422_images_of_a_bag(tmp_path):
    """Bag images in bayer_* and yuv422 encodings, debayered and converted by OpenCV."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from sim.dataset import open_dataset
    from sim.importer import import_dataset
    from sim.rosbag import TYPESTORE, image
    from sim.simulation import preprocess

    h, w, n = 120, 160, 6
    colours = np.array([[200, 40, 90], [30, 180, 60], [90, 90, 220], [250, 250, 10], [5, 120, 140], [160, 60, 30]])
    frames = [np.broadcast_to(colours[k], (h, w, 3)).astype(np.uint8).copy() for k in range(n)]
    for k, f in enumerate(frames):
        f[:, : w // 2] //= 2  # two flat patches per frame: debayering is exact away from the edge between them
    bayer = {"bayer_rggb8": ((0, 0), (0, 1), (1, 0), (1, 1)), "bayer_bggr8": ((1, 1), (0, 1), (1, 0), (0, 0)),
             "bayer_gbrg8": ((1, 0), (0, 0), (1, 1), (0, 1)), "bayer_grbg8": ((0, 1), (0, 0), (1, 1), (1, 0))}

    def mosaic(rgb, enc):  # the camera's own pattern: which 2x2 cell holds R, G, G, B
        (ry, rx), (g1y, g1x), (g2y, g2x), (by, bx) = bayer[enc]
        out = np.empty((h, w), np.uint8)
        out[ry::2, rx::2], out[by::2, bx::2] = rgb[ry::2, rx::2, 0], rgb[by::2, bx::2, 2]
        out[g1y::2, g1x::2], out[g2y::2, g2x::2] = rgb[g1y::2, g1x::2, 1], rgb[g2y::2, g2x::2, 1]
        return out

    def uyvy(rgb):  # U Y0 V Y1: what ROS calls yuv422
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_UYVY)

    bag = tmp_path / "cams"
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {enc: writer.add_connection(f"/{enc}", "sensor_msgs/msg/Image", typestore=TYPESTORE)
                 for enc in [*bayer, "yuv422"]}
        for k, rgb in enumerate(frames):
            ns = 10**18 + k * 10**8
            for enc, conn in conns.items():
                pixels = uyvy(rgb) if enc == "yuv422" else mosaic(rgb, enc)
                msg = image(ns, "cam", pixels, enc)
                writer.write(conn, ns, TYPESTORE.serialize_cdr(msg, msg.__msgtype__))
    import_dataset([f"{enc.replace('_', '-')}={bag}#/{enc}" for enc in [*bayer, "yuv422"]], tmp_path / "ds",
                   progress=False)
    ds = open_dataset(tmp_path / "ds")
    want = np.stack([preprocess(f) for f in frames]).astype(int)
    for r in range(1, 5):  # each Bayer pattern recovers the colours (the grey image) away from the seams
        got = ds.load(r)["frames"].astype(int)
        inner = np.abs(got - want)[:, 2:-2, np.r_[2:w // 4 - 2, w // 4 + 2:w // 2 - 2]]
        assert inner.max() <= 1, (r, inner.max())
    yuv = np.abs(ds.load(5)["frames"].astype(int) - want)  # chroma at half resolution: exact on flat patches
    assert yuv[:, :, np.r_[0:w // 4 - 1, w // 4 + 1:w // 2]].max() <= 2


def test_bag_bad_input_gets_one_line_and_leaves_nothing(tmp_path, small_dataset, capsys):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from sim.rosbag import TYPESTORE, image, odometry
    from team.cli import main

    def one_line(*argv, expect=""):
        code = main([str(a) for a in argv])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and expect in err[0], err
        return err[0]

    # A bag with no image topic, an unknown encoding, a pose topic of the wrong type.
    bag = tmp_path / "odd"
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=TYPESTORE)
        cam = writer.add_connection("/cam", "sensor_msgs/msg/Image", typestore=TYPESTORE)
        for k in range(3):
            ns = 10**18 + k * 10**8
            writer.write(odom, ns, TYPESTORE.serialize_cdr(odometry(ns, "r", (k, 0.0, 0.0), (0.0, 0.0)),
                                                           "nav_msgs/msg/Odometry"))
            msg = image(ns, "cam", np.zeros((4, 4), np.uint8), "32FC1")
            writer.write(cam, ns, TYPESTORE.serialize_cdr(msg, msg.__msgtype__))
    out = tmp_path / "ds"
    one_line("import", "--quiet", "--out", out, "--area", f"a={bag}#/camera/image_raw", expect="no such topic")
    one_line("import", "--quiet", "--out", out, "--area", f"a={bag}#/odom", expect="not images")
    one_line("import", "--quiet", "--out", out, "--area", f"a={bag}#/cam", expect="'32FC1' is not supported")
    one_line("import", "--quiet", "--out", out, "--area", f"a={bag}", expect="name its image topic")
    (tmp_path / "plain").mkdir()
    one_line("import", "--quiet", "--out", out, "--area", f"a={tmp_path / 'plain'}#/cam", expect="not a ROS 2 bag")
    good = tmp_path / "good"
    res = run_cli("export", small_dataset.path, "--profile", "ros2", "--bag", good, "--quiet")
    assert res.returncode == 0, res.stderr
    one_line("import", "--quiet", "--out", out, "--area", f"a={good}#/robot1/camera/image_raw", "--pose-topic",
             "a=/robot1/camera/camera_info", expect="not a pose")
    one_line("import", "--quiet", "--out", out, "--area", f"a={good}#/robot1/camera/image_raw", "--pose-topic",
             "a=/robot1/odom@robot1/base_link", expect="not tf2_msgs/msg/TFMessage")
    one_line("import", "--quiet", "--out", out, "--area", f"a={good}#/robot1/camera/image_raw", "--pose-topic",
             "a=/tf@robot9/base_link", expect="no transform has child frame 'robot9/base_link'")
    one_line("import", "--quiet", "--out", out, "--area", f"a={good}#/robot1/camera/image_raw", "--pose-topic",
             "b=/robot1/odom", expect="not one of the --area names")
    assert not out.exists() and not list(tmp_path.glob(".ds.*"))
    # An export over an existing bag, without --force; over a directory that is no bag, ever.
    before = sorted((p.name, p.stat().st_size) for p in good.iterdir())
    one_line("export", small_dataset.path, "--profile", "ros2", "--bag", good, "--quiet", expect="--force")
    assert sorted((p.name, p.stat().st_size) for p in good.iterdir()) == before
    (tmp_path / "plain" / "notes.txt").write_text("mine")
    one_line("export", small_dataset.path, "--profile", "ros2", "--bag", tmp_path / "plain", "--force", "--quiet",
             expect="not a ROS 2 bag")
    one_line("export", small_dataset.path, "--profile", "ros2", "--mcap", tmp_path / "x.mcap", expect="--bag DIR")
    one_line("export", small_dataset.path, "--profile", "ros2", "--bag", tmp_path / "b2", "--start-time", "soon",
             expect="--start-time")
    assert not (tmp_path / "b2").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    # With --force, the old bag is replaced by a whole new one.
    res = run_cli("export", small_dataset.path, "--profile", "ros2", "--bag", good, "--force", "--start-time",
                  "1714564800", "--quiet")
    assert res.returncode == 0, res.stderr
    meta = yaml.safe_load((good / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 1714564800 * 10**9
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("text, ns", [("2024-05-01T12:00:00Z", 1714564800 * 10**9),
                                      ("2024-05-01T14:00:00+02:00", 1714564800 * 10**9),
                                      ("2024-05-01T12:00:00", 1714564800 * 10**9),
                                      ("1714564800.5", 1714564800 * 10**9 + 5 * 10**8)])
def test_start_times_are_dates_or_seconds_since_1970(text, ns):
    from sim.rosbag import parse_start_time

    assert parse_start_time(text) == ns


def test_an_imported_runs_figures_name_the_imported_areas(tmp_path, small_dataset, monkeypatch):
    from sim.dataset import open_dataset
    from sim.importer import import_dataset
    from sim.rosbag import export_bag
    from team.experiments import runner as run_module
    from team.experiments.runner import RunOptions, run_team
    from team.sources import DatasetSource
    from team.team import TeamConfig

    export_bag(small_dataset, tmp_path / "bag", progress=False)
    import_dataset([f"lab={tmp_path / 'bag'}#/robot1/camera/image_raw",
                    f"yard={tmp_path / 'bag'}#/robot2/camera/image_raw"], tmp_path / "ds", frames=60, progress=False)
    titles = []
    real = run_module.draw_memory

    def draw(memory, path, **kw):
        titles.append(kw["title"])
        return real(memory, path, **kw)

    monkeypatch.setattr(run_module, "draw_memory", draw)
    ds = open_dataset(tmp_path / "ds")
    config = TeamConfig(team=(1, 2), period=10, rounds=60)
    run_team(config, DatasetSource(ds, (1, 2), 60), tmp_path / "run", options=RunOptions(figures=True), progress=False)
    assert [t.split(":")[0] for t in titles] == ["robot1 (lab)", "robot2 (yard)"]


def _flip(path, spans, seed: int, n: int = 20) -> None:
    """Invert ``n`` bytes of a file at offsets drawn (by seed, the same every run) from
    ``spans``, a list of (start, stop) byte ranges."""
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    for k in rng.integers(0, len(spans), n):
        start, stop = spans[k]
        data[int(rng.integers(start, stop))] ^= 0xFF
    path.write_bytes(bytes(data))


def _chunk_bodies(path):
    """(start, stop) of the second half of every chunk record of an MCAP file: its compressed
    messages, wherever a file's contents put them."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 2
    return [(c.chunk_start_offset + c.chunk_length // 2, c.chunk_start_offset + c.chunk_length) for c in chunks]


def _summary_span(path):
    """(start, stop) of an MCAP file's summary section (its channel and chunk index records):
    from the footer's summary_start to the footer record (the footer read as import reads it)."""
    from mcap.reader import FOOTER_SIZE
    from mcap.stream_reader import MAGIC_SIZE

    from sim.mcapio import read_footer

    with open(path, "rb") as f:
        footer = read_footer(f)
        end = f.seek(-(FOOTER_SIZE + MAGIC_SIZE), 2)
    assert 0 < footer.summary_start < end
    return [(footer.summary_start, end)]


def test_a_damaged_bag_or_mcap_is_one_line_and_a_decoders_bug_shows_its_traceback(tmp_path, small_dataset, capsys,
                                                                                  monkeypatch):
    import shutil

    import sim.importer as importer
    from sim import export_dataset, open_dataset
    from sim.rosbag import export_bag
    from team.cli import main

    ds = open_dataset(small_dataset.path)
    bag, mcap, summary = tmp_path / "bag", tmp_path / "ds.mcap", tmp_path / "summary.mcap"
    export_bag(ds, bag, progress=False)
    export_dataset(ds, mcap, progress=False)
    shutil.copy(mcap, summary)
    bag_file = next(bag.glob("*.mcap"))
    _flip(bag_file, _chunk_bodies(bag_file), 1)
    _flip(mcap, _chunk_bodies(mcap), 2)
    _flip(summary, _summary_span(summary), 3, n=1)  # one byte of the summary, which mcap reads unchecked
    for source, what in ((f"{bag}#/robot1/camera/image_raw", "the bag is damaged"),
                         (f"{mcap}#/robot1/camera", "the file is damaged"),
                         (f"{summary}#/robot1/camera", "the file is damaged")):
        code = main(["import", "--quiet", "--out", str(tmp_path / "out"), "--area", f"a={source}"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and what in err[0], err
    assert not (tmp_path / "out").exists()

    # A file written without CRCs whose chunk holds a message of a channel its summary lacks.
    from mcap.writer import Writer

    stray = tmp_path / "stray.mcap"
    with open(stray, "wb") as f:
        writer = Writer(f, enable_crcs=False)
        writer.start()
        channel = writer.register_channel("/robot1/camera", "json", writer.register_schema("x", "jsonschema", b"{}"))
        writer.add_message(channel, 1, b"{}", 1)
        writer.add_message(channel + 98, 2, b"{}", 2)
        writer.finish()
    with pytest.raises(importer.ImportError_, match=r"the file is damaged .*channel 99, which the file's summary"):
        list(importer.topic_messages(stray, "/robot1/camera", "a"))

    # A bug in a decoder of this program is not a damaged file: it is raised as it is.
    def broken(schema, channel, store, protobuf_decoder, where):
        return "foxglove.RawImage", lambda data: 1 / 0

    monkeypatch.setattr(importer, "_mcap_decoder", broken)
    export_dataset(ds, tmp_path / "whole.mcap", progress=False)
    with pytest.raises(ZeroDivisionError):
        list(importer.topic_messages(tmp_path / "whole.mcap", "/robot1/camera", "a"))
