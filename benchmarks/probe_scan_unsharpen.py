"""Probe: what does undoing the scanner's sharpening give the raw scan and the shipped flatbed model?

For every case of a scan suite, the raw baseline and the shipped flatbed model (:mod:`matforge.eval.scans`'s
``raw`` and ``flatbed-ship``) on the scan as it is and on the scan with the scanner's unsharp mask inverted
(:func:`matforge.methods.flatbed.scanners.unsharpen`, told the case's scanner's amount: what a user who knows
the scanner software's setting could undo; cases whose scanner does not sharpen are the same both ways),
scored as the bench scores scans (albedo RMSE after one gain, mean normal angle, roughness MAE).

    .venv/bin/python benchmarks/probe_scan_unsharpen.py --suite scans-supertuxkart    # ~2 min, 1 thread
    .venv/bin/python benchmarks/probe_scan_unsharpen.py --suite scans-procedural

Writes ``benchmarks/results/flatbed_campaign/probe_scan_unsharpen_{suite}.txt``.
"""

from __future__ import annotations

import dataclasses
import statistics
from pathlib import Path

import torch

from matforge.eval.scans import scan_errors, scan_methods, scan_suite
from matforge.methods.flatbed.scanners import unsharpen

from _suite_args import scan_suite_parser  # noqa: E402  (beside this script)

OUT = Path(__file__).resolve().parent / "results" / "flatbed_campaign"
MEASURES = ("albedo_rmse", "normal_deg", "roughness_mae")


def main() -> None:
    ap = scan_suite_parser(__doc__)
    a = ap.parse_args()
    torch.set_num_threads(1)
    cases = scan_suite(a.suite, size=a.size)
    methods = scan_methods(["raw", "flatbed-ship"], cases)
    rows, lines = [], []
    for case in cases:
        undone = dataclasses.replace(case, scan=unsharpen(case.scan, case.scanner.sharpen))
        row = {"case": case.name, "sharpen": case.scanner.sharpen}
        for name, fn in methods.items():
            row[name] = {k: scan_errors(fn(case), case.maps)[k] for k in MEASURES}
            # a scan its scanner did not sharpen is the same both ways
            row[name + " unsharpened"] = row[name] if undone.scan is case.scan else {
                k: scan_errors(fn(undone), case.maps)[k] for k in MEASURES}
        rows.append(row)
        lines.append(f"{case.name:44s} sharpen {row['sharpen']:.1f}  " + "  ".join(
            f"{k}: " + " ".join(f"{v:.4f}" for v in row[k].values()) for k in row if k not in ("case", "sharpen")))
        print(lines[-1], flush=True)
    keys = [k for k in rows[0] if k not in ("case", "sharpen")]
    table = ["| method | albedo RMSE | normal ° | roughness MAE |", "|---|---|---|---|"]
    for k in keys:
        table.append(f"| {k} | " + " | ".join(f"{statistics.mean(r[k][m] for r in rows):.4f}" for m in MEASURES) + " |")
    sharpened = [r for r in rows if r["sharpen"] > 0]
    table.append(f"\n{len(sharpened)} of {len(rows)} cases were sharpened by their scanner.")
    print("\n".join(table))
    OUT.mkdir(parents=True, exist_ok=True)
    out = OUT / f"probe_scan_unsharpen_{a.suite}.txt"
    out.write_text(f"command: .venv/bin/python benchmarks/probe_scan_unsharpen.py --suite {a.suite} --size {a.size}\n"
                   f"per case, columns: {', '.join(MEASURES)}\n" + "\n".join(lines) + "\n\n" + "\n".join(table) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
