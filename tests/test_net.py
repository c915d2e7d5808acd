"""Robots as separate processes over zenoh (robot-team net / robot): the in-process team is
the reference. Every process talks on loopback only, is bounded by a timeout and is ended
by its pid; the tests wait on lines the programs print, never on sleeps."""

import json

import pytest

from tests.conftest import run_cli


def _memories(d, team):
    return {r: (d / f"robot{r}_memory.npz").read_bytes() for r in team}


def test_lockstep_memories_are_byte_identical_to_learn(small_dataset, tmp_path):
    common = ["--team", "1,2,3", "--period", "5", "--seed", "3", "--no-figures"]
    learned = run_cli("learn", small_dataset.path, *common, "--out", tmp_path / "learn", "--quiet", timeout=300)
    assert learned.returncode == 0, learned.stderr
    net = run_cli("net", small_dataset.path, *common, "--out", tmp_path / "net", "--lockstep", timeout=300)
    assert net.returncode == 0, net.stderr + net.stdout
    assert _memories(tmp_path / "net", (1, 2, 3)) == _memories(tmp_path / "learn", (1, 2, 3))
    a = json.loads((tmp_path / "learn" / "result.json").read_text())
    b = json.loads((tmp_path / "net" / "result.json").read_text())
    assert b["transport"] == "zenoh" and b["net"]["mode"] == "lockstep"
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


def test_net_refuses_a_bad_fault_in_one_line_before_starting_anything(small_dataset, tmp_path):
    r = run_cli("net", small_dataset.path, "--team", "1,2,3", "--out", tmp_path / "x", "--resume", "2@100",
                timeout=120)
    assert r.returncode == 2 and "resumes only after a --kill" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists() and list(tmp_path.iterdir()) == []
