"""Checks every memory model makes of what it is given: sources, random states, inputs,
provenance and queries (one ValueError naming the problem)."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .nearest import checked_queries  # the queries check lives beside QueryVectors, which it passes through
from .params import NOISE_SOURCE

__all__ = ["PROVENANCE_TOLERANCE", "as_generator", "checked_input", "checked_own", "checked_provenance",
           "checked_queries", "checked_sources"]

#: Tolerance on the sum of a provenance vector given to partial_fit (as the GNG's).
PROVENANCE_TOLERANCE = 1e-4


def as_generator(random_state: Any) -> np.random.Generator:
    """A Generator from an int, a SeedSequence, a Generator or None (fresh entropy)."""
    if isinstance(random_state, np.random.Generator):
        return random_state
    if isinstance(random_state, bool):
        raise ValueError(f"random_state must be an int, SeedSequence or Generator, got {random_state!r}")
    if random_state is None or isinstance(random_state, (int, np.integer, np.random.SeedSequence)):
        return np.random.default_rng(random_state)
    raise ValueError(f"random_state must be an int, SeedSequence or Generator, got {type(random_state).__name__}")


def checked_sources(dim: Any, sources: Sequence[str]) -> tuple[int, tuple]:
    """(dim, sources) checked as the GNG checks them: a positive int, distinct non-empty
    names with ``"noise"`` among them."""
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise ValueError(f"dim must be a positive int, got {dim!r}")
    sources = tuple(sources) if not isinstance(sources, str) else (sources,)
    if not sources or not all(isinstance(s, str) and s for s in sources):
        raise ValueError(f"sources must be non-empty strings, got {sources!r}")
    if len(set(sources)) != len(sources):
        raise ValueError(f"sources has duplicate names: {sources}")
    if NOISE_SOURCE not in sources:
        raise ValueError(f"sources must include {NOISE_SOURCE!r} (the start nodes' source), got {sources}")
    return int(dim), sources


def checked_provenance(provenance: Any, sources: tuple) -> np.ndarray:
    """float32 (S,) on the simplex: a source name's one-hot vector, or a vector checked
    (length S, finite, non-negative, summing to 1 within :data:`PROVENANCE_TOLERANCE`)
    and normalised."""
    if isinstance(provenance, str):
        if provenance not in sources:
            raise ValueError(f"unknown source {provenance!r}; sources are {sources}")
        q = np.zeros(len(sources), dtype=np.float32)
        q[sources.index(provenance)] = 1.0
        return q
    q = np.asarray(provenance, dtype=np.float64)
    if q.shape != (len(sources),):
        raise ValueError(f"provenance has shape {q.shape}, expected ({len(sources)},): one weight per "
                         f"source {sources}")
    values = q.tolist()
    total = math.fsum(values)
    if not math.isfinite(total):
        raise ValueError(f"provenance contains NaN or inf: {values}")
    if min(values) < 0.0:
        raise ValueError(f"provenance has a negative component: {values}")
    if abs(total - 1.0) > PROVENANCE_TOLERANCE:
        raise ValueError(f"provenance sums to {total:.6g}, not 1 (tolerance {PROVENANCE_TOLERANCE})")
    return np.array([v / total for v in values], dtype=np.float32)


def checked_input(x: Any, dim: int) -> np.ndarray:
    """float32 (dim,): x of any real dtype, finite (ValueError otherwise)."""
    x_arr = np.asarray(x)
    if x_arr.shape != (dim,):
        raise ValueError(f"x has shape {x_arr.shape}, expected ({dim},)")
    if x_arr.dtype.kind not in "biuf":
        raise ValueError(f"x must be real numbers, got dtype {x_arr.dtype}")
    with np.errstate(over="ignore", invalid="ignore"):
        x32 = np.array(x_arr, dtype=np.float32)
    if not np.isfinite(x32).all():
        raise ValueError("x contains NaN or inf (or values too large for float32)")
    return x32


def checked_own(own: Any, sources: tuple) -> str:
    """The owning robot's source as a memory file keeps it: "" (no owner: a blind robot,
    a central memory) or a robot source among ``sources`` (never noise)."""
    if not isinstance(own, str) or (own and (own not in sources or own == NOISE_SOURCE)):
        raise ValueError(f"own must be '' or a robot source among {sources}, got {own!r}")
    return own
