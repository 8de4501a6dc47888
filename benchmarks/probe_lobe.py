"""Probe: does one flash photo tell the global lobe (specular, roughness), and what would the right one give?

For every case of a suite: the truth's mean specular and roughness; the base's (the heuristic's highlight fit,
:func:`matforge.methods.heuristic.fit_highlight`); the same fit on re-renders of the truth with its normals
flat and with its albedo made constant (which part of the material fools the fit); and, over a grid of
global lobes, the base of the default capture (iteration 0, the diffuse from the photo recomputed for each
lobe) scored by the novel-light render RMSE and by the fit's own terms at iteration 0 (L_render plus the
rings' terms of the diffuse and the height, the joint term and the chromaticity term at their default weights;
the maps are the base's, so the corrections and the specular's and roughness's detail are nil). Prints where
each is lowest.

    .venv/bin/python benchmarks/probe_lobe.py --suite supertuxkart      # ~3 min, 1 thread
    .venv/bin/python benchmarks/probe_lobe.py --suite procedural --seed 2
"""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import torch

from matforge.eval.metrics import render_errors
from matforge.materials.maps import chromaticity, linear_to_srgb, luminance
from matforge.methods import stationary as st
from matforge.methods.heuristic import CLIP_LEVEL, fit_highlight
from matforge.render.flash import shade, surface_points

from _suite_args import suite_cases, suite_parser, suite_stem, write_record  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent
SPECULARS = (0.005, 0.01, 0.02, 0.04, 0.08, 0.16)
ROUGHNESSES = (0.15, 0.25, 0.4, 0.55, 0.7, 0.85)


def base_with_lobe(case, lobe: tuple[float, float] | None = None, base=None):
    """The default capture's base (iteration 0) of ``case``'s photo with its own global lobe (None) or with
    ``lobe`` (specular, roughness), the diffuse from the photo recomputed for it; ``base``: the learned base, when
    the caller already has it."""
    photo = case.photo.clamp_min(0.0)
    h, w = photo.shape[-2:]
    state = None
    if lobe is not None:
        state = {"dz": torch.zeros(1, 1, h, w), "diffuse_offset": torch.zeros(1, 3, h, w),
                 **{k: torch.tensor(math.log(v / (1.0 - v))) for k, v in zip(("spec", "rough"), lobe)}}
    snaps = {0: None}
    st.stationary_maps(photo, settings=case.settings, config=st.StationaryConfig(iterations=0), base=base,
                       state=state, snapshots=snaps)
    return snaps[0]


def objective(m, photo, settings) -> float:
    """The default fit's loss terms at iteration 0 for the maps ``m`` (no corrections, no BRDF detail)."""
    h, w = photo.shape[-2:]
    rings, sigma = st.ring_weights(h, w, None), min(h, w) / 64.0
    clipped = photo.amax(1, keepdim=True) >= CLIP_LEVEL
    pts = surface_points(h, w, pixel_centers=settings.pixel_centers)
    diff = linear_to_srgb(shade(m.diffuse, m.specular, m.roughness, m.normal, pts, settings).clamp(0, 1)) \
        - linear_to_srgb(photo.clamp(0, 1))
    l_render = torch.where(clipped, (-diff).clamp_min(0.0), diff.abs()).mean()
    d, z = m.diffuse, m.height
    l_stat = (st.stationarity_loss(torch.cat([d, luminance(d)], 1), rings, sigma, True)
              + st.stationarity_loss(z, rings, sigma, False)
              + st.LAMBDA_JOINT * st.joint_stationarity_loss(luminance(d), z, rings, sigma)
              + st.LAMBDA_CHROMA * st.stationarity_loss(chromaticity(d), rings, sigma, True))
    return float(l_render + st.LAMBDA_STATIONARY * l_stat)


def refit(case, flat_normal: bool, constant_albedo: bool) -> tuple[float, float]:
    """The highlight fit on a re-render of the truth, at the photo's exposure, with a part of it made plain."""
    t = case.maps
    h, w = case.photo.shape[-2:]
    pts = surface_points(h, w, pixel_centers=case.settings.pixel_centers)
    spec, rough = t.specular.expand(1, -1, h, w), t.roughness.expand(1, 1, h, w)
    exposure_of = shade(t.diffuse, spec, rough, t.normal, pts, case.settings)
    gain = float((exposure_of * case.photo.clamp(0, CLIP_LEVEL)).sum() / (exposure_of ** 2).sum())
    normal = torch.zeros_like(t.normal)
    normal[:, 2] = 1.0
    diffuse = torch.full_like(t.diffuse, float(t.diffuse.mean())) if constant_albedo else t.diffuse
    img = shade(diffuse, spec, rough, normal if flat_normal else t.normal, pts, case.settings) * gain
    _, s, r = fit_highlight(img.clamp(0, 1), case.settings)
    return s, r


def main() -> None:
    ap = suite_parser(__doc__)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cases = suite_cases(args)
    rows = []
    for case in cases:
        photo = case.photo.clamp_min(0.0)
        base = st.learned_base(photo, case.settings)
        grid = {}
        for s in SPECULARS:
            for r in ROUGHNESSES:
                m = base_with_lobe(case, (s, r), base)
                grid[(s, r)] = (render_errors(m, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"],
                                objective(m, photo, case.settings))
        by_rmse = min(grid, key=lambda k: grid[k][0])
        by_objective = min(grid, key=lambda k: grid[k][1])
        fit = base.extra["fit"][0]
        row = {"case": case.name, "truth": [float(case.maps.specular.mean()), float(case.maps.roughness.mean())],
               "base": [float(fit[1]), float(fit[2])],
               "refit_flat_normal": refit(case, True, False), "refit_constant_albedo": refit(case, False, True),
               "best_by_rmse": [*by_rmse, grid[by_rmse][0]],
               "best_by_objective": [*by_objective, grid[by_objective][0]],
               "grid": {f"{s},{r}": v for (s, r), v in grid.items()}}
        rows.append(row)
        lobes = "  ".join(f"{k} {row[key][0]:.3f}/{row[key][1]:.2f}" for k, key in (
            ("truth", "truth"), ("base", "base"), ("refit flat N", "refit_flat_normal"),
            ("const albedo", "refit_constant_albedo")))
        print(f"{case.name[:22]:22s} {lobes}  |  lowest RMSE {by_rmse} {grid[by_rmse][0]:.4f}, lowest objective "
              f"{by_objective} -> {grid[by_objective][0]:.4f}", flush=True)
    summary = {"best_by_rmse": statistics.mean(r["best_by_rmse"][2] for r in rows),
               "best_by_objective": statistics.mean(r["best_by_objective"][2] for r in rows),
               "objective_finds_best": sum(r["best_by_rmse"][:2] == r["best_by_objective"][:2] for r in rows),
               "cases": len(rows)}
    print(f"mean RMSE at the lowest-RMSE lobe {summary['best_by_rmse']:.4f}, at the objective's "
          f"{summary['best_by_objective']:.4f} (the same lobe on {summary['objective_finds_best']}/{len(rows)})")
    stem = suite_stem(args)
    write_record(HERE / "results" / f"probe_lobe_{stem}.json", "probe_lobe.py", args, summary=summary, cases=rows)


if __name__ == "__main__":
    main()
