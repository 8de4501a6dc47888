"""Probe: does a phone's processing of the photo bring the flash back into the default capture's maps?

The suites' photos are encoded as the README asks of a photo (sRGB, 8 bits, no processing). A phone's camera app
does more: a tone curve that lifts the mid-tones and rolls the highlight off (a shoulder; here
t(x) = (1 + k) x / (1 + k x), which keeps black and white and compresses the highlight by 1 + k), then JPEG. The
fit decodes such a photo as sRGB, so the highlight it sees is flatter and wider than the flash made it. For every
case of a suite this captures the suite's own photo and the same render through such a pipeline (``--pipelines``,
``kK_qQ[s444][_eE][_uU]``: shoulder k, JPEG quality Q (q0: no JPEG; 4:2:0 chroma as phones save it, ``s444``:
full), exposure E times the suite's (a darker photo: E < 1), unsharp mask of amount U (radius 1 px) on the encoded
image, as camera apps sharpen),
with the default capture, and prints each map's flash imprint (mean / local contrast,
``eval.metrics.flash_imprint``), the worst over the maps, the worst difference from the true maps' own
(``eval.metrics.imprint_vs_truth``), and the novel-light render RMSE (sRGB, the bench's conditions) after one
least-squares gain on the result's renders (a phone's photo is brighter than the suite's, and a gain is what a
user's exposure leaves open anyway), beside the capture's base alone (iteration 0, as the bench's
``stationary-base``) and the heuristic's on the same photo (the instant preview). Writes
``benchmarks/results/probe_camera_pipeline_{suite}.json`` (with other ``--pipelines`` than the default, their names
after the suite's). With ``--calibrated`` each pipeline's photo is also linearised through the camera response that
``matforge calibrate-camera`` fits to the same pipeline's photo of a grey scale in even light (``NAME+cam``;
records ``..._calibrated.json``). With ``--chroma`` each 4:2:0 JPEG's photo is also read with its chroma brought to full
resolution by the luma-guided upsampling ``matforge capture`` applies to such files
(``imaging.guided_chroma_upsampling``;
``NAME+gc``; records ``..._chroma.json``). With ``--lobes-only`` it runs the heuristic's highlight fit
alone (the default capture's starting lobe; seconds) and prints its global specular / roughness for each photo
beside the truth's means (``probe_camera_pipeline_lobes_{suite}.json``).

    .venv/bin/python benchmarks/probe_camera_pipeline.py --suite procedural --seed 2      # ~10 min, 1 thread
    .venv/bin/python benchmarks/probe_camera_pipeline.py --suite supertuxkart
    .venv/bin/python benchmarks/probe_camera_pipeline.py --suite supertuxkart --lobes-only \
        --pipelines k1_q90,k1_q0,k3_q85
    .venv/bin/python benchmarks/probe_camera_pipeline.py --suite supertuxkart --calibrated   # ~18 min
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import torch

from matforge.eval.metrics import imprint_scores, imprint_vs_truth, novel_light_rmse_after_gain
from matforge.io.camera import CameraResponse, fit_response
from matforge.imaging import guided_chroma_upsampling
from matforge.materials.maps import decode_photo, encode_photo
from matforge.methods.heuristic import fit_highlight, heuristic_maps
from matforge.methods.stationary import StationaryConfig, stationary_maps
from matforge.simulation.photo import (flash_photo, grey_scale_light, quantise, sharpened, shoulder_curve,
                                       to_linear)

from _suite_args import suite_cases, suite_parser, suite_stem, write_record  # noqa: E402  (beside this script)

HERE = Path(__file__).resolve().parent
MAPS = ("diffuse", "specular", "roughness", "height")
NOISE_STD = 0.01
DEFAULT_PIPELINES = "k1_q90,k3_q85"
#: The noise seed of ``--calibrated``'s grey scale.
CALIBRATION_SEED = 10_000
#: The pipelines of the ``--lobes-only`` records named without them.
LOBE_PIPELINES = "k1_q90,k1_q0,k3_q85"


class Pipeline(NamedTuple):
    """A phone-like pipeline (module docstring): shoulder k, JPEG quality (0: none), exposure factor on the suite's,
    whether the JPEG keeps full-resolution chroma, and the unsharp-mask amount (radius 1 px, in encoded values)."""

    shoulder: float
    quality: int
    exposure: float = 1.0
    full_chroma: bool = False
    sharpen: float = 0.0


def parse_pipeline(name: str) -> Pipeline:
    """``kK_qQ[s444][_eE][_uU]`` as a :class:`Pipeline` (``s444``: full-resolution chroma, else 4:2:0, what phones
    save; ``eE``: exposure factor, default 1; ``uU``: unsharp-mask amount, default 0)."""
    try:
        k, q, *rest = name.split("_")
        full_chroma = q.endswith("s444")
        q = q.removesuffix("s444")
        options = {x[0]: float(x[1:]) for x in rest}
        assert k[0] == "k" and q[0] == "q" and len(options) == len(rest) and set(options) <= {"e", "u"}
        return Pipeline(float(k[1:]), int(q[1:]), options.get("e", 1.0), full_chroma, options.get("u", 0.0))
    except (ValueError, AssertionError, IndexError):
        raise ValueError(f"--pipelines: {name!r} is not kK_qQ[s444][_eE][_uU] (e.g. k1_q90, k0_q90s444, "
                         "k0_q0_e0.4, k1_q90_u1)") from None


def phone_pipeline(linear: torch.Tensor, pipeline: Pipeline, seed: int) -> np.ndarray:
    """An exposed linear image ``(1, 3, H, W)`` through a phone-like pipeline (noise, tone curve, sRGB, sharpening,
    8 bits, JPEG): the file's values, ``(H, W, 3)`` uint8."""
    noisy = (linear + NOISE_STD * torch.randn(linear.shape, generator=torch.Generator().manual_seed(seed))).clamp(0, 1)
    encoded = sharpened(encode_photo(shoulder_curve(noisy, pipeline.shoulder), "srgb"), pipeline.sharpen)
    rgb = quantise(encoded, 8)
    if pipeline.quality:
        full = pipeline.full_chroma
        sampling = cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444 if full else cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420
        options = [cv2.IMWRITE_JPEG_QUALITY, pipeline.quality, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, sampling]
        _, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), options)
        rgb = np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
    return rgb


def phone_photo(case, pipeline: Pipeline, seed: int) -> np.ndarray:
    """The case's exposed render (times the pipeline's exposure) through :func:`phone_pipeline`: the file's
    values."""
    _, clean = flash_photo(case.maps, case.settings, noise_std=0.0, auto_expose=False)
    return phone_pipeline(pipeline.exposure * clean, pipeline, seed)


def camera_response(pipeline: Pipeline) -> CameraResponse:
    """``matforge calibrate-camera``'s response from a Kodak Q-13 grey scale photographed in even light through the
    same pipeline, its white step at 0.9 of the sensor's white (bright but not white, as the README asks; the
    grey scale's exposure is its own: a fixed curve of the sensor's value reads the same at any exposure)."""
    return fit_response(_encoded(phone_pipeline(grey_scale_light(white=0.9), pipeline, seed=CALIBRATION_SEED)))


def _encoded(rgb: np.ndarray) -> torch.Tensor:
    """A file's 8-bit values as ``(1, 3, H, W)`` in [0, 1]."""
    return torch.from_numpy(rgb.astype(np.float32) / 255.0).permute(2, 0, 1).unsqueeze(0)


def gain_aligned_rmse(maps, case) -> float:
    """Mean novel-light render RMSE (sRGB) of ``maps`` against the truth's after one least-squares gain (linear)
    on all of ``maps``' renders."""
    return novel_light_rmse_after_gain(maps, case.maps, case.settings)


def photos_of(case, i: int, pipelines: dict[str, Pipeline], responses: dict[str, CameraResponse] | None = None,
              chroma: bool = False) -> dict[str, torch.Tensor]:
    """The case's own photo and its render through each pipeline (noise seed ``i``, the case's index), decoded as
    sRGB; with ``responses``, each pipeline's photo also through its camera response (``NAME+cam``); with
    ``chroma``, each 4:2:0 JPEG's also with its chroma restored (``NAME+gc``), and its ``NAME+cam`` too: both as
    ``matforge capture`` reads such a file by default."""
    out = {"suite": case.photo}
    for p, pipe in pipelines.items():
        rgb = phone_photo(case, pipe, seed=i)
        out[p] = to_linear(rgb, "srgb")
        encoded = _encoded(rgb)
        if chroma and pipe.quality and not pipe.full_chroma:
            encoded = guided_chroma_upsampling(encoded, "4:2:0")
            out[p + "+gc"] = decode_photo(encoded, "srgb")
        if responses is not None:
            out[p + "+cam"] = responses[p].decode(encoded)
    return out


def record_path(args, kind: str, default_pipelines: str) -> Path:
    """Where a record goes: named by the suite, and by ``--pipelines`` where they are not ``default_pipelines``
    (and ``_calibrated`` with ``--calibrated``, ``_chroma`` with ``--chroma``)."""
    tag = "" if args.pipelines == default_pipelines else "_" + args.pipelines.replace(",", "+")
    tag += "_calibrated" if getattr(args, "calibrated", False) else ""
    tag += "_chroma" if getattr(args, "chroma", False) else ""
    return HERE / "results" / f"probe_camera_pipeline{kind}_{suite_stem(args)}{tag}.json"


def main() -> None:
    ap = suite_parser(__doc__)
    ap.add_argument("--pipelines", default=DEFAULT_PIPELINES, help="comma-separated kK_qQ[_eE] (module docstring)")
    ap.add_argument("--lobes-only", action="store_true", help="the heuristic's highlight fit alone (module docstring)")
    ap.add_argument("--calibrated", action="store_true",
                    help="also each pipeline's photo linearised by its calibrate-camera response (module docstring)")
    ap.add_argument("--chroma", action="store_true",
                    help="also each 4:2:0 JPEG's photo with its chroma restored by guided upsampling "
                         "(module docstring)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    try:
        pipelines = {p: parse_pipeline(p) for p in args.pipelines.split(",")}
    except ValueError as e:
        ap.error(str(e))  # exit 2, as for any other wrong option
    responses = {p: camera_response(pipe) for p, pipe in pipelines.items()} if args.calibrated else None
    for p, r in (responses or {}).items():
        print(f"{p}: calibrate-camera reads γ {r.summary()['gamma_mid']:.2f} / {r.summary()['gamma_top']:.2f}, "
              f"sharpening {r.sharpen:.2f} (blur σ {r.blur_sigma:.2f} px)")
    if args.lobes_only:
        lobes(args, pipelines, responses)
        return
    rows = []
    for i, case in enumerate(suite_cases(args)):
        truth = imprint_scores(case.maps)
        row = {"case": case.name, "truth": truth, "photos": {}}
        for name, photo in photos_of(case, i, pipelines, responses, args.chroma).items():
            maps = stationary_maps(photo, settings=case.settings)
            s = imprint_scores(maps)
            row["photos"][name] = {"scores": s, "vs_truth": imprint_vs_truth(s, truth),
                                   "rmse_gain_aligned": gain_aligned_rmse(maps, case),
                                   "base_rmse_gain_aligned": gain_aligned_rmse(stationary_maps(
                                       photo, settings=case.settings, config=StationaryConfig(iterations=0)), case),
                                   "heuristic_rmse_gain_aligned": gain_aligned_rmse(
                                       heuristic_maps(photo, settings=case.settings), case)}
        rows.append(row)
        print(f"{case.name:18s} truth {truth['imprint/max']:.2f} | " + " | ".join(
            f"{n} {r['scores']['imprint/max']:.2f} ({r['vs_truth']:.2f}) rmse {r['rmse_gain_aligned']:.4f} / base "
            f"{r['base_rmse_gain_aligned']:.4f} / heur {r['heuristic_rmse_gain_aligned']:.4f} "
            + " ".join(f"{m[:2]} {r['scores'][f'imprint/{m}/mean']:+.2f}/{r['scores'][f'imprint/{m}/contrast']:+.2f}"
                       for m in MAPS)
            for n, r in row["photos"].items()), flush=True)
    summary = {}
    for name in rows[0]["photos"]:
        summary[name] = {"imprint_within_0.15": sum(r["photos"][name]["scores"]["imprint/max"] <= 0.15 for r in rows),
                         "vs_truth_within_0.15": sum(r["photos"][name]["vs_truth"] <= 0.15 for r in rows),
                         "worst": max(r["photos"][name]["scores"]["imprint/max"] for r in rows),
                         **{k: sum(r["photos"][name][k] for r in rows) / len(rows)
                            for k in ("rmse_gain_aligned", "base_rmse_gain_aligned", "heuristic_rmse_gain_aligned")
                            if k in rows[0]["photos"][name]}}
        print(f"  {name}: imprint within ±0.15 on {summary[name]['imprint_within_0.15']}/{len(rows)}, within ±0.15 "
              f"of the truth's on {summary[name]['vs_truth_within_0.15']}/{len(rows)}, "
              f"worst {summary[name]['worst']:.2f}, novel-light RMSE after a gain "
              f"{summary[name]['rmse_gain_aligned']:.4f} (base {summary[name]['base_rmse_gain_aligned']:.4f}, "
              f"heuristic {summary[name]['heuristic_rmse_gain_aligned']:.4f})")
    print(f"  the true maps' own within ±0.15 on {sum(r['truth']['imprint/max'] <= 0.15 for r in rows)}/{len(rows)}")
    write_record(record_path(args, "", DEFAULT_PIPELINES), "probe_camera_pipeline.py", args, summary=summary,
                 cases=rows)


def lobes(args, pipelines: dict[str, Pipeline],
          responses: dict[str, CameraResponse] | None = None) -> None:
    """``--lobes-only``: the highlight fit's global (specular, roughness) of every photo beside the truth's means."""
    rows = []
    for i, case in enumerate(suite_cases(args)):
        photos = photos_of(case, i, pipelines, responses, args.chroma)
        row = {"case": case.name, "truth": [float(case.maps.specular.mean()), float(case.maps.roughness.mean())],
               "fit": {n: list(fit_highlight(ph, case.settings)[1:]) for n, ph in photos.items()}}
        rows.append(row)
        print(f"{case.name:26s} truth {row['truth'][0]:.3f} / {row['truth'][1]:.2f} | "
              + " | ".join(f"{n} {s:.3f} / {r:.2f}" for n, (s, r) in row["fit"].items()), flush=True)
    floor = {n: sum(r["fit"][n][0] <= 0.0101 and r["fit"][n][1] <= 0.101 for r in rows) for n in rows[0]["fit"]}
    print("  at the fit's floor (specular 0.01, roughness 0.1): " + ", ".join(f"{n} {v}/{len(rows)}"
                                                                           for n, v in floor.items()))
    write_record(record_path(args, "_lobes", LOBE_PIPELINES), "probe_camera_pipeline.py", args, floor=floor,
                 cases=rows)


if __name__ == "__main__":
    main()
