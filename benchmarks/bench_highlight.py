"""Benchmark: how far from the true flash centre ``find_highlight`` puts the highlight.

Simulated flash photos (:func:`matforge.simulation.photo.flash_photo`, 8-bit sRGB with noise) of
every procedural family (:data:`matforge.materials.procedural.FAMILIES`) at seeds 0-5, under the
paper's flash (cosine only: a weak falloff) and the physical one (inverse square), at 512 px; the
flash is above the image centre. Prints the cases more than 20 px off and the mean and largest
distance (px).

    .venv/bin/python benchmarks/bench_highlight.py        # about a minute
"""

from __future__ import annotations

import argparse
import math
import statistics

import torch

from matforge.io.prepare import find_highlight
from matforge.simulation.photo import flash_photo, to_linear
from matforge.materials.procedural import FAMILIES, generate
from matforge.render.flash import PAPER, PHYSICAL


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--seeds", type=int, default=6)
    args = ap.parse_args()
    distances = []
    for family in FAMILIES:
        for seed in range(args.seeds):
            maps = generate(family, args.size, seed)
            for name, settings in (("paper", PAPER), ("physical", PHYSICAL)):
                photo = to_linear(flash_photo(maps, settings, seed=seed)[0])
                row, col = find_highlight(photo)
                d = math.hypot(row - args.size / 2, col - args.size / 2)
                distances.append(d)
                if d > 20:
                    print(f"{family:8s} seed {seed} {name:8s} found ({row}, {col}), {d:.0f} px off")
    print(f"mean {statistics.mean(distances):.1f} px, largest {max(distances):.0f} px, "
          f"{sum(d > 20 for d in distances)} of {len(distances)} more than 20 px off ({args.size} px photos)")


if __name__ == "__main__":
    torch.set_num_threads(1)
    main()
