"""The README's flatbed table from `matforge bench` results on the scan suites.

    .venv/bin/python benchmarks/flatbed_table.py RESULTS.json [RESULTS.json ...]

One block of rows per suite (the results.json files of ``matforge bench --suite scans-*``), one row per
method, the suite means of albedo RMSE (gain-aligned, linear), normal angle, roughness MAE, BRDF render
RMSE and, where the suite has holes, the mean opacity in the holes and on the threads.
"""

from __future__ import annotations

import json
import sys

COLUMNS = (("albedo_rmse", "albedo RMSE", 4), ("normal_deg", "normal °", 2), ("roughness_mae", "roughness MAE", 3),
           ("brdf_rmse", "BRDF render RMSE", 4), ("opacity_holes", "O in holes", 2), ("opacity_threads", "O on threads", 2))


def main(paths: list[str]) -> None:
    print("| suite | method | " + " | ".join(h for _, h, _ in COLUMNS) + " |")
    print("|---" * (len(COLUMNS) + 2) + "|")
    for path in paths:
        data = json.load(open(path))
        for method, means in data["summary"].items():
            cells = [f"{means[k]:.{d}f}" if k in means else "—" for k, _, d in COLUMNS]
            print(f"| {data['suite']} | {method} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
