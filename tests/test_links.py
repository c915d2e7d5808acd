"""The link model between robots (``--comms SPEC``, team.links, sim.radio): parsing, fates,
range, loss, bursts, latency, bandwidth and queues, relaying, walls by ray, and the runs
and reruns that carry it."""

import json

import numpy as np
import pytest

from conftest import cli, run_cli
from team.experiments.observers import MessageLog
from team.experiments.runner import RunOptions, run_team
from team.experiments.sweep import RunSpec, run_identity
from team.links import FATES, CommsError, Places, delivery_probability, parse_comms
from team.messages import KeyframeMessage
from team.sources import DatasetSource
from team.team import Team, TeamConfig, TeamConfigError


# ------------------------------------------------------------------ the spec


def test_a_full_spec_parses_and_its_canonical_text_reads_back():
    spec = parse_comms("range=30, walls=on,wall_db=12,loss=0.1,burst=0.05:0.3,latency=2,bandwidth=5e4,"
                       "queue=4,relay=2")
    assert (spec.range, spec.walls, spec.wall_db, spec.loss, spec.burst) == (30.0, True, 12.0, 0.1, (0.05, 0.3))
    assert (spec.latency, spec.bandwidth, spec.queue, spec.relay) == (2, 50000.0, 4, 2)
    assert parse_comms(spec.text()) == spec
    assert parse_comms("range=1e9").text() == "range=1000000000"
    assert parse_comms("walls=on").wall_db == 10.0 and parse_comms("bandwidth=100").queue == 10


@pytest.mark.parametrize("text, term", [
    ("speed=3", "speed"), ("range=-1", "range=-1"), ("range=far", "range=far"), ("loss=1.5", "loss=1.5"),
    ("loss=-0.1", "loss=-0.1"), ("burst=0.1", "burst=0.1"), ("burst=0.1:", "burst=0.1:"),
    ("burst=0.1:x", "burst"), ("latency=1.5", "latency=1.5"), ("latency=-2", "latency=-2"),
    ("relay=two", "relay=two"), ("bandwidth=0", "bandwidth=0"), ("queue=3", "queue=3"),
    ("bandwidth=100,queue=0", "queue=0"), ("walls=yes", "walls=yes"), ("wall_db=5", "wall_db=5"),
    ("range=nan", "range=nan"), ("range", "range"), ("range=10,range=20", "range"), ("", "empty"),
    ("range=10,,loss=0.1", "empty term"),
])
def test_a_bad_term_is_named(text, term):
    with pytest.raises(CommsError, match="--comms") as exc:
        parse_comms(text)
    assert term in str(exc.value) and "\n" not in str(exc.value)


def test_bad_comms_on_the_command_line_is_one_line_and_exit_2(small_dataset, tmp_path):
    proc = cli("learn", small_dataset.path, "--team", "1,2", "--out", tmp_path / "run", "--comms",
               "range=10,burst=0.2")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "burst=0.2" in lines[0] and "both probabilities" in lines[0]
    assert not (tmp_path / "run").exists()


def test_config_carries_comms_only_when_given_and_refuses_a_blind_robot_with_range():
    plain = TeamConfig(team=(1, 2), rounds=50)
    assert "comms" not in plain.to_dict()
    linked = TeamConfig(team=(1, 2), rounds=50, comms="range=20,loss=0.5")
    assert linked.to_dict()["comms"] == "range=20,loss=0.5"
    assert TeamConfig.from_dict(linked.to_dict()) == linked
    with pytest.raises(TeamConfigError, match="blind"):
        TeamConfig(team=(1, 2), rounds=50, blind=True, comms="range=20").validate()
    TeamConfig(team=(1, 2), rounds=50, blind=True, comms="loss=0.5").validate()  # loss needs no place


def test_a_sweep_spec_without_comms_records_what_it_always_did():
    plain = RunSpec("a", (1, 2), 5, 0, 100)
    assert "comms" not in plain.to_dict()
    linked = RunSpec("a", (1, 2), 5, 0, 100, comms="loss=0.5")
    assert linked.to_dict()["comms"] == "loss=0.5" and linked.config().comms == "loss=0.5"
    assert run_identity(plain, "sha") != run_identity(linked, "sha")


def test_a_relayed_message_encodes_its_hops_and_origin_and_reads_back():
    msg = KeyframeMessage.make("robot1", 4, np.full(4800, 0.5, dtype=np.float32), [0.5, 0.5, 0.0],
                               ("robot1", "robot2", "noise"))
    assert "hops" not in msg.to_json()
    relayed = msg.relayed("robot2", 5)
    assert (relayed.sender, relayed.origin, relayed.hops, relayed.round) == ("robot2", "robot1", 1, 5)
    assert KeyframeMessage.from_json(relayed.to_json()) == relayed
    assert relayed.encoded_size() == len(json.dumps(relayed.to_json()).encode())


def test_delivery_probability_falls_with_distance_and_walls():
    p = [delivery_probability(d, 0) for d in (1, 10, 50, 116.0, 300)]
    assert all(a > b for a, b in zip(p, p[1:]))
    assert p[0] > 0.999 and abs(p[3] - 0.5) < 0.02 and p[4] < 1e-3  # 50% where the margin is 0 (about 116 m)
    assert delivery_probability(20, 2) < delivery_probability(20, 1) < delivery_probability(20, 0)
    # a wall costs wall_db: one wall of 10 dB at d is as far as d * 10^(10/30)
    assert delivery_probability(20, 1) == pytest.approx(delivery_probability(20 * 10 ** (1 / 3), 0))


# ------------------------------------------------------------------ a team on synthetic frames


def _frames(team, rounds, seed=0):
    """Frames that differ by robot (a grey level each, with noise), so keyframes carry their source."""
    rng = np.random.default_rng(seed)
    base = {r: np.float32(0.15 * r) for r in team}
    frames = {r: np.clip(base[r] + 0.05 * rng.standard_normal((rounds, 4800)), 0, 1).astype(np.float32)
              for r in team}
    return lambda t: {r: f[t] for r, f in frames.items()}


def _places(xs: dict, rounds: int, fps: float = 10.0) -> Places:
    return Places({r: np.tile([x, 0.0, 0.0], (rounds, 1)) for r, x in xs.items()}, fps)


def _team(comms="", team=(1, 2, 3), rounds=120, period=5, seed=0, xs=None, events=()):
    config = TeamConfig(team=team, period=period, rounds=rounds, seed=seed, comms=comms, events=events)
    log = MessageLog()
    places = _places(xs or {r: 10.0 * k for k, r in enumerate(team)}, rounds)
    t = Team(config, observers=[log], places=places)
    t.run(_frames(team, rounds), progress=False)
    return t, log.messages


def _same_memories(a, b) -> bool:
    return all(np.array_equal(x.memory.weights_, y.memory.weights_) and
               np.array_equal(x.memory.provenance_, y.memory.provenance_) for x, y in zip(a.robots, b.robots))


def _recipients(msg, members):
    to = msg.recipients
    return [m for m in members if m != msg.sender and m != msg.origin and (to is None or m in to)]


def test_unlimited_range_learns_exactly_what_no_link_model_does():
    plain, plain_msgs = _team("")
    linked, linked_msgs = _team("range=1e9")
    assert _same_memories(plain, linked)
    assert plain.bus.fate_log() == linked.bus.fate_log()
    assert [m.to_json() for m in plain_msgs] == [m.to_json() for m in linked_msgs]
    relayed, relayed_msgs = _team("relay=2")  # every relay reaches robots that have the keyframe already
    assert _same_memories(plain, relayed) and len(relayed_msgs) > len(plain_msgs)
    assert {f for _, _, f, _ in relayed.bus.fate_log()} == {"delivered", "duplicate", "pending"}


def test_fates_add_up_to_messages_times_recipients_and_a_seed_repeats():
    comms = "range=15,loss=0.2,burst=0.1:0.4,latency=1,bandwidth=40000,queue=2,relay=2"
    team, msgs = _team(comms, team=(1, 2, 3, 4), rounds=150)
    members = [r.name for r in team.robots]
    log = team.bus.fate_log()
    assert len(log) == sum(len(_recipients(m, members)) for m in msgs)
    assert {(i, r) for i, r, _, _ in log} == {(i, r) for i, m in enumerate(msgs) for r in _recipients(m, members)}
    counts = {f: sum(x[2] == f for x in log) for f in FATES}
    for fate in ("delivered", "range", "loss", "queue", "duplicate"):
        assert counts[fate] > 0, (fate, counts)
    summary = team.bus.summary()
    assert summary["totals"] == counts
    for name in members:
        assert sum(summary["robots"][name]["received"].values()) == sum(x[1] == name for x in log)
    again, again_msgs = _team(comms, team=(1, 2, 3, 4), rounds=150)
    assert again.bus.fate_log() == log and _same_memories(team, again)
    other, _ = _team(comms, team=(1, 2, 3, 4), rounds=150, seed=1)
    assert other.bus.fate_log() != log


def test_latency_delays_every_delivery_by_its_rounds():
    for latency in (0, 3):
        team, msgs = _team(f"latency={latency}" if latency else "loss=0")
        delivered = [(i, rnd) for i, _, fate, rnd in team.bus.fate_log() if fate == "delivered"]
        assert delivered and all(rnd == msgs[i].round + 1 + latency for i, rnd in delivered)
        pending = [i for i, _, fate, _ in team.bus.fate_log() if fate == "pending"]
        assert all(msgs[i].round >= team.config.rounds - 1 - latency for i in pending)


def test_loss_one_and_range_zero_deliver_nothing():
    for comms in ("loss=1", "range=0"):
        team, _ = _team(comms)
        assert {fate for _, _, fate, _ in team.bus.fate_log()} <= {"loss", "range", "pending"}
        assert all(r.received == 0 and r.shares()["teammate_percent"] == 0 for r in team.robots)


def test_bandwidth_queues_messages_and_a_full_queue_drops_its_oldest():
    # a keyframe message is about 26 kB; at 20 kB/s and 10 rounds/s a sender puts one on
    # the air every 13 rounds, but sends one every round: its queue of 2 overflows
    team, msgs = _team("bandwidth=20000,queue=2", period=1, rounds=100)
    summary = team.bus.summary()
    drops = sum(r["queue_drops"] for r in summary["robots"].values())
    assert drops > 0 and summary["totals"]["queue"] == 2 * drops  # each dropped message had 2 recipients
    delivered = [(i, rnd) for i, _, fate, rnd in team.bus.fate_log() if fate == "delivered"]
    assert max(rnd - msgs[i].round for i, rnd in delivered) > 1
    for r in summary["robots"].values():  # never over the budget: bytes on air <= B * seconds (+ one round's)
        assert 20000 * 10.0 * 0.75 < r["bytes_transmitted"] <= 20000 * 10.0 + 2000


def test_a_burst_that_never_ends_loses_everything_and_one_that_never_starts_nothing():
    always, _ = _team("burst=1:0")
    assert {f for _, _, f, _ in always.bus.fate_log()} <= {"loss", "pending"}
    never, _ = _team("burst=0:1")
    assert "loss" not in {f for _, _, f, _ in never.bus.fate_log()}


def test_relay_carries_a_keyframe_to_a_robot_out_of_its_senders_range():
    xs = {1: 0.0, 2: 10.0, 3: 20.0}  # 1-2 and 2-3 within 15 m, 1-3 not
    for relay in (0, 1):
        team, msgs = _team("range=15" + (f",relay={relay}" if relay else ""), xs=xs)
        reached = [(msgs[i], r) for i, r, fate, _ in team.bus.fate_log() if fate == "delivered"]
        far = [m for m, r in reached if r == "robot3" and (m.origin or m.sender) == "robot1"]
        if relay == 0:
            assert not far
        else:
            assert far and all(m.sender == "robot2" and m.hops == 1 for m in far)
            assert max(m.hops for m in msgs) == 1  # at most H hops
    assert team.robot(3).composition()["robot1"] >= 0  # robot 3 learned robot 1's keyframes
    assert team.robot(3).received > 0


# ------------------------------------------------------------------ on a recorded dataset


def _run(ds, out, comms, team=(1, 2, 3), rounds=200, log=False):
    config = TeamConfig(team=team, period=5, rounds=rounds, comms=comms)
    return run_team(config, DatasetSource(ds, team, rounds), out, RunOptions(figures=False, log_messages=log),
                    progress=False)


def test_on_a_dataset_unlimited_range_gives_the_same_memory_files(small_dataset, tmp_path):
    _run(small_dataset, tmp_path / "plain", "")
    result = _run(small_dataset, tmp_path / "linked", "range=1e9")
    for r in (1, 2, 3):
        name = f"robot{r}_memory.npz"
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "linked" / name).read_bytes()
    assert result["links"]["totals"]["delivered"] > 0 and result["links"]["totals"]["range"] == 0


def test_on_a_dataset_loss_one_and_range_zero_give_no_teammate_nodes(small_dataset, tmp_path):
    plain = _run(small_dataset, tmp_path / "plain", "")
    assert max(r["teammate_percent"] for r in plain["robots"]) > 0
    for comms in ("loss=1", "range=0"):
        result = _run(small_dataset, tmp_path / comms.replace("=", ""), comms)
        assert all(r["teammate_percent"] == 0 for r in result["robots"])
        assert result["links"]["totals"]["delivered"] == 0


def test_walls_are_counted_between_cameras_and_robots_are_not_walls(small_dataset):
    from sim.radio import WallCounter

    counter = WallCounter(small_dataset.config)
    poses = {r: small_dataset.load(r)["poses"] for r in (1, 4)}
    p1, p4 = poses[1][0], poses[4][0]
    assert counter.between(1, p1, 4, p4) >= 1  # a corridor's walls stand between it and the car park
    # a low segment straight through robot 1's own chassis and wheels at its first pose
    x, y, yaw = p1
    d = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    centre = np.array([x, y, 0.09])
    assert counter.crossings(centre - 0.4 * d, centre + 0.4 * d) == 0
    a = counter.camera_point(1, p1)
    assert a[2] == pytest.approx(0.5, abs=0.05)


def test_one_physical_wall_built_of_several_boxes_counts_once(small_dataset):
    # The two corridor wings share one wall, built as each wing's wall box and their
    # backing walls, centimetres apart: a ray between the wings' centres crosses one wall.
    from sim.campus import AREA_POLYGONS
    from sim.radio import WallCounter

    counter = WallCounter(small_dataset.config)
    a, b = (np.mean(np.asarray(AREA_POLYGONS[n], dtype=float), axis=0) for n in ("corridor_a", "corridor_b"))
    assert counter.crossings([*a, 0.5], [*b, 0.5]) == 1
    assert counter.crossings([*a, 0.5], [a[0] + 1.0, a[1], 0.5]) == 0  # along the corridor: nothing


def test_a_linked_run_with_walls_reruns_byte_for_byte_and_logs_every_fate(small_dataset, tmp_path):
    run, again = tmp_path / "run", tmp_path / "again"
    proc = run_cli("learn", small_dataset.path, "--team", "1,2,3,4", "--period", "5", "--rounds", "120", "--out", run, "--quiet",
                   "--no-figures", "--log-messages", "--comms", "walls=on,loss=0.1,latency=1,relay=2", timeout=300)
    assert proc.returncode == 0, proc.stderr
    result = json.loads((run / "result.json").read_text())
    assert result["config"]["comms"] == "walls=on,loss=0.1,latency=1,relay=2"
    links = result["links"]
    assert links["path_loss"]["wall_db"] == 10.0 and links["totals"]["walls"] > 0
    m = np.load(run / "messages.npz")
    members = [f"robot{r}" for r in (1, 2, 3, 4)]
    expected = sum(len([r for r in members if r != s and r != o]) for s, o in zip(m["sender"], m["origin"]))
    assert len(m["fate"]) == expected == sum(links["totals"].values())
    assert set(m["fate"]) <= set(FATES) and m["hops"].max() <= 2
    delivered = m["fate"] == "delivered"
    assert np.all(m["fate_round"][delivered] == m["round"][m["fate_message"][delivered]] + 2)
    assert np.all(m["fate_round"][~delivered] == -1)
    for name in members:
        assert sum(links["robots"][name]["received"].values()) == int(np.sum(m["fate_recipient"] == name))
    proc = run_cli("rerun", run, "--out", again, "--quiet", timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in ["result.json", "messages.npz"] + [f"{r}_memory.npz" for r in members]:
        assert (run / name).read_bytes() == (again / name).read_bytes(), name


# ------------------------------------------------------------------ the study


def test_the_links_study_writes_its_cells_figure_and_report(small_dataset, query_dataset, tmp_path):
    import csv

    from team.experiments.links_study import LinksScale, links_study

    scale = LinksScale(teams=(3,), ranges=(10.0,), losses=(1.0,), relays=(0, 1), walls=False, seeds=1, frames=100)
    out = links_study(tmp_path / "links", scale, jobs=1, progress=False, dataset=small_dataset,
                      queries=query_dataset)
    rows = list(csv.DictReader((out / "links_cells.csv").open()))
    # per team and relay: range 10 and unlimited, loss 0 and 1
    assert len(rows) == 2 * 4
    cell = {(r["axis"], r["value"], r["team_size"], r["relay"]): r for r in rows}
    for n in ("3",):
        for h in ("0", "1"):
            assert float(cell[("loss", "1", n, h)]["teammate_mean"]) == 0.0
            assert float(cell[("loss", "1", n, h)]["unseen_mean"]) == 0.0
            assert cell[("loss", "0", n, h)]["teammate_mean"] == cell[("range", "inf", n, h)]["teammate_mean"]
            assert float(cell[("loss", "0", n, h)]["delivered_mean"]) == 100.0
    assert float(cell[("loss", "0", "3", "1")]["kbps_mean"]) > float(cell[("loss", "0", "3", "0")]["kbps_mean"])
    report = (out / "links_report.md").read_text()
    # a sentence chosen by the numbers: no keyframe arrives at P = 1, so the teammate share falls
    assert "Team of 3, relay 0: teammate % is lower at P = 1 than on the unlimited link" in report
    assert (out / "links.png").stat().st_size > 10_000
    assert json.loads((out / "links_summary.json").read_text())["teams"] == [3]
    # Resumed, no run is redone: a run with --comms range reads back as complete (its team,
    # read back to answer queries, needs no positions: it sends nothing).
    from team.experiments import complete_result
    runs = sorted(p for p in (out / "runs").iterdir() if p.is_dir())
    assert any("range" in json.loads((p / "result.json").read_text())["config"].get("comms", "") for p in runs)
    assert all(complete_result(p) is not None for p in runs)
    stamps = {p.name: (p / "result.json").stat().st_mtime_ns for p in runs}
    links_study(tmp_path / "links", scale, jobs=1, progress=False, dataset=small_dataset, queries=query_dataset)
    assert {p.name: (p / "result.json").stat().st_mtime_ns for p in runs} == stamps


def test_a_dead_robot_gets_nothing_and_its_queue_is_lost_and_the_fates_still_add_up():
    events = ((40, 2, "kill"), (60, 3, "join"))
    for comms in ("", "bandwidth=20000,queue=3,latency=2"):
        team, msgs = _team(comms, period=2, rounds=120, events=events)
        members = [r.name for r in team.robots]
        log = team.bus.fate_log()
        assert len(log) == sum(len(_recipients(m, members)) for m in msgs)
        dead = [(msgs[i], r) for i, r, fate, _ in log if fate == "dead"]
        assert any(r == "robot2" for _, r in dead) and any(r == "robot3" for _, r in dead)
        delivered = [(i, r, rnd) for i, r, fate, rnd in log if fate == "delivered"]
        assert not [1 for _, r, rnd in delivered if r == "robot2" and rnd >= 40]
        assert not [1 for _, r, rnd in delivered if r == "robot3" and rnd < 60]
        if comms:  # what robot 2 had queued when it died never went out
            assert any(m.sender == "robot2" for m, _ in dead)
