"""The networked team against an outsider and a careless user: each attack is played by a
plain zenoh peer (``python -m team.net.fuzz``: zenoh's defaults, no key, no certificate
unless it has stolen some). Every process talks on loopback only, is bounded by a timeout
and is ended by its pid; the tests wait on lines the programs print, never on sleeps."""

import json
import os
import re
import signal
import socket
import subprocess
import sys

import pytest

from tests.conftest import ROOT, Lines, popen_cli, run_cli


def _memories(d, team):
    return {r: (d / f"robot{r}_memory.npz").read_bytes() for r in team}


def _outsider(mode, *args, out):
    """A plain zenoh peer (team.net.fuzz MODE), with a pipe to its stdin to end it."""
    proc = subprocess.Popen([sys.executable, "-m", "team.net.fuzz", mode, *map(str, args), "--out", str(out),
                             "--timeout", "240"], cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    return proc, Lines(proc)


def _end(*procs):
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()


def _endpoints(lines, team):
    return [lines.wait(rf"net: robot {r} incarnation 0 pid \d+ listening on (\S+)").group(1) for r in team]


def _round_of(lines, rid):
    """The newest round robot ``rid`` was seen at in ``lines`` (its --log-every lines)."""
    rounds = [int(m.group(1)) for line in lines.seen for m in [re.fullmatch(rf"robot {rid} round (\d+)", line)] if m]
    return max(rounds, default=0)


def _wait_round(lines, rid, at_least):
    while True:
        m = lines.wait(rf"robot {rid} round (\d+)|results in .*", timeout=180)
        if m.group(0).startswith("results in"):
            raise AssertionError(f"the team finished before robot {rid} reached round {at_least}")
        if int(m.group(1)) >= at_least:
            return


def _finish(proc, lines):
    lines.wait(r"results in .*", timeout=240)
    assert proc.wait(timeout=120) == 0, proc.stderr.read().decode()


def _work(out):
    [work] = out.parent.glob(f".{out.name}.net-*")
    return work


# ------------------------------------------------------------------ TLS: an outsider cannot connect or read


def test_under_tls_an_outsider_can_neither_connect_nor_read_a_keyframe(small_dataset, tmp_path):
    rounds = 3000
    out = tmp_path / "run"
    proc = popen_cli("net", small_dataset.path, "--team", "1,2", "--period", "5", "--seed", "3", "--rounds", rounds,
                     "--loop", "--lockstep", "--realtime", "--fps", "300", "--out", out, "--no-figures",
                     "--keep-work", "--log-every", "50", "--timeout", "300")
    lines = Lines(proc)
    procs = [proc]
    try:
        endpoints = _endpoints(lines, (1, 2))
        assert all(e.startswith("tls/") for e in endpoints)
        tcp = ",".join(e.replace("tls/", "tcp/") for e in endpoints)
        ca = _work(out) / "tls" / "ca.pem"
        plain, plain_lines = _outsider("listen", "--connect", tcp, out=tmp_path / "plain.json")
        with_ca, ca_lines = _outsider("listen", "--connect", ",".join(endpoints), "--ca", ca, out=tmp_path / "ca.json")
        # the control: the same peer with a teammate's stolen certificate does read (robot 2's: a subscriber)
        thief, thief_lines = _outsider("listen", "--connect", ",".join(endpoints), "--tls-dir", ca.parent,
                                       "--cert-of", 2, "--key-file", ca.parent / "team.key", out=tmp_path / "thief.json")
        procs += [plain, with_ca, thief]
        for ol in (plain_lines, ca_lines, thief_lines):
            ol.wait("outsider ready")
        ready_at = _round_of(lines, 1)
        assert ready_at < rounds - 600, f"the outsiders came too late to watch (round {ready_at})"
        _wait_round(lines, 1, ready_at + 500)      # 500 rounds of keyframes went by while they listened
        for p in (plain, with_ca, thief):
            p.stdin.close()
            assert p.wait(timeout=120) == 0
        _finish(proc, lines)
    finally:
        _end(*procs)
    plain_doc, ca_doc, thief_doc = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("plain", "ca", "thief"))
    assert plain_doc["received"] == 0 and plain_doc["peers"] == 0, plain_doc     # plain TCP: no link at all
    assert ca_doc["received"] == 0 and ca_doc["peers"] == 0, ca_doc              # TLS without a client certificate
    assert thief_doc["keys"].get("keyframe", 0) > 0, thief_doc     # with one, it reads: the control
    result = json.loads((out / "result.json").read_text())
    assert result["net"]["links"] == "tls"
    assert all(sum(r["messages_rejected"].values()) == 0 for r in result["net"]["robots"].values())


def test_a_teammates_certificate_cannot_publish_as_another_robot(small_dataset, tmp_path):
    # The thief holds robot 3's certificate and the team key: it signs keyframes of robot 1 that would pass
    # every check of the wire format. Zenoh's access control drops them before any robot sees them; what
    # it sends under robot 3's own key expression does arrive (and, malformed, is rejected and counted).
    rounds, team = 1500, "1,2,3"
    common = ["--team", team, "--period", "5", "--seed", "3", "--rounds", rounds, "--loop", "--no-figures"]
    out = tmp_path / "net"
    proc = popen_cli("net", small_dataset.path, *common, "--lockstep", "--realtime", "--fps", "300", "--out", out,
                     "--log-every", "50", "--timeout", "300")
    lines = Lines(proc)
    procs = [proc]
    try:
        endpoints = _endpoints(lines, (1, 2, 3))
        tls = _work(out) / "tls"
        thief, thief_lines = _outsider("forge", "--connect", ",".join(endpoints), "--tls-dir", tls, "--cert-of", 3,
                                       "--key-file", tls / "team.key", "--team", team, "--as", 1, "--count", 5,
                                       out=tmp_path / "forge.json")
        procs.append(thief)
        # it puts only once it has a route from and to every robot (its links are the ones it dials)
        thief_lines.wait(r"outsider ready: routes to robots 1,2,3", timeout=260)   # past its own --timeout 240: its line says why
        thief_lines.wait(r"outsider done: .*", timeout=60)
        assert _round_of(lines, 1) < rounds - 300, "the thief came too late"
        _finish(proc, lines)
        thief.stdin.close()
        assert thief.wait(timeout=60) == 0
    finally:
        _end(*procs)
    assert json.loads((tmp_path / "forge.json").read_text())["sent"] == {"forged": 5, "own malformed": 5}
    result = json.loads((out / "result.json").read_text())
    robots = result["net"]["robots"]
    rejected = {name: {k: v for k, v in r["messages_rejected"].items() if v} for name, r in robots.items()}
    # Its puts alternate, forged (robot 1's key) and malformed (its own), once it knew every robot's
    # subscription: robots 1 and 2 got the malformed ones, over the links the forged ones took, at the same time.
    assert rejected["robot1"] == rejected["robot2"] == {"malformed": 5}, rejected
    assert rejected["robot3"] == {}            # it does not listen to its own key expression
    for name, r in robots.items():             # and not one forged keyframe of robot 1 was taken
        assert r["messages_received"]["keyframe"] == 2 * rounds // 5, name
    learned = run_cli("learn", small_dataset.path, *common, "--out", tmp_path / "learn", "--quiet", timeout=300)
    assert learned.returncode == 0, learned.stderr
    assert _memories(out, (1, 2, 3)) == _memories(tmp_path / "learn", (1, 2, 3))


# ------------------------------------------------------------------ --insecure: replays and forged tokens


def _key(tmp_path):
    import secrets
    key = tmp_path / "team.key"
    key.write_text(secrets.token_hex(32))
    key.chmod(0o600)
    return key


def test_a_replay_of_an_earlier_run_is_rejected_and_counted_and_changes_nothing(small_dataset, tmp_path):
    key = _key(tmp_path)
    common = ["--team", "1,2", "--period", "5", "--seed", "3", "--loop", "--no-figures"]
    net = ["net", small_dataset.path, *common, "--lockstep", "--realtime", "--fps", "300", "--insecure", "--key-file",
           key, "--log-every", "50", "--timeout", "300"]
    # run A, recorded by the outsider from its first round to its end
    proc = popen_cli(*net, "--rounds", 600, "--out", tmp_path / "a")
    lines = Lines(proc)
    procs = [proc]
    try:
        endpoints = _endpoints(lines, (1, 2))
        rec, rec_lines = _outsider("record", "--connect", ",".join(endpoints), "--wait-links",
                                   out=tmp_path / "recorded.json")
        procs.append(rec)
        rec_lines.wait("outsider ready")
        _finish(proc, lines)
        rec.stdin.close()
        assert rec.wait(timeout=60) == 0
    finally:
        _end(*procs)
    recorded = json.loads((tmp_path / "recorded.json").read_text())
    assert any("/keyframe/" in k for k, _ in recorded) and any("/marker/" in k for k, _ in recorded)
    # run B with the same key and settings; the outsider replays all of run A into it
    rounds = 1500
    proc = popen_cli(*net, "--rounds", rounds, "--out", tmp_path / "b")
    lines = Lines(proc)
    procs = [proc]
    try:
        endpoints = _endpoints(lines, (1, 2))
        rep, rep_lines = _outsider("replay", "--connect", ",".join(endpoints), "--from", tmp_path / "recorded.json",
                                   out=tmp_path / "replayed.json")
        procs.append(rep)
        rep_lines.wait("outsider ready")
        _wait_round(lines, 1, 100)
        rep.stdin.write("go\n")
        rep.stdin.flush()
        rep_lines.wait(r"outsider done: .*", timeout=120)
        assert _round_of(lines, 1) < rounds - 500, "the replay came too late"
        _finish(proc, lines)
        rep.stdin.close()
        assert rep.wait(timeout=60) == 0
    finally:
        _end(*procs)
    by = json.loads((tmp_path / "replayed.json").read_text())["by_robot"]
    result = json.loads((tmp_path / "b" / "result.json").read_text())
    for rid in (1, 2):
        other = str(3 - rid)
        r = result["net"]["robots"][f"robot{rid}"]
        # every message of run A from its teammate: rejected as another run's, and counted
        assert {k: v for k, v in r["messages_rejected"].items() if v} == {"run": sum(by[other].values())}, r
        assert r["messages_received"]["keyframe"] == rounds // 5 and r["messages_received"]["marker"] == rounds
    learned = run_cli("learn", small_dataset.path, *common, "--rounds", rounds, "--out", tmp_path / "learn", "--quiet",
                      timeout=300)
    assert learned.returncode == 0, learned.stderr
    assert _memories(tmp_path / "b", (1, 2)) == _memories(tmp_path / "learn", (1, 2))
    # robot 1 alone with the same key, while the outsider replays robot 2 of run A: it does not run with a ghost
    port = _free_port()
    robot = subprocess.Popen([sys.executable, "-m", "team", "robot", "--id", "1", "--dataset", str(small_dataset.path),
                              "--team", "1,2", "--period", "5", "--seed", "3", "--rounds", "600", "--loop", "--lockstep",
                              "--insecure", "--key-file", str(key), "--out", str(tmp_path / "alone"),
                              "--listen", f"tcp/127.0.0.1:{port}", "--start-timeout", "20"], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rep, rep_lines = _outsider("replay", "--connect", f"tcp/127.0.0.1:{port}", "--from", tmp_path / "recorded.json",
                               out=tmp_path / "replayed2.json")
    try:
        rep_lines.wait("outsider ready")
        rep.stdin.write("go\n")
        rep.stdin.flush()
        rep_lines.wait(r"outsider done: .*", timeout=120)
        stdout, stderr = robot.communicate(timeout=120)
        rep.stdin.close()
        rep.wait(timeout=60)
    finally:
        _end(robot, rep)
    assert robot.returncode == 2 and "round" not in stdout, stdout
    err = [line for line in stderr.strip().splitlines() if not line.startswith("robot-team robot: --insecure: links")]
    assert len(err) == 1 and "teammates 2 did not answer" in err[0] and "of another run" in err[0], stderr
    assert "nothing at all came" not in err[0]


def test_a_forged_liveliness_token_does_not_hold_the_team_past_the_lease(small_dataset, tmp_path):
    key = _key(tmp_path)
    rounds, kill = 1500, 900
    out = tmp_path / "run"
    proc = popen_cli("net", small_dataset.path, "--team", "1,2,3", "--period", "5", "--seed", "3", "--rounds", rounds,
                     "--loop", "--lockstep", "--realtime", "--fps", "300", "--insecure", "--key-file", key,
                     "--kill", f"3@{kill}", "--out", out, "--no-figures", "--log-every", "50", "--timeout", "300")
    lines = Lines(proc)
    procs = [proc]
    try:
        endpoints = _endpoints(lines, (1, 2, 3))
        token, token_lines = _outsider("token", "--connect", ",".join(endpoints), "--as", 3,
                                       out=tmp_path / "token.json")
        procs.append(token)
        token_lines.wait("outsider ready")         # "robot 3 is alive", declared while robot 3 still runs
        assert _round_of(lines, 1) < kill, "the token came after the kill"
        lines.wait(rf"net: SIGKILL robot 3 \(pid \d+\) at round {kill}", timeout=180)
        left = int(lines.wait(r"robot 1 sees robot 3 leave at round (\d+)", timeout=180).group(1))
        _finish(proc, lines)                       # the token is still declared: the team went on all the same
        assert token.poll() is None
        token.stdin.close()
        token.wait(timeout=60)
    finally:
        _end(*procs)
    assert left in (kill, kill + 1)                # the barrier held it no longer than the lease
    result = json.loads((out / "result.json").read_text())
    for name in ("robot1", "robot2"):
        assert result["net"]["robots"][name]["rounds_completed"] == rounds
    assert {(e["event"], e["robot"]) for e in result["net"]["events"]} >= {("kill", "robot3"), ("left", "robot3")}


# ------------------------------------------------------------------ robots started by hand


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.fixture(scope="module")
def credentials(tmp_path_factory):
    d = tmp_path_factory.mktemp("creds") / "team"
    res = run_cli("certs", "--team", "1,2", "--out", d)
    assert res.returncode == 0, res.stderr
    assert oct(d.stat().st_mode & 0o777) == "0o700"
    assert all(oct(p.stat().st_mode & 0o777) == "0o600" for p in d.iterdir())
    return d


def _robot(ds, rid, ports, out, *extra, tls=None):
    args = [sys.executable, "-m", "team", "robot", "--id", str(rid), "--dataset", str(ds.path), "--team", "1,2",
            "--seed", "3", "--loop", "--out", str(out), "--listen", f"tls/127.0.0.1:{ports[rid]}",
            "--connect", f"tls/127.0.0.1:{ports[3 - rid]}", "--tls-dir", str(tls), *map(str, extra)]
    return subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_robots_whose_settings_differ_are_refused_in_one_line_on_both_sides(small_dataset, tmp_path, credentials):
    ports = {1: _free_port(), 2: _free_port()}
    a = _robot(small_dataset, 1, ports, tmp_path / "r1", "--period", "5", "--start-timeout", "60", tls=credentials)
    b = _robot(small_dataset, 2, ports, tmp_path / "r2", "--period", "15", "--lockstep", "--start-timeout", "60",
               tls=credentials)
    try:
        outs = [p.communicate(timeout=120) for p in (a, b)]
    finally:
        _end(a, b)
    for p, (stdout, stderr), other in ((a, outs[0], 2), (b, outs[1], 1)):
        lines = stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1, stderr
        assert f"refuses robot {other}" in lines[0] and "period, lockstep" in lines[0] and "--period" in lines[0]
        assert "round" not in stdout


def test_robots_with_different_keys_say_the_key_may_differ(small_dataset, tmp_path):
    ports = {1: _free_port(), 2: _free_port()}
    procs = []
    for rid in (1, 2):
        key = tmp_path / f"k{rid}"
        key.write_text(f"{rid}" * 64)
        key.chmod(0o600)
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "team", "robot", "--id", str(rid), "--dataset", str(small_dataset.path), "--team",
             "1,2", "--out", str(tmp_path / f"r{rid}"), "--listen", f"tcp/127.0.0.1:{ports[rid]}", "--connect",
             f"tcp/127.0.0.1:{ports[3 - rid]}", "--insecure", "--key-file", str(key), "--start-timeout", "10"],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    try:
        outs = [p.communicate(timeout=120) for p in procs]
    finally:
        _end(*procs)
    for p, (_, stderr) in zip(procs, outs):
        lines = [line for line in stderr.strip().splitlines()
                 if not line.startswith("robot-team robot: --insecure: links")]
        assert p.returncode == 2 and len(lines) == 1, stderr
        assert "did not answer" in lines[0] and "under another team key" in lines[0], lines[0]


def test_a_killed_robot_restarts_with_the_same_command(small_dataset, tmp_path, credentials):
    ports = {1: _free_port(), 2: _free_port()}
    rounds = 20000    # 100 s at 200 rounds/s: far more than the two restarts take on a loaded machine (30 s was not)
    common = ["--period", "5", "--rounds", rounds, "--lockstep", "--realtime", "--fps", "200", "--checkpoint-every", 50]
    one = _robot(small_dataset, 1, ports, tmp_path / "r1", *common, tls=credentials)
    two = _robot(small_dataset, 2, ports, tmp_path / "r2", *common, tls=credentials)
    lines1, lines2 = Lines(one), Lines(two)
    procs = [one, two]
    try:
        lines2.wait("robot 2 round 160")
        os.kill(two.pid, signal.SIGKILL)
        two.wait(timeout=60)
        lines1.wait(r"robot 1 sees robot 2 leave at round \d+")
        # a robot started anew (another --out, no checkpoint) while its team runs: one line, not a ghost
        fresh = _robot(small_dataset, 2, ports, tmp_path / "fresh", *common, "--start-timeout", 60, tls=credentials)
        procs.append(fresh)
        _, err = fresh.communicate(timeout=120)
        assert fresh.returncode == 2 and "already running" in err and "holds no checkpoint" in err, err
        assert len(err.strip().splitlines()) == 1
        again = _robot(small_dataset, 2, ports, tmp_path / "r2", *common, tls=credentials)   # the same command
        procs.append(again)
        lines3 = Lines(again)
        joined = int(lines3.wait(r"robot 2 incarnation 1 resumed from its checkpoint of round 150, joining at round "
                                 r"(\d+)", timeout=180).group(1))
        lines1.wait(r"robot 1 sees robot 2 rejoin at round \d+", timeout=180)
        rest = lines3.rest(timeout=240)
        assert again.wait(timeout=60) == 0 and any(line.startswith("robot 2 done: ") for line in rest)
        lines1.rest(timeout=240)
        assert one.wait(timeout=60) == 0
    finally:
        _end(*procs)
    assert joined > 160
    report1 = json.loads((tmp_path / "r1" / "robot1.inc0.json").read_text())
    assert report1["state"] == "done" and report1["rejected"]["replay"] == 0, report1["rejected"]
    report2 = json.loads((tmp_path / "r2" / "robot2.inc1.json").read_text())
    assert report2["state"] == "done" and report2["start_round"] == joined and report2["rounds_done"] == rounds
    assert not [line for line in lines1.seen if "robot 2 join" in line]       # no false "join" line


# ------------------------------------------------------------------ a closed pipe, a bounded inbox


def test_net_piped_into_head_finishes_its_run(small_dataset, tmp_path):
    out = tmp_path / "run"
    proc = popen_cli("net", small_dataset.path, "--team", "1,2", "--period", "5", "--seed", "3", "--rounds", 200,
                     "--lockstep", "--no-figures", "--out", out, "--timeout", "300", "--quiet")
    try:
        proc.stdout.readline()             # `| head -1`: one line read, then the pipe is closed
        proc.stdout.close()
        assert proc.wait(timeout=300) == 0
        err = proc.stderr.read().decode()
    finally:
        _end(proc)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert json.loads((out / "result.json").read_text())["rounds"] == 200


def test_a_robot_inbox_is_bounded_and_oversized_samples_are_not_copied():
    from team.net import wire
    from team.net.robot import NetRobot, zenoh_config

    class Payload:
        def __init__(self, n):
            self.n, self.copied = n, False

        def __len__(self):
            return self.n

        def to_bytes(self):
            self.copied = True
            return b"\0" * self.n

    class Sample:
        def __init__(self, key, n):
            self.key_expr, self.payload = key, Payload(n)

    robot = NetRobot(robot_id=1, team=(1, 2), frames=None, period=5, seed=0, rounds=10, key=b"k" * 32, out=".")
    key = wire.key_expr(robot.team_id, "keyframe", 2)
    big = Sample(key, wire.MAX_MESSAGE_BYTES + 1)
    robot._on_sample(big)
    assert not big.payload.copied and robot._inbox.qsize() == 0
    for _ in range(wire.INBOX_LIMIT + 7):
        robot._on_sample(Sample(key, 100))
    assert robot._inbox.qsize() == wire.INBOX_LIMIT
    robot._show_rejections(force=True)
    assert robot.receiver.rejected["size"] == 1 and robot.receiver.rejected["overflow"] == 7
    limit = json.loads(zenoh_config([], []).get_json("transport/link/rx/max_message_size"))
    assert wire.MAX_MESSAGE_BYTES < limit <= wire.MAX_MESSAGE_BYTES + wire.ZENOH_OVERHEAD


def test_the_viewers_certificate_listens_to_the_team_but_cannot_publish(tmp_path):
    """net --foxglove's viewer certificate (made only for a run with a live view) may hear the
    team, never speak: a thief holding it and the team key (a plain peer) signs keyframes that a
    robot would take, and the robot's access control drops every one; a teammate's, sent after
    them, arrives (the control), as does what the robot sends to the thief."""
    import base64
    import threading

    import zenoh

    from team.net import wire
    from team.net.launcher import free_ports
    from team.net.robot import zenoh_config
    from team.net.tls import VIEWER, Credentials, make_credentials

    d = make_credentials(tmp_path / "tls", (1, 2), viewer=True)
    key = Credentials.load(d, 1).team_key
    team_id = wire.team_id(key)
    [port] = free_ports(1)
    robot = zenoh.open(zenoh_config([f"tls/127.0.0.1:{port}"], [], Credentials.load(d, 1), (1, 2), team_id,
                                    viewer=True))
    teammate = zenoh.open(zenoh_config([], [f"tls/127.0.0.1:{port}"], Credentials.load(d, 2), (1, 2), team_id,
                                       viewer=True))
    thief_config = zenoh.Config()           # a plain peer with the stolen viewer credentials
    thief_config.insert_json5("mode", '"peer"')
    thief_config.insert_json5("connect/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    thief_config.insert_json5("scouting/multicast/enabled", "false")
    b64 = {f: base64.b64encode((d / f).read_bytes()).decode() for f in ("ca.pem", f"{VIEWER}.pem", f"{VIEWER}.key")}
    thief_config.insert_json5("transport/link/tls", json.dumps({
        "root_ca_certificate_base64": b64["ca.pem"], "enable_mtls": True, "verify_name_on_connect": False,
        "connect_certificate_base64": b64[f"{VIEWER}.pem"], "connect_private_key_base64": b64[f"{VIEWER}.key"]}))
    thief = zenoh.open(thief_config)
    got, control, heard = [], threading.Event(), threading.Event()

    def on_robot(sample):
        if not str(sample.key_expr).endswith("/1"):   # its own, delivered to itself: not received
            got.append(str(sample.key_expr))
        if str(sample.key_expr).endswith("/marker/2"):
            control.set()

    try:
        prefix = f"{wire.KEY_PREFIX}/{team_id.hex()}"
        robot.declare_subscriber(f"{prefix}/*/*", on_robot)
        thief.declare_subscriber(f"{prefix}/keyframe/*", lambda s: heard.set())
        said = robot.declare_publisher(wire.key_expr(team_id, "keyframe", 1))
        for _ in range(600):                # the robot's keyframes reach the viewer's certificate
            said.put(b"x")
            if heard.wait(0.1):
                break
        assert heard.is_set(), "the viewer's certificate heard nothing of the robot"
        forged = [thief.declare_publisher(wire.key_expr(team_id, what, rid))
                  for what in ("keyframe", "marker") for rid in (2, 0)]
        for _ in range(600):                # until the thief's side knows the robot's subscription
            if all(p.matching_status.matching for p in forged):
                break
            threading.Event().wait(0.1)
        assert all(p.matching_status.matching for p in forged)
        for k in range(50):
            for p in forged:
                p.put(b"forged %d" % k)
        mine = teammate.declare_publisher(wire.key_expr(team_id, "marker", 2))
        for _ in range(600):                # then the teammate's marker arrives: the control
            mine.put(b"control")
            if control.wait(0.1):
                break
        assert control.is_set()
        assert got and set(got) == {wire.key_expr(team_id, "marker", 2)}, set(got)
    finally:
        for s in (thief, teammate, robot):
            s.close()
