"""Baselines every material-capture result is compared with.

- :func:`flat`: the best constant Lambertian material
  (:func:`matforge.methods.heuristic.flat_baseline`), the floor any method must beat;
- :func:`heuristic`: the learning-free estimate of :func:`matforge.methods.heuristic.heuristic_maps`;
- :func:`brute_force`: the paper's "brute force SVBRDF synthesis" (Sec. 4.2, Fig. 12): recover maps
  at 1x (the heuristic, or any recovery such as the GAN's pixel-aligned variant), then enlarge each
  map **separately** with a texture synthesis method, here image quilting
  (:mod:`matforge.quilting`), each map with its own random seed. The maps are each plausible
  but no longer agree with each other, which
  :func:`matforge.eval.metrics.cross_map_consistency` measures;
- :func:`joint_quilt`: its control, the same 1x maps enlarged **jointly** (:func:`quilt_jointly`: all
  maps stacked channel-wise, one set of block choices), which keeps them in agreement. Between the
  two, only whether the maps are synthesised together changes: the paper's Fig. 12 claim.
"""

from __future__ import annotations

from typing import Callable

import torch

from matforge.errors import UserError
from matforge.quilting import quilt, quilt_together
from matforge.materials.maps import MaterialMaps, normalize
from matforge.methods.heuristic import flat_baseline, heuristic_maps
from matforge.render.flash import PAPER, RenderSettings

#: The four maps the paper's brute-force baseline synthesises one by one.
SYNTHESISED_MAPS = ("diffuse", "specular", "roughness", "normal")


def flat(linear_photo: torch.Tensor, *, settings: RenderSettings = PAPER) -> MaterialMaps:
    """The constant Lambertian material that best re-renders the photo ``(B, 3, H, W)``."""
    return flat_baseline(linear_photo, settings=settings)


def heuristic(linear_photo: torch.Tensor, *, settings: RenderSettings = PAPER) -> MaterialMaps:
    """The heuristic single-photo estimate, pixel-aligned with the photo ``(B, 3, H, W)``."""
    return heuristic_maps(linear_photo, settings=settings)


def quilt_separately(maps: MaterialMaps, scale: int = 2, *, block: int = 32, seed: int = 0) -> MaterialMaps:
    """Enlarge each of diffuse, specular, roughness and normal by ``scale`` with its own quilting.

    Map k (in :data:`SYNTHESISED_MAPS` order) of batch item b uses seed ``seed + 1000 b + k``, so no two
    maps share their block choices. Quilted normals are renormalised; height, opacity and
    transmittance are not synthesised (the baseline's four maps).
    """
    if not isinstance(scale, int) or scale < 1:
        raise UserError(f"scale must be a positive integer, got {scale!r}")
    b, h, w = maps.shape
    out = {}
    for k, name in enumerate(SYNTHESISED_MAPS):
        x = getattr(maps, name)
        out[name] = torch.cat([quilt(x[i:i + 1], (scale * h, scale * w), block=block, seed=seed + 1000 * i + k)
                               for i in range(b)])
    out["normal"] = normalize(out["normal"])
    extra = {**maps.extra, "baseline": "brute_force", "scale": scale, "block": block, "seed": seed}
    return MaterialMaps(**out, extra=extra)


def quilt_jointly(maps: MaterialMaps, scale: int = 2, *, block: int = 32, seed: int = 0) -> MaterialMaps:
    """Enlarge diffuse, specular, roughness and normal by ``scale`` with one quilting of their stack.

    The maps are stacked channel-wise and quilted once (batch item b with seed ``seed + 1000 b``), so
    every output pixel takes all its maps from one input pixel. For the block matching each map is
    scaled so that its channels' variances sum to 1 (constant maps are left as they are): every map
    weighs alike in the overlap error, whatever its channel count and value range; the scale is
    undone after, so the output holds the input's values. Normals are renormalised; height, opacity
    and transmittance are not synthesised (as in :func:`quilt_separately`).
    """
    if not isinstance(scale, int) or scale < 1:
        raise UserError(f"scale must be a positive integer, got {scale!r}")
    _, h, w = maps.shape
    out = quilt_together({name: getattr(maps, name) for name in SYNTHESISED_MAPS}, (scale * h, scale * w),
                         block=block, seed=seed)
    out["normal"] = normalize(out["normal"])
    extra = {**maps.extra, "baseline": "joint_quilt", "scale": scale, "block": block, "seed": seed}
    return MaterialMaps(**out, extra=extra)


def brute_force(linear_photo: torch.Tensor, *, settings: RenderSettings = PAPER,
                recover: Callable[[torch.Tensor], MaterialMaps] | None = None, scale: int = 2,
                block: int = 32, seed: int = 0) -> MaterialMaps:
    """The brute-force synthesis baseline: maps at 1x from ``recover`` (default :func:`heuristic`),
    then :func:`quilt_separately` to ``scale`` x the photo's size.

    ``recover`` maps a linear photo ``(B, 3, H, W)`` to pixel-aligned :class:`MaterialMaps`; pass the
    GAN's 1x recovery to reproduce the paper's comparison.
    """
    maps = recover(linear_photo) if recover is not None else heuristic(linear_photo, settings=settings)
    return quilt_separately(maps, scale, block=block, seed=seed)


def joint_quilt(linear_photo: torch.Tensor, *, settings: RenderSettings = PAPER,
                recover: Callable[[torch.Tensor], MaterialMaps] | None = None, scale: int = 2,
                block: int = 32, seed: int = 0) -> MaterialMaps:
    """:func:`brute_force`'s control: the same 1x maps from ``recover`` (default :func:`heuristic`),
    enlarged by :func:`quilt_jointly` instead of map by map."""
    maps = recover(linear_photo) if recover is not None else heuristic(linear_photo, settings=settings)
    return quilt_jointly(maps, scale, block=block, seed=seed)
