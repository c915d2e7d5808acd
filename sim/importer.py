"""A user's own footage as a dataset: ``robot-team import --out DIR --area NAME=SOURCE ...``.

Each ``--area NAME=SOURCE`` becomes one robot (robot 1 for the first ``--area``, 2 for the
second...; at most five, the robots a team has), in today's dataset format (``robot<i>.npz``
with ``frames`` uint8 [N, 60, 80], ``poses`` float64 [N, 3], ``t`` float64 [N]), so that
``learn``, ``sweep`` and ``rerun`` read it unchanged. A SOURCE is

- a video file that PyAV (FFmpeg) decodes: mp4, avi, mkv, mov, webm..., its first video
  stream, each frame's time from its presentation time stamp;
- an image topic of a ROS 2 bag directory (rosbag2, MCAP or SQLite storage, read by
  ``rosbags``' ``AnyReader``): ``BAG_DIR#/camera/image_raw``, or of an MCAP file (a ROS 2 bag's
  storage or a Foxglove recording): ``FILE.mcap#/camera/image_raw``. Supported messages:
  ``sensor_msgs/msg/Image`` and ``sensor_msgs/msg/CompressedImage`` (ROS 2, CDR, deserialised by
  ``rosbags``), ``foxglove.RawImage`` and ``foxglove.CompressedImage`` (protobuf, decoded by
  ``google.protobuf`` from the schema in the file, or JSON). Raw encodings ``mono8``, ``8UC1``,
  ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``8UC3`` (as bgr8), ``mono16`` (its high byte),
  ``bayer_rggb8``, ``bayer_bggr8``, ``bayer_gbrg8``, ``bayer_grbg8`` (and their 16-bit forms,
  by their high byte; debayered by OpenCV) and ``yuv422`` (UYVY, as ROS names it) or
  ``yuv422_yuy2`` (YUYV); compressed formats that OpenCV decodes (jpeg, png). Each message's
  time is its header stamp, or its log time when the stamps are missing or not increasing.

Poses: ``--pose-topic NAME=TOPIC`` names a topic of the same file or bag as area NAME's
images that carries its robot's pose: ``nav_msgs/msg/Odometry``,
``geometry_msgs/msg/PoseStamped`` or ``PoseWithCovarianceStamped``, ``foxglove.PoseInFrame``,
or a ``tf2_msgs/msg/TFMessage`` topic with the robot's frame, ``/tf@base_link`` (composed
with its parents' transforms from the same topic and ``/tf_static``, up to the root). Each
frame takes the pose at its own time: the pose of the same stamp, else interpolated between
the two around it (x, y and the heading); a frame outside the poses' time range has none
(NaN). Without ``--pose-topic`` poses are NaN (the footage has none).

Every frame is preprocessed exactly as a rendered one (``sim.simulation.preprocess``:
RGB to grey, ``INTER_AREA`` to 80x60). ``--fps F`` resamples every source to F frames per
second (each output frame k is the source frame nearest to k/F seconds from its first);
without it the sources' own rates must agree within 1%. ``--frames N`` keeps the first N
frames of each; without it the sources must come to the same length. Times are k/F.

The manifest says ``"source": "imported"`` and lists each source's name, path, topic,
size and sha256 (``sources``), and for a bag or MCAP source its first frame's stamp
(``start_ns``, nanoseconds since the epoch: the recording time ``export --profile ros2``
stamps from) and the pose topic (``pose_topic``) when one was named; ``seed`` is null.
``verify`` checks the checksums of the robot files (and of each source that is still where
it was) and says that an imported dataset cannot be regenerated.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common import files
from common.errors import InputError
from sim.config import PREPROCESSED_SHAPE
from sim.dataset import (AREA_NAME, FORMAT, FORMAT_VERSION, MAX_IMPORTED_ROBOTS, check_out, sha256_array, sha256_file,
                         versions, write_manifest)

RATE_TOLERANCE = 0.01
MAX_FPS = 1000.0


class ImportError_(InputError):
    """A source that cannot be imported as asked (the message names it and the fix)."""


@dataclass
class SourceSpec:
    area: str
    text: str          # as given
    path: Path         # a video or MCAP file, or a rosbag2 directory
    topic: str | None  # an image topic, or None for a video

    @property
    def is_bag(self) -> bool:
        return self.path.is_dir()


@dataclass
class Decoded:
    frames: np.ndarray  # uint8 [m, 60, 80], preprocessed
    times: np.ndarray   # float64 [m] seconds from the first frame
    rate: float         # the source's own frames per second
    absolute: np.ndarray | None = None  # int64 [m] each frame's own time, ns (a bag or MCAP source)


def parse_area(text: str) -> SourceSpec:
    """``NAME=SOURCE`` (SOURCE ``FILE``, ``FILE.mcap#/topic`` or ``BAG_DIR#/topic``)."""
    name, sep, source = text.partition("=")
    if not sep or not source:
        raise ImportError_(f"--area {text!r} must be NAME=SOURCE, e.g. --area lab=lab.mp4, "
                           f"--area lab=bag.mcap#/camera/image_raw or --area lab=BAG_DIR#/camera/image_raw")
    if not AREA_NAME.match(name):
        raise ImportError_(f"--area {text!r}: the name {name!r} must be a letter then letters, digits, _ or - "
                           f"(at most 32)")
    topic = None
    if "#" in source:
        source, _, topic = source.partition("#")
        if not topic.startswith("/"):
            topic = "/" + topic
    path = Path(source)
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise ImportError_(f"--area {name}: {path} is a directory but not a ROS 2 bag (no metadata.yaml): give "
                               f"a bag directory, a video file or FILE.mcap#/topic")
        if topic is None:
            raise ImportError_(f"--area {name}: {path} is a ROS 2 bag: name its image topic, e.g. "
                               f"{name}={path}#/camera/image_raw")
    elif not path.is_file():
        raise ImportError_(f"--area {name}: {path} is not a file: give a video file, FILE.mcap#/topic or "
                           f"BAG_DIR#/topic")
    return SourceSpec(name, text, path, topic)


def parse_pose_topic(text: str, specs) -> tuple[str, str, str | None]:
    """``NAME=TOPIC`` or ``NAME=TOPIC@FRAME`` (a tf topic and the robot's frame): (area, topic, frame)."""
    name, sep, topic = text.partition("=")
    by_area = {s.area: s for s in specs}
    if not sep or not topic:
        raise ImportError_(f"--pose-topic {text!r} must be NAME=TOPIC, e.g. --pose-topic lab=/odom or "
                           f"--pose-topic lab=/tf@base_link")
    if name not in by_area:
        raise ImportError_(f"--pose-topic {text!r}: {name!r} is not one of the --area names "
                           f"({', '.join(by_area)})")
    if by_area[name].topic is None:
        raise ImportError_(f"--pose-topic {text!r}: area {name}'s footage is a video, which has no topics: poses "
                           f"come from a topic of a bag or an MCAP file")
    topic, _, frame = topic.partition("@")
    if not topic.startswith("/"):
        topic = "/" + topic
    return name, topic, frame or None


_BAYER = {"bayer_rggb": "COLOR_BayerBG2RGB", "bayer_bggr": "COLOR_BayerRG2RGB",  # ROS names -> OpenCV's
          "bayer_gbrg": "COLOR_BayerGR2RGB", "bayer_grbg": "COLOR_BayerGB2RGB"}  # (as cv_bridge maps them)
_YUV = {"yuv422": "COLOR_YUV2RGB_UYVY", "uyvy": "COLOR_YUV2RGB_UYVY", "yuv422_yuy2": "COLOR_YUV2RGB_YUY2",
        "yuyv": "COLOR_YUV2RGB_YUY2"}
SUPPORTED = ("mono8, 8UC1, mono16, rgb8, bgr8, 8UC3, rgba8, bgra8, bayer_rggb8, bayer_bggr8, bayer_gbrg8, "
             "bayer_grbg8 (and 16-bit), yuv422 (UYVY), yuv422_yuy2 (YUYV)")


def to_rgb(image: np.ndarray, encoding: str, where: str) -> np.ndarray:
    """An image of a raw encoding as RGB uint8 [H, W, 3] (grey replicated, as preprocess takes RGB)."""
    import cv2

    enc = encoding.lower()
    if enc in ("mono8", "8uc1"):
        return cv2.cvtColor(image[..., 0] if image.ndim == 3 else image, cv2.COLOR_GRAY2RGB)
    if enc in ("rgb8",):
        return image
    if enc in ("bgr8", "8uc3"):
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    if enc == "rgba8":
        return cv2.cvtColor(image, cv2.COLOR_RGBA2RGB)
    if enc == "bgra8":
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    if enc[:-1] in _BAYER and enc.endswith("8"):
        return cv2.cvtColor(image[..., 0] if image.ndim == 3 else image, getattr(cv2, _BAYER[enc[:-1]]))
    if enc in _YUV:
        return cv2.cvtColor(image, getattr(cv2, _YUV[enc]))
    raise ImportError_(f"{where}: raw image encoding {encoding!r} is not supported (supported: {SUPPORTED})")


_CHANNELS = {"mono8": 1, "8uc1": 1, "rgb8": 3, "bgr8": 3, "8uc3": 3, "rgba8": 4, "bgra8": 4,
             **{f"{b}8": 1 for b in _BAYER}, **dict.fromkeys(_YUV, 2)}
_WIDE = {"mono16": "mono8", "16uc1": "mono8", **{f"{b}16": f"{b}8" for b in _BAYER}}  # 16-bit: by the high byte


def raw_to_rgb(data: bytes, width: int, height: int, step: int, encoding: str, big_endian: bool,
               where: str) -> np.ndarray:
    enc = encoding.lower()
    if enc in _WIDE:
        if width <= 0 or height <= 0 or step < 2 * width or len(data) < step * height:
            raise ImportError_(f"{where}: a {width}x{height} {encoding} image with step {step} and {len(data)} "
                               f"bytes does not hold its pixels")
        rows = np.frombuffer(data, np.uint8)[:step * height].reshape(height, step)[:, :2 * width]
        values = rows.copy().view(">u2" if big_endian else "<u2").reshape(height, width)
        return to_rgb((values >> 8).astype(np.uint8), _WIDE[enc], where)
    if enc not in _CHANNELS:
        to_rgb(np.zeros((1, 1), np.uint8), encoding, where)  # raises naming the encodings
    c = _CHANNELS[enc]
    if width <= 0 or height <= 0 or step < c * width or len(data) < step * height or (c == 2 and width % 2):
        raise ImportError_(f"{where}: a {width}x{height} {encoding} image with step {step} and {len(data)} bytes "
                           f"does not hold its pixels")
    rows = np.frombuffer(data, np.uint8)[:step * height].reshape(height, step)[:, :c * width]
    return to_rgb(np.ascontiguousarray(rows.reshape(height, width, c)), encoding, where)


def compressed_to_rgb(data: bytes, fmt: str, where: str) -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ImportError_(f"{where}: a compressed image ({fmt!r}) that OpenCV cannot decode")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


# ------------------------------------------------------------------ video


def decode_video(spec: SourceSpec, bar=None) -> Decoded:
    import av

    from sim.simulation import preprocess

    where = f"--area {spec.area}: {spec.path}"
    try:
        container = av.open(str(spec.path))
    except (av.error.FFmpegError, UnicodeDecodeError) as exc:
        raise ImportError_(f"{where} is not a video that FFmpeg reads ({exc}): give an mp4, avi or mkv file, "
                           f"or FILE.mcap#/topic for an MCAP image topic") from None
    with container:
        if not container.streams.video:
            raise ImportError_(f"{where} has no video stream: give a video file")
        stream = container.streams.video[0]
        rate = float(stream.average_rate) if stream.average_rate else None
        frames, times = [], []
        try:
            for k, frame in enumerate(container.decode(stream)):
                frames.append(preprocess(frame.to_ndarray(format="rgb24")))
                times.append(frame.time if frame.time is not None else (k / rate if rate else math.nan))
                if bar is not None:
                    bar.update(1)
        except av.error.FFmpegError as exc:
            raise ImportError_(f"{where}: the video is damaged after {len(frames)} frames ({exc}): "
                               f"repair it or trim it") from None
    if not frames:
        raise ImportError_(f"{where} has no decodable video frames: give a video file")
    return _decoded(frames, times, rate, where)


def _decoded(frames, times, rate, where, absolute=None) -> Decoded:
    t = np.asarray(times, dtype=np.float64)
    if not np.all(np.isfinite(t)) or (len(t) > 1 and np.any(np.diff(t) <= 0)):
        if rate:  # no usable time stamps: frames at the stream's rate
            t = np.arange(len(frames)) / rate
        else:
            raise ImportError_(f"{where}: frames without increasing time stamps and no frame rate")
    t = t - t[0]
    if len(t) > 1:
        measured = 1.0 / float(np.median(np.diff(t)))
        rate = rate if rate and abs(rate - measured) <= RATE_TOLERANCE * measured else measured
    elif not rate:
        rate = math.nan
    return Decoded(np.stack(frames).astype(np.uint8), t, float(rate), absolute)


# ------------------------------------------------------------------ topics of a bag or an MCAP file

NS = 1_000_000_000


def ros_type(name: str) -> str:
    """A ROS 2 message type's full name: ``sensor_msgs/Image`` -> ``sensor_msgs/msg/Image``."""
    package, _, rest = name.partition("/")
    return name if not rest or rest.startswith("msg/") else f"{package}/msg/{rest}"


def damaged_file_errors() -> tuple:
    """What the libraries that read a bag or an MCAP file document raising for a damaged one:
    rosbags' reader and (de)serialiser errors, the mcap reader's (a chunk that fails its CRC
    included), protobuf's DecodeError, the zstd decompressors' (a damaged chunk),
    ``struct.error`` (a record cut short) and the text decoders' (a JSON message or a schema
    that is not UTF-8 or not JSON). Anything else raised while decoding is a bug of this
    program and shows its traceback. (Imported when a file is read: rosbags and protobuf are
    not loaded by ``import sim``.)"""
    import struct
    import sys

    import zstandard
    from google.protobuf.message import DecodeError
    from mcap.exceptions import McapError
    from mcap.stream_reader import CRCValidationError
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag2 import ReaderError
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    if sys.version_info >= (3, 14):  # rosbags decompresses a bag's chunks with the standard library's zstd
        from compression.zstd import ZstdError
    else:
        from backports.zstd import ZstdError
    return (AnyReaderError, ReaderError, SerdeError, TypesysError, McapError, CRCValidationError, DecodeError,
            zstandard.ZstdError, ZstdError, struct.error, EOFError, UnicodeDecodeError, json.JSONDecodeError)


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _bag_topics(path: Path, where: str):
    """(the open AnyReader's connections by topic, the reader) of a rosbag2 directory."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    reader = AnyReader([path], default_typestore=_typestore())
    try:
        reader.open()
    except (AnyReaderError, OSError, ValueError, KeyError) as exc:
        raise ImportError_(f"{where}: {path} is not a ROS 2 bag that rosbags reads ({type(exc).__name__}: "
                           f"{exc})") from None
    return reader


def _no_topic(where: str, topics) -> ImportError_:
    topics = sorted(topics)
    shown = ", ".join(topics[:8]) + (", ..." if len(topics) > 8 else "")
    return ImportError_(f"{where}: no such topic in the file (its topics: {shown or 'none'})")


def topic_messages(path: Path, topic: str, where: str):
    """Every message of ``topic`` in a rosbag2 directory or an MCAP file, in log time order, as
    (type name, decoded message, log time ns): ROS 2 messages deserialised by ``rosbags``
    (type names ``pkg/msg/Name``), protobuf ones by ``google.protobuf`` from the file's schema,
    JSON ones as dicts."""
    if path.is_dir():
        reader = _bag_topics(path, where)
        try:
            connections = [c for c in reader.connections if c.topic == topic]
            if not connections:
                raise _no_topic(where, {c.topic for c in reader.connections})
            try:
                for con, log_ns, raw in reader.messages(connections=connections):
                    yield con.msgtype, reader.deserialize(raw, con.msgtype), int(log_ns)
            except damaged_file_errors() as exc:
                raise ImportError_(f"{where}: the bag is damaged ({type(exc).__name__}: {exc})") from None
        finally:
            reader.close()
        return
    from sim.mcapio import McapReadError, open_reader, protobuf_decoder

    try:
        f, reader, summary = open_reader(path)
    except McapReadError as exc:
        raise ImportError_(f"{where.split(': ', 1)[0]}: {exc}") from None
    store = _typestore()
    with f:
        topics = {c.topic for c in summary.channels.values()} if summary else set()
        if topic not in topics:
            raise _no_topic(where, topics)
        decoders = {}
        try:
            for schema, channel, message in _messages(reader, topic):
                if channel.id not in decoders:
                    decoders[channel.id] = _mcap_decoder(schema, channel, store, protobuf_decoder, where)
                name, decode = decoders[channel.id]
                yield name, decode(message.data), int(message.log_time)
        except damaged_file_errors() as exc:
            raise ImportError_(f"{where}: the file is damaged ({type(exc).__name__}: {exc})") from None


def _messages(reader, topic: str):
    """``reader.iter_messages`` of one topic, where a message naming a channel the summary
    lacks (``mcap`` looks it up and raises ``KeyError``) is what it is, a damaged file; a
    ``KeyError`` of this program's own decoding is not caught here."""
    from mcap.exceptions import McapError

    messages = reader.iter_messages(topics=[topic], log_time_order=True)
    while True:
        try:
            item = next(messages)
        except StopIteration:
            return
        except KeyError as exc:
            raise McapError(f"a message names channel {exc}, which the file's summary lacks") from None
        yield item


def _mcap_decoder(schema, channel, store, protobuf_decoder, where: str):
    """(type name, decode(bytes) -> message) of an MCAP channel."""
    name = schema.name if schema is not None else ""
    enc = channel.message_encoding
    if enc == "cdr":
        full = ros_type(name)
        if full not in store.types and schema is not None and schema.encoding == "ros2msg":
            from rosbags.typesys import TypesysError, get_types_from_msg

            try:
                store.register(get_types_from_msg(schema.data.decode(), full))
            except (TypesysError, UnicodeDecodeError) as exc:  # a schema rosbags cannot parse is bad input
                raise ImportError_(f"{where}: the message definition of {name} cannot be read ({exc})") from None
        if full not in store.types:
            raise ImportError_(f"{where}: messages of {name or 'no schema'} (cdr) are of no type this program knows")
        return full, lambda data: store.deserialize_cdr(data, full)
    if enc == "protobuf" and schema is not None:
        return name, protobuf_decoder(schema)
    if enc == "json":
        return name, json.loads
    raise ImportError_(f"{where}: messages of {name or 'no schema'} ({enc}) are in an encoding this program does not "
                       f"read (cdr, protobuf or json)")


def _ros_ns(stamp) -> int:
    return int(stamp.sec) * NS + int(stamp.nanosec)


def _get(m, key):
    return m[key] if isinstance(m, dict) else getattr(m, key)


def _fox_ns(m) -> int:
    ts = _get(m, "timestamp")
    if isinstance(ts, dict):
        return int(ts.get("sec", 0)) * NS + int(ts.get("nsec", 0))
    return int(ts.seconds) * NS + int(ts.nanos)


def image_of(name: str, m, where: str) -> tuple[int, np.ndarray]:
    """(stamp ns, RGB image) of an image message."""
    import base64

    if name == "sensor_msgs/msg/Image":
        return _ros_ns(m.header.stamp), raw_to_rgb(bytes(m.data), m.width, m.height, m.step, m.encoding,
                                                   bool(m.is_bigendian), where)
    if name == "sensor_msgs/msg/CompressedImage":
        return _ros_ns(m.header.stamp), compressed_to_rgb(bytes(m.data), m.format, where)
    if name in ("foxglove.RawImage", "foxglove.CompressedImage"):
        data = _get(m, "data")
        data = base64.b64decode(data) if isinstance(m, dict) else data
        if name == "foxglove.RawImage":
            img = raw_to_rgb(data, int(_get(m, "width")), int(_get(m, "height")), int(_get(m, "step")),
                             _get(m, "encoding"), False, where)
        else:
            img = compressed_to_rgb(data, _get(m, "format"), where)
        return _fox_ns(m), img
    raise ImportError_(f"{where}: messages of {name or 'no schema'} are not images this program reads "
                       f"(sensor_msgs/msg/Image or CompressedImage in CDR, foxglove.RawImage or CompressedImage "
                       f"in protobuf or JSON)")


def decode_mcap(spec: SourceSpec, bar=None) -> Decoded:
    """The frames of an image topic of an MCAP file or a rosbag2 directory."""
    from sim.simulation import preprocess

    where = f"--area {spec.area}: {spec.path}#{spec.topic}"
    frames, stamps, logs = [], [], []
    for name, message, log_ns in topic_messages(spec.path, spec.topic, where):
        stamp, rgb = image_of(name, message, where)
        frames.append(preprocess(rgb))
        stamps.append(stamp)
        logs.append(log_ns)
        if bar is not None:
            bar.update(1)
    if not frames:
        raise ImportError_(f"{where}: the topic has no messages")
    s = np.asarray(stamps, dtype=np.int64)
    absolute = s if (len(s) == 1 or (np.all(s > 0) and np.all(np.diff(s) > 0))) else np.asarray(logs, dtype=np.int64)
    if len(absolute) > 1 and np.any(np.diff(absolute) <= 0):
        raise ImportError_(f"{where}: messages without increasing header stamps or log times: cannot place them "
                           f"in time")
    return _decoded(frames, (absolute - absolute[0]) / NS, None, where, absolute)


def decode(spec: SourceSpec, bar=None) -> Decoded:
    return decode_mcap(spec, bar) if spec.topic is not None else decode_video(spec, bar)


# ------------------------------------------------------------------ poses

POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
              "foxglove.PoseInFrame", "tf2_msgs/msg/TFMessage")


def _yaw(q) -> float:
    x, y, z, w = (float(_get(q, k)) for k in ("x", "y", "z", "w"))
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _pose_of(name: str, m):
    """(stamp ns, position, orientation) of a pose message, or None for another type."""
    if name == "nav_msgs/msg/Odometry":
        return _ros_ns(m.header.stamp), m.pose.pose.position, m.pose.pose.orientation
    if name == "geometry_msgs/msg/PoseStamped":
        return _ros_ns(m.header.stamp), m.pose.position, m.pose.orientation
    if name == "geometry_msgs/msg/PoseWithCovarianceStamped":
        return _ros_ns(m.header.stamp), m.pose.pose.position, m.pose.pose.orientation
    if name == "foxglove.PoseInFrame":
        pose = _get(m, "pose")
        return _fox_ns(m), _get(pose, "position"), _get(pose, "orientation")
    return None


def _tf_chain(path: Path, topic: str, frame: str, where: str):
    """(stamps, [x, y, yaw]) of ``frame`` in its tree's root, from the transforms of
    ``topic`` (and ``/tf_static``, when the source has it), each composed with the latest
    transform of its parent at or before its time."""
    from scipy.spatial.transform import Rotation

    table = {}  # child frame -> list of (ns, parent, translation [3], Rotation)

    def take(name, m, log_ns):
        if name != "tf2_msgs/msg/TFMessage":
            raise ImportError_(f"{where}: {topic} carries {name}, not tf2_msgs/msg/TFMessage: name a tf topic with "
                               f"@FRAME, or an Odometry or pose topic without it")
        for tr in m.transforms:
            t, q = tr.transform.translation, tr.transform.rotation
            table.setdefault(tr.child_frame_id.lstrip("/"), []).append(
                (_ros_ns(tr.header.stamp) or log_ns, tr.header.frame_id.lstrip("/"), np.array([t.x, t.y, t.z]),
                 Rotation.from_quat([q.x, q.y, q.z, q.w])))

    for name, m, log_ns in topic_messages(path, topic, where):
        take(name, m, log_ns)
    if topic != "/tf_static":
        try:
            for name, m, log_ns in topic_messages(path, "/tf_static", where):
                take(name, m, log_ns)
        except ImportError_ as exc:
            if "no such topic" not in str(exc):
                raise
    frame = frame.lstrip("/")
    if frame not in table:
        known = ", ".join(sorted(table)[:8])
        raise ImportError_(f"{where}: no transform has child frame {frame!r} (frames: {known or 'none'})")
    for entries in table.values():
        entries.sort(key=lambda e: e[0])

    def pose_in_root(child, ns, depth=0):
        entries = table.get(child)
        if not entries or depth > 32:
            return np.zeros(3), Rotation.identity()
        times = [e[0] for e in entries]
        k = max(0, int(np.searchsorted(times, ns, side="right")) - 1)
        _, parent, t, r = entries[k]
        pt, pr = pose_in_root(parent, ns, depth + 1)
        return pt + pr.apply(t), pr * r

    stamps, poses = [], []
    for ns, *_ in table[frame]:
        t, r = pose_in_root(frame, ns)
        x, y, z, w = r.as_quat()
        stamps.append(ns)
        poses.append((t[0], t[1], math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))))
    return np.asarray(stamps, dtype=np.int64), np.asarray(poses, dtype=np.float64)


def read_poses(path: Path, topic: str, frame: str | None, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(times ns [K], poses [K, 3] x, y, yaw) of a pose topic, in time order, one per time."""
    if frame is not None:
        stamps, poses = _tf_chain(path, topic, frame, where)
        logs = stamps  # each transform's own stamp (its log time where it had none)
    else:
        stamps, logs, poses = [], [], []
        for name, m, log_ns in topic_messages(path, topic, where):
            got = _pose_of(name, m)
            if got is None:
                tf = (" (a tf topic: name the robot's frame, e.g. /tf@base_link)"
                      if name == "tf2_msgs/msg/TFMessage" else "")
                raise ImportError_(f"{where}: {topic} carries {name or 'no schema'}, not a pose{tf} (pose topics: "
                                   f"{', '.join(POSE_TYPES)})")
            ns, p, q = got
            stamps.append(ns)
            logs.append(log_ns)
            poses.append((float(_get(p, "x")), float(_get(p, "y")), _yaw(q)))
        stamps, logs = np.asarray(stamps, dtype=np.int64), np.asarray(logs, dtype=np.int64)
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if not len(poses):
        raise ImportError_(f"{where}: {topic} has no poses")
    times = stamps if np.all(stamps > 0) else logs
    order = np.argsort(times, kind="stable")
    times, poses = times[order], poses[order]
    last = np.append(times[1:] != times[:-1], True)  # one pose per time: the last logged
    if not np.all(np.isfinite(poses[last])):
        raise ImportError_(f"{where}: {topic} holds poses that are not finite numbers")
    return times[last], poses[last]


def poses_at(times: np.ndarray, pose_times: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """[N, 3] the pose at each of ``times`` (ns): the pose of the same time, else interpolated
    between the two around it (x, y linearly, the heading along the shorter turn), NaN outside
    the poses' time range."""
    out = np.full((len(times), 3), np.nan)
    k = np.searchsorted(pose_times, times)
    exact = (k < len(pose_times)) & (pose_times[np.minimum(k, len(pose_times) - 1)] == times)
    out[exact] = poses[k[exact]]
    inside = ~exact & (k > 0) & (k < len(pose_times))
    lo, hi = k[inside] - 1, k[inside]
    w = ((times[inside] - pose_times[lo]) / (pose_times[hi] - pose_times[lo]))[:, None]
    out[inside, :2] = poses[lo, :2] + w * (poses[hi, :2] - poses[lo, :2])
    turn = (poses[hi, 2] - poses[lo, 2] + np.pi) % (2 * np.pi) - np.pi
    out[inside, 2] = (poses[lo, 2] + w[:, 0] * turn + np.pi) % (2 * np.pi) - np.pi
    return out


def source_identity(spec: SourceSpec) -> tuple[Path, int, str]:
    """(the file that identifies a source, its size, its sha256): a video or MCAP file itself;
    a bag directory's one storage file (its metadata.yaml when it is split into several)."""
    path = spec.path
    if spec.is_bag:
        storage = sorted(p for p in path.iterdir() if p.is_file() and p.suffix in (".mcap", ".db3", ".zstd"))
        path = storage[0] if len(storage) == 1 else path / "metadata.yaml"
    return path, path.stat().st_size, sha256_file(path)


# ------------------------------------------------------------------ to a common rate and length


def resample(d: Decoded, fps: float) -> np.ndarray:
    """Indices of the source frames nearest to 0, 1/fps, 2/fps, ... up to its last frame."""
    n = int(math.floor(d.times[-1] * fps + 0.5)) + 1
    want = np.arange(n) / fps
    right = np.clip(np.searchsorted(d.times, want), 1, len(d.times) - 1) if len(d.times) > 1 else np.zeros(n, int)
    if len(d.times) == 1:
        return right
    left = right - 1
    pick_right = np.abs(d.times[right] - want) < np.abs(want - d.times[left])
    return np.where(pick_right, right, left)


def common_rate(specs, decoded, fps) -> float:
    if fps is not None:
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and 0 < fps <= MAX_FPS):
            raise ImportError_(f"--fps must be a number of frames per second in (0, {MAX_FPS:g}], got {fps!r}")
        return float(fps)
    rates = [d.rate for d in decoded]
    if any(not math.isfinite(r) for r in rates):
        single = next(s.area for s, d in zip(specs, decoded) if not math.isfinite(d.rate))
        raise ImportError_(f"--area {single} has a single frame and no frame rate: pass --fps")
    if max(rates) > (1 + RATE_TOLERANCE) * min(rates):
        listed = ", ".join(f"{s.area} {r:.3g} fps" for s, r in zip(specs, rates))
        raise ImportError_(f"the sources have different frame rates ({listed}): pass --fps F to resample them "
                           f"all to F frames per second")
    return float(round(rates[0], 3))


# ------------------------------------------------------------------ the dataset


def import_dataset(areas, out, fps: float | None = None, frames: int | None = None, force: bool = False,
                   progress: bool = True, pose_topics=()) -> dict:
    """Import ``areas`` (``NAME=SOURCE`` texts) as a dataset at ``out``, with the poses of
    ``pose_topics`` (``NAME=TOPIC[@FRAME]`` texts); returns its manifest."""
    from tqdm import tqdm

    if not areas:
        raise ImportError_("give at least one --area NAME=SOURCE")
    if len(areas) > MAX_IMPORTED_ROBOTS:
        raise ImportError_(f"{len(areas)} --area options, but a team has at most {MAX_IMPORTED_ROBOTS} robots: "
                           f"import at most {MAX_IMPORTED_ROBOTS}")
    specs = [parse_area(a) for a in areas]
    names = [s.area for s in specs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ImportError_(f"--area {twice[0]} is given twice: each area is one robot, name each once")
    if frames is not None and (not isinstance(frames, int) or isinstance(frames, bool) or frames < 1):
        raise ImportError_(f"--frames must be a positive whole number, got {frames!r}")
    pose_of = {}
    for text in pose_topics or ():
        area, topic, frame = parse_pose_topic(text, specs)
        if area in pose_of:
            raise ImportError_(f"--pose-topic {area} is given twice: name one pose topic per area")
        pose_of[area] = (topic, frame, text.partition("=")[2])
    state = check_out(out, force)
    decoded, posed = [], {}
    for s in specs:
        bar = tqdm(desc=f"import {s.area}", unit="frame", disable=not progress, dynamic_ncols=True, leave=False)
        try:
            decoded.append(decode(s, bar))
        finally:
            bar.close()
        if s.area in pose_of:
            topic, frame, _ = pose_of[s.area]
            posed[s.area] = read_poses(s.path, topic, frame, f"--pose-topic {s.area}: {s.path}#{topic}")
    rate = common_rate(specs, decoded, fps)
    picks = [resample(d, rate) for d in decoded]
    lengths = [len(p) for p in picks]
    if frames is None:
        if len(set(lengths)) > 1:
            listed = ", ".join(f"{s.area} {n}" for s, n in zip(specs, lengths))
            raise ImportError_(f"the sources have different lengths at {rate:g} fps ({listed} frames): pass "
                               f"--frames N (at most {min(lengths)}) to keep the first N of each")
        n = lengths[0]
    else:
        short = [(s.area, k) for s, k in zip(specs, lengths) if k < frames]
        if short:
            listed = ", ".join(f"{a} {k}" for a, k in short)
            raise ImportError_(f"--frames {frames}: too few frames at {rate:g} fps ({listed}): pass --frames "
                               f"{min(lengths)} or less, or a higher --fps")
        n = frames

    out = Path(out)
    robots, sources = [], []
    with files.StagedDirectory(out, replace=(state == "own")) as tmp:
        for rid, (s, d, p) in enumerate(zip(specs, decoded, picks), start=1):
            poses = np.full((n, 3), np.nan)
            if s.area in posed:
                poses = poses_at(d.absolute[p[:n]], *posed[s.area])
            arrays = {"frames": np.ascontiguousarray(d.frames[p[:n]]), "poses": poses,
                      "t": np.arange(n, dtype=np.float64) / rate}
            path = tmp / f"robot{rid}.npz"
            files.write_npz(path, arrays)
            robots.append({"id": rid, "area": s.area, "file": path.name, "sha256": sha256_file(path),
                           "frames_sha256": sha256_array(arrays["frames"])})
            ident, size, digest = source_identity(s)
            source = {"robot": rid, "area": s.area, "name": s.path.name, "path": str(ident.resolve()),
                      "topic": s.topic, "size": size, "sha256": digest, "frames_read": int(len(d.frames)),
                      "fps": float(d.rate) if math.isfinite(d.rate) else None}
            if d.absolute is not None:
                source["start_ns"] = int(d.absolute[p[0]])
            if s.area in pose_of:
                source["pose_topic"] = pose_of[s.area][2]
            sources.append(source)
        manifest = {"format": FORMAT, "format_version": FORMAT_VERSION, "source": "imported", "seed": None,
                    "frames": n, "fps": rate, "frame_shape": list(PREPROCESSED_SHAPE), "robots": robots,
                    "sources": sources, "versions": versions()}
        manifest = write_manifest(tmp, manifest)
    return manifest
