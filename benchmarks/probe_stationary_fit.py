"""Probe: what does each part of the default capture's fit add?

For every case of a suite, the default capture (200 steps; it fits
:data:`matforge.methods.stationary.DEFAULT_FITTED`), the default of that method until session 9, and
variants: a free diffuse (no ``deshade``), the relief's gains fitted too
(:data:`~matforge.methods.stationary.FIT_GROUPS`), without the per-pixel height correction, without the
diffuse, and with the specular and roughness alone. Prints the novel-light render RMSE (sRGB) and the mean normal
angle to the truth (degrees) of each, and writes ``benchmarks/results/stationary_fit_{suite}[_seed{N}].json``.

    .venv/bin/python benchmarks/probe_stationary_fit.py --suite supertuxkart          # ~15 min, 1 thread
    .venv/bin/python benchmarks/probe_stationary_fit.py --suite procedural --seed 1
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import torch

from matforge.eval.bench import machine_info
from matforge.eval.metrics import novel_light_rmse
from matforge.eval.suites import load_suite
from matforge.materials.maps import normalize
from matforge.methods.stationary import DEFAULT_FITTED, FIT_GROUPS, StationaryConfig, stationary_maps

from _suite_args import suite_parser  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent

#: Each variant: its options of :class:`StationaryConfig` (groups left out of ``fitted`` keep their base values).
VARIANTS = {
    "default": {},
    # the default until session 9: a free diffuse, the learned height not equalised, every group fitted
    "previous_default": {"deshade": False, "equalise_base": False, "fitted": FIT_GROUPS},
    "no_deshade": {"deshade": False},
    "with_gains": {"fitted": FIT_GROUPS},
    "no_relief_detail": {"fitted": tuple(g for g in DEFAULT_FITTED if g != "relief_detail")},
    "no_diffuse": {"fitted": tuple(g for g in DEFAULT_FITTED if g != "diffuse")},
    "specular_roughness_only": {"fitted": ("specular", "roughness")},
}


def angle(normal: torch.Tensor, truth: torch.Tensor) -> float:
    cos = (normalize(normal) * truth).sum(1).clamp(-1.0, 1.0)[..., :-1, :-1]
    return float(torch.rad2deg(torch.acos(cos)).mean())


def main() -> None:
    ap = suite_parser(__doc__)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    kwargs = {"size": args.size} | ({"seed": args.seed} if args.suite == "procedural" else {})
    rows = []
    print(f"{'case':26s} " + " ".join(f"{v:>24s}" for v in VARIANTS) + "   (RMSE / normal °)")
    for case in load_suite(args.suite, **kwargs):
        row = {"case": case.name}
        for name, options in VARIANTS.items():
            cfg = StationaryConfig(**options)
            m = stationary_maps(case.photo, settings=case.settings, config=cfg)
            row[name] = {"rmse": novel_light_rmse(m, case.settings, case.maps, case.settings),
                         "normal_deg": angle(m.normal, case.maps.normal)}
        rows.append(row)
        print(f"{case.name:26s} " + " ".join(f"{row[v]['rmse']:15.4f} / {row[v]['normal_deg']:5.2f}" for v in VARIANTS),
              flush=True)
    summary = {v: {k: statistics.mean(r[v][k] for r in rows) for k in ("rmse", "normal_deg")} for v in VARIANTS}
    summary["better_than_default"] = {v: sum(r[v]["rmse"] < r["default"]["rmse"] for r in rows) for v in VARIANTS}
    print(f"{'mean':26s} " + " ".join(f"{summary[v]['rmse']:15.4f} / {summary[v]['normal_deg']:5.2f}" for v in VARIANTS))
    print("lower RMSE than the default on: " + ", ".join(f"{v} {n}/{len(rows)}"
                                                         for v, n in summary["better_than_default"].items()))
    name = f"stationary_fit_{args.suite}" + (f"_seed{args.seed}" if args.seed else "") + ".json"
    out = HERE / "results" / name
    out.write_text(json.dumps({"command": "benchmarks/probe_stationary_fit.py " + " ".join(
        f"--{k} {v}" for k, v in vars(args).items()), "machine": machine_info(), "summary": summary,
        "cases": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
