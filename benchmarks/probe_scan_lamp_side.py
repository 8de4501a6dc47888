"""Probe: does a flatbed model read the shading's sign? Each scan's normals told its lamp's side and the other.

    .venv/bin/python benchmarks/probe_scan_lamp_side.py --suite scans-procedural [--model PATH] [--size 128]

For a model trained on scans lit from above (``train-scan --lamp-above``; without ``--model``, the one shipped for
``matforge scan --lamp``), the mean normal angle of every case of the scan suite told the right lamp side and told
the wrong one: a model that reads the relief from the shading reads it inside out when told the wrong side, one
that reads it from the albedo does not care. Prints one line per case and the suite means.
"""

from __future__ import annotations

import argparse
import statistics

import torch

from matforge.eval.scans import SCAN_SUITES, scan_errors, scan_suite
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import load_model


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--suite", default="scans-procedural", choices=SCAN_SUITES)
    p.add_argument("--model", default=None)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    model = load_model(a.model, lamp=True)
    if not model.lamp_above:
        raise SystemExit(f"{model.path} reads lamps from both sides alike; give a model trained with --lamp-above")
    right, wrong = [], []
    for case in scan_suite(a.suite, size=a.size):
        side = case.scanner.lamp_side
        other = "above" if side == "below" else "below"
        r = scan_errors(estimate(model, case.scan, lamp=side)[0], case.maps)["normal_deg"]
        w = scan_errors(estimate(model, case.scan, lamp=other)[0], case.maps)["normal_deg"]
        right.append(r)
        wrong.append(w)
        print(f"{case.name[:40]:40s} lamp {side:5s}  told right {r:5.2f}°  told wrong {w:5.2f}°", flush=True)
    print(f"{a.suite} ({len(right)} scans at {a.size} px, {model.path.name}): normals told right "
          f"{statistics.mean(right):.2f}°, told wrong {statistics.mean(wrong):.2f}°")


if __name__ == "__main__":
    main()
