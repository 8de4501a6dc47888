"""Making photo-sized maps larger, square and seamless: the two honest modes for size.

- **upscale**: the photo's own layout with more pixels (bicubic resampling of every map; normals
  renormalised). Nothing new is invented; what was in the photo is where it was.
- **synthesis**: new texture larger than the photo, all maps quilted as one stack (one set of block
  choices, :func:`matforge.eval.baselines.quilt_jointly`), so the maps keep agreeing with one
  another. The result has the photo's texel density and covers more of the material.

:func:`square` crops a result to its centred square and resamples it to a requested side (the
power-of-two sizes engines stream); :func:`make_tileable` makes all maps wrap with one and the
same seam-free boundary.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps, normalize

ENLARGE_MODES = ("upscale", "synthesis")
#: Width of the cross-fade of :func:`make_tileable`, as a fraction of the side.
TILE_BLEND = 0.125


def _resample(t: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    if tuple(t.shape[-2:]) == tuple(size):
        return t
    smaller = size[0] < t.shape[-2]
    out = F.interpolate(t, size=size, mode="area" if smaller else "bicubic",
                        **({} if smaller else {"align_corners": False}))
    return out


def resample(maps: MaterialMaps, size: tuple[int, int]) -> MaterialMaps:
    """Every map resampled to ``size`` (area average down, bicubic up); bounded maps clamped to [0, 1],
    normals renormalised (and kept in the upper hemisphere)."""
    kw = {}
    for name, t in maps.items():
        r = _resample(t, size)
        if name == "normal":
            r = torch.cat([r[:, :2], r[:, 2:].clamp_min(1e-3)], dim=1)
            r = normalize(r)
        else:
            r = r.clamp(0.0, 1.0)
        kw[name] = r
    return MaterialMaps(**kw, extra=dict(maps.extra))


def upscale(maps: MaterialMaps, scale: int) -> MaterialMaps:
    """The photo's layout at ``scale`` x its resolution (:func:`resample`)."""
    _, h, w = maps.shape
    return resample(maps, (h * scale, w * scale))


def synthesise(maps: MaterialMaps, size: tuple[int, int], seed: int = 0) -> MaterialMaps:
    """New texture of ``size`` pixels at the texel density of ``maps``, all maps quilted together
    (module docstring). The height is quilted with the others, so the normal still agrees with it.
    """
    from matforge.eval.quilting import quilt

    b, h, w = maps.shape
    names = [n for n in ("diffuse", "specular", "roughness", "normal", "height") if getattr(maps, n) is not None]
    parts = [getattr(maps, n).double() for n in names]
    weights = []
    for x in parts:
        var = float(x.var(dim=(0, 2, 3)).sum()) if x[0, 0].numel() > 1 else 0.0
        weights.append(1.0 / math.sqrt(var) if var > 1e-12 else 1.0)
    stack = torch.cat([x * wt for x, wt in zip(parts, weights)], dim=1)
    block = max(16, min(h, w) // 8)
    quilted = torch.cat([quilt(stack[i:i + 1], tuple(size), block=block, seed=seed + 1000 * i)
                         for i in range(b)])
    out, c0 = {}, 0
    for name, x, wt in zip(names, parts, weights):
        out[name] = (quilted[:, c0:c0 + x.shape[1]] / wt).to(getattr(maps, name).dtype)
        c0 += x.shape[1]
    out["normal"] = normalize(out["normal"])
    for name in ("diffuse", "specular", "roughness", "height"):
        if name in out:
            out[name] = out[name].clamp(0.0, 1.0)
    return MaterialMaps(**out, extra={**maps.extra, "synthesis": {"size": list(size), "block": block, "seed": seed}})


def enlarge(maps: MaterialMaps, scale: int, mode: str, seed: int = 0, side: int | None = None) -> MaterialMaps:
    """``maps`` made larger by ``mode`` (:data:`ENLARGE_MODES`): ``scale`` x each side, or, with
    ``side``, a square of that side (upscaling: the centred square resampled; synthesis: that much
    new texture at the photo's texel density, ``scale`` then unused)."""
    if mode not in ENLARGE_MODES:
        raise UserError(f"unknown enlarge mode {mode!r}; use {' or '.join(ENLARGE_MODES)}")
    _, h, w = maps.shape
    if mode == "synthesis":
        return synthesise(maps, (side, side) if side is not None else (scale * h, scale * w), seed)
    out = maps if scale == 1 else upscale(maps, scale)
    return out if side is None else square(out, side)


def square(maps: MaterialMaps, side: int | None) -> MaterialMaps:
    """The centred square of ``maps`` (the highlight stays at its centre), resampled to ``side``
    (``None``: the square's own side)."""
    _, h, w = maps.shape
    s = min(h, w)
    sq = maps.crop((h - s) // 2, (w - s) // 2, s, s)
    return sq if side is None or side == s else resample(sq, (side, side))


def _ramp(n: int, band: int, device, dtype) -> torch.Tensor:
    """1 inside, falling smoothly to 0 over ``band`` pixels at both ends (length ``n``)."""
    i = torch.arange(n, device=device, dtype=dtype)
    d = torch.minimum(i + 0.5, n - 0.5 - i) / max(band, 1)
    t = d.clamp(0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def make_tileable(maps: MaterialMaps, blend: float = TILE_BLEND) -> MaterialMaps:
    """All maps made to wrap without a seam, with one and the same blend (so they still agree).

    Each map is cross-faded with its copy rolled by about half a period, first along the rows, then
    along the columns: near the borders the rolled copy, whose pixels there are neighbours across
    the middle of the original, takes over, so the last column continues into the first; the rolled
    copy's own seam falls in the middle, where the original is kept. One pass per axis, each with a
    mask that depends on that axis alone, so the second pass keeps the wrap the first one made.
    The shift and the masks are the same for every map. The shift puts the wrap between two
    columns (rows) of the middle half whose differences, over all maps, are most like the maps'
    own neighbour differences: a wrap across a mortar line or a board joint would show.
    """
    if not 0.0 < blend <= 0.5:
        raise UserError(f"the tiling blend must be in (0, 0.5], got {blend}")
    _, h, w = maps.shape
    dev, dt = maps.diffuse.device, maps.diffuse.dtype
    tensors = dict(maps.items())
    for dim, n in ((-1, w), (-2, h)):
        cut = _typical_cut(list(tensors.values()), dim)
        ramp = _ramp(n, round(blend * n), dev, dt)
        weight = ramp.view(1, 1, 1, -1) if dim == -1 else ramp.view(1, 1, -1, 1)
        tensors = {k: weight * t + (1.0 - weight) * torch.roll(t, shifts=n - cut, dims=dim) for k, t in tensors.items()}
    tensors["normal"] = normalize(tensors["normal"])
    return MaterialMaps(**tensors, extra={**maps.extra, "tileable": {"blend": blend}})


def _typical_cut(tensors: list[torch.Tensor], dim: int) -> int:
    """Index c in the middle half of axis ``dim`` whose step from c - 1 is most like the map's typical step
    between neighbours along either axis (log ratio of mean squared differences, summed over the maps)."""
    n = tensors[0].shape[dim]
    lo, hi = max(1, n // 4), max(2, 3 * n // 4)
    cost = torch.zeros(n, dtype=torch.float64)
    for t in tensors:
        d = torch.diff(t.double(), dim=dim) ** 2   # d[i] is the step from i to i + 1
        other = [a for a in range(d.dim()) if a != d.dim() + dim]
        per = d.mean(dim=other)
        typical = 0.5 * (per.mean() + (torch.diff(t.double(), dim=-1 if dim == -2 else -2) ** 2).mean())
        if float(typical) < 1e-18:
            continue
        cost[1:] += torch.log((per + 1e-12) / (typical + 1e-12)).abs()
    return lo + int(torch.argmin(cost[lo:hi]))
