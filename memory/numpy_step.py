"""The numpy GNG step: one iteration of Algorithm 1 per input in numpy calls (``kernel="numpy"``).

The reference implementation of the learning step of :class:`memory.GrowingNeuralGas`,
beside the compiled one (:mod:`memory.kernel`, ``kernel="numba"``, the default): the same
arithmetic in the same order (only the GEMV's sums may differ in their last bits, another
BLAS entry point), on the same state (the arrays of :mod:`memory.layout`):

- :func:`fit_step` learns one input (:func:`memory.kernel.fit_step`), and places the start
  nodes of ``start="data"`` for either kernel. It takes the memory rather than its arrays:
  it calls the model's hooks (GNG-U's utilities, node removal and insertion, which
  :class:`memory.GrowingNeuralGasU` extends) and does the provenance renormalisation and
  the periodic flush itself, which the compiled step leaves to its caller;
- :func:`winners_exact` finds the one or two nearest slots by the fast ranks, made exact
  (:func:`memory.kernel.winners_exact`);
- :func:`insert_node` inserts a node between the largest-error node and its largest-error
  neighbour (:func:`memory.kernel.insert_node`, the same arguments);
- :func:`flush_row` is the denormal guard both steps share (the compiled step flushes the
  winner's row itself and leaves the flush of every row to Python).

The numpy step is the slower one (docs/measurements.md) and the one GNG-U runs on.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .layout import (F_ALPHA, F_HEADER, F_RANK_BOUND, FLUSH_ALL_EVERY, FLUSH_BELOW, FLUSH_EVERY_WINS, I_DIM,
                     I_HEADER, I_LIVE_COUNT, RENORMALISE_EVERY)

__all__ = ["fit_step", "flush_row", "insert_node", "winners_exact"]

# Denormal guard (see fit_step): flush the winner's row every FLUSH_EVERY_WINS wins of that
# node, and every live row every FLUSH_ALL_EVERY steps (memory.layout). Values below
# FLUSH_BELOW in magnitude become 0. A value above it cannot reach float32's denormal range
# (below 1.2e-38) within 8 more wins while eps_b <= 0.994 (the paper's 0.95). Inputs are
# expected at a scale far above 1e-20 (images in [0, 1]). Provenance rows are renormalised
# every RENORMALISE_EVERY learning steps: each update is a convex combination, so rows stay
# non-negative exactly and their sums drift from 1 only by float32 rounding; renormalising
# now and then keeps them within ~1e-6.


def flush_row(row: np.ndarray) -> None:
    """Set entries of ``row`` smaller than FLUSH_BELOW in magnitude to 0, in place."""
    np.copyto(row, 0.0, where=np.abs(row) < FLUSH_BELOW)


def fit_step(gng, x_arr: np.ndarray, q: Any) -> None:
    """Learn the input ``x_arr`` (checked shape and real dtype) with provenance ``q`` (a
    float32 vector on the simplex, checked) in the memory ``gng``: one iteration of
    Algorithm 1 in numpy calls; with fewer than two nodes (``start="data"``), the input
    becomes a start node.

    Raises:
        ValueError: x has NaN or inf (or values too large for float32); nothing changed.
    """
    (xq, xv, x_dot, q_view, rows, w_all, dots, rank, half_sq, err, diff, diff_w,
     diff_n, ages, wins) = gng._buffers
    (eps_b, eps_n, max_age, insert_every, max_nodes, keep_error, skip,
     skip_distance) = gng._rates

    if x_arr.dtype.char == "f":  # float32, a camera frame: nothing to convert
        xv[...] = x_arr
    else:  # to float32; a value beyond its range becomes inf, refused just below
        with np.errstate(over="ignore", invalid="ignore"):
            xv[...] = x_arr
    # NaN and inf propagate into |x|^2; checked before any arithmetic on the nodes.
    half_xx = 0.5 * float(x_dot(xv))
    if not math.isfinite(half_xx):
        raise ValueError("x contains NaN or inf (or values too large for float32)")
    if q is not gng._q_last:  # a repeated source name needs no copy
        q_view[:] = q
        gng._q_last = q
    if gng._n_live < 2:  # only with start="data", for the first two inputs
        gng._place_start_node()
        return

    # "from all nodes, find winning node s1 and second best node s2": one GEMV;
    # |w|^2 / 2 - w.x orders nodes as |x - w|^2 does (|x|^2 / 2 is common to all),
    # made exact whatever the data's offset (winners_exact).
    np.matmul(w_all, xv, dots)
    np.subtract(half_sq, dots, rank)
    s1, s2 = winners_exact(xv, w_all, rank, half_sq, gng._slots(), half_xx, gng._fstate[F_RANK_BOUND], 2)

    # Squared distance to the winner, exactly (not from the cancelling form above).
    row1 = rows[s1]
    np.subtract(xq, row1, diff)  # [x - w_s1 | q - p_s1]
    d2 = float(diff_w.dot(diff_w))

    # The paper's frame skipping (section 2, first adaptation): the same winner as
    # for the previous input and close to it: no learning at all.
    gng.n_inputs_ += 1
    if skip and s1 == gng._prev_winner and d2 < skip_distance:
        gng.n_skipped_ += 1
        return
    gng._prev_winner = s1
    steps = gng._n_steps = gng._n_steps + 1

    # "increase the age of all the edges from s1 to its topological neighbours"
    # (noting those now over the age threshold, for the removal below).
    n1 = np.flatnonzero(ages[s1] >= 0)
    expired = None
    if len(n1):
        aged = ages[s1, n1] + 1
        ages[s1, n1] = aged
        ages[n1, s1] = aged
        if aged.max() > max_age:
            expired = n1[aged > max_age].tolist()
    n1 = n1.tolist()

    # "update the error of s1": add the squared distance before moving.
    err[s1] += d2
    if gng._utility is not None:  # GNG-U (memory.gngu): s1's utility, before moving
        gng._utility_of_winner(s1, s2, d2)

    # "move s1 and its neighbors towards x": w += eps (x - w), and the provenance
    # p += eps (q - p) in the same row by the same rate (DESIGN.md, "Provenance").
    # Cached half norms follow without a pass over the rows: for w' = w + e(x - w),
    # |w'|^2 / 2 = (1-e)^2 |w|^2 / 2 + e(1-e) w.x + e^2 |x|^2 / 2, with w.x from
    # the GEMV. Earlier rounding is multiplied by (1-e)^2 < 1: the cache cannot
    # drift, it stays as exact as a fresh float32 dot product.
    wx = float(dots[s1])
    c = 1.0 - eps_b
    half_sq[s1] = c * c * half_sq[s1] + eps_b * c * wx + eps_b * eps_b * half_xx
    np.multiply(diff, eps_b, diff)
    np.add(row1, diff, row1)
    if n1 and eps_n > 0.0:
        c = 1.0 - eps_n
        cc, ec, ee = c * c, eps_n * c, eps_n * eps_n * half_xx
        for j in n1:
            row = rows[j]
            np.subtract(xq, row, diff_n)
            np.multiply(diff_n, eps_n, diff_n)
            np.add(row, diff_n, row)
            half_sq[j] = cc * half_sq[j] + ec * float(dots[j]) + ee
    # Denormal guard: a pixel that is exactly 0 in every input the node wins decays
    # by (1 - eps_b) per win into float32's denormal range, where arithmetic (the
    # GEMV above included) is some 30 times slower. Every few wins, values below
    # FLUSH_BELOW are set to 0 before they get there (see flush_row).
    won = wins[s1] + 1
    wins[s1] = won
    if won % FLUSH_EVERY_WINS == 0:
        flush_row(row1)

    # "if s1 and s2 are connected by an edge, set the age of the edge to 0, else
    # create an edge between them": one assignment does both.
    ages[s1, s2] = ages[s2, s1] = 0

    # "if edges are older than age threshold then remove edges"; "remove isolated
    # neurons". Only s1's edges aged this step and every other edge was within the
    # threshold already, so only they can expire and only s1's neighbours can be
    # left isolated (s1 keeps its edge to s2, just refreshed).
    if expired is not None:
        for j in expired:
            if j != s2:
                ages[s1, j] = ages[j, s1] = -1
                if not (ages[j] >= 0).any():
                    gng._remove_slot(j)

    # "if (current iteration is a multiple of lambda) and (maximum node count =
    # false)": insert a node between the largest-error node and its neighbour.
    if steps % insert_every == 0 and gng._n_live < max_nodes:
        gng._insert_node()

    # "decrease error value of all nodes" (free slots stay at -inf).
    np.multiply(err, keep_error, err)
    if gng._utility is not None:  # GNG-U: utilities decay alike; the least useful node may go
        gng._utility_step(keep_error)

    if steps % RENORMALISE_EVERY == 0:
        gng._renormalise_provenance()
        if steps % FLUSH_ALL_EVERY == 0:
            # Neighbours decay towards 0 by (1 - eps_n) per move: far slower, but
            # covered by flushing every live row now and then.
            for slot in gng._slots().tolist():
                flush_row(rows[slot])
    return


def winners_exact(x: np.ndarray, w: np.ndarray, rank: np.ndarray, half_sq: np.ndarray, slots: np.ndarray,
                  half_xx: float, bound: float, want: int) -> tuple[int, int]:
    """The ``want`` (1 or 2) best slots by the fast ranks ``rank = |w|^2 / 2 - w.x``
    (scratch, overwritten; restored on return), exact whatever the data's offset: slots
    whose fast ranks lie within the proven error bound of the best are ranked again by
    their float64 difference-form distance (ties: the lowest slot), as
    :func:`memory.kernel.winners_exact` does. ``x`` float32 [dim], ``w`` the weights
    [slots, dim], ``half_sq`` the half norms, ``slots`` the live ones, ``bound`` the
    state's ``F_RANK_BOUND``. Returns (s1, s2), s2 -1 for ``want`` 1."""
    s1 = int(rank.argmin())  # ties: the lowest slot, deterministically
    r1 = rank[s1]
    rank[s1] = np.inf  # (rank is scratch, rewritten by the next input)
    s2 = int(rank.argmin())
    r2 = rank[s2]
    if want == 2:
        rank[s2] = np.inf
        r3 = rank.min()
        rank[s2] = r2
    rank[s1] = r1
    w_max = float(half_sq[slots].max())
    b2 = bound * (math.sqrt(2.0 * w_max) + math.sqrt(2.0 * half_xx)) ** 2
    if r2 - r1 > b2 and (want == 1 or r3 - r2 > b2):
        return s1, (s2 if want == 2 else -1)
    candidates = np.flatnonzero(rank <= (r1 if want == 1 else r2) + b2)  # ascending slots; free: +inf
    diff = np.subtract(x, w[candidates], dtype=np.float64)
    exact = np.einsum("ij,ij->i", diff, diff)
    ranked = candidates[np.lexsort((candidates, exact))]
    return int(ranked[0]), (int(ranked[1]) if want == 2 else -1)


def insert_node(rows: np.ndarray, fstate: np.ndarray, istate: np.ndarray) -> tuple[int, int, int] | None:
    """Algorithm 1's insertion on the state arrays (as :func:`memory.kernel.insert_node`):
    a node r halfway between the largest-error node u and its largest-error neighbour v
    (ties: the lowest slot), in the lowest free slot. Returns (u, v, r), or None when u has
    no neighbour (nothing changed). The caller drops its cache of live slots."""
    n = rows.shape[0]
    dim = int(istate[I_DIM])
    half_sq = fstate[F_HEADER:F_HEADER + n]
    err = fstate[F_HEADER + n:F_HEADER + 2 * n]
    live = istate[I_HEADER:I_HEADER + n]
    wins = istate[I_HEADER + n:I_HEADER + 2 * n]
    ages = istate[I_HEADER + 2 * n:I_HEADER + 2 * n + n * n].reshape(n, n)
    # "find node u with largest error" (ties: lowest slot).
    u = int(err.argmax())
    nu = np.flatnonzero(ages[u] >= 0).tolist()
    if not nu:
        # u has no neighbour to insert towards. Isolated nodes were removed just
        # before, so this only happens for a memory loaded from a file that holds
        # isolated nodes: the insertion is skipped for this iteration.
        return None
    # "for all neighbors of u do find node v with largest error" (ties: lowest slot).
    v = max(nu, key=lambda j: (err[j], -j))
    # "insert a new node r between u and v": halfway, weights and provenance (the
    # mean of two simplex rows is on the simplex).
    r = int(np.argmin(live))
    row_r = rows[r]
    np.add(rows[u], rows[v], out=row_r)
    np.multiply(row_r, 0.5, out=row_r)
    w_r = row_r[:dim]
    half_sq[r] = 0.5 * float(w_r.dot(w_r))
    wins[r] = 0
    live[r] = 1
    istate[I_LIVE_COUNT] += 1
    # "create edges between u and r, and v and r"; "remove edge between u and v".
    ages[u, v] = ages[v, u] = -1
    ages[u, r] = ages[r, u] = 0
    ages[v, r] = ages[r, v] = 0
    # "decrease the error variables of u and v"; "set the error of node r" to u's
    # new error (Fritzke).
    alpha = fstate[F_ALPHA]
    err[u] *= alpha
    err[v] *= alpha
    err[r] = err[u]
    return u, v, r
