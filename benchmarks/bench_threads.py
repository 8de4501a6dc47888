"""Does a capture hold up on a busy machine? The demo capture quiet, beside CPU burners, and two at once.

Each condition runs ``matforge capture examples/leather_flash.png --size 512`` (the README's demo) in a
subprocess and records its wall time and CPU time (the child's own rusage). Every condition runs twice:
with matforge's thread policy (:mod:`matforge.threads`: sleeping OpenMP waiters, threads by the work's
size) and with torch's defaults (one thread per CPU, libgomp's own wait policy: ``MATFORGE_THREADS=<CPUs>``
and an empty ``OMP_WAIT_POLICY``, which libgomp ignores), so the table shows what the policy adds.

- ``quiet``: nothing else running.
- ``burners``: beside one single-threaded busy loop per CPU, started by this script.
- ``two at once``: two captures started together (the figures are the slower one's).

Ratios are against the quiet run of the same policy; the issue's targets are ≤ 2.2x wall beside the
burners and for two at once, and CPU time ≤ 1.3x the quiet run's.

    .venv/bin/python benchmarks/bench_threads.py [--iterations N] [--out benchmarks/results/threads.txt]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from matforge.threads import usable_cpus  # noqa: E402

BURNER = "while True: pass"


def _capture(out: Path, iterations: int | None, env: dict) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "matforge", "capture", str(REPO / "examples" / "leather_flash.png"), "-o", str(out),
           "--size", "512", "--force", "--formats", "png"]
    if iterations is not None:
        cmd += ["--iterations", str(iterations)]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _wait(procs: list[subprocess.Popen], t0: float) -> list[tuple[float, float]]:
    """``(wall s, CPU s)`` of each process, in order."""
    done: dict[int, tuple[float, float]] = {}
    while len(done) < len(procs):
        pid, status, usage = os.wait4(-1, 0)
        if any(p.pid == pid for p in procs):
            if os.waitstatus_to_exitcode(status) != 0:
                proc = next(p for p in procs if p.pid == pid)
                raise SystemExit(f"capture failed: {proc.stderr.read().decode()[-2000:]}")
            done[pid] = (time.perf_counter() - t0, usage.ru_utime + usage.ru_stime)
    for p in procs:
        p.returncode = 0  # reaped above
    return [done[p.pid] for p in procs]


def run(condition: str, policy: str, iterations: int | None, tmp: Path) -> tuple[float, float]:
    env = dict(os.environ)
    for name in ("MATFORGE_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.pop(name, None)
    env.pop("OMP_WAIT_POLICY", None)
    if policy == "torch default":
        env["MATFORGE_THREADS"] = str(usable_cpus())
        env["OMP_WAIT_POLICY"] = ""  # present, so matforge keeps it; empty, so libgomp uses its default
    burners = []
    if condition == "burners":
        burners = [subprocess.Popen([sys.executable, "-c", BURNER]) for _ in range(usable_cpus())]
        time.sleep(1.0)
    try:
        t0 = time.perf_counter()
        n = 2 if condition == "two at once" else 1
        procs = [_capture(tmp / f"{condition}-{policy}-{i}".replace(" ", "_"), iterations, env) for i in range(n)]
        results = _wait(procs, t0)
    finally:
        for b in burners:
            b.kill()
            b.wait()
    return max(r[0] for r in results), max(r[1] for r in results)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--iterations", type=int, default=None, help="stationary steps (default: the capture's own)")
    ap.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for policy in ("matforge policy", "torch default"):
            quiet = None
            for condition in ("quiet", "burners", "two at once"):
                wall, cpu = run(condition, policy, args.iterations, Path(tmp))
                if condition == "quiet":
                    quiet = (wall, cpu)
                rows.append((policy, condition, wall, cpu, wall / quiet[0], cpu / quiet[1]))
                print(f"{policy:16s} {condition:12s} wall {wall:7.1f} s  CPU {cpu:7.1f} s  "
                      f"wall/quiet {wall / quiet[0]:.2f}  CPU/quiet {cpu / quiet[1]:.2f}", flush=True)
    lines = [f"# bench_threads: demo capture (examples/leather_flash.png --size 512), {usable_cpus()} usable CPUs, "
             f"{time.strftime('%Y-%m-%d')}",
             "| threads | condition | wall s | CPU s | wall / quiet | CPU / quiet |", "|---|---|---|---|---|---|"]
    lines += [f"| {p} | {c} | {w:.1f} | {u:.1f} | {rw:.2f} | {ru:.2f} |" for p, c, w, u, rw, ru in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
