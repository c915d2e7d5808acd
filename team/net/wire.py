"""The wire format of the robots' messages over zenoh, its authentication and its validation.

Every message is one zenoh payload, authenticated with the team key::

    offset  size  field
    0       4     magic b"RTNW"
    4       1     format version (:data:`WIRE_VERSION`)
    5       1     kind: 1 keyframe, 2 round marker, 3 hello, 4 heartbeat
    6       16    run: a hello's team id (:func:`team_id`); every other kind's this run's nonce
    22      2     sender id (robot id), u16
    24      4     incarnation, u32 (0 for the first start, +1 at each restart)
    28      8     sequence number, u64, increasing per (sender, incarnation); heartbeats count apart
    36      8     round, u64
    44      1     dtype code (1: float32 little-endian; 2: float16 little-endian; 3: uint8 after the
                  values' float32 range lo, hi; 0: no pixels): the team's --keyframe-encoding
    45      2     height, u16 (60 for a keyframe of pixels; 1 for a feature's vector)
    47      2     width, u16 (80 for a keyframe of pixels; the feature's length)
    49      1     number of sources S
    50      ...   S source names, each u8 length + UTF-8
    ...     8 S   provenance, float64 little-endian, in the order of the sources
    ...     4     pixel bytes P, u32
    ...     P     pixels, row-major, little-endian (float32: 4 bytes a pixel; float16: 2; uint8: 8 + 1)
    ...     4     extra bytes X, u32; then X bytes (a marker's or hello's fields, see below)
    end-32  32    HMAC-SHA256 over every byte before it, keyed with the team key

A keyframe's extra bytes are the u64 time it was sent (ns since the epoch; for the delivery
latency on one machine). A round marker (kind 2) says "robot ``sender`` finished round
``round``"; its extra bytes are the u32 number of keyframes it sent in that round and the
u64 time sent. A heartbeat (kind 4) says "robot ``sender`` is alive, at round ``round``"
(extra: the u64 time sent); a robot counts a teammate alive only while these (or its other
authenticated messages of this run) arrive. A hello (kind 3) is the start of a run
(:class:`Hello`): the sender's fresh process nonce, the nonces it has heard from its
teammates, its flags (ready, join, welcome), the run nonce once known, its round, and a
digest of each setting the team must agree on. The run nonce is a hash of every robot's
process nonce, so each launch of a team has its own, and a message of any other run
(a replay) fails the ``run`` check. Markers, hellos and heartbeats carry no sources,
provenance or pixels.

:func:`decode` checks a received payload in this order and raises :class:`Rejected` with
one of :data:`REASONS` at the first failure: ``size`` (over :data:`MAX_MESSAGE_BYTES`),
``malformed`` (too short, wrong magic, truncated or inconsistent lengths), ``version``,
``auth`` (the HMAC does not match: no team key, or a tampered message), ``run`` (another
run's message, or another team's hello), ``sender`` (the header's sender is not the robot
of the key expression, or not in the team), ``kind``, ``shape`` (a keyframe not 60 x 80),
``dtype``, ``sources`` (not the team's sources in order), ``provenance`` (not finite,
negative, or not summing to 1 within :data:`PROVENANCE_TOLERANCE`), ``pixels`` (NaN, inf
or outside [0, 1]). Then :class:`Receiver` drops ``replay`` (a sequence number not above
the last accepted one of that sender's incarnation, an incarnation older than one already
heard, or a keyframe of a round before ``min_round``: a restarted robot keeps the sequence
numbers it had accepted in its checkpoint and takes no keyframe older than its own join).
``overflow`` counts messages dropped because the robot's inbox was full
(:data:`INBOX_LIMIT`). The MAC is checked before any field past the fixed prefix is
trusted; nothing is ever unpickled.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import struct
from dataclasses import dataclass

import numpy as np

from common.errors import InputError
from common.files import read_private_file
from common.frames import FRAME_SHAPE

MAGIC = b"RTNW"
WIRE_VERSION = 2                  # 2: hellos agree a per-run nonce; heartbeats
KEYFRAME, MARKER, HELLO, HEARTBEAT = 1, 2, 3, 4
KINDS = {KEYFRAME: "keyframe", MARKER: "marker", HELLO: "hello", HEARTBEAT: "heartbeat"}
DTYPE_NONE, DTYPE_F32LE, DTYPE_F16LE, DTYPE_U8RANGE = 0, 1, 2, 3
#: Per dtype code: the keyframe encoding (team.messages.KEYFRAME_ENCODINGS) and its pixel
#: bytes for n values (uint8 starts with the float32 range of the values).
DTYPE_ENCODING = {DTYPE_F32LE: "float32", DTYPE_F16LE: "float16", DTYPE_U8RANGE: "uint8"}
RUN_ID_BYTES = 16
NONCE_BYTES = 16
DIGEST_BYTES = 16                 # a setting's digest in a hello (SHA-256, truncated)
MAC_BYTES = 32
KEY_BYTES = 32
MAX_MESSAGE_BYTES = 1 << 16      # a keyframe is about 19.3 kB; anything over 64 KiB is refused unread
ZENOH_OVERHEAD = 4096             # a zenoh message's own bytes beyond its payload (key expression, headers)
INBOX_LIMIT = 8192                # messages waiting for a robot's main loop; beyond it they are dropped (overflow)
PROVENANCE_TOLERANCE = 1e-4       # the memory's own tolerance (memory.checks.PROVENANCE_TOLERANCE)
MAX_SOURCES = 64
NO_RUN = bytes(RUN_ID_BYTES)      # a hello's run before the nonce is agreed

FIXED_HEADER = struct.Struct("<4sBB16sHIQQBHHB")   # magic .. number of sources
_U8 = struct.Struct("<B")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MARKER_EXTRA = struct.Struct("<IQ")
_HELLO_HEAD = struct.Struct(f"<B{NONCE_BYTES}s{RUN_ID_BYTES}sQH")   # flags, nonce, run, round, heard entries
_HEARD = struct.Struct(f"<H{NONCE_BYTES}s")

REASONS = ("size", "malformed", "version", "auth", "run", "sender", "kind", "shape", "dtype", "sources",
           "provenance", "pixels", "replay", "overflow")

KEY_PREFIX = "robot-team"
KEY_WHATS = ("keyframe", "marker", "hello", "heartbeat")


def team_id(key: bytes) -> bytes:
    """The team's id, derived from the team key: the key expressions' second chunk and a
    hello's run field. The same for every run with that key; freshness comes from the
    run nonce (:func:`run_nonce`)."""
    return hashlib.sha256(b"robot-team team id\0" + key).digest()[:RUN_ID_BYTES]


def run_nonce(nonces: dict) -> bytes:
    """This run's nonce: a hash of every robot's fresh process nonce (robot id -> 16 bytes),
    so that every launch of a team has its own, which no robot chooses alone."""
    h = hashlib.sha256(b"robot-team run nonce\0")
    for rid in sorted(nonces):
        h.update(_HEARD.pack(rid, nonces[rid]))
    return h.digest()[:RUN_ID_BYTES]


def setting_digest(value) -> bytes:
    """The digest of one setting's value (any JSON value) that a hello carries."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).digest()[:DIGEST_BYTES]


def key_expr(team: bytes, what: str, sender: int) -> str:
    """The key expression robot ``sender`` publishes ``what`` (keyframe, marker, hello, heartbeat) on."""
    return f"{KEY_PREFIX}/{team.hex()}/{what}/{sender}"


def alive_key(team: bytes, sender: int) -> str:
    return f"{KEY_PREFIX}/{team.hex()}/alive/{sender}"


def sender_of_key(key: str) -> int | None:
    """The robot id a key expression names (its last chunk), or None."""
    last = str(key).rsplit("/", 1)[-1]
    return int(last) if last.isascii() and last.isdigit() and len(last) < 6 else None


class Rejected(Exception):
    """A received message that is not accepted; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True)
class Hello:
    """A hello's fields (its extra bytes).

    ``nonce``: the sender's fresh process nonce; ``heard``: (robot id, nonce) of the hellos it
    has heard (a few per teammate: an old run's replayed hello adds one, never takes the
    genuine one's place); ``ready``: it has heard every teammate echo its own nonce;
    ``join``: a restarted robot asking a running team for its run; ``welcome``: a running
    robot's answer to a join (``run`` and ``round`` then say the run and its round);
    ``settings``: (name, digest) of everything the team must agree on."""

    nonce: bytes
    heard: tuple = ()
    ready: bool = False
    join: bool = False
    welcome: bool = False
    run: bytes = NO_RUN
    round: int = 0
    settings: tuple = ()

    def echoes(self, rid: int, nonce: bytes) -> bool:
        """Whether it has heard robot ``rid``'s hello of process nonce ``nonce``."""
        return (rid, nonce) in self.heard

    def pack(self) -> bytes:
        flags = int(self.ready) | int(self.join) << 1 | int(self.welcome) << 2
        out = [_HELLO_HEAD.pack(flags, self.nonce, self.run, self.round, len(self.heard))]
        out += [_HEARD.pack(rid, n) for rid, n in self.heard]
        out.append(_U8.pack(len(self.settings)))
        for name, digest in self.settings:
            b = name.encode("utf-8")
            out.append(_U8.pack(len(b)) + b + digest)
        return b"".join(out)

    @classmethod
    def unpack(cls, data: bytes) -> "Hello":
        """The hello of ``data``; :class:`Rejected` ("malformed") when it is not one."""
        try:
            flags, nonce, run, round_, n_heard = _HELLO_HEAD.unpack_from(data)
            pos = _HELLO_HEAD.size
            heard = []
            for _ in range(n_heard):
                heard.append(_HEARD.unpack_from(data, pos))
                pos += _HEARD.size
            (n_set,) = _U8.unpack_from(data, pos)
            pos += 1
            settings = []
            for _ in range(n_set):
                (length,) = _U8.unpack_from(data, pos)
                name = data[pos + 1:pos + 1 + length].decode("utf-8")
                digest = data[pos + 1 + length:pos + 1 + length + DIGEST_BYTES]
                if len(digest) != DIGEST_BYTES:
                    raise Rejected("malformed", "truncated setting digest")
                settings.append((name, digest))
                pos += 1 + length + DIGEST_BYTES
        except (struct.error, UnicodeDecodeError) as exc:
            raise Rejected("malformed", f"not a hello: {exc}") from None
        if pos != len(data) or flags > 7:
            raise Rejected("malformed", "a hello's lengths do not add up")
        return cls(nonce, tuple(heard), bool(flags & 1), bool(flags & 2), bool(flags & 4), run, round_,
                   tuple(settings))


@dataclass(frozen=True)
class WireMessage:
    kind: int
    run_id: bytes
    sender: int
    incarnation: int
    seq: int
    round: int
    sources: tuple = ()
    provenance: tuple = ()      # floats (float64)
    shape: tuple = (0, 0)       # (height, width)
    dtype: int = DTYPE_NONE
    pixels: bytes = b""
    extra: bytes = b""

    @property
    def count(self) -> int:
        """A marker's number of keyframes sent in its round."""
        return _MARKER_EXTRA.unpack(self.extra)[0]

    @property
    def sent_ns(self) -> int:
        """When a keyframe, heartbeat or marker was sent (ns since the epoch)."""
        if self.kind in (KEYFRAME, HEARTBEAT):
            return _U64.unpack(self.extra)[0]
        return _MARKER_EXTRA.unpack(self.extra)[1]

    @property
    def hello(self) -> Hello:
        return Hello.unpack(self.extra)


def encode(msg: WireMessage, key: bytes) -> bytes:
    """The message's bytes, HMAC appended."""
    h, w = msg.shape
    body = [FIXED_HEADER.pack(MAGIC, WIRE_VERSION, msg.kind, msg.run_id, msg.sender, msg.incarnation, msg.seq, msg.round,
                        msg.dtype, h, w, len(msg.sources))]
    for s in msg.sources:
        b = s.encode("utf-8")
        body.append(bytes([len(b)]) + b)
    body.append(np.asarray(msg.provenance, dtype="<f8").tobytes())
    body.append(_U32.pack(len(msg.pixels)) + msg.pixels)
    body.append(_U32.pack(len(msg.extra)) + msg.extra)
    data = b"".join(body)
    return data + hmac.new(key, data, hashlib.sha256).digest()


def keyframe_size(sources, pixel_bytes: int) -> int:
    """Bytes on the wire of a keyframe over ``sources`` whose values take ``pixel_bytes``:
    what :func:`encode` of :func:`keyframe` gives (the in-process bandwidth of a binary
    keyframe encoding counts this)."""
    names = sum(1 + len(s.encode("utf-8")) for s in sources)
    return FIXED_HEADER.size + names + 8 * len(sources) + _U32.size + pixel_bytes + _U32.size + _U64.size + MAC_BYTES


def keyframe_shape(dim: int) -> tuple:
    """The (height, width) of a keyframe of ``dim`` values: the frame's for pixels, else 1 x dim."""
    return (FRAME_SHAPE[0], FRAME_SHAPE[1]) if dim == FRAME_SHAPE[0] * FRAME_SHAPE[1] else (1, int(dim))


def keyframe(run_id, sender, incarnation, seq, round_, sources, provenance, image: bytes,
             sent_ns: int = 0, shape: tuple = FRAME_SHAPE, dtype: int = None) -> WireMessage:
    return WireMessage(KEYFRAME, run_id, sender, incarnation, seq, round_, tuple(sources),
                       tuple(float(p) for p in provenance), (shape[0], shape[1]),
                       DTYPE_F32LE if dtype is None else dtype, image, _U64.pack(sent_ns))


def marker(run_id, sender, incarnation, seq, round_, count: int, sent_ns: int = 0) -> WireMessage:
    return WireMessage(MARKER, run_id, sender, incarnation, seq, round_, extra=_MARKER_EXTRA.pack(count, sent_ns))


def heartbeat(run_id, sender, incarnation, seq, round_, sent_ns: int = 0) -> WireMessage:
    return WireMessage(HEARTBEAT, run_id, sender, incarnation, seq, round_, extra=_U64.pack(sent_ns))


def hello(team, sender, incarnation, seq, body: Hello) -> WireMessage:
    """A hello: its run field is the team id (``team``), its body :class:`Hello`."""
    return WireMessage(HELLO, team, sender, incarnation, seq, body.round, extra=body.pack())


def decode(payload: bytes, key: bytes, *, run_id: bytes, team: tuple, sources: tuple, key_sender: int | None,
           team_id: bytes | None = None, shape: tuple = FRAME_SHAPE, keyframe_dtype: int = DTYPE_F32LE) -> WireMessage:
    """Check ``payload`` received on a key expression naming ``key_sender``; the message,
    or :class:`Rejected` with the reason (see the module docstring for the order).
    ``run_id`` is this run's nonce (:data:`NO_RUN` before it is agreed: every message but a
    hello is then another run's), ``team_id`` the team's id that hellos carry,
    ``keyframe_dtype`` the dtype code of the team's keyframe encoding."""
    n = len(payload)
    if n > MAX_MESSAGE_BYTES:
        raise Rejected("size", f"{n} bytes, over {MAX_MESSAGE_BYTES}")
    if n < FIXED_HEADER.size + 8 + MAC_BYTES:
        raise Rejected("malformed", f"{n} bytes: shorter than the fixed header")
    payload = bytes(payload)
    magic, version = payload[:4], payload[4]
    if magic != MAGIC:
        raise Rejected("malformed", "wrong magic")
    if version != WIRE_VERSION:
        raise Rejected("version", f"format version {version}, this program reads {WIRE_VERSION}")
    data, mac = payload[:-MAC_BYTES], payload[-MAC_BYTES:]
    if not hmac.compare_digest(hmac.new(key, data, hashlib.sha256).digest(), mac):
        raise Rejected("auth", "the HMAC does not match the team key")
    (_, _, kind, rid, sender, incarnation, seq, round_, dtype, h, w, n_src) = FIXED_HEADER.unpack_from(data)
    pos = FIXED_HEADER.size
    names = []
    try:
        for _ in range(n_src):
            length = data[pos]
            raw = data[pos + 1:pos + 1 + length]
            if len(raw) != length:
                raise Rejected("malformed", "truncated source name")
            names.append(raw.decode("utf-8"))
            pos += 1 + length
        prov_end = pos + 8 * n_src
        if prov_end + 4 > len(data):
            raise Rejected("malformed", "truncated provenance")
        provenance = np.frombuffer(data, dtype="<f8", count=n_src, offset=pos)
        (n_pix,) = _U32.unpack_from(data, prov_end)
        pix_end = prov_end + 4 + n_pix
        if pix_end + 4 > len(data):
            raise Rejected("malformed", "truncated pixels")
        pixels = data[prov_end + 4:pix_end]
        (n_extra,) = _U32.unpack_from(data, pix_end)
        if pix_end + 4 + n_extra != len(data):
            raise Rejected("malformed", "lengths do not add up to the message size")
        extra = data[pix_end + 4:]
    except (IndexError, UnicodeDecodeError, struct.error) as exc:
        raise Rejected("malformed", str(exc)) from None
    expected_run = team_id if kind == HELLO else run_id
    if rid != expected_run or rid == NO_RUN:
        what = "another team's hello" if kind == HELLO else "another run's message"
        raise Rejected("run", f"run {rid.hex()}: {what}")
    if key_sender is None or sender != key_sender:
        raise Rejected("sender", f"header says robot {sender}, the key expression robot {key_sender}")
    if sender not in team:
        raise Rejected("sender", f"robot {sender} is not in the team")
    if kind not in KINDS:
        raise Rejected("kind", f"unknown kind {kind}")
    msg = WireMessage(kind, rid, sender, incarnation, seq, round_, tuple(names), tuple(provenance.tolist()), (h, w),
                      dtype, pixels, extra)
    if kind == KEYFRAME:
        _check_keyframe(msg, sources, tuple(shape), keyframe_dtype)
    elif n_src or n_pix or dtype != DTYPE_NONE or (h, w) != (0, 0):
        raise Rejected("malformed", f"a {KINDS[kind]} carries no sources, provenance or pixels")
    elif kind == MARKER and len(extra) != _MARKER_EXTRA.size:
        raise Rejected("malformed", "a round marker carries only its keyframe count and time")
    elif kind == HEARTBEAT and len(extra) != _U64.size:
        raise Rejected("malformed", "a heartbeat carries only its time")
    elif kind == HELLO:
        msg.hello    # noqa: B018  (its body parses, or Rejected)
    return msg


def pixel_bytes(dtype: int, values: int) -> int:
    """The pixel bytes of a keyframe of ``values`` values of a dtype code."""
    return {DTYPE_F32LE: 4 * values, DTYPE_F16LE: 2 * values, DTYPE_U8RANGE: 8 + values}[dtype]


def pixel_values(msg: WireMessage) -> np.ndarray:
    """float64 values of a keyframe's pixels, decoded by its dtype code (checked). A forged
    or damaged message may hold a signalling NaN, whose cast raises numpy's "invalid"
    warning: ignored here, since what is not finite is rejected ("pixels") by the check."""
    with np.errstate(invalid="ignore"):
        if msg.dtype == DTYPE_F32LE:
            return np.frombuffer(msg.pixels, dtype="<f4").astype(np.float64)
        if msg.dtype == DTYPE_F16LE:
            return np.frombuffer(msg.pixels, dtype="<f2").astype(np.float64)
        lo, hi = np.frombuffer(msg.pixels[:8], dtype="<f4").astype(np.float64)
        return lo + np.frombuffer(msg.pixels[8:], dtype=np.uint8) * ((hi - lo) / 255.0)


def _check_keyframe(msg: WireMessage, sources: tuple, shape: tuple = FRAME_SHAPE, dtype: int = DTYPE_F32LE) -> None:
    if len(msg.extra) != _U64.size:
        raise Rejected("malformed", "a keyframe's extra bytes are its send time")
    if msg.shape != (shape[0], shape[1]):
        raise Rejected("shape", f"{msg.shape[0]}x{msg.shape[1]}, a keyframe is {shape[0]}x{shape[1]}")
    if msg.dtype != dtype:
        raise Rejected("dtype", f"dtype code {msg.dtype}, this team's keyframes are {DTYPE_ENCODING[dtype]} ({dtype})")
    if len(msg.pixels) != pixel_bytes(dtype, shape[0] * shape[1]):
        raise Rejected("shape", f"{len(msg.pixels)} pixel bytes for {msg.shape[0]}x{msg.shape[1]} "
                                f"{DTYPE_ENCODING[dtype]}")
    if msg.sources != tuple(sources):
        raise Rejected("sources", f"sources {msg.sources}, the team's are {tuple(sources)}")
    p = msg.provenance
    if not all(math.isfinite(v) and v >= 0.0 for v in p) or abs(math.fsum(p) - 1.0) > PROVENANCE_TOLERANCE:
        raise Rejected("provenance", "not on the simplex over the team's sources")
    x = pixel_values(msg)
    if not np.isfinite(x).all() or x.min() < 0.0 or x.max() > 1.0:
        raise Rejected("pixels", "NaN, inf or outside [0, 1]")


class Receiver:
    """Decodes, authenticates and validates what a robot receives, drops replays, and
    counts every rejection by reason (``rejected``) and every acceptance by kind.

    Heartbeats have a sequence of their own (a robot sends them from another thread), so
    they are checked for replay apart from the other kinds; hellos are not checked here (a
    restarted robot says hello before it knows its incarnation): their freshness is that of
    the nonces they echo (:mod:`team.net.robot`). ``shape``: of a keyframe, the frame's, or
    1 x a feature's length."""

    def __init__(self, key: bytes, run_id: bytes, team: tuple, sources: tuple, me: int, team_id: bytes | None = None,
                 shape: tuple = FRAME_SHAPE, dtype: int = DTYPE_F32LE):
        self.key, self.run_id, self.team, self.sources, self.me = key, run_id, tuple(team), tuple(sources), me
        self.team_id = team_id
        self.shape = tuple(shape)
        self.dtype = dtype       # the team's keyframe encoding's dtype code (DTYPE_ENCODING)
        self.rejected = dict.fromkeys(REASONS, 0)
        self.accepted = dict.fromkeys(KINDS.values(), 0)
        self._last = {}          # sender -> (incarnation, last seq accepted)
        self._last_beat = {}     # sender -> (incarnation, last heartbeat seq accepted)
        self.min_round = 0       # keyframes of earlier rounds are replays (a restarted robot's: older than it)

    def accept(self, key: str, payload: bytes) -> WireMessage | None:
        """The message, or None when rejected (and counted)."""
        try:
            msg = self.check(key, payload)
        except Rejected as exc:
            self.rejected[exc.reason] += 1
            return None
        return msg

    def check(self, key: str, payload: bytes) -> WireMessage:
        """The message, counted as accepted, or :class:`Rejected` (not counted: the caller
        may look at it again once the run's nonce is known)."""
        msg = decode(payload, self.key, run_id=self.run_id, key_sender=sender_of_key(key), team=self.team,
                     sources=self.sources, team_id=self.team_id, shape=self.shape, keyframe_dtype=self.dtype)
        self._check_fresh(msg)
        self.accepted[KINDS[msg.kind]] += 1
        return msg

    def count(self, reason: str) -> None:
        self.rejected[reason] += 1

    def _check_fresh(self, msg: WireMessage) -> None:
        if msg.kind == HELLO:        # a hello's freshness is its nonces' (team.net.robot), not its sequence
            return
        if msg.kind == KEYFRAME and msg.round < self.min_round:
            raise Rejected("replay", f"a keyframe of round {msg.round}, before round {self.min_round}")
        window = self._last_beat if msg.kind == HEARTBEAT else self._last
        last = window.get(msg.sender)
        if last is not None:
            inc, seq = last
            if msg.incarnation < inc or (msg.incarnation == inc and msg.seq <= seq):
                raise Rejected("replay", f"robot {msg.sender} incarnation {msg.incarnation} seq {msg.seq} "
                                         f"after incarnation {inc} seq {seq}")
        window[msg.sender] = (msg.incarnation, msg.seq)

    def state(self) -> dict:
        """What a checkpoint keeps: the last (incarnation, seq) accepted per sender."""
        return {str(k): list(v) for k, v in self._last.items()}

    def restore(self, state: dict) -> None:
        self._last = {int(k): (int(v[0]), int(v[1])) for k, v in state.items()}


MAX_KEY_FILE_BYTES = 4096


def read_key_file(path) -> bytes:
    """A team key file: 64 hex characters (32 bytes), as ``net`` writes it; only a regular
    file of at most :data:`MAX_KEY_FILE_BYTES` that its owner alone may read (as ssh asks
    of a private key), else one line."""
    raw = read_private_file(path, "the team key file", MAX_KEY_FILE_BYTES)
    try:
        key = bytes.fromhex(raw.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        raise InputError(f"{path} is not a team key: write {KEY_BYTES * 2} hex characters "
                         f"(e.g. python -c \"import secrets; print(secrets.token_hex(32))\" > team.key; "
                         f"chmod 600 team.key)") from None
    if len(key) != KEY_BYTES:
        raise InputError(f"{path} holds a {len(key)}-byte key: a team key is {KEY_BYTES} bytes ({KEY_BYTES * 2} hex)")
    return key
