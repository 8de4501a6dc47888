"""Benchmark: where the heuristic method's novel-light error comes from, and what a single photo can fix.

On the 12 procedural materials (256 px simulated flash photos, as in ``bench_fast_preset.py``), the
novel-light render RMSE (sRGB) of:

1. ``swap``: the heuristic's maps with one map replaced by the truth (diffuse, specular, roughness, normal);
2. ``relief``: the heuristic's normals from its height scaled by a gain (0 = flat normals);
3. ``refine``: per-pixel Adam optimisation of the heuristic's maps (logit offsets, normal-slope offsets)
   against the photo's own re-render (L1), with an L1 penalty λ on the offsets — the most a fit to the
   input view can give;
4. ``cross``: for each relief gain, a cross-position statistic — tile A's maps rendered with tile B's view
   and light vs the photo's tile B (difference of per-channel mean and standard deviation, sRGB) — and
   which gain it prefers.

    .venv/bin/python benchmarks/bench_heuristic_limits.py            # about 5 minutes on one thread
"""

from __future__ import annotations

import argparse

import torch

from matforge.eval.metrics import cross_position_statistic as cross_statistic
from matforge.eval.metrics import novel_light_rmse as novel_rmse
from matforge.materials.maps import MaterialMaps, height_to_normal, normalize
from matforge.simulation.photo import auto_exposure, flash_photo, to_linear
from matforge.materials.procedural import PRESETS, preset
from matforge.methods.heuristic import HEIGHT_RELIEF, heuristic_maps
from matforge.render.flash import PAPER, shade, surface_points

NAMES = ("diffuse", "specular", "roughness", "normal")
GAINS = (0.0, 0.5, 1.0, 2.0)


def refine(h: MaterialMaps, photo: torch.Tensor, lam: float, steps: int = 200) -> MaterialMaps:
    pts = surface_points(*photo.shape[-2:], pixel_centers=PAPER.pixel_centers)
    logit = lambda p: torch.logit(p.clamp(1e-3, 1 - 1e-3))  # noqa: E731
    base = [logit(h.diffuse), logit(h.specular[:, :1]), logit(h.roughness),
            h.normal[:, :1] / h.normal[:, 2:], h.normal[:, 1:2] / h.normal[:, 2:]]
    offsets = [torch.zeros_like(t, requires_grad=True) for t in base]
    opt = torch.optim.Adam(offsets, lr=0.02)

    def maps() -> tuple[torch.Tensor, ...]:
        d, s, r, sx, sy = (b + o for b, o in zip(base, offsets))
        n = normalize(torch.cat([sx, sy, torch.ones_like(sx)], dim=1))
        return torch.sigmoid(d), torch.sigmoid(s), torch.sigmoid(r), n

    for _ in range(steps):
        loss = (shade(*maps(), pts, PAPER) - photo).abs().mean()
        loss = loss + lam * sum(o.abs().mean() for o in offsets)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        d, s, r, n = maps()
        return MaterialMaps(diffuse=d, specular=s, roughness=r, normal=n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    sums: dict[str, float] = {}
    print("material         heur    " + "  ".join(f"true{n[0].upper()}" for n in NAMES) + "  "
          + "  ".join(f"g{g:g}" for g in GAINS) + "  ref0.1  ref0  cross-best")
    for name in PRESETS:
        true = preset(name, args.size, seed=0)
        photo = to_linear(flash_photo(true, PAPER, curve="srgb", bits=8, seed=0)[0], "srgb")
        exposed = auto_exposure(true, PAPER)
        h = heuristic_maps(photo, settings=PAPER)
        row = {"heur": novel_rmse(h, PAPER, true, exposed)}
        # The swaps use the heuristic made with the photo's exposed settings, on the truth's scale.
        h_exposed = heuristic_maps(photo, settings=exposed)
        for n in NAMES:
            parts = {k: getattr(h_exposed, k) for k in NAMES}
            parts[n] = getattr(true, n)
            row[f"true_{n}"] = novel_rmse(MaterialMaps(**parts), exposed, true, exposed)
        crosses = []
        for g in GAINS:
            normal = height_to_normal(h.height, HEIGHT_RELIEF * args.size * g)
            m = MaterialMaps(diffuse=h.diffuse, specular=h.specular, roughness=h.roughness, normal=normal)
            row[f"gain_{g:g}"] = novel_rmse(m, PAPER, true, exposed)
            crosses.append(cross_statistic(m, photo))
        row["refine_0.1"] = novel_rmse(refine(h, photo, 0.1), PAPER, true, exposed)
        row["refine_0"] = novel_rmse(refine(h, photo, 0.0), PAPER, true, exposed)
        best = GAINS[min(range(len(GAINS)), key=crosses.__getitem__)]
        for k, v in row.items():
            sums[k] = sums.get(k, 0.0) + v
        print(f"{name:16s} " + "  ".join(f"{v:.4f}" for v in row.values()) + f"  {best:g}", flush=True)
    print("mean             " + "  ".join(f"{v / len(PRESETS):.4f}" for v in sums.values()))


if __name__ == "__main__":
    main()
