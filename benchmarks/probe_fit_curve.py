"""Probe: the default capture's novel-light error against its steps, with one option changed.

For every case of a suite, one run of 800 steps of :func:`matforge.methods.stationary.stationary_maps`
(snapshots at 0, 100, 200, 400 and 800 steps) with ``--set FIELD=VALUE`` (a field of
:class:`~matforge.methods.stationary.StationaryConfig`; none: the default), and prints the novel-light render
RMSE (sRGB, as ``bench_stationary.py`` scores it) at each, the worst flash imprint over the maps at 200
steps, the worst difference between those scores and the true maps' own (a texture is not the same
everywhere: a faithful capture scores what its truth scores; ``probe_truth_imprint.py``), the relief's
fitted gain and the shading leak at 200 steps (:func:`~matforge.methods.stationary.shading_leak`: shading left in
the diffuse or a relief that follows the albedo; the true maps' is within ±0.06 on the suites). The curve the bench prints is the default's; this one asks whether a change makes the error
fall with more steps.

    .venv/bin/python benchmarks/probe_fit_curve.py --suite procedural --seed 2     # ~15 min, 1 thread
    # the relief's gains frozen (the default's groups less relief_gain and heuristic_gain)
    .venv/bin/python benchmarks/probe_fit_curve.py --suite procedural --seed 2 \
        --set fitted=diffuse,relief_detail,specular,roughness,specular_detail,roughness_detail
    .venv/bin/python benchmarks/probe_fit_curve.py --suite supertuxkart
"""

from __future__ import annotations

import statistics
from pathlib import Path

import torch

from matforge.eval.metrics import imprint_scores, imprint_vs_truth, render_errors
from matforge.methods.stationary import StationaryConfig, shading_leak_under, stationary_maps

from _suite_args import (config_fields, set_stem, suite_cases, suite_parser, suite_stem,  # noqa: E402  (beside this script)
                         write_record)

HERE = Path(__file__).resolve().parent
STEPS = (0, 100, 200, 400, 800)
DEFAULT_STEPS = StationaryConfig().iterations


def main() -> None:
    ap = suite_parser(__doc__)
    ap.add_argument("--set", action="append", default=None, metavar="FIELD=VALUE",
                    help="a StationaryConfig field for every run (repeat for several)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    fixed = config_fields(args.set)
    cases = suite_cases(args)
    rows = []
    print(f"{'case':22s} " + " ".join(f"{k:>7d}" for k in STEPS)
          + f"  imprint@{DEFAULT_STEPS}  vs truth  relief gain  leak (truth's)")
    for case in cases:
        snaps = {k: None for k in STEPS}
        stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(**fixed, iterations=max(STEPS)),
                        snapshots=snaps)
        fitted, true = imprint_scores(snaps[DEFAULT_STEPS]), imprint_scores(case.maps)
        row = {"case": case.name,
               "rmse": {str(k): render_errors(m, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"]
                        for k, m in snaps.items()},
               "imprint": fitted["imprint/max"],
               "imprint_vs_truth": imprint_vs_truth(fitted, true),
               "relief_gain": snaps[DEFAULT_STEPS].extra["relief_gain"],
               "leak": shading_leak_under(snaps[DEFAULT_STEPS].diffuse, snaps[DEFAULT_STEPS].normal, case.settings),
               "truth_leak": shading_leak_under(case.maps.diffuse, case.maps.normal, case.settings)}
        rows.append(row)
        print(f"{case.name[:22]:22s} " + " ".join(f"{row['rmse'][str(k)]:7.4f}" for k in STEPS)
              + f"  {row['imprint']:10.2f}  {row['imprint_vs_truth']:8.2f}  {row['relief_gain']:11.2f}"
              + f"  {row['leak']:+.2f} ({row['truth_leak']:+.2f})", flush=True)
    summary = {"rmse": {str(k): statistics.mean(r["rmse"][str(k)] for r in rows) for k in STEPS},
               "imprint_within_0.15": sum(r["imprint"] <= 0.15 for r in rows),
               "imprint_vs_truth_within_0.15": sum(r["imprint_vs_truth"] <= 0.15 for r in rows), "cases": len(rows)}
    print(f"{'mean':22s} " + " ".join(f"{summary['rmse'][str(k)]:7.4f}" for k in STEPS)
          + f"  within ±0.15 on {summary['imprint_within_0.15']}/{len(rows)}, of the truth's on "
          + f"{summary['imprint_vs_truth_within_0.15']}/{len(rows)}")
    stem = suite_stem(args) + set_stem(args.set)
    write_record(HERE / "results" / f"probe_fit_curve_{stem}.json", "probe_fit_curve.py", args, summary=summary,
                 cases=rows)


if __name__ == "__main__":
    main()
