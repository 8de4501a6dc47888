"""The thin-layer BSDF of the flatbed-scanner paper (flatbed 2025) and its scanner renders.

    f(A, N, S, R, O, T) = O · (A/π + s(N, S, R)) + T · A

where s is the GGX specular lobe of :mod:`matforge.render.brdf`. Light from the front (the scanner
lamp) sees the reflection O · (A/π + s); light from behind (a back-lit capture) sees the transmitted
part O · T · A · |n·l| (the layer's share, so energy is conserved) plus the holes, (1 − O), that pass the light straight through. As in the source,
the transmitted term carries no 1/π (it is a fraction of the incident light, not a radiance lobe).

Convention: see :mod:`matforge.render.flash` (x right, y up, z toward the camera, sample units).
"""

from __future__ import annotations

import torch

from matforge.materials.maps import MaterialMaps, normalize
from matforge.render.brdf import cook_torrance
from matforge.render.flash import SCANNER, RenderSettings, shade, surface_points


def thin_layer_reflection(maps: MaterialMaps, settings: RenderSettings = SCANNER) -> torch.Tensor:
    """Front-lit render, O · (A/π + s) · π · E · (n·l); linear ``(B, 3, H, W)``."""
    b, h, w = maps.shape
    points = surface_points(h, w, pixel_centers=settings.pixel_centers, device=maps.diffuse.device,
                            dtype=maps.diffuse.dtype)
    img = shade(maps.diffuse, maps.specular, maps.roughness, maps.normal, points, settings)
    opacity = maps.opacity if maps.opacity is not None else torch.ones_like(maps.roughness)
    return img * opacity


def thin_layer_transmission(maps: MaterialMaps, settings: RenderSettings = SCANNER,
                            back_direction: tuple[float, float, float] = (0.0, 0.0, -1.0)) -> torch.Tensor:
    """Back-lit render, E · (O · T · A · |n·l_back| + (1 − O)); linear ``(B, 3, H, W)``.

    The transmitted part is gated by the opacity so that a hole (O = 0) passes exactly E and no
    pixel transmits more than the light it receives.

    ``back_direction`` points from the sample toward the back light (z < 0: behind the sample).
    """
    if maps.transmittance is None:
        raise ValueError("a back-lit render needs a transmittance map")
    opacity = maps.opacity if maps.opacity is not None else torch.ones_like(maps.roughness)
    lb = normalize(torch.tensor(back_direction, dtype=maps.diffuse.dtype, device=maps.diffuse.device).view(1, 3, 1, 1))
    cos = (maps.normal * lb).sum(dim=1, keepdim=True).abs()
    e = settings.intensity * (2.0 ** settings.exposure)
    return e * (opacity * maps.transmittance * maps.diffuse * cos + (1.0 - opacity))


def thin_layer_bsdf_value(maps: MaterialMaps, l: torch.Tensor, v: torch.Tensor,
                          settings: RenderSettings = SCANNER) -> torch.Tensor:
    """f = O · (A/π + s) + T · A for given unit directions ``l``, ``v`` ``(B, 3, H, W)``."""
    diff, spec = cook_torrance(maps.diffuse, maps.specular, maps.roughness, maps.normal, l, v,
                               distribution=settings.distribution, visibility=settings.visibility,
                               fresnel=settings.fresnel, diffuse_model="lambert")
    opacity = maps.opacity if maps.opacity is not None else torch.ones_like(maps.roughness)
    trans = maps.transmittance if maps.transmittance is not None else torch.zeros_like(maps.roughness)
    return opacity * (diff + spec) + trans * maps.diffuse

