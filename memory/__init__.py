"""The memory: a Growing Neural Gas that learns vectors with provenance (DESIGN.md).

Knows nothing of robots or MuJoCo. ``draw_memory`` (matplotlib) is imported on first
use, so that learning does not pay for matplotlib's import.
"""

from .gng import FRAME_SHAPE, NOISE_SOURCE, GrowingNeuralGas, connected_components
from .memfile import MEMORY_FORMAT_VERSION, MemoryFileError, load_memory_arrays
from .params import GNGParams

__all__ = [
    "FRAME_SHAPE",
    "GNGParams",
    "GrowingNeuralGas",
    "MEMORY_FORMAT_VERSION",
    "MemoryFileError",
    "NOISE_SOURCE",
    "connected_components",
    "draw_memory",
    "load_memory_arrays",
]


def __getattr__(name):
    if name == "draw_memory":
        from .figures import draw_memory

        return draw_memory
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
