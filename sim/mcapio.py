"""MCAP files through the official libraries: written with ``foxglove-sdk``, read with ``mcap``.

Nothing here writes or parses the MCAP container itself. :class:`Channels` holds the typed
channels of one ``foxglove.Context`` (a file's, or a live WebSocket server's). :class:`McapOut` opens a
``foxglove.open_mcap`` writer on its own ``foxglove.Context`` (so two exports in one
process never share channels), into a hidden temporary file beside the target that is
renamed over it only when complete (``common.files``' rule: nothing half-written looks
complete). :func:`check_mcap_path` turns an unwritable ``--mcap`` into one line.

Reading: :func:`open_reader` opens a file with ``mcap``'s reader, which checks every chunk's
CRC, and checks the summary's CRC against the footer (the records are read by ``mcap``; only
the CRC-32 is computed here, with ``zlib``). :func:`protobuf_decoder` builds the message class
of a protobuf schema from the ``FileDescriptorSet`` the schema record carries
(``google.protobuf``, which the SDK's schemas are written in), so a ``foxglove.RawImage`` read
back is decoded by protobuf, not by hand.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from common import files
from common.errors import InputError, OutputError

NS = 1_000_000_000


def ns(t: float) -> int:
    """Seconds (a dataset's time) as the integer nanoseconds MCAP log times are."""
    return int(round(float(t) * NS))


def timestamp(t: float):
    return timestamp_ns(ns(t))


def timestamp_ns(n: int):
    """A ``foxglove.messages.Timestamp`` of ``n`` nanoseconds."""
    from foxglove.messages import Timestamp

    return Timestamp(sec=n // NS, nsec=n % NS)


def yaw_quaternion(yaw: float):
    from foxglove.messages import Quaternion

    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def check_mcap_path(path, force: bool = False) -> Path:
    """``--mcap FILE`` checked before any work: its directory exists and is writable, it is
    not a directory, and an existing file is replaced only with ``force``."""
    p = Path(path)
    if not p.name or p.name in (".", ".."):
        raise OutputError(f"--mcap {path} is not a file name: give a file such as out/recording.mcap")
    if p.is_dir():
        raise OutputError(f"--mcap {p} is a directory: give a file name such as {p / 'recording.mcap'}")
    if os.path.lexists(p):
        if not p.is_file():
            raise OutputError(f"--mcap {p} exists and is not a regular file: it is left untouched; choose another")
        if not force:
            raise OutputError(f"--mcap {p} exists: pass --force to replace it, or choose another file")
    parent = p.absolute().parent
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise OutputError(f"--mcap {p}: {parent} {what}: give a file in an existing directory")
    probe = parent / f".{p.name}.{os.getpid()}.probe"
    try:  # the one reliable test (root passes os.access, /proc refuses anyway): create a file there
        with open(probe, "xb"):
            pass
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"--mcap {p} is not writable ({exc.strerror} in {parent}): choose another place") from None
    return p


class Channels:
    """foxglove-sdk channels on one ``foxglove.Context``, each topic's made once: what is logged
    on them goes to every sink of the context (an MCAP file, a WebSocket server, or both)."""

    def __init__(self, context=None):
        import foxglove

        self.context = foxglove.Context() if context is None else context
        self.channels = {}

    def channel(self, topic: str, kind):
        """A typed channel (``foxglove.channels.RawImageChannel`` etc.) on ``topic``, once."""
        if topic not in self.channels:
            self.channels[topic] = kind(topic, context=self.context)
        return self.channels[topic]

    def json_channel(self, topic: str, name: str, properties: dict):
        """A JSON channel whose messages follow a named JSON schema of ``properties``."""
        import foxglove

        if topic not in self.channels:
            schema = foxglove.Schema(name=name, encoding="jsonschema",
                                     data=json.dumps({"type": "object", "properties": properties}).encode())
            self.channels[topic] = foxglove.Channel(topic, message_encoding="json", schema=schema,
                                                    context=self.context)
        return self.channels[topic]


class CommitOnExit:
    """``with`` an output: ``commit()`` when the block ends cleanly, ``abort()`` when it raises."""

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        if exc is None:
            self.commit()
        else:
            self.abort()
        return False


class McapOut(Channels, CommitOnExit):
    """A foxglove-sdk MCAP writer on its own context; ``commit()`` renames it into place."""

    def __init__(self, path: Path):
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        super().__init__()
        self.path = Path(path)
        self._staged = files.StagedFile(self.path)
        self.tmp = self._staged.tmp
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, compression_threads=0)
        try:
            self.writer = foxglove.open_mcap(self.tmp, allow_overwrite=True, context=self.context,
                                             writer_options=options)
        except OSError as exc:
            raise OutputError(f"--mcap {self.path} cannot be written ({exc})") from None

    def metadata(self, name: str, values: dict) -> None:
        self.writer.write_metadata(name, {k: str(v) for k, v in values.items()})

    def commit(self) -> Path:
        self.writer.close()
        return self._staged.commit()

    def abort(self) -> None:
        try:
            self.writer.close()
        except Exception:  # noqa: BLE001 - cleaning up after the real error, which propagates
            pass
        self._staged.abort()


# ------------------------------------------------------------------ reading


def protobuf_decoder(schema):
    """``decode(bytes) -> message`` for an MCAP schema record of encoding ``protobuf`` (its data
    a serialized ``FileDescriptorSet``, as foxglove-sdk and ROS tooling write it)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return cls.FromString


class McapReadError(InputError):
    """An MCAP file that cannot be read, or has no such topic (the message says which)."""


def open_reader(path):
    """(open file, ``mcap.reader`` reader, summary) of an MCAP file; one line when it is not one
    or when its summary fails the CRC its footer records.

    The reader validates every chunk's CRC as it reads it (``validate_crcs=True``: a damaged
    chunk raises ``mcap``'s ``CRCValidationError``); the summary section, which ``mcap`` reads
    without a check, is checked here against the footer's ``summary_crc`` (the CRC-32 of the
    bytes from the summary's start through the footer's ``summary_offset_start`` field, as the
    MCAP specification defines it; 0 means the writer recorded none)."""
    from mcap.reader import make_reader

    path = Path(path)
    if not path.is_file():
        raise McapReadError(f"{path} is not a file: give an MCAP file such as recording.mcap#/camera/image_raw")
    f = open(path, "rb")
    try:
        reader = make_reader(f, validate_crcs=True)
        footer = read_footer(f)
    except Exception as exc:  # mcap raises its own errors (InvalidMagic, EndOfFile...) for a non-MCAP file
        f.close()
        raise McapReadError(f"{path} is not a readable MCAP file ({type(exc).__name__}: {exc})") from None
    if footer.summary_start != 0 and footer.summary_crc != 0:  # checked before the summary is parsed
        crc = _summary_crc(f, footer.summary_start)
        if crc != footer.summary_crc:
            f.close()
            raise McapReadError(f"{path}: the file is damaged (its summary's CRC is {crc:#010x}, its footer "
                                f"records {footer.summary_crc:#010x}): export or copy it again")
    try:
        summary = reader.get_summary()
    except Exception as exc:  # a summary the writer recorded no CRC for, or a footer pointing astray
        f.close()
        raise McapReadError(f"{path} is not a readable MCAP file ({type(exc).__name__}: {exc})") from None
    return f, reader, summary


def read_footer(f):
    """The footer record of an open MCAP file, read by ``mcap``'s own record reader."""
    import io

    from mcap.reader import FOOTER_SIZE
    from mcap.records import Footer
    from mcap.stream_reader import MAGIC_SIZE, StreamReader

    f.seek(-(FOOTER_SIZE + MAGIC_SIZE), io.SEEK_END)
    footer = next(StreamReader(f, skip_magic=True).records)
    if not isinstance(footer, Footer):
        raise ValueError(f"no footer record at the end of the file (found {type(footer).__name__})")
    return footer


def _summary_crc(f, summary_start: int) -> int:
    """CRC-32 of the bytes from ``summary_start`` to the footer's ``summary_crc`` field (the
    footer: opcode, length, summary_start, summary_offset_start, summary_crc; then the magic)."""
    import io
    import zlib

    from mcap.stream_reader import MAGIC_SIZE

    end = f.seek(0, io.SEEK_END) - MAGIC_SIZE - 4
    f.seek(summary_start)
    crc, left = 0, end - summary_start
    while left > 0:
        block = f.read(min(left, 1 << 20))
        if not block:
            break
        crc, left = zlib.crc32(block, crc), left - len(block)
    return crc
