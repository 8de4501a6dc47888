"""Probe: the learned relief prior alone, shipped or trained, against the truth and against the albedo.

For every case of a suite, the normals of :func:`matforge.methods.stationary.learned_base` (the default capture's
starting relief) with each ``--model`` (a ``matforge train-relief`` run's ``relief.safetensors``; ``shipped``: the
prior in the package): the mean angle to the true normal beside a flat normal's, and how much the relief follows
the albedo, the :func:`~matforge.methods.stationary.shading_leak_under` of the *true* diffuse against its lean (the
true maps' own is within ±0.06: a relief whose slopes lean toward the flash wherever the albedo is bright read
albedo as shading).

    .venv/bin/python benchmarks/probe_relief_model.py --suite procedural --seed 2 --model shipped \\
        --model runs/relief_flat0.25/relief.safetensors          # ~1 min per model, 1 thread
"""

from __future__ import annotations

import statistics
from pathlib import Path

import torch

from matforge.eval.metrics import angular_error_deg
from matforge.methods.stationary import learned_base, shading_leak_under

from _suite_args import suite_cases, suite_parser, suite_stem, write_record  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = suite_parser(__doc__)
    ap.add_argument("--model", action="append", required=True, help="a relief.safetensors, or 'shipped' (repeat)")
    ap.add_argument("--name", default=None, help="the record's name after the suite's (default: none)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    print(f"{'case':22s} {'flat °':>7s} " + " ".join(f"{'model ' + str(i) + ' ° / follows':>20s}"
                                                   for i in range(len(args.model))))
    for case in suite_cases(args):
        flat = torch.zeros_like(case.maps.normal)
        flat[:, 2] = 1.0
        row = {"case": case.name, "flat_deg": float(angular_error_deg(flat, case.maps.normal).mean()), "models": []}
        for model in args.model:
            normal = learned_base(case.photo, case.settings, model=None if model == "shipped" else model).normal
            row["models"].append({"deg": float(angular_error_deg(normal, case.maps.normal).mean()),
                                  "follows_albedo": shading_leak_under(case.maps.diffuse, normal, case.settings)})
        rows.append(row)
        print(f"{case.name[:22]:22s} {row['flat_deg']:7.2f} "
              + " ".join(f"{m['deg']:12.2f} / {m['follows_albedo']:+.2f}" for m in row["models"]), flush=True)
    summary = {"flat_deg": statistics.mean(r["flat_deg"] for r in rows),
               "models": [{"model": m, "deg": statistics.mean(r["models"][i]["deg"] for r in rows),
                           "follows_albedo": statistics.mean(r["models"][i]["follows_albedo"] for r in rows)}
                          for i, m in enumerate(args.model)]}
    print(f"{'mean':22s} {summary['flat_deg']:7.2f} "
          + " ".join(f"{m['deg']:12.2f} / {m['follows_albedo']:+.2f}" for m in summary["models"]))
    stem = suite_stem(args) + (f"_{args.name}" if args.name else "")
    write_record(HERE / "results" / f"probe_relief_model_{stem}.json", "probe_relief_model.py", args,
                 summary=summary, cases=rows)


if __name__ == "__main__":
    main()
