"""Reading back a map folder written by :func:`matforge.export.export_all` (its ``manifest.json``)."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from matforge.errors import UserError
from matforge.io.outdir import MANIFEST_NAME
from matforge.io.images import read_image
from matforge.materials.maps import MAP_CHANNELS, MaterialMaps, convert_normal_convention, decode_normal, srgb_to_linear


def read_map_set(folder: str | Path) -> tuple[MaterialMaps, dict]:
    """The maps of a matforge result folder (linear, OpenGL normals) and its manifest.

    PNG files are preferred; EXR files are used when a map has no PNG.
    """
    folder = Path(folder)
    manifest_path = folder / MANIFEST_NAME
    if not folder.is_dir():
        raise UserError(f"{folder} is not a folder; give a folder of maps written by matforge")
    if not manifest_path.is_file():
        raise UserError(f"{folder} has no {MANIFEST_NAME}; give a folder written by matforge capture or export")
    try:
        manifest = json.loads(manifest_path.read_text())
        entries = manifest["files"]
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise UserError(f"{manifest_path} is not a valid matforge manifest ({e}); re-run the capture") from None

    chosen: dict[str, dict] = {}
    for entry in entries:
        if not isinstance(entry, dict) or entry.get("map") not in MAP_CHANNELS or "/" in entry.get("file", "/"):
            continue
        current = chosen.get(entry["map"])
        if current is None or (current.get("format") != "png" and entry.get("format") == "png"):
            chosen[entry["map"]] = entry
    missing = [m for m in ("diffuse", "specular", "roughness", "normal") if m not in chosen]
    if missing:
        raise UserError(f"{folder} lacks the {', '.join(missing)} map(s); re-export it with the png format")

    tensors: dict[str, torch.Tensor] = {}
    for name, entry in chosen.items():
        array, _ = read_image(folder / entry["file"])
        t = torch.from_numpy(array).permute(2, 0, 1).unsqueeze(0).float()
        if entry.get("color_space") == "srgb":
            t = srgb_to_linear(t)
        if name == "normal":
            t = convert_normal_convention(decode_normal(t), entry.get("normal_convention", "opengl"), "opengl")
        elif name in ("roughness", "height", "opacity"):
            t = t[:, :1]
        elif name == "specular" and bool((t[:, :1] == t).all()):
            t = t[:, :1]
        tensors[name] = t.clamp(0.0, 1.0) if name != "normal" else t
    try:
        return MaterialMaps(**tensors), manifest
    except UserError as e:
        raise UserError(f"{folder}: {e}") from None
