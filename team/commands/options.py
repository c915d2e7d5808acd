"""Argument types and shared options of the command line: each error names the option."""

from __future__ import annotations

import argparse
import math

from common.numbers import to_float, to_int
from memory import MEMORY_MODELS, GNGParams, MemorySpec
from sim.features import DEFAULT_FEATURE, FEATURES, get_feature
from team.answers import ANSWER_RULES, DEFAULT_ANSWER, DEFAULT_PERCENTILE, check_percentile, parse_answer
from team.messages import DEFAULT_ENCODING, KEYFRAME_ENCODINGS


def whole(name, minimum=None):
    """A whole number (at least ``minimum`` when given)."""
    def parse(text):
        try:
            value = to_int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a whole number (digits 0-9), got {text!r}") from None
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"{name} must be at least {minimum}, got {value}")
        return value
    return parse


def positive(name):
    return whole(name, minimum=1)


def finite(name):
    def parse(text):
        try:
            value = to_float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number (digits 0-9), got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number, got {text!r}")
        return value
    return parse


def positive_number(name):
    """A finite number above zero (a fraction allowed)."""
    number = finite(name)

    def parse(text):
        value = number(text)
        if value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a number above 0, got {text!r}")
        return value
    return parse


def int_list(name, minimum=1):
    """Comma-separated whole numbers, each at least ``minimum``, none twice."""
    def parse(text):
        try:
            parts = text.split(",")
            if len(parts) > 1 and not all(v.strip() for v in parts):
                raise argparse.ArgumentTypeError(f"{name} {text!r} has an empty item: give values between the commas")
            values = [to_int(v) for v in parts if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a comma-separated list of whole numbers, got {text!r}") from None
        if not values:
            raise argparse.ArgumentTypeError(f"{name} is empty: give at least one value, e.g. 1,2,3")
        for v in values:
            if v < minimum:
                raise argparse.ArgumentTypeError(f"{name} must be at least {minimum}, got {v}")
        dup = [v for k, v in enumerate(values) if v in values[:k]]
        if dup:
            raise argparse.ArgumentTypeError(f"{name} lists {dup[0]} twice: give each value once")
        return values
    return parse


def parse_ids(name: str, text: str, minimum: int = 1) -> list:
    """Robot ids as ``--team``/``--robots`` take them: comma-separated ids and ranges
    (``1-20``, ``1-3,7``), in the order given, each at least ``minimum`` and none twice;
    ValueError naming ``name`` and the fix otherwise."""
    example = "e.g. 1,2,3, 1-20 or 1-3,7"
    values = []
    parts = [part.strip() for part in str(text).split(",")]
    if not any(parts):
        raise ValueError(f"{name} is empty: give robot ids, {example}")
    if len(parts) > 1 and not all(parts):
        raise ValueError(f"{name} {text!r} has an empty item: give robot ids between the commas ({example})")
    for part in parts:
        lo_text, dash, hi_text = part.partition("-")
        try:
            lo = to_int(lo_text)
            hi = to_int(hi_text) if dash else lo
        except ValueError:
            raise ValueError(f"{name} {text!r}: {part!r} is not a robot id or a range of them ({example})") from None
        if dash and hi < lo:
            raise ValueError(f"{name} {text!r}: the range {part!r} runs backwards: write it low-high, "
                             f"e.g. {hi}-{lo}")
        if lo < minimum:
            raise ValueError(f"{name} must be at least {minimum}, got {lo}")
        values.extend(range(lo, hi + 1))
    dup = [v for k, v in enumerate(values) if v in values[:k]]
    if dup:
        raise ValueError(f"{name} lists {dup[0]} twice: give each robot once")
    return values


def id_list(name, minimum=1):
    """Robot ids and ranges of them (:func:`parse_ids`), as an argparse type."""
    def parse(text):
        try:
            return parse_ids(name, text, minimum)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return parse


def areas_option(p):
    """``--areas N``: a campus of N areas (1-50; 5, the default, is the five-area campus)."""
    from sim.config import ConfigError, parse_areas

    def parse(text):
        try:
            return parse_areas(text)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    p.add_argument("--areas", type=parse, default=None, metavar="N",
                   help="areas of the campus, one robot each: 1-50 (default 5, the five-area campus)")


def add_jobs(p, default, what="processes"):
    p.add_argument("--jobs", type=positive("--jobs"), default=default, help=f"{what} (default {default})")


def add_quiet(p):
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_memory_options(p):
    """--memory, --max-nodes, --feature and --frame-skip: what each robot's memory is and learns."""
    p.add_argument("--memory", default=None, metavar="NAME[:key=value,...]",
                   help=f"each robot's memory model: {', '.join(MEMORY_MODELS)} (default gng, the paper's GNG with "
                        f"its parameters), e.g. gng:max_nodes=200, frames:rule=reservoir, split:own=40,team=40,"
                        f"model=gng")
    p.add_argument("--max-nodes", type=positive("--max-nodes"), default=None, metavar="N",
                   help="the memory's budget of nodes (the short form of --memory MODEL:max_nodes=N; default 50)")
    p.add_argument("--feature", default=DEFAULT_FEATURE, metavar="NAME",
                   help=f"what a memory learns from a frame: {', '.join(FEATURES)} (default pixels: the 80x60 grey "
                        f"values, the paper's); computed once per dataset and cached beside it")
    p.add_argument("--frame-skip", action="store_true", help="the paper's optional frame skipping (gng, gng-u)")
    p.add_argument("--keyframe-encoding", default=DEFAULT_ENCODING, metavar="NAME",
                   help=f"how keyframes travel: {', '.join(KEYFRAME_ENCODINGS)} (default {DEFAULT_ENCODING}: today's "
                        f"JSON with base64 float32, its numbers kept byte for byte; float32, float16, uint8: the "
                        f"binary wire format of net, counted as its bytes on the wire)")


def memory_of(args) -> dict:
    """The --memory, --max-nodes, --frame-skip and --feature options as config settings
    (``gng``, ``memory``, ``feature``)."""
    from team.team import TeamConfigError, team_memory  # the team is imported by the commands that run one

    gng, memory = team_memory(getattr(args, "memory", None), getattr(args, "frame_skip", False),
                              getattr(args, "max_nodes", None))
    feature = getattr(args, "feature", DEFAULT_FEATURE)
    get_feature(feature)  # an unknown one: one line naming the known ones
    encoding = getattr(args, "keyframe_encoding", DEFAULT_ENCODING)
    if encoding not in KEYFRAME_ENCODINGS:
        raise TeamConfigError(f"unknown keyframe encoding {encoding!r}: --keyframe-encoding is one of "
                              f"{', '.join(KEYFRAME_ENCODINGS)}")
    return {"gng": gng, "memory": memory, "feature": feature, "keyframe_encoding": encoding}


def memory_text(args) -> str:
    """--memory and --max-nodes as one canonical spec (``NAME[:key=value,...]``), without
    --frame-skip (a sweep's run spec keeps that apart); "" for the paper's GNG."""
    from team.team import team_memory

    gng, memory = team_memory(getattr(args, "memory", None), False, getattr(args, "max_nodes", None))
    if memory is not None:
        return memory.text()
    return "" if gng == GNGParams() else MemorySpec("gng", gng).text()


def add_answer_option(p):
    """--answer: the team's answer rule (team.answers)."""
    p.add_argument("--answer", default=DEFAULT_ANSWER, metavar="RULE",
                   help=f"how the team answers a query: {', '.join(ANSWER_RULES)} (default {DEFAULT_ANSWER}: the "
                        f"robot whose best node is nearest, the paper's; vote:K: the K nearest nodes of all robots "
                        f"vote by provenance; expert: routed to the robot that saw it first hand)")


def answer_of(args) -> str:
    """--answer as the config's canonical rule (``nearest``, ``vote:K``, ``expert``)."""
    return parse_answer(getattr(args, "answer", DEFAULT_ANSWER)).text()


def add_unfamiliar_option(p, when_absent: str = "not measured"):
    p.add_argument("--unfamiliar-percentile", default=None, metavar="P",
                   help=f"the familiarity threshold: the P-th percentile (0 < P < 100) of each robot's own training "
                        f"inputs' squared distances to its memory; an answer beyond it is 'unfamiliar' (absent: "
                        f"{when_absent}; {DEFAULT_PERCENTILE:g} is the stated percentile of the study)")


def unfamiliar_of(args):
    """--unfamiliar-percentile as a float in (0, 100), or None when not given."""
    value = getattr(args, "unfamiliar_percentile", None)
    return None if value is None else check_percentile(value)
