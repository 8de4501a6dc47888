"""The Python API: capture, render, export and scan in a few calls.

Every function here is what a command does, without the command line::

    >>> import tempfile, pathlib
    >>> import matforge
    >>> from matforge.materials import procedural
    >>> work = pathlib.Path(tempfile.mkdtemp())
    >>> truth = procedural.preset("denim", 128)
    >>> photo = matforge.simulate_photo(truth, work / "photo.png")     # a flash photo of known maps
    >>> maps = matforge.capture(photo, method="heuristic")             # in memory; out=... also writes a folder
    >>> maps.shape                                                     # (batch, height, width): 2x, square
    (1, 256, 256)
    >>> image = matforge.render(maps, light="point", light_position=(0.5, 0.5, 1.5))   # linear (1, 3, H, W)
    >>> tuple(image.shape)
    (1, 3, 256, 256)
    >>> files = matforge.export(maps, work / "engine", formats=["png", "glb"], presets=["unreal"], name="denim")
    >>> sorted(p.name for p in files["unreal"])
    ['denim_BaseColor.png', 'denim_Height.png', 'denim_Normal.png', 'denim_ORM.png']

Maps are :class:`matforge.materials.maps.MaterialMaps` (linear float tensors, OpenGL normals; the
conventions are in that module). Options are those of ``matforge capture --help`` with underscores
(``enlarge="synthesis"``, ``output_size=2048``, ``tileable=True``, ``preset="paper"`` with
``method="gan"`` ...); :class:`matforge.errors.UserError` says what is wrong with an input.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import torch

from matforge.materials.maps import MaterialMaps


def capture(photo: str | os.PathLike, out: str | os.PathLike | None = None, *, method: str = "stationary",
            **options) -> MaterialMaps:
    """Recover the maps of a flash photo (a file) as ``matforge capture`` does; returns them (on the CPU).

    Args:
        photo: the photo's path (JPEG, PNG, TIFF or EXR).
        out: also write the result folder there (maps, glTF, USD, viewer, report, manifest); ``None``
            writes nothing.
        method: ``stationary`` (default), ``gan`` or ``heuristic``.
        options: the other fields of :class:`matforge.pipeline.CaptureOptions` (``progress`` defaults to
            False here).
    """
    from matforge.pipeline import CaptureOptions, capture as run_capture

    options.setdefault("progress", False)
    if out is None:
        options.setdefault("formats", ("png",))
    opts = CaptureOptions(method=method, **options)
    if out is not None:
        return run_capture(Path(photo), Path(out), opts)["maps"]
    work = Path(tempfile.mkdtemp(prefix="matforge_capture_"))
    try:
        return run_capture(Path(photo), work / "result", opts)["maps"]
    finally:
        shutil.rmtree(work, ignore_errors=True)


def render(maps: MaterialMaps, settings=None, **changes) -> torch.Tensor:
    """A linear ``(B, 3, H, W)`` render of ``maps``: :func:`matforge.render.flash.render_maps`."""
    from matforge.render.flash import render_maps

    return render_maps(maps, settings, **changes)


def export(maps: MaterialMaps, out: str | os.PathLike, formats=("png",), **options) -> dict[str, list[Path]]:
    """Write ``maps`` into the folder ``out``: :func:`matforge.export.export_all` (``formats``, ``presets``,
    ``name``, ``bits``, ``normal_convention``, ``displacement`` ...)."""
    from matforge.export import export_all

    return export_all(maps, out, formats=formats, **options)


def scan(image: str | os.PathLike | torch.Tensor, model: str | os.PathLike | None = None, *,
         backlit: str | os.PathLike | torch.Tensor | None = None, tta: bool = True,
         tile: int | None = None, lamp: str | None = None, albedo: str = "auto",
         calibration: str | os.PathLike | None = None,
         turned: list[str | os.PathLike | torch.Tensor] | None = None, turns: list[int] | None = None,
         register: bool = True) -> MaterialMaps:
    """The flatbed 2025 estimate (maps with opacity and transmittance) of a flatbed scan.

    Args:
        image: a scan's path, or a ``(1, 3, H, W)`` tensor of scanner-encoded values in [0, 1].
        model: a trained model (default: the shipped one; with ``backlit``, the one shipped for back-lit scans;
            else with ``lamp``, the one shipped for a told lamp).
        backlit: a back-lit scan of the same sample at the same size (path or tensor, as ``image``), for a
            model trained with them: it tells holes from dark or white texture. With ``turned``, of the first
            scan's placement, through the model shipped for back-lit scans (``model`` is then the turns' own).
        tta: average over the 8 flips and rotations.
        tile: tile side for large scans (default: the estimator's).
        lamp: ``"above"`` or ``"below"``, where the scanner's lamp lights the scan from, for a model trained on
            scans lit from above (``train-scan --lamp-above``).
        albedo: where the albedo comes from (``auto``, ``scan``, ``deshaded`` or ``delit``, the supplementary's;
            :data:`matforge.methods.flatbed.infer.ALBEDO_SOURCES`).
        calibration: the scanner's calibration from ``matforge calibrate-scanner`` (its folder or
            ``calibration.json``): its sharpening is undone on both scans before the model, and an albedo from
            the scan goes through its tone curves and white balance.
        turned: scans of the same sample turned on the glass (paths or tensors, as ``image``): one turned by 180°, or
            three turned by 90°, 180° and 270° (:mod:`matforge.methods.flatbed.turns`); needs ``lamp``.
        turns: each turned scan's quarter turn (1, 2, 3: 90°, 180°, 270° counter-clockwise in the image); None: found.
        register: align the turned scans to the first (False: already aligned, only turned back).
    """
    from matforge.methods.flatbed.infer import DEFAULT_TILE, estimate, read_scan
    from matforge.methods.flatbed.model_io import load_model
    from matforge.methods.flatbed.scanners import unsharpen
    from matforge.pipeline import load_scanner_calibration

    flatbed = load_model(model, backlit=backlit is not None and not turned, lamp=lamp is not None)
    if not isinstance(image, torch.Tensor):
        image, _ = read_scan(image, flatbed.gamma)
    if backlit is not None and not isinstance(backlit, torch.Tensor):
        backlit, _ = read_scan(backlit, flatbed.gamma)
    cal = None if calibration is None else load_scanner_calibration(calibration)
    if cal is not None:
        image = unsharpen(image, cal.sharpen)
        backlit = None if backlit is None else unsharpen(backlit, cal.sharpen)
    tile = DEFAULT_TILE if tile is None else tile
    if turned:
        from matforge.methods.flatbed.turns import estimate_turned

        scans = [t if isinstance(t, torch.Tensor) else read_scan(t, flatbed.gamma)[0] for t in turned]
        scans = [s if cal is None else unsharpen(s, cal.sharpen) for s in scans]
        backlit_model = None if backlit is None else load_model(None, backlit=True)
        return estimate_turned(flatbed, image, scans, lamp=lamp, calibration=cal, turns=turns, register=register,
                               backlit=backlit, backlit_model=backlit_model, tta=tta, tile=tile, albedo=albedo)[0]
    maps, _ = estimate(flatbed, image, tta=tta, tile=tile, backlit=backlit, lamp=lamp, albedo=albedo,
                       calibration=cal)
    return maps


def simulate_photo(maps: MaterialMaps, path: str | os.PathLike, *, seed: int = 0) -> Path:
    """Write an 8-bit sRGB flash photo of ``maps`` (the EGSR 2020 flash, auto-exposed, sensor noise) to ``path``."""
    from matforge.simulation.photo import save_flash_photo

    return save_flash_photo(maps, path, seed=seed)
