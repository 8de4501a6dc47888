"""Benchmark: ``--scale 8`` through the real expansion path — a 1024² photo to 8192² maps with the
``fast`` preset's residual generator (heuristic base on the first pass, each later pass correcting the
previous maps), peak RSS and wall time. Target: peak RSS ≤ 6 GB.

The generator is untrained (zero-initialised output layers, as training starts; the cost does not
depend on the weights). The photo is a simulated flash photo of a procedural material.

    /usr/bin/time -v .venv/bin/python benchmarks/bench_expand_8k.py            # 1024² → 8192²
"""

from __future__ import annotations

import argparse
import resource
import time

import torch
from rich.progress import Progress

from matforge.simulation.photo import flash_photo, to_linear
from matforge.materials.procedural import preset
from matforge.methods.egsr2020.config import FAST
from matforge.methods.egsr2020.infer import expand
from matforge.methods.egsr2020.networks import Generator, init_weights


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024, help="photo side")
    parser.add_argument("--scale", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    settings = FAST.render_settings()
    true = preset("red_bricks", args.size, seed=0)
    photo = to_linear(flash_photo(true, settings, curve="srgb", bits=8, seed=0)[0], "srgb")
    generator = Generator(FAST.network)
    init_weights(generator, torch.Generator().manual_seed(0))
    generator.zero_output_layers()
    generator.requires_grad_(False).eval()
    start = time.perf_counter()
    with Progress() as bar:
        maps = expand(generator, photo, args.scale, settings, progress=bar)
    seconds = time.perf_counter() - start
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    print(f"{args.size}² → {maps.shape[1]}x{maps.shape[2]} maps (scale {args.scale}, width {FAST.network.width}, "
          f"base {FAST.network.base}): {seconds:.1f} s, peak RSS {peak_gb:.2f} GB")


if __name__ == "__main__":
    main()
