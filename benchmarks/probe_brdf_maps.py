"""Probe: do the default capture's specular and roughness maps follow the truth's pattern?

The default capture fits the specular and the roughness as global functions of the height and the
diffuse at each pixel (``fitted`` groups ``specular_detail``, ``roughness_detail``). For every case of a
suite: the correlation of the fitted roughness map with the true one (and of the specular with the true
specular's channel mean; ``nan`` where either is constant), the roughness map's spread (standard
deviation), and the roughness MAE against the truth with the maps that follow and with one fitted value
each (``fitted`` without the two groups).

    .venv/bin/python benchmarks/probe_brdf_maps.py --suite supertuxkart --threads 2
"""

from __future__ import annotations

import math
import statistics

import torch

from matforge.methods.stationary import DEFAULT_FITTED, StationaryConfig, stationary_maps

from _suite_args import suite_cases, suite_parser  # noqa: E402  (beside this script)

ONE_VALUE = tuple(g for g in DEFAULT_FITTED if g not in ("specular_detail", "roughness_detail"))


def correlation(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.flatten() - a.mean(), b.flatten() - b.mean()
    d = float(a.norm() * b.norm())
    return float((a * b).sum()) / d if d > 1e-9 else math.nan


def main() -> None:
    args = suite_parser(__doc__).parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for case in suite_cases(args):
        m = stationary_maps(case.photo, settings=case.settings)
        one = stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(fitted=ONE_VALUE))
        t = case.maps
        row = {"rough_corr": correlation(m.roughness, t.roughness),
               "spec_corr": correlation(m.specular, t.specular.mean(1, keepdim=True)),
               "rough_std": float(m.roughness.std()),
               "rough_mae": float((m.roughness - t.roughness).abs().mean()),
               "rough_mae_one_value": float((one.roughness - t.roughness).abs().mean())}
        rows.append(row)
        print(f"{case.name:28s} " + "  ".join(f"{k} {v:+.3f}" for k, v in row.items()), flush=True)
    inside_out = sum(r["rough_corr"] < 0 for r in rows)
    print(f"mean roughness MAE {statistics.mean(r['rough_mae'] for r in rows):.3f} (one value "
          f"{statistics.mean(r['rough_mae_one_value'] for r in rows):.3f}); roughness pattern inside out on "
          f"{inside_out}/{len(rows)}")


if __name__ == "__main__":
    main()
