"""Nearest stored vector, fast and exact whatever the data's offset (every memory's ``match``).

The fast form ranks the stored vectors w by ``|w|^2 - 2 w.x`` (one matrix product), which
orders them as ``|x - w|^2`` does; but it subtracts numbers of the size of ``|x|^2 + |w|^2``
to get a difference of the size of ``|x - w|^2``, so when the vectors share a large common
offset (points on a line far from the origin, a feature with a constant part) the
difference cancels and two nodes can swap places. :func:`nearest` keeps the fast form and
makes its answer exact: every rank has a proven error bound (below), and whenever another
vector's rank is within the bounds of the best one, the candidates are ranked again by
the difference form ``sum((x - w)^2)`` in float64, which has no cancellation (its error is
relative to the distance itself, about 1e-16 times it per component). Ties go to the
lowest index. On frames in [0, 1] the bound is some 1e-9 of a distance, so the
re-ranking almost never runs and the fast answer is returned as it always was.

The bound. For float64 sums of ``n`` terms, ``|fl(a.b) - a.b| <= gamma_n |a||b|`` with
``gamma_n = n u / (1 - n u)``, ``u = 2^-53`` (any summation order; Higham, *Accuracy and
Stability of Numerical Algorithms*, 3.1). The rank ``|w|^2 - 2 w.x`` is thus within
``gamma_(n+1) (|w| + |x|)^2`` of its exact value; :data:`SAFETY` times that is used.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SAFETY", "QueryVectors", "check_finite", "checked_queries", "exact_sq_distances",
           "float32_rank_bound", "nearest", "rank_error_bound"]

#: Factor on the proven error bound of a fast rank (room for the bound's own rounding).
SAFETY = 2.0

#: A returned fast distance is kept when its proven error is below this fraction of it
#: (else it is computed again in the difference form); with ``exact_distances`` always.
_KEEP_FAST_DISTANCE = 1e-6

# Blocks of about this many float64 values (16 MB) bound the temporaries of a large X.
_BLOCK_FLOATS = 1 << 21
_U64 = 2.0 ** -53


class QueryVectors:
    """Query vectors checked once, to be matched against many memories: ``X``, float64
    (n, dim), C-contiguous and finite, and ``sq_norms``, float64 (n,) ``|x|^2`` of each row.

    Every memory's ``match`` takes one in place of an array and answers exactly as it does
    for the array (the same rows in float64, the same per-row sums); what it saves is the
    check of every row and the norms, done here once instead of once per memory asked.
    Build one with :meth:`of`."""

    __slots__ = ("X", "sq_norms")

    def __init__(self, X: np.ndarray, sq_norms: np.ndarray):
        self.X, self.sq_norms = X, sq_norms

    @classmethod
    def of(cls, X, dim: int) -> QueryVectors:
        """``X`` (n, dim) or (dim,), any real dtype, checked as every ``match`` checks it
        (ValueError naming the problem), in float64."""
        X = np.ascontiguousarray(checked_queries(X, dim), dtype=np.float64)
        return cls(X, np.einsum("ij,ij->i", X, X))

    @property
    def dim(self) -> int:
        return int(self.X.shape[1])

    def __len__(self) -> int:
        return len(self.X)


def check_finite(X: np.ndarray) -> None:
    """ValueError naming the first row of X with NaN or inf (or a value beyond float64)."""
    block = max(1, _BLOCK_FLOATS // max(1, X.shape[1]))
    for start in range(0, len(X), block):
        with np.errstate(over="ignore", invalid="ignore"):
            rows = np.asarray(X[start:start + block], dtype=np.float64)
        finite = np.isfinite(rows).all(axis=1)
        if not finite.all():
            raise ValueError(f"X contains NaN or inf (row {start + int(np.argmin(finite))})")


def checked_queries(X, dim: int) -> np.ndarray | QueryVectors:
    """X as a 2-D array of ``dim`` columns (one (dim,) vector: one row), of real numbers,
    finite (ValueError naming the first bad row otherwise); :class:`QueryVectors`, already
    checked, as they are (if they have ``dim`` columns)."""
    if isinstance(X, QueryVectors):
        if X.dim != dim:
            raise ValueError(f"X has shape {X.X.shape}, expected (n, {dim}) or ({dim},)")
        return X
    X = np.asarray(X)
    if X.dtype.kind not in "biuf":
        raise ValueError(f"X must be real numbers, got dtype {X.dtype}")
    if X.ndim == 1 and X.shape[0] == dim:
        X = X[None, :]
    if X.ndim != 2 or X.shape[1] != dim:
        raise ValueError(f"X has shape {X.shape}, expected (n, {dim}) or ({dim},)")
    check_finite(X)
    return X


def rank_error_bound(dim: int) -> float:
    """``SAFETY * gamma_(dim + 2)`` for float64: times ``(|w| + |x|)^2``, a bound on the
    error of a fast rank ``|w|^2 - 2 w.x`` of ``dim``-d vectors."""
    n = dim + 2
    return SAFETY * n * _U64 / (1.0 - n * _U64)


def exact_sq_distances(X: np.ndarray, W: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """float64 ``sum((X[rows[k]] - W[cols[k]])^2)`` for each k, in the difference form."""
    out = np.empty(len(rows), dtype=np.float64)
    dim = X.shape[1]
    step = max(1, _BLOCK_FLOATS // max(1, dim))
    for a in range(0, len(rows), step):
        diff = np.subtract(X[rows[a:a + step]], W[cols[a:a + step]], dtype=np.float64)
        out[a:a + step] = np.einsum("ij,ij->i", diff, diff)
    return out


def nearest(X: np.ndarray, W: np.ndarray, w_sq: np.ndarray | None = None,
            exact_distances: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The nearest row of W to each row of X, and its squared Euclidean distance.

    Args:
        X: (n, dim) float64 (or any real dtype, converted per block), finite: the caller
            checks; or :class:`QueryVectors` (checked, with their norms).
        W: (z, dim) float64 stored vectors, z >= 1.
        w_sq: float64 (z,) ``einsum("ij,ij->i", W, W)``, if the caller has it.
        exact_distances: return every distance in the difference form; otherwise the fast
            form's ``|x|^2 - 2 w.x + |w|^2`` (clipped at 0) wherever its proven error is
            below a millionth of it, the difference form elsewhere.

    Returns:
        (index, sq_distance): int64 (n,) and float64 (n,). The index is exact (the
        smallest difference-form distance, ties to the lowest index) whatever the offset.
    """
    x_sq_all = None
    if isinstance(X, QueryVectors):
        X, x_sq_all = X.X, X.sq_norms
    W = np.asarray(W, dtype=np.float64)
    if w_sq is None:
        w_sq = np.einsum("ij,ij->i", W, W)
    n, z = len(X), len(W)
    dim = W.shape[1]
    c = rank_error_bound(dim)
    w_norm = np.sqrt(w_sq)
    index = np.empty(n, dtype=np.int64)
    sq_distance = np.empty(n, dtype=np.float64)
    block = max(1, _BLOCK_FLOATS // (dim + z))
    for start in range(0, n, block):
        rows = np.asarray(X[start:start + block], dtype=np.float64)
        rank = rows @ W.T  # w.x, (m, z)
        rank *= -2.0
        rank += w_sq  # |w|^2 - 2 w.x orders nodes as |x - w|^2 does
        best = rank.argmin(axis=1)  # ties: the lowest index
        m = np.arange(len(rows))
        x_sq = np.einsum("ij,ij->i", rows, rows) if x_sq_all is None else x_sq_all[start:start + block]
        d = rank[m, best]
        d += x_sq
        np.maximum(d, 0.0, out=d)
        # The proven error of each rank, and the candidates that may be the nearest.
        bound = w_norm[None, :] + np.sqrt(x_sq)[:, None]
        bound *= bound
        bound *= c
        low = rank - bound
        high = rank + bound
        ceiling = high.min(axis=1)
        candidate = low <= ceiling[:, None]
        counts = candidate.sum(axis=1)
        unsure = np.flatnonzero(counts > 1)
        if len(unsure):
            r, k = np.nonzero(candidate[unsure])
            r = unsure[r]
            exact = exact_sq_distances(rows, W, r, k)
            # Per row: the smallest exact distance, then the lowest index (lexsort: last key first).
            order = np.lexsort((k, exact, r))
            first = np.ones(len(order), dtype=bool)
            first[1:] = r[order][1:] != r[order][:-1]
            pick = order[first]
            best[r[pick]] = k[pick]
            d[r[pick]] = exact[pick]
        # The distances of the rows not ranked again: all of them in the difference form
        # with ``exact_distances``; otherwise those whose fast form's proven error is over
        # a millionth of the distance (on frames in [0, 1]: none).
        if exact_distances:
            again = np.flatnonzero(counts == 1)
        else:
            err = bound[m, best] + _U64 * 4.0 * x_sq
            again = np.flatnonzero((err > _KEEP_FAST_DISTANCE * d) & (counts == 1))
        if len(again):
            d[again] = exact_sq_distances(rows, W, again, best[again])
        index[start:start + block] = best
        sq_distance[start:start + block] = d
    return index, sq_distance


def _gamma32(n: int) -> float:
    u = 2.0 ** -24
    return n * u / (1.0 - n * u)


def float32_rank_bound(width: int) -> float:
    """For the GNG's float32 winner search (``|w|^2 / 2 - w.x`` with a float32 GEMV of
    ``width`` terms and cached float64 half norms): times ``(|w|max + |x|)^2``, a bound
    on a rank's error. ``gamma_width`` (float32) covers the GEMV's worst case
    (``gamma |w||x|``) and leaves ``gamma (|w|^2 + |w||x| + |x|^2)`` for the cached half
    norm, which the incremental update keeps within about 3e-6 of ``|w|^2`` (measured,
    :mod:`memory.memfile`), a hundred times less than ``gamma`` at 4800 pixels."""
    return _gamma32(width)

