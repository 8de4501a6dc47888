"""matforge.threads: the thread policy (fixed counts win, small work steps down on a busy machine, waiters sleep)."""

import os
import subprocess
import sys

import pytest
import torch

from matforge import threads
from matforge.threads import ThreadPolicy, fixed_threads


@pytest.fixture(autouse=True)
def keep_torch_threads(monkeypatch):
    for name in threads.ENV_VARS:
        monkeypatch.delenv(name, raising=False)
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


def test_fixed_counts_take_precedence_in_order(monkeypatch):
    """--threads beats MATFORGE_THREADS, which beats OMP_NUM_THREADS; none of them: the policy decides."""
    assert fixed_threads(None) is None
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert fixed_threads(None) == (3, "OMP_NUM_THREADS")
    monkeypatch.setenv("MATFORGE_THREADS", "2")
    assert fixed_threads(None) == (2, "MATFORGE_THREADS")
    assert fixed_threads(5) == (5, "--threads")


def test_policy_large_work_takes_every_usable_cpu_small_work_one(monkeypatch):
    """Large work: one thread per usable CPU; small work: one; a fixed count wins; close() restores torch's count."""
    monkeypatch.setattr(threads, "usable_cpus", lambda: 2)
    before = torch.get_num_threads()
    policy = ThreadPolicy(small_work=False)
    assert torch.get_num_threads() == 2 and policy.record()["source"] == "one thread per usable CPU"
    policy.close()
    assert torch.get_num_threads() == before
    policy = ThreadPolicy(small_work=True)
    assert torch.get_num_threads() == 1 and policy.threads == 1
    policy.close()
    policy = ThreadPolicy(requested=2, small_work=True)
    assert torch.get_num_threads() == 2 and policy.source == "--threads"
    policy.close()


def test_cgroup_quota_caps_the_usable_cpus(tmp_path):
    """A container's cpu.max quota of 1.5 CPUs allows 2 threads; "max" means no quota."""
    f = tmp_path / "cpu.max"
    f.write_text("150000 100000\n")
    assert threads._cgroup_cpus(f) == 2
    f.write_text("max 100000\n")
    assert threads._cgroup_cpus(f) is None
    assert threads._cgroup_cpus(tmp_path / "missing") is None


def test_importing_matforge_makes_openmp_waiters_sleep_unless_the_user_chose():
    code = "import os, matforge; print(os.environ['OMP_WAIT_POLICY'])"
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.strip() == "PASSIVE"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**env, "OMP_WAIT_POLICY": "ACTIVE"}, check=True).stdout
    assert out.strip() == "ACTIVE"
