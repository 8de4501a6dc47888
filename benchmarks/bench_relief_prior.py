"""Benchmark: how much relief should a single-photo estimate commit to? (the ``fast`` preset's base relief)

The heuristic method's height is the photo's high-passed luminance ("dark is deep") and its normals
have a fixed relief. Whether dark really is deep, and by how much, differs between materials (light
mortar is deep, dark wood grain is not) and one photo taken under a flash near the camera does not
tell: the shading that tilted facets get from the flash's slightly varying direction is about a
hundred times weaker, in energy, than the albedo texture it hides in (see ``benchmarks/README.md``).
Under that uncertainty the error of a renderer's image under new lights is lowest for a relief
smaller than the heuristic's own: a wrong-signed relief costs twice what no relief costs.

This script measures the novel-light render error (sRGB RMSE, and LPIPS-AlexNet when its weights are
fetched) of the heuristic's maps with their relief scaled by a factor (``heuristic_maps(relief=g)``;
the diffuse keeps compensating the tilt's diffuse shading, so the input view changes little) on:

- ``procedural`` seed 0: the 12 materials the ``fast`` preset was tuned on;
- ``procedural`` seed 1: the same generators, other random materials and photo noise;
- ``supertuxkart`` and ``glmark2``: photo-based texture sets from Debian packages (fetched and cached
  at run time), never used for tuning.

It prints one table per suite and the count of cases where each g beats g = 1, and writes
``benchmarks/results/relief_prior.json``.

    .venv/bin/python benchmarks/bench_relief_prior.py                 # about 6 minutes on one thread
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import torch

from matforge.eval.bench import load_cases, machine_info, weights_available
from matforge.eval.metrics import render_errors
from matforge.eval.suites import SuiteUnavailable, procedural
from matforge.methods.heuristic import heuristic_maps

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "relief_prior.json"
GAINS = (0.0, 0.25, 0.5, 0.75, 1.0)


def suites(size: int) -> dict[str, list]:
    out = {"procedural-seed0": procedural(12, size, seed=0), "procedural-seed1": procedural(12, size, seed=1)}
    for name in ("supertuxkart", "glmark2"):
        try:
            out[name] = load_cases(name, size, None)
        except SuiteUnavailable as e:
            print(f"{name}: skipped ({e})", file=sys.stderr)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path, default=RESULTS)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    lpips_net = "alex" if weights_available("alex") else None
    records = []
    for suite, cases in suites(args.size).items():
        print(f"\n## {suite} ({len(cases)} cases, {args.size} px)\n")
        print("| case | " + " | ".join(f"g={g:g}" for g in GAINS) + " |")
        print("|---|" + "---|" * len(GAINS))
        for case in cases:
            row = {}
            for g in GAINS:
                maps = heuristic_maps(case.photo, settings=case.settings, relief=g)
                err = render_errors(maps, case.maps, case.settings, lpips_net=lpips_net)
                row[g] = err
                records.append({"suite": suite, "case": case.name, "relief": g,
                                "rmse_srgb": err["mean/rmse_srgb"], "lpips": err.get("mean/lpips")})
            print(f"| {case.name} | " + " | ".join(f"{row[g]['mean/rmse_srgb']:.4f}" for g in GAINS) + " |", flush=True)
    summary = {}
    print("\n| suite | " + " | ".join(f"g={g:g} RMSE (LPIPS) wins vs 1" for g in GAINS) + " |")
    print("|---|" + "---|" * len(GAINS))
    for suite in dict.fromkeys(r["suite"] for r in records):
        rs = [r for r in records if r["suite"] == suite]
        ref = {r["case"]: r["rmse_srgb"] for r in rs if r["relief"] == 1.0}
        cells, summary[suite] = [], {}
        for g in GAINS:
            sel = [r for r in rs if r["relief"] == g]
            rmse = sum(r["rmse_srgb"] for r in sel) / len(sel)
            lp = [r["lpips"] for r in sel if r["lpips"] is not None]
            lp_mean = sum(lp) / len(lp) if lp else None
            wins = sum(r["rmse_srgb"] < ref[r["case"]] for r in sel)
            summary[suite][str(g)] = {"rmse_srgb": rmse, "lpips": lp_mean, "wins_vs_1": f"{wins}/{len(sel)}"}
            cells.append(f"{rmse:.4f} ({'n/a' if lp_mean is None else f'{lp_mean:.4f}'}) {wins}/{len(sel)}")
        print(f"| {suite} | " + " | ".join(cells) + " |")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"command": shlex.join([Path(sys.executable).name, *sys.argv]),
                                     "machine": machine_info(), "size": args.size, "gains": list(GAINS),
                                     "summary": summary, "records": records}, indent=1) + "\n")
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
