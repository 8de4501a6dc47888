"""Probe: what a scanner calibration from a scanned grey scale adds to the albedo.

For every case of a scan suite, the case's scanner also scans a Kodak Q-13-like grey scale, saved losslessly as
the calibration asks, with its own noise (:meth:`matforge.eval.scans.ScanCase.calibration`), and
:func:`~matforge.methods.flatbed.calibration.calibrate` fits the scanner's tone curves, white balance and
sharpening from it. The case's scan is scored with and without it: the raw scan decoded with the reference γ (the
bench's ``raw``), the same scan with the calibration's sharpening undone and linearised by its curves (``raw,
calibrated``: the calibration alone, ``raw+cal`` in the bench, the base of the row after it), and a shipped model's
albedo (``--kind``) without and with the calibration (its sharpening undone before the model, the albedo from the
calibrated scan; ``flatbed-lamp+cal`` and the like in the bench). Scored as ``matforge bench`` scores albedo (linear
RMSE over the opaque part after one least-squares gain); beside them the model's normal error without and with the
calibration, and the fitted sharpening amount beside the scanner's own.

    .venv/bin/python benchmarks/probe_scan_calibration.py --suite scans-supertuxkart --kind lamp
    .venv/bin/python benchmarks/probe_scan_calibration.py --suite scans-procedural --kind ship
"""

from __future__ import annotations

import dataclasses

import torch

from matforge.eval.scans import calibrated_case, raw_albedo, scan_errors, scan_suite
from matforge.methods.flatbed.infer import estimate

from _suite_args import (add_model_kind, kind_model, print_case_row, print_mean_row,  # noqa: E402  (beside this script)
                         scan_suite_parser)

#: The columns that are albedo errors (the mean line gives their change against the raw scan's).
ALBEDO_COLUMNS = ("raw", "raw, calibrated", "model", "model, calibrated")


def main() -> None:
    a = add_model_kind(scan_suite_parser(__doc__)).parse_args()
    torch.set_num_threads(1)
    model = kind_model(a)
    rows = []
    for c in scan_suite(a.suite, size=a.size):
        k = calibrated_case(c)
        lamp = c.scanner.lamp_side

        def error(diffuse: torch.Tensor, maps, c=c) -> float:
            return scan_errors(dataclasses.replace(maps, diffuse=diffuse), c.maps)["albedo_rmse"]

        maps, _ = estimate(model, c.scan, lamp=lamp, backlit=c.backlit if a.kind == "backlit" else None)
        cal_maps, _ = estimate(model, k.scan, lamp=lamp, backlit=k.backlit if a.kind == "backlit" else None,
                               calibration=k.calibrated)
        row = {"raw": error(raw_albedo(c.scan), maps),
               "raw, calibrated": error(raw_albedo(k.scan, k.calibrated), maps),
               "model": error(maps.diffuse, maps), "model, calibrated": error(cal_maps.diffuse, cal_maps),
               "normal °": scan_errors(maps, c.maps)["normal_deg"],
               "normal °, calibrated": scan_errors(cal_maps, c.maps)["normal_deg"],
               "sharpen": k.calibrated.sharpen, "scanner's": c.scanner.sharpen}
        rows.append(row)
        print_case_row(c.name, row)
    print_mean_row(rows, compared=ALBEDO_COLUMNS)


if __name__ == "__main__":
    main()
