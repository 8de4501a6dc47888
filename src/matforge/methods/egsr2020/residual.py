"""The generator's maps as corrections of a base estimate (matforge's ``fast`` preset; not in the paper).

The paper's decoders output the maps themselves (eq. 2, 3): t ∈ [-1, 1], map = (t + 1) / 2, the normal
from the height by forward differences x32. With a **base** (``NetworkConfig.base = "heuristic"``)
the same tanh outputs are read as corrections of a base estimate B at the output's size — for a photo,
the heuristic method's maps (:func:`matforge.methods.heuristic.heuristic_maps`) of that photo enlarged
2x; for a later pass of the iterative expansion, the previous pass's maps enlarged 2x:

    ρd = σ(logit(B_ρd) + K·t_ρd),   ρs = σ(logit(B_ρs) + K·t_ρs),   α = σ(logit(B_α) + K·t_α)
    H  = B_H + t_H / 2,             n = normalize(−32 ∂H/∂x, −32 ∂H/∂y, 1)   (the paper's rule)

with K = :data:`LOGIT_RANGE` and B the base enlarged 2x. The enlargement keeps the base's 2x2 means
(bilinear, plus the nearest-neighbour copy of what bilinear's 2x2 means miss), so averaging the maps
back to the photo's size gives the base itself where t = 0. t = 0 gives the base exactly, and a short CPU run starts from a complete
estimate instead of learning one from noise; the losses (adversarial, L_d, L_render, the guides) then
move the maps away from the base where the photo asks for it. The base height B_H is kept in the
units of the paper's rule ("paper units": height_to_normal(B_H, 32) is the base normal); enlarging a
height 2x doubles it, so the enlarged surface keeps its slopes.

Everything here is pointwise except the normal (forward differences): :func:`combine_rows` builds the
maps strip by strip, so the 2x base of a large pass never exists whole in memory.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.materials.maps import PAPER_HEIGHT_SCALE, MaterialMaps, height_to_normal
from matforge.render.flash import RenderSettings

#: What a generator's outputs are relative to: nothing (the paper's) or the heuristic method's maps.
BASES = ("none", "heuristic")

#: K: the largest change of a map's logit the tanh output can make.
LOGIT_RANGE = 2.0

#: K_H: the largest change of the height (paper units) the tanh output can make.
HEIGHT_RANGE = 0.5

#: Bounded maps are kept this far inside (0, 1) so their logits stay finite.
EPS = 1e-3

#: Channels of a base: diffuse (3), specular (1), roughness (1) as values, height in paper units (1).
#: Enlarged, the first five become logits (:func:`enlarge_rows`), the form :func:`combine` takes.
BASE_CHANNELS = 6


def _logit(x: torch.Tensor) -> torch.Tensor:
    return torch.logit(x.clamp(EPS, 1.0 - EPS))


def base_from_maps(maps: MaterialMaps, height_scale: float | list[float]) -> torch.Tensor:
    """A base ``(B, 6, H, W)`` at the maps' size: diffuse, specular (mean if RGB) and roughness, and the
    height in paper units (``height · height_scale / 32``, where
    ``height_to_normal(maps.height, height_scale)`` is the maps' normal; one scale per batch item
    or one for all)."""
    if maps.height is None:
        raise UserError("a base needs a height map")
    spec = maps.specular.mean(dim=1, keepdim=True)
    scale = torch.as_tensor(height_scale, dtype=maps.height.dtype, device=maps.height.device).reshape(-1, 1, 1, 1)
    return torch.cat([maps.diffuse, spec, maps.roughness, maps.height * (scale / PAPER_HEIGHT_SCALE)], dim=1)


def heuristic_base(photo_linear: torch.Tensor, settings: RenderSettings,
                   maps: MaterialMaps | None = None, relief: float = 1.0) -> torch.Tensor:
    """The heuristic method's maps of a linear photo ``(B, 3, H, W)`` with their relief scaled by
    ``relief`` (``heuristic_maps(relief=...)``) as a base at the photo's size (``maps``: those maps,
    made with the same ``relief``, when the caller already has them)."""
    from matforge.methods.heuristic import HEIGHT_RELIEF, heuristic_maps

    if maps is None:
        maps = heuristic_maps(photo_linear.detach().float().cpu(), settings=settings, relief=relief)
    return base_from_maps(maps, HEIGHT_RELIEF * relief * photo_linear.shape[-1]).to(photo_linear.device)


def enlarge_rows(base: torch.Tensor, r0: int, r1: int) -> torch.Tensor:
    """Rows ``[r0, r1)`` of the base ``(B, 6, H, W)`` enlarged 2x, exactly as enlarging it whole would
    give them, in :func:`combine`'s form: logits of the first five channels, the height doubled (so
    the slopes are kept).

    The enlargement keeps 2x2 means: U(x) = b(x) + n(x − a(b(x))), with b bilinear (half-pixel
    centres), a the 2x2 mean and n nearest-neighbour; a block of a bounded map where U leaves
    (EPS, 1 − EPS) is n(x) instead.
    """
    h = base.shape[-2]
    lo, hi = max(0, r0 // 2 - 2), min(h, (r1 + 1) // 2 + 2)
    part = base[..., lo:hi, :]
    # The extra rows are context: with them, the edge clamp of the interpolation and of the 2x2 means
    # of its result happens only where it does on the whole image.
    up = F.interpolate(part, scale_factor=2, mode="bilinear", align_corners=False)
    up = up + F.interpolate(part - F.avg_pool2d(up, 2), scale_factor=2, mode="nearest")
    # Where that leaves (EPS, 1 − EPS) in a 2x2 block of a bounded map, the block is the base's value
    # instead, so clipping never shifts a block's mean (sharp dark weave gaps next to bright threads).
    bounded = up[:, :5]
    out_of_range = ((bounded < EPS) | (bounded > 1.0 - EPS)).to(up.dtype)
    blocky = F.interpolate(F.max_pool2d(out_of_range, 2), scale_factor=2, mode="nearest") > 0
    up[:, :5] = torch.where(blocky, F.interpolate(part[:, :5], scale_factor=2, mode="nearest"), bounded)
    out = up[..., r0 - 2 * lo : r1 - 2 * lo, :]
    return torch.cat([_logit(out[:, :5]), 2.0 * out[:, 5:]], dim=1)


def enlarge(base: torch.Tensor) -> torch.Tensor:
    """The whole base enlarged 2x (:func:`enlarge_rows` of all rows)."""
    return enlarge_rows(base, 0, 2 * base.shape[-2])


def combine(height_rough: torch.Tensor, diffuse_spec: torch.Tensor, base: torch.Tensor
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Decoder outputs ``(B, 2, H, W)``, ``(B, 4, H, W)`` and an enlarged base ``(B, 6, H, W)`` of the
    same size (:func:`enlarge`: logits and height) to ``(diffuse, specular, roughness, height, normal)`` (module docstring; differentiable).
    ``height`` is in paper units: ``normal = height_to_normal(height, 32)``."""
    hr, ds = height_rough.float(), diffuse_spec.float()
    diffuse = torch.sigmoid(base[:, 0:3] + LOGIT_RANGE * ds[:, 0:3])
    specular = torch.sigmoid(base[:, 3:4] + LOGIT_RANGE * ds[:, 3:4])
    roughness = torch.sigmoid(base[:, 4:5] + LOGIT_RANGE * hr[:, 1:2])
    height = base[:, 5:6] + HEIGHT_RANGE * hr[:, 0:1]
    return diffuse, specular, roughness, height, height_to_normal(height, PAPER_HEIGHT_SCALE)


def combine_rows(height_rough: torch.Tensor, diffuse_spec: torch.Tensor, base: torch.Tensor,
                 rows: int = 256) -> MaterialMaps:
    """:func:`combine` of whole decoder outputs ``(B, ·, 2H, 2W)`` with a base at **half** their size
    ``(B, 6, H, W)`` (enlarged strip by strip), in place: the outputs' storage becomes the maps'.

    The height is stored rescaled to [0, 1] per image; ``extra["height_scale"]`` (one value per
    batch item, as a list) is the scale for which ``height_to_normal(height, scale)`` is the normal.
    """
    b, _, h2, w2 = height_rough.shape
    if base.shape[-2:] != (h2 // 2, w2 // 2) or base.shape[:2] != (b, BASE_CHANNELS):
        raise ValueError(f"base {tuple(base.shape)} does not match outputs {tuple(height_rough.shape)}")
    normal = height_rough.new_empty(b, 3, h2, w2)
    with torch.no_grad():
        for r0 in range(0, h2, rows):
            r1 = min(h2, r0 + rows)
            part = enlarge_rows(base, r0, r1).to(height_rough.device)
            hr, ds = height_rough[..., r0:r1, :], diffuse_spec[..., r0:r1, :]
            diffuse, specular, roughness, height, _ = combine(hr, ds, part)
            ds[:, 0:3], ds[:, 3:4], hr[:, 1:2], hr[:, 0:1] = diffuse, specular, roughness, height
        height = height_rough[:, 0:1]
        # Forward differences need the next row: the normal is made from the whole height.
        for r0 in range(0, h2, rows):
            r1 = min(h2, r0 + rows)
            normal[..., r0:r1, :] = height_to_normal(height[..., r0:min(h2, r1 + 1), :])[..., : r1 - r0, :]
        lo = height.amin(dim=(1, 2, 3), keepdim=True)
        span = (height.amax(dim=(1, 2, 3), keepdim=True) - lo).clamp_min(1e-12)
        height.sub_(lo).div_(span)
    scales = [float(s) * PAPER_HEIGHT_SCALE for s in span.flatten()]
    return MaterialMaps(diffuse=diffuse_spec[:, 0:3], specular=diffuse_spec[:, 3:4], roughness=height_rough[:, 1:2],
                        height=height, normal=normal, extra={"height_scale": scales if b > 1 else scales[0],
                                                             "base": "residual"})


def check_base(name: str) -> str:
    if name not in BASES:
        raise UserError(f"base must be one of {', '.join(BASES)}, got {name!r}")
    return name


__all__ = ["BASES", "BASE_CHANNELS", "LOGIT_RANGE", "base_from_maps", "check_base", "combine", "combine_rows",
           "enlarge", "enlarge_rows", "heuristic_base"]

