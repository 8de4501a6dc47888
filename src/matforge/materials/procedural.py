"""Seeded, tileable procedural materials with ground-truth maps.

Five families, each a small pattern model with plausible reflectance values:

- ``bricks``: a running-bond (or stacked, ``offset=0``: tiles, metal plates) grid of blocks with
  recessed mortar, per-block colour variation and irregular edges;
- ``leather``: cellular (Worley F2 - F1) grain with creases and pores;
- ``wood``: growth rings warped by anisotropic noise, fine grain, boards with seams;
- ``fabric``: a plain weave of warp and weft threads with gaps (opacity < 1 and light transmitted);
- ``stone``: fBm colour and relief, speckles and optional marble veins.

Every map is **periodic** (it tiles seamlessly): the noise is FFT-filtered white noise (integer
frequencies only), the Worley cells wrap around, the structured patterns repeat an integer number of
times per tile, and the normal comes from :func:`~matforge.materials.maps.height_to_normal` in its
periodic mode. Sizes of features are set in fractions of the tile, so a material looks the same at any
resolution; the relief is set as the height range in tile widths (``relief``), so the normal-map scale
is ``relief · W`` per-pixel height units and tilts do not change with resolution.

Colours are given in sRGB (as a material artist picks them) and stored linear. Randomness comes only
from a ``torch.Generator`` seeded with ``seed``: the same call gives the same maps.

Example:
    >>> maps = generate("bricks", 64, seed=3)
    >>> maps.shape
    (1, 64, 64)
"""

from __future__ import annotations

import inspect
import math

import torch

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps, height_to_normal, smoothstep, srgb_to_linear

Size = int | tuple[int, int]


# ---------------------------------------------------------------------------------------------
# periodic noise
# ---------------------------------------------------------------------------------------------
def spectral_noise(gen: torch.Generator, h: int, w: int, *, beta: float = 2.0, f_min: float = 1.0,
                   f_max: float | None = None, stretch: tuple[float, float] = (1.0, 1.0)) -> torch.Tensor:
    """Periodic noise ``(H, W)`` with zero mean and unit standard deviation.

    White noise filtered in the Fourier domain by amplitude f^(-beta/2) for f in [f_min, f_max]
    (power spectrum 1/f^beta: beta = 0 white, ~2-3 fBm). f is in cycles per tile *width* on both axes
    (the y frequency is rescaled by W/H so features are round on non-square tiles); ``stretch`` =
    (sx, sy) multiplies the x and y frequencies before the filter, so sx > 1 elongates features along x.
    Only integer frequencies exist on the grid, hence the result tiles.
    """
    fy = torch.fft.fftfreq(h, d=1.0 / h).view(-1, 1) * (w / h) * stretch[1]
    fx = torch.fft.rfftfreq(w, d=1.0 / w).view(1, -1) * stretch[0]
    f = torch.sqrt(fx * fx + fy * fy)
    f_max = min(h, w) / 2.0 if f_max is None else f_max
    amp = torch.where((f >= f_min) & (f <= f_max), f.clamp_min(1e-6) ** (-beta / 2.0), torch.zeros_like(f))
    white = torch.randn(h, w, generator=gen)
    n = torch.fft.irfft2(torch.fft.rfft2(white) * amp, s=(h, w))
    n = n - n.mean()
    return n / n.std().clamp_min(1e-12)


def worley(gen: torch.Generator, h: int, w: int, cells: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Periodic cellular noise: distances to the nearest and second-nearest feature points and the cell id.

    One jittered feature point per cell of a ``cells`` x round(cells·H/W) grid that wraps around.
    Returns ``(f1, f2, cell_id)``, each ``(H, W)``; distances are in cell widths.
    """
    nx = max(1, int(cells))
    ny = max(1, round(nx * h / w))
    pts = torch.rand(ny, nx, 2, generator=gen)
    u = (torch.arange(w, dtype=torch.float32) + 0.5) * (nx / w)
    v = (torch.arange(h, dtype=torch.float32) + 0.5) * (ny / h)
    ix, iy = u.floor().long(), v.floor().long()
    fu, fv = (u - ix).view(1, -1), (v - iy).view(-1, 1)
    f1 = torch.full((h, w), math.inf)
    f2 = torch.full((h, w), math.inf)
    ids = torch.zeros((h, w), dtype=torch.long)
    for dy in (-1, 0, 1):
        cy = ((iy + dy) % ny).view(-1, 1)
        for dx in (-1, 0, 1):
            cx = ((ix + dx) % nx).view(1, -1)
            p = pts[cy, cx]
            d = torch.sqrt((dx + p[..., 0] - fu) ** 2 + (dy + p[..., 1] - fv) ** 2)
            closer = d < f1
            f2 = torch.where(closer, f1, torch.minimum(f2, d))
            f1 = torch.where(closer, d, f1)
            ids = torch.where(closer, cy * nx + cx, ids)
    return f1, f2, ids


# ---------------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------------
def _rgb(srgb: tuple[float, float, float]) -> torch.Tensor:
    """An sRGB colour as a linear ``(3, 1, 1)`` tensor."""
    return srgb_to_linear(torch.tensor(srgb, dtype=torch.float32)).view(3, 1, 1)


def _mix(a: torch.Tensor, b: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    return a + (b - a) * t


def _unit(x: torch.Tensor) -> torch.Tensor:
    """Min-max to [0, 1]."""
    return (x - x.min()) / (x.max() - x.min()).clamp_min(1e-12)


def _range(lo_hi: tuple[float, float], t: torch.Tensor) -> torch.Tensor:
    lo, hi = lo_hi
    return lo + (hi - lo) * t


def _grid(h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixel-centre coordinates in tile fractions, x ``(1, W)`` and y ``(H, 1)``, both in [0, 1)."""
    x = ((torch.arange(w, dtype=torch.float32) + 0.5) / w).view(1, -1)
    y = ((torch.arange(h, dtype=torch.float32) + 0.5) / h).view(-1, 1)
    return x, y


# ---------------------------------------------------------------------------------------------
# families: each returns per-pixel (H, W) or (3, H, W) maps, before the normal
# ---------------------------------------------------------------------------------------------
def _bricks(gen, h, w, *, rows: int = 8, cols: int = 4, offset: float = 0.5, mortar: float = 0.12,
            bevel: float = 0.08, colour_a=(0.62, 0.27, 0.20), colour_b=(0.45, 0.20, 0.16),
            mortar_colour=(0.70, 0.68, 0.64), roughness=(0.75, 0.9), mortar_roughness: float = 0.9,
            specular=(0.03, 0.04), mortar_specular: float = 0.02, variation: float = 0.15,
            relief: float = 0.01):
    """Blocks of ``cols`` per row in ``rows`` rows, each row shifted by ``offset`` blocks (0 = stacked).

    ``mortar`` and ``bevel`` are fractions of a block's height; a running bond needs an even number of
    rows to tile.
    """
    if rows < 1 or cols < 1:
        raise UserError(f"bricks need at least one row and column, got rows={rows}, cols={cols}")
    if offset % 1.0 != 0.0 and rows % 2:
        raise UserError(f"a shifted brick bond tiles only with an even number of rows, got rows={rows}")
    x, y = _grid(h, w)
    v = y * rows
    row = v.floor()
    u = x * cols + offset * (row % 2)
    col = u.floor() % cols
    fu, fv = u - u.floor(), v - row
    block_h = h / rows
    # Distance to the block edge in block heights, with irregular (noisy) edges.
    dx = torch.minimum(fu, 1 - fu) * (w / cols) / block_h
    dy = torch.minimum(fv, 1 - fv)
    edge = spectral_noise(gen, h, w, beta=1.5, f_min=4.0, f_max=w / 4)
    d = torch.minimum(dx, dy) + 0.015 * edge
    block = smoothstep(mortar / 2, mortar / 2 + bevel, d)

    ids = (row.long() % rows) * cols + col.long()
    per_block = torch.rand(rows * cols, 2, generator=gen)[ids]          # colour pick, brightness
    low = spectral_noise(gen, h, w, beta=2.5, f_min=2.0)
    fine = spectral_noise(gen, h, w, beta=1.0, f_min=8.0)
    mix_t = (per_block[..., 0] + 0.15 * low).clamp(0.0, 1.0)
    bright = 1.0 + variation * (2 * per_block[..., 1] - 1) + 0.06 * fine
    brick_col = _mix(_rgb(colour_a), _rgb(colour_b), mix_t) * bright
    mortar_col = _rgb(mortar_colour) * (1.0 + 0.08 * fine)
    diffuse = _mix(mortar_col, brick_col, block)

    height = block * (0.85 + 0.05 * low + 0.02 * fine) + (1 - block) * (0.1 + 0.03 * fine)
    rough = _mix(torch.tensor(mortar_roughness), _range(roughness, _unit(low + 0.3 * fine)), block)
    spec = _mix(torch.tensor(mortar_specular), _range(specular, _unit(-low)), block)
    return dict(diffuse=diffuse, height=height, roughness=rough, specular=spec, relief=relief)


def _leather(gen, h, w, *, cells: int = 24, colour=(0.36, 0.20, 0.11), crease_colour=(0.22, 0.12, 0.07),
             roughness=(0.45, 0.65), specular=(0.04, 0.06), pores: float = 0.3, relief: float = 0.004):
    """Worley grain of ``cells`` cells per tile width: raised cells, dark creases on F2 - F1 ~ 0, pores."""
    f1, f2, _ = worley(gen, h, w, cells)
    gap = f2 - f1
    crease = 1.0 - smoothstep(0.0, 0.18, gap)
    dome = 1.0 - (f1 / 0.8).clamp(0.0, 1.0) ** 2
    fine = spectral_noise(gen, h, w, beta=0.5, f_min=cells * 3.0)
    low = spectral_noise(gen, h, w, beta=2.5, f_min=1.0, f_max=cells / 2)
    pore = smoothstep(1.8, 2.6, -fine) * pores

    height = _unit((1 - crease) * (0.7 + 0.3 * dome) - 0.3 * pore + 0.03 * low)
    base = _rgb(colour) * (1.0 + 0.08 * low).unsqueeze(0)
    diffuse = _mix(base, _rgb(crease_colour), (crease + 0.5 * pore).clamp(0.0, 1.0))
    # Grain tops are burnished (smoother and shinier) than creases.
    rough = _range(roughness, (0.6 * crease + 0.4 * (1 - dome) + 0.1 * fine).clamp(0.0, 1.0))
    spec = _range(specular, (1 - crease) * dome)
    return dict(diffuse=diffuse, height=height, roughness=rough, specular=spec, relief=relief)


def _wood(gen, h, w, *, rings: int = 14, boards: int = 4, warp: float = 0.7,
          light=(0.76, 0.55, 0.34), dark=(0.50, 0.31, 0.16), roughness=(0.25, 0.35), specular=(0.04, 0.05),
          seam: float = 0.01, relief: float = 0.003):
    """``rings`` growth rings per tile height, warped by noise elongated along the grain (x), in ``boards``
    boards separated by thin seams (``seam`` in tile heights)."""
    if rings < 1 or boards < 1:
        raise UserError(f"wood needs at least one ring and one board, got rings={rings}, boards={boards}")
    x, y = _grid(h, w)
    board = (y * boards).floor()
    board_id = board.long() % boards
    per_board = torch.rand(boards, 2, generator=gen)[board_id]           # ring offset, tint
    flow = spectral_noise(gen, h, w, beta=3.0, f_min=1.0, f_max=24.0, stretch=(6.0, 1.0))
    phase = rings * y + per_board[..., 0] * rings + warp * flow
    ring = phase - phase.floor()
    # Earlywood (light) grows slowly into a narrow dark latewood band, then ends sharply.
    late = smoothstep(0.55, 0.9, ring) * (1 - smoothstep(0.93, 1.0, ring))
    grain = spectral_noise(gen, h, w, beta=1.0, f_min=4.0, stretch=(12.0, 1.0))
    tint = 1.0 + 0.12 * (per_board[..., 1] - 0.5) + 0.05 * grain
    t = (late + 0.12 * grain).clamp(0.0, 1.0)
    diffuse = _mix(_rgb(light), _rgb(dark), t) * tint

    fb = y * boards - board
    d_seam = torch.minimum(fb, 1 - fb) / boards
    groove = 1.0 - smoothstep(seam / 2, seam, d_seam.expand(h, w))
    diffuse = diffuse * (1.0 - 0.6 * groove)
    height = _unit(0.15 * late + 0.05 * grain - groove)
    rough = _range(roughness, _unit(0.6 * late + 0.4 * grain) * (1 - groove) + groove)
    spec = _range(specular, (1 - late) * (1 - groove))
    return dict(diffuse=diffuse, height=height, roughness=rough, specular=spec, relief=relief)


def _fabric(gen, h, w, *, threads: int = 32, width: float = 0.8, warp_colour=(0.16, 0.25, 0.45),
            weft_colour=(0.80, 0.78, 0.72), gap_colour=(0.05, 0.05, 0.05), roughness=(0.8, 0.9),
            specular=(0.02, 0.03), gap_opacity: float = 0.15, transmittance: float = 0.3,
            relief: float = 0.004):
    """A plain weave of ``threads`` warp (vertical) and weft (horizontal) threads per tile width, each
    ``width`` of the pitch wide; the gaps between them are partly transparent (``gap_opacity``)."""
    if threads < 2 or threads % 2:
        raise UserError(f"a plain weave tiles only with an even number of threads, got threads={threads}")
    if not 0.2 <= width <= 1.0:
        raise UserError(f"thread width must be a fraction of the pitch in [0.2, 1], got {width}")
    x, y = _grid(h, w)
    n_rows = max(2, 2 * round(threads * h / w / 2))
    u, v = x * threads, y * n_rows
    i, j = u.floor(), v.floor()
    fu, fv = u - i, v - j
    # Round thread cross-sections: 1 on the thread axis, 0 at its edge.
    prof_warp = torch.sqrt((1 - (2 * (fu - 0.5) / width) ** 2).clamp_min(0.0))
    prof_weft = torch.sqrt((1 - (2 * (fv - 0.5) / width) ** 2).clamp_min(0.0))
    # Each thread passes over, then under, the crossing threads (period two crossings).
    lift_warp = 0.5 + 0.5 * torch.cos(math.pi * (v - 0.5 - i))
    lift_weft = 0.5 - 0.5 * torch.cos(math.pi * (u - 0.5 - j))
    h_warp = torch.where(prof_warp > 0, 0.35 + 0.35 * lift_warp + 0.3 * prof_warp, torch.zeros(()))
    h_weft = torch.where(prof_weft > 0, 0.35 + 0.35 * lift_weft + 0.3 * prof_weft, torch.zeros(()))
    on_warp = h_warp >= h_weft
    fibre_warp = spectral_noise(gen, h, w, beta=0.8, f_min=threads * 1.0, stretch=(1.0, 10.0))
    fibre_weft = spectral_noise(gen, h, w, beta=0.8, f_min=threads * 1.0, stretch=(10.0, 1.0))
    fibre = torch.where(on_warp, fibre_warp, fibre_weft)
    # Thread coverage of each pixel (box-filtered edges), so gaps narrower than a pixel still let
    # light through in proportion to their area.
    cover_warp = ((width / 2 - (fu - 0.5).abs()) * (w / threads) + 0.5).clamp(0.0, 1.0)
    cover_weft = ((width / 2 - (fv - 0.5).abs()) * (h / n_rows) + 0.5).clamp(0.0, 1.0)
    cover = 1.0 - (1.0 - cover_warp) * (1.0 - cover_weft)

    thread_col = torch.where(on_warp, _rgb(warp_colour), _rgb(weft_colour)) * (1.0 + 0.1 * fibre)
    shade = 0.75 + 0.25 * torch.maximum(h_warp, h_weft)                 # ambient occlusion in the crossings
    diffuse = _mix(_rgb(gap_colour), thread_col * shade, cover)
    height = torch.maximum(h_warp, h_weft) * (1.0 + 0.03 * fibre)
    rough = _range(roughness, _unit(fibre) * cover + (1 - cover))
    spec = _range(specular, _unit(-fibre) * cover)
    opacity = gap_opacity + (1 - gap_opacity) * cover
    trans = transmittance * (0.9 + 0.1 * _unit(fibre)) * torch.ones_like(cover)
    return dict(diffuse=diffuse, height=height, roughness=rough, specular=spec, relief=relief,
                opacity=opacity, transmittance=trans)


def _stone(gen, h, w, *, colour_a=(0.55, 0.53, 0.50), colour_b=(0.35, 0.34, 0.33), speckle: float = 0.08,
           speckle_colour=(0.12, 0.11, 0.11), veins: int = 0, vein_colour=(0.35, 0.36, 0.40),
           roughness=(0.5, 0.7), specular=(0.035, 0.045), relief: float = 0.008):
    """fBm colour and relief with dark speckles covering about ``speckle`` of the area and, for
    ``veins`` > 0, that many marble veins per tile width, warped by smooth noise."""
    if not 0.0 <= speckle < 0.5:
        raise UserError(f"speckle is an area fraction in [0, 0.5), got {speckle}")
    x, _ = _grid(h, w)
    fbm = spectral_noise(gen, h, w, beta=2.6, f_min=1.0)
    mid = spectral_noise(gen, h, w, beta=1.5, f_min=6.0)
    grain = spectral_noise(gen, h, w, beta=0.3, f_min=w / 16)
    diffuse = _mix(_rgb(colour_a), _rgb(colour_b), torch.sigmoid(1.5 * fbm + 0.5 * mid))
    spots = torch.zeros(h, w)
    if speckle > 0:
        # The grain is ~N(0, 1): this threshold leaves a `speckle` fraction above it.
        t = math.sqrt(2.0) * torch.erfinv(torch.tensor(1.0 - 2.0 * speckle)).item()
        spots = smoothstep(t - 0.2, t + 0.2, grain)
        diffuse = _mix(diffuse, _rgb(speckle_colour), spots)
    vein = torch.zeros(h, w)
    if veins > 0:
        warp = spectral_noise(gen, h, w, beta=3.0, f_min=1.0, f_max=12.0)
        phase = 2 * math.pi * veins * x + 1.5 * warp
        vein = torch.exp(-((torch.sin(phase) / 0.06) ** 2)) * (0.6 + 0.4 * torch.sigmoid(2.0 * fbm))
        diffuse = _mix(diffuse, _rgb(vein_colour), vein)
    diffuse = diffuse * (1.0 + 0.04 * grain)
    height = _unit(fbm + 0.5 * mid + 0.15 * grain - 0.3 * vein)
    rough = _range(roughness, _unit(0.5 * mid + 0.5 * grain + spots))
    spec = _range(specular, _unit(-mid - spots))
    return dict(diffuse=diffuse, height=height, roughness=rough, specular=spec, relief=relief)


_FAMILY_FUNCS = {"bricks": _bricks, "leather": _leather, "wood": _wood, "fabric": _fabric, "stone": _stone}

#: The material families :func:`generate` knows.
FAMILIES: tuple[str, ...] = tuple(_FAMILY_FUNCS)


def family_parameters(family: str) -> dict[str, object]:
    """The keyword parameters of ``family`` and their defaults."""
    _check_family(family)
    sig = inspect.signature(_FAMILY_FUNCS[family])
    return {name: p.default for name, p in sig.parameters.items() if p.kind is p.KEYWORD_ONLY}


def _check_family(family: str) -> None:
    if family not in _FAMILY_FUNCS:
        raise UserError(f"unknown material family {family!r}; use one of {', '.join(FAMILIES)}")


def _check_size(size: Size) -> tuple[int, int]:
    hw = (size, size) if isinstance(size, int) else tuple(size)
    if len(hw) != 2 or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 8 for s in hw):
        raise UserError(f"size must be an integer or (height, width) of integers >= 8, got {size!r}")
    return hw  # type: ignore[return-value]


def generate(family: str, size: Size = 256, seed: int = 0, **params) -> MaterialMaps:
    """A tileable material of ``family`` (see :data:`FAMILIES`) at ``size`` = S or (H, W).

    ``params`` override the family's defaults (:func:`family_parameters`). Returns
    :class:`MaterialMaps` of batch 1 with diffuse (linear), specular (1 channel), roughness, height,
    a periodic normal (scale ``relief · W``), opacity and transmittance (1 channel each; opaque
    families have opacity 1 and transmittance 0). ``extra`` records the family, seed and parameters.
    """
    _check_family(family)
    h, w = _check_size(size)
    known = family_parameters(family)
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise UserError(f"unknown parameter(s) {', '.join(unknown)} for {family}; valid: {', '.join(known)}")
    gen = torch.Generator().manual_seed(int(seed))
    out = _FAMILY_FUNCS[family](gen, h, w, **params)
    relief = out.pop("relief")
    ones = torch.ones(h, w)
    opacity = out.pop("opacity", ones)
    trans = out.pop("transmittance", torch.zeros(h, w))
    height = out["height"].clamp(0.0, 1.0).view(1, 1, h, w)
    normal = height_to_normal(height, scale=relief * w, mode="periodic")
    config = {**known, **params}
    return MaterialMaps(
        diffuse=out["diffuse"].expand(3, h, w).clamp(0.0, 1.0).unsqueeze(0).contiguous(),
        specular=(out["specular"] * ones).clamp(0.0, 1.0).view(1, 1, h, w),
        roughness=(out["roughness"] * ones).clamp(0.0, 1.0).view(1, 1, h, w),
        height=height,
        normal=normal,
        opacity=opacity.clamp(0.0, 1.0).view(1, 1, h, w),
        transmittance=trans.clamp(0.0, 1.0).view(1, 1, h, w),
        extra={"family": family, "seed": int(seed), "normal_scale": relief * w, "params": config},
    )


#: A dozen named materials across the families: (family, parameters). Roughness spans 0.15-0.9 and
#: specular F0 0.02 (cloth, sandstone) to 0.5 (bare metal plates).
PRESETS: dict[str, tuple[str, dict]] = {
    "red_bricks": ("bricks", {}),
    "white_tiles": ("bricks", dict(rows=6, cols=6, offset=0.0, mortar=0.06, bevel=0.05,
                                   colour_a=(0.88, 0.88, 0.86), colour_b=(0.80, 0.82, 0.84),
                                   mortar_colour=(0.55, 0.53, 0.50), roughness=(0.15, 0.2),
                                   specular=(0.045, 0.05), variation=0.04, relief=0.006)),
    "metal_plates": ("bricks", dict(rows=2, cols=2, offset=0.0, mortar=0.03, bevel=0.03,
                                    colour_a=(0.12, 0.12, 0.13), colour_b=(0.10, 0.10, 0.11),
                                    mortar_colour=(0.04, 0.04, 0.04), roughness=(0.3, 0.45),
                                    specular=(0.45, 0.5), mortar_specular=0.1, mortar_roughness=0.7,
                                    variation=0.05, relief=0.004)),
    "brown_leather": ("leather", {}),
    "black_leather": ("leather", dict(cells=40, colour=(0.09, 0.085, 0.08), crease_colour=(0.04, 0.04, 0.04),
                                      roughness=(0.3, 0.45), specular=(0.05, 0.06))),
    "varnished_oak": ("wood", {}),
    "weathered_pine": ("wood", dict(rings=9, boards=3, warp=1.2, light=(0.74, 0.66, 0.52),
                                    dark=(0.52, 0.44, 0.33), roughness=(0.65, 0.8), specular=(0.025, 0.035),
                                    relief=0.005)),
    "denim": ("fabric", {}),
    "linen": ("fabric", dict(threads=24, width=0.7, warp_colour=(0.78, 0.72, 0.60),
                             weft_colour=(0.74, 0.68, 0.56), roughness=(0.82, 0.9), gap_opacity=0.1,
                             transmittance=0.4)),
    "granite": ("stone", {}),
    "polished_marble": ("stone", dict(colour_a=(0.90, 0.89, 0.87), colour_b=(0.80, 0.80, 0.79),
                                      speckle=0.0, veins=2, roughness=(0.15, 0.22),
                                      specular=(0.045, 0.05), relief=0.001)),
    "sandstone": ("stone", dict(colour_a=(0.78, 0.64, 0.45), colour_b=(0.66, 0.52, 0.36), speckle=0.02,
                                speckle_colour=(0.45, 0.35, 0.25), roughness=(0.8, 0.9),
                                specular=(0.02, 0.03), relief=0.01)),
}


def preset(name: str, size: Size = 256, seed: int = 0) -> MaterialMaps:
    """The named material of :data:`PRESETS`."""
    if name not in PRESETS:
        raise UserError(f"unknown preset material {name!r}; use one of {', '.join(PRESETS)}")
    family, params = PRESETS[name]
    maps = generate(family, size, seed, **params)
    maps.extra["preset"] = name
    return maps


def suite(n: int = 12, size: Size = 256, seed: int = 0) -> list[tuple[str, MaterialMaps]]:
    """``n`` named materials: the presets in order, seeds ``seed``, ``seed + 1``, ...; past the dozen,
    the presets repeat with new seeds and a ``#k`` suffix on the name."""
    if not isinstance(n, int) or n < 1:
        raise UserError(f"the suite needs a positive number of materials, got {n!r}")
    names = list(PRESETS)
    out = []
    for i in range(n):
        name = names[i % len(names)]
        label = name if i < len(names) else f"{name}#{i // len(names)}"
        out.append((label, preset(name, size, seed + i)))
    return out
