"""Benchmark: does synthesising the maps separately break their agreement? (paper Sec. 4.2, Fig. 12)

The paper's claim: recovered maps enlarged one by one with a texture synthesis method ("brute force")
no longer agree with each other; the joint method keeps them consistent. Here the recovery is held
fixed and only the synthesis changes. For each procedural material (:mod:`matforge.eval.suites`,
simulated flash photos) and each of two 1x sources, (a) the true maps and (b) the heuristic's maps
recovered from the photo, three results are scored:

- ``1x``: the source itself, not enlarged (the reference line);
- ``separate``: each map quilted on its own to 2x (:func:`matforge.eval.baselines.quilt_separately`,
  the brute force);
- ``joint``: all maps quilted together to 2x, one set of block choices
  (:func:`matforge.eval.baselines.quilt_jointly`).

Scores (:mod:`matforge.eval.metrics`): ``synthesis_consistency`` (cross-map copula of the result
against its source: synthesis alone; n/a for ``1x``), ``truth_consistency`` (against the true maps:
recovery and synthesis mixed), and ``swd_vgg`` / ``gram_vgg`` (VGG16 features of renders under four
directional lights, against the truth's; need ``matforge weights fetch``). The GAN is not run here
(``matforge bench`` scores it, with the same two consistencies).

Writes ``benchmarks/results/consistency.json`` (command, ``date``, machine, every score) and prints
the tables.

    .venv/bin/python benchmarks/bench_consistency.py --size 128 --limit 12
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import torch

from matforge.eval.baselines import heuristic, quilt_jointly, quilt_separately
from matforge.eval.bench import load_cases, machine_info, weights_available
from matforge.eval.metrics import cross_map_consistency, gram_features, swd_features, synthesis_renders, vgg_features

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "consistency.json"
SOURCES = ("truth", "heuristic")
SYNTHESES = ("1x", "separate", "joint")
SCORES = ("synthesis_consistency", "truth_consistency", "swd_vgg", "gram_vgg")


def score_case(case, *, block: int, seed: int, vgg: bool) -> list[dict]:
    """The records of one case: every (source, synthesis) with its scores and seconds."""
    truth = case.maps
    with torch.no_grad():
        truth_feats = vgg_features(synthesis_renders(truth, case.settings)) if vgg else None
    sources = {"truth": truth, "heuristic": heuristic(case.photo, settings=case.settings)}
    records = []
    for source_name, source in sources.items():
        for synthesis in SYNTHESES:
            start = time.perf_counter()
            if synthesis == "1x":
                result = source
            elif synthesis == "separate":
                result = quilt_separately(source, 2, block=block, seed=seed)
            else:
                result = quilt_jointly(source, 2, block=block, seed=seed)
            seconds = time.perf_counter() - start
            rec = {"case": case.name, "source": source_name, "synthesis": synthesis,
                   "size": list(result.shape[1:]), "synthesis_seconds": seconds,
                   "synthesis_consistency": None if synthesis == "1x" else cross_map_consistency(result, source),
                   "truth_consistency": cross_map_consistency(result, truth), "swd_vgg": None, "gram_vgg": None}
            if vgg:
                with torch.no_grad():
                    feats = vgg_features(synthesis_renders(result, case.settings))
                rec["swd_vgg"] = float(swd_features(feats, truth_feats))
                rec["gram_vgg"] = float(gram_features(feats, truth_feats))
            records.append({k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                            for k, v in rec.items()})
    return records


def means(records: list[dict]) -> dict[str, dict[str, dict[str, float | None]]]:
    """Mean of each score per source and synthesis, over the cases where it is defined (with their count)."""
    out: dict = {}
    for source in SOURCES:
        for synthesis in SYNTHESES:
            group = [r for r in records if r["source"] == source and r["synthesis"] == synthesis]
            row = {}
            for key in SCORES:
                vals = [r[key] for r in group if r[key] is not None]
                row[key] = sum(vals) / len(vals) if vals else None
                row[f"{key}_n"] = len(vals)
            out.setdefault(source, {})[synthesis] = row
    return out


def joint_wins(records: list[dict]) -> dict[str, dict[str, str]]:
    """Per source and consistency: on how many cases joint quilting scores above separate quilting."""
    out: dict = {}
    for source in SOURCES:
        by_case = {}
        for r in records:
            if r["source"] == source and r["synthesis"] != "1x":
                by_case.setdefault(r["case"], {})[r["synthesis"]] = r
        for key in ("synthesis_consistency", "truth_consistency"):
            pairs = [(c["joint"][key], c["separate"][key]) for c in by_case.values()
                     if c["joint"][key] is not None and c["separate"][key] is not None]
            out.setdefault(source, {})[key] = f"{sum(j > s for j, s in pairs)}/{len(pairs)}"
    return out


def _fmt(v, d: int = 3) -> str:
    return "n/a" if v is None else f"{v:.{d}f}"


def tables(records: list[dict], mean_rows: dict, wins: dict) -> str:
    """Markdown: the means per (source, synthesis), joint-over-separate counts, and the per-case consistencies."""
    lines = ["| source | synthesis | synthesis consistency | consistency vs truth | SWD | Gram |",
             "|---|---|---|---|---|---|"]
    for source in SOURCES:
        for synthesis in SYNTHESES:
            m = mean_rows[source][synthesis]
            lines.append(f"| {source} | {synthesis} | {_fmt(m['synthesis_consistency'])} | "
                         f"{_fmt(m['truth_consistency'])} | {_fmt(m['swd_vgg'], 4)} | {_fmt(m['gram_vgg'], 4)} |")
    lines += ["", "| source | joint > separate, synthesis consistency | joint > separate, consistency vs truth |",
              "|---|---|---|"]
    lines += [f"| {s} | {wins[s]['synthesis_consistency']} | {wins[s]['truth_consistency']} |" for s in SOURCES]
    lines += ["", "| material | " + " | ".join(f"{s} {y} synth / truth" for s in SOURCES for y in SYNTHESES) + " |",
              "|---|" + "---|" * (len(SOURCES) * len(SYNTHESES))]
    for case in dict.fromkeys(r["case"] for r in records):
        cells = []
        for s in SOURCES:
            for y in SYNTHESES:
                r = next(r for r in records if r["case"] == case and r["source"] == s and r["synthesis"] == y)
                cells.append(f"{_fmt(r['synthesis_consistency'], 2)} / {_fmt(r['truth_consistency'], 2)}")
        lines.append(f"| {case} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=128, help="photo side in pixels (results are 2x)")
    parser.add_argument("--limit", type=int, default=12, help="number of procedural materials")
    parser.add_argument("--block", type=int, default=32, help="quilting block side in pixels")
    parser.add_argument("--seed", type=int, default=0, help="quilting seed")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--out", type=Path, default=RESULTS, help="the JSON written")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    vgg = weights_available("vgg")
    if not vgg:
        print("VGG16 weights missing (matforge weights fetch): SWD and Gram are n/a", file=sys.stderr)
    date = subprocess.run(["date"], capture_output=True, text=True).stdout.strip()
    start = time.perf_counter()
    records = []
    for case in load_cases("procedural", args.size, args.limit):
        t = time.perf_counter()
        records += score_case(case, block=args.block, seed=args.seed, vgg=vgg)
        print(f"{case.name}: {time.perf_counter() - t:.1f} s", file=sys.stderr, flush=True)
    mean_rows, wins = means(records), joint_wins(records)
    text = tables(records, mean_rows, wins)
    print(text)
    out = {"command": " ".join([".venv/bin/python", "benchmarks/bench_consistency.py",
                                *map(shlex.quote, sys.argv[1:] if argv is None else argv)]),
           "date": date, "machine": {**machine_info(), "load_average_at_end": os.getloadavg()},
           "seconds": time.perf_counter() - start,
           "settings": {"suite": "procedural", "size": args.size, "limit": args.limit, "scale": 2,
                        "block": args.block, "seed": args.seed, "threads": args.threads},
           "means": mean_rows, "joint_beats_separate": wins, "records": records, "table": text}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
