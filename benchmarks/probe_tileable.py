"""Probe: where does ``--tileable`` cost novel-light error, and does another way of tiling cost less?

For every case of a suite, the default capture (200 steps) and its novel-light render RMSE, then the
same maps made seamless in several ways:

- ``all``: :func:`matforge.sizing.make_tileable` (every map's periodic component within
  :data:`~matforge.sizing.TILE_BAND` of the borders), what ``--tileable`` does;
- ``band <b>``: the same with the correction faded out beyond ``b`` of each side (``band full``: Moisan's
  correction everywhere, ``--tileable`` until session 20), and for each the correction's own gradient in
  the 1/16 of each side along the borders over the maps' (diffuse and normal, the largest): the narrower the
  band, the steeper the fade, the more a tiled preview may show a frame;
- ``only <map>``: one map's periodic component, the others as captured (where the cost comes from);
- ``normal of height``: the height's periodic component and the normal re-derived from it, the other maps'
  periodic components (keeps normal and height one surface);
- ``true diffuse``: the captured maps with the true diffuse in place of theirs (does the captured diffuse
  make up for an error in the other maps?), and the true maps' mean lean (their mean normal's angle);
- ``tilt`` / ``tilt, all``: the capture fitted with a global tilt (``fitted`` group ``"tilt"``), and tiled
  (with ``--tilt``: a second capture per case).

    .venv/bin/python benchmarks/probe_tileable.py --suite supertuxkart            # ~6 min, 1 thread
    .venv/bin/python benchmarks/probe_tileable.py --suite glmark2 --size 128 --tilt
"""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import torch

from matforge.eval.metrics import render_errors, seam_scores
from matforge.eval.suites import load_suite
from matforge.materials.maps import MaterialMaps, height_to_normal
from matforge.methods.stationary import DEFAULT_FITTED, StationaryConfig, stationary_maps
from matforge.sizing import TILE_BAND, make_tileable, periodic_component

from _suite_args import suite_parser, suite_stem, write_record  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent
BANDS = (None, 0.25, TILE_BAND, 0.0625)


def rmse(maps, case) -> float:
    return render_errors(maps, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"]


def only(maps: MaterialMaps, name: str) -> MaterialMaps:
    tiled = make_tileable(maps)
    kw = {k: (getattr(tiled, k) if k == name else v) for k, v in maps.items()}
    return MaterialMaps(**kw, extra=maps.extra)


def _grad2(x: torch.Tensor) -> torch.Tensor:
    gy = torch.nn.functional.pad(x[..., 1:, :] - x[..., :-1, :], (0, 0, 0, 1))
    gx = torch.nn.functional.pad(x[..., :, 1:] - x[..., :, :-1], (0, 1, 0, 0))
    return (gx ** 2 + gy ** 2).sum(1, keepdim=True)


def border_gradient(maps: MaterialMaps, tiled: MaterialMaps) -> float:
    """The tiling correction's RMS gradient over the maps' own, in the 1/16 of each side along the borders;
    the largest of the diffuse's and the normal's."""
    _, h, w = maps.shape
    near = [torch.minimum(torch.arange(n), n - 1 - torch.arange(n)) < n / 16 for n in (h, w)]
    zone = (near[0].view(-1, 1) | near[1].view(1, -1)).to(maps.diffuse.dtype)
    return max(float(((_grad2(getattr(maps, k) - getattr(tiled, k)) * zone).sum()
                      / (_grad2(getattr(maps, k)) * zone).sum().clamp_min(1e-12)).sqrt()) for k in ("diffuse", "normal"))


def normal_of_height(maps: MaterialMaps) -> MaterialMaps:
    tiled = make_tileable(maps)
    span = float(maps.extra["height_scale"])
    h = periodic_component(maps.height, TILE_BAND)
    kw = {k: v for k, v in tiled.items()}
    kw["normal"] = height_to_normal(h * span, scale=1.0, mode="periodic")
    lo, hi = float(h.min()), float(h.max())
    kw["height"] = (h - lo) / max(hi - lo, 1e-6)
    return MaterialMaps(**kw, extra=maps.extra)


def main() -> None:
    ap = suite_parser(__doc__)
    ap.add_argument("--tilt", action="store_true", help="also the capture with a fitted global tilt (twice the time)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cases = load_suite(args.suite, size=args.size, seed=args.seed)
    rows = []
    for case in cases:
        maps = stationary_maps(case.photo, settings=case.settings)
        variants = {"captured": maps, "all": make_tileable(maps), "normal of height": normal_of_height(maps)}
        bands = {f"band {'full' if b is None else f'{b:g}'}": make_tileable(maps, b) for b in BANDS}
        variants.update(bands)
        variants.update({f"only {k}": only(maps, k) for k in maps.names()})
        variants["true diffuse"] = MaterialMaps(**{**dict(maps.items()), "diffuse": case.maps.diffuse},
                                                extra=maps.extra)
        if args.tilt:
            tilted = stationary_maps(case.photo, settings=case.settings,
                                     config=StationaryConfig(fitted=DEFAULT_FITTED + ("tilt",)))
            variants.update({"tilt": tilted, "tilt, all": make_tileable(tilted)})
        row = {k: rmse(m, case) for k, m in variants.items()}
        row.update({f"border gradient {k}": border_gradient(maps, t) for k, t in bands.items()})
        row["worst seam all"] = max(seam_scores(variants["all"]).values())
        n = case.maps.normal.mean((0, 2, 3))
        row["true lean deg"] = math.degrees(math.atan2(float(n[:2].norm()), float(n[2])))
        row["seam normal of height"] = max(seam_scores(variants["normal of height"]).values())
        rows.append(row)
        print(case.name, " ".join(f"{k} {v:.4f}" for k, v in row.items()), flush=True)
    means = {k: statistics.mean(r[k] for r in rows) for k in rows[0]}
    print("mean", " ".join(f"{k} {v:.4f}" for k, v in means.items()))
    base = means["captured"]
    vs = {k: v / base - 1 for k, v in means.items() if not k.startswith(("seam", "worst seam", "true lean", "border"))}
    print("vs captured", " ".join(f"{k} {v:+.1%}" for k, v in vs.items()))
    print("worst seam (all)", f"{max(r['worst seam all'] for r in rows):.2f}", "; largest border gradient",
          " ".join(f"{k[16:]} {max(r[k] for r in rows):.3f}" for k in rows[0] if k.startswith("border gradient")))
    stem = suite_stem(args)
    write_record(HERE / "results" / f"probe_tileable_{stem}.json", "probe_tileable.py", args,
                 summary={"mean": means, "vs_captured": vs}, cases=rows)


if __name__ == "__main__":
    main()
