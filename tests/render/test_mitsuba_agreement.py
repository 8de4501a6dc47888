"""matforge's flash renderer agrees with Mitsuba 3 on random normal-mapped SVBRDFs.

Both renderers see the same block-constant random maps (8x8-texel blocks, so a pixel never straddles
two texels) under a point light, co-located with the camera or placed away from it. Mitsuba renders a
``rectangle`` carrying ``normalmap(diffuse)`` and ``normalmap(roughconductor)`` separately (summed
here) through a perspective camera with a box pixel filter. The axis, UV, tangent-frame and intensity
mappings between the two are derived in docs/renderer.md; the helpers below implement exactly those.

Relative error is ``|ours - mitsuba| / max(mitsuba, 1e-3 · mean(mitsuba))`` averaged over pixels and
channels (the floor keeps the unlit pixels behind the terminator, zero in both, out of the ratio).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from matforge.materials.maps import MaterialMaps, encode_normal, opengl_to_directx
from matforge.render.flash import RenderSettings, light_and_view, render, surface_points

mi = pytest.importorskip("mitsuba")

#: The exact-Smith configuration that Mitsuba's ``roughconductor`` + ``diffuse`` implement (= PHYSICAL).
EXACT = RenderSettings(distribution="ggx", visibility="smith_exact", fresnel="schlick", diffuse_model="lambert",
                       falloff="inverse_square", pixel_centers=True)

SPP = 64  # stratified 8x8 per pixel; a point light is a delta, so sub-pixel position is the only noise
SUPERSAMPLE = 4  # matforge sub-pixel centres per pixel side, to reproduce the box filter


@pytest.fixture(scope="module", autouse=True)
def scalar_rgb():
    mi.set_variant("scalar_rgb")


def block_maps(seed: int, height: int, width: int, roughness: tuple[float, float], tilt_deg: float,
               specular_channels: int = 1, block: int = 8) -> MaterialMaps:
    """Random float64 maps, constant over ``block`` x ``block`` texels; normals tilted up to ``tilt_deg``."""
    g = torch.Generator().manual_seed(seed)
    bh, bw = height // block, width // block

    def rand(c: int, lo: float, hi: float) -> torch.Tensor:
        t = lo + (hi - lo) * torch.rand(1, c, bh, bw, generator=g, dtype=torch.float64)
        return t.repeat_interleave(block, -2).repeat_interleave(block, -1)

    theta = torch.deg2rad(rand(1, 0.0, tilt_deg))
    phi = rand(1, 0.0, 2.0 * math.pi)
    normal = torch.cat([theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()], dim=1)
    return MaterialMaps(diffuse=rand(3, 0.05, 0.95), specular=rand(specular_channels, 0.02, 1.0),
                        roughness=rand(1, *roughness), normal=normal)


def bitmap(t: torch.Tensor) -> dict:
    """A ``(1, C, H, W)`` map as a raw, nearest-filtered Mitsuba bitmap.

    Mitsuba puts bitmap row 0 at v = 0, the rectangle's bottom edge (y = -H/W); matforge's row 0 is the
    top, so rows are flipped. Channels are untouched: Mitsuba's tangent frame is (+x, +y, +z).
    """
    a = t[0].permute(1, 2, 0).flip(0).to(torch.float32).numpy()
    return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(a)), "raw": True, "filter_type": "nearest"}


def mitsuba_render(maps: MaterialMaps, settings: RenderSettings, light: tuple[float, float, float],
                   normal: torch.Tensor | None = None) -> torch.Tensor:
    """Mitsuba's render of ``maps`` with ``settings``' camera and a point light at ``light``, ``(1, 3, H, W)``."""
    _, h, w = maps.shape
    d_cam = settings.camera_distance
    # matforge's pixel is I·π·f·cos·(d_ref/d)², Mitsuba's f·cos·I_m/d²; d_ref is the light's height.
    intensity = math.pi * settings.intensity * light[2] ** 2
    normalmap = bitmap(encode_normal(maps.normal if normal is None else normal))
    lobes = (
        {"type": "diffuse", "reflectance": bitmap(maps.diffuse)},
        # material 'none' is eta = 0, k = 1 (index i): |r_s| = |r_p| = 1, so F = specular_reflectance.
        {"type": "roughconductor", "distribution": "ggx", "material": "none",
         "specular_reflectance": bitmap(maps.specular), "alpha": bitmap(maps.roughness ** 2)},
    )
    image = 0.0
    for lobe in lobes:
        scene = mi.load_dict({
            "type": "scene",
            "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
            "sensor": {
                "type": "perspective", "fov": settings.fov_deg, "fov_axis": "x",
                "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, d_cam], target=[0, 0, 0], up=[0, 1, 0]),
                "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"},
                         "pixel_format": "rgb"},
                "sampler": {"type": "stratified", "sample_count": SPP},
            },
            "sample": {
                "type": "rectangle", "to_world": mi.ScalarTransform4f().scale([1.0, h / w, 1.0]),
                # Mitsuba >= 3.7.1 softens the shading-normal terminator (Conty Estevez 2019) and flips
                # back-facing normals by default; neither is part of the analytic model being compared.
                "bsdf": {"type": "normalmap", "normalmap": normalmap, "nested": lobe,
                         "use_shadowing_function": False, "flip_invalid_normals": False},
            },
            "light": {"type": "point", "position": list(light), "intensity": {"type": "rgb", "value": [intensity] * 3}},
        })
        image = image + np.array(mi.render(scene, seed=0), dtype=np.float64)
    return torch.from_numpy(image).permute(2, 0, 1).unsqueeze(0)


def matforge_render(maps: MaterialMaps, settings: RenderSettings, supersample: int = 1,
                    fresnel_is_f0: bool = False) -> torch.Tensor:
    """matforge's render, optionally box-filtered over ``supersample``² sub-pixel centres.

    ``fresnel_is_f0`` gives the reflectance Mitsuba's conductor has, F = F0 at every angle. The render
    is D + F·S with S the specular lobe for F = 1; Schlick's F is exactly 1 when F0 = 1, so
    D + F0·S = render(F0 = 1) − (1 − F0) · render(ρd = 0, F0 = 1).
    """
    _, h, w = maps.shape
    k = supersample
    fine = maps.map(lambda t: t.repeat_interleave(k, -2).repeat_interleave(k, -1))
    # k = 1 keeps render()'s own pixel grid (settings.pixel_centers); sub-pixels are sampled at centres.
    points = surface_points(h * k, w * k, pixel_centers=True, dtype=fine.diffuse.dtype) if k > 1 else None
    if fresnel_is_f0:
        ones = torch.ones_like(fine.specular)
        white = render(MaterialMaps(diffuse=fine.diffuse, specular=ones, roughness=fine.roughness,
                                    normal=fine.normal), settings, points=points)
        lobe = render(MaterialMaps(diffuse=torch.zeros_like(fine.diffuse), specular=ones,
                                   roughness=fine.roughness, normal=fine.normal), settings, points=points)
        image = white - (1.0 - fine.specular) * lobe
    else:
        image = render(fine, settings, points=points)
    return F.avg_pool2d(image, k) if k > 1 else image


def mean_relative_error(ours: torch.Tensor, ref: torch.Tensor) -> float:
    return float(((ours - ref).abs() / ref.clamp_min(1e-3 * float(ref.mean()))).mean())


def check_view_above_shading_plane(maps: MaterialMaps, settings: RenderSettings) -> None:
    """Mitsuba's BSDFs are zero when the viewer is below the shading normal's plane; matforge's are not."""
    _, h, w = maps.shape
    _, v, _ = light_and_view(surface_points(h, w, dtype=torch.float64), settings)
    assert float((maps.normal * v).sum(dim=1).min()) > 0.05, "test maps must face the camera everywhere"


CASES = {
    # id: (fov, light position or None for co-located, roughness range, max tilt, F0 channels, H, W)
    "colocated-fov66-rough0.1": (66.0, None, (0.1, 0.1), 45.0, 1, 64, 64),
    "colocated-fov66-rough0.9": (66.0, None, (0.9, 0.9), 45.0, 1, 64, 64),
    "colocated-fov45-mixed-rgbF0": (45.0, None, (0.1, 0.9), 50.0, 3, 64, 64),
    "colocated-fov80-rough0.1": (80.0, None, (0.1, 0.1), 35.0, 1, 64, 64),
    "colocated-fov66-wide-image": (66.0, None, (0.1, 0.9), 45.0, 1, 48, 64),
    "point-right-below-fov66-rough0.1": (66.0, (0.8, -0.5, 1.2), (0.1, 0.1), 45.0, 1, 64, 64),
    "point-far-left-fov45-rough0.9": (45.0, (-1.5, 1.0, 2.0), (0.9, 0.9), 45.0, 3, 64, 64),
    "point-low-top-fov80-mixed": (80.0, (0.3, 0.9, 0.7), (0.1, 0.9), 35.0, 1, 64, 64),
    "point-grazing-fov45-mixed": (45.0, (2.5, 0.3, 0.5), (0.1, 0.9), 45.0, 1, 64, 64),
}


def case(name: str) -> tuple[MaterialMaps, RenderSettings, tuple[float, float, float]]:
    fov, light, rough, tilt, f0_channels, h, w = CASES[name]
    maps = block_maps(sorted(CASES).index(name), h, w, rough, tilt, f0_channels)
    if light is None:
        settings = EXACT.replace(fov_deg=fov)
        light = (0.0, 0.0, settings.camera_distance)
    else:
        settings = EXACT.replace(fov_deg=fov, light="point", light_position=light)
    check_view_above_shading_plane(maps, settings)
    return maps, settings, light


@pytest.mark.parametrize("name", list(CASES))
def test_agrees_with_mitsuba(name):
    """Mean relative error < 2 % at pixel centres, and < 0.2 % once matforge box-filters like Mitsuba.

    Co-located cases go through :func:`render` as is: v = l, so v·h = 1 and Schlick's F equals F0
    exactly. Off-axis cases compare with F = F0 (Mitsuba's ``material='none'`` conductor).
    """
    maps, settings, light = case(name)
    ref = mitsuba_render(maps, settings, light)
    off_axis = settings.light == "point"
    centre = mean_relative_error(matforge_render(maps, settings, fresnel_is_f0=off_axis), ref)
    filtered = mean_relative_error(matforge_render(maps, settings, SUPERSAMPLE, fresnel_is_f0=off_axis), ref)
    assert centre < 0.02, f"pixel-centre render: mean relative error {centre:.4%}"
    assert filtered < 0.002, f"box-filtered render: mean relative error {filtered:.4%}"


def test_comparison_detects_a_flipped_green_channel():
    """The same comparison fails (> 2 %) when Mitsuba gets the DirectX (y-down) normal map."""
    maps, settings, light = case("colocated-fov66-rough0.9")
    ref = mitsuba_render(maps, settings, light, normal=opengl_to_directx(maps.normal))
    assert mean_relative_error(matforge_render(maps, settings), ref) > 0.02


def test_comparison_detects_corner_sampled_pixels():
    """Sampling pixels at their top-left corners (the EGSR 2020 code) is visibly off Mitsuba's pixel grid."""
    maps, settings, light = case("point-right-below-fov66-rough0.1")
    ref = mitsuba_render(maps, settings, light)
    corner = matforge_render(maps, settings.replace(pixel_centers=False), fresnel_is_f0=True)
    centre = matforge_render(maps, settings, fresnel_is_f0=True)
    assert mean_relative_error(corner, ref) > 5 * mean_relative_error(centre, ref)
