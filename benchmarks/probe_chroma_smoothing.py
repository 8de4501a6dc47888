"""Probe: what smoothing the result's diffuse chromaticity adds (``StationaryConfig.chroma_sigma``), per photo.

One default fit per case (200 steps) with the smoothing off (``chroma_sigma=0``); its diffuse is then scored as it
is and through :func:`matforge.imaging.smooth_chromaticity` at the default reach and range, the other maps alike, so
the two columns differ by the smoothing alone. Scores: novel-light render RMSE (sRGB), and the diffuse's
chromaticity spread (the mean over channels of the standard deviation of rgb / (r + g + b)) beside the truth's.
Writes ``benchmarks/results/probe_chroma_smoothing_{suite}[_seed{N}][_{size}px].json``.

    .venv/bin/python benchmarks/probe_chroma_smoothing.py --suite procedural --seed 2   # ~5 min, 1 thread
    .venv/bin/python benchmarks/probe_chroma_smoothing.py --suite supertuxkart
"""

from __future__ import annotations

import dataclasses
import statistics
from pathlib import Path

import torch

from matforge.eval.metrics import render_errors
from matforge.imaging import smooth_chromaticity
from matforge.methods.stationary import CHROMA_RANGE, CHROMA_SIGMA, StationaryConfig, stationary_maps

from _suite_args import suite_cases, suite_parser, suite_stem, write_record  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent


def chroma_spread(rgb: torch.Tensor) -> float:
    return float((rgb / rgb.sum(dim=1, keepdim=True).clamp_min(1e-6)).std(dim=(-2, -1)).mean())


def main() -> None:
    args = suite_parser(__doc__).parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    print(f"{'case':22s} {'unsmoothed':>10s} {'smoothed':>9s}  chromaticity spread unsmoothed / smoothed (truth's)")
    for case in suite_cases(args):
        raw = stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(chroma_sigma=0.0))
        smooth = dataclasses.replace(raw, diffuse=smooth_chromaticity(raw.diffuse, CHROMA_SIGMA, CHROMA_RANGE))
        row = {"case": case.name,
               "rmse": {k: render_errors(m, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"]
                        for k, m in (("unsmoothed", raw), ("smoothed", smooth))},
               "chroma_spread": {"unsmoothed": chroma_spread(raw.diffuse), "smoothed": chroma_spread(smooth.diffuse),
                                 "truth": chroma_spread(case.maps.diffuse)}}
        rows.append(row)
        r, c = row["rmse"], row["chroma_spread"]
        print(f"{case.name[:22]:22s} {r['unsmoothed']:10.4f} {r['smoothed']:9.4f}  {c['unsmoothed']:.4f} / "
              f"{c['smoothed']:.4f} ({c['truth']:.4f})", flush=True)
    means = {k: statistics.mean(r["rmse"][k] for r in rows) for k in ("unsmoothed", "smoothed")}
    better = sum(r["rmse"]["smoothed"] < r["rmse"]["unsmoothed"] for r in rows)
    worse = sum(r["rmse"]["smoothed"] > r["rmse"]["unsmoothed"] for r in rows)
    summary = {"rmse": means, "change": means["smoothed"] / means["unsmoothed"] - 1.0, "better": better,
               "worse": worse, "cases": len(rows), "chroma_sigma": CHROMA_SIGMA, "chroma_range": CHROMA_RANGE}
    print(f"{'mean':22s} {means['unsmoothed']:10.4f} {means['smoothed']:9.4f}  ({summary['change']:+.1%}; better on "
          f"{better}, worse on {worse} of {len(rows)})")
    write_record(HERE / "results" / f"probe_chroma_smoothing_{suite_stem(args)}.json", "probe_chroma_smoothing.py",
                 args, summary=summary, cases=rows)


if __name__ == "__main__":
    main()
