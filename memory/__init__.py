"""The memory: models that learn vectors with provenance, behind one protocol (DESIGN.md).

Knows nothing of robots or MuJoCo. :class:`Memory` is what a robot and the team need of a
memory; the models (:mod:`memory.registry`): the paper's :class:`GrowingNeuralGas` (the
default), :class:`GrowingNeuralGasU`, :class:`FrameBudget`, :class:`KCenterCoreset` and
:class:`SplitMemory`, chosen by a spec ``NAME[:key=value,...]`` (:func:`parse_memory_spec`,
:func:`make_memory`) and read back from a memory file whatever their model
(:func:`load_memory`). ``draw_memory`` (matplotlib) is imported on first use, so that
learning does not pay for matplotlib's import.
"""

from .frames import FrameBudget
from .gng import FRAME_SHAPE, NOISE_SOURCE, GrowingNeuralGas, connected_components
from .gngu import GrowingNeuralGasU
from .kcenter import KCenterCoreset
from .memfile import MEMORY_FORMAT_VERSION, MemoryFileError, load_memory_arrays
from .nearest import QueryVectors
from .params import MODEL_PARAMS, FramesParams, GNGParams, GNGUParams, KCenterParams, SplitParams
from .protocol import Memory, MemorySpec, MemorySpecError
from .registry import (DEFAULT_SPEC, MEMORY_MODELS, check_budget, load_memory, make_memory, memory_bytes,
                       parse_memory_spec, with_budget)
from .split import SplitMemory

__all__ = [
    "DEFAULT_SPEC",
    "FRAME_SHAPE",
    "FrameBudget",
    "FramesParams",
    "GNGParams",
    "GNGUParams",
    "GrowingNeuralGas",
    "GrowingNeuralGasU",
    "KCenterCoreset",
    "KCenterParams",
    "MEMORY_FORMAT_VERSION",
    "MEMORY_MODELS",
    "MODEL_PARAMS",
    "Memory",
    "MemoryFileError",
    "MemorySpec",
    "MemorySpecError",
    "QueryVectors",
    "NOISE_SOURCE",
    "SplitMemory",
    "SplitParams",
    "check_budget",
    "connected_components",
    "draw_memory",
    "load_memory",
    "load_memory_arrays",
    "make_memory",
    "memory_bytes",
    "parse_memory_spec",
    "with_budget",
]


def __getattr__(name):
    if name == "draw_memory":
        from .figures import draw_memory

        return draw_memory
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
