"""Probe: is the highlight fit's lobe more than the albedo's layout can fake, and what would a fallback give?

The base's global lobe comes from :func:`matforge.methods.heuristic.fit_highlight` (a flat sample's
irradiance E and lobe L_r fitted to the photo's luminance). On real texture sets a broad, faint dielectric
lobe barely shows at normal incidence and the albedo's layout under the highlight is fitted as a narrow
lobe instead (``probe_lobe.py``). A null for the fit's gain over the Lambertian fit (the share of the
Lambertian residual the lobe explains): the same fit with the lobe's shape (relative to E) moved where the
flash is not (half and quarter of the image, five shifts, the largest gain kept): what the layout alone can
make of a lobe-shaped blob. Per case it prints the two gains and their ratio, and the base of the default
capture (iteration 0, scored by the novel-light render RMSE) with its own lobe and with the fallback that a
ratio below ``--ratio`` would choose: F0 0.04 (the dielectric value engines use) at the roughness that fits
best with F0 held there.

    .venv/bin/python benchmarks/probe_lobe_null.py --suite supertuxkart      # ~2 min, 1 thread
    .venv/bin/python benchmarks/probe_lobe_null.py --suite procedural --seed 2
"""

from __future__ import annotations

import statistics
from pathlib import Path

import torch
import torch.nn.functional as F

from matforge.eval.metrics import render_errors
from matforge.materials.maps import luminance
from matforge.methods.heuristic import (CLIP_LEVEL, FIT_SIDE, ROUGHNESS_GRID, SPEC_RANGE, _box_least_squares,
                                        fit_highlight, flat_terms)

from _suite_args import suite_cases, suite_parser, suite_stem, write_record  # noqa: E402  (beside this script)
from probe_lobe import base_with_lobe  # noqa: E402

HERE = Path(__file__).resolve().parent
#: Where the null's lobes are moved to (fractions of the image: rows, columns).
SHIFTS = ((0.5, 0.0), (0.0, 0.5), (0.5, 0.5), (0.25, 0.25), (-0.25, 0.25))
DIELECTRIC_F0 = 0.04


def lobe_gains(photo: torch.Tensor, settings, shift=(0.0, 0.0)) -> tuple[torch.Tensor, torch.Tensor]:
    """Per roughness of the grid: the free fit's gain and the gain with the specular held at F0 0.04, each as
    a share of the Lambertian fit's residual (unclipped pixels, at the highlight fit's size), the lobe moved by
    ``shift``."""
    h, w = photo.shape[-2:]
    f = min(1.0, FIT_SIDE / max(h, w))
    hf, wf = max(4, round(h * f)), max(4, round(w * f))
    unclipped = (photo.amax(1, keepdim=True) < CLIP_LEVEL).to(photo.dtype)
    coverage = F.interpolate(unclipped, size=(hf, wf), mode="area")
    lum = F.interpolate(luminance(photo) * unclipped, size=(hf, wf), mode="area") / coverage.clamp_min(1e-6)
    weight = (coverage > 0.5).to(photo.dtype) * coverage
    irr, lobes = flat_terms(hf, wf, ROUGHNESS_GRID, settings, photo)
    if shift != (0.0, 0.0):
        lobes = torch.roll(lobes / irr, shifts=(round(shift[0] * hf), round(shift[1] * wf)), dims=(-2, -1)) * irr

    def residual(a: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        return (weight * (lum - a.view(-1, 1, 1, 1) * irr - s.view(-1, 1, 1, 1) * lobes) ** 2).sum((-3, -2, -1))

    a_lambert = (weight * irr * lum).sum() / (weight * irr * irr).sum()
    lambert = (weight * (lum - a_lambert * irr) ** 2).sum()
    a, s = _box_least_squares(weight, lum, irr, lobes, SPEC_RANGE[1])
    held = torch.full_like(s, DIELECTRIC_F0)
    a_held = ((weight * irr * (lum - held.view(-1, 1, 1, 1) * lobes)).sum((-3, -2, -1))
              / (weight * irr * irr).sum()).clamp_min(0.0)
    return (lambert - residual(a, s)) / lambert, (lambert - residual(a_held, held)) / lambert


def base_error(case, lobe: tuple[float, float] | None) -> float:
    """The novel-light error of the default capture's base with its own lobe (None) or with ``lobe``."""
    return render_errors(base_with_lobe(case, lobe), case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"]


def main() -> None:
    ap = suite_parser(__doc__)
    ap.add_argument("--ratio", type=float, default=2.0, help="fall back below this ratio of the gain to the null's")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cases = suite_cases(args)
    rows = []
    for case in cases:
        photo = case.photo.clamp_min(0.0)
        free, held = lobe_gains(photo, case.settings)
        null = max(float(lobe_gains(photo, case.settings, sh)[0].max()) for sh in SHIFTS)
        ratio = float(free.max()) / max(null, 1e-9)
        fallback = (DIELECTRIC_F0, float(ROUGHNESS_GRID[int(held.argmax())]))
        _, s, r = fit_highlight(photo, case.settings)
        row = {"case": case.name, "truth": [float(case.maps.specular.mean()), float(case.maps.roughness.mean())],
               "fit": [s, r], "gain": float(free.max()), "null_gain": null, "ratio": ratio, "fallback": list(fallback),
               "base": base_error(case, None), "base_fallback": base_error(case, fallback)}
        row["chosen"] = row["base_fallback"] if ratio < args.ratio else row["base"]
        rows.append(row)
        print(f"{case.name[:22]:22s} truth {row['truth'][0]:.3f}/{row['truth'][1]:.2f} fit {s:.3f}/{r:.2f}  gain "
              f"{row['gain']:.3f} null {null:.3f} ratio {ratio:8.2f}  fallback r {fallback[1]:.2f}  |  base "
              f"{row['base']:.4f} fallback {row['base_fallback']:.4f}", flush=True)
    summary = {k: statistics.mean(r[k] for r in rows) for k in ("base", "base_fallback", "chosen")}
    summary["fallen_back"] = sum(r["ratio"] < args.ratio for r in rows)
    summary["cases"] = len(rows)
    print(f"base {summary['base']:.4f}; every lobe the fallback {summary['base_fallback']:.4f}; the fallback where the "
          f"ratio is below {args.ratio:g} ({summary['fallen_back']}/{len(rows)}): {summary['chosen']:.4f}")
    stem = suite_stem(args)
    write_record(HERE / "results" / f"probe_lobe_null_{stem}.json", "probe_lobe_null.py", args, summary=summary,
                 cases=rows)


if __name__ == "__main__":
    main()
