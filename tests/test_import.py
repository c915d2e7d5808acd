"""robot-team import: a user's own footage (videos, MCAP image topics) as a dataset."""

import base64
import json
import struct

import cv2
import numpy as np
import pytest

from conftest import run_cli

W, H = 320, 240


def _footage(seed: int, n: int) -> list:
    """n known RGB frames at 320x240: coloured blocks and a gradient, different every frame."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    ramp = np.linspace(0, 255, W, dtype=np.float64)[None, :, None]
    out = []
    for k in range(n):
        blocks = rng.integers(0, 256, (H // 20, W // 20, 3)).astype(np.float64)
        img = np.repeat(np.repeat(blocks, 20, 0), 20, 1) * 0.7 + ramp * 0.3
        out.append(np.clip(img + 2 * k, 0, 255).astype(np.uint8))
    return out


def _expected(rgb_frames) -> np.ndarray:
    from sim.simulation import preprocess

    return np.stack([preprocess(f) for f in rgb_frames])


def _write_video(path, frames, fps, fourcc):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (W, H))
    assert w.isOpened(), fourcc
    for f in frames:
        w.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    w.release()


def _decode_with_opencv(path) -> list:
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            return out
        out.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    d = tmp_path_factory.mktemp("footage")
    lab, yard, street, field = _footage(1, 40), _footage(2, 80), _footage(3, 40), _footage(7, 40)
    _write_video(d / "lab.mkv", lab, 10, "FFV1")      # lossless: frames exactly as written
    _write_video(d / "yard.avi", yard, 20, "MJPG")    # lossy and twice the rate: resampled to 10 fps
    _write_video(d / "street.mkv", street, 10, "FFV1")
    _write_video(d / "field.mkv", field, 10, "FFV1")
    return d, {"lab": lab, "yard": yard, "street": street, "field": field}


def test_videos_import_as_rendered_frames_are_preprocessed(tmp_path, videos):
    from sim.dataset import open_dataset, sha256_file, verify
    from sim.importer import import_dataset

    d, known = videos
    out = tmp_path / "ds"
    import_dataset([f"lab={d / 'lab.mkv'}", f"yard={d / 'yard.avi'}"], out, fps=10, frames=40, progress=False)
    ds = open_dataset(out)
    assert ds.imported and ds.config is None and ds.robots == [1, 2] and ds.frames == 40
    lab = ds.load(1)
    assert lab["frames"].dtype == np.uint8 and lab["frames"].shape == (40, 60, 80)
    assert np.array_equal(lab["frames"], _expected(known["lab"]))  # FFV1 is lossless: exact
    assert np.isnan(lab["poses"]).all() and np.allclose(lab["t"], np.arange(40) / 10)
    # MJPG is lossy: compared with OpenCV's own decoding of the same file, every other frame
    # (20 fps to 10); the two FFmpeg-based decoders' YUV-to-RGB conversions differ by a grey
    # level or two before the 4x area average.
    yard = ds.load(2)["frames"].astype(int)
    reference = _expected(_decode_with_opencv(d / "yard.avi")[::2][:40]).astype(int)
    assert np.abs(yard - reference).max() <= 3 and np.abs(yard - reference).mean() < 0.5
    assert np.abs(yard - _expected(known["yard"][::2][:40]).astype(int)).mean() < 4  # and close to what was filmed
    m = ds.manifest
    assert m["source"] == "imported" and m["seed"] is None and m["fps"] == 10
    assert [r["area"] for r in m["robots"]] == ["lab", "yard"]
    src = m["sources"][1]
    assert (src["name"], src["size"], src["sha256"]) == ("yard.avi", (d / "yard.avi").stat().st_size,
                                                         sha256_file(d / "yard.avi"))
    assert src["frames_read"] == 80 and src["topic"] is None and abs(src["fps"] - 20) < 0.01
    assert verify(out) == []
    res = run_cli("verify", out)
    assert res.returncode == 0 and "cannot be regenerated" in res.stdout
    data = bytearray((out / "robot2.npz").read_bytes())
    data[-100] ^= 1
    (out / "robot2.npz").write_bytes(bytes(data))
    problems = verify(out)
    assert len(problems) == 1 and problems[0].startswith("robot2:") and "checksum" in problems[0]


def test_learn_runs_on_an_imported_dataset_and_skips_place_recall(tmp_path, videos):
    from sim.importer import import_dataset

    d, _ = videos
    import_dataset([f"lab={d / 'lab.mkv'}", f"yard={d / 'yard.avi'}"], tmp_path / "train", fps=10, frames=40,
                   progress=False)
    import_dataset([f"lab={d / 'street.mkv'}", f"yard={d / 'yard.avi'}"], tmp_path / "q", fps=10, frames=40,
                   progress=False)
    from sim.dataset import open_dataset
    from team.experiments.queries import QueryError, QuerySet

    with pytest.raises(QueryError, match="held out"):  # it shares yard.avi with the training set
        QuerySet(open_dataset(tmp_path / "q"), (1, 2), training=open_dataset(tmp_path / "train"))
    import_dataset([f"lab={d / 'street.mkv'}", f"yard={d / 'field.mkv'}"], tmp_path / "q2", progress=False)
    res = run_cli("learn", tmp_path / "train", "--team", "1,2", "--period", 5, "--rounds", 60, "--loop",
                  "--no-figures", "--queries", tmp_path / "q2", "--query-stride", 2, "--out", tmp_path / "run",
                  "--quiet")
    assert res.returncode == 0, res.stderr
    assert "place recall skipped" in res.stdout
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    assert [r["area"] for r in result["robots"]] == ["lab", "yard"]
    assert result["rounds"] == 60 and result["bandwidth"]["fps"] == 10
    q = result["queries"]
    assert "place_recall_skipped" in q and q["team"]["place_recall"] == {"lab": None, "yard": None}
    assert set(q["team"]["recognition"]) == {"lab", "yard"}
    assert all(v is None for r in q["robots"].values() for v in r["place_recall"].values())


def _cdr_image(sec, nsec, frame_id, img, encoding):
    """sensor_msgs/msg/Image as ROS 2 serialises it (CDR little endian), for the test's MCAP."""
    out = bytearray(b"\x00\x01\x00\x00")

    def align(n):
        out.extend(b"\0" * ((-(len(out) - 4)) % n))

    def u32(v):
        align(4)
        out.extend(struct.pack("<I", v))

    def string(s):
        b = s.encode() + b"\0"
        u32(len(b))
        out.extend(b)

    align(4)
    out.extend(struct.pack("<iI", sec, nsec))
    string(frame_id)
    h, w = img.shape[:2]
    u32(h)
    u32(w)
    string(encoding)
    out.append(0)
    step = img.strides[0]
    u32(step)
    u32(img.nbytes)
    out.extend(img.tobytes())
    return bytes(out)


def test_mcap_image_topics_import(tmp_path):
    import foxglove
    from foxglove.channels import CompressedImageChannel, RawImageChannel
    from foxglove.messages import CompressedImage, RawImage, Timestamp
    from mcap.writer import Writer

    from sim.dataset import open_dataset
    from sim.importer import import_dataset

    a, b, c = _footage(4, 30), _footage(5, 30), _footage(6, 30)
    fox = tmp_path / "fox.mcap"
    ctx = foxglove.Context()
    with foxglove.open_mcap(fox, context=ctx):
        raw = RawImageChannel("/camera/image_raw", context=ctx)
        png = CompressedImageChannel("/camera/compressed", context=ctx)
        for k in range(30):
            ts = Timestamp(sec=100 + k // 10, nsec=(k % 10) * 100_000_000)
            when = (100 * 10 + k) * 100_000_000
            raw.log(RawImage(timestamp=ts, frame_id="cam", width=W, height=H, encoding="rgb8", step=3 * W,
                             data=a[k].tobytes()), log_time=when)
            png.log(CompressedImage(timestamp=ts, frame_id="cam", format="png",
                                    data=cv2.imencode(".png", cv2.cvtColor(b[k], cv2.COLOR_RGB2BGR))[1].tobytes()),
                    log_time=when)
    ros = tmp_path / "bag.mcap"
    with open(ros, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        sid = w.register_schema("sensor_msgs/msg/Image", "ros2msg", b"std_msgs/Header header\nuint32 height\n...")
        cid = w.register_channel("/front/image_raw", "cdr", sid)
        for k in range(30):
            bgr = np.ascontiguousarray(cv2.cvtColor(c[k], cv2.COLOR_RGB2BGR))
            w.add_message(cid, log_time=10**9 + k * 10**8, publish_time=10**9 + k * 10**8,
                          data=_cdr_image(1, k * 10**8, "front", bgr, "bgr8"))
        w.finish()

    js = tmp_path / "json.mcap"  # foxglove.RawImage in JSON (bytes as base64), mono8
    grey = [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in _footage(8, 30)]
    with open(js, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("foxglove.RawImage", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/grey", "json", sid)
        for k in range(30):
            msg = {"timestamp": {"sec": 5, "nsec": k * 10**8}, "frame_id": "g", "width": W, "height": H,
                   "encoding": "mono8", "step": W, "data": base64.b64encode(grey[k].tobytes()).decode()}
            w.add_message(cid, log_time=k, publish_time=k, data=json.dumps(msg).encode())
        w.finish()

    out = tmp_path / "ds"
    import_dataset([f"raw={fox}#/camera/image_raw", f"png={fox}#/camera/compressed",
                    f"ros={ros}#/front/image_raw", f"json={js}#/grey"], out, progress=False)
    ds = open_dataset(out)
    assert ds.frames == 30 and ds.manifest["fps"] == 10
    for r, known in ((1, a), (2, b), (3, c)):  # raw, PNG and CDR are lossless: exact
        assert np.array_equal(ds.load(r)["frames"], _expected(known)), r
    assert np.array_equal(ds.load(4)["frames"], _expected([cv2.cvtColor(g, cv2.COLOR_GRAY2RGB) for g in grey]))
    assert ds.manifest["sources"][2]["topic"] == "/front/image_raw"
    res = run_cli("learn", out, "--team", "1,2,3", "--period", 5, "--no-figures", "--out", tmp_path / "run",
                  "--quiet")
    assert res.returncode == 0, res.stderr
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    assert result["rounds"] == 30 and [r["area"] for r in result["robots"]] == ["raw", "png", "ros"]
    # Exported back to MCAP: the frames, no poses, transforms or campus (the footage has none).
    from sim.export import export_dataset

    counts = export_dataset(ds, tmp_path / "back.mcap", progress=False)
    assert counts == {f"/robot{r}/camera": 30 for r in (1, 2, 3, 4)}


def test_import_bad_input_gets_one_line(tmp_path, videos, capsys):
    from team.cli import main

    d, _ = videos
    (tmp_path / "notes.txt").write_text("not a video\n")

    def one_line(*argv, expect=""):
        code = main(["import", "--out", str(tmp_path / "ds"), "--quiet", *map(str, argv)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and expect in err[0], err
        return err[0]

    one_line("--area", f"x={tmp_path / 'notes.txt'}", expect="not a video")
    one_line("--area", f"x={tmp_path / 'none.mp4'}", expect="is not a file")
    one_line("--area", f"x={tmp_path / 'notes.txt'}#/camera", expect="not a readable MCAP")
    one_line("--area", "x", expect="NAME=SOURCE")
    one_line("--area", f"lab={d / 'lab.mkv'}", "--area", f"lab={d / 'street.mkv'}", expect="twice")
    # 20 fps against 10 fps without --fps; then 40 frames against 80 without --frames; then too many.
    one_line("--area", f"lab={d / 'lab.mkv'}", "--area", f"yard={d / 'yard.avi'}", expect="--fps")
    one_line("--area", f"lab={d / 'lab.mkv'}", "--area", f"yard={d / 'yard.avi'}", "--fps", 20,
             expect="--frames N (at most 79)")
    one_line("--area", f"lab={d / 'lab.mkv'}", "--area", f"yard={d / 'yard.avi'}", "--fps", 10, "--frames", 41,
             expect="too few frames")
    one_line(*[a for i in range(6) for a in ("--area", f"a{i}={d / 'lab.mkv'}")], expect="at most 5")
    import foxglove
    from foxglove.channels import RawImageChannel

    ctx = foxglove.Context()
    with foxglove.open_mcap(tmp_path / "f.mcap", context=ctx):
        RawImageChannel("/camera/image_raw", context=ctx)
    one_line("--area", f"x={tmp_path / 'f.mcap'}#/camera/other", expect="no such topic")
    assert not (tmp_path / "ds").exists() and not list(tmp_path.glob(".ds.*"))


@pytest.mark.parametrize("edit, key", [(lambda m: m.update(seed=3), "seed"),
                                       (lambda m: m.update(source="camera"), "source"),
                                       (lambda m: m["sources"][0].pop("sha256"), "sources[0].sha256"),
                                       (lambda m: m["robots"][0].update(id=4), "robots[0].id"),
                                       (lambda m: m.update(config={}), "config")])
def test_an_edited_imported_manifest_is_refused_naming_the_key(tmp_path, videos, edit, key):
    from sim.dataset import DatasetSchemaError, open_dataset
    from sim.importer import import_dataset

    d, _ = videos
    out = tmp_path / "ds"
    import_dataset([f"lab={d / 'lab.mkv'}"], out, progress=False)
    m = json.loads((out / "manifest.json").read_text())
    edit(m)
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetSchemaError, match=key.replace("[", r"\[").replace("]", r"\]")):
        open_dataset(out)
