"""Real texture sets (a colour image beside a normal map, as games ship them) read as material maps.

The sets come from folders such as Debian's game-data packages, fetched at run time and never committed;
the relief prior and the flatbed estimator both train on them (:func:`texture_set_pairs`,
:func:`texture_set_material`). Sets packed in an archive are unpacked into such a folder first
(:func:`unpack_0ad_terrain`).
"""

from __future__ import annotations

import io
import math
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch

from matforge.materials.maps import (MaterialMaps, convert_normal_convention, decode_normal, infer_normal_convention,
                                     normalize, srgb_to_linear)

#: Suffixes of a normal map beside its colour image in a texture set (``wall.jpg`` + ``wall_n.jpg``).
NORMAL_SUFFIXES = ("_n", "_nm")
#: Suffixes of the colour image, tried in turn (none, then ``_d``, ``_c``).
COLOUR_SUFFIXES = ("", "_d", "_c")


def texture_set_pairs(root: str | os.PathLike | Sequence[str | os.PathLike]) -> list[tuple[Path, Path]]:
    """(colour image, normal map) pairs under ``root`` (a folder, or several, taken in turn): every ``X_n`` /
    ``X_nm`` .jpg/.png with an ``X``, ``X_d`` or ``X_c`` image beside it, in sorted order."""
    if not isinstance(root, (str, os.PathLike)):
        return [pair for r in root for pair in texture_set_pairs(r)]
    pairs = []
    for normal in sorted(p for p in Path(root).rglob("*") if p.suffix.lower() in (".jpg", ".png")):
        stem = normal.stem
        suffix = next((s for s in NORMAL_SUFFIXES if stem.endswith(s)), None)
        if suffix is None:
            continue
        base = stem[: -len(suffix)]
        for c in COLOUR_SUFFIXES:
            colour = next((normal.with_name(base + c + e) for e in (".jpg", ".png")
                           if normal.with_name(base + c + e).is_file()), None)
            if colour is not None:
                pairs.append((colour, normal))
                break
    return pairs


def _read_square(path: Path, size: int) -> torch.Tensor | None:
    im = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if im is None:
        return None
    h, w = im.shape[:2]
    s = min(h, w)
    im = im[(h - s) // 2:(h - s) // 2 + s, (w - s) // 2:(w - s) // 2 + s, ::-1].astype(np.float32) / 255.0
    im = cv2.resize(im, (size, size), interpolation=cv2.INTER_AREA)
    return torch.from_numpy(np.ascontiguousarray(im)).permute(2, 0, 1).unsqueeze(0)


def texture_set_material(colour: Path, normal: Path, size: int, gen: torch.Generator) -> MaterialMaps | None:
    """A material from a texture set's colour image (read as the diffuse albedo) and normal map (its
    convention inferred from the curl, :func:`~matforge.materials.maps.infer_normal_convention`), with
    a random uniform specular and roughness; None when a file cannot be read or the map is no normal map."""
    rgb, nrm = _read_square(colour, size), _read_square(normal, size)
    if rgb is None or nrm is None:
        return None
    n = normalize(decode_normal(nrm))
    if float(n[:, 2].mean()) < 0.5:
        return None
    n = convert_normal_convention(n, infer_normal_convention(n), "opengl")
    # a few texels of hand-made maps point into the surface
    n = normalize(torch.cat([n[:, :2], n[:, 2:].clamp_min(0.05)], 1))
    ones = torch.ones(1, 1, size, size)
    u = float(torch.rand((), generator=gen))
    return MaterialMaps(diffuse=srgb_to_linear(rgb).clamp(0.0, 1.0),
                        specular=ones * math.exp(math.log(0.02) + u * (math.log(0.3) - math.log(0.02))),
                        roughness=ones * (0.2 + 0.7 * float(torch.rand((), generator=gen))), normal=n,
                        height=0.5 * ones, extra={"family": "texture-set", "source": str(colour)})


#: Where 0 A.D.'s terrain textures lie in its ``public.zip`` (Debian's ``0ad-data``): photographed ground, rock,
#: paving, sand and snow, each colour image ``X.png.cached.dds`` beside its normal map ``X_norm.png.cached.dds``
#: (block-compressed DDS, which Pillow decodes).
ZERO_AD_TERRAIN = "art/textures/terrain/types/"
_ZERO_AD_NORMAL, _ZERO_AD_CACHED = "_norm.png.cached.dds", ".png.cached.dds"


def unpack_0ad_terrain(zip_path: str | os.PathLike, out: str | os.PathLike, size: int = 512) -> Path:
    """0 A.D.'s terrain texture sets from its ``public.zip`` as a folder :func:`texture_set_pairs` reads: each
    pair as ``X.png`` + ``X_n.png``, resampled to ``size`` px on the short side (area mean). Idempotent: a completed folder is
    reused; a pair whose colour image is missing is left out."""
    from PIL import Image

    out = Path(out)
    marker = out / ".complete"
    if marker.is_file() and marker.read_text() == str(size):
        return out
    out.mkdir(parents=True, exist_ok=True)

    def png(data: bytes, path: Path) -> None:
        with Image.open(io.BytesIO(data)) as img:
            rgb = np.asarray(img.convert("RGB"))
        f = size / min(rgb.shape[:2])   # the short side to ``size``, the aspect kept
        if f != 1.0:
            rgb = cv2.resize(rgb, (round(rgb.shape[1] * f), round(rgb.shape[0] * f)), interpolation=cv2.INTER_AREA)
        if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
            raise OSError(f"could not write {path}")

    with zipfile.ZipFile(zip_path) as z:
        names = set(z.namelist())
        for normal in sorted(n for n in names if n.startswith(ZERO_AD_TERRAIN) and n.endswith(_ZERO_AD_NORMAL)):
            colour = normal[: -len(_ZERO_AD_NORMAL)] + _ZERO_AD_CACHED
            if colour not in names:
                continue
            # the folders name the biome (temperate/grass_01): keep it, since the names repeat across biomes
            stem = normal[len(ZERO_AD_TERRAIN): -len(_ZERO_AD_NORMAL)].replace("/", "__")
            png(z.read(colour), out / f"{stem}.png")
            png(z.read(normal), out / f"{stem}_n.png")
    marker.write_text(str(size))
    return out
