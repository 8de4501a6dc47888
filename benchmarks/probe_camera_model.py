"""Probe: what does a wrong camera model cost the default capture (the field of view, the flash's falloff)?

The capture places the flash and the camera by the field of view (``--fov``; 66°, the EGSR 2020 paper's camera, when
the photo's EXIF does not say): it fixes the direction toward the flash at every pixel, so the shading and the
highlight's shape the fit expects. A phone's main camera is near that (a 26 mm equivalent: about 67° across the long
side of a 4:3 frame), but its other lenses and digital zoom are not (2x: about 37°; ultra-wide: about 100°). And the
paper's flash has no falloff (its code's light: the irradiance is the cosine alone), while a real flash is a small
source whose light falls with the square of the distance, and an LED's beam with the angle from its axis.

For every case of a suite this renders the same material as a photo taken with each camera of ``--fovs`` x
``--falloffs`` x ``--ambients`` x ``--flash-offsets`` (the suite's flash otherwise, auto-exposed, the suite's 8-bit
sRGB and noise; falloff ``none``, ``inverse_square`` or ``cone``, :class:`matforge.render.flash.RenderSettings`; room
light beside the flash, ``simulation.photo.ambient_light``; the flash beside the lens, ``flash_photo(flash_offset=)``,
the photo centred on the highlight as the capture's preparation centres it), and captures it with the default capture
three times: told that camera (not the room light), assuming the paper's (66°, no falloff), and as ``matforge
capture`` does by default, the field of view told (a photo's EXIF gives it) and the falloff fitted
(``methods.heuristic.fit_falloff``; the cone exponent it finds is printed, the truth's: −2 none, 0 inverse square, 4
cone). Prints the novel-light render RMSE (sRGB, the bench's
conditions under the true camera) after one least-squares gain on the result's renders
(``eval.metrics.novel_light_rmse_after_gain``), for the three, for the capture's base alone (iteration 0) told and
assuming, and for the heuristic told; writes ``benchmarks/results/probe_camera_model_{suite}.json`` (other
``--falloffs`` than ``none``, ``--ambients`` and ``--flash-offsets`` are named after the suite). The capture has
no option for the flash's offset: with one, "told" is told everything else, the flash taken at the lens.

    .venv/bin/python benchmarks/probe_camera_model.py --suite supertuxkart              # ~12 min, 1 thread
    .venv/bin/python benchmarks/probe_camera_model.py --suite procedural --seed 0 --fovs 66 --falloffs inverse_square
"""

from __future__ import annotations

import itertools
from pathlib import Path

import torch

from matforge.eval.metrics import novel_light_rmse_after_gain
from matforge.methods.heuristic import fit_falloff, heuristic_maps
from matforge.methods.stationary import StationaryConfig, stationary_maps
from matforge.render.flash import PAPER
from matforge.simulation.photo import auto_exposure, flash_photo, to_linear

from _suite_args import suite_cases, suite_parser, suite_stem, write_record  # beside this script

HERE = Path(__file__).resolve().parent
NOISE_STD = 0.01
FALLOFFS = ("none", "inverse_square", "cone")


def camera_name(fov: float, falloff: str, ambient: float, offset: float = 0.0) -> str:
    return (f"{fov:g}°" + ("" if falloff == "none" else f" {falloff}") + (f" ambient {ambient:g}" if ambient else "")
            + (f" flash offset {offset:g}" if offset else ""))


def main() -> None:
    ap = suite_parser(__doc__)
    ap.add_argument("--fovs", default="40,90", help="comma-separated true fields of view of the photos, degrees")
    ap.add_argument("--falloffs", default="none", help=f"comma-separated true falloffs: {', '.join(FALLOFFS)}")
    ap.add_argument("--ambients", default="0", help="comma-separated room light beside the flash, relative to it "
                                                     "(simulation.photo.ambient_light; 0: a dark room)")
    ap.add_argument("--flash-offsets", default="0", help="comma-separated distances of the flash from the lens, along "
                                                          "the photo's rows, as fractions of the photo's width (0: "
                                                          "co-located; a phone's 1 cm over a 15 cm wide frame: 0.07)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    try:
        fovs = [float(f) for f in args.fovs.split(",")]
    except ValueError:
        ap.error(f"--fovs takes comma-separated degrees, got {args.fovs!r}")
    falloffs = args.falloffs.split(",")
    try:
        ambients = [float(a) for a in args.ambients.split(",")]
    except ValueError:
        ap.error(f"--ambients takes comma-separated fractions, got {args.ambients!r}")
    try:
        offsets = [float(o) for o in args.flash_offsets.split(",")]
    except ValueError:
        ap.error(f"--flash-offsets takes comma-separated fractions of the width, got {args.flash_offsets!r}")
    if not all(0.0 <= o <= 0.5 for o in offsets):
        ap.error("--flash-offsets must be between 0 and 0.5 of the photo's width")
    if not all(1.0 < f < 179.0 for f in fovs):
        ap.error("--fovs must be between 1 and 179 degrees")
    if not set(falloffs) <= set(FALLOFFS):
        ap.error(f"--falloffs takes {', '.join(FALLOFFS)}, got {args.falloffs!r}")
    base = StationaryConfig(iterations=0)
    rows = []
    for i, case in enumerate(suite_cases(args)):
        row = {"case": case.name, "cameras": {}}
        for fov, falloff, ambient, offset in itertools.product(fovs, falloffs, ambients, offsets):
            # the capture has no option for a flash beside the lens: "told" is told the rest, the flash at the lens
            true = auto_exposure(case.maps, case.settings.replace(fov_deg=fov, falloff=falloff, exposure=0.0))
            assumed = true.replace(fov_deg=PAPER.fov_deg, falloff=PAPER.falloff)
            # the sample is 2 units wide
            encoded, _ = flash_photo(case.maps, true, noise_std=NOISE_STD, seed=i, auto_expose=ambient > 0,
                                     ambient=ambient, flash_offset=2.0 * offset)
            photo = to_linear(encoded, "srgb")

            def score(maps, truth=case.maps, settings=true):
                return novel_light_rmse_after_gain(maps, truth, settings)

            # what ``matforge capture`` does: the field of view told (from the EXIF), the falloff fitted
            auto, fit = fit_falloff(photo, true.replace(falloff=PAPER.falloff))
            row["cameras"][camera_name(fov, falloff, ambient, offset)] = {
                "told": score(stationary_maps(photo, settings=true)),
                "assumed": score(stationary_maps(photo, settings=assumed)),
                "falloff_fitted": score(stationary_maps(photo, settings=auto)),
                "fitted_cone_exponent": fit["cone_exponent"],
                "base_told": score(stationary_maps(photo, settings=true, config=base)),
                "base_assumed": score(stationary_maps(photo, settings=assumed, config=base)),
                "heuristic_told": score(heuristic_maps(photo, settings=true))}
        rows.append(row)
        print(f"{case.name:18s} " + " | ".join(
            f"{c}: told {r['told']:.4f} assumed {r['assumed']:.4f} falloff fitted {r['falloff_fitted']:.4f} "
            f"(k {r['fitted_cone_exponent']:+.1f}) base {r['base_told']:.4f} / {r['base_assumed']:.4f} "
            f"heur {r['heuristic_told']:.4f}" for c, r in row["cameras"].items()), flush=True)
    summary = {}
    for c in rows[0]["cameras"]:
        summary[c] = {k: sum(r["cameras"][c][k] for r in rows) / len(rows) for k in rows[0]["cameras"][c]}
        summary[c]["assumed_worse_on"] = sum(r["cameras"][c]["assumed"] > r["cameras"][c]["told"] for r in rows)
        print(f"  {c}: told {summary[c]['told']:.4f}, assumed {summary[c]['assumed']:.4f} "
              f"(worse on {summary[c]['assumed_worse_on']}/{len(rows)}), falloff fitted "
              f"{summary[c]['falloff_fitted']:.4f}, base {summary[c]['base_told']:.4f} / "
              f"{summary[c]['base_assumed']:.4f}, heuristic told {summary[c]['heuristic_told']:.4f}")
    tag = "" if args.falloffs == "none" else "_" + args.falloffs.replace(",", "+")
    tag += "" if args.ambients == "0" else "_ambient" + args.ambients.replace(",", "+")
    tag += "" if args.flash_offsets == "0" else "_offset" + args.flash_offsets.replace(",", "+")
    write_record(HERE / "results" / f"probe_camera_model_{suite_stem(args)}{tag}.json", "probe_camera_model.py", args,
                 summary=summary, cases=rows)


if __name__ == "__main__":
    main()
