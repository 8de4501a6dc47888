"""Training data of the relief prior: random procedural materials and their simulated flash photos,
and the features the network reads from any flash photo (:func:`relief_input`)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F

from pathlib import Path

from matforge.materials.maps import MaterialMaps, height_to_normal, luminance, srgb_to_linear
from matforge.materials.procedural import FAMILIES, family_parameters, generate, spectral_noise, worley
from matforge.materials.texture_sets import texture_set_material, texture_set_pairs
from matforge.render.flash import PAPER, RenderSettings, light_and_view, shade, surface_points
from matforge.methods.relief.config import ReliefConfig
from matforge.simulation.photo import flash_photo, to_linear

#: Log-shading values are clipped to this range (a clipped highlight and a black crease stay finite).
LOG_RANGE = (-4.0, 3.0)


def light_channels(h: int, w: int, settings: RenderSettings, like: torch.Tensor) -> torch.Tensor:
    """The direction toward the light in the sample plane, (l_x, l_y), ``(1, 2, H, W)``: what tells the
    network where each pixel lies under the flash."""
    points = surface_points(h, w, pixel_centers=settings.pixel_centers, device=like.device, dtype=like.dtype)
    l, _, _ = light_and_view(points, settings)
    return l[:, :2]


def relief_input(linear_photo: torch.Tensor, settings: RenderSettings = PAPER) -> torch.Tensor:
    """Features ``(B, 5, H, W)`` of linear flash photos ``(B, 3, H, W)``: the log of the photo divided
    by the irradiance of a flat white sample (the flash's cosine and falloff removed) and by its
    median luminance (the exposure removed), then the light channels (:func:`light_channels`)."""
    b, _, h, w = linear_photo.shape
    points = surface_points(h, w, pixel_centers=settings.pixel_centers, device=linear_photo.device,
                            dtype=linear_photo.dtype)
    flat = torch.zeros(1, 3, h, w, device=linear_photo.device, dtype=linear_photo.dtype)
    flat[:, 2] = 1.0
    ones = torch.ones_like(flat[:, :1])
    irradiance = shade(torch.ones_like(flat), 0.0 * ones, ones, flat, points, settings)[:, :1].clamp_min(1e-6)
    q = linear_photo.clamp_min(0.0) / irradiance
    level = luminance(q).flatten(1).median(dim=1).values.clamp_min(1e-6).view(b, 1, 1, 1)
    logq = torch.log((q / level).clamp_min(1e-4)).clamp(*LOG_RANGE)
    return torch.cat([logq, light_channels(h, w, settings, linear_photo).expand(b, -1, -1, -1)], dim=1)


def _jitter(value, gen: torch.Generator, name: str):
    """A family parameter drawn around its default: colours anywhere in a plausible range, ranges and
    scalars scaled by a factor in [0.6, 1.6], counts by [0.6, 1.6] rounded."""
    def u(lo: float, hi: float) -> float:
        return lo + (hi - lo) * float(torch.rand((), generator=gen))

    if isinstance(value, tuple) and len(value) == 3:
        return tuple(min(0.95, max(0.02, v * u(0.4, 1.8))) for v in value)
    if isinstance(value, tuple) and len(value) == 2:
        f = u(0.7, 1.4)
        return tuple(min(0.95, max(0.01, v * f)) for v in value)
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, int):
        if name == "veins":
            return int(u(0, 3))
        n = max(2, round(value * u(0.6, 1.6)))
        return n + n % 2 if name in ("threads", "rows") else n   # weaves and shifted bonds tile with even counts
    if isinstance(value, float):
        if name == "relief":
            return math.exp(u(math.log(0.002), math.log(0.015)))
        if name in ("offset",):
            return value
        return min(0.45 if name in ("mortar", "bevel", "seam") else 0.95, value * u(0.6, 1.6))
    return value


def generic_material(gen: torch.Generator, size: int) -> MaterialMaps:
    """A material without a family's habits: a random relief (fBm, cells or both) and an albedo that is
    random texture plus the height with a random sign and weight (dark may be deep, high or unrelated),
    random specular and roughness. It teaches the shading cue itself, not a family's colour rules."""
    def u(lo: float, hi: float) -> float:
        return lo + (hi - lo) * float(torch.rand((), generator=gen))

    kind = int(torch.randint(0, 3, (), generator=gen))
    z = torch.zeros(size, size)
    if kind in (0, 2):
        z = z + spectral_noise(gen, size, size, beta=u(1.5, 3.5), f_min=u(1.0, 6.0))
    if kind in (1, 2):
        f1, f2, _ = worley(gen, size, size, int(u(4, 24)))
        z = z + (f2 - f1).clamp(0, 0.3 + u(0, 0.5)) * u(2.0, 4.0)
    z = (z - z.min()) / (z.max() - z.min()).clamp_min(1e-6)
    relief = math.exp(u(math.log(0.002), math.log(0.012)))
    texture = spectral_noise(gen, size, size, beta=u(0.5, 3.0), f_min=u(1.0, 8.0))
    coupling = u(-1.0, 1.0)
    shade = torch.sigmoid(u(0.3, 1.5) * (texture * u(0.0, 1.0) + coupling * 3.0 * (z - 0.5)))
    base = torch.rand(3, generator=gen) * 0.8 + 0.1
    tint = torch.rand(3, generator=gen) * 0.8 + 0.1
    srgb = base.view(3, 1, 1) * (1 - shade) + tint.view(3, 1, 1) * shade
    rough = torch.full((1, 1, size, size), u(0.15, 0.9))
    spec = torch.full((1, 1, size, size), math.exp(u(math.log(0.02), math.log(0.5))))
    height = z.view(1, 1, size, size)
    return MaterialMaps(diffuse=srgb_to_linear(srgb).unsqueeze(0).clamp(0, 1), specular=spec, roughness=rough,
                        height=height, normal=height_to_normal(height, scale=relief * size, mode="periodic"),
                        extra={"family": "generic", "relief": relief})


def random_material(index: int, size: int, seed: int, generic_share: float = 0.0) -> MaterialMaps:
    """Material ``index`` of a training set: the families in turn, parameters drawn around their defaults;
    a ``generic_share`` of them are :func:`generic_material` instead."""
    gen = torch.Generator().manual_seed(seed * 7919 + index)
    # (no draw without a generic share, so family-only sets do not depend on this option)
    if generic_share > 0 and float(torch.rand((), generator=gen)) < generic_share:
        return generic_material(gen, size)
    family = FAMILIES[index % len(FAMILIES)]
    params = {k: _jitter(v, gen, k) for k, v in family_parameters(family).items()}
    maps = generate(family, size, seed + index, **params)
    # training photos are of opaque materials (the flash's reflection, not what lies behind)
    return dataclasses.replace(maps, opacity=None, transmittance=None)


def render_example(maps: MaterialMaps, index: int, cfg: ReliefConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """One training pair: features ``(5, S, S)`` of a simulated 8-bit sRGB flash photo and the true normal
    ``(3, S, S)``; a ``cfg.flat_share`` of them of the material with a flat normal map."""
    if cfg.flat_share > 0:
        # (drawn apart from the photo's own draws, so that the other photos are those of a set without flat ones)
        pick = torch.Generator().manual_seed(cfg.seed * 15_485_863 + index)
        if float(torch.rand((), generator=pick)) < cfg.flat_share:
            flat = torch.zeros_like(maps.normal)
            flat[:, 2] = 1.0
            height = None if maps.height is None else torch.zeros_like(maps.height)
            maps = dataclasses.replace(maps, normal=flat, height=height)
    gen = torch.Generator().manual_seed(cfg.seed * 104_729 + index)
    fov = cfg.fov_deg[0] + (cfg.fov_deg[1] - cfg.fov_deg[0]) * float(torch.rand((), generator=gen))
    noise = cfg.noise_std[0] + (cfg.noise_std[1] - cfg.noise_std[0]) * float(torch.rand((), generator=gen))
    settings = dataclasses.replace(PAPER, fov_deg=fov)
    encoded, _ = flash_photo(maps, settings, noise_std=noise, seed=cfg.seed + index, bits=8, curve="srgb")
    return relief_input(to_linear(encoded, "srgb"), settings)[0], maps.normal[0]


#: Each texture-set material is rendered this many times (other photo noise, field of view, specular).
TEXTURE_REPEATS = 2


def build_dataset(cfg: ReliefConfig, progress=None, textures: str | Path | Sequence[str | Path] | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """All training pairs, stacked: features ``(N, 5, S, S)`` and normals ``(N, 3, S, S)``: ``cfg.materials``
    procedural materials, then, with ``textures`` (a folder of texture sets, or several, :func:`texture_set_pairs`),
    each of its materials :data:`TEXTURE_REPEATS` times."""
    xs, ns = [], []
    for i in range(cfg.materials):
        x, n = render_example(random_material(i, cfg.size, cfg.seed, cfg.generic_share), i, cfg)
        xs.append(x)
        ns.append(n)
        if progress is not None:
            progress(i + 1, cfg.materials)
    if textures is not None:
        gen = torch.Generator().manual_seed(cfg.seed + 5)
        mats = [m for m in (texture_set_material(c, n, cfg.size, gen) for c, n in texture_set_pairs(textures))
                if m is not None]
        for rep in range(TEXTURE_REPEATS):
            for i, m in enumerate(mats):
                x, n = render_example(m, 50_000 + 100_000 * rep + i, cfg)
                xs.append(x)
                ns.append(n)
    return torch.stack(xs), torch.stack(ns)


def sample_batch(features: torch.Tensor, normals: torch.Tensor, cfg: ReliefConfig, step: int
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """The crops of one step, drawn from (seed, step) alone (so a resumed run draws the same), with
    random mirror images: mirroring x negates l_x and n_x, mirroring y negates l_y and n_y."""
    gen = torch.Generator().manual_seed(cfg.seed * 31 + step)
    idx = torch.randint(0, features.shape[0], (cfg.batch,), generator=gen)
    s, c = features.shape[-1], cfg.crop
    xs, ns = [], []
    for i in idx.tolist():
        y0, x0 = (int(v) for v in torch.randint(0, s - c + 1, (2,), generator=gen))
        x = features[i, :, y0:y0 + c, x0:x0 + c].clone()
        n = normals[i, :, y0:y0 + c, x0:x0 + c].clone()
        flip = torch.rand(2, generator=gen) < 0.5
        if flip[0]:
            x, n = x.flip(-1), n.flip(-1)
            x[3], n[0] = -x[3], -n[0]
        if flip[1]:
            x, n = x.flip(-2), n.flip(-2)
            x[4], n[1] = -x[4], -n[1]
        xs.append(x)
        ns.append(n)
    return torch.stack(xs), torch.stack(ns)


def downsample_features(x: torch.Tensor, factor: int) -> torch.Tensor:
    """Features of a photo ``factor`` times smaller (area means)."""
    return F.avg_pool2d(x, factor) if factor > 1 else x
