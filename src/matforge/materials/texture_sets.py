"""Real texture sets (a colour image beside a normal map, as games ship them) read as material maps.

The sets come from folders such as Debian's game-data packages, fetched at run time and never committed;
the relief prior and the flatbed estimator both train on them (:func:`texture_set_pairs`,
:func:`texture_set_material`).
"""

from __future__ import annotations

import math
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


def texture_set_pairs(root: str | Path) -> list[tuple[Path, Path]]:
    """(colour image, normal map) pairs under ``root``: every ``X_n`` / ``X_nm`` .jpg/.png with an ``X``,
    ``X_d`` or ``X_c`` image beside it, in sorted order."""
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
