"""The README's flatbed figure: a material no training run drew, scanned, delit, estimated and relit.

    .venv/bin/python benchmarks/figure_flatbed.py --lamp --size 128 [--model PATH] [--family leather] [-o docs/images/flatbed_unseen.png]
    .venv/bin/python benchmarks/figure_flatbed.py --lamp --turned --calibrated --family bricks --size 128 \
        -o docs/images/flatbed_turned.png

Rows: the truth, then the estimate (of the shipped model for a scan alone, or with ``--lamp`` of the one for a
told lamp, told the scanner's side), and with ``--turned`` a third: the same model given the scans of the sample
turned by 90°, 180° and 270° too (registered, ``matforge scan --turned``). ``--calibrated``: the scanner's
calibration from its scan of a grey scale is used, as ``matforge scan --calibration`` uses it.
Columns: the scan (the named scanner ``--scanner``), the delighting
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
from matforge.methods.flatbed.calibration import calibrate, grey_scale_maps
from matforge.methods.flatbed.scanners import SCANNERS, diffuse_scan, directional_scan, unsharpen
from matforge.methods.flatbed.turns import estimate_turned, turned_scan
from matforge.render.flash import SCANNER
from matforge.render.thin_layer import thin_layer_reflection


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", type=Path, default=None)
    p.add_argument("--lamp", action="store_true", help="tell the model the scanner's lamp side (matforge scan --lamp)")
    p.add_argument("--turned", action="store_true", help="a third row from the scan and its three turns")
    p.add_argument("--calibrated", action="store_true", help="the scanner calibrated from a grey scale")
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
    cal = None
    if a.calibrated:
        chart = directional_scan(grey_scale_maps(96, 1024), scanner.replace(jpeg_quality=0),
                                 torch.Generator().manual_seed(1))
        cal = calibrate(chart)
    prepared = scan if cal is None else unsharpen(scan, cal.sharpen)
    lamp = scanner.lamp_side if a.lamp or a.turned else None
    est, extra = estimate(model, prepared, lamp=lamp, calibration=cal)
    side = SCANNER.replace(light_direction=(-0.819, 0.0, 0.574), exposure=0.0)

    def row(maps, delit):
        relit = linear_to_srgb(thin_layer_reflection(maps, side).clamp(0, 1))[0]
        return [scan[0], delit[0], linear_to_srgb(maps.diffuse.clamp(0, 1))[0], 0.5 * maps.normal[0] + 0.5,
                maps.roughness[0], maps.opacity[0] if maps.opacity is not None else torch.ones_like(maps.roughness[0]),
                relit]

    rows = [row(truth, diffuse_scan(truth, mode="analytic")), row(est, extra["delit"])]
    results = [("estimate", est), ("raw scan", raw_maps(scan))]
    if a.turned:
        turned = [turned_scan(truth, scanner, k, torch.Generator().manual_seed(HELD_OUT_SEED + a.index + k))
                  for k in (1, 2, 3)]
        turned = [t if cal is None else unsharpen(t, cal.sharpen) for t in turned]
        four, four_extra, _ = estimate_turned(model, prepared, turned, lamp=lamp, calibration=cal)
        rows.append(row(four, four_extra["delit"]))
        results.insert(1, ("with three turned scans", four))
    grid = image_grid(rows)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(a.out, grid)
    for name, maps in results:
        e = scan_errors(maps, truth)
        print(f"{name}: albedo RMSE {e['albedo_rmse']:.4f}, normal {e['normal_deg']:.2f}°, "
              f"roughness MAE {e['roughness_mae']:.4f}, BRDF render RMSE {e['brdf_rmse']:.4f}")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
