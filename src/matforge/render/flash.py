"""Rendering a flat material sample under a flash, a point light, a scanner lamp or a back light.

Convention
----------
World frame = the sample's tangent frame: x = image right, y = image up, z = out of the surface
toward the camera. Lengths are in *sample units*: the image is 2 units wide (x in [-1, 1]), the
origin is the image centre, and a pixel is 2 / W units (so the height spans 2 H / W units).

A perspective camera with horizontal field of view ``fov_deg`` sits at (0, 0, 1 / tan(fov/2)) looking
straight down; ``fov_deg=None`` is an orthographic camera (a flatbed scanner), v = (0, 0, 1).
With a light of intensity I the pixel value is

    pixel = 2^exposure · I · π · f(l, v) · (n·l) · falloff

so a white Lambertian plane lit head-on gives I at the centre (``falloff`` is 1 there). The EGSR 2020
code's configuration (66° FOV, co-located flash, no falloff, π·f·(n·l)) is :data:`PAPER`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch

from matforge.materials.maps import MaterialMaps, normalize
from matforge.render.brdf import cook_torrance


@dataclass(frozen=True)
class RenderSettings:
    """Camera, light and BRDF options of :func:`render`.

    Attributes:
        fov_deg: horizontal field of view of the perspective camera; ``None`` = orthographic.
        light: ``"colocated"`` (flash at the camera), ``"point"`` (at ``light_position``) or
            ``"directional"`` (from ``light_direction``, toward the light).
        light_position: point-light position in sample units (see the module docstring).
        light_direction: direction toward a directional light (normalised internally).
        falloff: ``"none"`` (the paper's code), ``"inverse_square"`` ((d_ref / d)², d_ref = the light's
            height above the sample, so 1 below the light) or ``"cone"`` (inverse square times
            cos^cone_exponent of the angle from the flash axis).
        intensity: light intensity (radiance of a head-on white Lambertian plane).
        exposure: camera exposure in stops.
        distribution, visibility, fresnel, diffuse_model: see :func:`matforge.render.brdf.cook_torrance`.
        pixel_centers: sample pixels at their centres (True) or at their top-left corners, as the
            EGSR 2020 code does (False).
    """

    fov_deg: float | None = 66.0
    light: str = "colocated"
    light_position: tuple[float, float, float] = (0.0, 0.0, 1.5)
    light_direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    falloff: str = "none"
    cone_exponent: float = 4.0
    intensity: float = 1.0
    exposure: float = 0.0
    distribution: str = "paper"
    visibility: str = "smith_schlick"
    fresnel: str = "schlick_sg"
    diffuse_model: str = "lambert"
    pixel_centers: bool = False

    def __post_init__(self) -> None:
        if self.fov_deg is not None and not (0.0 < self.fov_deg < 179.0):
            raise ValueError(f"fov_deg must be in (0, 179) or None for orthographic, got {self.fov_deg}")
        if self.light not in ("colocated", "point", "directional"):
            raise ValueError(f"light must be colocated, point or directional, got {self.light!r}")
        if self.falloff not in ("none", "inverse_square", "cone"):
            raise ValueError(f"falloff must be none, inverse_square or cone, got {self.falloff!r}")

    def replace(self, **changes) -> "RenderSettings":
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, d: dict) -> "RenderSettings":
        """The settings :meth:`to_dict` wrote (JSON lists back to tuples); ``ValueError`` for bad values."""
        d = dict(d)
        for k in ("light_position", "light_direction"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def camera_distance(self) -> float:
        """Height of the camera above the sample centre (sample units); inf when orthographic."""
        if self.fov_deg is None:
            return math.inf
        return 1.0 / math.tan(math.radians(self.fov_deg) / 2.0)


#: The EGSR 2020 code's renderer: 66° FOV, co-located flash, no falloff, GGX(+1e-4), Smith–Schlick,
#: spherical-Gaussian Fresnel, ρd/π, corner-sampled pixels.
PAPER = RenderSettings()

#: A physically based flash: exact Smith, (1 − v·h)^5 Fresnel, inverse-square falloff.
PHYSICAL = RenderSettings(distribution="ggx", visibility="smith_exact", fresnel="schlick",
                          falloff="inverse_square", pixel_centers=True)

#: A flatbed scanner: orthographic view, a directional lamp at 55° elevation along the scan axis.
SCANNER = RenderSettings(fov_deg=None, light="directional",
                         light_direction=(0.0, math.cos(math.radians(55.0)), math.sin(math.radians(55.0))),
                         distribution="ggx", visibility="smith_exact", fresnel="schlick", pixel_centers=True)

PRESETS = {"paper": PAPER, "physical": PHYSICAL, "scanner": SCANNER}


def surface_points(height: int, width: int, *, pixel_centers: bool = True,
                   device=None, dtype=torch.float32) -> torch.Tensor:
    """Positions of the pixels on the sample plane, ``(1, 3, H, W)`` in sample units (z = 0)."""
    off = 0.5 if pixel_centers else 0.0
    cols = torch.arange(width, device=device, dtype=dtype) + off
    rows = torch.arange(height, device=device, dtype=dtype) + off
    x = (2.0 * cols - width) / width
    y = (height - 2.0 * rows) / width
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    return torch.stack([xx, yy, torch.zeros_like(xx)], dim=0).unsqueeze(0)


def light_and_view(points: torch.Tensor, settings: RenderSettings,
                   light_position: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Unit light and view directions and the falloff factor at ``points`` ``(B, 3, H, W)``.

    ``light_position`` overrides ``settings.light_position`` (a ``(B, 3)`` tensor, e.g. for batches of
    random lights). Returns ``(l, v, falloff)`` with falloff ``(B, 1, H, W)``.
    """
    dev, dt = points.device, points.dtype
    d_cam = settings.camera_distance
    if math.isinf(d_cam):
        v = torch.tensor([0.0, 0.0, 1.0], device=dev, dtype=dt).view(1, 3, 1, 1).expand_as(points)
    else:
        cam = torch.tensor([0.0, 0.0, d_cam], device=dev, dtype=dt).view(1, 3, 1, 1)
        v = normalize(cam - points)

    if settings.light == "directional" or (settings.light == "colocated" and math.isinf(d_cam)):
        direction = (0.0, 0.0, 1.0) if settings.light == "colocated" else settings.light_direction
        l = normalize(torch.tensor(direction, device=dev, dtype=dt).view(1, 3, 1, 1)).expand_as(points)
        return l, v, torch.ones_like(points[:, :1])

    if light_position is not None:
        p = light_position.to(device=dev, dtype=dt).view(-1, 3, 1, 1)
    elif settings.light == "colocated":
        p = torch.tensor([0.0, 0.0, d_cam], device=dev, dtype=dt).view(1, 3, 1, 1)
    else:
        p = torch.tensor(settings.light_position, device=dev, dtype=dt).view(1, 3, 1, 1)
    to_light = p - points
    dist2 = (to_light * to_light).sum(dim=1, keepdim=True).clamp_min(1e-12)
    l = to_light / torch.sqrt(dist2)
    if settings.falloff == "none":
        falloff = torch.ones_like(dist2)
    else:
        falloff = (p[:, 2:3] * p[:, 2:3]) / dist2
        if settings.falloff == "cone":
            falloff = falloff * l[:, 2:3].clamp_min(0.0) ** settings.cone_exponent
    return l, v, falloff


def deshade(albedo: torch.Tensor, normal: torch.Tensor, l_dir: torch.Tensor, min_cos: float) -> torch.Tensor:
    """``albedo`` times the light's cosine on a flat sample over its cosine on ``normal`` (floored at
    ``min_cos``; all ``(B, ·, H, W)``, ``l_dir`` from :func:`light_and_view`): the albedo which, with those
    normals, is lit as ``albedo`` is flat, i.e. the diffuse shading of the relief taken out of an image."""
    return albedo * l_dir[:, 2:3] / (normal * l_dir).sum(dim=1, keepdim=True).clamp_min(min_cos)


def shade(diffuse: torch.Tensor, specular: torch.Tensor, roughness: torch.Tensor, normal: torch.Tensor,
          points: torch.Tensor, settings: RenderSettings = PAPER,
          light_position: torch.Tensor | None = None) -> torch.Tensor:
    """Render map tensors at ``points`` (see :func:`surface_points`); returns linear ``(B, 3, H, W)``.

    This is the function the training loops call: plain tensors in, a differentiable image out.
    """
    l, v, falloff = light_and_view(points, settings, light_position)
    diff, spec = cook_torrance(diffuse, specular, roughness, normal, l, v,
                               distribution=settings.distribution, visibility=settings.visibility,
                               fresnel=settings.fresnel, diffuse_model=settings.diffuse_model)
    n_dot_l = (normal * l).sum(dim=1, keepdim=True).clamp_min(1e-8)
    scale = settings.intensity * (2.0 ** settings.exposure) * math.pi
    return scale * (diff + spec) * n_dot_l * falloff


def shade_terms(specular: torch.Tensor, roughness: torch.Tensor, normal: torch.Tensor, points: torch.Tensor,
                settings: RenderSettings = PAPER, light_position: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`shade` is linear in the diffuse albedo: ``(a, b)``, ``(B, 3, H, W)`` linear, with
    ``shade(diffuse, ...) = a · diffuse + b`` (a: the image of a white diffuse alone, b: of the lobe alone),
    from one evaluation of the BRDF; for solving the diffuse that renders a given image."""
    l, v, falloff = light_and_view(points, settings, light_position)
    white = torch.ones(normal.shape[0], 3, *normal.shape[-2:], dtype=normal.dtype, device=normal.device)
    diff, spec = cook_torrance(white, specular, roughness, normal, l, v,
                               distribution=settings.distribution, visibility=settings.visibility,
                               fresnel=settings.fresnel, diffuse_model=settings.diffuse_model)
    weight = settings.intensity * (2.0 ** settings.exposure) * math.pi \
        * (normal * l).sum(dim=1, keepdim=True).clamp_min(1e-8) * falloff
    return diff * weight, spec * weight


def render(maps: MaterialMaps, settings: RenderSettings = PAPER,
           light_position: torch.Tensor | None = None, points: torch.Tensor | None = None) -> torch.Tensor:
    """Render :class:`MaterialMaps` as seen by the camera of ``settings``; linear ``(B, 3, H, W)``.

    Thin-layer maps (``opacity``) scale the reflection by O, as in the flatbed model; see
    :func:`matforge.render.thin_layer.render_reflection` for the full scanner renders.
    """
    b, h, w = maps.shape
    if points is None:
        points = surface_points(h, w, pixel_centers=settings.pixel_centers,
                                device=maps.diffuse.device, dtype=maps.diffuse.dtype)
    img = shade(maps.diffuse, maps.specular, maps.roughness, maps.normal, points, settings, light_position)
    if maps.opacity is not None:
        img = img * maps.opacity
    return img


def render_maps(maps: MaterialMaps, settings: RenderSettings | None = None, **changes) -> torch.Tensor:
    """A linear ``(B, 3, H, W)`` render of ``maps`` without gradients (``matforge.render(maps, ...)``).

    ``settings`` default to :data:`PAPER` (the EGSR 2020 flash); ``changes`` replace its fields
    (``light="point"``, ``light_position=(x, y, z)``, ``fov_deg``, ``falloff`` ...).
    """
    settings = settings or PAPER
    if changes:
        settings = settings.replace(**changes)
    with torch.no_grad():
        return render(maps, settings)


def parse_vector(text: str) -> tuple[float, float, float]:
    """``"X,Y,Z"`` to a tuple of three floats."""
    parts = [p for p in text.replace(" ", "").split(",") if p]
    if len(parts) != 3:
        raise ValueError(f"expected three comma-separated numbers X,Y,Z, got {text!r}")
    return tuple(float(p) for p in parts)  # type: ignore[return-value]
