"""Probe: where do the back-lit model's worse normals on real texture sets come from?

    .venv/bin/python benchmarks/probe_backlit_normals.py [--suite scans-supertuxkart] [--model PATH] [--threads 2]

For each case of a scan suite, the model for back-lit scans (default: the shipped one) is run three ways:
from the scan alone (flag 0), given the suite's back-lit scan (flag 1), and given an all-black back-lit
scan (flag 1, a sample that lets no light through). Prints the back-lit scan's mean and maximum and the
normal angle of each run, then the suite means. If the back-lit scan of an opaque sample is black and the
last two runs agree, the normals move with the flag alone (what the network learned for the flagged
samples), not with what the back-lit scan shows.
"""

from __future__ import annotations

import argparse
import statistics

import torch

from matforge.eval.scans import scan_errors, scan_suite
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import load_model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--suite", default="scans-supertuxkart")
    ap.add_argument("--model", default=None)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model = load_model(args.model, backlit=True)
    runs: dict[str, list[float]] = {"scan alone": [], "back-lit scan": [], "black back-lit scan": []}
    for case in scan_suite(args.suite):
        inputs = {"scan alone": None, "back-lit scan": case.backlit, "black back-lit scan": torch.zeros_like(case.backlit)}
        for name, backlit in inputs.items():
            maps = estimate(model, case.scan, backlit=backlit)[0]
            runs[name].append(scan_errors(maps, case.maps)["normal_deg"])
        print(f"{case.name:45s} back-lit mean {case.backlit.mean():.4f} max {case.backlit.max():.4f}  "
              + "  ".join(f"{k} {v[-1]:.2f}°" for k, v in runs.items()), flush=True)
    print("mean normal angle: " + ", ".join(f"{k} {statistics.mean(v):.2f}°" for k, v in runs.items()))


if __name__ == "__main__":
    main()
