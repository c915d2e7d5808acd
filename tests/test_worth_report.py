"""The words of the report's section 9 are chosen by its numbers."""

import pytest

from team.experiments.worth import render_worth


def _cells(means):
    return {"periods": [5, 25], "cells": [{"mean": m, "lo": m - 1, "hi": m + 1, "n": 6, "clipped": False}
                                          for m in means]}


def _trend(n, direction, rho):
    return {"team_size": n, "direction": direction, "rho": rho, "lo": rho - 0.1, "hi": rho + 0.1}


def numbers(expert=(60, 50), ns_expert=(100, 100), team=(95, 95), central=(80, 80), unseen_dir="falls",
            one_pass=("falls", "falls"), halved=(6, 1)):
    curves = {key: {3: _cells(v)} for key, v in {
        "unseen": (70, 40), "own": (100, 100), "team": team, "team_place": (50, 50), "expert": expert,
        "ns_unseen": (0, 0), "ns_team": (90, 90), "ns_team_place": (45, 45), "ns_expert": ns_expert,
        "central": central, "central_place": (30, 30)}.items()}
    return {
        "datasets": 3, "seeds": 2, "level": 0.95, "query_frames": 750, "queries_per_area": 250, "stride": 5,
        "place": {"metres": 5.0, "degrees": 45.0},
        "query_datasets": [{"dir": "queries_d0", "seed": 1000}],
        "curves": curves,
        "trends": {k: [_trend(3, unseen_dir if k == "unseen" else "unclear", -0.5)] for k in ("unseen", "team", "expert")},
        "bound": {3: {"recognition": 99.0, "place_recall": 90.0, "rms": 0.05, "datasets": 3}},
        "matrix": {"team_size": 3, "periods": [5, 25], "by_period": {}},
        "deaths": [{"team_size": 3, "period": p, "robot": "robot1", "area": "corridor_a", "round": 1250, "samples": 6,
                    "rounds_after": [0, 125], "survivors": [80, 30], "survivors_rms": [0.1, 0.12], "at_death": 80.0,
                    "at_end": 30.0, "rms_at_death": 0.1, "rms_at_end": 0.12, "own_at_death": 100.0,
                    "own_rms_at_death": 0.09, "halved": h, "median_half_life": 125.0 if h else None}
                   for p, h in zip((5, 55), halved)],
        "joins": [{"team_size": 3, "period": 5, "robot": "robot3", "round": 625, "samples": 6, "areas": {},
                   "pairs": 12, "learned": 12, "median_rounds": 20.0, "threshold": 0.5, "resolution": 10},
                  {"team_size": 3, "period": 55, "robot": "robot3", "round": 625, "samples": 6, "areas": {},
                   "pairs": 12, "learned": 10, "median_rounds": 200.0, "threshold": 0.5, "resolution": 10}],
        "bandwidth": [{"period": 5, "bytes_per_s": 51000.0, "raw_video_bytes_per_s": 48000.0,
                       "png_video_bytes_per_s": 26000.0, "vs_raw": 1.06, "vs_png": 1.96}],
        "one_pass": {"share_two_laps": [_trend(3, one_pass[0], -0.8)], "share": [_trend(3, one_pass[1], -0.7)],
                     "unseen": [_trend(3, "falls", -0.6)], "laps": 1.0},
    }


def text(nb):
    return "\n".join(render_worth(nb))


def test_the_expert_sentence_follows_the_expert_rates():
    assert "sharing takes answers away from the expert" in text(numbers(expert=(60, 50), ns_expert=(100, 100)))
    assert "gives the expert more of its area's answers" in text(numbers(expert=(90, 90), ns_expert=(70, 70)))
    assert "leaves the expert's answer as it was" in text(numbers(expert=(90, 90), ns_expert=(90.5, 90.5)))


def test_comparisons_with_the_baselines_follow_the_numbers():
    t = text(numbers(team=(95, 95), central=(80, 80)))
    assert "more than the central memory's 80.0%" in t and "more than the lone robots' 90.0%" in t
    t = text(numbers(team=(70, 70), central=(80, 80)))
    assert "less than the central memory's 80.0%" in t and "less than the lone robots' 90.0%" in t


def test_the_mechanism_is_given_only_when_recognition_of_unseen_areas_falls_with_period():
    why = "Why, from the memories (teams of 3, where recognition of teammates' areas falls"
    assert why in text(numbers(unseen_dir="falls"))
    t = text(numbers(unseen_dir="unclear"))
    assert why not in t
    assert "rises with period, against" in text(numbers(unseen_dir="rises"))


def test_retention_joiner_and_one_pass_sentences_follow_the_numbers():
    t = text(numbers())
    assert "before the run ends in 7 of 12 samples (most)" in t
    assert "In a team of 3 it halves more often at period 5 (6 of 6) than at period 55 (1 of 6)" in t
    assert "Why, from the memories (teams of 3): after the death" in t
    t_even = text(numbers(halved=(2, 2)))
    assert "halves about as often at period 5" in t_even and "after the death nobody" not in t_even
    assert "the joiner needs a median of 20 rounds at period 5 and 200 at period 55: rarer keyframes make it slower." in t
    assert "One pass leaves the direction of the share trend as it was for every team size" in t
    t = text(numbers(one_pass=("falls", "unclear")))
    assert "One pass changes the direction of the share trend for 1 of 1 team sizes" in t
    assert "| 5 | 51000 | 48000 | 26000 | 1.060 | 1.960 |" in t


@pytest.mark.parametrize("datasets, words", [(3, "2 learning seeds x 3 training datasets")])
def test_the_intervals_say_they_are_over_seeds_and_datasets(datasets, words):
    assert words in text(numbers())
