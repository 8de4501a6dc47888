"""Engine export presets: the files, names, channel packings and normal conventions each engine imports as is.

Each preset writes into its own sub-folder of the result (``unreal/``, ``unity-urp/`` ...), with file
names from the naming template (``{name}_BaseColor.png``; ``name`` defaults to ``material``). Colour
maps are sRGB, everything else linear ("sRGB" unticked in Unreal, "sRGB (Color Texture)" off in Unity,
"Non-Color" in Blender). Metal/rough values come from :mod:`matforge.materials.derived`; smoothness is
1 − roughness (Unity's perceptual smoothness).

==========  ====================================================================================
preset      files (channels)
==========  ====================================================================================
unreal      BaseColor (RGB sRGB), Normal (DirectX), ORM (R AO, G roughness, B metallic), Height
unity-urp   BaseMap (RGB sRGB), MetallicSmoothness (RGB metallic, A smoothness), Normal (OpenGL),
            Occlusion (grey), Height
unity-hdrp  BaseMap (RGB sRGB), MaskMap (R metallic, G AO, B detail mask = 1, A smoothness),
            Normal (OpenGL), Height
godot       albedo (RGB sRGB), orm (R AO, G roughness, B metallic: ORMMaterial3D), normal (OpenGL),
            height (white = high)
blender     basecolor, metallic, roughness, normal (OpenGL), height, ao (names Node Wrangler's
            Principled setup recognises), specular (the exact F0 as Specular Tint at IOR 1000)
gltf        {name}.glb (one file) and {name}.gltf with its textures
==========  ====================================================================================

With an opacity map, the base colour files carry it in alpha.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import torch

from matforge.errors import UserError
from matforge.export.gltf import gltf_targets, write_gltf
from matforge.io.atomic import ensure_absent
from matforge.io.images import write_all, write_png
from matforge.materials.derived import EngineMaps
from matforge.materials.maps import MaterialMaps, convert_normal_convention, encode_normal, linear_to_srgb


@dataclass(frozen=True)
class PresetFile:
    """One file of a preset: its name suffix and what each channel holds.

    ``channels`` is either one 3-channel source (``("basecolor",)``) or one scalar source per channel
    (``("ao", "roughness", "metallic")``); ``srgb`` says the colour channels are sRGB-encoded.
    """

    suffix: str
    channels: tuple[str, ...]
    srgb: bool = False


@dataclass(frozen=True)
class Preset:
    normal_convention: str
    files: tuple[PresetFile, ...]
    gltf: bool = False


_HEIGHT = ("height",)

#: The presets (see the module docstring).
PRESETS: dict[str, Preset] = {
    "unreal": Preset("directx", (
        PresetFile("BaseColor", ("basecolor",), srgb=True),
        PresetFile("Normal", ("normal",)),
        PresetFile("ORM", ("ao", "roughness", "metallic")),
        PresetFile("Height", _HEIGHT))),
    "unity-urp": Preset("opengl", (
        PresetFile("BaseMap", ("basecolor",), srgb=True),
        PresetFile("MetallicSmoothness", ("metallic", "metallic", "metallic", "smoothness")),
        PresetFile("Normal", ("normal",)),
        PresetFile("Occlusion", ("ao",)),
        PresetFile("Height", _HEIGHT))),
    "unity-hdrp": Preset("opengl", (
        PresetFile("BaseMap", ("basecolor",), srgb=True),
        PresetFile("MaskMap", ("metallic", "ao", "one", "smoothness")),
        PresetFile("Normal", ("normal",)),
        PresetFile("Height", _HEIGHT))),
    "godot": Preset("opengl", (
        PresetFile("albedo", ("basecolor",), srgb=True),
        PresetFile("orm", ("ao", "roughness", "metallic")),
        PresetFile("normal", ("normal",)),
        PresetFile("height", _HEIGHT))),
    "blender": Preset("opengl", (
        PresetFile("basecolor", ("basecolor",), srgb=True),
        PresetFile("metallic", ("metallic",)),
        PresetFile("roughness", ("roughness",)),
        PresetFile("normal", ("normal",)),
        PresetFile("height", _HEIGHT),
        PresetFile("ao", ("ao",)),
        PresetFile("specular", ("specular",), srgb=True))),
    "gltf": Preset("opengl", (), gltf=True),
}

DEFAULT_NAME = "material"


def check_presets(presets) -> list[str]:
    """The preset names, checked; :class:`UserError` for an unknown one."""
    names = list(dict.fromkeys(presets))
    unknown = [p for p in names if p not in PRESETS]
    if unknown:
        raise UserError(f"unknown export preset {unknown[0]!r}; use {', '.join(PRESETS)}")
    return names


def _files(preset: str, maps: MaterialMaps) -> list[PresetFile]:
    return [f for f in PRESETS[preset].files if f.channels != _HEIGHT or maps.height is not None]


def preset_targets(maps: MaterialMaps, out_dir: str | os.PathLike, preset: str, name: str | None = None) -> list[Path]:
    """The paths :func:`write_preset` would write."""
    folder, name = Path(out_dir) / preset, name or DEFAULT_NAME
    if PRESETS[preset].gltf:
        return [folder / f"{name}.glb"] + gltf_targets(maps, folder / f"{name}.gltf")
    return [folder / f"{name}_{f.suffix}.png" for f in _files(preset, maps)]


def _sources(maps: MaterialMaps, engine: EngineMaps, normal_convention: str) -> dict[str, torch.Tensor]:
    r = maps.roughness[0]
    return {
        "basecolor": engine.base_color[0], "specular": maps.specular_rgb()[0],
        "normal": encode_normal(convert_normal_convention(maps.normal, "opengl", normal_convention))[0],
        "roughness": r, "smoothness": 1.0 - r, "metallic": engine.metallic[0], "ao": engine.ao[0],
        "one": torch.ones_like(r), "height": maps.height[0] if maps.height is not None else None,
    }


def write_preset(maps: MaterialMaps, out_dir: str | os.PathLike, preset: str, engine: EngineMaps, *,
                 name: str | None = None, bits: int = 16, periodic: bool = False,
                 overwrite: bool = False) -> list[dict]:
    """Write one preset's files into ``out_dir/preset/``.

    Returns:
        Manifest entries, ``file`` relative to ``out_dir``, each with ``preset`` and ``channels``
        (``{"R": "ao", "G": "roughness", ...}`` or ``{"RGB": "basecolor"}``).
    """
    check_presets([preset])
    ensure_absent(preset_targets(maps, out_dir, preset, name), overwrite)
    folder, name = Path(out_dir) / preset, name or DEFAULT_NAME
    spec = PRESETS[preset]
    if spec.gltf:
        written = []
        for suffix in (".glb", ".gltf"):
            for e in write_gltf(maps, folder / f"{name}{suffix}", periodic=periodic, engine=engine,
                                overwrite=overwrite):
                e.update(file=f"{preset}/{e['file']}", preset=preset)
                written.append(e)
        return written
    sources = _sources(maps, engine, spec.normal_convention)
    written, jobs = [], []
    for f in _files(preset, maps):
        if len(f.channels) == 1 and f.channels[0] in ("basecolor", "specular", "normal"):
            image = sources[f.channels[0]]
            image = linear_to_srgb(image) if f.srgb else image
            if f.channels[0] == "basecolor" and maps.opacity is not None:
                image = torch.cat([image, maps.opacity[0]], dim=0)
            layout = {"RGB": f.channels[0]} if image.shape[0] == 3 else {"RGB": f.channels[0], "A": "opacity"}
        else:
            image = torch.cat([sources[c] for c in f.channels], dim=0)
            layout = {"Y": f.channels[0]} if len(f.channels) == 1 else dict(zip("RGBA", f.channels))
        depth = 16 if f.channels == _HEIGHT else bits
        path = folder / f"{name}_{f.suffix}.png"
        jobs.append(lambda path=path, image=image, depth=depth: write_png(path, image, depth, overwrite=overwrite))
        entry = {"file": f"{preset}/{path.name}", "map": f.suffix, "format": "png", "preset": preset,
                 "color_space": "srgb" if f.srgb else "linear", "bit_depth": depth,
                 "channels": int(image.shape[0]), "layout": layout}
        if "normal" in f.channels:
            entry.update(encoding="(n + 1) / 2", normal_convention=spec.normal_convention)
        written.append(entry)
    write_all(jobs)
    return written
