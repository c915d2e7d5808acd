"""Headless OpenGL selection, done before anything imports mujoco.

MuJoCo picks its GL backend from ``MUJOCO_GL`` at import time, and with the system
libraries missing even ``import mujoco`` fails with an obscure loader error. So the
backend is checked here first and a missing library is reported with the command that
installs it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

from common.errors import InputError

# Debian packages that provide each backend (see the README's set-up).
REQUIRED = {
    "egl": (("EGL", "libEGL.so.1"), ("OpenGL", "libOpenGL.so.0")),
    "osmesa": (("OSMesa", "libOSMesa.so.8"),),
}
PACKAGES = {
    "egl": "libegl1 libgl1-mesa-dri libopengl0",
    "osmesa": "libosmesa6",
}


class GLUnavailable(InputError):
    """The GL libraries of the chosen backend are not installed (or the backend is unknown)."""


def _loadable(name: str, soname: str) -> bool:
    if ctypes.util.find_library(name) is None:
        return False
    try:
        ctypes.CDLL(soname)
    except OSError:
        return False
    return True


def missing_libraries(backend: str) -> list[str]:
    return [soname for name, soname in REQUIRED[backend] if not _loadable(name, soname)]


def setup_gl(backend: str | None = None) -> str:
    """Select the headless backend (default ``egl``, or ``$MUJOCO_GL``) before mujoco loads.

    Raises GLUnavailable with the install command when its libraries are missing.
    """
    backend = (backend or os.environ.get("MUJOCO_GL") or "egl").lower()
    if backend not in REQUIRED:
        raise GLUnavailable(f"unknown GL backend {backend!r} (--gl or $MUJOCO_GL): use egl or osmesa")
    if "mujoco" in sys.modules and os.environ.get("MUJOCO_GL", "").lower() != backend:
        raise GLUnavailable(f"mujoco was imported before the GL backend {backend!r} was selected")
    missing = missing_libraries(backend)
    if missing:
        raise GLUnavailable(
            f"headless rendering ({backend}) needs {', '.join(missing)}: install with "
            f"'sudo apt-get install --no-install-recommends {PACKAGES[backend]}' (or run 'make setup')"
        )
    os.environ["MUJOCO_GL"] = backend
    if backend == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    else:
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    return backend


def renderer_string() -> str:
    """The GL_RENDERER of the current context (call with a context current)."""
    try:
        from OpenGL import GL

        value = GL.glGetString(GL.GL_RENDERER)
        return value.decode() if value else "unknown"
    except Exception as exc:  # the string is informative only, never fatal
        return f"unknown ({type(exc).__name__})"
