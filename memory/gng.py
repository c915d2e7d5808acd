"""Growing Neural Gas with provenance: one robot's visual memory (paper, section 2).

Fritzke's GNG, Algorithm 1 of the paper, learning online one input vector at a time.
Each node keeps, beside its reference vector, a provenance vector on the simplex over
named sources ("robot1", ..., "noise") that is moved by the same rule and rate as the
reference vector, so that the share of the memory that came from each source is known
exactly (DESIGN.md, "Provenance").

Storage, chosen for speed (the nearest-node search dominates; see benchmarks/):

* every node lives in a slot of a preallocated ``(max_nodes, width)`` float32 matrix
  whose row is ``[reference vector | provenance | zero padding]``, rows 64-byte
  aligned; one in-place update moves vector and provenance together, which makes
  "same rule and rate" true by construction;
* half squared norms ``|w|^2 / 2`` are cached (float64), so the winner search is one
  matrix-vector product: ``|w|^2 / 2 - w.x`` ranks nodes as ``|x - w|^2`` does; a free
  slot has +inf there and never wins. A moved node's norm is updated from the product
  already computed, without another pass over its row;
* the graph is a matrix of edge ages between slots (int64, -1: no edge; max_nodes^2
  values, 8 MB at 1000 nodes beside the rows' 19 MB), and errors are
  a float64 array per slot, -inf on free slots, so that ``argmax`` finds the
  largest-error live node directly; they are decayed eagerly (one pass over max_nodes
  floats). The half norms and errors share one float64 array, the live flags, wins,
  counters and edge ages one int64 array, so that the compiled step takes the whole
  state in a few arguments;
* two implementations of the step, side by side: ``kernel="numba"`` (the default) does
  each input in one compiled call (:mod:`memory.kernel`), ``kernel="numpy"`` in numpy
  calls (:mod:`memory.numpy_step`, the reference). They do the same arithmetic in the same
  order; only the GEMV's sums may differ in their last bits (another BLAS entry point).
  What the step leaves to Python in either (the provenance renormalisation, the periodic
  flush of every row) is one code. This module is the model: its state, its start, its
  reading, its file.

Nothing random happens after construction, and ties (equal distances, equal errors)
go to the lowest slot, so learning is deterministic.

The public attributes (``weights_``, ``provenance_``, ``errors_``, ``edges_``,
``edge_ages_``) are copies compacted to the live nodes, numbered 0..z-1 in slot order.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Sequence

import numpy as np

from common.files import write_npz
from common.frames import FRAME_SHAPE

from . import layout as _k
from .memfile import MEMORY_FORMAT_VERSION, MemoryFileError, load_memory_arrays
from .checks import as_generator, checked_own, checked_provenance, checked_queries, checked_sources
from .nearest import float32_rank_bound, nearest
from .numpy_step import fit_step, flush_row, insert_node, winners_exact
from .protocol import MemorySpec
from .params import NOISE_SOURCE, START_DATA, GNGParams

__all__ = ["DEFAULT_KERNEL", "FRAME_SHAPE", "GrowingNeuralGas", "KERNELS", "NOISE_SOURCE",
           "connected_components"]

#: The learning step's implementations: "numba", one compiled call per input
#: (memory.kernel, the default, used by every command), and "numpy", the reference in
#: numpy calls. They learn the same memories, up to the last bits of the GEMV's sums.
KERNELS = ("numba", "numpy")
DEFAULT_KERNEL = "numba"
_FLOAT32, _STRIDE = np.dtype(np.float32), (4,)
# Provenance tuples already checked (a keyframe message's, given to every recipient's
# memory): id -> (the tuple, its length checked against, the float32 vector). The tuple is
# held, so its id cannot be reused while it is here.
_CHECKED: dict = {}
_CHECKED_MAX = 256
_compiled = None  # memory.kernel, imported by the first memory with kernel="numba"
_fit_step = None  # memory.kernel.fit_step, fetched once: partial_fit calls it for every input


def _kernel():
    """memory.kernel (numba imported, the compiled functions loaded from the cache)."""
    global _compiled, _fit_step
    if _compiled is None:
        from . import kernel

        _compiled, _fit_step = kernel, kernel.fit_step
    return _compiled

# FRAME_SHAPE (common.frames): (height, width) of the grey camera frames the memory
# learns, the default image shape of its figures. The memory itself takes any ``dim``.

# PROVENANCE_TOLERANCE (memory.checks): tolerance on the sum of a provenance vector given to partial_fit.

_ROW_ALIGN_FLOATS = 16  # 64 bytes of float32


def _aligned_zeros(shape: tuple[int, ...]) -> np.ndarray:
    """float32 zeros whose first element sits on a 64-byte boundary."""
    n = int(np.prod(shape))
    buffer = np.zeros(n + _ROW_ALIGN_FLOATS, dtype=np.float32)
    offset = (-buffer.ctypes.data % 64) // 4
    return buffer[offset:offset + n].reshape(shape)


def connected_components(n_nodes: int, edges: np.ndarray) -> list[np.ndarray]:
    """Connected components of an undirected graph.

    Args:
        n_nodes: number of nodes, numbered 0..n_nodes-1.
        edges: int [E, 2] node index pairs.

    Returns:
        list of int64 arrays of node indices, each sorted, the list ordered by each
        component's smallest node index (so the order is deterministic).
    """
    neighbours: list[list[int]] = [[] for _ in range(n_nodes)]
    for a, b in np.asarray(edges, dtype=np.int64).reshape(-1, 2).tolist():
        neighbours[a].append(b)
        neighbours[b].append(a)
    seen = [False] * n_nodes
    components = []
    for start in range(n_nodes):  # ascending start: components come out sorted by min
        if seen[start]:
            continue
        seen[start] = True
        stack, members = [start], []
        while stack:
            node = stack.pop()
            members.append(node)
            for other in neighbours[node]:
                if not seen[other]:
                    seen[other] = True
                    stack.append(other)
        components.append(np.array(sorted(members), dtype=np.int64))
    return components


class _StateInt:
    """A counter of a memory that lives in its int64 state array at ``index`` (read and
    written as a Python int), so that the compiled step and the Python code share it."""

    def __init__(self, index: int, doc: str):
        self.index = index
        self.__doc__ = doc

    def __get__(self, gng, owner=None):
        return self if gng is None else int(gng._istate[self.index])

    def __set__(self, gng, value) -> None:
        gng._istate[self.index] = value


class GrowingNeuralGas:
    """Online Growing Neural Gas over ``dim``-d vectors, each node with its provenance.

    Follows scikit-learn's estimator conventions: hyper-parameters are the constructor
    arguments, stored as given; learned state is in attributes with a trailing
    underscore; :meth:`partial_fit` learns one input and returns ``self``. Unlike a
    scikit-learn estimator the memory exists from construction (Algorithm 1 starts from
    two random nodes), so a robot that has seen nothing can already share a keyframe;
    with ``params.start == "data"`` it is empty until its first input and has its two
    start nodes after the second (see :class:`GNGParams`).

    Args:
        dim: input dimension (``FRAME_SHAPE[0] * FRAME_SHAPE[1]`` for a grey frame).
        sources: names of the provenance sources, in column order; must include
            ``"noise"``, the source of the two random start nodes.
        params: hyper-parameters; the default is the paper's experiment settings.
        random_state: int, ``numpy.random.SeedSequence`` or ``numpy.random.Generator``
            for the two start nodes (uniform [0, 1)); no randomness is used after
            construction, none at all with ``start="data"``. None draws fresh entropy
            (not reproducible).
        kernel: ``"numba"`` (the default): each input in one compiled call
            (:mod:`memory.kernel`; numba is imported by the first such memory);
            ``"numpy"``: the reference, in numpy calls. The same memories (see the
            module's docstring); the memory file does not depend on it.

    Learned attributes (copies, compacted to the z live nodes, indices 0..z-1):
        weights_: float32 [z, dim] reference vectors, in input units.
        provenance_: float32 [z, S] provenance, rows non-negative summing to 1.
        errors_: float64 [z] accumulated squared-distance errors.
        edges_: int64 [E, 2] node index pairs (i < j), lexicographically sorted.
        edge_ages_: int64 [E] edge ages, in learning steps.
        n_nodes_: z.  n_inputs_: inputs given to partial_fit (skipped ones included).
        n_skipped_: inputs skipped by the frame skipping.
    """

    #: The model's name in the registry (:mod:`memory.registry`), and its parameters' class.
    model = "gng"
    params_type = GNGParams
    _utility = None  # GNG-U's utilities (memory.gngu); the GNG keeps none

    def __init__(
        self,
        dim: int,
        sources: Sequence[str],
        params: GNGParams = GNGParams(),
        random_state: int | np.random.Generator | np.random.SeedSequence | None = None,
        kernel: str = DEFAULT_KERNEL,
    ) -> None:
        self.dim = dim
        # Kept as a tuple: the column order of provenance must not change under us.
        self.sources = tuple(sources) if not isinstance(sources, str) else (sources,)
        self.params = params
        self.random_state = random_state
        self._set_kernel(kernel)
        self._allocate()
        self._seed_start_nodes(as_generator(random_state))

    # ------------------------------------------------------------------ set-up

    def _set_kernel(self, kernel: str) -> None:
        if kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {', '.join(map(repr, KERNELS))}, got {kernel!r}")
        self.kernel = kernel
        self._compiled = kernel == "numba"
        if self._compiled:
            _kernel()

    def _allocate(self) -> None:
        """Check the hyper-parameters and allocate the (empty) state."""
        self.dim, self.sources = checked_sources(self.dim, self.sources)
        dim, sources, params = self.dim, self.sources, self.params
        if not isinstance(params, GNGParams):
            raise ValueError(f"params must be a GNGParams, got {type(params).__name__}")

        n, s = params.max_nodes, len(sources)
        self._n_sources = s
        # Row k = [reference vector of slot k | provenance of slot k].
        # Rows padded to whole 64-byte cache lines and 64-byte aligned: the GEMV and
        # the row updates run some 20% faster than on rows of dim + S floats.
        width = -(-(dim + s) // _ROW_ALIGN_FLOATS) * _ROW_ALIGN_FLOATS
        self._rows = _aligned_zeros((n, width))
        self._w = self._rows[:, :dim]  # views: BLAS handles the row stride
        self._p = self._rows[:, dim:dim + s]
        # Every other piece of state lives in one float64 and one int64 array (views
        # below), so that the compiled step (memory.kernel) takes it in a few arguments.
        self._fstate = np.zeros(_k.F_HEADER + 2 * n)
        self._fstate[:_k.F_RANK_BOUND + 1] = (params.eps_b, params.eps_n, 1.0 - params.error_decay,
                                               params.skip_distance, params.alpha,
                                               2.0 * float32_rank_bound(width))
        # Half squared norms |w|^2 / 2 of the weights, float64; +inf: a free slot never wins.
        self._half_sq = self._fstate[_k.F_HEADER:_k.F_HEADER + n]
        self._half_sq[:] = np.inf
        self._err = self._fstate[_k.F_HEADER + n:]  # -inf: a free slot never has the largest error
        self._err[:] = -np.inf
        self._istate = np.zeros(_k.I_HEADER + 2 * n + n * n, dtype=np.int64)
        self._istate[_k.I_PREV] = -1  # the previous input's winner, for frame skipping
        self._istate[_k.I_DIM:_k.I_SKIP + 1] = (dim, params.max_edge_age, params.insert_every,
                                                 n, int(params.skip_same_winner))
        self._live = self._istate[_k.I_HEADER:_k.I_HEADER + n]  # 1: a live node's slot
        self._wins = self._istate[_k.I_HEADER + n:_k.I_HEADER + 2 * n]  # wins, for the denormal guard
        # The graph: edge ages between slots, -1 where there is no edge (symmetric).
        self._ages = self._istate[_k.I_HEADER + 2 * n:].reshape(n, n)
        self._ages[:] = -1
        self._slots_cache: np.ndarray | None = None
        self._clusters_cache = None
        self._ready = False  # two nodes or more: the step can run (not so with start="data")

        # Per-input buffers, reused so that a step allocates (almost) nothing:
        # [x | q | 0 padding], [x | 0] (the compiled GEMV's input) and a difference.
        self._buf = _aligned_zeros((3, width))
        self._xq = self._buf[0]
        self._x = self._xq[:dim]
        self._q = self._xq[dim:dim + s]
        self._x0 = self._buf[1]
        self._diff = self._buf[2]
        self._diff_w = self._diff[:dim]
        self._diff_n = _aligned_zeros((width,))  # for the neighbours (numpy kernel)
        self._q_last: Any = None  # the provenance last copied into _q
        self._dots = np.zeros(n, dtype=np.float32)
        self._rank = np.zeros(n, dtype=np.float64)
        self._x_shape = (dim,)
        # What partial_fit reads on every input, fetched with one attribute lookup.
        # (The hyper-parameters cannot change after construction: max_nodes sized the
        # storage.)
        self._buffers = (self._xq, self._x, self._x.dot, self._q, self._rows, self._w,
                         self._dots, self._rank, self._half_sq, self._err, self._diff,
                         self._diff_w, self._diff_n, self._ages, self._wins)
        self._rates = (params.eps_b, params.eps_n, params.max_edge_age, params.insert_every,
                       params.max_nodes, 1.0 - params.error_decay, params.skip_same_winner,
                       params.skip_distance)
        self._one_hot = {name: np.eye(s, dtype=np.float32)[i] for i, name in enumerate(sources)}

    # Counters, kept in the int64 state array (memory.layout: where the compiled step reads them).
    n_inputs_ = _StateInt(_k.I_INPUTS, "Inputs given to partial_fit (skipped ones included).")
    n_skipped_ = _StateInt(_k.I_SKIPPED, "Inputs skipped by the frame skipping.")
    _n_steps = _StateInt(_k.I_STEPS, "Learning steps (inputs not skipped): Algorithm 1 iterations.")
    _prev_winner = _StateInt(_k.I_PREV, "Slot of the previous input's winner, -1: none.")
    _n_live = _StateInt(_k.I_LIVE_COUNT, "Live nodes.")

    def _neighbours(self, slot: int) -> list[int]:
        """Slots joined to ``slot`` by an edge, ascending."""
        return np.flatnonzero(self._ages[slot] >= 0).tolist()

    def _free_slot(self) -> int:
        """The lowest free slot (there is one: the caller checked the node count)."""
        return int(np.argmin(self._live))

    def _seed_start_nodes(self, rng: np.random.Generator) -> None:
        # Algorithm 1, first line: "Set two nodes containing random values, age edge = 0,
        # error = 0"; provenance all on "noise". start="data": the first two inputs will
        # be the start nodes (partial_fit), nothing is drawn.
        if self.params.start == START_DATA:
            return
        start = rng.random((2, self.dim), dtype=np.float32)
        noise = self._one_hot[NOISE_SOURCE]
        a = self._new_slot(start[0], noise, 0.0)
        b = self._new_slot(start[1], noise, 0.0)
        self._ages[a, b] = self._ages[b, a] = 0

    def _new_slot(self, weights: np.ndarray, provenance: np.ndarray, error: float) -> int:
        slot = self._free_slot()
        self._w[slot] = weights
        self._p[slot] = provenance
        w = self._w[slot]
        self._half_sq[slot] = 0.5 * float(w.dot(w))
        self._wins[slot] = 0
        self._err[slot] = error
        self._live[slot] = 1
        self._n_live += 1
        self._ready = self._n_live >= 2
        self._slots_cache = None
        return slot

    def _remove_slot(self, slot: int) -> None:
        """Free an isolated node's slot (its row is left as is; it can never win)."""
        self._live[slot] = 0
        self._half_sq[slot] = np.inf
        self._err[slot] = -np.inf
        self._ages[slot, :] = -1
        self._ages[:, slot] = -1
        self._n_live -= 1
        self._slots_cache = None
        if self._prev_winner == slot:
            self._prev_winner = -1

    # ------------------------------------------------------------------ learning

    def _provenance_vector(self, provenance: Any) -> np.ndarray | list[float]:
        """Check a provenance argument; a one-hot vector for a source name."""
        if isinstance(provenance, str):
            try:
                return self._one_hot[provenance]
            except KeyError:
                raise ValueError(
                    f"unknown source {provenance!r}; sources are {self.sources}"
                ) from None
        return checked_provenance(provenance, self.sources)  # exactly on the simplex, up to float32

    def partial_fit(self, x: np.ndarray, provenance: Any) -> "GrowingNeuralGas":
        """Learn one input: one iteration of Algorithm 1.

        Args:
            x: (dim,) input vector, any real dtype (e.g. a grey frame of FRAME_SHAPE
                flattened, float in [0, 1]); converted to float32.
            provenance: (S,) non-negative weights summing to 1 (within 1e-4) in the
                order of ``sources``, or a source name (all mass on that source).

        Returns:
            self.

        Raises:
            ValueError: x of another shape than (dim,) or with NaN/inf; provenance of
                the wrong length, negative, not summing to 1, or an unknown name.
        """
        if type(provenance) is str and provenance in self._one_hot:
            q = self._one_hot[provenance]  # the common case, a camera frame: no checks
        elif type(provenance) is tuple:  # immutable: checked once for every memory it is given to
            entry = _CHECKED.get(id(provenance))
            if entry is None or entry[0] is not provenance or entry[1] != self._n_sources:
                if len(_CHECKED) >= _CHECKED_MAX:
                    _CHECKED.clear()
                q = np.array(self._provenance_vector(provenance), dtype=np.float32)
                q.flags.writeable = False
                _CHECKED[id(provenance)] = (provenance, self._n_sources, q)  # holds it: its id stays its own
            else:
                q = entry[2]
        else:
            q = self._provenance_vector(provenance)
        x_arr = x if type(x) is np.ndarray else np.asarray(x)
        if x_arr.shape != self._x_shape:
            raise ValueError(f"x has shape {x_arr.shape}, expected ({self.dim},)")
        if x_arr.dtype.kind not in "biuf":
            raise ValueError(f"x must be real numbers, got dtype {x_arr.dtype}")
        if self._compiled and self._ready:  # one compiled call: memory.kernel.fit_step
            # The step is compiled for writable contiguous native float32 (anything else
            # would compile another specialisation): other inputs are copied.
            if x_arr.dtype is not _FLOAT32 or x_arr.strides != _STRIDE or not x_arr.flags.writeable:
                with np.errstate(over="ignore", invalid="ignore"):  # inf is refused by the step
                    x_arr = np.array(x_arr, dtype=np.float32)
            if q is not self._q_last:
                self._q[:] = q
                self._q_last = q
            flags = _fit_step(x_arr, self._rows, self._buf, self._fstate, self._istate)
            if flags > _k.SKIPPED:
                self._after_compiled_step(flags)
            return self
        fit_step(self, x_arr, q)  # the numpy step: memory.numpy_step
        return self

    def _after_compiled_step(self, flags: int) -> None:
        """What the compiled step leaves to Python: its refusal of x, the slot cache, and
        the periodic work that uses numpy's reductions (as the numpy kernel does it)."""
        if flags & _k.BAD_INPUT:
            raise ValueError("x contains NaN or inf (or values too large for float32)")
        if flags & _k.TOPOLOGY:
            self._slots_cache = None
        if flags & _k.RENORMALISE:
            self._renormalise_provenance()
            if flags & _k.FLUSH_ALL:
                for slot in self._slots().tolist():
                    flush_row(self._rows[slot])

    def _place_start_node(self) -> "GrowingNeuralGas":
        """start="data": the input in the buffers becomes a start node, joined to the
        first one by an edge of age 0 (Fritzke's start from two inputs). It counts as an
        input and a learning step (so insertion every lambda inputs keeps its schedule)
        and does nothing else: no winner, so no previous winner for frame skipping."""
        slot = self._new_slot(self._x, self._q, 0.0)
        for other in self._slots().tolist():
            if other != slot:
                self._ages[slot, other] = self._ages[other, slot] = 0
        self.n_inputs_ += 1
        self._n_steps += 1
        return self

    def _insert_node(self) -> tuple[int, int, int] | None:
        """Algorithm 1's insertion (:func:`memory.numpy_step.insert_node`); (u, v, r), or
        None when u has no neighbour."""
        done = insert_node(self._rows, self._fstate, self._istate)
        if done is not None:
            self._slots_cache = None
        return done

    def _renormalise_provenance(self) -> None:
        slots = self._slots()
        block = self._p[slots].astype(np.float64)
        block /= block.sum(axis=1, keepdims=True)
        self._p[slots] = block

    # ------------------------------------------------------------------ reading

    def _slots(self) -> np.ndarray:
        """Slots of the live nodes, ascending: node index i lives in slot _slots()[i]."""
        if self._slots_cache is None:
            self._slots_cache = np.flatnonzero(self._live)
        return self._slots_cache

    @property
    def n_nodes_(self) -> int:
        """Number of nodes z."""
        return self._n_live

    @property
    def weights_(self) -> np.ndarray:
        """float32 [z, dim] reference vectors (a copy)."""
        return self._w[self._slots()]

    @property
    def provenance_(self) -> np.ndarray:
        """float32 [z, S] provenance of each node over ``sources`` (a copy)."""
        return self._p[self._slots()]

    @property
    def errors_(self) -> np.ndarray:
        """float64 [z] accumulated error of each node, in squared input units (a copy)."""
        return self._err[self._slots()]

    def _edge_list(self) -> tuple[np.ndarray, np.ndarray]:
        slots = self._slots()
        sub = self._ages[np.ix_(slots, slots)]
        i, j = np.nonzero(np.triu(sub >= 0, 1))  # row by row: lexicographic (i, j), i < j
        return (np.stack([i, j], axis=1).astype(np.int64).reshape(-1, 2),
                sub[i, j].astype(np.int64))

    @property
    def edges_(self) -> np.ndarray:
        """int64 [E, 2] edges as node index pairs (i < j), sorted."""
        return self._edge_list()[0]

    @property
    def edge_ages_(self) -> np.ndarray:
        """int64 [E] age of each edge of ``edges_``, in learning steps."""
        return self._edge_list()[1]

    def dominant_source(self) -> np.ndarray:
        """int64 [z] index into ``sources`` of each node's largest provenance component.

        A node "originates from" that source (DESIGN.md); ties go to the first source.
        """
        return np.argmax(self.provenance_, axis=1).astype(np.int64)

    def clusters(self) -> list[np.ndarray]:
        """The connected components of the graph: int64 arrays of node indices.

        Each array is sorted; the list is ordered by smallest node index. Walked on the
        slot adjacency directly (compiled with ``kernel="numba"``) and cached until the
        next input, since the team asks for clusters and then a keyframe of one of them
        at every broadcast.
        """
        if self._clusters_cache is not None and self._clusters_cache[0] == self.n_inputs_:
            return self._clusters_cache[1]
        if self._compiled and self._n_live:
            order, bounds = _kernel().components(self._ages, self._slots())
            bounds = bounds.tolist()
            components = [order[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
            self._clusters_cache = (self.n_inputs_, components)
            return components
        adjacency = {slot: self._neighbours(slot) for slot in self._slots().tolist()}
        slots = self._slots().tolist()
        index = {slot: i for i, slot in enumerate(slots)}
        seen: set[int] = set()
        components = []
        for start in slots:  # ascending: components come out ordered by smallest index
            if start in seen:
                continue
            seen.add(start)
            stack, members = [start], []
            while stack:
                slot = stack.pop()
                members.append(index[slot])
                for other in adjacency[slot]:
                    if other not in seen:
                        seen.add(other)
                        stack.append(other)
            members.sort()
            components.append(np.array(members, dtype=np.int64))
        self._clusters_cache = (self.n_inputs_, components)
        return components

    def keyframe(self, c: int) -> tuple[np.ndarray, np.ndarray]:
        """Keyframe of cluster ``c`` (an index into :meth:`clusters`).

        Returns:
            (vector, provenance): float32 (dim,) mean of the cluster's reference
            vectors, and float32 (S,) mean of their provenance (on the simplex).
        """
        clusters = self.clusters()
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)):
            raise TypeError(f"cluster index must be an int, got {c!r}")
        if not -len(clusters) <= c < len(clusters):
            raise IndexError(f"cluster {c} does not exist: the memory has {len(clusters)}")
        slots = self._slots()[clusters[c]]
        if self._compiled:  # the same sums, row after row in slot order, compiled
            kernel = _kernel()
            vector = kernel.row_mean_f32(self._rows, slots, 0, self.dim)
            prov = kernel.row_mean(self._rows, slots, self.dim, self.dim + self._n_sources)
        else:
            vector = self._w[slots].mean(axis=0, dtype=np.float64).astype(np.float32)
            prov = self._p[slots].mean(axis=0, dtype=np.float64)
        prov /= prov.sum()
        return vector, prov.astype(np.float32)

    def winner(self, x: np.ndarray) -> tuple[int, np.ndarray]:
        """The node the next ``partial_fit(x)`` would move most (s1), and its provenance.

        The same search as partial_fit (one GEMV with the cached norms, ties to the lowest
        slot), without learning: for tools that watch what each input does. Returns the
        node index (as in ``weights_``) and a copy of its float32 provenance row. For the
        nearest node and its exact distance use :meth:`match`.

        Raises:
            ValueError: fewer than 2 nodes (``start="data"`` before its second input):
                the next input becomes a start node, no node wins it.
        """
        if self._n_live < 2:
            raise ValueError(f"the memory has {self._n_live} node(s): with start='data' the "
                             f"next input becomes a start node, no node wins it")
        if self._compiled:  # the compiled step's own GEMV
            x32 = np.ascontiguousarray(x, dtype=np.float32)
            if x32.shape != self._x_shape:
                raise ValueError(f"x has shape {x32.shape}, expected ({self.dim},)")
            slot = int(_kernel().winner_slot(x32, self._rows, self._buf, self._fstate))
            return int(np.searchsorted(self._slots(), slot)), self._p[slot].copy()
        (_, xv, x_dot, _, _, w_all, dots, rank, half_sq, *_rest) = self._buffers
        xv[...] = np.asarray(x, dtype=np.float32)
        np.matmul(w_all, xv, dots)
        np.subtract(half_sq, dots, rank)
        slot, _ = winners_exact(xv, w_all, rank, half_sq, self._slots(), 0.5 * float(x_dot(xv)),
                                self._fstate[_k.F_RANK_BOUND], 1)
        return int(np.searchsorted(self._slots(), slot)), self._p[slot].copy()

    def match(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nearest node of each row of X, and its squared Euclidean distance.

        Reads the memory only (no learning, no state changed). :func:`memory.nearest.nearest`:
        the rows go through one matrix product with the node vectors per block of rows
        (blocks only bound the temporaries for a large X), in float64,
        ``|x|^2 - 2 w.x + |w|^2`` ranked on ``|w|^2 - 2 w.x``, and wherever another
        node's rank is within the proven error bound of the best one, the candidates are
        ranked again by the float64 difference form: the index is exact whatever the
        data's offset (exact ties to the lowest index, as :meth:`winner`). The returned
        distance is the fast form's (clipped at 0) where its proven error is below a
        millionth of it, as on frames in [0, 1], the difference form's elsewhere.

        Args:
            X: (n, dim) inputs of any real dtype (n may be 0), or one (dim,) input
                (then n = 1).

        Returns:
            (index, sq_distance): int64 (n,) node indices in the numbering of
            ``weights_`` (0..z-1 in slot order, as :meth:`dominant_source`), and
            float64 (n,) squared distances ``|x - w|^2 >= 0``, in squared input units.

        Raises:
            ValueError: X not 2-D (or 1-D of length dim), a second dimension other than
                dim, not real numbers, NaN or inf (the message names the first such
                row), or a memory without nodes (``start="data"`` before any input).
        """
        X = checked_queries(X, self.dim)
        if self._n_live == 0:
            raise ValueError("the memory has no node yet (start='data' before its first input)")
        return nearest(X, self._w[self._slots()].astype(np.float64))

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Index of the nearest node of each row of X: ``match(X)[0]``.

        Args:
            X: (n, dim) or (dim,) inputs.

        Returns:
            int64 (n,) node indices (n = 1 for a single vector).
        """
        return self.match(X)[0]

    def quantization_error(self, X: np.ndarray) -> float:
        """Root mean square difference between the inputs and their nearest nodes.

        ``sqrt(mean_i d_i / dim)`` with ``d_i = |x_i - w_best(i)|^2`` from :meth:`match`:
        the root of the mean squared difference per component, over all rows and all
        components together (not the mean of per-row errors). In input units: for grey
        frames in [0, 1] an RMS pixel error in [0, 1].

        Args:
            X: (n, dim) inputs with n >= 1, or one (dim,) input.

        Raises:
            ValueError: as :meth:`match`, or X has no rows.
        """
        _, sq_distance = self.match(X)
        if len(sq_distance) == 0:
            raise ValueError("X has no rows: the quantization error of nothing is undefined")
        return math.sqrt(float(sq_distance.mean()) / self.dim)

    def __repr__(self) -> str:
        kernel = "" if self.kernel == DEFAULT_KERNEL else f", kernel={self.kernel!r}"
        return (f"GrowingNeuralGas(dim={self.dim}, sources={self.sources}, "
                f"params={self.params!r}, random_state={self.random_state!r}{kernel})")

    # ------------------------------------------------------------------ files

    def save(self, path: str | os.PathLike, own: str = "") -> None:
        """Write the memory file (see :mod:`memory.memfile`), atomically.

        Args:
            path: file to write, used as given (conventionally ``robot<i>_memory.npz``).
            own: the owning robot's source name, "" for a blind robot or none.

        Raises:
            ValueError: a bad ``own``, or fewer than 2 nodes (``start="data"`` before
                its second input): a memory file holds at least 2 nodes.
        """
        write_npz(path, self.file_arrays(own))  # atomic; equal memories give equal bytes

    def file_arrays(self, own: str = "") -> dict:
        """The memory file's arrays (:meth:`save` writes them). The paper's GNG's file has
        no ``model`` array (a file without one is a GNG's, as every file written before
        other models existed); a subclass adds its name and state (:meth:`_extra_arrays`)."""
        if self._n_live < 2:
            raise ValueError(f"a memory with {self._n_live} node(s) cannot be saved: a memory "
                             f"file holds at least 2 (start='data': after the second input)")
        checked_own(own, self.sources)
        slots = self._slots()
        edges, ages = self._edge_list()
        index = np.full(self.params.max_nodes, -1, dtype=np.int64)
        index[slots] = np.arange(len(slots))
        prev = int(index[self._prev_winner]) if self._prev_winner >= 0 else -1
        arrays = {
            "format_version": np.array(MEMORY_FORMAT_VERSION, dtype=np.int64),
            "weights": self._w[slots],
            "provenance": self._p[slots],
            "sources": np.array(self.sources, dtype=np.str_),
            "edges": edges,
            "edge_ages": ages,
            "errors": self._err[slots],
            "own": np.array(own, dtype=np.str_),
            "params": np.array(json.dumps(self.params.to_dict()), dtype=np.str_),
            "state_slots": slots.astype(np.int64),
            "state_sq_norms": 2.0 * self._half_sq[slots],  # exact: a power of two
            "state_wins": np.array(self._wins, dtype=np.int64)[slots],
            "state_counters": np.array([self.n_inputs_, self.n_skipped_, self._n_steps],
                                       dtype=np.int64),
            "state_prev_winner": np.array(prev, dtype=np.int64),
        }
        return {**arrays, **self._extra_arrays(slots)}

    def _extra_arrays(self, slots: np.ndarray) -> dict:
        """A subclass's own arrays for the memory file (the GNG has none)."""
        return {}

    def _restore(self, arrays: dict, slots: np.ndarray) -> None:
        """A subclass's own state from a memory file's arrays (the GNG has none)."""

    def nbytes_held(self) -> int:
        """Bytes of the memory's state: the rows (vectors and provenance), the float64
        norms and errors and the int64 counters, flags and edge ages (max_nodes^2)."""
        return int(self._rows.nbytes + self._fstate.nbytes + self._istate.nbytes)

    def spec(self) -> MemorySpec:
        """The model's name and parameters (:class:`memory.MemorySpec`)."""
        return MemorySpec(self.model, self.params)

    @classmethod
    def load(cls, path: str | os.PathLike, dim: int | None = None,
             kernel: str = DEFAULT_KERNEL) -> "GrowingNeuralGas":
        """Read a memory file written by :meth:`save`.

        Args:
            path: the memory file.
            dim: if given, the dimension the memory must have (e.g. the pixel count of
                :data:`FRAME_SHAPE`).
            kernel: the learning step of the loaded memory (see the constructor); the
                file does not depend on it.

        Returns:
            a GrowingNeuralGas that holds the same arrays and continues learning exactly
            as the saved one would (its ``random_state`` is None: nothing random is left
            to draw). The file's ``own`` is read by :func:`load_memory_arrays`.

        Raises:
            FileNotFoundError: no such file.
            memory.MemoryFileError (a ValueError): not a memory file, another format
                version or dimension, or corrupt contents (NaN or inf, wrong shapes or
                dtypes, provenance off the simplex, inconsistent edges or state): every
                check of :func:`load_memory_arrays`. Nothing is built before all pass.
        """
        arrays = load_memory_arrays(path, dim=dim)  # checks everything used below
        if arrays["model"] != cls.model:
            raise MemoryFileError(f"{os.fspath(path)}: a {arrays['model']} memory, not a {cls.model}'s: load it "
                                  f"with memory.load_memory")
        return cls.from_file_arrays(arrays, kernel=kernel)

    @classmethod
    def from_file_arrays(cls, arrays: dict, params: GNGParams | None = None,
                         kernel: str = DEFAULT_KERNEL) -> "GrowingNeuralGas":
        """The memory that the checked arrays of a memory file hold (:meth:`load`;
        :func:`memory.load_memory`). ``params``: its parameters, if already read."""
        if params is None:
            params = cls.params_type.from_dict(arrays["params"])  # {}: the defaults
        weights, sources = arrays["weights"], arrays["sources"]
        z = len(weights)

        self = cls.__new__(cls)
        self.dim, self.sources, self.params, self.random_state = (
            weights.shape[1], sources, params, None)
        self._set_kernel(kernel)
        self._allocate()
        slots = arrays.get("state_slots", np.arange(z, dtype=np.int64))
        sq_norms = arrays.get("state_sq_norms")
        if sq_norms is None:
            w64 = weights.astype(np.float64)
            sq_norms = np.einsum("ij,ij->i", w64, w64)
        wins = arrays.get("state_wins", np.zeros(z, dtype=np.int64))
        self._w[slots] = weights
        self._p[slots] = arrays["provenance"]
        self._half_sq[slots] = 0.5 * sq_norms
        for slot, count in zip(slots.tolist(), wins.tolist()):
            self._wins[slot] = int(count)
        self._err[slots] = arrays["errors"]
        self._live[slots] = 1
        self._n_live = z
        self._ready = z >= 2
        edges = arrays["edges"].reshape(-1, 2)
        a, b = slots[edges[:, 0]], slots[edges[:, 1]]
        self._ages[a, b] = arrays["edge_ages"]
        self._ages[b, a] = arrays["edge_ages"]
        if "state_counters" in arrays:
            self.n_inputs_, self.n_skipped_, self._n_steps = arrays["state_counters"].tolist()
        if "state_prev_winner" in arrays:
            prev = int(arrays["state_prev_winner"])
            self._prev_winner = int(slots[prev]) if prev >= 0 else -1
        self._restore(arrays, slots)
        return self
