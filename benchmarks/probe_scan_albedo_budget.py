"""Probe: what makes up the raw scan's albedo error, part by part of the scanner?

For every case of a scan suite, the truth's maps are scanned again by the case's own scanner with its parts
taken away one after another (cumulatively): the scan decoded with the scanner's own tone curve instead of
the reference γ 2.2, its white-balance cast divided out, its processing off (sharpening, noise, JPEG,
optical blur), its glass off, the material's specular off, and its relief flat (what is left then is the
lamp's cosine and the lid seen through thin material). Each is scored as the scan bench scores albedo (linear
RMSE over the opaque part after one least-squares gain). Beside them, the processing's parts one at a time
(from the decoded, white-balanced scan), and the scan itself with the scanner's own sharpening inverted
before it is decoded and white-balanced (the unsharp mask's exact inverse in the Fourier domain, told the
scanner's amount: what a user who knows the scanner software's setting could undo). The flatbed issue asks
for the albedo 40% below the raw scan's: the table says which of the scanner's effects a method has to undo to get there.

    .venv/bin/python benchmarks/probe_scan_albedo_budget.py --suite scans-supertuxkart
    .venv/bin/python benchmarks/probe_scan_albedo_budget.py --suite scans-procedural

Writes ``benchmarks/results/flatbed_campaign/probe_scan_albedo_budget_{suite}.txt``.
"""

from __future__ import annotations

import dataclasses
import statistics
from pathlib import Path

import torch

from matforge.eval.scans import decode_scan, gain_aligned_rmse, raw_albedo, scan_suite
from matforge.methods.flatbed.scanners import blackbody_tint, directional_scan, unsharpen

from _suite_args import scan_suite_parser  # noqa: E402  (beside this script)

OUT = Path(__file__).resolve().parent / "results" / "flatbed_campaign"
PROCESSING = {"sharpening": {"sharpen": 0.0}, "noise": {"noise": 0.0}, "JPEG": {"jpeg_quality": 0},
              "blur": {"blur_sigma": 0.0}}


def budget(case) -> dict[str, float]:
    truth, scanner = case.maps, case.scanner
    opaque = truth.opacity > 0.5
    tint = truth.diffuse.new_tensor(blackbody_tint(scanner.kelvin)).view(1, 3, 1, 1)

    def error(albedo: torch.Tensor) -> float:
        return gain_aligned_rmse(albedo, truth.diffuse, opaque)

    def rescanned(maps=truth, **changes) -> torch.Tensor:
        # decoded with the scanner's own curve, its cast divided out; the suite's own noise seed
        scan = directional_scan(maps, scanner.replace(**changes), torch.Generator().manual_seed(1))
        return decode_scan(scan, scanner) / tint

    row = {"raw": error(raw_albedo(case.scan)), "own curve": error(decode_scan(case.scan, scanner)),
           "+ white balance": error(decode_scan(case.scan, scanner) / tint)}
    for name, change in PROCESSING.items():
        row[f"({name} off alone)"] = error(rescanned(**change))
    row["(the scan's sharpening inverted, told its amount)"] = error(
        decode_scan(unsharpen(case.scan, scanner.sharpen), scanner) / tint)
    off = {k: v for change in PROCESSING.values() for k, v in change.items()}
    row["+ processing off"] = error(rescanned(**off))
    off["glass_reflectance"] = 0.0
    row["+ glass off"] = error(rescanned(**off))
    matte = dataclasses.replace(truth, specular=torch.zeros_like(truth.specular))
    row["+ specular off"] = error(rescanned(matte, **off))
    flat = torch.cat([torch.zeros_like(truth.normal[:, :2]), torch.ones_like(truth.normal[:, :1])], dim=1)
    row["+ relief flat"] = error(rescanned(dataclasses.replace(matte, normal=flat), **off))
    return row


def main() -> None:
    ap = scan_suite_parser(__doc__)
    a = ap.parse_args()
    torch.set_num_threads(1)
    lines, rows = [], []
    for case in scan_suite(a.suite, size=a.size):
        row = budget(case)
        rows.append(row)
        lines.append(f"{case.name:44s} " + "  ".join(f"{v:.4f}" for v in row.values()))
        print(lines[-1], flush=True)
    mean = {k: statistics.mean(r[k] for r in rows) for k in rows[0]}
    table = ["| part taken away | albedo RMSE | against raw |", "|---|---|---|"]
    table += [f"| {k} | {v:.4f} | {100 * (v / mean['raw'] - 1):+.1f}% |" for k, v in mean.items()]
    header = f"{a.suite} at {a.size} px; per case, columns: " + ", ".join(rows[0])
    text = "\n".join([header, *lines, "", *table]) + "\n"
    print("\n".join(table))
    OUT.mkdir(parents=True, exist_ok=True)
    out = OUT / f"probe_scan_albedo_budget_{a.suite}.txt"
    out.write_text(f"command: .venv/bin/python benchmarks/probe_scan_albedo_budget.py --suite {a.suite} "
                   f"--size {a.size}\n" + text)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
