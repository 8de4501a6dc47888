"""Exports: the PNG/EXR map set, glTF 2.0, USD, a preview sheet and the manifest that describes them.

:func:`export_all` writes a result folder::

    out_dir/
        diffuse.png specular.png roughness.png normal_opengl.png height.png ...   (png)
        diffuse.exr ...                                                           (exr)
        gltf/material.gltf + gltf/material_*.png                                  (gltf)
        usd/material.usda + usd/material_*.png                                    (usd)
        preview.png                                                               (preview)
        manifest.json                                                             (always)
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from matforge.errors import UserError
from matforge.export.gltf import gltf_targets, write_gltf
from matforge.export.manifest import MANIFEST_NAME, write_manifest
from matforge.export.pngset import check_options, check_single_material, png_set_targets, write_png_set
from matforge.export.preview import write_preview_sheet
from matforge.export.usd import USD_HINT, usd_available, usd_targets, write_usd
from matforge.io.atomic import ensure_absent
from matforge.materials.maps import MaterialMaps

#: Formats :func:`export_all` writes.
EXPORT_FORMATS = ("png", "exr", "gltf", "usd", "preview")

GLTF_PATH = Path("gltf") / "material.gltf"
USD_PATH = Path("usd") / "material.usda"
PREVIEW_NAME = "preview.png"

#: glTF textures are 8-bit: every glTF client reads them, and browsers decode 16-bit PNGs to 8 bits anyway.
GLTF_BITS = 8


def export_all(maps: MaterialMaps, out_dir: str | os.PathLike, formats=("png",), *, bits: int = 16,
               normal_convention: str = "opengl", config: dict | None = None, renderer_settings=None,
               renders: dict[str, torch.Tensor] | None = None, extra: dict | None = None,
               overwrite: bool = False) -> dict[str, list[Path]]:
    """Write the requested ``formats`` of one material and ``manifest.json`` into ``out_dir``.

    Args:
        maps: a single material (batch size 1).
        formats: any of ``png``, ``exr``, ``gltf``, ``usd`` and ``preview``.
        bits: bit depth of the PNG set and the USD textures (8 or 16; heights are always 16-bit).
        normal_convention: ``opengl`` or ``directx`` for the PNG/EXR set (glTF and USD need OpenGL).
        config: the run's full configuration, recorded in the manifest.
        renderer_settings: the renderer settings (dict or dataclass), recorded in the manifest.
        renders: linear images for the preview sheet.
        extra: more top-level manifest entries (e.g. the photo-preparation record).
        overwrite: replace existing files; otherwise any existing target raises :class:`UserError`
            before anything is written.

    Returns:
        ``{format: [paths written]}``, plus ``"manifest"``.
    """
    formats = list(dict.fromkeys([formats] if isinstance(formats, str) else formats))
    unknown = [f for f in formats if f not in EXPORT_FORMATS]
    if unknown:
        raise UserError(f"unknown export format {unknown[0]!r}; use {', '.join(EXPORT_FORMATS)}")
    if "usd" in formats and not usd_available():
        raise UserError(USD_HINT)  # before anything is written
    check_single_material(maps)
    check_options(bits, normal_convention)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir} is a file; give a folder for the results")
    set_formats = [f for f in formats if f in ("png", "exr")]

    targets = [out_dir / MANIFEST_NAME]
    targets += png_set_targets(maps, out_dir, normal_convention=normal_convention, formats=set_formats)
    if "gltf" in formats:
        targets += gltf_targets(maps, out_dir / GLTF_PATH)
    if "usd" in formats:
        targets += usd_targets(maps, out_dir / USD_PATH)
    if "preview" in formats:
        targets.append(out_dir / PREVIEW_NAME)
    ensure_absent(targets, overwrite)

    written: dict[str, list[Path]] = {}
    entries: list[dict] = []
    if set_formats:
        files = write_png_set(maps, out_dir, bits=bits, normal_convention=normal_convention, formats=set_formats,
                              overwrite=overwrite)
        entries += files
        for f in set_formats:
            written[f] = [out_dir / e["file"] for e in files if e["format"] == f]
    for fmt, rel, writer, kw in (("gltf", GLTF_PATH, write_gltf, {"bits": GLTF_BITS}),
                                 ("usd", USD_PATH, write_usd, {"bits": bits})):
        if fmt in formats:
            files = writer(maps, out_dir / rel, overwrite=overwrite, **kw)
            for e in files:
                e["file"] = (rel.parent / e["file"]).as_posix()
            entries += files
            written[fmt] = [out_dir / e["file"] for e in files]
    if "preview" in formats:
        written["preview"] = [write_preview_sheet(maps, out_dir / PREVIEW_NAME, renders, overwrite=overwrite)]
        entries.append({"file": PREVIEW_NAME, "map": "preview", "format": "png", "color_space": "srgb", "bit_depth": 8})

    _, h, w = maps.shape
    manifest_extra = {"size_px": [h, w], **(extra or {})}
    written["manifest"] = [write_manifest(out_dir, entries, config, renderer_settings, manifest_extra,
                                          overwrite=overwrite)]
    return written


__all__ = ["EXPORT_FORMATS", "export_all", "write_gltf", "write_manifest", "write_png_set", "write_preview_sheet",
           "write_usd"]
