"""The compiled GNG step: one call of Algorithm 1 per input (numba, ``kernel="numba"``).

:class:`memory.GrowingNeuralGas` keeps its whole state in a few arrays (see its module
docstring); :func:`fit_step` runs one iteration of Algorithm 1 on them in one compiled
call: the GEMV over every slot (``np.dot``, which numba sends to BLAS sgemv, on the full
rows with the input padded by zeros, so the provenance columns add exact zeros), the two
best slots, the winner's exact squared distance (BLAS sdot, as numpy's ``dot``), the
ageing of the winner's edges, the moves of the winner and its neighbours with their
cached half norms, the denormal guard, the edge refresh and expiry, the removal of
isolated nodes, the insertion and the error decay. It does, operation for operation, the
float32 and float64 arithmetic of the numpy reference (``kernel="numpy"``, in
:mod:`memory.numpy_step`, beside this module), in the same order; only the GEMV's summation may differ in its last
bits from numpy's (another BLAS entry point, 16 more zero columns).

What depends on numpy's own reductions (the provenance renormalisation every 32 steps,
the flush of every row every 1024) is left to the caller, which is told when by the
returned flags.

Compiled once per machine (``cache=True``; where the cache goes: :mod:`common.jit`).
"""

from __future__ import annotations

import numpy as np

from common.jit import njit

from .layout import (BAD_INPUT, F_ALPHA, F_EPS_B, F_EPS_N, F_HEADER, F_KEEP_ERROR, F_RANK_BOUND, F_SKIP_DISTANCE,  # noqa: F401
                     FLUSH_ALL, FLUSH_ALL_EVERY, FLUSH_BELOW, FLUSH_EVERY_WINS, I_DIM, I_HEADER, I_INPUTS,
                     I_INSERT_EVERY, I_LIVE_COUNT, I_MAX_AGE, I_MAX_NODES, I_PREV, I_SKIP, I_SKIPPED, I_STEPS,
                     RENORMALISE, RENORMALISE_EVERY, SKIPPED, TOPOLOGY)


@njit(cache=True, nogil=True)
def fit_step(x, rows, buf, fstate, istate):  # pragma: no cover - compiled
    """One learning step on input ``x`` (float32 [dim], C-contiguous).

    ``buf`` is float32 [3, width]: row 0 ``[x | q | 0]`` (q set by the caller), row 1
    ``[x | 0]`` for the GEMV, row 2 scratch. Returns the flags (SKIPPED, TOPOLOGY: a node
    was removed or inserted, RENORMALISE / FLUSH_ALL: the caller's periodic work is due,
    BAD_INPUT: x has NaN or inf, nothing changed)."""
    n, width = rows.shape
    dim = istate[I_DIM]
    xq = buf[0]
    x0 = buf[1]
    diff = buf[2]
    for k in range(dim):
        v = x[k]
        xq[k] = v
        x0[k] = v
    half_xx = 0.5 * np.float64(np.dot(x0[:dim], x0[:dim]))
    if not np.isfinite(half_xx):
        return BAD_INPUT

    half_sq = fstate[F_HEADER:F_HEADER + n]
    err = fstate[F_HEADER + n:F_HEADER + 2 * n]
    live = istate[I_HEADER:I_HEADER + n]
    wins = istate[I_HEADER + n:I_HEADER + 2 * n]
    ages = istate[I_HEADER + 2 * n:I_HEADER + 2 * n + n * n].reshape((n, n))

    # The winner s1 and the second s2: |w|^2 / 2 - w.x, ties to the lowest slot; exact
    # whatever the data's offset (winners_exact).
    dots = np.dot(rows, x0)
    s1, s2 = winners_exact(x0, dim, rows, dots, half_sq, half_xx, fstate[F_RANK_BOUND], 2)

    row1 = rows[s1]
    for k in range(width):
        diff[k] = xq[k] - row1[k]
    d2 = np.float64(np.dot(diff[:dim], diff[:dim]))

    istate[I_INPUTS] += 1
    if istate[I_SKIP] != 0 and s1 == istate[I_PREV] and d2 < fstate[F_SKIP_DISTANCE]:
        istate[I_SKIPPED] += 1
        return SKIPPED
    istate[I_PREV] = s1
    steps = istate[I_STEPS] + 1
    istate[I_STEPS] = steps

    # Age the winner's edges, noting its neighbours.
    max_age = istate[I_MAX_AGE]
    neighbours = np.empty(n, dtype=np.int64)
    nn = 0
    for j in range(n):
        a = ages[s1, j]
        if a >= 0:
            a += 1
            ages[s1, j] = a
            ages[j, s1] = a
            neighbours[nn] = j
            nn += 1

    err[s1] += d2

    eps_b = fstate[F_EPS_B]
    eps_n = fstate[F_EPS_N]
    wx = np.float64(dots[s1])
    c = 1.0 - eps_b
    half_sq[s1] = c * c * half_sq[s1] + eps_b * c * wx + eps_b * eps_b * half_xx
    e32 = np.float32(eps_b)
    for k in range(width):
        row1[k] = row1[k] + diff[k] * e32
    if nn > 0 and eps_n > 0.0:
        c = 1.0 - eps_n
        cc = c * c
        ec = eps_n * c
        ee = eps_n * eps_n * half_xx
        en32 = np.float32(eps_n)
        for t in range(nn):
            j = neighbours[t]
            row = rows[j]
            for k in range(width):
                row[k] = row[k] + (xq[k] - row[k]) * en32
            half_sq[j] = cc * half_sq[j] + ec * np.float64(dots[j]) + ee

    won = wins[s1] + 1
    wins[s1] = won
    if won % FLUSH_EVERY_WINS == 0:
        for k in range(width):
            if abs(row1[k]) < FLUSH_BELOW:
                row1[k] = 0.0

    ages[s1, s2] = 0
    ages[s2, s1] = 0

    flags = 0
    for t in range(nn):
        j = neighbours[t]
        if j != s2 and ages[s1, j] > max_age:
            ages[s1, j] = -1
            ages[j, s1] = -1
            isolated = True
            for m in range(n):
                if ages[j, m] >= 0:
                    isolated = False
                    break
            if isolated:
                live[j] = 0
                half_sq[j] = np.inf
                err[j] = -np.inf
                istate[I_LIVE_COUNT] -= 1
                if istate[I_PREV] == j:
                    istate[I_PREV] = -1
                flags |= TOPOLOGY

    if steps % istate[I_INSERT_EVERY] == 0 and istate[I_LIVE_COUNT] < istate[I_MAX_NODES]:
        if insert_node(rows, fstate, istate):
            flags |= TOPOLOGY

    keep = fstate[F_KEEP_ERROR]
    for i in range(n):
        err[i] *= keep

    if steps % RENORMALISE_EVERY == 0:
        flags |= RENORMALISE
        if steps % FLUSH_ALL_EVERY == 0:
            flags |= FLUSH_ALL
    return flags


@njit(cache=True, nogil=True)
def insert_node(rows, fstate, istate):  # pragma: no cover - compiled
    """Insert a node between the largest-error node u and its largest-error neighbour v
    (ties: the lowest slot) in the lowest free slot; False when u has no neighbour."""
    n = rows.shape[0]
    dim = istate[I_DIM]
    half_sq = fstate[F_HEADER:F_HEADER + n]
    err = fstate[F_HEADER + n:F_HEADER + 2 * n]
    live = istate[I_HEADER:I_HEADER + n]
    wins = istate[I_HEADER + n:I_HEADER + 2 * n]
    ages = istate[I_HEADER + 2 * n:I_HEADER + 2 * n + n * n].reshape((n, n))
    u = 0
    for i in range(1, n):
        if err[i] > err[u]:
            u = i
    v = -1
    for j in range(n):
        if ages[u, j] >= 0 and (v < 0 or err[j] > err[v]):
            v = j
    if v < 0:
        return False
    r = 0
    while live[r] != 0:
        r += 1
    row_r = rows[r]
    row_u = rows[u]
    row_v = rows[v]
    half = np.float32(0.5)
    for k in range(rows.shape[1]):
        row_r[k] = (row_u[k] + row_v[k]) * half
    w_r = row_r[:dim]
    half_sq[r] = 0.5 * np.float64(np.dot(w_r, w_r))
    wins[r] = 0
    live[r] = 1
    istate[I_LIVE_COUNT] += 1
    ages[u, v] = -1
    ages[v, u] = -1
    ages[u, r] = 0
    ages[r, u] = 0
    ages[v, r] = 0
    ages[r, v] = 0
    alpha = fstate[F_ALPHA]
    err[u] *= alpha
    err[v] *= alpha
    err[r] = err[u]
    return True


@njit(cache=True, nogil=True)
def winner_slot(x, rows, buf, fstate):  # pragma: no cover - compiled
    """The slot fit_step would pick as s1 for x (the same GEMV, the same exact check),
    without learning."""
    n = rows.shape[0]
    x0 = buf[1]
    dim = x.shape[0]
    for k in range(dim):
        x0[k] = x[k]
    half_xx = 0.5 * np.float64(np.dot(x0[:dim], x0[:dim]))
    dots = np.dot(rows, x0)
    s1, _ = winners_exact(x0, dim, rows, dots, fstate[F_HEADER:F_HEADER + n], half_xx, fstate[F_RANK_BOUND], 1)
    return s1


@njit(cache=True, nogil=True)
def winners_exact(x0, dim, rows, dots, half_sq, half_xx, bound, want):  # pragma: no cover - compiled
    """The ``want`` (1 or 2) nearest slots to x by the fast ranks ``r = |w|^2 / 2 - w.x``
    (float32 GEMV, float64 half norms), made exact whatever the data's offset.

    Each rank is within ``B = gamma (|w|max + |x|)^2`` of its exact value
    (:func:`memory.nearest.float32_rank_bound`; ``bound`` is ``2 gamma``, so that
    ``bound * (|w|max + |x|)^2`` is ``2B``). The true nearest ``want`` slots have
    fast ranks within ``2B`` of the ``want``-th best fast rank, so when the best ranks
    are more than ``2B`` apart (from each other and from the next) the fast order is the
    exact one, as it nearly always is on frames in [0, 1]. Otherwise the slots within
    ``2B`` are ranked again by their float64 difference-form distance
    ``sum((x - w)^2)`` (no cancellation), ties to the lowest slot. Returns (s1, s2), s2
    -1 when ``want`` is 1."""
    n = rows.shape[0]
    best = np.inf
    best2 = np.inf
    best3 = np.inf
    s1 = -1
    s2 = -1
    w_max = 0.0
    for i in range(n):
        h = half_sq[i]
        if h == np.inf:  # a free slot
            continue
        if h > w_max:
            w_max = h
        r = h - np.float64(dots[i])
        if r < best:
            best3 = best2
            best2 = best
            s2 = s1
            best = r
            s1 = i
        elif r < best2:
            best3 = best2
            best2 = r
            s2 = i
        elif r < best3:
            best3 = r
    scale = np.sqrt(2.0 * w_max) + np.sqrt(2.0 * half_xx)
    b2 = bound * scale * scale  # 2B
    if want == 1:
        if best2 - best > b2:
            return s1, -1
        ceiling = best + b2
    else:
        if best2 - best > b2 and best3 - best2 > b2:
            return s1, s2
        ceiling = best2 + b2
    # Ranked again in the difference form: the candidates' exact distances.
    e1 = np.inf
    e2 = np.inf
    t1 = -1
    t2 = -1
    for i in range(n):
        h = half_sq[i]
        if h == np.inf or h - np.float64(dots[i]) > ceiling:
            continue
        d = exact_sq_distance(x0, rows[i], dim)
        if d < e1:  # ascending slots: an equal distance keeps the lower slot
            e2 = e1
            t2 = t1
            e1 = d
            t1 = i
        elif d < e2:
            e2 = d
            t2 = i
    if want == 1:
        return t1, -1
    return t1, t2


@njit(cache=True, nogil=True, fastmath={"reassoc"})
def exact_sq_distance(x, w, dim):  # pragma: no cover - compiled
    """float64 ``sum((x - w)^2)`` over the first ``dim`` components of two float32 rows:
    the difference form, which does not cancel. Each difference and square is float64;
    the sum may be reassociated (``fastmath={"reassoc"}`` only: it is vectorised, some
    four times faster), which moves it by about 1e-16 times itself per term, as any
    order of a float64 sum of squares may."""
    d = 0.0
    for k in range(dim):
        v = np.float64(x[k]) - np.float64(w[k])
        d += v * v
    return d


@njit(cache=True, nogil=True)
def exact_sq_row(x, rows, slots, out):  # pragma: no cover - compiled
    """``out[k] = exact_sq_distance(x, rows[slots[k]])`` for each k (float32 rows, x of
    their length): a stored vector's exact distances to the others, one compiled pass
    (:class:`memory.KCenterCoreset`)."""
    dim = x.shape[0]
    for k in range(slots.shape[0]):
        out[k] = exact_sq_distance(x, rows[slots[k]], dim)


@njit(cache=True, nogil=True)
def component_labels(ages, slots):  # pragma: no cover - compiled
    """Connected components of the live nodes: label per node index (0..z-1), the
    components numbered in the order of their smallest node index."""
    z = slots.shape[0]
    n = ages.shape[0]
    index = np.full(n, -1, dtype=np.int64)
    for i in range(z):
        index[slots[i]] = i
    labels = np.full(z, -1, dtype=np.int64)
    stack = np.empty(z, dtype=np.int64)
    label = 0
    for start in range(z):
        if labels[start] >= 0:
            continue
        labels[start] = label
        top = 0
        stack[0] = start
        top = 1
        while top > 0:
            top -= 1
            i = stack[top]
            s = slots[i]
            for t in range(n):
                if ages[s, t] >= 0:
                    j = index[t]
                    if labels[j] < 0:
                        labels[j] = label
                        stack[top] = j
                        top += 1
        label += 1
    return labels


@njit(cache=True, nogil=True)
def components(ages, slots):  # pragma: no cover - compiled
    """component_labels as (order, bounds): the node indices of component c are
    ``order[bounds[c]:bounds[c + 1]]``, ascending."""
    labels = component_labels(ages, slots)
    z = labels.shape[0]
    n_comp = 0
    for i in range(z):
        if labels[i] + 1 > n_comp:
            n_comp = labels[i] + 1
    bounds = np.zeros(n_comp + 1, dtype=np.int64)
    for i in range(z):
        bounds[labels[i] + 1] += 1
    for c in range(n_comp):
        bounds[c + 1] += bounds[c]
    fill = bounds[:-1].copy()
    order = np.empty(z, dtype=np.int64)
    for i in range(z):  # ascending i: each component's members come out ascending
        c = labels[i]
        order[fill[c]] = i
        fill[c] += 1
    return order, bounds


@njit(cache=True, nogil=True)
def row_sums(rows, slots, start, stop):  # pragma: no cover - compiled
    """float64 sums of ``rows[slots, start:stop]`` over the slots, row after row in slot
    order (as numpy's ``sum(axis=0, dtype=np.float64)`` adds them)."""
    m = stop - start
    out = np.empty(m, dtype=np.float64)
    first = rows[slots[0], start:stop]
    for k in range(m):
        out[k] = np.float64(first[k])
    for i in range(1, slots.shape[0]):
        row = rows[slots[i], start:stop]
        for k in range(m):
            out[k] += np.float64(row[k])
    return out


@njit(cache=True, nogil=True)
def row_mean(rows, slots, start, stop):  # pragma: no cover - compiled
    """float64 mean of ``rows[slots, start:stop]`` over the slots (as numpy's
    ``mean(axis=0, dtype=np.float64)``: the sums, then divided by the count)."""
    out = row_sums(rows, slots, start, stop)
    n = slots.shape[0]
    for k in range(out.shape[0]):
        out[k] = out[k] / n
    return out


@njit(cache=True, nogil=True)
def row_mean_f32(rows, slots, start, stop):  # pragma: no cover - compiled
    """row_mean rounded to float32 (as numpy's ``astype(np.float32)``)."""
    sums = row_sums(rows, slots, start, stop)
    n = slots.shape[0]
    out = np.empty(sums.shape[0], dtype=np.float32)
    for k in range(sums.shape[0]):
        out[k] = np.float32(sums[k] / n)
    return out
