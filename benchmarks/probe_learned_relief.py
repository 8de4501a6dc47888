"""Probe: how far are the normals a capture starts from, and what is the normal worth?

For every case of a suite (simulated flash photos with true maps), the mean angle between the true
normal and:

- a flat normal;
- the heuristic's normal at half relief (the heuristic prior's base) and at full relief;
- the learned relief prior's normal (:mod:`matforge.methods.relief`, the default capture's base);
- the default capture's normal after its fit (200 steps), with each prior.

Then, for the default capture (learned prior), the novel-light render RMSE with its own maps, with
the true normal put in (what a perfect relief would give), and with a flat normal (what its relief
adds). Writes ``benchmarks/results/learned_relief_{suite}[_seed{N}].json``.

    .venv/bin/python benchmarks/probe_learned_relief.py --suite procedural --seed 1
    .venv/bin/python benchmarks/probe_learned_relief.py --suite supertuxkart
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from pathlib import Path

import torch

from matforge.eval.bench import machine_info
from matforge.eval.metrics import novel_light_rmse
from matforge.eval.suites import load_suite
from matforge.methods.heuristic import heuristic_maps
from matforge.methods.relief.infer import learned_height
from matforge.methods.relief.train import angular_error_deg
from matforge.methods.stationary import BASE_RELIEF, StationaryConfig, stationary_maps
from matforge.materials.maps import normalize

HERE = Path(__file__).resolve().parent


def angle(normal: torch.Tensor, truth: torch.Tensor) -> float:
    cos = (normalize(normal) * truth).sum(1).clamp(-1.0, 1.0)[..., :-1, :-1]
    return float(torch.rad2deg(torch.acos(cos)).mean())


def rmse(maps, case) -> float:
    return novel_light_rmse(maps, case.settings, case.maps, case.settings)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--suite", default="procedural", choices=["procedural", "supertuxkart", "glmark2", "cube2"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    kwargs = {"seed": args.seed, **({"size": args.size} if args.size else {})}
    cases = load_suite(args.suite, **kwargs)
    rows = []
    cols = ["flat", "heur_half", "heur", "learned", "fit_heuristic_prior", "fit_learned_prior"]
    print(f"{'case':18s} " + " ".join(f"{c:>10s}" for c in cols) + " | rmse own / true N / flat N")
    for case in cases:
        t = time.perf_counter()
        truth = case.maps.normal
        z = learned_height(case.photo, case.settings)
        fits = {p: stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(relief_prior=p))
                for p in ("heuristic", "learned")}
        row = {"case": case.name,
               "flat": angular_error_deg(torch.zeros_like(z), truth),
               "heur_half": angle(heuristic_maps(case.photo, settings=case.settings, relief=BASE_RELIEF).normal, truth),
               "heur": angle(heuristic_maps(case.photo, settings=case.settings).normal, truth),
               "learned": angular_error_deg(z, truth),
               "fit_heuristic_prior": angle(fits["heuristic"].normal, truth),
               "fit_learned_prior": angle(fits["learned"].normal, truth)}
        m = fits["learned"]
        flat_n = torch.zeros_like(m.normal)
        flat_n[:, 2] = 1.0
        row["rmse"] = {"own": rmse(m, case), "true_normal": rmse(dataclasses.replace(m, normal=truth), case),
                       "flat_normal": rmse(dataclasses.replace(m, normal=flat_n), case),
                       "heuristic_prior": rmse(fits["heuristic"], case)}
        row["seconds"] = time.perf_counter() - t
        rows.append(row)
        r = row["rmse"]
        print(f"{case.name:18s} " + " ".join(f"{row[c]:10.2f}" for c in cols)
              + f" | {r['own']:.4f} / {r['true_normal']:.4f} / {r['flat_normal']:.4f}", flush=True)
    summary = {c: statistics.mean(r[c] for r in rows) for c in cols}
    summary["rmse"] = {k: statistics.mean(r["rmse"][k] for r in rows) for k in rows[0]["rmse"]}
    summary["learned_below_flat"] = sum(r["learned"] < r["flat"] for r in rows)
    print(f"{'mean':18s} " + " ".join(f"{summary[c]:10.2f}" for c in cols)
          + " | " + " / ".join(f"{summary['rmse'][k]:.4f}" for k in ("own", "true_normal", "flat_normal"))
          + f"; heuristic prior's fit {summary['rmse']['heuristic_prior']:.4f}")
    name = f"learned_relief_{args.suite}" + (f"_seed{args.seed}" if args.seed else "") + ".json"
    out = HERE / "results" / name
    out.write_text(json.dumps({"command": "benchmarks/probe_learned_relief.py " + " ".join(
        f"--{k} {v}" for k, v in vars(args).items() if v is not None),
        "machine": machine_info(), "summary": summary, "cases": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
