"""Probe: the flash-imprint score of the ground-truth maps themselves, on the bench suites.

The imprint score (``eval.metrics.flash_imprint``) compares a map's mean and local contrast inside r < 0.15 S
of the highlight with those in the ring 0.30 S–0.45 S. A real texture is not the same everywhere: what its true
maps score at the photo's centre is the score a faithful capture would have. This prints, for every case, the
worst |score| over the true diffuse, specular, roughness and height and which map and statistic it is, then
per suite how many photos (and how many of their maps) are within ±0.15, at each ``--sizes``.

    .venv/bin/python benchmarks/probe_truth_imprint.py                        # about 1 min
    .venv/bin/python benchmarks/probe_truth_imprint.py --sizes 256,512,1024
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from matforge.eval.metrics import imprint_scores
from matforge.eval.suites import load_suite

from _suite_args import write_record  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent
#: The suites the capture issue's acceptance names, as (suite, seed) pairs.
SUITES = (("procedural", 0), ("procedural", 1), ("supertuxkart", 0), ("glmark2", 0))
LIMIT = 0.15


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="256,512", help="photo sizes, comma-separated")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows, summary = [], {}
    for size in (int(v) for v in args.sizes.split(",")):
        for suite, seed in SUITES:
            label = suite + (f" seed {seed}" if suite == "procedural" else "")
            cases = load_suite(suite, size=size, **({"seed": seed} if suite == "procedural" else {}))
            photos = maps = maps_within = 0
            for case in cases:
                scores = {k: v for k, v in imprint_scores(case.maps).items() if k != "imprint/max"}
                worst = max(scores, key=lambda k: abs(scores[k]))
                per_map = {}
                for key, value in scores.items():
                    name = key.split("/")[1]
                    per_map[name] = max(per_map.get(name, 0.0), abs(value))
                maps += len(per_map)
                maps_within += sum(v <= LIMIT for v in per_map.values())
                photos += abs(scores[worst]) <= LIMIT
                rows.append({"size": size, "suite": label, "case": case.name, "worst": worst.split("/", 1)[1],
                             "score": scores[worst]})
                print(f"{size:5d} {label:18s} {case.name[:26]:26s} {scores[worst]:+6.2f}  {worst.split('/', 1)[1]}")
            summary[f"{label} @ {size}"] = {"photos_within": photos, "photos": len(cases),
                                            "maps_within": maps_within, "maps": maps}
            print(f"{size:5d} {label:18s} within ±{LIMIT}: {photos}/{len(cases)} photos, "
                  f"{maps_within}/{maps} maps", flush=True)
    write_record(HERE / "results" / "probe_truth_imprint.json", "probe_truth_imprint.py", args,
                 summary=summary, cases=rows)


if __name__ == "__main__":
    main()
