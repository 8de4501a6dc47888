"""matforge: single-image material capture (SVBRDF recovery and synthesis from one flash photo)."""

import os as _os

from matforge._version import __version__

# OpenMP threads that spin while waiting at a barrier burn the CPU that a descheduled peer needs, so on a
# shared machine torch slowed several-fold and its CPU time tripled; sleeping waiters cost next to nothing
# on a quiet one (see matforge.threads and benchmarks/bench_threads.py). libgomp reads this once, when
# torch loads it, so it takes effect when matforge is imported first (the command line always is); a
# value the user set is kept.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


#: The Python API (:mod:`matforge.api`), imported on first use so that ``import matforge`` stays light.
_API = ("capture", "render", "export", "scan", "simulate_photo")


def __getattr__(name: str):
    if name in ("render", "export"):  # packages that are also the API functions (matforge._callable)
        import importlib

        return importlib.import_module(f"matforge.{name}")
    if name in _API:
        from matforge import api

        return getattr(api, name)
    if name == "MaterialMaps":
        from matforge.materials.maps import MaterialMaps

        return MaterialMaps
    raise AttributeError(f"module 'matforge' has no attribute {name!r}")


__all__ = ["__version__", "MaterialMaps", *_API]
