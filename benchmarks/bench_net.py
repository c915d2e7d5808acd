"""Load run of the zenoh transport: N robot processes in lockstep at period 1 on loopback,
plain TCP (``--insecure``) against TLS with mutual authentication and access control
(the default), side by side in the same run.

    .venv/bin/python benchmarks/bench_net.py [--robots 5,20] [--rounds 300] [--links tcp,tls] [--repeats 3]
                                             [--dataset DIR]

Every robot sends one keyframe to every teammate every round (period 1) and a round
marker, over zenoh peers on 127.0.0.1 with explicit endpoints (``robot-team net``'s
launcher). Robots beyond the campus's five reuse the five cameras' frames (robot 7 sees
robot 1's, ...; id 6 is the blind robot's and is skipped). It counts every message sent
and received (each keyframe and marker must reach all N - 1 teammates: the benchmark fails
otherwise), the delivery latency (send to receipt, both clocks of this machine; p50 and
p99 over every keyframe and marker received, the first 20000 per robot) and the rounds per
second, beside the same team (same ids, period, rounds and frames) stepped in one process
in the same run: ``--repeats`` times each, interleaved (in-process, then each link), the
best of each kept, with the load average beside every figure. It then prints where a
networked round's time goes, per message, measured in this process on the messages the
robots send: encoding one keyframe (``wire.encode``: packing and the HMAC-SHA256), the
HMAC alone, checking one received (``wire.Receiver.check``: the HMAC again and every field),
and a round marker's; the rest of a round (the zenoh put and delivery, waiting at the
lockstep barrier for the slowest teammate) is the measured round time less these and the
in-process round.
Without --dataset it records a 200-frame dataset (seed 3) into out/bench-net-dataset once.
Choose --rounds so that the run takes the time you want (the issue's load run: 20 robots
for about 60 s). For each team size it prints TLS against TCP: the latency percentiles and
the rounds per second, and their ratios. The processes start together once every one has
loaded (``net``'s own start), so the rounds per second are of the rounds alone.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from recorded import bench_dataset  # noqa: E402  (benchmarks/recorded.py, beside this script)
from timing import best_time  # noqa: E402
from team.net import wire  # noqa: E402
from team.net.launcher import Launcher, make_key_file  # noqa: E402
from team.sources import DatasetSource  # noqa: E402
from team.team import BLIND_ID, Team, TeamConfig  # noqa: E402


def robot_ids(n: int) -> tuple:
    ids = [r for r in range(1, n + 2) if r != BLIND_ID]
    return tuple(ids[:n])


def camera_of(rid: int) -> int:
    k = rid - 1 if rid < BLIND_ID else rid - 2
    return k % 5 + 1


def in_process(ds, team: tuple, rounds: int, seed: int) -> float:
    """Rounds per second of the same team stepped in one process."""
    config = TeamConfig(team=team, period=1, seed=seed, rounds=rounds)
    source = DatasetSource(ds, (1, 2, 3, 4, 5), rounds, loop=True)
    t = Team(config)
    start = time.perf_counter()
    for r in range(rounds):
        frames = source(r)
        t.step({rid: frames[camera_of(rid)] for rid in team})
    return rounds / (time.perf_counter() - start)


def load() -> str:
    return "load average " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def message_costs(ds, team: tuple) -> dict:
    """Microseconds of one keyframe's and one marker's encoding and check, on a real frame
    (robot 1's first), with the team's sources; the HMAC alone over a keyframe's bytes."""
    import hashlib
    import hmac

    key, run_id = bytes(range(32)), bytes(range(1, 17))  # a run nonce (all zeros is "not agreed yet")
    sources = tuple(f"robot{r}" for r in team) + ("noise",)
    frame = (ds.load(1)["frames"][0].astype(np.float32) / np.float32(255.0)).tobytes()
    provenance = [1.0] + [0.0] * (len(sources) - 1)
    kf = wire.keyframe(run_id, team[0], 0, 1, 1, sources, provenance, frame, time.time_ns())
    mk = wire.marker(run_id, team[0], 0, 2, 1, 1, time.time_ns())
    kf_bytes, mk_bytes = wire.encode(kf, key), wire.encode(mk, key)
    receiver = wire.Receiver(key, run_id, team, sources, team[-1])
    kf_key, mk_key = wire.key_expr(b"t", "keyframe", team[0]), wire.key_expr(b"t", "marker", team[0])

    def check(k, payload):
        receiver._last.clear()  # every check a fresh sequence number, as in a run
        receiver.check(k, payload)

    n = 2000
    return {"keyframe_bytes": len(kf_bytes),
            "encode_keyframe": 1e6 * best_time(lambda: wire.encode(kf, key), 5, n),
            "hmac_keyframe": 1e6 * best_time(lambda: hmac.new(key, kf_bytes, hashlib.sha256).digest(), 5, n),
            "check_keyframe": 1e6 * best_time(lambda: check(kf_key, kf_bytes), 5, n),
            "encode_marker": 1e6 * best_time(lambda: wire.encode(mk, key), 5, n),
            "check_marker": 1e6 * best_time(lambda: check(mk_key, mk_bytes), 5, n)}


def net_run(ds, team: tuple, rounds: int, seed: int, tls: bool) -> dict:
    """One lockstep run of ``team`` over zenoh; its counts, latencies and rounds per second."""
    work = Path(tempfile.mkdtemp(prefix="bench-net-"))
    try:
        key = None if tls else make_key_file(work)
        launcher = Launcher(dataset=ds.path, team=team, period=1, seed=seed, rounds=rounds, loop=True, work=work,
                            key_file=key, lockstep=True, checkpoint_every=10 ** 6, cameras={r: camera_of(r) for r in team},
                            timeout=3600, say=lambda line: None, tls=tls)
        launcher.run()
        reports = {rid: json.loads((work / f"robot{rid}" / f"robot{rid}.inc0.json").read_text()) for rid in team}
        # rounds/s of the run itself: from the first robot's first round to the last robot's last
        span = max(s.last_round_at for s in launcher.robots.values()) - min(s.first_round_at
                                                                            for s in launcher.robots.values())
    finally:
        shutil.rmtree(work, ignore_errors=True)
    sent = {k: sum(r["sent"][k] for r in reports.values()) for k in ("keyframe", "marker")}
    received = {k: sum(r["received"][k] for r in reports.values()) for k in ("keyframe", "marker")}
    rejected = sum(sum(r["rejected"].values()) for r in reports.values())
    lat = np.concatenate([np.asarray(r["latency_ns"], dtype=np.float64) for r in reports.values()]) / 1e6
    return {"sent": sent, "received": received, "rejected": rejected, "expected": {k: v * (len(team) - 1)
                                                                                  for k, v in sent.items()},
            "p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)), "samples": int(lat.size),
            "rps": (rounds - 1) / span, "span": span}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", default="5,20", help="team sizes, comma-separated (default 5,20)")
    p.add_argument("--rounds", type=int, default=300)
    p.add_argument("--links", default="tcp,tls", help="tcp, tls or both (default tcp,tls)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dataset", default=None)
    p.add_argument("--repeats", type=int, default=3, help="runs of each, interleaved; the best kept (default 3)")
    p.add_argument("--no-local", action="store_true", help="skip the in-process team")
    args = p.parse_args()
    ds = bench_dataset(args.dataset, "bench-net-dataset", seed=3, frames=200, previews=False, progress=False)
    links = [x.strip() for x in args.links.split(",") if x.strip()]
    ok = True
    for n in (int(x) for x in args.robots.split(",")):
        team = robot_ids(n)
        runs, local = {}, None
        for k in range(args.repeats):
            if not args.no_local:
                rps = in_process(ds, team, args.rounds, args.seed)
                print(f"{len(team)} robots in one process, {args.rounds} rounds: {rps:.1f} rounds/s ({load()})",
                      flush=True)
                local = rps if local is None else max(local, rps)
            for link in links:
                print(f"{len(team)} robot processes ({','.join(map(str, team))}), lockstep, period 1, {args.rounds} "
                      f"rounds, {link} (repeat {k + 1} of {args.repeats})...", flush=True)
                r = net_run(ds, team, args.rounds, args.seed, tls=link == "tls")
                r["load"] = load()
                print(f"  keyframes sent {r['sent']['keyframe']}, received {r['received']['keyframe']} (expected "
                      f"{r['expected']['keyframe']}); markers sent {r['sent']['marker']}, received "
                      f"{r['received']['marker']} (expected {r['expected']['marker']}); rejected {r['rejected']}")
                print(f"  delivery latency over {r['samples']} messages: p50 {r['p50']:.2f} ms, p99 {r['p99']:.2f} ms; "
                      f"{r['rps']:.1f} rounds/s ({r['span']:.1f} s of rounds; {r['load']})", flush=True)
                if r["received"] != r["expected"] or r["rejected"]:
                    ok = False
                    print("  FAIL: not every message sent was received (or some were rejected)")
                if link not in runs or r["rps"] > runs[link]["rps"]:
                    runs[link] = r
        best = f"best of {args.repeats}" if args.repeats > 1 else "one run"
        if "tls" in runs and "tcp" in runs:
            a, b = runs["tls"], runs["tcp"]
            print(f"{len(team)} robots, TLS / TCP ({best}): p50 {a['p50']:.2f} / {b['p50']:.2f} ms "
                  f"({a['p50'] / b['p50']:.2f}x), p99 {a['p99']:.2f} / {b['p99']:.2f} ms ({a['p99'] / b['p99']:.2f}x), "
                  f"rounds/s {a['rps']:.1f} / {b['rps']:.1f} ({a['rps'] / b['rps']:.2f}x)")
        if local is not None:
            for link, r in runs.items():
                print(f"{len(team)} robots, {link} processes / one process ({best}, the same dataset, ids, period "
                      f"and {args.rounds} rounds): {r['rps']:.1f} / {local:.1f} rounds/s = {r['rps'] / local:.2f}x "
                      f"({r['load']})", flush=True)
            c = message_costs(ds, team)
            m = len(team) - 1   # each robot, each round: 1 keyframe and 1 marker out, m of each in
            wire_us = c["encode_keyframe"] + c["encode_marker"] + m * (c["check_keyframe"] + c["check_marker"])
            print(f"per message ({c['keyframe_bytes']} bytes a keyframe): encode a keyframe {c['encode_keyframe']:.1f} us "
                  f"(of which the HMAC {c['hmac_keyframe']:.1f} us), check one received {c['check_keyframe']:.1f} us; "
                  f"a marker {c['encode_marker']:.1f} / {c['check_marker']:.1f} us")
            for link, r in runs.items():
                round_us = 1e6 / r["rps"]
                # a robot process does its own robot's share of the in-process round, in parallel with the others
                own_us = 1e6 / local / len(team)
                rest = round_us - own_us - wire_us
                print(f"  {link}: a round {round_us:.0f} us = a robot's learning {own_us:.0f} us (the in-process round "
                      f"/ {len(team)}) + encoding and checking its {2 + 2 * m} messages {wire_us:.0f} us + the rest "
                      f"(zenoh put and delivery, the lockstep barrier, {os.cpu_count()} cores shared by "
                      f"{len(team)} processes) {rest:.0f} us")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
