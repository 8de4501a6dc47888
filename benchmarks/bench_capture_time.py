"""Benchmark: wall time of the default capture (`matforge capture PHOTO -o OUT`) of a 1024² photo.

Makes a procedural flash photo (`matforge example`, leather, 1024 px), then, in the same run, captures
it with the default options and with `--method heuristic` (the default's base, no optimisation)
through :func:`matforge.pipeline.capture`, and prints both wall times and the default's stage timings.
The figures are only comparable within one run.

    .venv/bin/python benchmarks/bench_capture_time.py            # 2 torch threads (the default)
    .venv/bin/python benchmarks/bench_capture_time.py --size 512
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from matforge.io.images import write_png
from matforge.simulation.photo import flash_photo
from matforge.materials.procedural import generate
from matforge.pipeline import CaptureOptions, capture
from matforge.render.flash import PAPER


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--family", default="leather")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        photo = Path(tmp) / "photo.png"
        encoded, _ = flash_photo(generate(args.family, args.size, 0), PAPER, seed=0)
        write_png(photo, encoded.astype("float32") / 255.0, bits=8)
        t = time.perf_counter()
        base = capture(photo, Path(tmp) / "heuristic", CaptureOptions(method="heuristic", progress=False,
                                                                      working_size=args.size))
        base_wall = time.perf_counter() - t
        t = time.perf_counter()
        summary = capture(photo, Path(tmp) / "out", CaptureOptions(progress=False, working_size=args.size))
        wall = time.perf_counter() - t
    print(f"default capture of a {args.size}² {args.family} photo, {torch.get_num_threads()} torch threads: "
          f"{wall:.1f} s wall, {summary['size'][1]}x{summary['size'][0]} maps; same run, --method heuristic: "
          f"{base_wall:.1f} s ({base['size'][1]}x{base['size'][0]} maps)")
    for stage, seconds in summary["timings"].items():
        print(f"  {stage:16s} {seconds:7.1f} s")


if __name__ == "__main__":
    main()
