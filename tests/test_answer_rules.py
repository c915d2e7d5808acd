"""The team's answer rules (nearest, vote:K, expert), the messages a query costs, and the
familiarity verdict ("not seen") calibrated on each robot's own training inputs."""

import json

import cv2
import numpy as np
import pytest

from conftest import run_cli
from memory import NOISE_SOURCE
from team.answers import AnswerRuleError, check_percentile, parse_answer
from team.experiments.queries import (NodePlaces, QuerySet, familiarity_measures, memory_measures, own_inputs, unseen_queries)
from team.experiments.sweep import RunSpec
from team.sources import DatasetSource
from team.team import Team, TeamConfig, match_memories, query_memories

ROUNDS = 200
PERCENTILE = 95.0


def learned(ds, period: int, seed: int = 1) -> Team:
    config = TeamConfig(team=(1, 2, 3), period=period, seed=seed, rounds=ROUNDS)
    return Team(config).run(DatasetSource(ds, config.team, ROUNDS), progress=False)


@pytest.fixture(scope="module")
def sharing(small_dataset):
    return learned(small_dataset, period=5)


@pytest.fixture(scope="module")
def alone(small_dataset):
    """A team that never shares: its period is longer than the run."""
    team = learned(small_dataset, period=ROUNDS + 1)
    assert sum(r.received for r in team.robots) == 0
    return team


@pytest.fixture(scope="module")
def queries(small_dataset, query_dataset):
    return QuerySet(query_dataset, (1, 2, 3), 5, training=small_dataset)


@pytest.fixture(scope="module")
def places(small_dataset):
    source = DatasetSource(small_dataset, (1, 2, 3), ROUNDS)
    return NodePlaces(source.recorded(), source.poses())


def same_answers(a, b) -> None:
    for key in ("answer", "answer_node", "answer_sq", "answer_source"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_vote_of_one_is_nearest(sharing, queries, places):
    same_answers(query_memories(sharing.living, queries.frames64, "vote:1"),
                 query_memories(sharing.living, queries.frames64, "nearest"))
    # Through the measures too: the same numbers but the rule's record.
    near = memory_measures(sharing.living, queries, places, rule="nearest")
    vote = memory_measures(sharing.living, queries, places, rule="vote:1")
    assert vote.pop("answer") == {"rule": "vote:1", "messages_per_query": 6.0}
    assert vote == near


@pytest.mark.parametrize("rule", ["nearest", "vote:5", "expert"])
def test_answers_from_matches_made_once_are_the_answers(sharing, queries, rule):
    """The memories study matches each memory once (the query set's vectors, checked once)
    and answers by every rule from it: as every memory asked afresh with the array."""
    matched = match_memories(sharing.living, queries.vectors)
    once = query_memories(sharing.living, queries.vectors, rule, matched=matched)
    fresh = query_memories(sharing.living, queries.frames64, rule)   # an array: checked by every memory
    same_answers(once, fresh)
    for key in ("node", "sq_distance", "source", "messages"):
        np.testing.assert_array_equal(getattr(once, key), getattr(fresh, key), err_msg=key)
    assert once.sq_distance.tobytes() == fresh.sq_distance.tobytes()
    assert once.rule == fresh.rule
    if rule == "expert":  # a rule that answers some queries from another robot than nearest does
        assert (once.answer != query_memories(sharing.living, queries.frames64, "nearest").answer).any()


def test_expert_on_a_team_without_sharing_is_nearest(alone, queries):
    same_answers(query_memories(alone.living, queries.frames64, "expert"),
                 query_memories(alone.living, queries.frames64, "nearest"))


def test_expert_answers_from_first_hand_knowledge_only(sharing, queries):
    near = query_memories(sharing.living, queries.frames64, "nearest")
    expert = query_memories(sharing.living, queries.frames64, "expert")
    names = np.asarray(near.robots)
    copied = (near.answer_source != names[near.answer]) & (near.answer_source != NOISE_SOURCE)
    assert copied.any(), "with sharing some nearest answers are relayed copies"
    # A copy routes the query to the robot of its provenance, which answers with a node of its own.
    np.testing.assert_array_equal(names[expert.answer][copied], near.answer_source[copied])
    np.testing.assert_array_equal(expert.answer_source[copied], near.answer_source[copied])
    same = ~copied
    np.testing.assert_array_equal(expert.answer_node[same], near.answer_node[same])
    # What it cost: 2 messages per robot asked, 2 more when forwarded to the expert.
    np.testing.assert_array_equal(expert.messages, 6 + 2 * copied)
    np.testing.assert_array_equal(near.messages, np.full(len(copied), 6))
    # The expert's own node is its nearest own-provenance node (brute force).
    for i in np.flatnonzero(copied)[:10]:
        robot = sharing.living[int(expert.answer[i])]
        own = np.flatnonzero(np.asarray(robot.sources)[robot.memory.dominant_source()] == robot.name)
        d = ((robot.memory.weights_[own].astype(np.float64) - queries.frames64[i]) ** 2).sum(axis=1)
        assert expert.answer_node[i] == own[np.argmin(d)]
        assert expert.answer_sq[i] == pytest.approx(d.min(), rel=1e-9)


def test_vote_is_the_k_nearest_nodes_by_provenance_brute_force(sharing, queries):
    k = 5
    vote = query_memories(sharing.living, queries.frames64, f"vote:{k}")
    nodes = [(j, v, np.asarray(r.sources)[r.memory.dominant_source()[v]])
             for j, r in enumerate(sharing.living) for v in range(r.memory.n_nodes_)]
    checked = 0
    for i, x in enumerate(queries.frames64):
        d = np.array([((sharing.living[j].memory.weights_[v].astype(np.float64) - x) ** 2).sum() for j, v, _ in nodes])
        order = np.argsort(d, kind="stable")
        if np.min(np.diff(np.sort(d)[:k + 1])) < 1e-6:
            continue  # a near tie: the order is the rule's tie-break, not checked here
        voters = [nodes[c] for c in order[:k]]
        counts = {}
        for _, _, s in voters:
            counts[s] = counts.get(s, 0) + 1
        tops = [s for s in counts if counts[s] == max(counts.values())]
        winner = next(s for _, _, s in voters if s in tops)
        j, v, _ = next(n for n in voters if n[2] == winner)
        assert (vote.answer[i], vote.answer_node[i], vote.answer_source[i]) == (j, v, winner)
        checked += 1
    assert checked > len(queries.frames64) // 2


@pytest.mark.parametrize("text, fragment", [("vote:0", "K must be 1 to"), ("vote", "write vote:K"),
                                            ("vote:x", "write vote:K"), ("closest", "unknown answer rule"),
                                            ("expert:2", "unknown answer rule")])
def test_bad_answer_rules_are_refused(text, fragment):
    with pytest.raises(AnswerRuleError, match=fragment):
        parse_answer(text)


@pytest.mark.parametrize("value", [0, 100, -5, 150, "nan", "x"])
def test_a_percentile_outside_0_100_is_refused(value):
    with pytest.raises(AnswerRuleError, match="between 0 and 100"):
        check_percentile(value)


def test_the_default_rule_keeps_the_config_and_another_is_recorded():
    assert "answer" not in TeamConfig(team=(1, 2)).to_dict()
    d = TeamConfig(team=(1, 2), answer="vote:3").to_dict()
    assert d["answer"] == "vote:3"
    assert TeamConfig.from_dict(d).answer == "vote:3"


def test_unfamiliar_on_a_withheld_area(small_dataset, query_dataset, sharing, queries):
    """Robots 4 and 5's areas (car park, road) are seen by no member of the team 1,2,3."""
    unseen = unseen_queries(small_dataset, query_dataset, (1, 2, 3), 5)
    assert set(unseen.robot) == {4, 5} and unseen.dataset.identity == small_dataset.identity
    source = DatasetSource(small_dataset, (1, 2, 3), ROUNDS)
    inputs = own_inputs(sharing.config, source.recorded())
    f = familiarity_measures(sharing, queries, unseen, inputs, PERCENTILE)
    # The calibration: at the P-th percentile, at most (100 - P)% of a robot's own training
    # inputs lie beyond its threshold (numpy's interpolated percentile), and some do.
    n = ROUNDS
    for name, beyond in f["own_inputs_beyond"].items():
        assert 0 < beyond <= (100 - PERCENTILE) / 100 + 1 / n, name
    # Bounds from that calibration: an unseen area's queries lie beyond it, most of them; the
    # seen areas' held-out queries are called unfamiliar less often than the unseen ones
    # (they come from another seed: new light and parked cars, so more than (100 - P)% of
    # them may lie beyond a threshold fitted to the training frames: measured, not assumed).
    assert f["unseen_called_unfamiliar"] > 0.5
    assert f["seen_called_unfamiliar"] < f["unseen_called_unfamiliar"]
    assert f["recall"] == f["unseen_called_unfamiliar"]
    called_seen = f["seen_called_unfamiliar"] * f["seen_queries"]
    called_unseen = f["unseen_called_unfamiliar"] * f["unseen"]["frames"]
    assert f["precision"] == pytest.approx(called_unseen / (called_seen + called_unseen))
    # The verdict's thresholds are the run's own numbers: a tighter percentile calls more unfamiliar.
    tighter = familiarity_measures(sharing, queries, unseen, inputs, 50.0)
    assert all(tighter["thresholds"][r] <= f["thresholds"][r] for r in f["thresholds"])
    assert tighter["seen_called_unfamiliar"] >= f["seen_called_unfamiliar"]


@pytest.fixture(scope="module")
def vote_run(small_dataset, query_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("answer") / "vote3"
    res = run_cli("learn", small_dataset.path, "--team", "1,2,3", "--period", 5, "--seed", 1, "--queries",
                  query_dataset.path, "--answer", "vote:3", "--unfamiliar-percentile", PERCENTILE, "--no-figures",
                  "--quiet", "--out", out)
    assert res.returncode == 0, res.stderr
    assert "answer rule vote:3: 6.0 messages a query" in res.stdout
    return out


def test_a_run_records_its_rule_and_its_familiarity(vote_run):
    result = json.loads((vote_run / "result.json").read_text())
    assert result["config"]["answer"] == "vote:3" and result["run"]["unfamiliar"] == PERCENTILE
    fam = result["queries"]["familiarity"]
    assert fam["percentile"] == PERCENTILE and fam["unseen"]["robots"] == [4, 5]
    assert result["queries"]["answer"] == {"rule": "vote:3", "messages_per_query": 6.0}


def test_query_prints_the_verdict(small_dataset, vote_run, tmp_path):
    seen = small_dataset.load(1)["frames"][150]
    unseen = small_dataset.load(5)["frames"][150]  # the road: no robot of the team saw it
    for name, frame in (("seen", seen), ("unseen", unseen)):
        assert cv2.imwrite(str(tmp_path / f"{name}.png"), cv2.resize(frame, (160, 120)))
    res = run_cli("query", vote_run, tmp_path / "seen.png", "--out", tmp_path / "a.png")
    assert res.returncode == 0, res.stderr
    assert "verdict: familiar" in res.stdout and "answer rule: vote:3 (6 messages for this query)" in res.stdout
    assert "dominant source robot1" in res.stdout  # robot 1's area, whoever holds the node
    res = run_cli("query", vote_run, tmp_path / "unseen.png", "--out", tmp_path / "b.png", "--answer", "expert")
    assert res.returncode == 0, res.stderr
    assert "verdict: UNFAMILIAR" in res.stdout and "answer rule: expert (" in res.stdout


@pytest.mark.parametrize("args, fragment", [
    (("--answer", "vote:0"), "K must be 1 to"),
    (("--unfamiliar-percentile", "100"), "between 0 and 100"),
])
def test_bad_query_options_are_one_line_exit_2(small_dataset, vote_run, tmp_path, args, fragment):
    image = tmp_path / "q.png"
    assert cv2.imwrite(str(image), cv2.resize(small_dataset.load(1)["frames"][10], (160, 120)))
    res = run_cli("query", vote_run, image, "--out", tmp_path / "a.png", *args)
    assert res.returncode == 2 and fragment in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_a_query_image_smaller_than_the_frames_is_refused(small_dataset, vote_run, tmp_path):
    image = tmp_path / "small.png"
    assert cv2.imwrite(str(image), cv2.resize(small_dataset.load(1)["frames"][10], (40, 30)))
    res = run_cli("query", vote_run, image, "--out", tmp_path / "a.png")
    assert res.returncode == 2 and "smaller than the robots' 80x60 frames" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_learn_refuses_a_bad_rule_before_any_work(small_dataset, tmp_path):
    res = run_cli("learn", small_dataset.path, "--team", "1,2", "--answer", "vote:0", "--out", tmp_path / "r")
    assert res.returncode == 2 and "K must be 1 to" in res.stderr and not (tmp_path / "r").exists()
    assert len(res.stderr.strip().splitlines()) == 1


def test_a_sweep_run_spec_records_its_rule_only_when_not_the_default():
    plain = RunSpec("a", (1, 2), 5, 0, 100)
    assert "answer" not in plain.to_dict() and plain.config().answer == "nearest"
    voted = RunSpec("b", (1, 2), 5, 0, 100, answer="vote:3", keyframe_encoding="float16")
    assert voted.to_dict()["answer"] == "vote:3" and voted.config().to_dict()["answer"] == "vote:3"
    assert voted.config().keyframe_encoding == "float16"
