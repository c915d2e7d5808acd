"""Robots as separate processes over zenoh (robot-team net / robot): the in-process team is
the reference. Every process talks on loopback only, is bounded by a timeout and is ended
by its pid; the tests wait on lines the programs print, never on sleeps."""

import json
import os

import pytest

from tests.conftest import Lines, run_cli


def _memories(d, team):
    return {r: (d / f"robot{r}_memory.npz").read_bytes() for r in team}


def test_lockstep_memories_are_byte_identical_to_learn(small_dataset, tmp_path):
    common = ["--team", "1,2,3", "--period", "5", "--seed", "3", "--no-figures"]
    # Paths relative to the user's directory, as a user types them (the robots run elsewhere).
    dataset = os.path.relpath(small_dataset.path, tmp_path)
    learned = run_cli("learn", dataset, *common, "--out", "learn", "--quiet", timeout=300, cwd=tmp_path)
    assert learned.returncode == 0, learned.stderr
    net = run_cli("net", dataset, *common, "--out", "net", "--lockstep", timeout=300, cwd=tmp_path)
    assert net.returncode == 0, net.stderr + net.stdout
    import re
    assert not re.search(r"robot \d+ round \d+", net.stdout) and "net rounds" in net.stderr   # one progress line
    assert _memories(tmp_path / "net", (1, 2, 3)) == _memories(tmp_path / "learn", (1, 2, 3))
    a = json.loads((tmp_path / "learn" / "result.json").read_text())
    b = json.loads((tmp_path / "net" / "result.json").read_text())
    assert b["transport"] == "zenoh" and b["net"]["mode"] == "lockstep" and b["net"]["links"] == "tls"
    assert b["net"]["events"] == []                               # no fault, nothing missed
    assert {k: v for k, v in b.items() if k not in ("transport", "net")} == a
    robots = b["net"]["robots"]
    sent = {name: r["messages_sent"]["keyframe"] for name, r in robots.items()}
    assert sent == {"robot1": 40, "robot2": 40, "robot3": 40}         # 200 rounds / period 5
    for name, r in robots.items():
        assert r["messages_received"]["keyframe"] == sum(v for n, v in sent.items() if n != name)
        assert r["messages_received"]["marker"] == 2 * 200
        assert sum(r["messages_rejected"].values()) == 0
        assert r["rounds_completed"] == 200 and len(r["incarnations"]) == 1


def test_bad_faults_are_refused_naming_the_option():
    from team.net.launcher import check_faults, parse_faults
    from team.team import TeamConfigError
    team = (1, 2, 3)
    for kill, resume, words in [(None, "2@100", "resumes only after a --kill"), ("9@100", None, "robot 9 is not in"),
                                ("2@150", "2@100", "is not after --kill"), ("1@50,2@60,3@70", None, "one alive"),
                                ("2@x", None, "write ID@ROUND"), ("2@900", None, "between 1 and 199"),
                                ("2@50,2@90", "2@60", None), ("2@50,2@90", "2@60,2@95", None),
                                ("2@50,2@90", "2@95,2@99", "comes before --resume")]:
        def check():
            check_faults(parse_faults(kill, "--kill", team, 200), parse_faults(resume, "--resume", team, 200), team)
        if words is None:
            check()
        else:
            with pytest.raises(TeamConfigError, match=words):
                check()
    assert parse_faults("2@300,2@700,1@5", "--kill", team, 800) == {2: [300, 700], 1: [5]}


def test_net_refuses_a_bad_fault_in_one_line_before_starting_anything(small_dataset, tmp_path, capsys):
    import signal
    from team.cli import main
    before = signal.getsignal(signal.SIGTERM)
    try:
        code = main(["net", str(small_dataset.path), "--team", "1,2,3", "--out", str(tmp_path / "x"),
                     "--resume", "2@100"])
    finally:
        signal.signal(signal.SIGTERM, before)
    err = capsys.readouterr().err
    assert code == 2 and "resumes only after a --kill" in err and len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


_Lines = Lines


def _finish(proc, lines, timeout=180):
    try:
        lines.wait(r"results in .*", timeout=timeout)
        assert proc.wait(timeout=timeout) == 0, proc.stderr.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_kill_and_resume_a_robot_from_its_checkpoint(small_dataset, tmp_path):
    from memory import GrowingNeuralGas
    from tests.conftest import popen_cli
    rounds = 1500      # 1100 rounds (over 3 s) after the resume: its spare, loaded ahead, rejoins in well under one
    proc = popen_cli("net", small_dataset.path, "--team", "1,2,3", "--period", "5", "--seed", "3", "--rounds", rounds,
                     "--loop", "--lockstep", "--realtime", "--fps", "300", "--kill", "2@200", "--resume", "2@400",
                     "--out", tmp_path / "run", "--no-figures", "--timeout", "300")
    lines = _Lines(proc)
    lines.wait(r"net: SIGKILL robot 2 \(pid \d+\) at round 200")
    lines.wait(r"robot [13] sees robot 2 leave at round 20[01]")       # the survivors leave it out of the barrier
    joined = int(lines.wait(r"robot 2 incarnation 1 resumed from its checkpoint of round 200, joining at round (\d+)")
                 .group(1))
    _finish(proc, lines)
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    r2 = result["net"]["robots"]["robot2"]
    assert [i["state"] for i in r2["incarnations"]] == ["killed", "done"]
    assert r2["incarnations"][0]["killed_at"] == 200 and r2["incarnations"][1]["resumed_from_checkpoint"] == 200
    assert r2["incarnations"][1]["start_round"] == joined >= 200
    resume = [e for e in result["net"]["events"] if e["event"] == "resume"]
    assert resume == [{"event": "resume", "robot": "robot2", "round": joined, "asked": 400, "from_checkpoint": 200,
                       "incarnation": 1, "team_round_at_start": resume[0]["team_round_at_start"]}]
    assert resume[0]["team_round_at_start"] >= 400            # told to go at the asked round, rejoined when it could
    for name, r in result["net"]["robots"].items():
        assert r["rounds_completed"] == rounds, name
    # nothing checkpointed is lost: its memory went on from the checkpoint's inputs (200 own frames and the
    # keyframes received by then) with its own frames from the join and every keyframe received since
    mem = GrowingNeuralGas.load(tmp_path / "run" / "robot2_memory.npz")
    me = next(r for r in result["robots"] if r["name"] == "robot2")
    assert mem.n_inputs_ == 200 + (rounds - joined) + me["keyframes_received"]
    assert r2["incarnations"][1]["keyframes_received"] == me["keyframes_received"]
    assert "events" not in result["config"]        # it came back: not a death of the config


def test_a_hung_robot_does_not_stall_the_team_beyond_the_lease(small_dataset, tmp_path):
    import os
    import signal
    from tests.conftest import popen_cli
    proc = popen_cli("net", small_dataset.path, "--team", "1,2,3", "--period", "5", "--seed", "3", "--rounds", 1000,
                     "--loop", "--lockstep", "--realtime", "--fps", "400", "--out", tmp_path / "run", "--no-figures",
                     "--timeout", "300", "--log-every", "100")
    lines = _Lines(proc)
    pid = int(lines.wait(r"net: robot 3 incarnation 0 pid (\d+) .*").group(1))
    lines.wait(r"robot 3 round 100")
    os.kill(pid, signal.SIGSTOP)
    try:
        lines.wait(r"robot 1 sees robot 3 leave at round \d+")
        lines.wait(r"robot 1 round 500")           # the others go on while it hangs
    finally:
        os.kill(pid, signal.SIGCONT)
    _finish(proc, lines)
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    for name, r in result["net"]["robots"].items():
        assert r["rounds_completed"] == 1000 and len(r["incarnations"]) == 1, name
    # the stall is in the result, not a fault-free lockstep run: robot 3 was seen to stall (its process lived),
    # and the keyframes sent while it was stopped are counted as missed by it
    events = result["net"]["events"]
    stalls = [e for e in events if e["event"] == "stalled" and e["robot"] == "robot3"]
    assert {e["seen_by"] for e in stalls} == {"robot1", "robot2"}, events
    assert not [e for e in events if e["event"] == "left"], events
    missed = {e["robot"]: e for e in events if e["event"] == "missed keyframes"}
    assert "robot3" in missed and missed["robot3"]["count"] > 0, events
    r3 = result["net"]["robots"]["robot3"]["messages_received"]["keyframe"]
    assert r3 + missed["robot3"]["count"] == 2 * 1000 // 5          # every keyframe sent to it: received or missed


def test_an_impostor_fuzzing_the_keyframes_is_rejected_and_counted_and_gets_nothing_in(small_dataset, tmp_path,
                                                                                       capsys):
    import re
    import secrets
    import subprocess
    import sys
    from tests.conftest import ROOT, popen_cli
    key = tmp_path / "team.key"
    key.write_text(secrets.token_hex(32))
    rounds, common = 3000, ["--team", "1,2,3", "--period", "5", "--seed", "3", "--loop", "--no-figures"]
    key.chmod(0o600)
    proc = popen_cli("net", small_dataset.path, *common, "--rounds", rounds, "--lockstep", "--realtime", "--fps", "200",
                     "--key-file", key, "--out", tmp_path / "run", "--timeout", "300", "--insecure", "--log-every", 100)
    lines = _Lines(proc)
    endpoints = [lines.wait(rf"net: robot {r} incarnation 0 pid \d+ listening on (\S+)").group(1) for r in (1, 2, 3)]
    fuzzers = [subprocess.Popen([sys.executable, "-m", "team.net.fuzz", "fuzz", "--connect", ",".join(endpoints),
                                 "--team", "1,2,3", "--as", "1", "--seed", str(k), "--out", tmp_path / f"fuzz{k}.json",
                                 "--wait-go"]
                                + (["--key-file", str(key)] if k else []), cwd=ROOT, stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)
               for k in (0, 1)]                 # 0: an outsider without the key; 1: with the team key
    try:
        for f in fuzzers:      # both record robot 1's real messages before either sends on its key expression
            for line in f.stdout:
                if line.startswith("fuzz recorded"):
                    break
        for f in fuzzers:
            f.stdin.write("go\n")
            f.stdin.flush()
        for f in fuzzers:
            for line in f.stdout:
                if line.startswith("fuzz done"):
                    break
        # every bad message was put; robots 2 and 3 then go on for 300 rounds more (over a second), in
        # which zenoh delivers them: a run that ended before says so here, not as a wrong count
        now = max([int(m.group(1)) for m in map(re.compile(r"robot \d round (\d+)").fullmatch, lines.so_far()) if m]
                  or [0])
        assert now + 300 < rounds, f"the run was at round {now} of {rounds} when the fuzzers were done: make it longer"
        for _ in (2, 3):
            lines.wait(rf"robot [23] round {(now // 100 + 4) * 100}")
        _finish(proc, lines)
        for f in fuzzers:
            f.stdin.close()
            assert f.wait(timeout=120) == 0
        bar = proc.stderr.read().decode()       # the progress line showed the rejections as they happened
        assert re.search(r"rejected [1-9]\d* \(.*auth \d+", bar), bar[-2000:]
    finally:
        for f in fuzzers:
            if f.poll() is None:
                f.kill()
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    docs = [json.loads((tmp_path / f"fuzz{k}.json").read_text()) for k in (0, 1)]
    assert {"random bytes", "truncated header", "10 MB payload", "just over the size limit", "NaN pixels",
            "provenance off the simplex",
            "forged sender id", "replay of a real message", "without the team key"} <= set(docs[0]["sent"])
    for name, r in result["net"]["robots"].items():
        expected = {}
        for doc in docs:
            for rid, reasons in doc["expected"].items():
                if f"robot{rid}" != name:       # a robot does not listen to its own key expression
                    for reason, n in reasons.items():
                        expected[reason] = expected.get(reason, 0) + n
        got = {k: v for k, v in r["messages_rejected"].items() if v}
        assert got == expected, name
        # every teammate's keyframe arrived and nothing else got in: rounds / period 5 from each of two
        assert r["messages_received"]["keyframe"] == 2 * rounds // 5 and r["messages_received"]["marker"] == 2 * rounds
        assert r["rounds_completed"] == rounds and [i["state"] for i in r["incarnations"]] == ["done"]
    with capsys.disabled():
        for doc in docs:
            print(f"\nfuzz {'with' if doc['team_key'] else 'without'} the team key: sent {doc['sent']}")
        print("rejected by reason: " + "; ".join(f"{n} {r['messages_rejected']}" for n, r in
                                                 result["net"]["robots"].items()))


def test_robot_refuses_bad_input_in_one_line(small_dataset, tmp_path, capsys):
    import socket
    from team.commands.net import main
    key = tmp_path / "team.key"
    key.write_text("ab" * 32)
    key.chmod(0o600)
    base = ["robot", "--dataset", str(small_dataset.path), "--team", "1,2", "--out", str(tmp_path / "r")]
    bad_key = tmp_path / "bad.key"
    bad_key.write_text("not hex")
    bad_key.chmod(0o600)
    open_key = tmp_path / "open.key"
    open_key.write_text("ab" * 32)
    open_key.chmod(0o644)
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    taken = busy.getsockname()[1]
    insecure = ["--insecure", "--key-file", str(key)]
    try:
        for args, words in [(["--id", "3"] + insecure, "--id 3 is not in --team 1,2"),
                            (["--id", "1", "--insecure", "--key-file", str(bad_key)], "is not a team key"),
                            (["--id", "1", "--insecure", "--key-file", str(open_key)], "chmod 600"),
                            (["--id", "1", "--insecure", "--key-file", "/dev/zero"], "not a regular file"),
                            (["--id", "1", "--key-file", str(key)], "--tls-dir DIR"),
                            (["--id", "1", "--tls-dir", str(tmp_path / "none")], "is not a directory"),
                            (["--id", "1"] + insecure + ["--connect", "127.0.0.1:80"], "is not a zenoh endpoint"),
                            (["--id", "1"] + insecure + ["--listen", "tcp/127.0.0.1:99999"], "not a TCP port"),
                            (["--id", "1"] + insecure + ["--listen", "tls/127.0.0.1:7000"], "plain TCP"),
                            (["--id", "1"] + insecure + ["--listen", f"tcp/127.0.0.1:{taken}"],
                             "Address already in use")]:
            assert main(base + args) == 2
            err = capsys.readouterr().err
            lines = [line for line in err.strip().splitlines() if "--insecure: links are plain TCP" not in line]
            assert len(lines) == 1 and words in lines[0], err
    finally:
        busy.close()


def test_ten_kills_and_resumes_lose_nothing_that_was_checkpointed(small_dataset, tmp_path):
    # A robot alone is resumed as soon as it is killed (no teammate's round to wait for),
    # so ten kills between checkpoints need no timing: each incarnation replays its
    # dataset from the last checkpoint, memory and random streams restored, and the
    # memory at the end is byte-identical to one run that was never killed.
    kills = ",".join(f"2@{47 + 53 * k}" for k in range(10))       # never on a checkpoint round
    resumes = ",".join(f"2@{48 + 53 * k}" for k in range(10))
    common = ["--team", "2", "--period", "5", "--seed", "3", "--rounds", "600", "--loop", "--no-figures"]
    net = run_cli("net", small_dataset.path, *common, "--lockstep", "--checkpoint-every", "20", "--kill", kills,
                  "--resume", resumes, "--out", tmp_path / "net", timeout=600)
    assert net.returncode == 0, net.stderr + net.stdout
    learned = run_cli("learn", small_dataset.path, *common, "--out", tmp_path / "learn", "--quiet", timeout=300)
    assert learned.returncode == 0, learned.stderr
    assert _memories(tmp_path / "net", (2,)) == _memories(tmp_path / "learn", (2,))
    r2 = json.loads((tmp_path / "net" / "result.json").read_text())["net"]["robots"]["robot2"]
    incarnations = r2["incarnations"]
    assert [i["state"] for i in incarnations] == ["killed"] * 10 + ["done"]
    assert [i["killed_at"] for i in incarnations[:10]] == [47 + 53 * k for k in range(10)]
    # each resumed from the last checkpoint before its predecessor's death
    assert [i["resumed_from_checkpoint"] for i in incarnations[1:]] == [(47 + 53 * k) // 20 * 20 for k in range(10)]
    assert r2["rounds_completed"] == 600


def test_a_resume_is_recorded_as_it_happened_or_as_not_done(small_dataset, tmp_path):
    # Robot 1 alone races through its last 100 rounds as fast as it can: robot 2's spare is told to go at
    # round 199 and may rejoin before the end, or not. Either way the result says what happened.
    res = run_cli("net", small_dataset.path, "--team", "1,2", "--period", "5", "--rounds", "200", "--lockstep",
                  "--kill", "2@100", "--resume", "2@199", "--out", tmp_path / "run", "--no-figures", "--quiet",
                  timeout=300)
    assert res.returncode == 0, res.stderr
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    events = [e for e in result["net"]["events"] if e["event"] in ("resume", "resume not done")]
    assert len(events) == 1, result["net"]["events"]
    r2 = result["net"]["robots"]["robot2"]["incarnations"]
    if events[0]["event"] == "resume":
        assert len(r2) == 2 and events[0]["round"] == r2[1]["start_round"] >= 199 and events[0]["asked"] == 199
        assert "events" not in result["config"]
    else:
        assert events[0]["asked"] == 199 and "why" in events[0] and len(r2) == 1
        assert result["config"]["events"] == [{"round": 100, "robot": "robot2", "event": "kill"}]   # it stayed dead
        assert "resume at round 199 was not done" in res.stdout
