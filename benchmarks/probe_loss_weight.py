"""Probe: what does one term of the default capture's fit cost and give, at each weight?

``--term chroma`` (``StationaryConfig.lambda_chroma``): does a stationarity term on the diffuse's
chromaticity keep the flash's white out of the diffuse? Light the flash leaves unexplained (glints on
groove walls that a too shallow relief cannot render) is white; in the diffuse it desaturates the detail
under the highlight (the bundled leather's yellowish grooves), which the channels' own contrast terms
barely see on a dark channel. ``--term height`` (``lambda_height``): the L2 penalty on the per-pixel
height correction; ``--term floor`` (``diffuse_floor``): the floor on the starting diffuse.

For every case of a suite, the default capture (200 steps) with the term's weight at each value of
``--lambdas``: the novel-light render RMSE (sRGB), the worst flash imprint over the maps
(:func:`matforge.eval.metrics.imprint_scores`) and the worst imprint of the diffuse's chromaticity (ρd /
lum(ρd), per channel: :func:`matforge.eval.metrics.chroma_imprint`), and the diffuse's own error (linear
RMSE against the true diffuse after one least-squares gain, as the scan bench scores albedo) and the
mean normal angle to the truth (degrees). ``--photo
FILE`` runs one photo without ground truth instead (imprints only), prepared as ``matforge capture``
prepares it.

    .venv/bin/python benchmarks/probe_loss_weight.py --term chroma --suite procedural --seed 2 --lambdas 0,1,3,10
    .venv/bin/python benchmarks/probe_loss_weight.py --term chroma --photo examples/leather_flash.png --size 512
"""

from __future__ import annotations

import statistics
from pathlib import Path

import torch

from matforge.eval.metrics import angular_error_deg, chroma_imprint, imprint_scores, novel_light_rmse
from matforge.eval.scans import gain_aligned_rmse
from matforge.eval.suites import Case
from matforge.methods.stationary import StationaryConfig, stationary_maps

from _suite_args import config_fields, suite_cases, suite_parser, write_record  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent
#: Each ``--term``'s field of :class:`StationaryConfig`.
TERMS = {"chroma": "lambda_chroma", "height": "lambda_height", "floor": "diffuse_floor"}


def photo_case(path: str, size: int) -> Case:
    """The photo read and prepared as ``matforge capture --size SIZE`` does (its defaults otherwise)."""
    from matforge.io.images import read_photo_tensor
    from matforge.io.prepare import prepare_photo
    from matforge.pipeline import CaptureOptions
    from matforge.render.flash import PAPER

    opts = CaptureOptions(working_size=size)
    linear, _ = read_photo_tensor(Path(path), curve=opts.curve, min_side=64)
    discard_border, working_size = opts.photo_preparation()
    photo, record = prepare_photo(linear, discard_border=discard_border, working_size=working_size,
                                  allow_upscale=False, edge_highlight="centre", fov_deg=opts.fov_deg)
    return Case(Path(path).stem, photo, None, PAPER.replace(fov_deg=record["fov_deg"]), "")


def main() -> None:
    ap = suite_parser(__doc__)
    ap.add_argument("--term", default="chroma", choices=sorted(TERMS))
    ap.add_argument("--lambdas", default="0,1,3,10")
    ap.add_argument("--photo", default=None)
    ap.add_argument("--set", default=None, metavar="FIELD=V1,V2",
                    help="one more StationaryConfig field for every run (``fitted=diffuse,relief_gain``: a tuple)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    lambdas = [float(v) for v in args.lambdas.split(",")]
    if args.photo:
        cases = [photo_case(args.photo, args.size)]
    else:
        cases = suite_cases(args)
    fixed = config_fields(args.set)
    rows = []
    for case in cases:
        row = {"case": case.name}
        for lam in lambdas:
            config = StationaryConfig(**fixed, **{TERMS[args.term]: lam})
            m = stationary_maps(case.photo, settings=case.settings, config=config)
            r = {"imprint": imprint_scores(m)["imprint/max"], "chroma_imprint": chroma_imprint(m.diffuse)}
            if case.maps is not None:
                r["rmse"] = novel_light_rmse(m, case.settings, case.maps, case.settings)
                r["diffuse_rmse"] = gain_aligned_rmse(m.diffuse, case.maps.diffuse, torch.ones_like(m.roughness) > 0)
                r["normal_deg"] = float(angular_error_deg(m.normal, case.maps.normal).mean())
            row[str(lam)] = r
        rows.append(row)
        print(f"{case.name:24s} " + "  ".join(
            f"λ{lam:g}: " + " ".join(f"{k} {v:.4f}" for k, v in row[str(lam)].items()) for lam in lambdas), flush=True)
    keys = list(rows[0][str(lambdas[0])])
    summary = {str(lam): {k: statistics.mean(r[str(lam)][k] for r in rows) for k in keys} for lam in lambdas}
    if "rmse" in keys:
        for lam in lambdas:
            summary[str(lam)]["lower_rmse_than_0"] = sum(r[str(lam)]["rmse"] < r[str(lambdas[0])]["rmse"] for r in rows)
    print("mean " + "  ".join(f"λ{lam}: " + " ".join(f"{k} {v:.4f}" for k, v in summary[str(lam)].items())
                              for lam in lambdas))
    stem = Path(args.photo).stem if args.photo else args.suite + (f"_seed{args.seed}" if args.seed else "")
    stem += f"_{args.set.replace('=', '')}" if args.set else ""
    out = HERE / "results" / f"probe_{args.term}_{stem}_{args.size}px_l{','.join(f'{v:g}' for v in lambdas)}.json"
    write_record(out, "probe_loss_weight.py", args, summary=summary, cases=rows)


if __name__ == "__main__":
    main()
