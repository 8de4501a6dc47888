"""The map set: one file per map, in the conventions users load into their tools.

Files (``conventions.md``); with a ``name``, every file is prefixed (``leather_01_diffuse.png``):

=========================  ===========  ==========================================================
file                       color space  content
=========================  ===========  ==========================================================
diffuse.png                sRGB         diffuse albedo, sRGB-encoded
specular.png               sRGB         specular albedo F0 as RGB (a 1-channel F0 is repeated)
roughness.png              linear       perceptual roughness r (GGX alpha = r²)
normal_opengl.png          linear       (n + 1) / 2, +Y up; ``normal_directx.png`` with +Y down
height.png                 linear       height in [0, 1], always 16-bit (8 bits band)
basecolor.png              sRGB         metal/rough base colour (:mod:`matforge.materials.derived`)
metallic.png               linear       metal/rough metallic, 0 for dielectrics
ao.png                     linear       ambient occlusion from the height (1 = open)
curvature.png              linear       curvature from the normals (0.5 flat, brighter convex)
opacity.png                linear       thin-layer opacity, when present
transmittance.png          linear       thin-layer transmittance, when present
=========================  ===========  ==========================================================

The EXR versions (``diffuse.exr`` ...) hold the same maps as linear float32 (the normal keeps the
``(n + 1) / 2`` encoding, so a normal-map node reads both files the same way). TIFF files are the PNG
files' values (16-bit by default); JPEG files are 8-bit, 4:4:4, quality 95 (the height bands: take it
from the PNG, TIFF or EXR set).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from matforge.errors import UserError
from matforge.io.atomic import ensure_absent
from matforge.io.images import check_bits, write_all, write_exr, write_jpeg, write_png, write_tiff
from matforge.materials.derived import EngineMaps, engine_maps
from matforge.materials.maps import (NORMAL_CONVENTIONS, MaterialMaps, convert_normal_convention, encode_normal,
                                     linear_to_srgb)

#: Formats :func:`write_png_set` writes, and their file extensions.
SET_FORMATS = ("png", "exr", "tiff", "jpeg")
EXTENSION = {"png": "png", "exr": "exr", "tiff": "tif", "jpeg": "jpg"}


#: Maps of the set in file order: (map, sRGB-encoded in 8/16-bit files).
_SET_MAPS = (("diffuse", True), ("specular", True), ("roughness", False), ("normal", False), ("height", False),
             ("basecolor", True), ("metallic", False), ("ao", False), ("curvature", False), ("opacity", False),
             ("transmittance", False))
_OPTIONAL = ("height", "opacity", "transmittance")


@dataclass(frozen=True)
class _MapFile:
    map: str
    stem: str
    srgb: bool
    data: np.ndarray  # (H, W, C), linear values or encoded normals


def check_single_material(maps: MaterialMaps) -> None:
    """Raise :class:`UserError` unless ``maps`` holds one material (batch size 1)."""
    if maps.shape[0] != 1:
        raise UserError(f"export writes one material at a time; these maps hold a batch of {maps.shape[0]}")


def _hwc(t: torch.Tensor) -> np.ndarray:
    return t[0].detach().to("cpu", torch.float32).permute(1, 2, 0).numpy()


def check_options(bits: int, normal_convention: str, formats=SET_FORMATS) -> None:
    """Raise :class:`UserError` for an unknown bit depth, normal convention or format."""
    check_bits(bits)
    if normal_convention not in NORMAL_CONVENTIONS:
        raise UserError(f"normal convention must be opengl or directx, got {normal_convention!r}")
    unknown = [f for f in formats if f not in SET_FORMATS]
    if unknown:
        raise UserError(f"unknown map-set format {unknown[0]!r}; use {', '.join(SET_FORMATS)}")


def file_stem(name: str | None, role: str) -> str:
    """A file's stem under the naming template: ``role``, or ``{name}_{role}`` with a name."""
    return f"{name}_{role}" if name else role


def _stems(maps: MaterialMaps, normal_convention: str, name: str | None) -> list[tuple[str, str, bool]]:
    out = []
    for m, srgb in _SET_MAPS:
        if m in _OPTIONAL and getattr(maps, m) is None:
            continue
        role = f"normal_{normal_convention}" if m == "normal" else m
        out.append((m, file_stem(name, role), srgb))
    return out


def _map_files(maps: MaterialMaps, normal_convention: str, name: str | None, engine: EngineMaps) -> list[_MapFile]:
    data = {
        "diffuse": maps.diffuse, "specular": maps.specular_rgb(), "roughness": maps.roughness,
        "normal": encode_normal(convert_normal_convention(maps.normal, "opengl", normal_convention)),
        "height": maps.height, "basecolor": engine.base_color, "metallic": engine.metallic, "ao": engine.ao,
        "curvature": engine.curvature,
        "opacity": maps.opacity, "transmittance": maps.transmittance,
    }
    return [_MapFile(m, stem, srgb, _hwc(data[m])) for m, stem, srgb in _stems(maps, normal_convention, name)]


def png_set_targets(maps: MaterialMaps, out_dir: str | os.PathLike, *, normal_convention: str = "opengl",
                    formats=("png",), name: str | None = None) -> list[Path]:
    """The paths :func:`write_png_set` would write, for checking before anything is written."""
    out_dir = Path(out_dir)
    stems = [stem for _, stem, _ in _stems(maps, normal_convention, name)]
    return [out_dir / f"{stem}.{EXTENSION[fmt]}" for fmt in formats for stem in stems]


def write_png_set(maps: MaterialMaps, out_dir: str | os.PathLike, *, bits: int = 16,
                  normal_convention: str = "opengl", formats=("png",), name: str | None = None,
                  periodic: bool = False, engine: EngineMaps | None = None, overwrite: bool = False) -> list[dict]:
    """Write one file per map into ``out_dir`` (see the module docstring).

    Args:
        maps: a single material (batch size 1), linear, in the conventions of
            :mod:`matforge.materials.maps`.
        bits: PNG and TIFF bit depth, 8 or 16 (the height is always 16-bit there; JPEG is 8-bit).
        normal_convention: ``"opengl"`` (+Y up) or ``"directx"`` (+Y down); named in the file name.
        formats: any of ``png``, ``exr``, ``tiff`` and ``jpeg``.
        name: prefix of every file name (``{name}_diffuse.png``); none by default.
        periodic: the maps wrap (tileable results), so the ambient occlusion wraps too.
        engine: the derived maps, when the caller has them (:func:`matforge.materials.derived.engine_maps`).
        overwrite: replace existing files instead of raising :class:`UserError`.

    Returns:
        One dict per file written: ``file`` (name relative to ``out_dir``), ``map``, ``format``,
        ``color_space`` (``"srgb"`` or ``"linear"``), ``bit_depth`` (8, 16 or 32 for float EXR),
        ``channels``, and for the normal map ``encoding`` and ``normal_convention``.
    """
    check_single_material(maps)
    check_options(bits, normal_convention, formats)
    out_dir = Path(out_dir)
    ensure_absent(png_set_targets(maps, out_dir, normal_convention=normal_convention, formats=formats, name=name),
                  overwrite)
    written, jobs = [], []
    files = _map_files(maps, normal_convention, name, engine or engine_maps(maps, periodic=periodic))
    # sRGB-encoded once per map, whatever number of integer formats is written
    encoded = {m.stem: linear_to_srgb(torch.from_numpy(m.data)).numpy() if m.srgb else m.data
               for m in files} if any(f != "exr" for f in formats) else {}
    for fmt in formats:
        for m in files:
            path = out_dir / f"{m.stem}.{EXTENSION[fmt]}"
            if fmt == "exr":
                jobs.append(lambda path=path, data=m.data: write_exr(path, data, overwrite=overwrite))
                depth, color_space = 32, "linear"
            else:
                data = encoded[m.stem]
                depth = 8 if fmt == "jpeg" else (16 if m.map == "height" else bits)
                if fmt == "png":
                    jobs.append(lambda path=path, data=data, depth=depth: write_png(path, data, depth,
                                                                                    overwrite=overwrite))
                elif fmt == "tiff":
                    jobs.append(lambda path=path, data=data, depth=depth: write_tiff(path, data, depth,
                                                                                     overwrite=overwrite))
                else:
                    jobs.append(lambda path=path, data=data: write_jpeg(path, data, overwrite=overwrite))
                color_space = "srgb" if m.srgb else "linear"
            entry = {"file": path.name, "map": m.map, "format": fmt, "color_space": color_space,
                     "bit_depth": depth, "channels": int(m.data.shape[2])}
            if m.map == "normal":
                entry.update(encoding="(n + 1) / 2", normal_convention=normal_convention)
            written.append(entry)
    write_all(jobs)
    return written
