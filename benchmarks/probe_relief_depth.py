"""Probe: how much would the right relief depth give the default capture?

For every case of a suite, the default capture (200 steps) started from its base with the relief (the
learned height and the heuristic's beside it) multiplied by each of a set of depths; the gains stay frozen
at those values, as in the default. Prints the novel-light render RMSE (sRGB) of each depth, the best
depth per case and the mean of the per-case best (an oracle: it reads the truth), and writes
``benchmarks/results/relief_depth_{suite}[_seed{N}].json``. A method that reads the depth from the photo
can gain at most the difference between the oracle and depth 1.

    .venv/bin/python benchmarks/probe_relief_depth.py --suite supertuxkart          # ~15 min, 1 thread
    .venv/bin/python benchmarks/probe_relief_depth.py --suite procedural --seed 2
"""

from __future__ import annotations

import dataclasses
import json
import statistics
from pathlib import Path

import torch

from matforge.eval.bench import machine_info
from matforge.eval.metrics import novel_light_rmse
from matforge.eval.suites import load_suite
from matforge.methods.stationary import StationaryConfig, learned_base, stationary_maps

from _suite_args import suite_parser  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent

#: Multipliers on the base's relief, in half-octaves.
DEPTHS = (0.5, 0.71, 1.0, 1.41, 2.0, 2.83)


def deepened(base, depth: float):
    """The learned base with both of its heights (the learned one and the heuristic's) times ``depth``."""
    extra = {**base.extra, "height_scale": base.extra["height_scale"] * depth,
             "heuristic_height": base.extra["heuristic_height"] * depth}
    return dataclasses.replace(base, extra=extra)


def main() -> None:
    ap = suite_parser(__doc__)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    kwargs = {"size": args.size} | ({"seed": args.seed} if args.suite == "procedural" else {})
    rows = []
    print(f"{'case':26s} " + " ".join(f"x{d:<7}" for d in DEPTHS) + "  best")
    for case in load_suite(args.suite, **kwargs):
        base = learned_base(case.photo, case.settings)
        rmse = {}
        for d in DEPTHS:
            maps = stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(), base=deepened(base, d))
            rmse[str(d)] = novel_light_rmse(maps, case.settings, case.maps, case.settings)
        best = min(rmse, key=rmse.get)
        rows.append({"case": case.name, "rmse": rmse, "best_depth": float(best)})
        print(f"{case.name:26s} " + " ".join(f"{rmse[str(d)]:.4f}  " for d in DEPTHS) + f"x{best}", flush=True)
    mean = {str(d): statistics.mean(r["rmse"][str(d)] for r in rows) for d in DEPTHS}
    oracle = statistics.mean(min(r["rmse"].values()) for r in rows)
    print(f"{'mean':26s} " + " ".join(f"{mean[str(d)]:.4f}  " for d in DEPTHS) + f"oracle {oracle:.4f}")
    name = f"relief_depth_{args.suite}" + (f"_seed{args.seed}" if args.seed else "") + ".json"
    out = HERE / "results" / name
    out.write_text(json.dumps({"command": "benchmarks/probe_relief_depth.py " + " ".join(
        f"--{k} {v}" for k, v in vars(args).items()), "machine": machine_info(), "depths": list(DEPTHS),
        "mean": mean, "oracle": oracle, "cases": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
