"""A package's public names, imported when first used (PEP 562).

``sim``, ``team`` and ``team.experiments`` export their public names from their ``__init__``
but import a module only when one of its names is first asked for: ``python -m team`` loads
the package before the command line sets its signal handlers (a Ctrl-C in that window must
still be one line), a sweep's worker that needs one module does not pay for dask,
matplotlib and scipy nor for the footage importer and the MCAP export, and a robot's process
not for the importer. ``memory`` imports its own at once.
"""

import importlib


def lazy_exports(package: str, names: dict):
    """``__getattr__`` and ``__dir__`` for a package exporting ``names`` (public name ->
    the submodule, relative to ``package``, that defines it)."""

    def __getattr__(name):
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        return value

    def __dir__():
        return sorted(names)

    return __getattr__, __dir__
