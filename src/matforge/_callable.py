"""Packages that are also the API function of the same name (``matforge.render(maps)``, ``matforge.export(...)``).

``matforge.render`` and ``matforge.export`` are packages, and the documented API calls them as functions.
Once a package is imported, it *is* the attribute of ``matforge`` with its name, so a function of that
name could not be reached there; making the package object callable (its class swapped for a
:class:`types.ModuleType` subclass with ``__call__``) gives both, whichever was imported first.
"""

from __future__ import annotations

import sys
import types


def make_callable(module_name: str, function_name: str) -> None:
    """Calling the module ``module_name`` calls :mod:`matforge.api`'s ``function_name``."""

    class _CallableModule(types.ModuleType):
        def __call__(self, *args, **kwargs):
            from matforge import api

            return getattr(api, function_name)(*args, **kwargs)

    sys.modules[module_name].__class__ = _CallableModule
