"""Hyper-parameters of the Growing Neural Gas memory.

Defaults are the paper's experiment settings (Grech et al., section 4): at most 50
nodes, a node inserted every 5 inputs, winner rate 0.95, neighbour rate 0.001, edges
older than 2 removed, every error multiplied by 1 - 0.005 per input. ``alpha`` is not
given in the paper; 0.5 is Fritzke's default. ``start`` chooses the two start nodes:
random values (the paper) or the first two inputs (Fritzke's paper, MDP's test).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

from common.errors import SchemaError

__all__ = ["GNGParams", "START_DATA", "START_NOISE", "STARTS"]


def _is_int(value: Any) -> bool:
    # bool is an int subclass; a flag is never a valid count.
    return isinstance(value, int) and not isinstance(value, bool)


#: Name of the source of the two random start nodes.
NOISE_SOURCE = "noise"

#: ``GNGParams.start`` values: two random start nodes tagged with the noise source (the
#: paper's Algorithm 1), or the first two inputs as the start nodes (Fritzke 1995).
START_NOISE = NOISE_SOURCE
START_DATA = "data"
STARTS = (START_NOISE, START_DATA)


@dataclass(frozen=True)
class GNGParams:
    """Hyper-parameters of :class:`memory.GrowingNeuralGas` (Algorithm 1 of the paper).

    Attributes:
        max_nodes: largest number of nodes; insertion stops there (``>= 2``).
        insert_every: lambda, insert a node every this many learning steps (``>= 1``).
        eps_b: rate at which the winner s1 moves towards the input, in (0, 1].
        eps_n: rate at which the winner's topological neighbours move, in [0, 1].
        max_edge_age: edges older than this many steps (age > max_edge_age) are
            removed (``>= 0``).
        alpha: the errors of u and v are multiplied by alpha on insertion, in [0, 1].
        error_decay: every error is multiplied by ``1 - error_decay`` per learning
            step, in [0, 1).
        skip_same_winner: the paper's optional frame skipping (section 2): skip an
            input entirely (no learning at all) when its winner is the node that won
            the previous input and its squared distance to it is below
            ``skip_distance``. Off by default.
        skip_distance: squared Euclidean distance threshold of the frame skipping, in
            input units squared. For d-pixel images in [0, 1], 1.0 is a root mean
            square pixel difference of 1 / sqrt(d) (about 0.014 for a
            :data:`memory.FRAME_SHAPE` frame).
        start: the two start nodes (Algorithm 1, first line). ``"noise"`` (the
            default, the paper): two vectors of uniform random values in [0, 1), drawn
            from ``random_state`` at construction, provenance all on ``"noise"``.
            ``"data"`` (Fritzke's paper): the memory starts empty and draws nothing;
            the first input becomes node 1 and the second node 2, each with the
            input's vector and provenance and error 0, joined by an edge of age 0. Those
            two inputs do nothing else (no winner, no move, no ageing, no error decay,
            no insertion; never skipped, and not a previous winner for the frame
            skipping, so the third input is not skipped either), but they count as
            inputs (``n_inputs_``) and as learning steps, so nodes are still inserted
            after inputs lambda, 2 lambda, ... as with ``"noise"`` (with lambda <= 2
            an insertion that falls on input 1 or 2 is not made). From the third input
            on, Algorithm 1 runs unchanged. A memory with fewer than 2 nodes cannot be
            saved (a memory file holds at least 2).
    """

    max_nodes: int = 50
    insert_every: int = 5
    eps_b: float = 0.95
    eps_n: float = 0.001
    max_edge_age: int = 2
    alpha: float = 0.5
    error_decay: float = 0.005
    skip_same_winner: bool = False
    skip_distance: float = 1.0
    start: str = START_NOISE

    def __post_init__(self) -> None:
        for name in ("max_nodes", "insert_every", "max_edge_age"):
            if not _is_int(getattr(self, name)):
                raise ValueError(f"GNGParams.{name} must be an int, got {getattr(self, name)!r}")
        if self.max_nodes < 2:
            raise ValueError(f"GNGParams.max_nodes must be >= 2, got {self.max_nodes}")
        if self.insert_every < 1:
            raise ValueError(f"GNGParams.insert_every must be >= 1, got {self.insert_every}")
        if self.max_edge_age < 0:
            raise ValueError(f"GNGParams.max_edge_age must be >= 0, got {self.max_edge_age}")
        if not isinstance(self.skip_same_winner, bool):
            raise ValueError(
                f"GNGParams.skip_same_winner must be a bool, got {self.skip_same_winner!r}"
            )
        if not isinstance(self.start, str) or self.start not in STARTS:
            raise ValueError(f"GNGParams.start must be one of {', '.join(map(repr, STARTS))}, "
                             f"got {self.start!r}")
        # Rates are stored as floats so that a JSON round trip compares equal.
        limits = {
            "eps_b": (0.0, 1.0, False, True),
            "eps_n": (0.0, 1.0, True, True),
            "alpha": (0.0, 1.0, True, True),
            "error_decay": (0.0, 1.0, True, False),
            "skip_distance": (0.0, math.inf, True, False),
        }
        for name, (lo, hi, lo_closed, hi_closed) in limits.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"GNGParams.{name} must be a number, got {value!r}")
            value = float(value)
            ok = (
                math.isfinite(value)
                and (value >= lo if lo_closed else value > lo)
                and (value <= hi if hi_closed else value < hi)
            )
            if not ok:
                interval = f"{'[' if lo_closed else '('}{lo}, {hi}{']' if hi_closed else ')'}"
                raise ValueError(f"GNGParams.{name} must be in {interval}, got {value}")
            object.__setattr__(self, name, value)

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a plain dict of JSON types."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], strict: bool = False) -> "GNGParams":
        """Parameters from :meth:`to_dict` output (e.g. read back from JSON).

        Args:
            data: a mapping of field names to JSON values.
            strict: every field must be present, as in a document written by this
                program (a result's config); otherwise a missing field takes its
                default. (A memory file written before ``start`` existed lacks it:
                :func:`memory.load_memory_arrays` fills it in before this check.)

        Raises:
            common.errors.SchemaError (a ValueError): ``data`` is not a mapping, or
                has an unknown key, a missing key (``strict``), a value of the wrong
                type (``"5"`` or ``5.0`` for an int, ``true`` for a number) or a
                value out of range. The message names the key.
        """
        if not isinstance(data, Mapping):
            raise SchemaError(f"GNGParams: expected a JSON object of parameters, got "
                              f"{type(data).__name__}")
        kinds = _field_kinds()
        known = ", ".join(kinds)
        for key in data:
            if key not in kinds:
                raise SchemaError(f"GNGParams: unknown key {key!r} (known: {known})")
        if strict:
            missing = [key for key in kinds if key not in data]
            if missing:
                raise SchemaError(f"GNGParams: missing key{'s' * (len(missing) > 1)} "
                                  f"{', '.join(map(repr, missing))} (a saved document holds "
                                  f"every parameter: {known})")
        for key, value in data.items():
            kind = kinds[key]
            if kind is bool:
                ok = isinstance(value, bool)
            elif kind is str:
                ok = isinstance(value, str)
            elif kind is int:
                ok = _is_int(value)
            else:  # a float; JSON may write a whole number without a point
                ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not ok:
                wanted = {bool: "true or false", int: "an integer",
                          str: "a string"}.get(kind, "a number")
                raise SchemaError(f"GNGParams: key {key!r} must be {wanted}, got {value!r} "
                                  f"({type(value).__name__})")
        try:
            return cls(**dict(data))
        except ValueError as exc:  # out of range: __post_init__ names the field
            text = str(exc)
            for key in kinds:
                prefix = f"GNGParams.{key} "
                if text.startswith(prefix):
                    text = f"key {key!r} {text[len(prefix):]}"
                    break
            raise SchemaError(f"GNGParams: {text}") from None


def _field_kinds() -> dict[str, type]:
    """Each field's type (int, float, bool or str), from its default, in field order."""
    return {f.name: type(f.default) for f in dataclasses.fields(GNGParams)}
