"""The compiled uint8 -> float32 frame conversion of :func:`sim.simulation.to_float`
(imported by its first call: numba's import takes a few tenths of a second)."""

import numpy as np

from common.jit import njit


@njit(cache=True, nogil=True)
def unit_scale(grey, out):  # pragma: no cover - compiled
    """out[i] = float32(grey[i]) / float32(255), both 1-D and of one length."""
    scale = np.float32(255.0)
    for i in range(grey.shape[0]):
        out[i] = np.float32(grey[i]) / scale
