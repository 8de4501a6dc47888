"""How many CPU threads torch uses, and how they wait, on a machine that others share.

Two things went wrong with torch's defaults on a shared machine (``benchmarks/bench_threads.py``,
numbers in ``benchmarks/README.md``):

- OpenMP threads *spin* at every operation's barrier while a descheduled peer finishes; beside other
  busy processes that burns the CPU the peer needs: with torch's defaults the demo capture ran 3.6x
  slower than quiet beside one busy process per CPU, and two captures at once 3.5x each, both with 1.9x
  the CPU time. matforge sets ``OMP_WAIT_POLICY=PASSIVE`` (in ``matforge/__init__.py``, before torch
  loads libgomp; a value the user set is kept), so waiting threads sleep: 2.0x and 1.8x, CPU time
  within 4% of the quiet run's.
- Small work gains nothing from more threads: the GAN's ``fast`` preset (1/8-width networks on 64²
  inputs) captured the demo in 41 s on one thread and 47 s on two, quiet. Large work (the stationary
  fit's FFTs, the paper preset's full-width networks) nearly halves its time with two.

So :class:`ThreadPolicy` gives large work one thread per usable CPU and small work one thread. Usable
CPUs are this process's affinity mask, capped by a cgroup CPU quota (a container's limit).
``--threads N``, ``MATFORGE_THREADS``, ``OMP_NUM_THREADS`` and ``MKL_NUM_THREADS`` fix the count instead
(in that order). Inter-op parallelism is one thread: matforge runs one graph at a time.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import torch

#: Environment variables that fix the thread count, in order of precedence.
ENV_VARS = ("MATFORGE_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

CGROUP_CPU_MAX = Path("/sys/fs/cgroup/cpu.max")


def _cgroup_cpus(path: Path = CGROUP_CPU_MAX) -> int | None:
    """CPUs a cgroup v2 quota allows (``"200000 100000"`` = 2), or None when there is no quota."""
    try:
        quota, period = path.read_text().split()[:2]
    except (OSError, ValueError):
        return None
    if quota == "max":
        return None
    try:
        return max(1, math.ceil(int(quota) / int(period)))
    except (ValueError, ZeroDivisionError):
        return None


def usable_cpus() -> int:
    """CPUs this process may run on: its affinity mask, capped by a cgroup CPU quota."""
    try:
        n = max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        n = max(1, os.cpu_count() or 1)
    quota = _cgroup_cpus()
    return min(n, quota) if quota is not None else n


def fixed_threads(requested: int | None = None) -> tuple[int, str] | None:
    """``(threads, source)`` when the user fixed the count (``--threads`` or an environment variable), else None."""
    if requested is not None:
        return max(1, int(requested)), "--threads"
    for name in ENV_VARS:
        value = os.environ.get(name, "").strip()
        if value:
            try:
                return max(1, int(value.split(",")[0])), name
            except ValueError:
                continue
    return None


def policy_threads(small_work: bool, usable: int | None = None) -> int:
    """The policy's thread count (see the module docstring)."""
    return 1 if small_work else (usable_cpus() if usable is None else usable)


class ThreadPolicy:
    """Sets torch's thread pools for one run and gives the old count back on :meth:`close`.

    Args:
        requested: ``--threads`` (fixes the count; so do the variables of :data:`ENV_VARS`).
        small_work: the run's operations are small (see the module docstring).
    """

    def __init__(self, requested: int | None = None, small_work: bool = False):
        self.usable = usable_cpus()
        self.small_work = small_work
        self.fixed = fixed_threads(requested)
        self._original = torch.get_num_threads()
        try:
            torch.set_num_interop_threads(1)
        except RuntimeError:
            pass  # already fixed once in this process (torch allows it only before parallel work)
        self.threads = self.fixed[0] if self.fixed is not None else policy_threads(small_work, self.usable)
        if self.threads != self._original:
            torch.set_num_threads(self.threads)

    @property
    def source(self) -> str:
        if self.fixed is not None:
            return self.fixed[1]
        return "one thread for small work" if self.small_work else "one thread per usable CPU"

    def close(self) -> None:
        """Give torch back the thread count it had before (library callers keep their own setting)."""
        if torch.get_num_threads() != self._original:
            torch.set_num_threads(self._original)

    def record(self) -> dict:
        """What the policy chose, for the manifest."""
        return {"threads": self.threads, "source": self.source, "usable_cpus": self.usable,
                "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY")}
