"""Probe: how well does :func:`matforge.methods.flatbed.scanners.estimate_sharpening` read a scan's unsharp-mask amount?

Every material of a scan suite scanned by every named scanner profile (:data:`~matforge.methods.flatbed.scanners.
SCANNERS`) with its sharpening set to each of ``--amounts`` (the profile's other processing kept: blur, noise,
JPEG), and the amount estimated from each scan; per profile and amount, the mean estimate, its range and the mean
absolute error. The suite's own cases pair each material with one profile and its own amount
(``probe_scan_unsharpen.py``); this sweep separates the estimator from that pairing. Then what a wrong amount
costs: the raw baseline's albedo RMSE (:mod:`matforge.eval.scans`) with every case of the suite unsharpened by
each of ``--amounts``, over the cases its scanner sharpened and over the others.

    .venv/bin/python benchmarks/probe_sharpening_estimate.py --suite scans-supertuxkart   # ~1 min, 1 thread
    .venv/bin/python benchmarks/probe_sharpening_estimate.py --suite scans-procedural

Writes ``benchmarks/results/flatbed_campaign/probe_sharpening_estimate_{suite}.txt``.
"""

from __future__ import annotations

import dataclasses
import statistics
from pathlib import Path

import torch

from matforge.eval.scans import scan_errors, scan_methods, scan_suite
from matforge.methods.flatbed.scanners import SCANNERS, estimate_sharpening, finish, front_light, unsharpen

from _suite_args import scan_suite_parser  # noqa: E402  (beside this script)

OUT = Path(__file__).resolve().parent / "results" / "flatbed_campaign"


def main() -> None:
    ap = scan_suite_parser(__doc__)
    ap.add_argument("--amounts", type=float, nargs="+", default=[0.0, 0.3, 0.6, 1.0, 2.0])
    a = ap.parse_args()
    torch.set_num_threads(1)
    cases = scan_suite(a.suite, size=a.size)
    estimates: dict[tuple[str, float], list[float]] = {}
    for i, case in enumerate(cases):
        for name, scanner in SCANNERS.items():
            light = front_light(case.maps, scanner)
            for amount in a.amounts:
                scan = finish(light, scanner.replace(sharpen=amount), torch.Generator().manual_seed(i))
                estimates.setdefault((name, amount), []).append(estimate_sharpening(scan))
        print(case.name, flush=True)
    head = "| profile (blur, noise, JPEG) | " + " | ".join(f"a = {x:g}" for x in a.amounts) + " |"
    table = [head, "|---" * (len(a.amounts) + 1) + "|"]
    for name, scanner in SCANNERS.items():
        cells = []
        for amount in a.amounts:
            e = estimates[(name, amount)]
            cells.append(f"{statistics.mean(e):.2f} [{min(e):.2f}, {max(e):.2f}] "
                         f"MAE {statistics.mean(abs(x - amount) for x in e):.2f}")
        table.append(f"| {name} ({scanner.blur_sigma:g} px, {scanner.noise:g}, {scanner.jpeg_quality or 'none'}) | "
                     + " | ".join(cells) + " |")
    raw = scan_methods(["raw"], cases)["raw"]
    table += ["", "| raw albedo RMSE, every scan unsharpened by | " + " | ".join(f"{x:g}" for x in a.amounts) + " |",
              "|---" * (len(a.amounts) + 1) + "|"]
    for label, group in (("scans their scanner sharpened", [c for c in cases if c.scanner.sharpen > 0]),
                         ("scans it did not", [c for c in cases if c.scanner.sharpen == 0])):
        cells = [statistics.mean(scan_errors(raw(dataclasses.replace(c, scan=unsharpen(c.scan, amount))),
                                             c.maps)["albedo_rmse"] for c in group) for amount in a.amounts]
        table.append(f"| {label} ({len(group)}) | " + " | ".join(f"{x:.4f}" for x in cells) + " |")
    print("\n".join(table))
    OUT.mkdir(parents=True, exist_ok=True)
    out = OUT / f"probe_sharpening_estimate_{a.suite}.txt"
    out.write_text(f"command: .venv/bin/python benchmarks/probe_sharpening_estimate.py --suite {a.suite} --size {a.size} "
                   f"--amounts {' '.join(f'{x:g}' for x in a.amounts)}\n"
                   f"{len(cases)} materials; cells: mean estimate [min, max] and mean absolute error\n\n"
                   + "\n".join(table) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
