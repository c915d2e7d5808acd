"""An outsider on a team's network: ``python -m team.net.fuzz MODE ...``, a plain zenoh peer
that the attack tests play (and that anyone can run against their own team).

It connects to the robots' endpoints (``--connect``) with zenoh's defaults and no key or
certificate, unless it is given some: ``--ca FILE`` (the team CA's certificate, which is
not secret: enough to try TLS), ``--tls-dir DIR --cert-of N`` (robot N's stolen
credentials: a teammate's certificate), ``--key-file`` (the team key). It learns the team
from the key expressions it sees. Modes:

- ``fuzz``: records some real messages of robot ``--as``, then publishes on that robot's
  keyframe key expression every kind of bad message: random bytes, truncated headers, a
  payload just over the wire format's limit and one of 10 MB, NaN pixels, provenance off
  the simplex, forged sender ids, an unknown robot, a wrong shape, replays of the real
  messages it recorded, and messages signed without the team key. Without ``--key-file``
  it signs with a key of its own (an outsider); with it, with the team key (to test the
  validation behind the authentication). With ``--wait-go`` it sends only once told (a
  second outsider recording at the same time would otherwise record, and "replay", this
  one's bad messages: they go on the same key expression). Writes to ``--out`` how many of each it sent and
  the reasons they must be rejected with, by the robot id of the key expression they went
  on: ``{"sent": {category: n}, "expected": {robot id: {reason: n}}}``. The 10 MB payload
  is over zenoh's own message limit: it never reaches a robot (``"dropped"``).
- ``listen``: subscribes to everything of the team (``robot-team/**``, or with
  ``--key-file`` the team's own prefix) and, when its standard input closes, writes what it
  received (``{"received": n, "keys": {...}, "peers": n}``) to ``--out``.
- ``record``: the same, keeping every payload, to ``--out`` (a JSON list of key and hex).
- ``replay``: publishes the messages of a ``record`` file (``--from``) on their key
  expressions when it reads ``go`` on its standard input, then writes what it sent.
- ``token``: declares the liveliness token of robot ``--as`` (as if it were alive) until
  its standard input closes.
- ``forge``: with the team key, signs keyframes of robot ``--as`` that would pass every
  check (this run's nonce, read from the traffic; sequence numbers far ahead) and
  publishes them on robot ``--as``'s key expression; and malformed ones on its own
  certificate's robot's (``--cert-of``), which that certificate may use. It puts only once
  it has a route from every robot of ``--team`` (a marker of each has come) and to each (its
  publishers know each robot's subscription: see :func:`mode_forge`), and says so
  (``outsider ready: routes to robots 1,2,3``); else one line, exit 2.

Each mode prints one line when it is connected and ready (``outsider ready``) and one when
it is done; the tests wait for those.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import hmac
import json
import queue
import secrets
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from common.files import write_json
from common.frames import FRAME_SHAPE
from memory import NOISE_SOURCE
from team.net import wire
from team.team import source_name

FRAME = 60 * 80


def _signed(data: bytes, key: bytes) -> bytes:
    return data + hmac.new(key, data, hashlib.sha256).digest()


def bad_messages(run_id: bytes, as_id: int, other_id: int, sources: tuple, key: bytes, team_key: bool,
                 rng: np.random.Generator, n: int = 5) -> list:
    """[(category, key expression's robot, payload, expected reason)]."""
    out = []
    image = rng.random(FRAME, dtype=np.float32).astype("<f4")
    prov = [0.0] * len(sources)
    prov[0] = 1.0

    def kf(sender=as_id, seq=None, provenance=prov, pixels=None, **kw):
        msg = wire.keyframe(run_id, sender, 0, 10 ** 9 + int(rng.integers(10 ** 6)) if seq is None else seq, 5,
                            sources, provenance, (image if pixels is None else pixels).tobytes(), time.time_ns())
        if kw:
            msg = wire.WireMessage(**{**msg.__dict__, **kw})
        return wire.encode(msg, key)

    signed_reason = (lambda reason: reason) if team_key else (lambda reason: "auth")
    for _ in range(n):
        out.append(("random bytes", as_id, rng.bytes(int(rng.integers(1, 30000))), "malformed"))
        whole = kf()
        cut = int(rng.integers(wire.FIXED_HEADER.size + 8 + wire.MAC_BYTES, len(whole) - 40))   # past the shortest check
        out.append(("truncated header", as_id, _signed(whole[:cut], key) if team_key else whole[:cut],
                    "malformed" if team_key else "auth"))
        out.append(("short message", as_id, whole[:int(rng.integers(0, 80))], "malformed"))
        nan = image.copy()
        nan[rng.integers(FRAME)] = np.nan
        out.append(("NaN pixels", as_id, kf(pixels=nan), signed_reason("pixels")))
        out.append(("pixels above 1", as_id, kf(pixels=image + 1.5), signed_reason("pixels")))
        off = list(prov)
        off[-1] = 0.7
        out.append(("provenance off the simplex", as_id, kf(provenance=off), signed_reason("provenance")))
        neg = [1.5, -0.5] + [0.0] * (len(sources) - 2)
        out.append(("negative provenance", as_id, kf(provenance=neg), signed_reason("provenance")))
        out.append(("forged sender id", as_id, kf(sender=other_id), signed_reason("sender")))
        out.append(("unknown robot", 99, kf(sender=99), signed_reason("sender")))
        out.append(("wrong shape", as_id, kf(shape=FRAME_SHAPE[::-1]), signed_reason("shape")))
        out.append(("without the team key", as_id, wire.encode(wire.keyframe(
            run_id, as_id, 0, 10 ** 9, 5, sources, prov, image.tobytes(), 0), secrets.token_bytes(32)), "auth"))
    out.append(("just over the size limit", as_id, b"\0" * (wire.MAX_MESSAGE_BYTES + 1), "size"))
    out.append(("10 MB payload", as_id, b"\0" * (10 * 1024 * 1024), "dropped"))
    return out


def config(args):
    """A plain zenoh peer's config: zenoh's defaults, the robots' endpoints, and only the
    credentials it was given. It listens nowhere and gossips nothing (zenoh's default peer
    listens on ``tcp/[::]:0``, every interface): its links are the ones it dials, to
    ``--connect``, each with its credentials, and stay on the address given."""
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("connect/endpoints", json.dumps(args.connect.split(",")))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    tls = {}
    if args.ca:
        tls = {"root_ca_certificate_base64": base64.b64encode(Path(args.ca).read_bytes()).decode(),
               "verify_name_on_connect": False}
    if args.tls_dir:
        d, name = Path(args.tls_dir), source_name(args.cert_of)
        b64 = {k: base64.b64encode((d / f).read_bytes()).decode() for k, f in
               (("ca", "ca.pem"), ("cert", f"{name}.pem"), ("key", f"{name}.key"))}
        tls = {"root_ca_certificate_base64": b64["ca"], "enable_mtls": True, "verify_name_on_connect": False,
               "connect_certificate_base64": b64["cert"], "connect_private_key_base64": b64["key"],
               "listen_certificate_base64": b64["cert"], "listen_private_key_base64": b64["key"]}
    if tls:
        c.insert_json5("transport/link/tls", json.dumps(tls))
    return c


class Traffic:
    """What the outsider's subscription to ``robot-team/**`` (or the team's own prefix, when
    it has the team key: access control refuses a teammate's certificate anything wider)
    receives, in order."""

    def __init__(self, session, key: bytes | None = None):
        self.q = queue.SimpleQueue()
        prefix = f"{wire.KEY_PREFIX}/{wire.team_id(key).hex()}" if key else wire.KEY_PREFIX
        self.sub = session.declare_subscriber(f"{prefix}/**",
                                              lambda s: self.q.put((str(s.key_expr), s.payload.to_bytes())))

    def wait(self, predicate, timeout: float):
        """The first (key, payload) that ``predicate`` accepts, or None within ``timeout``."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                key, payload = self.q.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return None
            if predicate(key, payload):
                return key, payload


def await_peers(session, args) -> None:
    """Wait (bounded by ``--timeout``) until it has a link to every endpoint of ``--connect``:
    zenoh dials again those not up when it started, but puts made before go nowhere."""
    want = len(args.connect.split(","))
    end = time.monotonic() + args.timeout
    while len(list(session.info.peers_zid())) < want and time.monotonic() < end:
        time.sleep(0.02)


def publisher(session, key: str, timeout: float = 60.0):
    """A publisher on ``key``, once zenoh knows a subscriber it reaches (a put before that
    goes nowhere); the wait is bounded."""
    pub = session.declare_publisher(key, reliability=zenoh.Reliability.RELIABLE,
                                    congestion_control=zenoh.CongestionControl.BLOCK)
    end = time.monotonic() + timeout
    while not pub.matching_status.matching and time.monotonic() < end:
        time.sleep(0.01)
    return pub


def _parts(key: str):
    parts = key.split("/")
    return parts if len(parts) == 4 and parts[0] == wire.KEY_PREFIX else None


def _stdin_closed() -> threading.Event:
    done = threading.Event()

    def read():
        for _ in sys.stdin:
            pass
        done.set()
    threading.Thread(target=read, daemon=True).start()
    return done


def _write(path, doc) -> None:
    write_json(path, doc)


def mode_fuzz(args, session) -> int:
    team = tuple(int(t) for t in args.team.split(","))
    sources = tuple(source_name(r) for r in team) + (NOISE_SOURCE,)
    other = next(r for r in team if r != args.as_id)
    key = wire.read_key_file(args.key_file) if args.key_file else secrets.token_bytes(32)
    traffic = Traffic(session)
    await_peers(session, args)
    print("outsider ready", flush=True)
    replays, team_hex, run_id = [], None, None
    while len(replays) < args.replays:     # learn the team and the run; record real messages of robot --as
        got = traffic.wait(lambda k, p: (_parts(k) or [0, 0, 0, 0])[2] in ("keyframe", "marker")
                           and _parts(k)[3] == str(args.as_id), args.timeout)
        if got is None:
            print("fuzz: no traffic from the team: is it running, at --connect?", file=sys.stderr)
            return 2
        k, payload = got
        team_hex, run_id = _parts(k)[1], payload[6:22]
        replays.append((_parts(k)[2], payload))
    if args.key_file and bytes.fromhex(team_hex) != wire.team_id(key):
        print("fuzz: the team key is not this team's", file=sys.stderr)
        return 2
    traffic.sub.undeclare()
    if args.wait_go:      # another outsider may be recording too: it must not record this one's messages
        print("fuzz recorded", flush=True)
        if sys.stdin.readline().strip() != "go":
            return 0
    rng = np.random.default_rng(args.seed)
    msgs = bad_messages(run_id, args.as_id, other, sources, key, bool(args.key_file), rng)
    publishers = {}

    def put(what, rid, payload):
        ke = f"{wire.KEY_PREFIX}/{team_hex}/{what}/{rid}"
        if ke not in publishers:
            publishers[ke] = publisher(session, ke)
        publishers[ke].put(payload)

    sent, expected = {}, {}     # expected: per robot id of the key expression, reason -> count
    msgs += [("replay of a real message", args.as_id, payload, "replay", what) for what, payload in replays]
    for category, rid, payload, reason, *what in msgs:
        put(what[0] if what else "keyframe", rid, payload)
        sent[category] = sent.get(category, 0) + 1
        if reason != "dropped":
            by = expected.setdefault(str(rid), {})
            by[reason] = by.get(reason, 0) + 1
    doc = {"team_key": bool(args.key_file), "as": args.as_id, "sent": sent, "expected": expected,
           "total": sum(sent.values())}
    _write(args.out, doc)
    print(f"fuzz done: {doc['total']} messages, {'with' if args.key_file else 'without'} the team key: "
          f"{json.dumps(sent)}", flush=True)
    _stdin_closed().wait(args.timeout)    # stay connected until told: zenoh delivers what was put
    return 0


def mode_listen(args, session, keep: bool) -> int:
    got, lock = [], threading.Lock()

    def on(sample):
        with lock:
            got.append((str(sample.key_expr), sample.payload.to_bytes() if keep else b""))
    # with the team key it knows the team's prefix: access control takes a subscription to it from
    # a teammate's certificate (robot-team/** is wider than any rule, and refused)
    prefix = (f"{wire.KEY_PREFIX}/{wire.team_id(wire.read_key_file(args.key_file)).hex()}" if args.key_file
              else wire.KEY_PREFIX)
    sub = session.declare_subscriber(f"{prefix}/**", on)
    if args.tls_dir or args.wait_links:    # one that can link waits until it has (one without credentials cannot)
        await_peers(session, args)
    print("outsider ready", flush=True)
    _stdin_closed().wait(args.timeout)
    sub.undeclare()
    with lock:
        keys = {}
        for k, _ in got:
            parts = _parts(k)
            what = parts[2] if parts else k
            keys[what] = keys.get(what, 0) + 1
        if keep:
            _write(args.out, [[k, p.hex()] for k, p in got])
        else:
            _write(args.out, {"received": len(got), "keys": keys,
                              "peers": len(list(session.info.peers_zid()))})
    print(f"outsider done: received {len(got)} messages {json.dumps(keys)}", flush=True)
    return 0


def mode_replay(args, session) -> int:
    recorded = json.loads(Path(args.from_file).read_text())
    publishers = {}
    traffic = Traffic(session)          # ready once it hears the team: connected, its subscriptions known
    await_peers(session, args)
    if traffic.wait(lambda k, p: _parts(k) is not None, args.timeout) is None:
        print("replay: no traffic from the team: is it running, at --connect?", file=sys.stderr)
        return 2
    traffic.sub.undeclare()
    print("outsider ready", flush=True)
    if sys.stdin.readline().strip() != "go":
        return 0
    by = {}
    for key, payload in recorded:
        if key not in publishers:
            publishers[key] = publisher(session, key)
        publishers[key].put(bytes.fromhex(payload))
        parts = _parts(key)
        rid = parts[3] if parts else "?"
        what = parts[2] if parts else key
        by.setdefault(rid, {})
        by[rid][what] = by[rid].get(what, 0) + 1
    _write(args.out, {"replayed": len(recorded), "by_robot": by})
    print(f"outsider done: replayed {len(recorded)} messages", flush=True)
    _stdin_closed().wait(args.timeout)
    return 0


def mode_token(args, session) -> int:
    traffic = Traffic(session)
    await_peers(session, args)
    got = traffic.wait(lambda k, p: _parts(k) is not None, args.timeout)
    if got is None:
        print("token: no traffic from the team: is it running, at --connect?", file=sys.stderr)
        return 2
    team_hex = _parts(got[0])[1]
    token = session.liveliness().declare_token(f"{wire.KEY_PREFIX}/{team_hex}/alive/{args.as_id}")
    print("outsider ready", flush=True)
    _stdin_closed().wait(args.timeout)
    token.undeclare()
    print("outsider done", flush=True)
    return 0


def _tokens_seen(session, prefix: str, team: tuple, timeout: float) -> set:
    """The robots of ``team`` whose liveliness token this session has been told of within
    ``timeout`` (a liveliness subscriber with history, declared now)."""
    seen, lock, every = set(), threading.Lock(), threading.Event()

    def on(sample):
        parts = _parts(str(sample.key_expr))
        if parts and parts[3].isdigit() and sample.kind == zenoh.SampleKind.PUT:
            with lock:
                seen.add(int(parts[3]))
                if seen >= set(team):
                    every.set()
    sub = session.liveliness().declare_subscriber(f"{prefix}/alive/*", on, history=True)
    every.wait(timeout)
    sub.undeclare()
    with lock:
        return set(seen)


def mode_forge(args, session) -> int:
    team = tuple(int(t) for t in args.team.split(","))
    sources = tuple(source_name(r) for r in team) + (NOISE_SOURCE,)
    key = wire.read_key_file(args.key_file)
    prefix = f"{wire.KEY_PREFIX}/{wire.team_id(key).hex()}"
    traffic = Traffic(session, key)
    await_peers(session, args)
    # A route from every robot: a marker of each has come (its link to this peer is up and its
    # access control lets this certificate be sent the team's messages).
    markers, end = {}, time.monotonic() + args.timeout
    while set(markers) != set(team):
        got = traffic.wait(lambda k, p: (_parts(k) or [0, 0, 0, 0])[2] == "marker", max(0.0, end - time.monotonic()))
        if got is None:
            missing = sorted(set(team) - set(markers))
            print(f"forge: no marker came from robots {','.join(map(str, missing))} within {args.timeout:g} s "
                  f"(--timeout): no route from them; is the team running, at --connect?", file=sys.stderr)
            return 2
        markers[int(_parts(got[0])[3])] = got
    team_hex, run_id = _parts(got[0])[1], got[1][6:22]
    traffic.sub.undeclare()      # else its own subscription is the "subscriber" its publishers wait for
    # A route to every robot: its publishers are declared first, then a liveliness subscriber.
    # Each robot answers on its one link in order, its subscription matching the publishers'
    # key expressions before its token (both declared by it long before), so once every
    # robot's token is seen, the publishers know every robot's subscription.
    pubs = {ke: publisher(session, ke) for ke in (f"{wire.KEY_PREFIX}/{team_hex}/keyframe/{rid}"
                                                   for rid in (args.as_id, args.cert_of))}
    alive = _tokens_seen(session, prefix, team, max(0.0, end - time.monotonic()))
    if alive != set(team):
        missing = sorted(set(team) - alive)
        print(f"forge: the liveliness token of robots {','.join(map(str, missing))} did not come within "
              f"{args.timeout:g} s (--timeout): no route to them", file=sys.stderr)
        return 2
    print(f"outsider ready: routes to robots {','.join(map(str, team))}", flush=True)
    rng = np.random.default_rng(args.seed)
    image = rng.random(FRAME, dtype=np.float32).astype("<f4")
    prov = [0.0] * len(sources)
    prov[team.index(args.as_id)] = 1.0
    sent = {"forged": 0, "own malformed": 0}
    for k in range(args.count):
        for rid, payload, what in (
                (args.as_id, wire.encode(wire.keyframe(run_id, args.as_id, 0, 10 ** 12 + k, 1, sources, prov,
                                                        image.tobytes(), time.time_ns()), key), "forged"),
                (args.cert_of, b"not a message" * (k + 1), "own malformed")):
            pubs[f"{wire.KEY_PREFIX}/{team_hex}/keyframe/{rid}"].put(payload)
            sent[what] += 1
    _write(args.out, {"sent": sent})
    print(f"outsider done: {json.dumps(sent)}", flush=True)
    _stdin_closed().wait(args.timeout)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m team.net.fuzz", description=__doc__.splitlines()[0])
    p.add_argument("mode", choices=["fuzz", "listen", "record", "replay", "token", "forge"])
    p.add_argument("--connect", required=True, help="the robots' endpoints, comma-separated")
    p.add_argument("--team", default=None, help="the team's robot ids, e.g. 1,2,3 (fuzz, forge)")
    p.add_argument("--as", dest="as_id", type=int, default=None, help="the robot it plays")
    p.add_argument("--key-file", default=None, help="sign with the team key (default: an outsider's key)")
    p.add_argument("--ca", default=None, help="the team CA's certificate (public): enough to try TLS")
    p.add_argument("--tls-dir", default=None, help="a team's credentials directory (with --cert-of)")
    p.add_argument("--cert-of", type=int, default=None, help="the robot whose certificate and key it uses")
    p.add_argument("--from", dest="from_file", default=None, help="replay: a record file")
    p.add_argument("--replays", type=int, default=5, help="fuzz: real messages to record and replay (default 5)")
    p.add_argument("--count", type=int, default=5, help="forge: messages of each kind (default 5)")
    p.add_argument("--wait-go", action="store_true",
                   help="fuzz: once recorded, print 'fuzz recorded' and send only after a line 'go' on standard "
                        "input (two outsiders at once: neither records the other's messages as real ones)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timeout", type=float, default=300.0, help="seconds it waits for anything at most")
    p.add_argument("--wait-links", action="store_true",
                   help="listen, record: be ready only once linked to every endpoint (plain TCP)")
    p.add_argument("--out", required=True, help="JSON file of what it sent or received")
    args = p.parse_args(argv)
    session = zenoh.open(config(args))
    try:
        if args.mode == "fuzz":
            return mode_fuzz(args, session)
        if args.mode in ("listen", "record"):
            return mode_listen(args, session, keep=args.mode == "record")
        if args.mode == "replay":
            return mode_replay(args, session)
        if args.mode == "token":
            return mode_token(args, session)
        return mode_forge(args, session)
    finally:
        session.close()


if __name__ == "__main__":
    raise SystemExit(main())
