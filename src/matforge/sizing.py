"""Making photo-sized maps larger, square and seamless: the two honest modes for size.

- **upscale**: the photo's own layout with more pixels (bicubic resampling of every map; normals
  renormalised). Nothing new is invented; what was in the photo is where it was.
- **synthesis**: new texture larger than the photo, all maps quilted as one stack (one set of block
  choices, :func:`matforge.eval.baselines.quilt_jointly`), so the maps keep agreeing with one
  another. The result has the photo's texel density and covers more of the material.

:func:`square` crops a result to its centred square and resamples it to a requested side (the
power-of-two sizes engines stream); :func:`make_tileable` makes all maps wrap without a seam, by the
same operation for every map.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps, normalize

ENLARGE_MODES = ("upscale", "synthesis")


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
    from matforge.quilting import quilt_together

    _, h, w = maps.shape
    names = [n for n in ("diffuse", "specular", "roughness", "normal", "height") if getattr(maps, n) is not None]
    block = max(16, min(h, w) // 8)
    out = quilt_together({n: getattr(maps, n) for n in names}, size, block=block, seed=seed)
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


#: How far from the borders :func:`make_tileable` lets the seam's correction reach, as a fraction of each side.
#: Chosen on SuperTuxKart (novel-light RMSE against the untiled maps: the full correction +5.1%, a reach of 1/4
#: +3.6%, 1/8 +2.5%, 1/16 +1.6%), checked on procedural seed 0 (+1.7%, +1.2%, +0.8%, +0.6%); the wrap-around seams
#: score the same at every reach. 1/8 rather than the narrowest: the narrower the band, the steeper the
#: correction's fade (its gradient along the borders, over the maps' own, 0.097 full, 0.105 at 1/8, 0.122 at
#: 1/16 on SuperTuxKart), and the more a tiled preview may show a frame (``benchmarks/probe_tileable.py``).
TILE_BAND = 0.125


def border_window(h: int, w: int, band: float, device=None, dtype=torch.float64) -> torch.Tensor:
    """``(H, W)``: 1 on the borders, falling to 0 at ``band`` · the side from them (a raised cosine in
    the distance to the nearest row border and to the nearest column border, combined as 1 − (1 − a)(1 − b))."""
    def fade(n: int) -> torch.Tensor:
        i = torch.arange(n, device=device, dtype=torch.float64)
        d = torch.minimum(i, (n - 1) - i)
        reach = max(band * n, 1.0)
        return torch.where(d < reach, 0.5 * (1.0 + torch.cos(math.pi * d / reach)), torch.zeros_like(d))

    fy, fx = fade(h).view(-1, 1), fade(w).view(1, -1)
    return (1.0 - (1.0 - fy) * (1.0 - fx)).to(dtype)


def periodic_component(x: torch.Tensor, band: float | None = None) -> torch.Tensor:
    """The periodic component of ``(B, C, H, W)`` in Moisan's periodic-plus-smooth decomposition.

    An image is the sum of a periodic image p and a smooth one s whose Laplacian is zero inside and
    which carries the jumps across the wrap-around boundary (L. Moisan, "Periodic plus smooth image
    decomposition", J. Math. Imaging Vis. 2011). p tiles without a seam and differs from the image by
    s alone, a slow correction that is largest at the borders: the layout stays where it was.

    With ``band``, s is faded out (:func:`border_window`) beyond ``band`` · the side from the borders: on
    the borders the result is p (the same wrap-around), inside it is the image. s is harmonic, so the parts
    of the jumps that vary slowly along a border reach deep inside, where they only move the image off
    itself (the lower frequencies of a crop that is not periodic are not a seam).
    """
    if band is not None and not 0.0 < band <= 0.5:
        raise UserError(f"band must be a fraction of the side in (0, 0.5] or None, got {band}")
    h, w = x.shape[-2:]
    xd = x.double()
    v = torch.zeros_like(xd)
    v[..., :, 0] += xd[..., :, -1] - xd[..., :, 0]
    v[..., :, -1] += xd[..., :, 0] - xd[..., :, -1]
    v[..., 0, :] += xd[..., -1, :] - xd[..., 0, :]
    v[..., -1, :] += xd[..., 0, :] - xd[..., -1, :]
    q = torch.arange(h, dtype=torch.float64, device=x.device).view(-1, 1)
    r = torch.arange(w, dtype=torch.float64, device=x.device).view(1, -1)
    denom = 2.0 * torch.cos(2.0 * math.pi * q / h) + 2.0 * torch.cos(2.0 * math.pi * r / w) - 4.0
    denom[0, 0] = 1.0  # the mean belongs to p
    s_hat = torch.fft.fft2(v) / denom
    s_hat[..., 0, 0] = 0.0
    smooth = torch.fft.ifft2(s_hat).real
    if band is not None:
        smooth = smooth * border_window(h, w, band, device=x.device)
    return (xd - smooth).to(x.dtype)


def make_tileable(maps: MaterialMaps, band: float | None = TILE_BAND) -> MaterialMaps:
    """All maps made to wrap without a seam by the same linear operation (:func:`periodic_component`
    within ``band`` of the borders; None: Moisan's correction everywhere), so they still agree with one
    another; pixel-aligned with the input. Bounded maps are clamped to [0, 1], normals renormalised."""
    _, h, w = maps.shape
    if min(h, w) < 4:
        raise UserError(f"maps of {h}x{w} px are too small to tile; use at least 4x4")
    kw = {}
    for name, t in maps.items():
        p = periodic_component(t, band)
        if name == "normal":
            p = normalize(torch.cat([p[:, :2], p[:, 2:].clamp_min(1e-3)], dim=1))
        else:
            p = p.clamp(0.0, 1.0)
        kw[name] = p
    return MaterialMaps(**kw, extra={**maps.extra, "tileable": "periodic component (Moisan 2011)"
                                                        + ("" if band is None else f", within {band:g} of the borders")})
