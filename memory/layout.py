"""Where the GNG memory keeps its state, shared by :mod:`memory.gng`, the numpy step
(:mod:`memory.numpy_step`) and the compiled step (:mod:`memory.kernel`), which is imported
only when a memory with ``kernel="numba"`` is made (numba's import takes a few tenths of a
second)."""

import numpy as np

# Layout of the int64 state array (istate): a header, then live flags, wins, edge ages.
I_INPUTS, I_SKIPPED, I_STEPS, I_PREV, I_LIVE_COUNT = 0, 1, 2, 3, 4
I_DIM, I_MAX_AGE, I_INSERT_EVERY, I_MAX_NODES, I_SKIP = 5, 6, 7, 8, 9
I_HEADER = 16
# Layout of the float64 state array (fstate): a header, then half squared norms, errors.
F_EPS_B, F_EPS_N, F_KEEP_ERROR, F_SKIP_DISTANCE, F_ALPHA, F_RANK_BOUND = 0, 1, 2, 3, 4, 5
F_HEADER = 8

#: Flags returned by fit_step.
SKIPPED, TOPOLOGY, RENORMALISE, FLUSH_ALL, BAD_INPUT = 1, 2, 4, 8, 16

# The periodic work of both steps (why: memory.numpy_step, "Denormal guard").
RENORMALISE_EVERY = 32     # provenance rows renormalised every this many learning steps
FLUSH_EVERY_WINS = 8       # the winner's row flushed every this many of its wins
FLUSH_ALL_EVERY = 1024     # every live row flushed every this many learning steps
FLUSH_BELOW = np.float32(1e-20)  # values below this in magnitude flushed to 0
