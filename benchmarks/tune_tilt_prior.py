"""Tuning: how strongly should the default capture's fitted tilt be held at zero?

Some real normal maps lean as a whole (their mean normal is not straight up; glmark2's grass by 11°), which
no height map can express, so the fit can take a global tilt (``fitted`` group ``"tilt"``, the mean normal's
slope) with an L2 penalty ``lambda_tilt``. A free tilt also picks up spurious leans where the photo barely
tells them. A photographed sample leans as a whole when the camera is not quite square to it, the common case for a
hand-held photo. The penalty is chosen here, on data none of the evaluation suites holds:

- ``--source redeclipse``: simulated flash photos of Red Eclipse's texture sets (the relief prior's
  training data), the ones whose normal maps lean most and as many picked evenly among the rest;
- ``--source procedural``: procedural materials of seed 5 (the suites use 0 and 1), every other one
  leant as a whole by 3–10° in a random direction (a camera a little off square).

Novel-light render RMSE of the default capture without a tilt, and with one at each penalty.

    .venv/bin/python benchmarks/tune_tilt_prior.py --source redeclipse      # ~30 min, 1 thread
    .venv/bin/python benchmarks/tune_tilt_prior.py --source procedural
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path

import torch

from matforge.eval.metrics import render_errors
from matforge.eval.suites import _simulate, fetch_debian_package, procedural
from matforge.materials.maps import MaterialMaps, normalize
from matforge.materials.texture_sets import texture_set_material, texture_set_pairs
from matforge.methods.stationary import DEFAULT_FITTED, StationaryConfig, stationary_maps
from matforge.render.flash import PAPER

HERE = Path(__file__).resolve().parent


def redeclipse_cases(args) -> list:
    root = fetch_debian_package("redeclipse-data", ["usr/share/games/redeclipse/data/*.jpg",
                                                    "usr/share/games/redeclipse/data/*.png"])
    gen = torch.Generator().manual_seed(0)
    sets = []
    for colour, normal in texture_set_pairs(root):
        maps = texture_set_material(colour, normal, args.size, gen)
        if maps is not None:
            n = maps.normal.mean((0, 2, 3))
            sets.append((float((n[:2] / n[2]).norm()), colour.stem, maps))
    sets.sort(key=lambda s: s[0])
    # slopes past 0.5 (27°) are maps of another kind (wires01.png: 49°), not a lean
    leaning = [s for s in sets if s[0] < 0.5][-args.leaning:]
    rest = [s for s in sets if s not in leaning and s[0] < 0.5]
    upright = [rest[round(i * (len(rest) - 1) / max(1, args.upright - 1))] for i in range(args.upright)]
    return [(_simulate(name, maps, PAPER, i, 0.01, "redeclipse-data (tuning only)"), slope)
            for i, (slope, name, maps) in enumerate(leaning + upright)]


def lean(normal: torch.Tensor, slope: tuple[float, float]) -> torch.Tensor:
    """The normal map leant as a whole: each normal's slope plus ``slope`` (x right, y up)."""
    t = torch.tensor(slope, dtype=normal.dtype).view(1, 2, 1, 1)
    return normalize(torch.cat([normal[:, :2] / normal[:, 2:3] + t, torch.ones_like(normal[:, 2:])], dim=1))


def procedural_cases(args) -> list:
    gen = torch.Generator().manual_seed(5)
    cases = []
    for i, case in enumerate(procedural(n=args.leaning + args.upright, size=args.size, seed=5)):
        slope = (0.0, 0.0)
        if i % 2 == 0:
            angle = math.radians(3.0 + 7.0 * float(torch.rand((), generator=gen)))
            phi = 2.0 * math.pi * float(torch.rand((), generator=gen))
            slope = (math.tan(angle) * math.cos(phi), math.tan(angle) * math.sin(phi))
        maps = MaterialMaps(**{**dict(case.maps.items()), "normal": lean(case.maps.normal, slope)},
                            extra=case.maps.extra)
        cases.append((_simulate(case.name, maps, PAPER, 100 + i, 0.01, case.licence), math.hypot(*slope)))
    return cases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--source", default="redeclipse", choices=["redeclipse", "procedural"])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--leaning", type=int, default=6, help="sets that lean most (slope < 0.5)")
    ap.add_argument("--upright", type=int, default=6, help="sets picked evenly among the rest")
    ap.add_argument("--lambdas", default="0,0.3,1,3,10")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    args.out = args.out or HERE / "results" / f"tilt_prior_tuning_{args.source}.json"
    torch.set_num_threads(args.threads)
    lambdas = [float(x) for x in args.lambdas.split(",")]
    cases = redeclipse_cases(args) if args.source == "redeclipse" else procedural_cases(args)
    rows = []
    for case, slope in cases:
        def rmse(config: StationaryConfig, case=case) -> tuple[float, list[float]]:
            m = stationary_maps(case.photo, settings=case.settings, config=config)
            err = render_errors(m, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"]
            return err, m.extra.get("tilt", [0.0, 0.0])

        name = case.name
        row = {"name": name, "true_slope": slope, "no_tilt": rmse(StationaryConfig())[0]}
        for lam in lambdas:
            err, tilt = rmse(StationaryConfig(fitted=DEFAULT_FITTED + ("tilt",), lambda_tilt=lam))
            row[f"tilt_{lam:g}"] = err
            row[f"fitted_slope_{lam:g}"] = float(torch.tensor(tilt).norm())
        rows.append(row)
        print(f"{name:24s} slope {slope:.3f} no tilt {row['no_tilt']:.4f} | "
              + " ".join(f"λ{lam:g} {row[f'tilt_{lam:g}']:.4f} ({row[f'fitted_slope_{lam:g}']:.3f})"
                         for lam in lambdas),
              flush=True)
    summary = {}
    for key in ["no_tilt"] + [f"tilt_{lam:g}" for lam in lambdas]:
        mean = statistics.mean(r[key] for r in rows)
        worse = sum(r[key] > r["no_tilt"] * 1.01 for r in rows)
        summary[key] = {"rmse": mean, "worse_than_no_tilt_by_1pct": worse,
                        "leaning": statistics.mean(r[key] for r in rows if r["true_slope"] > 0.02),
                        "upright": statistics.mean(r[key] for r in rows if r["true_slope"] <= 0.02)}
        print(f"{key:10s} mean {mean:.4f} (leaning {summary[key]['leaning']:.4f}, upright "
              f"{summary[key]['upright']:.4f}), >1% worse than no tilt on {worse}/{len(rows)}")
    args.out.write_text(json.dumps({"command": f"benchmarks/tune_tilt_prior.py --source {args.source}",
                                    "size": args.size,
                                    "summary": summary, "rows": rows}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
