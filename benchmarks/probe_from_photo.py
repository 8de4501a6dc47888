"""Probe: the diffuse taken from the photo with the relief's gains fitted (the default since session 16),
against the diffuse held to the base's with the gains frozen (the default until then).

Held (``StationaryConfig(from_photo=False, fitted=HELD_FITTED)``), the diffuse away from the highlight is
the flat-lit diffuse over the relief's shading, kept there by L_base: it keeps the base's guess of the lobe
and what the relief would render (the groove walls' glints), and L_render, which then sees those twice,
pulls the relief flat, so the gains had to stay frozen. From the photo (``from_photo``, the default), the
diffuse there renders the photo exactly under the current relief and lobe, and the relief's two gains are
fitted by what the other terms say. For every case of a suite: the novel-light render RMSE (sRGB, 200
steps) of both and of the heuristic, the worst flash imprint and the fitted relief gain. Writes
``benchmarks/results/probe_from_photo_{suite}[_seedN][_SIZEpx].json``.

    .venv/bin/python benchmarks/probe_from_photo.py --suite procedural --seed 2     # the tuning set, ~10 min
    .venv/bin/python benchmarks/probe_from_photo.py --suite supertuxkart
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import torch

from matforge.eval.metrics import imprint_scores, render_errors
from matforge.eval.suites import load_suite
from matforge.methods.heuristic import heuristic_maps
from matforge.methods.stationary import HELD_FITTED, StationaryConfig, stationary_maps

from _suite_args import suite_parser, write_record  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent
CONFIGS = {"held": StationaryConfig(from_photo=False, fitted=HELD_FITTED), "from_photo": StationaryConfig()}


def main() -> None:
    ap = suite_parser(__doc__)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for case in load_suite(args.suite, size=args.size, seed=args.seed):
        def rmse(maps, case=case) -> float:
            return render_errors(maps, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"]

        row = {"case": case.name, "heuristic": rmse(heuristic_maps(case.photo, settings=case.settings))}
        for name, config in CONFIGS.items():
            m = stationary_maps(case.photo, settings=case.settings, config=config)
            row[name] = {"rmse": rmse(m), "imprint": imprint_scores(m)["imprint/max"],
                         "relief_gain": m.extra["relief_gain"]}
        rows.append(row)
        print(f"{case.name:28s} heuristic {row['heuristic']:.4f}  " + "  ".join(
            f"{n} {row[n]['rmse']:.4f} (imprint {row[n]['imprint']:.2f}, gain {row[n]['relief_gain']:.2f})"
            for n in CONFIGS), flush=True)
    summary = {"heuristic": statistics.mean(r["heuristic"] for r in rows), "cases": len(rows)}
    for n in CONFIGS:
        summary[n] = {"rmse": statistics.mean(r[n]["rmse"] for r in rows),
                      "imprint_within_0.15": sum(abs(r[n]["imprint"]) <= 0.15 for r in rows),
                      "above_heuristic": sum(r[n]["rmse"] > r["heuristic"] for r in rows)}
    summary["from_photo_lower"] = sum(r["from_photo"]["rmse"] < r["held"]["rmse"] for r in rows)
    print(json.dumps(summary))
    stem = args.suite + (f"_seed{args.seed}" if args.seed else "") + ("" if args.size == 256 else f"_{args.size}px")
    out = HERE / "results" / f"probe_from_photo_{stem}.json"
    write_record(out, "probe_from_photo.py", args, summary=summary, cases=rows)


if __name__ == "__main__":
    main()
