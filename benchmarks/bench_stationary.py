"""Benchmark: the default capture (stationary inverse rendering) against its base and the heuristic.

For every case of a suite (simulated flash photos with ground truth, :mod:`matforge.eval.suites`):

- ``heuristic``: the learning-free method as it is (relief 1), the README's instant preview;
- ``base``: the stationary method's starting point (iteration 0: the heuristic's diffuse, specular and
  roughness; the learned relief prior's height plus half the heuristic's);
- ``heur-prior``: the default 200 steps started from the heuristic's height alone
  (``relief_prior="heuristic"``), so what the learned relief prior adds is in the same table;
- ``stationary`` after 50, 100, 200 (the default), 400 and 800 steps (one run, snapshots): the curve
  of error against iterations, to 4x the default budget;
- ``tileable``: the 200-step maps made seamless (``--tileable``).

Scores: novel-light render RMSE (sRGB; the four point lights and the novel view of
``simulation.photo.novel_lights``), the worst flash imprint over the diffuse, specular, roughness and height
(mean and local contrast; ``eval.metrics.flash_imprint``), the worst difference between those and the true
maps' own scores (``eval.metrics.imprint_vs_truth``: a texture is not the same everywhere, and a faithful capture
scores what its truth scores) and, for the tileable maps, the worst seam score. Prints a table per suite and
writes ``benchmarks/results/stationary_{suite}[_seed{N}][_{size}px].json``.

    .venv/bin/python benchmarks/bench_stationary.py --suite procedural             # about 15 min, 1 thread
    .venv/bin/python benchmarks/bench_stationary.py --suite procedural --seed 1    # materials not tuned on
    .venv/bin/python benchmarks/bench_stationary.py --suite supertuxkart
    .venv/bin/python benchmarks/bench_stationary.py --suite glmark2
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import torch

from matforge.eval.bench import machine_info
from matforge.eval.metrics import imprint_scores, imprint_vs_truth, render_errors, seam_scores
from matforge.eval.suites import load_suite
from matforge.methods.heuristic import heuristic_maps
from matforge.methods.stationary import StationaryConfig, stationary_maps
from matforge.sizing import make_tileable

from _suite_args import suite_parser  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent
STEPS = (0, 50, 100, 200, 400, 800)
DEFAULT_STEPS = StationaryConfig().iterations


def rmse(maps, case) -> float:
    return render_errors(maps, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"]


def main() -> None:
    ap = suite_parser(__doc__)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cases = load_suite(args.suite, size=args.size, seed=args.seed)
    rows = []
    print(f"{'case':18s} {'heuristic':>9s} {'heur-prior':>10s} " + " ".join(f"{('st' + str(k)) if k else 'base':>8s}" for k in STEPS)
          + f" {'tileable':>8s} | imprint heur/base/st{DEFAULT_STEPS} (truth; st{DEFAULT_STEPS} vs truth) "
          "| seam tileable | s")
    for case in cases:
        t = time.perf_counter()
        snaps = {k: None for k in STEPS}
        stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(iterations=max(STEPS)),
                        snapshots=snaps)
        seconds = time.perf_counter() - t
        heur = heuristic_maps(case.photo, settings=case.settings)
        heur_prior = stationary_maps(case.photo, settings=case.settings,
                                     config=StationaryConfig(relief_prior="heuristic"))
        tiled = make_tileable(snaps[DEFAULT_STEPS])
        row = {"case": case.name, "heuristic": rmse(heur, case), "heuristic_prior": rmse(heur_prior, case),
               "steps": {str(k): rmse(m, case) for k, m in snaps.items()},
               "tileable": rmse(tiled, case),
               "imprint": {"heuristic": imprint_scores(heur), "base": imprint_scores(snaps[0]),
                           "stationary": imprint_scores(snaps[DEFAULT_STEPS])},
               "seam_tileable": seam_scores(tiled), "seam_stationary": seam_scores(snaps[DEFAULT_STEPS]),
               "truth_imprint": imprint_scores(case.maps), "seconds_800_steps": seconds,
               "relief": snaps[DEFAULT_STEPS].extra["relief_gain"]}
        row["imprint_vs_truth"] = {k: imprint_vs_truth(v, row["truth_imprint"]) for k, v in row["imprint"].items()}
        rows.append(row)
        imp = row["imprint"]
        print(f"{case.name:18s} {row['heuristic']:9.4f} {row['heuristic_prior']:10.4f} " + " ".join(f"{row['steps'][str(k)]:8.4f}" for k in STEPS)
              + f" {row['tileable']:8.4f} | {imp['heuristic']['imprint/max']:.2f}/{imp['base']['imprint/max']:.2f}/"
              f"{imp['stationary']['imprint/max']:.2f} ({row['truth_imprint']['imprint/max']:.2f}; "
              f"{row['imprint_vs_truth']['stationary']:.2f}) | {max(row['seam_tileable'].values()):.2f} | "
              f"{seconds:.0f}",
              flush=True)

    def mean(f) -> float:
        return statistics.mean(f(r) for r in rows)

    h = mean(lambda r: r["heuristic"])
    hp = mean(lambda r: r["heuristic_prior"])
    summary = {"heuristic": h, "heuristic_prior": hp, "steps": {}, "cases": len(rows)}
    print(f"{'mean':18s} {h:9.4f} {hp:10.4f} " + " ".join(f"{mean(lambda r, k=k: r['steps'][str(k)]):8.4f}" for k in STEPS)
          + f" {mean(lambda r: r['tileable']):8.4f}")
    for k in STEPS:
        m = mean(lambda r, k=k: r["steps"][str(k)])
        wins = sum(r["steps"][str(k)] < r["heuristic"] for r in rows)
        ok = sum(r["imprint"]["stationary" if k == DEFAULT_STEPS else "base"]["imprint/max"] <= 0.15 for r in rows) \
            if k in (0, DEFAULT_STEPS) else None
        summary["steps"][str(k)] = {"rmse": m, "vs_heuristic": m / h - 1, "vs_heuristic_prior": m / hp - 1,
                                    "better_than_heuristic": wins,
                                    "imprint_within_0.15": ok}
        print(f"  {k:4d} steps: {m:.4f} ({(m / h - 1) * 100:+.1f}% vs heuristic, {(m / hp - 1) * 100:+.1f}% vs the "
              f"heuristic prior's 200 steps), lower than the heuristic on {wins}/{len(rows)}"
              + (f", imprint within ±0.15 on {ok}/{len(rows)}" if ok is not None else ""))
    summary["imprint_vs_truth_within_0.15"] = {k: sum(r["imprint_vs_truth"][k] <= 0.15 for r in rows)
                                               for k in ("heuristic", "base", "stationary")}
    summary["truth_imprint_within_0.15"] = sum(r["truth_imprint"]["imprint/max"] <= 0.15 for r in rows)
    print(f"  the true maps' own imprint within ±0.15 on {summary['truth_imprint_within_0.15']}/{len(rows)}; "
          "imprint within ±0.15 of the truth's, heuristic / base / stationary: "
          + " / ".join(f"{v}/{len(rows)}" for v in summary["imprint_vs_truth_within_0.15"].values()))
    tl = mean(lambda r: r["tileable"])
    d = mean(lambda r: r["steps"][str(DEFAULT_STEPS)])
    seams = [max(r["seam_tileable"].values()) for r in rows]
    summary["tileable"] = {"rmse": tl, "vs_stationary": tl / d - 1, "worst_seam": max(seams),
                           "seam_within_1.1": sum(s <= 1.1 for s in seams)}
    print(f"  tileable: {tl:.4f} ({(tl / d - 1) * 100:+.1f}% vs non-tileable), worst seam {max(seams):.2f}, "
          f"seam <= 1.1 on {summary['tileable']['seam_within_1.1']}/{len(rows)}")
    name = (f"stationary_{args.suite}" + (f"_seed{args.seed}" if args.seed else "")
            + ("" if args.size == 256 else f"_{args.size}px") + ".json")
    out = args.out or HERE / "results" / name
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": "benchmarks/bench_stationary.py " + " ".join(
        f"--{k} {v}" for k, v in vars(args).items() if v is not None and k != "out"),
        "machine": machine_info(), "summary": summary, "cases": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
