"""Benchmark: can one flash photo say how much relief (and of which sign) its material has?

For each of the 12 procedural materials (256 px simulated flash photos, as in ``bench_fast_preset.py``)
the heuristic method's relief is scaled by a gain g (its diffuse re-compensated for the tilt,
``heuristic_maps(relief=g)``; g < 0 flips the height) and three numbers are compared:

- ``best``: the g with the lowest novel-light render RMSE (the truth's answer);
- ``shading``: the g that a first-order shading cue gives. Off the image centre the flash comes in
  at up to 33°, so a relief h shades the photo by about −∇h·l_xy / l_z. The flattened photo Q (the
  heuristic's step 2) is regressed on the pattern D = d log(n_g·l) / dg of the heuristic's height,
  both high-passed, outside the highlight. The albedo is independent of the light, so its share of
  the regression vanishes *on average*; ``albedo`` is that share computed with the true albedo in
  place of Q (what the cue must overcome), ``energy`` the ratio of the albedo's to the true shading's
  high-passed log-variance;
- ``cross``: the g preferred by a cross-position statistic: tile A's maps rendered with tile B's view
  and light against the photo's tile B (per-channel mean, standard deviation and mean absolute
  gradients, sRGB; 150 random pairs of 64² tiles).

    .venv/bin/python benchmarks/bench_relief_cues.py          # about 4 minutes on one thread
"""

from __future__ import annotations

import argparse

import torch

from matforge.eval.metrics import cross_position_statistic as cross_statistic
from matforge.eval.metrics import novel_light_rmse as novel_rmse
from matforge.materials.maps import height_to_normal, luminance
from matforge.simulation.photo import auto_exposure, flash_photo, to_linear
from matforge.materials.procedural import PRESETS, preset
from matforge.methods import heuristic as H
from matforge.render.flash import PAPER, light_and_view, surface_points

GAINS = (-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0)


def _maps(photo: torch.Tensor, g: float):
    """Heuristic maps with relief g (a negative g flips the height, the diffuse compensates either way)."""
    if g >= 0:
        return H.heuristic_maps(photo, settings=PAPER, relief=g)
    m = H.heuristic_maps(photo, settings=PAPER, relief=-g)
    flat = H.heuristic_maps(photo, settings=PAPER, relief=0.0)
    pts = surface_points(*photo.shape[-2:], pixel_centers=PAPER.pixel_centers)
    l, _, _ = light_and_view(pts, PAPER)
    normal = torch.cat([-m.normal[:, :2], m.normal[:, 2:]], dim=1)
    diffuse = (flat.diffuse * l[:, 2:3] / (normal * l).sum(1, keepdim=True).clamp_min(1e-2)).clamp(0, 1)
    return type(m)(diffuse=diffuse, specular=m.specular, roughness=m.roughness, height=1 - m.height, normal=normal)


def _highpass(x: torch.Tensor, w: int) -> torch.Tensor:
    return x - H._gaussian(x, w / 32)


def shading_cue(photo: torch.Tensor, true) -> tuple[float, float, float]:
    """(the regression's gain, the albedo's share of it, albedo-to-shading energy ratio)."""
    w = photo.shape[-1]
    pts = surface_points(w, w, pixel_centers=PAPER.pixel_centers)
    l, _, _ = light_and_view(pts, PAPER)
    a, s_g, r_g = H.fit_highlight(photo, PAPER)
    irr, lobe = H.flat_terms(w, w, torch.tensor([r_g]), PAPER, photo)
    valid = (photo.amax(1, keepdim=True) < H.CLIP_LEVEL).float() * ((s_g * lobe / max(a, 1e-6) / irr) < 0.05).float()
    a_c = ((valid * irr * (photo - s_g * lobe)).sum((-2, -1), keepdim=True)
           / (valid * irr * irr).sum((-2, -1), keepdim=True)).clamp_min(1e-4)
    q = _highpass(torch.log(luminance(photo * a_c / (a_c * irr + s_g * lobe)).clamp_min(1e-4)), w)
    height = H.heuristic_maps(photo, settings=PAPER).height
    scale = H.HEIGHT_RELIEF * w

    def log_shading(g: float) -> torch.Tensor:
        return torch.log((height_to_normal(height, scale * g) * l).sum(1, keepdim=True).clamp_min(1e-3))

    d = _highpass((log_shading(0.05) - log_shading(-0.05)) / 0.1, w)
    albedo = _highpass(torch.log(luminance(true.diffuse).clamp_min(1e-4)), w)
    shading = _highpass(torch.log((true.normal * l).sum(1, keepdim=True).clamp_min(1e-3) / l[:, 2:3]), w)

    def reg(y: torch.Tensor) -> float:
        return float((valid * y * d).sum() / (valid * d * d).sum().clamp_min(1e-12))

    energy = float((valid * albedo ** 2).sum() / (valid * shading ** 2).sum().clamp_min(1e-12))
    return reg(q), reg(albedo), energy


def _stats(y: torch.Tensor) -> torch.Tensor:
    """Per-channel mean, standard deviation and mean absolute x and y gradients of an sRGB image."""
    gx, gy = (y[..., :, 1:] - y[..., :, :-1]).abs(), (y[..., 1:, :] - y[..., :-1, :]).abs()
    return torch.cat([y.mean((-2, -1)), y.std((-2, -1)), gx.mean((-2, -1)), gy.mean((-2, -1))], 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print("material         best  shading  albedo  energy  cross   RMSE at g = " + " ".join(f"{g:g}" for g in GAINS))
    for name in PRESETS:
        true = preset(name, args.size, seed=0)
        photo = to_linear(flash_photo(true, PAPER, curve="srgb", bits=8, seed=0)[0], "srgb")
        exposed = auto_exposure(true, PAPER)
        with torch.no_grad():
            candidates = [_maps(photo, g) for g in GAINS]
            errors = [novel_rmse(m, PAPER, true, exposed) for m in candidates]
            crosses = [cross_statistic(m, photo, stats=_stats) for m in candidates]
            cue, albedo, energy = shading_cue(photo, true)
        best = GAINS[min(range(len(GAINS)), key=errors.__getitem__)]
        cross = GAINS[min(range(len(GAINS)), key=crosses.__getitem__)]
        print(f"{name:16s} {best:5.1f}  {cue:6.2f}  {albedo:6.2f}  {energy:6.0f}  {cross:5.1f}   "
              + " ".join(f"{e:.4f}" for e in errors), flush=True)


if __name__ == "__main__":
    main()
