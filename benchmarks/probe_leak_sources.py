"""Probe: what the default capture's shading leak is made of.

:func:`matforge.methods.stationary.shading_leak` correlates a diffuse's detail with a normal map's lean toward
the flash. Scored with the capture's own normals it mixes two things: shading of the true relief left in the
diffuse (what the score was meant to show), and a relief that follows the albedo's pattern (a shape from
shading that read albedo as shading leans toward the flash wherever the albedo is bright, so that even the
true diffuse correlates with its lean). This probe tells them apart with the truth: for each case of a suite,
the diffuse that renders the photo exactly ((photo − b) / a, :func:`~matforge.render.flash.shade_terms`) under
the true lobe and normals (the true diffuse), the fitted lobe with the true normals, the true lobe with the
fitted normals and the fitted maps, each scored against the fitted normals' lean and the true normals' lean;
then the capture's own diffuse, against both.

    .venv/bin/python benchmarks/probe_leak_sources.py --suite procedural --seed 2     # ~3 min, 1 thread
    .venv/bin/python benchmarks/probe_leak_sources.py --suite supertuxkart
"""

from __future__ import annotations

import statistics
from pathlib import Path

import torch

from matforge.methods.stationary import StationaryConfig, shading_leak_under, stationary_maps
from matforge.render.flash import shade_terms, surface_points

from _suite_args import suite_cases, suite_parser, suite_stem, write_record  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent
#: (name, lobe from, normals from) of the diffuses solved from the photo.
SOLVED = (("true", "true", "true"), ("fitted lobe", "fit", "true"), ("fitted normals", "true", "fit"),
          ("fitted", "fit", "fit"))


def _leaks(diffuse, fit, true, settings) -> tuple[float, float]:
    """The leak of ``diffuse`` against the fitted normals' lean and against the true normals'."""
    return shading_leak_under(diffuse, fit.normal, settings), shading_leak_under(diffuse, true.normal, settings)


def main() -> None:
    ap = suite_parser(__doc__)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    print(f"{'case':22s} " + "  ".join(f"{name:>14s}" for name, _, _ in SOLVED)
          + f"  {'capture':>14s}   (each: vs the fitted normals' lean / vs the true normals')")
    for case in suite_cases(args):
        _, h, w = case.maps.shape
        points = surface_points(h, w, pixel_centers=case.settings.pixel_centers)
        fit = stationary_maps(case.photo, settings=case.settings, config=StationaryConfig())
        maps = {"true": case.maps, "fit": fit}

        row = {"case": case.name}
        for name, lobe, normals in SOLVED:
            a, b = shade_terms(maps[lobe].specular, maps[lobe].roughness, maps[normals].normal, points, case.settings)
            row[name] = _leaks(((case.photo - b) / a.clamp_min(1e-6)).clamp(1e-3, 1.0), fit, case.maps, case.settings)
        row["capture"] = _leaks(fit.diffuse, fit, case.maps, case.settings)
        rows.append(row)
        print(f"{case.name[:22]:22s} " + "  ".join(f"{row[k][0]:+6.2f} / {row[k][1]:+.2f}"
                                                   for k in [n for n, _, _ in SOLVED] + ["capture"]), flush=True)
    keys = [n for n, _, _ in SOLVED] + ["capture"]
    summary = {k: [statistics.mean(r[k][i] for r in rows) for i in (0, 1)] for k in keys}
    print(f"{'mean':22s} " + "  ".join(f"{summary[k][0]:+6.2f} / {summary[k][1]:+.2f}" for k in keys))
    write_record(HERE / "results" / f"probe_leak_sources_{suite_stem(args)}.json", "probe_leak_sources.py", args,
                 summary=summary, cases=rows, columns="each: [vs the fitted normals' lean, vs the true normals']")


if __name__ == "__main__":
    main()
