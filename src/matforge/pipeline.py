"""The capture pipeline: photo → prepared linear image → maps (heuristic or the seed-000 GAN) → exports.

The command line and folder batches call :func:`capture`; everything a result needs to be
reproduced is written to its ``manifest.json``.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from matforge.devices import resolve_device
from matforge.errors import UserError
from matforge.io import outdir

#: Where a GAN capture's training writes its curves (``OUT/model/``).
CURVES_NAME = "training_curves.png"


class Interrupted(UserError):
    """Training was stopped (Ctrl-C or SIGTERM) after saving a resumable checkpoint."""

    exit_code = 130

METHODS = ("gan", "heuristic")
SCALES = (1, 2, 4, 8, 16)
#: The viewer embeds its maps in the page; larger results are subsampled for it.
VIEWER_MAX_SIDE = 2048
#: The preview sheet's and the report's renders are made from maps subsampled to this side.
PREVIEW_MAX_SIDE = 1024


@dataclass
class CaptureOptions:
    """What ``matforge capture`` does; every field lands in the manifest."""

    method: str = "gan"
    preset: str = "fast"
    scale: int = 2
    fov_deg: float = 66.0
    working_size: int | None = 1024
    discard_border: float = 0.0
    curve: str = "auto"
    normal_convention: str = "opengl"
    bits: int = 16
    formats: tuple[str, ...] = ("png", "gltf", "usd")
    iterations: int | None = None
    seed: int | None = None
    relief: float | None = None
    device: str = "auto"
    resume: bool = False
    force: bool = False
    progress: bool = True
    extra: dict = field(default_factory=dict)

    def validate(self) -> None:
        if self.method not in METHODS:
            raise UserError(f"unknown method {self.method!r}; use one of {', '.join(METHODS)}")
        if self.scale not in SCALES:
            raise UserError(f"--scale must be one of {', '.join(map(str, SCALES))}, got {self.scale}")
        if self.method == "heuristic" and self.scale != 1:
            raise UserError("the heuristic method recovers maps at the photo's size; use --scale 1 with it")
        if self.method == "gan" and self.scale == 1:
            raise UserError("the GAN synthesises at 2x per pass; use --scale 2, 4, 8 or 16")
        if self.bits not in (8, 16):
            raise UserError(f"--bits must be 8 or 16, got {self.bits}")
        if self.normal_convention not in ("opengl", "directx"):
            raise UserError(f"--normal must be opengl or directx, got {self.normal_convention!r}")
        if not 0.0 <= self.discard_border < 0.9:
            raise UserError(f"--discard-border must be in [0, 0.9), got {self.discard_border}")
        if not 1.0 < self.fov_deg < 179.0:
            raise UserError(f"--fov must be between 1 and 179 degrees, got {self.fov_deg}")
        bad = [f for f in self.formats if f not in ("png", "exr", "gltf", "usd")]
        if bad:
            raise UserError(f"unknown format(s) {', '.join(bad)}; use png, exr, gltf, usd")
        if self.working_size is not None and self.working_size < 64:
            raise UserError(f"--size must be at least 64 pixels, got {self.working_size}")
        if self.relief is not None:
            if not (math.isfinite(self.relief) and 0.0 <= self.relief <= 4.0):
                raise UserError(f"--relief must be between 0 (flat normals) and 4, got {self.relief}")
            if self.method == "gan" and self.preset == "paper":
                raise UserError("--relief sets the relief of the heuristic maps the fast preset starts from; "
                                "the paper preset has none (use --preset fast or --method heuristic)")


def capture(photo: Path, out: Path, opts: CaptureOptions) -> dict:
    """Run one capture; returns a summary (paths, timings). Raises :class:`UserError` on bad input.

    Nothing is written for a photo that cannot be read; a failed capture leaves no staging folder,
    except an interrupted training, whose checkpoint ``--resume`` continues from.
    """
    from matforge.io.images import read_photo_tensor
    from matforge.io.prepare import prepare_photo
    from matforge.render.flash import PAPER

    opts.validate()
    t0 = time.perf_counter()
    outdir.check_target(out, opts.force)
    config = gan_config(opts) if opts.method == "gan" else None
    curve = opts.curve
    if curve == "auto" and config is not None:
        curve = config.photo_curve  # as the preset says (paper: x^2.2, fast: the exact sRGB curve)
    linear, info = read_photo_tensor(photo, curve=curve, min_side=64)
    prepared, prep_record = prepare_photo(linear, discard_border=opts.discard_border, working_size=opts.working_size,
                                         allow_upscale=False, edge_highlight="centre", fov_deg=opts.fov_deg)
    settings = config.render_settings() if config is not None else PAPER.replace(fov_deg=opts.fov_deg)
    timings = {"read_prepare_s": time.perf_counter() - t0}
    record: dict = {"options": _jsonable(asdict(opts)), "photo": {"path": str(photo), **info}, "prepare": prep_record}
    stage = outdir.begin(out, opts.force, resume=opts.resume)
    try:
        return _capture_into(stage, out, opts, linear, prepared, settings, config, record, timings, t0)
    except Interrupted:
        raise  # the checkpoint in the staging folder is what --resume continues from
    except Exception:
        if not opts.resume:
            shutil.rmtree(stage, ignore_errors=True)
        raise


def _capture_into(stage: Path, out: Path, opts: CaptureOptions, linear, prepared, settings, config, record: dict,
                  timings: dict, t0: float) -> dict:
    """The method, the exports, the viewer and the report, written into ``stage``, then moved to ``out``."""
    from matforge.export import export_all
    from matforge.viewer.html import write_viewer
    from matforge.viewer.report import write_report

    if opts.method == "heuristic":
        from matforge.methods.heuristic import heuristic_maps

        t = time.perf_counter()
        maps = heuristic_maps(prepared, settings=settings, relief=1.0 if opts.relief is None else opts.relief)
        timings["method_s"] = time.perf_counter() - t
    else:
        maps, gan_dict, gan_timings = _run_gan(prepared, stage, opts, config)
        record["gan"] = gan_dict
        timings.update(gan_timings)

    t = time.perf_counter()
    renders = preview_renders(_at_most(maps, PREVIEW_MAX_SIDE), settings)
    written = export_all(maps, stage, formats=[*opts.formats, "preview"], bits=opts.bits,
                         normal_convention=opts.normal_convention, config=record,
                         renderer_settings=settings, renders=renders, overwrite=True)
    files = [p for paths in written.values() for p in paths]
    timings["export_s"] = time.perf_counter() - t
    small = _at_most(maps, VIEWER_MAX_SIDE)
    write_viewer(stage, small, settings, photo=prepared, normal_convention="opengl")
    files.append(stage / "viewer.html")
    timings["total_s"] = time.perf_counter() - t0
    curves = stage / "model" / CURVES_NAME
    write_report(stage, photo=linear, prepared=prepared, maps=small, renders=renders,
                 curves_png=curves if curves.is_file() else None, timings=timings, config=record)
    _write_json(stage / "timings.json", timings)
    outdir.commit(stage, out)
    return {"out": str(out), "files": [str(f) for f in files], "timings": timings, "size": list(maps.shape[1:])}


def _at_most(maps, max_side: int):
    """``maps`` subsampled so that no side exceeds ``max_side`` (for previews, the viewer, the report)."""
    _, h, w = maps.shape
    step = max(1, -(-max(h, w) // max_side))
    return maps.map(lambda t: t[..., ::step, ::step]) if step > 1 else maps


def preview_renders(maps, settings) -> dict[str, torch.Tensor]:
    """Renders for the preview sheet and report: the co-located flash and two moved point lights."""
    from matforge.render.flash import render

    d = settings.camera_distance
    lights = {"flash": None, "light upper left": (-0.6, 0.6, d), "light right": (0.9, 0.0, 0.6 * d)}
    out = {}
    for name, pos in lights.items():
        s = settings if pos is None else settings.replace(light="point", light_position=pos)
        out[name] = render(maps, s)
    return out


def synthesis_progress(enabled: bool):
    """A rich progress display for the expansion passes and their tiles (a null context when disabled)."""
    import contextlib

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    if not enabled:
        return contextlib.nullcontext(None)
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    TextColumn("ETA"), TimeRemainingColumn())


def gan_config(opts: CaptureOptions):
    """The training configuration of a GAN capture: the preset with the command line's overrides."""
    from matforge.methods.egsr2020.config import PRESETS

    if opts.preset not in PRESETS:
        raise UserError(f"unknown preset {opts.preset!r}; use one of {', '.join(PRESETS)}")
    changes: dict = {"fov_deg": opts.fov_deg}
    if opts.iterations is not None:
        if opts.iterations < 1:
            raise UserError(f"--iterations must be at least 1, got {opts.iterations}")
        changes["iterations"] = opts.iterations
    if opts.seed is not None:
        changes["seed"] = opts.seed
    base = PRESETS[opts.preset]
    if opts.relief is not None:
        if base.network.base == "none":
            raise UserError(f"--relief needs a preset that starts from the heuristic's maps; {opts.preset!r} does not")
        changes["network"] = dataclasses.replace(base.network, base_relief=float(opts.relief))
    return base.replace(**changes)


def _run_gan(prepared: torch.Tensor, stage: Path, opts: CaptureOptions, config):
    from matforge.methods.egsr2020.inference import expand
    from matforge.methods.egsr2020.training import train

    device = resolve_device(opts.device)
    t = time.perf_counter()
    result = train(prepared, config, out_dir=stage / "model", progress=opts.progress, resume=opts.resume,
                   device=device)
    if result.status != "completed":
        raise Interrupted(f"training stopped at iteration {result.iteration} of {config.iterations}; "
                          f"its checkpoint is in {stage / 'model'}: run the same command with --resume to go on")
    train_s = time.perf_counter() - t
    t = time.perf_counter()
    with synthesis_progress(opts.progress) as bar:
        # the trainer's heuristic base of this photo, not computed again
        maps = expand(result.generator, prepared, opts.scale, settings=config.render_settings(), device=device,
                      progress=bar, base=result.base)
    return maps.to("cpu"), config.to_dict(), {"train_s": train_s, "synthesis_s": time.perf_counter() - t}


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _write_json(path: Path, data) -> None:
    import json
    import os

    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_jsonable(data), indent=2))
    os.replace(tmp, path)
