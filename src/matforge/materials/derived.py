"""Maps derived from the captured ones for engines: metal/rough base colour and metallic, ambient occlusion,
curvature.

matforge captures the specular workflow (diffuse albedo ρd, specular albedo F0, roughness, normal,
height). Game engines want the metal/rough workflow and an occlusion map; these pure functions make
them. Every convention stays in :mod:`matforge.materials.maps`; this module only converts.

Metal/rough rule
----------------
In the metal/rough model a texel with base colour B and metallic m reflects diffusely (1 − m)·B and
has F0 = 0.04·(1 − m) + m·B (0.04 = :data:`DIELECTRIC_F0`, the value every engine uses). Matching a
captured (ρd, F0) texel:

1. m solves the luminance equations exactly, 0.04·m² + (d + s − 0.08)·m + (0.04 − s) = 0 with
   d = lum(ρd), s = lum(F0) (the positive root; m = 0 when s ≤ 0.04).
2. Captures of dielectrics carry F0 anywhere in 0.02–0.08 (water to glass and gems), which step 1 would
   call slightly metallic. Real materials are either dielectric or metal (F0 ≥ 0.5), so m is faded
   in by a smoothstep between :data:`DIELECTRIC_F0_MAX` and :data:`METAL_F0_MIN`: a dielectric capture
   exports metallic 0 everywhere, with B = ρd exactly.
3. B per colour channel is the least-squares solution of both lobes, (1 − m)·B ≈ ρd and
   0.04·(1 − m) + m·B ≈ F0: B = ((1 − m)·ρd + m·(F0 − 0.04·(1 − m))) / ((1 − m)² + m²), which is ρd at
   m = 0 and F0 at m = 1.

What it loses: a dielectric's F0 other than 0.04 (kept exactly by glTF's KHR_materials_specular, see
:func:`dielectric_specular`, and by the PNG set's ``specular.png``, but not by engines that read only
metal/rough), and the independent colour of diffuse and specular lobes of partly metallic texels.

Ambient occlusion
-----------------
Horizon-based: from every texel, :data:`AO_DIRECTIONS` azimuths are marched outwards over the height
field (distances growing geometrically up to ``radius`` texels) and the highest horizon angle θ in each
is kept. With cosine-weighted visibility of the sky above the horizon, an azimuth's open fraction is
1 − sin²θ = 1 / (1 + tan²θ); AO is its mean over the azimuths (1 on a flat plane). The height is put in
texel units by the scale that best relates it to the normal map (:func:`height_texel_scale`), so AO and
normals describe the same relief.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from matforge.materials.maps import PAPER_HEIGHT_SCALE, MaterialMaps, luminance, smoothstep

#: The F0 that metal/rough engines give every non-metal (glTF, Unreal, Unity, Godot, Blender).
DIELECTRIC_F0 = 0.04

#: Below this F0 luminance a texel is a dielectric (metallic 0).
DIELECTRIC_F0_MAX = 0.08

#: From this F0 luminance on, a texel takes the metallic value of the exact solution.
METAL_F0_MIN = 0.3

#: Horizon directions of the ambient occlusion.
AO_DIRECTIONS = 16


def metallic_from_specular(diffuse: torch.Tensor, specular: torch.Tensor) -> torch.Tensor:
    """Metallic ``(B, 1, H, W)`` from linear diffuse albedo and F0 (1 or 3 channels); see the module docstring."""
    d = luminance(diffuse)
    s = luminance(specular.expand_as(diffuse)) if specular.shape[1] == 1 else luminance(specular)
    a = DIELECTRIC_F0
    b = d + s - 2.0 * a
    c = a - s
    root = (-b + torch.sqrt((b * b - 4.0 * a * c).clamp_min(0.0))) / (2.0 * a)
    exact = torch.where(s > a, root, torch.zeros_like(root)).clamp(0.0, 1.0)
    return exact * smoothstep(DIELECTRIC_F0_MAX, METAL_F0_MIN, s)


def base_color(diffuse: torch.Tensor, specular: torch.Tensor, metallic: torch.Tensor) -> torch.Tensor:
    """Metal/rough base colour ``(B, 3, H, W)``, the per-channel least-squares B of the module docstring."""
    spec = specular.expand_as(diffuse)
    m = metallic
    num = (1.0 - m) * diffuse + m * (spec - DIELECTRIC_F0 * (1.0 - m))
    return (num / ((1.0 - m) ** 2 + m * m)).clamp(0.0, 1.0)


def metal_rough(maps: MaterialMaps) -> tuple[torch.Tensor, torch.Tensor]:
    """``(base colour, metallic)`` of a material, both linear; see the module docstring."""
    m = metallic_from_specular(maps.diffuse, maps.specular)
    return base_color(maps.diffuse, maps.specular, m), m


def dielectric_specular(maps: MaterialMaps, base: torch.Tensor, metallic: torch.Tensor,
                        dielectric_f0_scale: float) -> torch.Tensor:
    """The specular colour that, on top of a metal/rough (B, m), gives back the captured F0.

    A glTF client that reads KHR_materials_specular computes F0 = m·B + (1 − m)·k·S, with
    k = ``dielectric_f0_scale`` (((ior − 1) / (ior + 1))², 0.996 at ior 1000). Solving for S, clipped to
    [0, 1] (where m = 1, S is irrelevant and set to F0).
    """
    spec = maps.specular_rgb()
    s = (spec - metallic * base) / ((1.0 - metallic) * dielectric_f0_scale).clamp_min(1e-6)
    return torch.where(metallic >= 1.0, spec, s).clamp(0.0, 1.0)


def specular_from_metal_rough(base: torch.Tensor, metallic: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(diffuse, F0)`` that a metal/rough engine renders from ``(base, metallic)``."""
    return (1.0 - metallic) * base, DIELECTRIC_F0 * (1.0 - metallic) + metallic * base


def height_texel_scale(height: torch.Tensor, normal: torch.Tensor) -> float:
    """The factor k that makes ``k · height`` a height in texels consistent with the normals.

    Least squares between the normal's slopes (∂h/∂x = −n_x / n_z, ∂h/∂y = −n_y / n_z, y up) and the height's
    central differences. Falls back to :data:`matforge.materials.maps.PAPER_HEIGHT_SCALE` (the slope of
    the paper's height-to-normal) when the two do not correlate positively.
    """
    h = height[:, :1].double()
    nz = normal[:, 2:3].double().clamp_min(1e-3)
    slope_x = -normal[:, 0:1].double() / nz
    slope_y = -normal[:, 1:2].double() / nz
    gx = 0.5 * (h[..., :, 2:] - h[..., :, :-2])  # ∂h/∂x, x = image right
    gy = -0.5 * (h[..., 2:, :] - h[..., :-2, :])  # ∂h/∂y, y = image up
    num = (slope_x[..., :, 1:-1] * gx).sum() + (slope_y[..., 1:-1, :] * gy).sum()
    den = (gx * gx).sum() + (gy * gy).sum()
    k = float(num / den) if float(den) > 0 else 0.0
    return k if k > 0 and math.isfinite(k) else PAPER_HEIGHT_SCALE


def ambient_occlusion(height: torch.Tensor, texel_scale: float, *, radius: int | None = None,
                      directions: int = AO_DIRECTIONS, periodic: bool = False) -> torch.Tensor:
    """Horizon-based ambient occlusion ``(B, 1, H, W)`` in [0, 1] from a height map in [0, 1].

    Args:
        height: ``(B, 1, H, W)``.
        texel_scale: height units to texels (see :func:`height_texel_scale`).
        radius: how far to look for the horizon, in texels (default: 1/16 of the short side, at least 4).
        directions: azimuths averaged.
        periodic: the maps wrap (tileable), so the horizon search wraps too; otherwise edges repeat.
    """
    _, _, h, w = height.shape
    radius = max(4, min(h, w) // 16) if radius is None else max(1, int(radius))
    z = height[:, :1].float() * float(texel_scale)
    pad = radius + 1
    padded = F.pad(z, (pad, pad, pad, pad), mode="circular" if periodic else "replicate")

    def at(ox: float, oy: float) -> torch.Tensor:
        """The height at offset (ox, oy) texels from every texel, bilinear (y down the rows)."""
        x0, y0 = math.floor(ox), math.floor(oy)
        fx, fy = ox - x0, oy - y0
        out = 0.0
        for dy, wy in ((0, 1.0 - fy), (1, fy)):
            for dx, wx in ((0, 1.0 - fx), (1, fx)):
                if wx * wy > 0.0:
                    r, c = pad + y0 + dy, pad + x0 + dx
                    out = out + (wx * wy) * padded[..., r:r + h, c:c + w]
        return out

    # Marching distances 1 .. radius, about two per octave.
    distances = sorted({radius * 2.0 ** (-i / 2.0) for i in range(int(2 * math.log2(radius)) + 1)})
    open_sky = torch.zeros_like(z)
    for k in range(directions):
        phi = 2.0 * math.pi * (k + 0.5) / directions
        tan_max = torch.zeros_like(z)
        for dist in distances:
            shifted = at(dist * math.cos(phi), dist * math.sin(phi))
            tan_max = torch.maximum(tan_max, (shifted - z) / dist)
        open_sky += 1.0 / (1.0 + tan_max * tan_max)
    return open_sky / directions


def material_ambient_occlusion(maps: MaterialMaps, *, periodic: bool = False) -> torch.Tensor:
    """Ambient occlusion of a material from its height (all ones when it has none)."""
    if maps.height is None:
        return torch.ones_like(maps.roughness)
    return ambient_occlusion(maps.height, height_texel_scale(maps.height, maps.normal), periodic=periodic)


def curvature(normal: torch.Tensor, *, periodic: bool = False) -> torch.Tensor:
    """Curvature map ``(B, 1, H, W)`` in [0, 1] from normals: 0.5 flat, above convex (ridges, edges), below concave.

    The divergence of the normal's tangent part (∂n_x/∂x + ∂n_y/∂y, y up, central differences) is twice
    the mean curvature in 1/texel; it is shown as 0.5 + 0.5·tanh(k / k99), k99 the 99th percentile of
    |k| in the map, so that each map's strongest edges approach 0 and 1 whatever its relief.
    """
    n = normal.float()
    if periodic:
        nx_r, nx_l = torch.roll(n[:, 0:1], -1, -1), torch.roll(n[:, 0:1], 1, -1)
        ny_d, ny_u = torch.roll(n[:, 1:2], -1, -2), torch.roll(n[:, 1:2], 1, -2)
    else:
        px = F.pad(n[:, 0:1], (1, 1, 0, 0), mode="replicate")
        py = F.pad(n[:, 1:2], (0, 0, 1, 1), mode="replicate")
        nx_r, nx_l = px[..., :, 2:], px[..., :, :-2]
        ny_d, ny_u = py[..., 2:, :], py[..., :-2, :]
    k = 0.5 * (nx_r - nx_l) - 0.5 * (ny_d - ny_u)  # rows run down, y runs up
    flat = k.flatten(1).abs()
    scale = torch.quantile(flat[:, :: max(1, flat.shape[1] // 1_000_000)], 0.99, dim=1).clamp_min(1e-4)
    return 0.5 + 0.5 * torch.tanh(k / scale.view(-1, 1, 1, 1))


@dataclass(frozen=True)
class EngineMaps:
    """The derived maps every engine export uses, computed once per material: linear ``(1, C, H, W)``."""

    base_color: torch.Tensor
    metallic: torch.Tensor
    ao: torch.Tensor
    curvature: torch.Tensor


def engine_maps(maps: MaterialMaps, *, periodic: bool = False) -> EngineMaps:
    """Base colour, metallic, ambient occlusion and curvature of a material (see the module docstring)."""
    base, metallic = metal_rough(maps)
    return EngineMaps(base, metallic, material_ambient_occlusion(maps, periodic=periodic),
                      curvature(maps.normal, periodic=periodic))
