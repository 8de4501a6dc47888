"""Probe: what a scanner calibration from a scanned grey scale adds to the albedo.

For every case of a scan suite, the case's scanner also scans a Kodak Q-13-like grey scale
(:func:`matforge.methods.flatbed.calibration.grey_scale_maps`, 1024 x 96 px, saved losslessly as the calibration
asks; its own noise), :func:`~matforge.methods.flatbed.calibration.calibrate` fits the scanner's tone curves,
white balance and sharpening from it, and the case's scan is scored with and without it: the raw scan decoded
with the reference γ (the bench's ``raw``), the same scan with the calibration's sharpening undone and
linearised by its curves (``raw, calibrated``: the calibration alone, the base of the row after it), and a
shipped model's albedo (``--kind``) without and with the calibration (its sharpening undone before the model,
the albedo from the calibrated scan). Scored as ``matforge bench`` scores albedo (linear RMSE over the opaque
part after one least-squares gain); beside them the model's normal error without and with the calibration, and
the fitted sharpening amount beside the scanner's own (the mean line's percentages are against the raw albedo's,
meaningful for the albedo columns only).

    .venv/bin/python benchmarks/probe_scan_calibration.py --suite scans-supertuxkart --kind lamp
    .venv/bin/python benchmarks/probe_scan_calibration.py --suite scans-procedural --kind ship
"""

from __future__ import annotations

import dataclasses

import torch

from matforge.eval.scans import raw_albedo, scan_errors, scan_suite
from matforge.methods.flatbed.calibration import calibrate, grey_scale_maps
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import load_model
from matforge.methods.flatbed.scanners import directional_scan, unsharpen

from _suite_args import print_case_row, print_mean_row, scan_suite_parser  # noqa: E402  (beside this script)

#: The grey scale's scan (height, width): 20 steps of about 51 px, as a strip scanned at 130 dpi.
CHART_SIZE = (96, 1024)


def main() -> None:
    ap = scan_suite_parser(__doc__)
    ap.add_argument("--kind", default="lamp", choices=["ship", "lamp", "backlit"],
                    help="the shipped model for a scan alone, for a told lamp, or for back-lit scans (given them)")
    ap.add_argument("--model", default=None, help="a model.safetensors instead of the shipped one of --kind")
    a = ap.parse_args()
    torch.set_num_threads(1)
    model = load_model(a.model, backlit=a.kind == "backlit", lamp=a.kind == "lamp")
    chart = grey_scale_maps(*CHART_SIZE)
    rows = []
    for i, c in enumerate(scan_suite(a.suite, size=a.size)):
        # the calibration's own scan, lossless (JPEG's ringing at the steps' edges would read as sharpening)
        target = directional_scan(chart, c.scanner.replace(jpeg_quality=0), gen=torch.Generator().manual_seed(7 + i))
        cal = calibrate(target)
        backlit = c.backlit if a.kind == "backlit" else None
        plain = unsharpen(c.scan, cal.sharpen)
        lamp = c.scanner.lamp_side

        def error(diffuse: torch.Tensor, maps, c=c) -> float:
            return scan_errors(dataclasses.replace(maps, diffuse=diffuse), c.maps)["albedo_rmse"]

        maps, _ = estimate(model, c.scan, lamp=lamp, backlit=backlit)
        plain_backlit = None if backlit is None else unsharpen(backlit, cal.sharpen)
        cal_maps, _ = estimate(model, plain, lamp=lamp, backlit=plain_backlit, calibration=cal)
        row = {"raw": error(raw_albedo(c.scan), maps), "raw, calibrated": error(cal.linearise(plain), maps),
               "model": error(maps.diffuse, maps), "model, calibrated": error(cal_maps.diffuse, cal_maps),
               "normal °": scan_errors(maps, c.maps)["normal_deg"],
               "normal °, calibrated": scan_errors(cal_maps, c.maps)["normal_deg"],
               "sharpen": cal.sharpen, "scanner's": c.scanner.sharpen}
        rows.append(row)
        print_case_row(c.name, row)
    print_mean_row(rows)


if __name__ == "__main__":
    main()
