"""Preview videos a browser plays: H.264 in MP4 through PyAV's bundled libx264.

:func:`preview_codec` says which codec this machine writes: ``"h264"`` (yuv420p, the
``moov`` atom moved to the front with ``movflags +faststart``, so a browser starts playing
before the whole file has arrived) when PyAV and its libx264 encoder are there and the
render size is even both ways (yuv420p halves the chroma planes), otherwise ``"mp4v"``
(MPEG-4 Part 2 through OpenCV, which VLC and ffmpeg play but browsers do not), with the
reason. :func:`open_preview` opens a writer of either kind; both take RGB frames.

Previews are pictures for people, not data: they are not part of the byte-identical
dataset (the npz files are), ``verify`` never regenerates them, and the manifest records
which codec wrote them (``previews.codec``). :func:`read_frames` decodes a preview (or any
video PyAV reads) back into RGB frames.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

H264_PRESET = "ultrafast"  # x264's fastest: about mp4v's size, a browser plays it (see bench_previews)
H264_CRF = "23"           # x264's default quality


def h264_missing_reason(width: int, height: int) -> str | None:
    """Why H.264 previews cannot be written here (None when they can)."""
    if width % 2 or height % 2:
        return f"the render size {width}x{height} is odd, and H.264 yuv420p needs an even width and height"
    try:
        import av
    except ImportError as exc:
        return f"PyAV is not installed ({exc})"
    try:
        av.codec.Codec("libx264", "w")
    except Exception as exc:  # av.codec.codec.UnknownCodecError, or an older PyAV's ValueError
        return f"PyAV {av.__version__} has no libx264 encoder ({type(exc).__name__})"
    return None


def preview_codec(width: int, height: int) -> tuple[str, str | None]:
    """(``"h264"`` or ``"mp4v"``, the reason H.264 is not used or None)."""
    reason = h264_missing_reason(width, height)
    return ("mp4v", reason) if reason else ("h264", None)


def describe_codec(codec: str) -> dict:
    """The manifest's ``previews`` block for previews written with ``codec``."""
    if codec == "h264":
        import av

        return {"codec": "h264", "container": "mp4", "pix_fmt": "yuv420p", "faststart": True,
                "encoder": f"libx264 through PyAV {av.__version__}"}
    import cv2

    return {"codec": "mp4v", "container": "mp4", "pix_fmt": "yuv420p", "faststart": False,
            "encoder": f"OpenCV {cv2.__version__} VideoWriter (MPEG-4 Part 2: not playable in browsers)"}


class H264Writer:
    """H.264 MP4 (yuv420p, +faststart) through PyAV; ``write`` takes an RGB uint8 frame."""

    codec = "h264"

    def __init__(self, path, fps: float, size: tuple[int, int]):
        import av

        self._av = av
        self.width, self.height = size
        self.container = av.open(str(path), mode="w", format="mp4", container_options={"movflags": "+faststart"})
        rate = Fraction(fps).limit_denominator(1000)
        self.stream = self.container.add_stream("libx264", rate=rate)
        self.stream.width, self.stream.height = self.width, self.height
        self.stream.pix_fmt = "yuv420p"
        self.stream.time_base = 1 / rate
        # One thread: the recording already keeps both cores busy rendering.
        self.stream.codec_context.thread_count = 1
        self.stream.options = {"preset": H264_PRESET, "crf": H264_CRF}
        self.count = 0

    def write(self, rgb: np.ndarray) -> None:
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        frame.pts = self.count
        self.count += 1
        for packet in self.stream.encode(frame):
            self.container.mux(packet)

    def release(self) -> None:
        if self.container is None:
            return
        try:
            for packet in self.stream.encode(None):  # flush the encoder's delayed frames
                self.container.mux(packet)
        finally:
            self.container.close()
            self.container = None


class Mp4vWriter:
    """The fallback: MPEG-4 Part 2 through OpenCV; ``write`` takes an RGB uint8 frame."""

    codec = "mp4v"

    def __init__(self, path, fps: float, size: tuple[int, int]):
        import cv2

        self._cv2 = cv2
        self.writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, tuple(size))
        if not self.writer.isOpened():
            raise RuntimeError(f"OpenCV could not open an mp4v writer for {path}")

    def write(self, rgb: np.ndarray) -> None:
        self.writer.write(self._cv2.cvtColor(rgb, self._cv2.COLOR_RGB2BGR))

    def release(self) -> None:
        self.writer.release()


def open_preview(path: Path, fps: float, size: tuple[int, int], codec: str):
    """A writer of ``codec`` (``"h264"`` or ``"mp4v"``, from :func:`preview_codec`)."""
    if codec == "h264":
        return H264Writer(path, fps, size)
    if codec == "mp4v":
        return Mp4vWriter(path, fps, size)
    raise ValueError(f"unknown preview codec {codec!r}")


def probe(path) -> dict:
    """Codec name, frame count (decoded), width, height and pixel format of a video's first stream."""
    import av

    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        count = sum(1 for _ in c.decode(stream))
        ctx = stream.codec_context
        return {"codec": ctx.name, "frames": count, "width": ctx.width, "height": ctx.height,
                "pix_fmt": ctx.pix_fmt}


def read_frames(path, limit: int | None = None):
    """The RGB uint8 frames of a video's first video stream, decoded by PyAV, in order."""
    import av

    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        for k, frame in enumerate(c.decode(stream)):
            if limit is not None and k >= limit:
                return
            yield frame.to_ndarray(format="rgb24")
