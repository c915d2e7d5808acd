"""GNG with utility (``gng-u``): Fritzke's answer to non-stationary input.

The paper names non-stationary input as future work; the standard answer is Fritzke's
GNG-U (B. Fritzke, "A self-organizing network that can follow non-stationary
distributions", ICANN 1997). Each node i keeps, beside its error, a **utility** U_i: how
much the error would grow if i were gone. Every learning step of Algorithm 1, unchanged
otherwise (:class:`memory.GrowingNeuralGas`, its numpy reference step in
:mod:`memory.numpy_step`), also does:

1. with the error of s1: ``U_s1 += |x - w_s2|^2 - |x - w_s1|^2`` (before any node moves;
   s2 would win x without s1);
2. on insertion of r between u and v: ``U_r = (U_u + U_v) / 2`` (as the error is
   interpolated; Fritzke's DemoGNG does the same);
3. with the errors' decay: ``U_i *= 1 - error_decay`` for every node (the same beta);
4. last: the node i of smallest utility (ties: the lowest slot) is removed, with its
   edges and any neighbour left without an edge, when ``E_max > utility_k * U_i``
   (``E_max / U_i > k``: Fritzke's rule, k = 3 by default, DemoGNG's), E_max the largest
   error of the memory, as long as at least 2 nodes remain. A start node gets U = 0: one
   that never wins is removed once a third node exists.

The step runs in numpy (the reference kernel, ``kernel="numpy"``): the compiled step is
the paper's GNG's, and utility is a few numpy operations more. Everything else (the
memory file with its ``state_utility``, clusters, keyframes, exact matching) is the GNG's.
"""

from __future__ import annotations

import numpy as np

from .gng import GrowingNeuralGas
from .params import GNGUParams

__all__ = ["GrowingNeuralGasU"]


class GrowingNeuralGasU(GrowingNeuralGas):
    """GNG with utility (see the module docstring). Arguments as :class:`GrowingNeuralGas`
    with ``params`` a :class:`memory.GNGUParams`; ``kernel`` must be ``"numpy"``.

    Learned state beyond the GNG's: ``utility_`` float64 [z], each node's utility, in
    squared input units."""

    model = "gng-u"
    params_type = GNGUParams

    def __init__(self, dim, sources, params: GNGUParams = GNGUParams(), random_state=None, kernel: str = "numpy"):
        if not isinstance(params, GNGUParams):
            raise ValueError(f"params must be a GNGUParams, got {type(params).__name__}")
        super().__init__(dim, sources, params, random_state, kernel=kernel)

    def _set_kernel(self, kernel: str) -> None:
        if kernel not in ("numpy", "numba"):
            raise ValueError(f"kernel must be 'numpy', got {kernel!r}")
        # GNG-U always runs the numpy step (the compiled one has no utility); a loader's
        # default "numba" is taken as the model's only step.
        self.kernel = "numpy"
        self._compiled = False

    def _allocate(self) -> None:
        super()._allocate()
        self._utility = np.full(self.params.max_nodes, np.inf)  # +inf: a free slot is never the least useful

    # ------------------------------------------------------------------ the utility rule

    def _new_slot(self, weights, provenance, error) -> int:
        slot = super()._new_slot(weights, provenance, error)
        self._utility[slot] = 0.0
        return slot

    def _remove_slot(self, slot: int) -> None:
        super()._remove_slot(slot)
        self._utility[slot] = np.inf

    def _utility_of_winner(self, s1: int, s2: int, d1: float) -> None:
        diff = np.subtract(self._x, self._w[s2], dtype=np.float32)
        self._utility[s1] += float(diff.dot(diff)) - d1

    def _insert_node(self):
        done = super()._insert_node()
        if done is not None:
            u, v, r = done
            self._utility[r] = 0.5 * (self._utility[u] + self._utility[v])
        return done

    def _utility_step(self, keep: float) -> None:
        util = self._utility
        np.multiply(util, keep, util)  # free slots stay at +inf
        if self._n_live <= 2:
            return
        i = int(util.argmin())  # ties: the lowest slot
        e_max = float(self._err.max())
        if not e_max > self.params.utility_k * util[i]:
            return
        neighbours = self._neighbours(i)
        lonely = [j for j in neighbours if int((self._ages[j] >= 0).sum()) == 1]  # i is their only edge
        if self._n_live - 1 - len(lonely) < 2:
            return
        self._remove_slot(i)
        for j in lonely:
            self._remove_slot(j)

    @property
    def utility_(self) -> np.ndarray:
        """float64 [z] each node's utility (a copy)."""
        return self._utility[self._slots()].copy()

    # ------------------------------------------------------------------ files

    def _extra_arrays(self, slots: np.ndarray) -> dict:
        return {"model": np.array(self.model, dtype=np.str_), "state_utility": self._utility[slots].copy()}

    def _restore(self, arrays: dict, slots: np.ndarray) -> None:
        u = np.asarray(arrays.get("state_utility", np.zeros(0)))
        if u.shape != (len(slots),) or u.dtype.kind != "f" or not np.all(np.isfinite(u)):
            raise ValueError(f"'state_utility' must be {len(slots)} finite utilities, got {u.dtype} of shape "
                             f"{list(u.shape)}")
        self._utility[slots] = u

    def nbytes_held(self) -> int:
        return super().nbytes_held() + int(self._utility.nbytes)
