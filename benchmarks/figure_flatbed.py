"""The README's flatbed figure: a material no training run drew, scanned, delit, estimated and relit.

    .venv/bin/python benchmarks/figure_flatbed.py --lamp --size 128 [--model PATH] [--family leather] [-o docs/images/flatbed_unseen.png]

Rows: the truth, then the estimate (of the shipped model for a scan alone, or with ``--lamp`` of the one for a
told lamp, told the scanner's side). Columns: the scan (the named scanner ``--scanner``), the delighting
output (estimate row; the true diffuse scan O · A in the truth row), the albedo, the normal, the roughness,
the opacity, and a render under a lamp the scanner never had (35° elevation from the image's left).
The material is procedural (seed 10^6 + ``--index``, the scan suites' held-out range), so the figure holds
no third-party content. Prints the scan errors of the estimate and of the raw scan.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from matforge.eval.scans import HELD_OUT_SEED, raw_maps, scan_errors
from matforge.io.figures import image_grid, write_png
from matforge.materials.maps import linear_to_srgb
from matforge.methods.flatbed.families import generate_material
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import load_model
from matforge.methods.flatbed.scanners import SCANNERS, diffuse_scan, directional_scan
from matforge.render.flash import SCANNER
from matforge.render.thin_layer import thin_layer_reflection


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", type=Path, default=None)
    p.add_argument("--lamp", action="store_true", help="tell the model the scanner's lamp side (matforge scan --lamp)")
    p.add_argument("--family", default="leather")
    p.add_argument("--index", type=int, default=3)
    p.add_argument("--scanner", default="ccd_photo")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("-o", "--out", type=Path, default=Path("docs/images/flatbed_unseen.png"))
    a = p.parse_args()
    truth = generate_material(a.family, a.size, HELD_OUT_SEED + a.index)
    scanner = SCANNERS[a.scanner]
    scan = directional_scan(truth, scanner, torch.Generator().manual_seed(HELD_OUT_SEED + a.index))
    model = load_model(a.model, lamp=a.lamp)
    est, extra = estimate(model, scan, lamp=scanner.lamp_side if a.lamp else None)
    side = SCANNER.replace(light_direction=(-0.819, 0.0, 0.574), exposure=0.0)

    def row(maps, delit):
        relit = linear_to_srgb(thin_layer_reflection(maps, side).clamp(0, 1))[0]
        return [scan[0], delit[0], linear_to_srgb(maps.diffuse.clamp(0, 1))[0], 0.5 * maps.normal[0] + 0.5,
                maps.roughness[0], maps.opacity[0] if maps.opacity is not None else torch.ones_like(maps.roughness[0]),
                relit]

    grid = image_grid([row(truth, diffuse_scan(truth, mode="analytic")), row(est, extra["delit"])])
    a.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(a.out, grid)
    for name, maps in (("estimate", est), ("raw scan", raw_maps(scan))):
        e = scan_errors(maps, truth)
        print(f"{name}: albedo RMSE {e['albedo_rmse']:.4f}, normal {e['normal_deg']:.2f}°, "
              f"roughness MAE {e['roughness_mae']:.4f}, BRDF render RMSE {e['brdf_rmse']:.4f}")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
