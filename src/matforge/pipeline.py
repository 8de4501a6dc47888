"""The capture pipeline: photo → prepared linear image → maps → larger, square maps → exports.

Methods: ``stationary`` (the default: per-photo inverse rendering under a stationarity prior,
:mod:`matforge.methods.stationary`), ``gan`` (the EGSR 2020 per-photo GAN) and ``heuristic`` (the
instant, learning-free preview). Sizes (:mod:`matforge.sizing`): ``upscale`` keeps the photo's layout
with more pixels, ``synthesis`` makes new texture larger than the photo; results are square.

The command line and folder batches call :func:`capture`; everything a result needs to be
reproduced is written to its ``manifest.json``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from matforge.devices import resolve_device
from matforge.errors import UserError
from matforge.io import outdir
from matforge.io.images import check_bits
from matforge.io.jsonfile import to_jsonable, write_json
from matforge.materials.maps import NORMAL_CONVENTIONS
from matforge.render.flash import PAPER, RenderSettings
from matforge.threads import ThreadPolicy

#: Where a GAN capture's training writes its curves (``OUT/model/``).


class Interrupted(UserError):
    """Training was stopped (Ctrl-C or SIGTERM) after saving a resumable checkpoint."""

    exit_code = 130

METHODS = ("stationary", "gan", "heuristic")
SCALES = (1, 2, 4, 8, 16)
#: ``auto`` picks the mode of the method: upscaling for the 1x methods (it measures better, see
#: ``benchmarks/README.md``), for the GAN what its preset does (paper: synthesis, fast: upscale).
ENLARGE = ("auto", "upscale", "synthesis")
#: The falloffs a photo's flash is taken to have: the EGSR 2020 paper's light without any, a point source's.
FLASH_FALLOFFS = ("none", "inverse_square")
#: ``capture --falloff``: fitted to the photo (``auto``), or one of :data:`FLASH_FALLOFFS`.
FALLOFFS = ("auto", *FLASH_FALLOFFS)
#: Output sides a user may ask for (square maps).
MIN_OUTPUT_SIZE, MAX_OUTPUT_SIZE = 64, 16384
#: The field of view of a photo whose EXIF does not give it: the EGSR 2020 paper's camera.
DEFAULT_FOV = PAPER.fov_deg

#: The paper's photo preparation (EGSR 2020 Sec. 4.1), the defaults of ``--preset paper``.
PAPER_DISCARD_BORDER = 0.37
PAPER_WORKING_SIZE = 1632
#: The viewer embeds its maps in the page; larger results are subsampled for it.
VIEWER_MAX_SIDE = 2048
#: The preview sheet's and the report's renders are made from maps subsampled to this side.
PREVIEW_MAX_SIDE = 1024


@dataclass
class CaptureOptions:
    """What ``matforge capture`` does; every field lands in the manifest."""

    method: str = "stationary"
    preset: str = "fast"
    scale: int = 2
    enlarge: str = "auto"
    output_size: int | None = None
    tileable: bool = False
    fov_deg: float | None = None
    falloff: str = "auto"
    working_size: int | None = None
    discard_border: float | None = None
    curve: str = "auto"
    camera: Path | None = None
    chroma: str = "auto"
    normal_convention: str = "opengl"
    bits: int = 16
    formats: tuple[str, ...] = field(default_factory=lambda: default_formats())
    name: str | None = None
    presets: tuple[str, ...] = ()
    displacement: float | None = None
    iterations: int | None = None
    seed: int | None = None
    relief: float | None = None
    relief_prior: str | None = None
    relief_model: Path | None = None
    device: str = "auto"
    threads: int | None = None
    resume: bool = False
    force: bool = False
    progress: bool = True
    extra: dict = field(default_factory=dict)

    def photo_preparation(self) -> tuple[float, int]:
        """``(discard_border, working_size)``: as given, or the method's defaults. The GAN's paper preset
        prepares photos as the paper does (Sec. 4.1: the outer 37% discarded, 1632 px long side, the size of
        its 1632x1224 training photos); everything else keeps the whole photo at up to 1024 px."""
        paper = self.method == "gan" and self.preset == "paper"
        border = self.discard_border if self.discard_border is not None else (PAPER_DISCARD_BORDER if paper else 0.0)
        size = self.working_size if self.working_size is not None else (PAPER_WORKING_SIZE if paper else 1024)
        return border, size

    def photo_chroma(self) -> str:
        """How a JPEG's subsampled chroma is read (``io.images.read_photo_tensor``): as given, or for ``auto`` guided
        by the luma, except for the GAN's paper preset, which reads photos as the paper's code does (decoded)."""
        if self.chroma != "auto":
            return self.chroma
        return "decoded" if self.method == "gan" and self.preset == "paper" else "guided"

    def photo_fov(self, photo: Path, width: int, height: int) -> tuple[float, str, bool]:
        """The camera's horizontal field of view over the photo as displayed (``width`` x ``height``), degrees,
        where it came from, and whether the photo's EXIF had a say (its field of view, or one it no longer holds):
        as given (``--fov``); else, but for the GAN's paper preset (which assumes the paper's camera), what the
        photo's EXIF says (:func:`matforge.io.images.exif_field_of_view`); else the EGSR 2020 paper's 66°."""
        if self.fov_deg is not None:
            return float(self.fov_deg), "--fov", False
        if self.method == "gan" and self.preset == "paper":
            return DEFAULT_FOV, "the EGSR 2020 paper's camera (the GAN's paper preset)", False
        from matforge.io.images import exif_field_of_view

        exif = exif_field_of_view(photo, width, height)
        if exif.deg is None or not 1.0 < exif.deg < 179.0:
            return DEFAULT_FOV, f"{exif.source}: the EGSR 2020 paper's {DEFAULT_FOV:g}°", exif.stale
        return exif.deg, exif.source, True

    def photo_falloff(self, prepared: torch.Tensor, settings: RenderSettings) -> tuple[RenderSettings, dict]:
        """The render settings of the prepared photo with the flash's falloff (``--falloff``), and a record: as given,
        or for ``auto`` fitted to the photo (:func:`matforge.methods.heuristic.fit_falloff`); the GAN's presets keep
        their renderer's light (the paper's, without falloff)."""
        if self.method == "gan":
            return settings, {"falloff": settings.falloff, "source": "the GAN preset's renderer"}
        if self.falloff != "auto":
            return settings.replace(falloff=self.falloff), {"falloff": self.falloff, "source": "--falloff"}
        from matforge.methods.heuristic import fit_falloff

        fitted, fit = fit_falloff(prepared, settings.replace(falloff="none"))
        return fitted, {"falloff": fitted.falloff, "cone_exponent": fit.get("cone_exponent"), "source": "fitted",
                        "identified": fit.get("identified"), "costs": fit.get("costs"),
                        "colour_used": fit.get("colour_used")}

    def stationary_config(self):
        """The stationary fit's :class:`~matforge.methods.stationary.StationaryConfig` with the command line's
        overrides (it checks their values)."""
        from matforge.methods.stationary import StationaryConfig

        return StationaryConfig(**({} if self.iterations is None else {"iterations": self.iterations}),
                                **({} if self.relief is None else {"relief": self.relief}),
                                **({} if self.relief_prior is None else {"relief_prior": self.relief_prior}),
                                **({} if self.relief_model is None
                                   else {"relief_model": str(Path(self.relief_model).resolve())}))

    def validate(self) -> None:
        if self.method not in METHODS:
            raise UserError(f"unknown method {self.method!r}; use one of {', '.join(METHODS)}")
        if self.scale not in SCALES:
            raise UserError(f"--scale must be one of {', '.join(map(str, SCALES))}, got {self.scale}")
        if self.method == "gan" and self.scale == 1:
            raise UserError("the GAN synthesises at 2x per pass; use --scale 2, 4, 8 or 16")
        if self.iterations is not None and self.iterations < 1:
            raise UserError(f"--iterations must be at least 1, got {self.iterations}")
        if self.enlarge not in ENLARGE:
            raise UserError(f"--enlarge must be one of {', '.join(ENLARGE)}, got {self.enlarge!r}")
        if self.method == "gan" and self.enlarge not in ("auto", gan_enlarge_mode(self.preset)):
            raise UserError(f"the GAN's {self.preset!r} preset does {gan_enlarge_mode(self.preset)}, not "
                            f"{self.enlarge}; use --enlarge auto, or --method stationary for {self.enlarge}")
        if self.output_size is not None and not MIN_OUTPUT_SIZE <= self.output_size <= MAX_OUTPUT_SIZE:
            raise UserError(f"--output-size must be between {MIN_OUTPUT_SIZE} and {MAX_OUTPUT_SIZE} pixels, "
                            f"got {self.output_size}")
        check_bits(self.bits, "--bits")
        if self.normal_convention not in NORMAL_CONVENTIONS:
            raise UserError(f"--normal must be opengl or directx, got {self.normal_convention!r}")
        if self.discard_border is not None and not 0.0 <= self.discard_border < 0.9:
            raise UserError(f"--discard-border must be in [0, 0.9), got {self.discard_border}")
        if self.fov_deg is not None and not 1.0 < self.fov_deg < 179.0:
            raise UserError(f"--fov must be between 1 and 179 degrees, got {self.fov_deg}")
        if self.falloff not in FALLOFFS:
            raise UserError(f"--falloff must be one of {', '.join(FALLOFFS)}, got {self.falloff!r}")
        if self.method == "gan" and self.falloff != "auto":
            raise UserError("the GAN's presets render with their own light (the paper's, without falloff); leave "
                            "--falloff out, or use --method stationary")
        from matforge.export import check_request

        check_request(self.formats, self.name, self.presets, self.displacement)
        if "usd" in self.formats:
            from matforge.export.usd import USD_HINT, usd_available

            if not usd_available():
                raise UserError(USD_HINT)
        if self.threads is not None and self.threads < 1:
            raise UserError(f"--threads must be at least 1, got {self.threads}")
        if self.working_size is not None and self.working_size < 64:
            raise UserError(f"--size must be at least 64 pixels, got {self.working_size}")
        if self.relief_model is not None:
            if self.method != "stationary":
                raise UserError("--relief-model is the stationary fit's relief prior; use it with --method stationary")
            if self.relief_prior == "heuristic":
                raise UserError("--relief-model gives the learned relief prior, which --relief-prior heuristic does "
                                "not use; drop one of the two (or use --relief-prior learned or both)")
            if not Path(self.relief_model).is_file():
                raise UserError(f"--relief-model {self.relief_model}: no such file; give a `matforge train-relief` "
                                "run's relief.safetensors")
            from matforge.methods.relief.model_io import load_model as load_relief

            # Read now, so that a wrong file stops the run before anything starts.
            load_relief(self.relief_model)
        from matforge.io.images import check_photo_reading

        check_photo_reading(self.curve, self.photo_chroma(), self.camera is not None)
        if self.camera is not None:
            from matforge.io.camera import load_response

            load_response(self.camera)  # a wrong file stops the run before anything starts
        if self.relief is not None:
            if not (math.isfinite(self.relief) and 0.0 <= self.relief <= 4.0):
                raise UserError(f"--relief must be between 0 (flat normals) and 4, got {self.relief}")
            if self.method == "gan" and self.preset == "paper":
                raise UserError("--relief sets the relief of the heuristic maps the fast preset starts from; "
                                "the paper preset has none (use --preset fast or --method heuristic)")
        if self.method == "stationary":
            self.stationary_config()   # the fit's own checks stop the run before anything is read or said


def default_formats() -> tuple[str, ...]:
    """PNG, glTF and, when usd-core is installed (``matforge[usd]``), USD."""
    from matforge.export.usd import usd_available

    return ("png", "gltf", "usd") if usd_available() else ("png", "gltf")


def gan_enlarge_mode(preset: str) -> str:
    """What a GAN preset's 2x is: the paper's adversarial expansion synthesises new texture; the fast
    preset's residual generator follows the photo's layout (upscaling)."""
    return "synthesis" if preset == "paper" else "upscale"


def enlarge_mode(opts: CaptureOptions) -> str:
    """The size mode a capture gets (:data:`ENLARGE`)."""
    if opts.enlarge != "auto":
        return opts.enlarge
    return gan_enlarge_mode(opts.preset) if opts.method == "gan" else "upscale"


def output_side(opts: CaptureOptions, short_side: int, mode: str) -> int:
    """Side of the square result: ``--output-size``; else, when new texture is synthesised, the power of
    two nearest to the enlarged photo's short side (the sizes engines stream and mip-map); else the
    enlarged photo's short side (no resampling)."""
    if opts.output_size is not None:
        return int(opts.output_size)
    if mode == "synthesis" and opts.method != "gan":
        return 2 ** max(6, round(math.log2(max(1, short_side * opts.scale))))
    return short_side * opts.scale


def capture(photo: Path, out: Path, opts: CaptureOptions) -> dict:
    """Run one capture; returns a summary (paths, timings). Raises :class:`UserError` on bad input.

    Nothing is written for a photo that cannot be read; a failed capture leaves no staging folder,
    except an interrupted training, whose checkpoint ``--resume`` continues from.
    """
    from matforge.io.images import read_photo_tensor
    from matforge.io.prepare import prepare_photo

    opts.validate()
    t0 = time.perf_counter()
    outdir.check_target(out, opts.force)
    config = gan_config(opts) if opts.method == "gan" else None
    curve, response = opts.curve, None
    if opts.camera is not None:
        from matforge.io.camera import load_response

        response = load_response(opts.camera)
    elif curve == "auto" and config is not None:
        curve = config.photo_curve  # as the preset says (paper: x^2.2, fast: the exact sRGB curve)
    linear, info = read_photo_tensor(photo, curve=curve, min_side=64, response=response, chroma=opts.photo_chroma())
    discard_border, working_size = opts.photo_preparation()
    fov_deg, fov_source, fov_from_exif = opts.photo_fov(photo, linear.shape[-1], linear.shape[-2])
    info["fov"] = {"deg": fov_deg, "source": fov_source}
    prepared, prep_record = prepare_photo(linear, discard_border=discard_border, working_size=working_size,
                                         allow_upscale=False, edge_highlight="centre", fov_deg=fov_deg)
    if config is not None and opts.preset != "paper" and min(prepared.shape[-2:]) < config.min_photo_side:
        # a small photo trains on the largest candidate tile it holds twice (paper Sec. 3.1)
        fit = min(prepared.shape[-2:]) // 2 // 8 * 8
        if fit < 16:
            raise UserError(f"the prepared photo is {prepared.shape[-2]}x{prepared.shape[-1]} px, too small for the "
                            "GAN; use --method stationary")
        config = config.replace(tile=fit)
    if config is not None and opts.preset == "paper" and min(prepared.shape[-2:]) < config.min_photo_side:
        h, w = prepared.shape[-2:]
        raise UserError(f"the prepared photo is {w}x{h} px (the {linear.shape[-1]}x{linear.shape[-2]} photo, border "
                        f"{discard_border:g} discarded, cropped around the highlight), but the paper preset's "
                        f"{config.tile} px candidate tiles need at least {config.min_photo_side} px on each side "
                        "(paper Sec. 3.1); use a larger photo, or --preset fast")
    # what the photo says of itself, told once the result folder is taken (an error before it stays one line)
    notes: list[str] = []
    if response is None and info["curve"] == "srgb":
        from matforge.io.images import exif_camera

        info["exif_camera"] = exif_camera(photo)
        if info["exif_camera"] is not None:
            notes.append(f"a camera photo ({info['exif_camera']}) decoded as sRGB; a phone's own tone curve makes the "
                         "material read less glossy: measure it once with `matforge calibrate-camera` and give "
                         "--camera (README, Taking a good photo)")
    if fov_from_exif:
        notes.append(f"field of view {fov_deg:.1f}° across the photo ({fov_source})")
    if not prep_record.get("highlight_stands_out", True):
        notes.append("no flash highlight stands out of this photo (a matte material?); the crop is centred on the "
                     "photo's centre")
    # The prepared photo's own field of view: the crop around the highlight (and a discarded border)
    # narrows it, and every render of the prepared photo must see its flash geometry.
    fov = prep_record["fov_deg"]
    if config is not None:
        config = config.replace(fov_deg=fov)
    settings = config.render_settings() if config is not None else PAPER.replace(fov_deg=fov)
    settings, falloff_record = opts.photo_falloff(prepared, settings)
    if falloff_record["source"] == "fitted" and settings.falloff != "none":
        how = "fitted to the photo" if falloff_record["identified"] else "not told by the photo, taken as"
        notes.append(f"the flash's falloff {how}: {_falloff_words(settings)} (--falloff none: the EGSR 2020 paper's "
                     "light)")
    timings = {"read_prepare_s": time.perf_counter() - t0}
    record: dict = {"options": to_jsonable(asdict(opts), "options"), "photo": {"path": str(photo), **info},
                    "prepare": prep_record, "falloff": falloff_record}
    stage = outdir.begin(out, opts.force, resume=opts.resume)
    if opts.progress:
        import sys

        for note in notes:
            print(f"note: {note}", file=sys.stderr)
    try:
        # The GAN's narrow networks are small work; the stationary fit's FFTs and the paper preset are not.
        small = config is not None and config.network.width < 0.5
        threads = ThreadPolicy(opts.threads, small_work=small)
        try:
            return _capture_into(stage, out, opts, linear, prepared, settings, config, record, timings, t0, threads)
        finally:
            threads.close()
    except Interrupted:
        raise  # the checkpoint in the staging folder is what --resume continues from
    except KeyboardInterrupt:
        if opts.method == "gan":
            raise Interrupted(f"capture interrupted; the training checkpoint in {stage / 'model'} is what "
                              "--resume continues from") from None
        # a stationary fit takes a minute or two and keeps no checkpoint: nothing half-done is left
        shutil.rmtree(stage, ignore_errors=True)
        raise Interrupted(f"capture interrupted; nothing was written to {out}") from None
    except Exception:
        if not opts.resume:
            shutil.rmtree(stage, ignore_errors=True)
        raise
    finally:
        outdir.release(out)  # committed, failed or interrupted: the folder is free again


def _capture_into(stage: Path, out: Path, opts: CaptureOptions, linear, prepared, settings, config, record: dict,
                  timings: dict, t0: float, threads: ThreadPolicy) -> dict:
    """The method, the exports, the viewer and the report, written into ``stage``, then moved to ``out``."""
    from matforge import sizing
    from matforge.eval.metrics import imprint_scores, seam_scores
    from matforge.export import export_all

    mode = enlarge_mode(opts)
    scores: dict = {}
    if opts.method == "gan":
        maps, gan_dict, gan_timings = _run_gan(prepared, stage, opts, config)
        record["gan"] = gan_dict
        timings.update(gan_timings)
    else:
        t = time.perf_counter()
        photo_maps = _recover(prepared, settings, opts, record)
        timings["method_s"] = time.perf_counter() - t
        scores["photo_size"] = imprint_scores(photo_maps)
    side = output_side(opts, min(prepared.shape[-2:]), mode)
    if opts.method == "gan":
        maps = sizing.square(maps, side)
    else:
        t = time.perf_counter()
        maps = sizing.enlarge(photo_maps, opts.scale, mode, seed=0 if opts.seed is None else opts.seed, side=side)
        timings["enlarge_s"] = time.perf_counter() - t
    if opts.tileable:
        maps = sizing.make_tileable(maps)
    record["size"] = {"enlarge": mode, "scale": opts.scale, "output_size": side, "tileable": opts.tileable,
                      "meaning": ("the photo's own layout with more pixels" if mode == "upscale"
                                  else "new texture larger than the photo, maps synthesised together")}
    scores["result"] = {**imprint_scores(maps), **seam_scores(maps)}
    record["scores"] = scores

    t = time.perf_counter()
    record["threads"] = threads.record()
    renders = preview_renders(_at_most(maps, PREVIEW_MAX_SIDE), settings)
    written = export_all(maps, stage, formats=[*opts.formats, "preview"], bits=opts.bits,
                         normal_convention=opts.normal_convention, config=record,
                         renderer_settings=settings, renders=renders, name=opts.name, presets=opts.presets,
                         displacement=opts.displacement, periodic=opts.tileable, overwrite=True)
    files = [p for paths in written.values() for p in paths]
    timings["export_s"] = time.perf_counter() - t
    timings["total_s"] = time.perf_counter() - t0
    curves = None
    if opts.method == "gan":
        from matforge.methods.egsr2020.train import CURVES_NAME

        curves = stage / "model" / CURVES_NAME
    files += finish_result(stage, maps, settings, config=record, photo=linear, prepared=prepared, renders=renders,
                           timings=timings, curves=curves, tiling=2 if opts.tileable else 1)
    write_json(stage / "timings.json", timings)
    outdir.commit(stage, out)
    return {"out": str(out), "files": [str(f) for f in files], "timings": timings, "size": list(maps.shape[1:]),
            "scores": scores, "maps": maps}


def _recover(prepared: torch.Tensor, settings, opts: CaptureOptions, record: dict):
    """Photo-sized maps of the learning-free heuristic or the stationary inverse rendering."""
    from matforge.methods.registry import get

    method = get(opts.method, "photo")
    if method.name == "heuristic":
        return method.recover(prepared, settings=settings, config=opts.relief)
    config = opts.stationary_config()
    record["stationary"] = asdict(config)
    history: list = []
    with stage_progress(opts.progress, "capture") as bar:
        task = bar.add_task("stationary fit", total=config.iterations) if bar is not None else None

        def tick(i: int, n: int) -> None:
            if bar is not None:
                bar.update(task, completed=i)

        maps = method.recover(prepared, settings=settings, config=config, progress=tick, history=history)
    record["stationary_history"] = history[-1][1] if history else {}
    record["stationary_result"] = {"relief": maps.extra["relief_gain"], "specular": float(maps.extra["fit"][0, 1]),
                                   "roughness": float(maps.extra["fit"][0, 2]),
                                   "brdf_detail": maps.extra["brdf_detail"]}
    return maps


def finish_result(stage: Path, maps, settings=None, *, config: dict, photo=None, prepared=None, renders=None,
                  timings: dict | None = None, curves: Path | None = None, tiling: int = 1,
                  title: str = "matforge material") -> list[Path]:
    """The files every result folder has besides its maps and manifest: ``viewer.html`` and ``report.html``.

    Every command calls it, so ``matforge view`` opens any result and every result has its report.
    ``settings`` are the renderer the maps were made for (default: the EGSR 2020 flash, also for scans,
    whose viewer relights the reflection); maps larger than :data:`VIEWER_MAX_SIDE` are subsampled.
    """
    from matforge.viewer.html import write_viewer
    from matforge.viewer.report import write_report

    settings = settings or PAPER
    small = _at_most(maps, VIEWER_MAX_SIDE)
    viewer = write_viewer(stage, small, settings, photo=prepared, normal_convention="opengl", title=title,
                          tiling=tiling)
    if renders is None:
        renders = preview_renders(_at_most(maps, PREVIEW_MAX_SIDE), settings)
    report = write_report(stage, photo=photo, prepared=prepared, maps=small, renders=renders,
                          curves_png=curves if curves is not None and curves.is_file() else None,
                          timings=timings or {}, config=config)
    return [viewer, report]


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


def stage_progress(enabled: bool, title: str):
    """The progress display of one long stage, titled ``title`` (a null context when disabled)."""
    import contextlib

    from matforge.progress import progress_bar

    return progress_bar(title) if enabled else contextlib.nullcontext(None)


def _falloff_words(settings: RenderSettings) -> str:
    """A fitted falloff as a user reads it: a flat sample's irradiance as a power of the cosine from the flash's
    axis."""
    power = 3.0 if settings.falloff == "inverse_square" else 3.0 + settings.cone_exponent
    name = "inverse square" if settings.falloff == "inverse_square" else f"cone exponent {settings.cone_exponent:g}"
    return f"{name}, a flat sample lit as cos^{power:g} of the angle from the flash's axis"


def gan_config(opts: CaptureOptions):
    """The training configuration of a GAN capture: the preset with the command line's overrides."""
    from matforge.methods.egsr2020.config import PRESETS

    if opts.preset not in PRESETS:
        raise UserError(f"unknown preset {opts.preset!r}; use one of {', '.join(PRESETS)}")
    # the field of view is the prepared photo's, set once the photo is read (:func:`capture`)
    changes: dict = {} if opts.fov_deg is None else {"fov_deg": opts.fov_deg}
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
    from matforge.methods.egsr2020.infer import expand
    from matforge.methods.egsr2020.train import train

    device = resolve_device(opts.device)
    t = time.perf_counter()
    result = train(prepared, config, out_dir=stage / "model", progress=opts.progress, resume=opts.resume,
                   device=device)
    if result.status != "completed":
        raise Interrupted(f"training stopped at iteration {result.iteration} of {config.iterations}; "
                          f"its checkpoint is in {stage / 'model'}: run the same command with --resume to go on")
    train_s = time.perf_counter() - t
    t = time.perf_counter()
    with stage_progress(opts.progress, "synthesis") as bar:
        # the trainer's heuristic base of this photo, not computed again
        maps = expand(result.generator, prepared, opts.scale, settings=config.render_settings(), device=device,
                      progress=bar, base=result.base)
    return maps.to("cpu"), config.to_dict(), {"train_s": train_s, "synthesis_s": time.perf_counter() - t}


def _unsharpen_option(value: float | str) -> float | str:
    """``--unsharpen``: an amount in [0, 5] (a number or its text) or ``"auto"``; anything else a one-line error."""
    if isinstance(value, str) and value.strip().lower() == "auto":
        return "auto"
    try:
        amount = float(value)
    except (TypeError, ValueError):
        amount = math.nan
    if not (math.isfinite(amount) and 0.0 <= amount <= 5.0):
        raise UserError(f"--unsharpen must be an unsharp-mask amount between 0 (none) and 5, or auto, got {value!r}")
    return amount


def scan_command(scan_path: str | os.PathLike, out_dir: str | os.PathLike, model_path: str | os.PathLike | None = None,
                 *, backlit_path: str | os.PathLike | None = None, tta: bool = True, tile: int | None = None, precision: str = "auto",
                 formats: tuple[str, ...] = ("png",), bits: int = 16, normal_convention: str = "opengl",
                 device: str = "auto", force: bool = False, progress: bool = False,
                 unsharpen: float | str = 0.0, lamp: str | None = None, albedo: str = "auto",
                 calibration: str | os.PathLike | None = None, turned_paths: tuple = (),
                 turns: str | None = None, register: bool = True) -> Path:
    """``matforge scan``: estimate albedo, normal, specular, roughness, opacity and transmittance from a scan.

    Args:
        scan_path: a flatbed scan (PNG, JPEG, TIFF or EXR), any size.
        out_dir: result folder (the map set of :func:`matforge.export.export_all`, ``delit.png``,
            ``uncertainty_<map>.png`` and ``manifest.json``, which records the model file and its SHA-256).
        model_path: a ``model.safetensors`` from ``matforge train-scan`` (or its folder); None: the shipped model
            (with ``backlit_path``, the one shipped for back-lit scans; else with ``lamp``, the one shipped for a
            told lamp). With ``turned_paths`` it is the model of every front-lit scan.
        backlit_path: a back-lit scan of the same sample at the same size (for a model trained with them); with
            ``turned_paths``, of the first scan's placement, through the model shipped for back-lit scans (it gives
            the opacity and transmittance, :func:`matforge.methods.flatbed.turns.estimate_turned`).
        tta: average over the 8 flips and rotations and write the uncertainties.
        tile, precision: as for :func:`matforge.methods.flatbed.infer.estimate` (tile None: its default).
        formats, bits, normal_convention: as for ``matforge capture``.
        device: auto, cpu or cuda.
        force: replace an existing result.
        progress: show a progress bar over the tiles.
        unsharpen: the unsharp-mask amount the scanner's software applied (radius 1 px), undone before the model
            (:func:`matforge.methods.flatbed.scanners.unsharpen`; also on the back-lit scan); 0: none; ``"auto"``:
            the amount :func:`~matforge.methods.flatbed.scanners.estimate_sharpening` reads from the scan (a blind
            estimate, often wrong by about the amount itself: a known amount is better told). The manifest records
            what was asked (``unsharpen``) and the amount undone (``unsharpen_amount``).
        lamp: ``"above"`` or ``"below"``, the side the scanner's lamp lights the scan from, for a model trained
            on scans lit from above (``train-scan --lamp-above``; :func:`~matforge.methods.flatbed.infer.estimate`).
        albedo: where the albedo comes from (:data:`~matforge.methods.flatbed.infer.ALBEDO_SOURCES`; ``auto``: the
            scan divided by the opacity, and for a model trained on lamps from above also by the told lamp's
            shading of the estimated relief; ``delit``: the delighting network's output, the supplementary's).
            The manifest records what was asked (``albedo``) and what was used (``albedo_source``).
        calibration: a scanner calibration from ``matforge calibrate-scanner`` (its folder or ``calibration.json``):
            its sharpening is undone before the model (so ``unsharpen`` must be left at 0) and an albedo from the
            scan is linearised by its tone curves, white balance included
            (:meth:`~matforge.methods.flatbed.calibration.ScannerCalibration.linearise`); the manifest records it.
        turned_paths: scans of the same sample turned on the glass (one: by 180°; three: by 90°, 180° and 270°),
            combined with the first by :func:`matforge.methods.flatbed.turns.estimate_turned` (needs ``lamp``); each
            is processed as the first (the same sharpening undone). The manifest records each one's turn and
            registration, and ``turn_weight.png`` where the photometric normals were used.
        turns: each turned scan's turn in degrees counter-clockwise in the image, comma-separated (``"90,180,270"``);
            None: found from the scans.
        register: align the turned scans to the first (False: they are only turned back).

    Returns ``out_dir``.
    """
    from matforge.export import export_all
    from matforge.io.images import write_png
    from matforge.methods.flatbed.ddp import resolve_device
    from matforge.methods.flatbed.infer import DEFAULT_TILE, MIN_TILE, PRECISIONS, albedo_source, estimate, read_scan
    from matforge.methods.flatbed.model_io import load_model, resolve_model_path
    from matforge.methods.flatbed.scanners import estimate_sharpening
    from matforge.methods.flatbed.scanners import unsharpen as undo_sharpening

    out = Path(out_dir)
    unsharpen = _unsharpen_option(unsharpen)
    tile = DEFAULT_TILE if tile is None else tile
    outdir.check_target(out, force)
    if precision not in PRECISIONS:
        raise UserError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if tile and tile < MIN_TILE:
        raise UserError(f"--tile must be 0 (no tiling) or at least {MIN_TILE} pixels, got {tile}")
    dev = resolve_device(device)
    # with turned scans the model given is the turns' own; their back-lit scan goes through the one shipped for it
    path = resolve_model_path(model_path, backlit=backlit_path is not None and not turned_paths, lamp=lamp is not None)
    model = load_model(path, dev)
    backlit_model = load_model(None, dev, backlit=True) if backlit_path is not None and turned_paths else model
    source = albedo_source(albedo, model, lamp)
    cal = None
    if calibration is not None:
        if unsharpen != 0.0:
            raise UserError("--calibration undoes the sharpening it measured: leave --unsharpen out")
        cal = load_scanner_calibration(calibration)
    scan, info = read_scan(scan_path, model.gamma)
    amount = cal.sharpen if cal is not None else estimate_sharpening(scan) if unsharpen == "auto" else unsharpen
    scan = undo_sharpening(scan, amount)
    backlit = None
    if backlit_path is not None:
        if not backlit_model.takes_backlit:
            raise UserError(f"--backlit: the model {path.name} was trained without back-lit scans; leave --backlit "
                            "out or pass a model trained with them (--model)")
        backlit, backlit_info = read_scan(backlit_path, backlit_model.gamma)
        # the same software sharpened both scans, so the amount read from the directional one undoes both
        backlit = undo_sharpening(backlit, amount)
        if backlit.shape[-2:] != scan.shape[-2:]:
            raise UserError(f"--backlit: the back-lit scan is {backlit.shape[-1]}x{backlit.shape[-2]} px, the scan "
                            f"{scan.shape[-1]}x{scan.shape[-2]}; scan both at the same resolution and framing")
        info = {**info, "backlit": backlit_info}
    registrations = None
    if turns is not None and not turned_paths:
        raise UserError("--turns says the turns of the --turned scans: give them with --turned")
    if turned_paths:
        from matforge.methods.flatbed.turns import NEEDS_LAMP, estimate_turned

        if lamp is None:
            raise UserError(NEEDS_LAMP)
        quarter_turns = None if turns is None else _quarter_turns(turns, len(turned_paths))
        turned = []
        for p in turned_paths:
            t, t_info = read_scan(p, model.gamma)
            turned.append(undo_sharpening(t, amount))
            info.setdefault("turned", []).append(t_info)
    with stage_progress(progress, "scan") as bar:
        if turned_paths:
            maps, extra, registrations = estimate_turned(model, scan, turned, lamp=lamp, calibration=cal,
                                                         turns=quarter_turns, register=register, backlit=backlit,
                                                         backlit_model=backlit_model, tta=tta, tile=tile,
                                                         precision=precision, progress=bar, albedo=source)
        else:
            maps, extra = estimate(model, scan, tta=tta, tile=tile, precision=precision, progress=bar,
                                   backlit=backlit, lamp=lamp, albedo=source, calibration=cal)
    stage = outdir.begin(out, force)
    aux = []
    for name, t in extra.items():
        if name.startswith("uncertainty") and not tta:
            continue
        scalar_uncertainty = name.startswith("uncertainty_") and name != "uncertainty_normal"
        value = t.sqrt() if scalar_uncertainty else t
        write_png(stage / f"{name}.png", value, bits=16, overwrite=True)
        aux.append({"file": f"{name}.png", "map": name, "format": "png", "bit_depth": 16,
                    "color_space": "scanner" if name == "delit" else "linear",
                    "meaning": ("delighting output (reference scanner encoding)" if name == "delit" else
                                "1 - |mean normal| over the test-time flips/rotations" if name == "uncertainty_normal"
                                else "weight of the turned scans' photometric normals" if name == "turn_weight"
                                else "standard deviation over the test-time flips/rotations")})
    model_record = _model_record(path)
    if backlit_model is not model:
        model_record["backlit_model"] = _model_record(backlit_model.path)
    export_all(maps, stage, formats=list(formats), bits=bits, normal_convention=normal_convention,
               config={"model": model_record, "tta": tta, "tile": tile, "precision": precision,
                       "backlit": backlit is not None, "unsharpen": unsharpen, "unsharpen_amount": amount,
                       "lamp": lamp, "lamp_above_model": model.lamp_above, "albedo": albedo, "albedo_source": source,
                       "calibration": None if cal is None else {"path": str(calibration), **cal.to_dict()},
                       "turned": None if registrations is None else [{"path": str(p), **t.to_dict()}
                                                                     for p, t in zip(turned_paths, registrations)],
                       "registered": None if registrations is None else register,
                       "device": str(dev), "estimator": model.configs["estimator"].to_dict()["network"]},
               extra={"scan": info, "auxiliary": aux}, overwrite=True)
    finish_result(stage, maps, config={"model": model_record, "tta": tta, "tile": tile, "precision": precision},
                  title="matforge scan")
    outdir.commit(stage, out)
    return out


def _model_record(path: Path) -> dict:
    """A flatbed model file as the manifest records it."""
    from matforge.methods.flatbed.model_io import SHIPPED_BACKLIT_MODEL, SHIPPED_LAMP_MODEL, SHIPPED_MODEL, file_sha256

    return {"path": str(path), "shipped": path in (SHIPPED_MODEL, SHIPPED_BACKLIT_MODEL, SHIPPED_LAMP_MODEL),
            "sha256": file_sha256(path)}


def _quarter_turns(turns: str, count: int) -> list[int]:
    """``--turns`` ("90,180,270") as quarter turns, one per turned scan."""
    try:
        degrees = [float(v) for v in turns.split(",")]
    except ValueError:
        raise UserError(f"--turns must be degrees separated by commas (90,180,270), got {turns!r}") from None
    if len(degrees) != count or any(d % 90 or not 0 < d < 360 for d in degrees):
        raise UserError(f"--turns must give one of 90, 180, 270 for each of the {count} --turned scans, got {turns!r}")
    return [int(d) // 90 for d in degrees]


CALIBRATION_FILE = "calibration.json"


def calibrate_scanner_command(scan_path: str | os.PathLike, out_dir: str | os.PathLike, *,
                              densities: tuple[float, ...] | None = None,
                              backlit_empty: str | os.PathLike | None = None, force: bool = False) -> Path:
    """``matforge calibrate-scanner``: a scanner's tone curves, white balance and sharpening from its scan of a grey
    scale (:mod:`matforge.methods.flatbed.calibration`), written to ``out_dir`` as ``calibration.json`` (for
    ``matforge scan --calibration``) and ``curves.png``. ``densities``: the steps' optical densities (default: a
    Kodak Q-13 / Q-14's nominal ones). ``backlit_empty``: a back-lit scan of the empty bed, whose level the
    calibration then holds (:func:`~matforge.methods.flatbed.calibration.backlit_level`: ``matforge scan
    --backlit`` bounds the opacity with it). Returns ``out_dir``."""
    from matforge.methods.flatbed.calibration import (GREY_SCALE_DENSITIES, backlit_level, calibrate, curves_plot,
                                                      save_calibration)
    from matforge.methods.flatbed.infer import read_scan
    from matforge.methods.flatbed.scanners import DIFFUSE_REFERENCE

    out = Path(out_dir)
    outdir.check_target(out, force)
    # read as `matforge scan` reads scans, so that a float file is encoded the same way in both
    scan, info = read_scan(scan_path, DIFFUSE_REFERENCE.gamma)
    if info["format"] == "jpeg":
        raise UserError(f"{scan_path} is a JPEG: its ringing at the steps' edges reads as sharpening; scan the grey "
                        "scale again to PNG or TIFF (with the same scanner settings as your material scans)")
    calibration = calibrate(scan, GREY_SCALE_DENSITIES if densities is None else tuple(densities))
    if backlit_empty is not None:
        empty, _ = read_scan(backlit_empty, DIFFUSE_REFERENCE.gamma)
        calibration = backlit_level(calibration, empty)
    stage = outdir.begin(out, force)
    save_calibration(calibration, stage / CALIBRATION_FILE)
    curves_plot(calibration, stage / "curves.png")
    return outdir.commit(stage, out)


def calibrate_camera_command(photo_path: str | os.PathLike, out_dir: str | os.PathLike, *,
                             densities: tuple[float, ...] | None = None, force: bool = False) -> Path:
    """``matforge calibrate-camera``: a camera mode's tone curve from its photo of a grey scale in even light
    (:mod:`matforge.io.camera`), written to ``out_dir`` as ``camera.json`` (for ``matforge capture --camera``) and
    ``curve.png``. ``densities``: the steps' optical densities (default: a Kodak Q-13 / Q-14's nominal ones).
    Returns ``out_dir``."""
    from matforge.io.camera import RESPONSE_FILE, fit_response, response_plot, save_response
    from matforge.io.grey_scale import GREY_SCALE_DENSITIES
    from matforge.io.images import read_image

    out = Path(out_dir)
    outdir.check_target(out, force)
    image, info = read_image(photo_path, min_side=4)
    if info["color_space"] != "srgb":
        raise UserError(f"{photo_path} holds floating-point (linear) values: it has no tone curve to measure; "
                        "capture such photos with --curve linear")
    encoded = torch.from_numpy(image).permute(2, 0, 1).unsqueeze(0).contiguous()
    response = fit_response(encoded, GREY_SCALE_DENSITIES if densities is None else tuple(densities))
    stage = outdir.begin(out, force)
    save_response(response, stage / RESPONSE_FILE)
    response_plot(response, stage / "curve.png")
    return outdir.commit(stage, out)


def example_scan_command(out: Path, *, family: str = "leather", size: int = 512, seed: int = 0,
                         scanner: str = "cis_office", force: bool = False) -> Path:
    """``matforge example-scan``: a simulated flatbed scan of a thin-layer material (``scan.png``), its back-lit
    scan (``backlit.png``), its scans turned on the glass by 90°, 180° and 270° (``turned_90.png`` ..., for
    ``matforge scan --turned``), the same scanner's scan of a grey scale (``grey_scale.png``, for
    ``matforge calibrate-scanner``), its back-lit scan of the empty bed (``backlit_empty.png``, for
    ``calibrate-scanner --backlit-empty``) and the material's true maps (``truth/``); ``scanner`` one of
    :data:`~matforge.methods.flatbed.scanners.SCANNERS`, whose lamp side ``info.json`` records for ``--lamp``."""
    import json

    from matforge.export import export_all
    from matforge.io.images import write_png
    from matforge.methods.flatbed.calibration import grey_scale_maps
    from matforge.methods.flatbed.families import ALL_FAMILIES, generate_material
    from matforge.methods.flatbed.scanners import SCANNERS, backlit_scan, directional_scan, empty_backlit_scan
    from matforge.methods.flatbed.turns import turned_scan

    if family not in ALL_FAMILIES:
        raise UserError(f"unknown family {family!r}; use one of {', '.join(ALL_FAMILIES)}")
    if scanner not in SCANNERS:
        raise UserError(f"unknown scanner {scanner!r}; use one of {', '.join(SCANNERS)}")
    if not 64 <= size <= 4096:
        raise UserError(f"--size must be between 64 and 4096, got {size}")
    model = SCANNERS[scanner]
    stage = outdir.begin(out, force)
    maps = generate_material(family, size, seed)
    write_png(stage / "scan.png", directional_scan(maps, model, torch.Generator().manual_seed(seed))[0], bits=8)
    write_png(stage / "backlit.png", backlit_scan(maps, model, torch.Generator().manual_seed(seed + 1))[0], bits=8)
    for k in (1, 2, 3):
        turned = turned_scan(maps, model, k, torch.Generator().manual_seed(seed + 2 + k))
        write_png(stage / f"turned_{90 * k}.png", turned[0], bits=8)
    # the grey scale saved losslessly, as calibrate-scanner asks, whatever the scanner's own file format
    grey = directional_scan(grey_scale_maps(96, 1024), model.replace(jpeg_quality=0),
                            torch.Generator().manual_seed(seed + 2))
    write_png(stage / "grey_scale.png", grey[0], bits=16)
    bed = empty_backlit_scan(model, torch.Generator().manual_seed(seed + 6))
    write_png(stage / "backlit_empty.png", bed[0], bits=8)
    export_all(maps, stage / "truth", formats=["png"], bits=16, normal_convention="opengl",
               config={"family": family, "size": size, "seed": seed, "scanner": model.to_dict()}, overwrite=True)
    (stage / "info.json").write_text(json.dumps({"scanner": model.to_dict(), "lamp": model.lamp_side,
                                                 "family": family, "size": size, "seed": seed}, indent=1))
    return outdir.commit(stage, out)


def load_scanner_calibration(path: str | os.PathLike):
    """A calibration from ``matforge calibrate-scanner``: its folder or its ``calibration.json``."""
    from matforge.methods.flatbed.calibration import load_calibration

    path = Path(path)
    return load_calibration(path / CALIBRATION_FILE if path.is_dir() else path)


# ---------------------------------------------------------------------------------------------
# the other commands: one function each, options in, a result out (cli/main.py only parses)
# ---------------------------------------------------------------------------------------------
def renderer_of(manifest: dict):
    """The renderer settings a result folder records (None when it records none usable)."""
    from matforge.render.flash import RenderSettings

    recorded = manifest.get("renderer")
    if not isinstance(recorded, dict):
        return None
    try:
        return RenderSettings.from_dict(recorded)
    except (TypeError, ValueError):
        return None


def expand_command(model: Path, photo: Path, out: Path, *, scale: int = 4, curve: str = "auto",
                   camera: Path | None = None, normal_convention: str = "opengl", bits: int = 16,
                   formats: tuple[str, ...] = ("png",),
                   name: str | None = None, presets: tuple[str, ...] = (), device: str = "auto",
                   force: bool = False, progress: bool = True) -> Path:
    """``matforge expand``: a trained EGSR 2020 model's iterative 2x expansion of ``photo``, without retraining;
    ``camera``: the photo linearised through that camera response (``matforge calibrate-camera``) instead of a
    colour curve."""
    from matforge.export import check_request, export_all
    from matforge.io.images import read_photo_tensor
    from matforge.methods.egsr2020.infer import expand as run_expand
    from matforge.methods.egsr2020.model_io import load_generator

    check_request(formats, name, presets)
    if scale not in SCALES[1:]:
        raise UserError(f"--scale must be 2, 4, 8 or 16, got {scale}")
    dev = resolve_device(device)
    model = Path(model)
    if (model / "model" / "model.safetensors").is_file():
        model = model / "model"  # the folder of a capture
    generator, meta = load_generator(model)
    settings = meta["settings"]
    response = None
    if camera is not None:
        from matforge.io.camera import load_response

        response = load_response(camera)
    elif curve == "auto":
        curve = meta.get("training", {}).get("photo_curve", "auto")  # as the model was trained
    stage = outdir.begin(out, force)
    linear, info = read_photo_tensor(photo, curve=curve, min_side=16, response=response)
    with stage_progress(progress, "synthesis") as bar:
        maps = run_expand(generator.to(dev), linear, scale, settings=settings, device=dev, progress=bar)
    export_all(maps.to("cpu"), stage, formats=list(formats), bits=bits, normal_convention=normal_convention,
               config={"model": str(model), "photo": {"path": str(photo), **info}, "scale": scale},
               renderer_settings=settings.to_dict(), name=name, presets=presets, overwrite=True)
    finish_result(stage, maps.to("cpu"), settings, config={"model": str(model), "scale": scale}, photo=linear)
    return outdir.commit(stage, out)


def render_command(maps_dir: Path, out: Path, *, light: str = "colocated", fov: float = 66.0, falloff: str = "none",
                   intensity: float = 1.0, exposure: float = 0.0, force: bool = False) -> Path:
    """``matforge render``: a map folder under a light, as an sRGB PNG or a linear EXR."""
    from matforge.io.images import write_exr, write_png
    from matforge.io.mapset import read_map_set
    from matforge.materials.maps import linear_to_srgb
    from matforge.render.flash import parse_vector, render as run_render

    out = Path(out)
    if out.exists() and not force:
        raise UserError(f"{out} exists; pass --force to replace it")
    if out.suffix.lower() not in (".exr", ".png"):
        raise UserError(f"cannot write {out.suffix!r} images; use .png or .exr")
    maps, _ = read_map_set(maps_dir)
    try:
        settings = PAPER.replace(fov_deg=fov, falloff=falloff, intensity=intensity, exposure=exposure)
        if light != "colocated":
            settings = settings.replace(light="point", light_position=parse_vector(light))
    except ValueError as e:
        raise UserError(str(e)) from None
    img = run_render(maps, settings)
    if out.suffix.lower() == ".exr":
        return write_exr(out, img[0].permute(1, 2, 0).numpy())
    return write_png(out, linear_to_srgb(img)[0].permute(1, 2, 0).numpy(), bits=8)


def export_command(maps_dir: Path, out: Path, *, formats: tuple[str, ...] = ("gltf",), normal_convention: str = "opengl",
                   bits: int = 16, name: str | None = None, presets: tuple[str, ...] = (),
                   displacement: float | None = None, output_size: int | None = None, force: bool = False) -> Path:
    """``matforge export``: a map folder in other formats (map set, glTF / GLB, USD) and engine presets."""
    from matforge.export import check_request, export_all
    from matforge.io.mapset import read_map_set
    from matforge.sizing import square

    check_request(formats, name, presets, displacement)
    check_bits(bits, "--bits")
    if output_size is not None and not MIN_OUTPUT_SIZE <= output_size <= MAX_OUTPUT_SIZE:
        raise UserError(f"--output-size must be between {MIN_OUTPUT_SIZE} and {MAX_OUTPUT_SIZE} pixels, "
                        f"got {output_size}")
    maps, manifest = read_map_set(maps_dir)
    config = {"source": str(maps_dir), "source_config": manifest.get("config", {})}
    if output_size is not None:
        _, h, w = maps.shape
        maps = square(maps, output_size)
        config["output_size"] = {"size": output_size, "from": [h, w],
                                 "how": "the largest centred square, resampled"}
    tileable = bool(manifest.get("config", {}).get("options", {}).get("tileable", False))
    stage = outdir.begin(out, force)
    export_all(maps, stage, formats=list(formats), bits=bits, normal_convention=normal_convention, config=config,
               renderer_settings=manifest.get("renderer", {}), name=name, presets=presets,
               displacement=displacement, periodic=tileable and output_size is None, overwrite=True)
    finish_result(stage, maps, renderer_of(manifest), config=config,
                  tiling=2 if tileable and output_size is None else 1)
    return outdir.commit(stage, out)


def example_command(out: Path, *, family: str = "leather", size: int = 1024, seed: int = 0, shoulder: float = 0.0,
                    sharpen: float = 0.0, falloff: str = "none", ambient: float = 0.0, force: bool = False) -> Path:
    """``matforge example``: a procedural flash photo (``photo.png``), the same camera's photo of a grey scale
    (``grey_scale.png``, for ``matforge calibrate-camera``) and the material's ground-truth maps (``truth/``);
    ``shoulder``, ``sharpen``: both photos through a phone's tone curve and sharpening
    (:func:`~matforge.simulation.photo.shoulder_curve`, :func:`~matforge.simulation.photo.sharpened`); ``falloff``,
    ``ambient``: the flash's falloff and room light beside it (:func:`~matforge.simulation.photo.ambient_light`)."""
    from matforge.export import export_all
    from matforge.materials.procedural import FAMILIES, generate
    from matforge.simulation.photo import save_flash_photo, save_grey_scale_photo, sharpened, shoulder_curve

    if family not in FAMILIES:
        raise UserError(f"unknown family {family!r}; use one of {', '.join(FAMILIES)}")
    if not 64 <= size <= 8192:
        raise UserError(f"--size must be between 64 and 8192, got {size}")
    # wrong values stop before anything is written
    shoulder_curve(torch.zeros(1), shoulder)
    sharpened(torch.zeros(1, 1, 1, 1), sharpen)
    if falloff not in FLASH_FALLOFFS:
        raise UserError(f"--falloff must be one of {', '.join(FLASH_FALLOFFS)}, got {falloff!r}")
    if not 0.0 <= ambient <= 10.0:
        raise UserError(f"--ambient must be between 0 and 10 (the room's light over the flash's), got {ambient}")
    stage = outdir.begin(out, force)
    maps = generate(family, size, seed)
    save_flash_photo(maps, stage / "photo.png", seed=seed, shoulder=shoulder, sharpen=sharpen, falloff=falloff,
                     ambient=ambient)
    save_grey_scale_photo(stage / "grey_scale.png", seed=seed, shoulder=shoulder, sharpen=sharpen)
    export_all(maps, stage / "truth", formats=["png"], bits=16, normal_convention="opengl",
               config={"family": family, "size": size, "seed": seed, "shoulder": shoulder, "sharpen": sharpen,
                       "falloff": falloff, "ambient": ambient},
               # the camera that took the photo, its flash's falloff included, so that the truth's renders match it
               renderer_settings=PAPER.replace(falloff=falloff).to_dict(),
               overwrite=True)
    return outdir.commit(stage, out)
