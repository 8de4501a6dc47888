"""Probe: where does ``--tileable`` cost novel-light error, and does another way of tiling cost less?

For every case of a suite, the default capture (200 steps) and its novel-light render RMSE, then the
same maps made seamless in several ways:

- ``all``: :func:`matforge.sizing.make_tileable` (every map's periodic component), what ``--tileable`` does;
- ``only <map>``: one map's periodic component, the others as captured (where the cost comes from);
- ``normal of height``: the height's periodic component and the normal re-derived from it, the other maps'
  periodic components (keeps normal and height one surface);
- ``true diffuse``: the captured maps with the true diffuse in place of theirs (does the captured diffuse
  make up for an error in the other maps?), and the true maps' mean lean (their mean normal's angle);
- ``tilt`` / ``tilt, all``: the capture fitted with a global tilt (``fitted`` group ``"tilt"``), and tiled.

    .venv/bin/python benchmarks/probe_tileable.py --suite glmark2 --size 128
"""

from __future__ import annotations

import math
import statistics

import torch

from matforge.eval.metrics import render_errors, seam_scores
from matforge.eval.suites import load_suite
from matforge.materials.maps import MaterialMaps, height_to_normal
from matforge.methods.stationary import DEFAULT_FITTED, StationaryConfig, stationary_maps
from matforge.sizing import make_tileable, periodic_component

from _suite_args import suite_parser  # noqa: E402  (beside this script)


def rmse(maps, case) -> float:
    return render_errors(maps, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"]


def only(maps: MaterialMaps, name: str) -> MaterialMaps:
    tiled = make_tileable(maps)
    kw = {k: (getattr(tiled, k) if k == name else v) for k, v in maps.items()}
    return MaterialMaps(**kw, extra=maps.extra)


def normal_of_height(maps: MaterialMaps) -> MaterialMaps:
    tiled = make_tileable(maps)
    span = float(maps.extra["height_scale"])
    h = periodic_component(maps.height)
    kw = {k: v for k, v in tiled.items()}
    kw["normal"] = height_to_normal(h * span, scale=1.0, mode="periodic")
    lo, hi = float(h.min()), float(h.max())
    kw["height"] = (h - lo) / max(hi - lo, 1e-6)
    return MaterialMaps(**kw, extra=maps.extra)


def main() -> None:
    args = suite_parser(__doc__).parse_args()
    torch.set_num_threads(args.threads)
    cases = load_suite(args.suite, size=args.size, seed=args.seed)
    rows = []
    for case in cases:
        maps = stationary_maps(case.photo, settings=case.settings)
        variants = {"captured": maps, "all": make_tileable(maps), "normal of height": normal_of_height(maps)}
        variants.update({f"only {k}": only(maps, k) for k in maps.names()})
        variants["true diffuse"] = MaterialMaps(**{**dict(maps.items()), "diffuse": case.maps.diffuse},
                                                extra=maps.extra)
        tilted = stationary_maps(case.photo, settings=case.settings,
                                 config=StationaryConfig(fitted=DEFAULT_FITTED + ("tilt",)))
        variants.update({"tilt": tilted, "tilt, all": make_tileable(tilted)})
        row = {k: rmse(m, case) for k, m in variants.items()}
        n = case.maps.normal.mean((0, 2, 3))
        row["true lean deg"] = math.degrees(math.atan2(float(n[:2].norm()), float(n[2])))
        row["seam normal of height"] = max(seam_scores(variants["normal of height"]).values())
        rows.append(row)
        print(case.name, " ".join(f"{k} {v:.4f}" for k, v in row.items()), flush=True)
    print("mean", " ".join(f"{k} {statistics.mean(r[k] for r in rows):.4f}" for k in rows[0]))
    base = statistics.mean(r["captured"] for r in rows)
    print("vs captured", " ".join(f"{k} {statistics.mean(r[k] for r in rows) / base - 1:+.1%}" for k in rows[0]
                                  if not k.startswith(("seam", "true lean"))))


if __name__ == "__main__":
    main()
