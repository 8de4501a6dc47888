"""Probe: how well does the capture read the flash's falloff, from the photo's luminance alone and with its colour?

``methods.heuristic.fit_falloff`` runs the highlight fit under each cone exponent k of ``FALLOFF_GRID`` (−2: no
falloff, the EGSR 2020 paper's light; 0: inverse square; 4: an LED's beam) and adds a colour term (the photo less its
luminance, which the white highlight does not reach). For every case of a suite this takes the photo under each of
``--falloffs`` as ``probe_camera_model.py`` takes it: auto-exposed for the true light, the suite's 8-bit sRGB and
noise, the suite's 66°; ``--white-balance``: the camera's gains off the flash's white
(``simulation.photo.flash_photo(white_balance=)``). It prints the k read from the luminance's costs alone and from
both terms (the same rule, ``methods.heuristic.falloff_reading``), and the mean |k read − k true|; writes
``benchmarks/results/probe_falloff_reading_{suite}[_wb{gains}].json``. It fits no maps: what the k costs in
novel-light error is ``probe_camera_model.py``'s.

    .venv/bin/python benchmarks/probe_falloff_reading.py --suite supertuxkart      # ~2 min, 1 thread
    .venv/bin/python benchmarks/probe_falloff_reading.py --suite procedural --seed 2
    .venv/bin/python benchmarks/probe_falloff_reading.py --suite supertuxkart --white-balance 1.08,1,0.88
"""

from __future__ import annotations

from pathlib import Path

import torch

from matforge.methods.heuristic import falloff_reading, fit_falloff
from matforge.render.flash import PAPER
from matforge.simulation.photo import auto_exposure, flash_photo, to_linear

from _suite_args import suite_cases, suite_parser, suite_stem, write_record  # beside this script

HERE = Path(__file__).resolve().parent
NOISE_STD = 0.01
#: The true lights, and their cone exponents.
TRUE_K = {"none": -2.0, "inverse_square": 0.0, "cone": 4.0}


def main() -> None:
    ap = suite_parser(__doc__)
    ap.add_argument("--falloffs", default="none,inverse_square,cone",
                    help=f"comma-separated true falloffs: {', '.join(TRUE_K)} (cone: exponent 4)")
    ap.add_argument("--white-balance", default="1,1,1",
                    help="the camera's red, green, blue gains relative to those that make the flash white")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    falloffs = args.falloffs.split(",")
    try:
        gains = tuple(float(g) for g in args.white_balance.split(","))
    except ValueError:
        ap.error(f"--white-balance takes three comma-separated gains, got {args.white_balance!r}")
    if len(gains) != 3 or not all(g > 0 for g in gains):
        ap.error(f"--white-balance takes three positive gains, got {args.white_balance!r}")
    if not set(falloffs) <= set(TRUE_K):
        ap.error(f"--falloffs takes {', '.join(TRUE_K)}, got {args.falloffs!r}")
    rows = []
    for i, case in enumerate(suite_cases(args)):
        row = {"case": case.name, "falloffs": {}}
        for falloff in falloffs:
            true = auto_exposure(case.maps, case.settings.replace(falloff=falloff, cone_exponent=4.0, exposure=0.0))
            encoded, _ = flash_photo(case.maps, true, noise_std=NOISE_STD, seed=i, auto_expose=False,
                                     white_balance=gains)
            _, fit = fit_falloff(to_linear(encoded, "srgb"), true.replace(falloff=PAPER.falloff))
            row["falloffs"][falloff] = {"luminance": falloff_reading([list(fit["luminance_costs"].values())])[1],
                                        "with_colour": fit["cone_exponent"]}
        rows.append(row)
        print(f"{case.name:18s} " + " | ".join(f"{f} (k {TRUE_K[f]:+g}): luminance {r['luminance']:+.1f}, with colour "
                                               f"{r['with_colour']:+.1f}" for f, r in row["falloffs"].items()),
              flush=True)
    summary = {f: {how: sum(abs(r["falloffs"][f][how] - TRUE_K[f]) for r in rows) / len(rows)
                   for how in ("luminance", "with_colour")} for f in falloffs}
    for f, s in summary.items():
        print(f"  {f}: mean |k read - k true| luminance {s['luminance']:.2f}, with colour {s['with_colour']:.2f}")
    tag = "" if gains == (1.0, 1.0, 1.0) else "_wb" + "+".join(f"{g:g}" for g in gains)
    write_record(HERE / "results" / f"probe_falloff_reading_{suite_stem(args)}{tag}.json", "probe_falloff_reading.py",
                 args, summary=summary, cases=rows)


if __name__ == "__main__":
    main()
