"""matforge: single-image material capture (SVBRDF recovery and synthesis from one flash photo)."""

import os as _os

__version__ = "0.1.0"

# OpenMP threads that spin while waiting at a barrier burn the CPU that a descheduled peer needs, so on a
# shared machine torch slowed several-fold and its CPU time tripled; sleeping waiters cost next to nothing
# on a quiet one (see matforge.threads and benchmarks/bench_threads.py). libgomp reads this once, when
# torch loads it, so it takes effect when matforge is imported first (the command line always is); a
# value the user set is kept.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
