"""Exports: the map set (PNG, EXR, TIFF, JPEG), glTF 2.0 / GLB, USD, engine presets, a preview sheet and
the manifest that describes them.

:func:`export_all` writes a result folder (``name`` prefixes every file: ``leather_01_diffuse.png``)::

    out_dir/
        diffuse.png specular.png roughness.png normal_opengl.png height.png
        basecolor.png metallic.png ao.png ...                                     (png; exr, tiff, jpeg alike)
        gltf/material.gltf + gltf/material_*.png                                  (gltf)
        material.glb                                                              (glb)
        usd/material.usda + usd/material_*.png                                    (usd)
        unreal/material_BaseColor.png ...                                         (presets, one folder each)
        preview.png                                                               (preview)
        manifest.json                                                             (always)
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import torch

from matforge._callable import make_callable
from matforge.errors import UserError
from matforge.export.gltf import gltf_targets, write_gltf
from matforge.export.manifest import MANIFEST_NAME, write_manifest
from matforge.export.pngset import (SET_FORMATS, check_options, check_single_material, png_set_targets,
                                    write_png_set)
from matforge.export.presets import DEFAULT_NAME, PRESETS, check_presets, preset_targets, write_preset
from matforge.export.preview import write_preview_sheet
from matforge.export.usd import USD_HINT, usd_available, usd_targets, write_usd
from matforge.io.atomic import ensure_absent
from matforge.materials.derived import engine_maps
from matforge.materials.maps import MaterialMaps

#: Formats :func:`export_all` writes.
EXPORT_FORMATS = SET_FORMATS + ("gltf", "glb", "usd", "preview")

PREVIEW_NAME = "preview.png"

#: glTF textures are 8-bit: every glTF client reads them, and browsers decode 16-bit PNGs to 8 bits anyway.
GLTF_BITS = 8


def check_name(name: str | None) -> str | None:
    """The naming template's name, checked: letters, digits, ``-``, ``_`` and ``.`` only."""
    if name is None:
        return None
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}", name):
        raise UserError(f"--name {name!r} is not a plain file-name part; use letters, digits, - _ and ."
                        " (e.g. leather_01)")
    return name


def check_request(formats, name=None, presets=(), displacement=None) -> None:
    """:class:`UserError` for an unknown format or preset, a bad name or a displacement without USD or out of range.

    ``preview`` is written by captures themselves and is not a format users ask for.
    """
    usable = [f for f in EXPORT_FORMATS if f != "preview"]
    bad = [f for f in formats if f not in EXPORT_FORMATS]
    if bad:
        raise UserError(f"unknown format(s) {', '.join(bad)}; use {', '.join(usable)}")
    check_name(name)
    check_presets(presets)
    if displacement is not None:
        if "usd" not in formats:
            raise UserError("--displacement sets the USD file's displacement; add usd to --formats or leave it out")
        if not (math.isfinite(displacement) and 0.0 < displacement <= 1.0):
            raise UserError(f"--displacement is a depth in metres on the 1 m quad, in (0, 1]; got {displacement}")


def gltf_path(name: str | None) -> Path:
    return Path("gltf") / f"{name or DEFAULT_NAME}.gltf"


def glb_path(name: str | None) -> Path:
    return Path(f"{name or DEFAULT_NAME}.glb")


def usd_path(name: str | None) -> Path:
    return Path("usd") / f"{name or DEFAULT_NAME}.usda"


def export_all(maps: MaterialMaps, out_dir: str | os.PathLike, formats=("png",), *, bits: int = 16,
               normal_convention: str = "opengl", config: dict | None = None, renderer_settings=None,
               renders: dict[str, torch.Tensor] | None = None, extra: dict | None = None,
               name: str | None = None, presets=(), displacement: float | None = None, periodic: bool = False,
               overwrite: bool = False) -> dict[str, list[Path]]:
    """Write the requested ``formats`` and engine ``presets`` of one material and ``manifest.json`` into ``out_dir``.

    Args:
        maps: a single material (batch size 1).
        formats: any of ``png``, ``exr``, ``tiff``, ``jpeg`` (the map set), ``gltf``, ``glb``, ``usd`` and
            ``preview``.
        bits: bit depth of the PNG/TIFF set, the presets and the USD textures (8 or 16; heights are always
            16-bit).
        normal_convention: ``opengl`` or ``directx`` for the map set (glTF and USD need OpenGL; presets
            use their engine's).
        config: the run's full configuration, recorded in the manifest.
        renderer_settings: the renderer settings (dict or dataclass), recorded in the manifest.
        renders: linear images for the preview sheet.
        extra: more top-level manifest entries (e.g. the photo-preparation record).
        name: the naming template's name, prefixing every file (none: the map set is unprefixed and the
            other formats use ``material``).
        presets: engine presets (:data:`matforge.export.presets.PRESETS`), one sub-folder each.
        displacement: wire the USD height to displacement with this depth in metres (none: not wired).
        periodic: the maps wrap (tileable results), so the ambient occlusion wraps too.
        overwrite: replace existing files; otherwise any existing target raises :class:`UserError`
            before anything is written.

    Returns:
        ``{format or preset: [paths written]}``, plus ``"manifest"``.
    """
    formats = list(dict.fromkeys([formats] if isinstance(formats, str) else formats))
    presets = [presets] if isinstance(presets, str) else list(presets)
    check_request(formats, name, presets, displacement)
    if "usd" in formats and not usd_available():
        raise UserError(USD_HINT)  # before anything is written
    check_single_material(maps)
    check_options(bits, normal_convention)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir} is a file; give a folder for the results")
    presets = list(dict.fromkeys(presets))
    set_formats = [f for f in formats if f in SET_FORMATS]

    targets = [out_dir / MANIFEST_NAME]
    targets += png_set_targets(maps, out_dir, normal_convention=normal_convention, formats=set_formats, name=name)
    if "gltf" in formats:
        targets += gltf_targets(maps, out_dir / gltf_path(name))
    if "glb" in formats:
        targets.append(out_dir / glb_path(name))
    if "usd" in formats:
        targets += usd_targets(maps, out_dir / usd_path(name))
    for preset in presets:
        targets += preset_targets(maps, out_dir, preset, name)
    if "preview" in formats:
        targets.append(out_dir / PREVIEW_NAME)
    ensure_absent(targets, overwrite)

    needs_engine = set_formats or presets or any(f in formats for f in ("gltf", "glb", "usd"))
    engine = engine_maps(maps, periodic=periodic) if needs_engine else None
    written: dict[str, list[Path]] = {}
    entries: list[dict] = []
    if set_formats:
        files = write_png_set(maps, out_dir, bits=bits, normal_convention=normal_convention, formats=set_formats,
                              name=name, engine=engine, overwrite=overwrite)
        entries += files
        for f in set_formats:
            written[f] = [out_dir / e["file"] for e in files if e["format"] == f]
    for fmt, rel, writer, kw in (
            ("gltf", gltf_path(name), write_gltf, {"bits": GLTF_BITS, "periodic": periodic}),
            ("glb", glb_path(name), write_gltf, {"bits": GLTF_BITS, "periodic": periodic}),
            ("usd", usd_path(name), write_usd, {"bits": bits, "displacement": displacement, "periodic": periodic})):
        if fmt in formats:
            files = writer(maps, out_dir / rel, overwrite=overwrite, engine=engine, **kw)
            for e in files:
                e["file"] = (rel.parent / e["file"]).as_posix()
            entries += files
            written[fmt] = [out_dir / e["file"] for e in files]
    for preset in presets:
        files = write_preset(maps, out_dir, preset, engine, name=name, bits=bits, periodic=periodic,
                             overwrite=overwrite)
        entries += files
        written[preset] = [out_dir / e["file"] for e in files]
    if "preview" in formats:
        written["preview"] = [write_preview_sheet(maps, out_dir / PREVIEW_NAME, renders, overwrite=overwrite)]
        entries.append({"file": PREVIEW_NAME, "map": "preview", "format": "png", "color_space": "srgb", "bit_depth": 8})

    _, h, w = maps.shape
    manifest_extra = {"size_px": [h, w], **(extra or {})}
    written["manifest"] = [write_manifest(out_dir, entries, config, renderer_settings, manifest_extra,
                                          overwrite=overwrite)]
    return written


# ``matforge.export(maps, out, ...)`` is also :func:`matforge.api.export` (see :mod:`matforge._callable`).
make_callable(__name__, export_all)

__all__ = ["EXPORT_FORMATS", "PRESETS", "export_all", "write_gltf", "write_manifest", "write_png_set", "write_preview_sheet",
           "write_usd"]
