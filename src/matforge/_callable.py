"""Packages that are also the API function of the same name (``matforge.render(maps)``, ``matforge.export(...)``).

``matforge.render`` and ``matforge.export`` are packages, and the documented API calls them as functions.
Once a package is imported, it *is* the attribute of ``matforge`` with its name, so a function of that
name could not be reached there; making the package object callable (its class swapped for a
:class:`types.ModuleType` subclass with ``__call__``) gives both, whichever was imported first. The
function is the package's own, so nothing here points up the layers.
"""

from __future__ import annotations

import sys
import types
from typing import Callable


def make_callable(module_name: str, function: Callable) -> None:
    """Calling the module ``module_name`` calls ``function``."""

    class _CallableModule(types.ModuleType):
        def __call__(self, *args, **kwargs):
            return function(*args, **kwargs)

    _CallableModule.__call__.__doc__ = function.__doc__
    sys.modules[module_name].__class__ = _CallableModule
