"""Probe: does the default capture's relief depend on where its fit starts, and how flat are its normals?

For every case of a suite, the stationary fit (200 steps) from the heuristic at each starting relief of
``--reliefs`` (the default starts at 0.5): novel-light render RMSE (sRGB) beside the heuristic's, the fitted
relief gain, and the mean tilt of the normals (degrees from the surface normal) beside the ground truth's.
``--demo`` also prints the mean tilt of the bundled demo photo's default capture and heuristic maps.

    .venv/bin/python benchmarks/probe_stationary_relief.py --reliefs 0.5,1.0          # ~4 min, 2 threads
    .venv/bin/python benchmarks/probe_stationary_relief.py --reliefs 0.5 --demo --limit 1
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import torch

from matforge.eval.metrics import render_errors
from matforge.eval.suites import load_suite
from matforge.io.images import read_photo_tensor
from matforge.io.prepare import prepare_photo
from matforge.methods.heuristic import heuristic_maps
from matforge.methods.stationary import StationaryConfig, stationary_maps
from matforge.render.flash import PAPER

DEMO = Path(__file__).resolve().parents[1] / "examples" / "leather_flash.png"


def tilt(normal: torch.Tensor) -> float:
    return float(torch.rad2deg(torch.acos(normal[:, 2].clamp(-1, 1))).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suite", default="procedural")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reliefs", default="0.5,1.0")
    ap.add_argument("--limit", type=int, default=None, help="only the first N cases")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--demo", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    reliefs = [float(r) for r in args.reliefs.split(",")]
    cases = load_suite(args.suite, size=256, seed=args.seed)[: args.limit]
    res = {r: [] for r in reliefs}
    heur = []
    for case in cases:
        h = heuristic_maps(case.photo, settings=case.settings)
        heur.append(render_errors(h, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"])
        line = f"{case.name:24s} heuristic {heur[-1]:.4f} (tilt {tilt(h.normal):4.1f}°, truth {tilt(case.maps.normal):4.1f}°)"
        for r in reliefs:
            m = stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(relief=r))
            res[r].append(render_errors(m, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"])
            line += f" | start {r:g}: {res[r][-1]:.4f}, gain {m.extra['relief_gain']:.2f}, tilt {tilt(m.normal):4.1f}°"
        print(line, flush=True)
    mean_h = statistics.mean(heur)
    for r in reliefs:
        m = statistics.mean(res[r])
        wins = sum(a < b for a, b in zip(res[r], heur))
        print(f"start relief {r:g}: mean {m:.4f} ({(m / mean_h - 1) * 100:+.1f}% vs heuristic {mean_h:.4f}), "
              f"lower on {wins}/{len(heur)}")
    if args.demo:
        photo, _ = read_photo_tensor(DEMO)
        prepared, record = prepare_photo(photo, working_size=512, allow_upscale=False, edge_highlight="centre")
        settings = PAPER.replace(fov_deg=record["fov_deg"])
        print(f"demo photo: mean normal tilt of the heuristic {tilt(heuristic_maps(prepared, settings=settings).normal):.1f}°,"
              f" of the default capture {tilt(stationary_maps(prepared, settings=settings).normal):.1f}°")


if __name__ == "__main__":
    main()
