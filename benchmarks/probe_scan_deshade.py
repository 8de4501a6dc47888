"""Probe: how much of the raw scan's albedo error is the lamp's shading of the relief?

For every case of a scan suite: the albedo error (linear RMSE after one least-squares gain, as the scan
bench scores it) of the raw scan (decoded with the reference γ 2.2), of the raw scan divided by the shading
n · l / l_z of the scanner's lamp (its central direction, as the ``relief`` and ``classical`` baselines are
told it) on the photo capture's relief prior's normals at each height factor of ``--scales``, and on the
*true* normals (an oracle: the most a single scan's deshading can give). The flatbed issue asks for the
albedo 40% below the raw scan's.

    .venv/bin/python benchmarks/probe_scan_deshade.py --suite scans-supertuxkart --scales 0.375,1
    .venv/bin/python benchmarks/probe_scan_deshade.py --suite scans-procedural --scales 0.375,1
"""

from __future__ import annotations

import dataclasses
import torch

from matforge.eval.scans import lamp_deshaded, raw_maps, scan_errors, scan_suite
from matforge.materials.maps import height_to_normal
from matforge.methods.relief.infer import learned_height

from _suite_args import print_case_row, print_mean_row, scan_suite_parser  # noqa: E402  (beside this script)


def main() -> None:
    ap = scan_suite_parser(__doc__)
    ap.add_argument("--scales", default="0.375,1", help="factors on the prior's height (comma-separated)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    scales = [float(v) for v in a.scales.split(",")]
    rows = []
    for c in scan_suite(a.suite, size=a.size):
        maps, settings = raw_maps(c.scan), c.scanner.settings()
        raw = maps.diffuse

        def albedo_error(diffuse: torch.Tensor, maps=maps, c=c) -> float:
            # scored as the scan bench scores albedo (over the opaque part, after one gain)
            return scan_errors(dataclasses.replace(maps, diffuse=diffuse), c.maps)["albedo_rmse"]

        z = learned_height(raw, settings)
        row = {"raw": albedo_error(raw)}
        for k in scales:
            row[f"prior x{k:g}"] = albedo_error(lamp_deshaded(raw, height_to_normal(k * z, scale=1.0), c.scanner))
        row["true normal"] = albedo_error(lamp_deshaded(raw, c.maps.normal, c.scanner))
        rows.append(row)
        print_case_row(c.name, row)
    print_mean_row(rows)


if __name__ == "__main__":
    main()
