"""Probe: does the photo capture's learned relief prior read a flatbed scan's normals better than the flatbed model?

The relief prior (:mod:`matforge.methods.relief`) is given, beside the photo, the direction toward the
light at every pixel; a scanner's lamp is one direction for the whole scan (its central direction,
:meth:`~matforge.methods.flatbed.scanners.Scanner.settings`: directional light, orthographic view). For
every case of a scan suite: the mean normal angle (degrees) of a flat normal, of the prior's normals
from the scan (decoded with the reference γ 2.2, as the raw baseline) with the scanner's lamp, the same
with the lamp mirrored (a check of the direction convention: it must be worse), and of the flatbed
model's normals (``--model``, default the shipped one), with the correlation of the model's (N_x, N_y)
with the truth's (mean of the two; negative: the relief read inside out) and the ratio of their
standard deviations (how much relief it commits to).

    .venv/bin/python benchmarks/probe_scan_relief.py --suite scans-procedural
    .venv/bin/python benchmarks/probe_scan_relief.py --suite scans-supertuxkart
"""

from __future__ import annotations

import statistics

import torch

from matforge.eval.metrics import angular_error_deg
from matforge.eval.scans import raw_albedo, scan_suite
from matforge.materials.maps import height_to_normal
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import load_model
from matforge.methods.relief.infer import learned_height

from _suite_args import scan_suite_parser  # noqa: E402  (beside this script)


def correlation(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).mean() / ((a * a).mean() * (b * b).mean()).sqrt().clamp_min(1e-12))


def main() -> None:
    ap = scan_suite_parser(__doc__)
    ap.add_argument("--model", default=None)
    ap.add_argument("--scales", default="1", help="factors on the prior's height (comma-separated)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    model = load_model(a.model)
    scales = [float(v) for v in a.scales.split(",")]
    rows = []
    for c in scan_suite(a.suite, size=a.size):
        truth = c.maps.normal
        photo = raw_albedo(c.scan)
        mirrored = c.scanner.replace(azimuth_deg=(c.scanner.azimuth_deg + 180.0) % 360.0)

        def prior(scanner, k: float = 1.0, photo=photo, truth=truth) -> float:
            z = learned_height(photo, scanner.settings())
            return float(angular_error_deg(height_to_normal(k * z, scale=1.0), truth).mean())

        flat = torch.zeros_like(truth)
        flat[:, 2] = 1.0
        n = estimate(model, c.scan)[0].normal
        row = {"flat": float(angular_error_deg(flat, truth).mean()),
               **{f"prior x{k:g}": prior(c.scanner, k) for k in scales}, "mirror": prior(mirrored),
               "model": float(angular_error_deg(n, truth).mean()),
               "model corr": 0.5 * (correlation(n[:, 0], truth[:, 0]) + correlation(n[:, 1], truth[:, 1])),
               "model amp": float(n[:, :2].std() / truth[:, :2].std().clamp_min(1e-12))}
        if not rows:
            print(f"{'case':36s} " + " ".join(f"{k:>9s}" for k in row))
        rows.append(row)
        print(f"{c.name[:36]:36s} " + " ".join(f"{v:9.2f}" for v in row.values()), flush=True)
    print(f"{'mean':36s} " + " ".join(f"{statistics.mean(r[k] for r in rows):9.2f}" for k in rows[0]))


if __name__ == "__main__":
    main()
