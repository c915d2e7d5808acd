"""Previews a browser plays: H.264 in MP4 (yuv420p, +faststart) through PyAV, mp4v otherwise."""

import json

import numpy as np

from sim.config import SimConfig


def _moov_before_mdat(path) -> bool:
    """Whether the MP4's top-level ``moov`` box comes before its ``mdat`` (faststart)."""
    data = path.read_bytes()
    order, at = [], 0
    while at + 8 <= len(data):
        size = int.from_bytes(data[at:at + 4], "big")
        order.append(data[at + 4:at + 8])
        if size < 8:
            break
        at += size
    return b"moov" in order and b"mdat" in order and order.index(b"moov") < order.index(b"mdat")


def test_previews_are_h264_mp4_with_every_frame(tmp_path):
    from sim.dataset import open_dataset, record
    from sim.video import probe, read_frames

    out = tmp_path / "ds"
    record(SimConfig(seed=2, frames=30, robots=(1, 3)), out, jobs=1, progress=False)
    ds = open_dataset(out)
    assert ds.manifest["previews"]["codec"] == "h264" and ds.manifest["previews"]["pix_fmt"] == "yuv420p"
    for r in (1, 3):
        path = out / f"robot{r}.mp4"
        info = probe(path)
        assert info == {"codec": "h264", "frames": 30, "width": 320, "height": 240, "pix_fmt": "yuv420p"}
        assert _moov_before_mdat(path)
        # The preview shows what the camera saw: its frames, preprocessed, are close to the data.
        from sim.simulation import preprocess

        grey = np.stack([preprocess(f) for f in read_frames(path)])
        diff = np.abs(grey.astype(int) - ds.load(r)["frames"].astype(int))
        assert diff.mean() < 4.0, diff.mean()
    # The previews imported as footage (robot-team import) are those frames.
    from sim.importer import import_dataset

    import_dataset([f"a={out / 'robot1.mp4'}", f"b={out / 'robot3.mp4'}"], tmp_path / "imported", progress=False)
    imported = open_dataset(tmp_path / "imported")
    assert imported.frames == 30 and imported.manifest["fps"] == 10
    for k, r in ((1, 1), (2, 3)):
        assert np.abs(imported.load(k)["frames"].astype(int) - ds.load(r)["frames"].astype(int)).mean() < 4.0


def test_without_h264_previews_fall_back_to_mp4v_and_say_so(tmp_path, monkeypatch, capsys):
    import sim.video
    from sim.dataset import open_dataset, record
    from sim.video import probe

    monkeypatch.setattr(sim.video, "h264_missing_reason", lambda w, h: "PyAV has no libx264 encoder (test)")
    out = tmp_path / "ds"
    record(SimConfig(seed=2, frames=12, robots=(2,)), out, jobs=1, progress=False)
    assert "writing mp4v" in capsys.readouterr().out
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["previews"]["codec"] == "mp4v"
    info = probe(out / "robot2.mp4")
    assert info["codec"] == "mpeg4" and info["frames"] == 12 and (info["width"], info["height"]) == (320, 240)
    open_dataset(out).load(2)


def test_odd_render_size_falls_back_with_the_reason():
    from sim.video import preview_codec

    assert preview_codec(320, 240) == ("h264", None)
    codec, why = preview_codec(321, 240)
    assert codec == "mp4v" and "odd" in why


def test_previews_do_not_change_the_data(tmp_path):
    """The npz bytes, and the manifest's checksums of them, are the same with H.264 previews
    as without previews: previews are not part of the byte-identical data."""
    from sim.dataset import record

    config = SimConfig(seed=3, frames=40, robots=(4,))
    record(config, tmp_path / "with", jobs=1, progress=False)
    record(config, tmp_path / "without", jobs=1, previews=False, progress=False)
    assert (tmp_path / "with" / "robot4.mp4").exists() and not (tmp_path / "without" / "robot4.mp4").exists()
    assert (tmp_path / "with" / "robot4.npz").read_bytes() == (tmp_path / "without" / "robot4.npz").read_bytes()
    with_m, without_m = (json.loads((tmp_path / d / "manifest.json").read_text()) for d in ("with", "without"))
    assert with_m["robots"] == without_m["robots"] and "previews" not in without_m
