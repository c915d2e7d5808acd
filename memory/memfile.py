"""The memory file: one robot's GNG memory as an ``.npz`` archive (DESIGN.md, "File formats").

Arrays (all loaded with ``allow_pickle=False``):

=================  ===================  ===============================================
key                dtype, shape         meaning
=================  ===================  ===============================================
format_version     int64, ()            :data:`MEMORY_FORMAT_VERSION`
weights            float32, [z, dim]    node reference vectors (4800 = 80x60 grey)
provenance         float32, [z, S]      node provenance, rows on the simplex
sources            unicode, [S]         source names, in the column order of provenance
edges              int64, [E, 2]        node index pairs (i < j), sorted
edge_ages          int64, [E]           age of each edge, in learning steps
errors             float64, [z]         accumulated error of each node (squared distance)
own                unicode, ()          the owning robot's source, "" for a blind robot
params             unicode, ()          JSON of :class:`memory.GNGParams`
state_slots        int64, [z]           internal: storage slot of each node
state_sq_norms     float64, [z]         internal: cached squared norms of the weights
state_counters     int64, [3]           internal: inputs seen, inputs skipped, steps
state_prev_winner  int64, ()            internal: winner of the previous input, -1 none
state_wins         int64, [z]           internal: wins per node (denormal guard)
=================  ===================  ===============================================

The ``state_*`` arrays make save-then-load continue learning exactly as the saved
memory would have; a file without them (written by another tool) still loads, with the
counters at zero. No random numbers are drawn after construction, so no generator state
is stored.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from typing import Any

import numpy as np

__all__ = ["MEMORY_FORMAT_VERSION", "load_memory_arrays", "write_npz_atomic"]

#: Version of the memory file layout written by :meth:`GrowingNeuralGas.save`.
MEMORY_FORMAT_VERSION = 1

_REQUIRED = ("format_version", "weights", "provenance", "sources", "edges", "edge_ages",
             "errors", "own")
_STATE = ("state_slots", "state_sq_norms", "state_counters", "state_prev_winner",
          "state_wins")


def write_npz_atomic(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` to ``path`` as an uncompressed npz, atomically.

    The archive is written to a temporary file in the same directory and renamed over
    ``path`` (``os.replace``), so a reader never sees half a file. ``path`` is used as
    given (numpy's habit of appending ``.npz`` does not apply).
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=directory)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _scalar_str(value: np.ndarray, key: str, path: str) -> str:
    if value.ndim != 0 or value.dtype.kind != "U":
        raise ValueError(f"{path}: '{key}' must be a 0-d unicode string, got "
                         f"{value.dtype} of shape {value.shape}")
    return str(value[()])


def _scalar_int(value: np.ndarray, key: str, path: str) -> int:
    if value.ndim != 0 or value.dtype.kind not in "iu":
        raise ValueError(f"{path}: '{key}' must be a 0-d integer, got "
                         f"{value.dtype} of shape {value.shape}")
    return int(value[()])


def load_memory_arrays(path: str | os.PathLike, dim: int | None = None) -> dict[str, Any]:
    """Read and check a memory file, without building a GrowingNeuralGas.

    Args:
        path: a memory file written by :meth:`GrowingNeuralGas.save`.
        dim: if given, the input dimension the weights must have (4800 for 80x60).

    Returns:
        dict with ``weights`` float32 [z, dim], ``provenance`` float32 [z, S],
        ``sources`` tuple of S str, ``edges`` int64 [E, 2], ``edge_ages`` int64 [E],
        ``errors`` float64 [z], ``own`` str, ``format_version`` int, ``params`` dict
        (empty if the file has none), and the ``state_*`` arrays when present.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not an npz archive, a missing array, another format version,
            another dimension than ``dim``, or inconsistent shapes.
    """
    path = os.fspath(path)
    try:
        archive = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path} is not a memory file (not a readable npz archive: {exc})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ValueError(f"{path} is not a memory file (a single .npy array, not an npz archive)")
    with archive:
        missing = [k for k in _REQUIRED if k not in archive.files]
        if missing:
            raise ValueError(f"{path} is not a memory file (missing arrays: {', '.join(missing)})")
        try:
            raw = {k: archive[k] for k in archive.files if k in _REQUIRED + _STATE + ("params",)}
        except ValueError as exc:  # e.g. an object array, refused without pickle
            raise ValueError(f"{path} is not a memory file ({exc})") from None

    version = _scalar_int(raw["format_version"], "format_version", path)
    if version != MEMORY_FORMAT_VERSION:
        raise ValueError(f"{path}: memory file format version {version}, this code reads "
                         f"version {MEMORY_FORMAT_VERSION}")

    weights = raw["weights"]
    if weights.ndim != 2 or weights.dtype.kind != "f":
        raise ValueError(f"{path}: 'weights' must be a float [z, dim] array, got "
                         f"{weights.dtype} of shape {weights.shape}")
    z, file_dim = weights.shape
    if dim is not None and file_dim != dim:
        raise ValueError(f"{path}: memory has dimension {file_dim}, expected {dim}")
    if not np.all(np.isfinite(weights)):
        raise ValueError(f"{path}: 'weights' contains NaN or inf")

    sources = raw["sources"]
    if sources.ndim != 1 or sources.dtype.kind != "U":
        raise ValueError(f"{path}: 'sources' must be a 1-d unicode array, got "
                         f"{sources.dtype} of shape {sources.shape}")
    sources_t = tuple(str(s) for s in sources)
    if len(set(sources_t)) != len(sources_t):
        raise ValueError(f"{path}: 'sources' has duplicate names: {sources_t}")

    provenance = raw["provenance"]
    if provenance.shape != (z, len(sources_t)) or provenance.dtype.kind != "f":
        raise ValueError(f"{path}: 'provenance' must be float [{z}, {len(sources_t)}], got "
                         f"{provenance.dtype} of shape {provenance.shape}")

    edges = raw["edges"]
    if edges.size == 0:
        edges = edges.reshape(0, 2)
    if edges.ndim != 2 or edges.shape[1] != 2 or edges.dtype.kind not in "iu":
        raise ValueError(f"{path}: 'edges' must be an integer [E, 2] array, got "
                         f"{edges.dtype} of shape {edges.shape}")
    if edges.size and (edges.min() < 0 or edges.max() >= z):
        raise ValueError(f"{path}: 'edges' refers to nodes outside 0..{z - 1}")
    if np.any(edges[:, 0] == edges[:, 1]):
        raise ValueError(f"{path}: 'edges' has a self-loop")
    edge_ages = raw["edge_ages"]
    if edge_ages.shape != (len(edges),) or edge_ages.dtype.kind not in "iu":
        raise ValueError(f"{path}: 'edge_ages' must be an integer [{len(edges)}] array, got "
                         f"{edge_ages.dtype} of shape {edge_ages.shape}")
    errors = raw["errors"]
    if errors.shape != (z,) or errors.dtype.kind != "f":
        raise ValueError(f"{path}: 'errors' must be a float [{z}] array, got "
                         f"{errors.dtype} of shape {errors.shape}")

    out: dict[str, Any] = {
        "format_version": version,
        "weights": weights.astype(np.float32, copy=False),
        "provenance": provenance.astype(np.float32, copy=False),
        "sources": sources_t,
        "edges": edges.astype(np.int64, copy=False),
        "edge_ages": edge_ages.astype(np.int64, copy=False),
        "errors": errors.astype(np.float64, copy=False),
        "own": _scalar_str(raw["own"], "own", path),
        "params": {},
    }
    if "params" in raw:
        text = _scalar_str(raw["params"], "params", path)
        try:
            out["params"] = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: 'params' is not valid JSON ({exc})") from None
        if not isinstance(out["params"], dict):
            raise ValueError(f"{path}: 'params' must be a JSON object")
    for key in _STATE:
        if key in raw:
            out[key] = raw[key]
    return out
