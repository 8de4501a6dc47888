"""Probe: where should a flatbed model's albedo come from?

For every case of a scan suite, one run of a flatbed model (the shipped one for a scan alone, for a told lamp
or for back-lit scans, or ``--model``), then its albedo from each source of
:data:`matforge.methods.flatbed.infer.ALBEDO_SOURCES`, all with that run's opacity and normals: the delighting
network's output (``delit``, the supplementary's), the scan itself (``scan``) and the scan with the told lamp's
shading of the estimated relief divided out (``deshaded``); beside them the raw scan (the bench's ``raw``
baseline) and, as an oracle, the scan deshaded with the case's true lamp elevation. Scored as ``matforge bench``
scores albedo (linear RMSE over the opaque part after one least-squares gain).

    .venv/bin/python benchmarks/probe_scan_albedo_source.py --suite scans-supertuxkart --kind lamp
    .venv/bin/python benchmarks/probe_scan_albedo_source.py --suite scans-procedural --kind ship
"""

from __future__ import annotations

import dataclasses
import torch

from matforge.eval.scans import raw_albedo, scan_errors, scan_suite
from matforge.methods.flatbed.estimator import albedo_from_delit
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.scanners import lamp_deshaded, told_scanner

from _suite_args import (add_model_kind, kind_model, print_case_row, print_mean_row,  # noqa: E402  (beside this script)
                         scan_suite_parser)


def main() -> None:
    a = add_model_kind(scan_suite_parser(__doc__)).parse_args()
    torch.set_num_threads(1)
    model = kind_model(a)
    rows = []
    for c in scan_suite(a.suite, size=a.size):
        backlit = c.backlit if a.kind == "backlit" else None
        maps, _ = estimate(model, c.scan, lamp=c.scanner.lamp_side, backlit=backlit, albedo="delit")

        def error(diffuse: torch.Tensor, maps=maps, c=c) -> float:
            return scan_errors(dataclasses.replace(maps, diffuse=diffuse), c.maps)["albedo_rmse"]

        scan_albedo = albedo_from_delit(c.scan, maps.opacity, model.gamma)
        row = {"raw": error(raw_albedo(c.scan)), "delit": error(maps.diffuse), "scan": error(scan_albedo)}
        row["deshaded"] = error(lamp_deshaded(scan_albedo, maps.normal, told_scanner(c.scanner.lamp_side)))
        row["deshaded, true elevation"] = error(lamp_deshaded(scan_albedo, maps.normal, c.scanner))
        rows.append(row)
        print_case_row(c.name, row)
    print_mean_row(rows)


if __name__ == "__main__":
    main()
