"""Probe: what makes a raw flatbed scan differ from the albedo, one scanner effect at a time.

    .venv/bin/python benchmarks/probe_scan_error_sources.py [--size 128]

For the 16 held-out materials of the ``scans-procedural`` suite (seeds from 10^6), the raw-scan baseline's
albedo RMSE (linear, after one gain per image: :func:`matforge.eval.scans.scan_errors`) under an ideal
scanner (directional lamp at 55°, γ 2.2, nothing else), the same without specular reflection, then the
ideal scanner with one effect added, then each named scanner. Says which effects a delighting model has
to undo to beat the raw scan.
"""

from __future__ import annotations

import argparse

from matforge.eval.scans import HELD_OUT_SEED, _thin, raw_maps, scan_errors
from matforge.methods.flatbed.families import ALL_FAMILIES, generate_material
from matforge.methods.flatbed.scanners import SCANNERS, Scanner, directional_scan


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--size", type=int, default=128)
    a = p.parse_args()
    mats = [_thin(generate_material(f, a.size, HELD_OUT_SEED + i)) for i, f in enumerate(ALL_FAMILIES * 2)]
    ideal = Scanner("ideal", elevation_deg=55.0, gamma=2.2)
    variants = {"ideal: shading + specular": ideal, "gamma 1.8": ideal.replace(gamma=1.8),
                "gamma 2.4": ideal.replace(gamma=2.4), "sRGB curve": ideal.replace(tone="srgb"),
                "cast 5600 K": ideal.replace(kelvin=5600.0), "blur 0.8 px": ideal.replace(blur_sigma=0.8),
                "white lid 3 px": ideal.replace(lid="white", lid_gap_px=3.0),
                "glass 0.08": ideal.replace(glass_reflectance=0.08),
                "noise 0.006 + JPEG 85": ideal.replace(noise=0.006, jpeg_quality=85),
                "linear lamp ±60°": ideal.replace(lamp_spread_deg=60.0), **SCANNERS}

    def mean_error(scanner: Scanner, drop_specular: bool = False) -> float:
        errs = []
        for m in mats:
            if drop_specular:
                m = _thin(m)
                m.specular = 0.0 * m.specular
            errs.append(scan_errors(raw_maps(directional_scan(m, scanner)), m)["albedo_rmse"])
        return sum(errs) / len(errs)

    print(f"{'ideal, no specular':28s} {mean_error(ideal, True):.4f}")
    for name, scanner in variants.items():
        print(f"{name:28s} {mean_error(scanner):.4f}")


if __name__ == "__main__":
    main()
