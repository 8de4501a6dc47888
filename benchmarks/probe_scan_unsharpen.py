"""Probe: what does undoing the scanner's sharpening give the raw scan and the shipped flatbed model?

For every case of a scan suite, the raw baseline and the shipped flatbed model (:mod:`matforge.eval.scans`'s
``raw`` and ``flatbed-ship``) on the scan as it is and on the scan with the scanner's unsharp mask inverted
(:func:`matforge.methods.flatbed.scanners.unsharpen`, told the case's scanner's amount: what a user who knows
the scanner software's setting could undo; cases whose scanner does not sharpen are the same both ways),
and with it inverted by the amount :func:`~matforge.methods.flatbed.scanners.estimate_sharpening` reads from the
scan itself (what ``matforge scan --unsharpen auto`` does; no oracle), scored as the bench scores scans (albedo RMSE
after one gain, mean normal angle, roughness MAE). Each case's line gives the true and the estimated amount.

    .venv/bin/python benchmarks/probe_scan_unsharpen.py --suite scans-supertuxkart    # ~11 min, 1 thread of 2 shared
    .venv/bin/python benchmarks/probe_scan_unsharpen.py --suite scans-procedural

Writes ``benchmarks/results/flatbed_campaign/probe_scan_unsharpen_{suite}.txt``.
"""

from __future__ import annotations

import dataclasses
import statistics
from pathlib import Path

import torch

from matforge.eval.scans import scan_errors, scan_methods, scan_suite
from matforge.methods.flatbed.scanners import estimate_sharpening, unsharpen

from _suite_args import scan_suite_parser  # noqa: E402  (beside this script)

OUT = Path(__file__).resolve().parent / "results" / "flatbed_campaign"
MEASURES = ("albedo_rmse", "normal_deg", "roughness_mae")
SCALARS = ("case", "sharpen", "estimated")


def main() -> None:
    ap = scan_suite_parser(__doc__)
    a = ap.parse_args()
    torch.set_num_threads(1)
    cases = scan_suite(a.suite, size=a.size)
    methods = scan_methods(["raw", "flatbed-ship"], cases)
    rows, lines = [], []
    for case in cases:
        estimated = estimate_sharpening(case.scan)
        variants = {" unsharpened": unsharpen(case.scan, case.scanner.sharpen),
                    " estimated": unsharpen(case.scan, estimated)}
        row = {"case": case.name, "sharpen": case.scanner.sharpen, "estimated": estimated}
        for name, fn in methods.items():
            row[name] = {k: scan_errors(fn(case), case.maps)[k] for k in MEASURES}
            for suffix, scan in variants.items():
                # a scan left as it is scores as the raw one
                row[name + suffix] = row[name] if scan is case.scan else {
                    k: scan_errors(fn(dataclasses.replace(case, scan=scan)), case.maps)[k] for k in MEASURES}
        rows.append(row)
        lines.append(f"{case.name:44s} sharpen {row['sharpen']:.1f} estimated {estimated:.2f}  " + "  ".join(
            f"{k}: " + " ".join(f"{v:.4f}" for v in row[k].values()) for k in row if k not in SCALARS))
        print(lines[-1], flush=True)
    keys = [k for k in rows[0] if k not in SCALARS]
    table = ["| method | albedo RMSE | normal ° | roughness MAE |", "|---|---|---|---|"]
    for k in keys:
        table.append(f"| {k} | " + " | ".join(f"{statistics.mean(r[k][m] for r in rows):.4f}" for m in MEASURES) + " |")
    sharpened = [r for r in rows if r["sharpen"] > 0]
    plain = [r for r in rows if r["sharpen"] == 0]
    table.append(f"\n{len(sharpened)} of {len(rows)} cases were sharpened by their scanner.")
    table.append("estimated amount minus the true one: mean |error| "
                 f"{statistics.mean(abs(r['estimated'] - r['sharpen']) for r in rows):.3f}; on the sharpened scans "
                 f"mean error {statistics.mean(r['estimated'] - r['sharpen'] for r in sharpened):+.3f}, on the others "
                 f"mean estimate {statistics.mean(r['estimated'] for r in plain):.3f} "
                 f"(max {max(r['estimated'] for r in plain):.2f})")
    print("\n".join(table))
    OUT.mkdir(parents=True, exist_ok=True)
    out = OUT / f"probe_scan_unsharpen_{a.suite}.txt"
    out.write_text(f"command: .venv/bin/python benchmarks/probe_scan_unsharpen.py --suite {a.suite} --size {a.size}\n"
                   f"per case: the true and the estimated amount, then columns {', '.join(MEASURES)}\n"
                   + "\n".join(lines) + "\n\n" + "\n".join(table) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
