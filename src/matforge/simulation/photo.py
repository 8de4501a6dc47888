"""Simulated flash photos of known materials, and the novel conditions used to evaluate recoveries.

A simulated capture is: render the ground-truth maps with a :class:`~matforge.render.flash.RenderSettings`
(the EGSR 2020 flash by default), pick the exposure so the flash highlight is barely clipped (the 99.5th
percentile of the brightest channel lands at 0.95), add Gaussian sensor noise in linear units, encode
with a colour curve (sRGB by default) and quantise to 8 or 16 bits, as a phone would save the photo.

Evaluation renders (:func:`render_novel`) stay in texture space: pixel (row, col) is the same surface
point in every render, only the light, or the view and its co-located flash, moves. They are meant to
be rendered with the *exposed* settings of the photo (:func:`auto_exposure`), so a method's maps and the
ground truth are compared on the photo's scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from matforge.errors import UserError
from matforge.io.grey_scale import GREY_SCALE_DENSITIES, step_reflectances
from matforge.io.images import check_bits
from matforge.materials.maps import MaterialMaps, decode_photo, encode_photo
from matforge.render.flash import PAPER, RenderSettings, render, surface_points

#: Percentile of the brightest channel that :func:`auto_exposure` maps to :data:`EXPOSURE_TARGET`.
EXPOSURE_PERCENTILE = 99.5
EXPOSURE_TARGET = 0.95


@dataclass(frozen=True)
class Condition:
    """One evaluation condition, in sample units (the image spans x in [-1, 1]; z toward the camera).

    Attributes:
        name: a short label.
        light: point-light position.
        camera: camera position, or ``None`` for the camera of the render settings.
    """

    name: str
    light: tuple[float, float, float]
    camera: tuple[float, float, float] | None = None


#: The fixed evaluation set. Four point lights seen from the photo's camera:
#:
#: - ``light_right`` (1.2, 0, 1): 50° off axis at the centre, from the right;
#: - ``light_upper_left`` (-0.8, 0.8, 1.2): diagonal, from above-left;
#: - ``light_raking`` (0, -1.5, 0.6): a low light from below the image, which shows the relief;
#: - ``light_near`` (0.4, 0.3, 0.6): close and high, its highlight falls inside the image;
#:
#: and one novel view, ``view_oblique``: camera and co-located flash at (0.9, 0, 1.3), 35° off axis.
NOVEL_CONDITIONS: tuple[Condition, ...] = (
    Condition("light_right", (1.2, 0.0, 1.0)),
    Condition("light_upper_left", (-0.8, 0.8, 1.2)),
    Condition("light_raking", (0.0, -1.5, 0.6)),
    Condition("light_near", (0.4, 0.3, 0.6)),
    Condition("view_oblique", (0.9, 0.0, 1.3), camera=(0.9, 0.0, 1.3)),
)


def novel_lights() -> tuple[Condition, ...]:
    """The evaluation conditions :data:`NOVEL_CONDITIONS`: four off-axis point lights and one novel view."""
    return NOVEL_CONDITIONS


def _check_single(maps: MaterialMaps) -> None:
    if not isinstance(maps, MaterialMaps):
        raise UserError(f"expected MaterialMaps, got {type(maps).__name__}")
    if maps.shape[0] != 1:
        raise UserError(f"a simulated photo is made from one material (batch 1), got batch {maps.shape[0]}")


def exposure_scale(image: torch.Tensor, percentile: float = EXPOSURE_PERCENTILE,
                   target: float = EXPOSURE_TARGET) -> float:
    """The factor that puts the ``percentile`` of the brightest channel of ``(1, 3, H, W)`` at ``target``."""
    if not 0.0 < percentile <= 100.0:
        raise UserError(f"percentile must be in (0, 100], got {percentile}")
    peak = image.amax(dim=1).flatten()
    k = max(1, min(peak.numel(), math.ceil(percentile / 100.0 * peak.numel())))
    q = float(peak.kthvalue(k).values)
    if q <= 0.0:
        raise UserError("the render is black; the material or light setup gives no light to expose")
    return target / q


def auto_exposure(maps: MaterialMaps, settings: RenderSettings = PAPER, *,
                  percentile: float = EXPOSURE_PERCENTILE, target: float = EXPOSURE_TARGET) -> RenderSettings:
    """``settings`` with its exposure raised or lowered so the render's highlight is barely clipped.

    The scale is recorded as stops: ``exposure + log2(scale)``. Renders made with the result are on the
    scale of :func:`flash_photo`'s photo.
    """
    _check_single(maps)
    scale = exposure_scale(render(maps, settings), percentile, target)
    return settings.replace(exposure=settings.exposure + math.log2(scale))


def quantise(encoded: torch.Tensor, bits: int) -> np.ndarray:
    """Encoded values ``(1, 3, H, W)`` in [0, 1] to an ``H x W x 3`` (RGB) uint8 or uint16 array."""
    check_bits(bits, "bits")
    top = (1 << bits) - 1
    q = torch.round(encoded.clamp(0.0, 1.0) * top)[0].permute(1, 2, 0).numpy()
    return q.astype(np.uint8 if bits == 8 else np.uint16)


def to_linear(encoded: np.ndarray, curve: str = "srgb") -> torch.Tensor:
    """An ``H x W x 3`` uint8 / uint16 photo back to a linear ``(1, 3, H, W)`` float32 tensor."""
    if encoded.dtype not in (np.uint8, np.uint16) or encoded.ndim != 3 or encoded.shape[2] != 3:
        raise UserError(f"expected an H x W x 3 uint8 or uint16 array, got {encoded.dtype} {encoded.shape}")
    top = float(np.iinfo(encoded.dtype).max)
    x = torch.from_numpy(encoded.astype(np.float32) / top).permute(2, 0, 1).unsqueeze(0)
    return decode_photo(x, curve)


def shoulder_curve(x: torch.Tensor, shoulder: float) -> torch.Tensor:
    """A phone camera's tone curve, t(x) = (1 + k) x / (1 + k x) with k = ``shoulder`` ≥ 0 (0: none), before the
    colour curve: it keeps black and white, lifts the mid-tones and rolls the highlight off, compressing it by
    1 + k (``matforge calibrate-camera`` measures such a curve, ``benchmarks/probe_camera_pipeline.py`` its cost)."""
    if not (math.isfinite(shoulder) and shoulder >= 0.0):
        raise UserError(f"a tone curve's shoulder must be >= 0, got {shoulder!r}")
    return (1.0 + shoulder) * x / (1.0 + shoulder * x)


def sharpened(encoded: torch.Tensor, amount: float) -> torch.Tensor:
    """A camera app's unsharp mask on the encoded image, y = x + amount · (x − G₁ x) (G₁ a Gaussian of σ 1 px,
    the mask :func:`~matforge.imaging.unsharpen` undoes); ``amount`` 0 returns ``encoded``."""
    if not (math.isfinite(amount) and amount >= 0.0):
        raise UserError(f"a sharpening amount must be >= 0, got {amount!r}")
    if amount == 0.0:
        return encoded
    from kornia.filters import gaussian_blur2d

    return encoded + amount * (encoded - gaussian_blur2d(encoded, (7, 7), (1.0, 1.0), border_type="reflect"))


def ambient_light(maps: MaterialMaps, radiance: float) -> torch.Tensor:
    """The image of ``maps`` under a room's light, linear ``(B, 3, H, W)``: a uniform sky of ``radiance`` (that of a
    white Lambertian plane under it), whose diffuse part a normal tilted from the vertical sees less of ((1 + n_z) / 2,
    the sky's share of its hemisphere) and whose specular part is the specular albedo F0 times the sky (a rough
    reflection of a uniform sky, Fresnel at normal incidence)."""
    if not radiance >= 0.0:
        raise UserError(f"the ambient light must be >= 0, got {radiance!r}")
    sky = 0.5 * (1.0 + maps.normal[:, 2:3])
    return radiance * (maps.diffuse * sky + maps.specular)


def flash_photo(maps: MaterialMaps, settings: RenderSettings = PAPER, *, noise_std: float = 0.01,
                seed: int = 0, bits: int = 8, curve: str = "srgb", shoulder: float = 0.0, sharpen: float = 0.0,
                auto_expose: bool = True, ambient: float = 0.0, flash_offset: float = 0.0,
                white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> tuple[np.ndarray, torch.Tensor]:
    """A simulated photo of ``maps`` (batch 1) under ``settings``.

    Args:
        noise_std: standard deviation of the additive Gaussian sensor noise, in linear units (1 = white).
        seed: seeds the noise; the same arguments give the same photo.
        bits: 8 or 16 (the encoded photo's dtype is uint8 or uint16).
        curve: colour curve of the encoding, ``"srgb"``, ``"gamma2.2"`` or ``"linear"``.
        shoulder: a phone's tone curve before it (:func:`shoulder_curve`; 0: none).
        sharpen: a camera app's unsharp mask after it (:func:`sharpened`; 0: none).
        auto_expose: expose with :func:`auto_exposure` (True) or use ``settings`` as given (False,
            e.g. to simulate a blown-out highlight).
        ambient: room light beside the flash (:func:`ambient_light`), its radiance relative to the flash's irradiance
            of a flat sample at the highlight (0: a dark room).
        flash_offset: the flash's distance from the lens along the photo's rows, in sample units (the sample is 2
            wide; a phone's 1 cm over a 20 cm wide frame: 0.1), with ``settings``' co-located flash: the lens and the
            flash at the camera's height either side of the sample's centre, where a flat sample's highlight then
            is (as a capture that centres the photo on the highlight sees it).
        white_balance: the camera's gains per channel, relative to those that make the flash white (a white balance
            set for a warmer room light: above 1 in red, below in blue); the highlight then takes the flash's colour
            times these, and the diffuse the albedo's.

    Returns:
        ``(encoded, clean)``: the encoded photo, ``H x W x 3`` RGB, and the noise-free linear render
        ``(1, 3, H, W)`` at the photo's exposure (that of ``auto_exposure(maps, settings)``), unclipped.
    """
    _check_single(maps)
    if not noise_std >= 0.0:
        raise UserError(f"noise_std must be >= 0, got {noise_std!r}")
    check_bits(bits, "bits")
    balanced = tuple(white_balance) != (1.0, 1.0, 1.0)
    if balanced and (len(white_balance) != 3 or not all(g > 0.0 for g in white_balance)):
        raise UserError(f"white_balance takes three positive gains, got {white_balance!r}")
    clean = render(maps, settings) if not flash_offset else _offset_flash_render(maps, settings, flash_offset)
    if ambient:
        clean = clean + ambient_light(maps, ambient * settings.intensity * 2.0 ** settings.exposure)
    if balanced:
        clean = clean * clean.new_tensor(white_balance).view(1, 3, 1, 1)
    if auto_expose:
        # The render is linear in 2^exposure, so scaling it equals rendering with auto_exposure's settings.
        clean = clean * exposure_scale(clean)
    clean = clean.detach().float()
    gen = torch.Generator().manual_seed(int(seed))
    noisy = clean + noise_std * torch.randn(clean.shape, generator=gen)
    encoded = sharpened(encode_photo(shoulder_curve(noisy.clamp(0.0, 1.0), shoulder), curve), sharpen)
    return quantise(encoded, bits), clean


def _offset_flash_render(maps: MaterialMaps, settings: RenderSettings, offset: float) -> torch.Tensor:
    """:func:`render` of ``maps`` with the flash ``offset`` beside the lens (:func:`flash_photo`): in the camera's
    frame the flash is at x = ``offset`` and the sample's centre at x = ``offset`` / 2."""
    if settings.light != "colocated" or math.isinf(settings.camera_distance):
        raise UserError("a flash offset needs a co-located flash and a perspective camera")
    _, h, w = maps.shape
    points = surface_points(h, w, pixel_centers=settings.pixel_centers, device=maps.diffuse.device,
                            dtype=maps.diffuse.dtype)
    lit = settings.replace(light="point", light_position=(offset, 0.0, settings.camera_distance))
    return render(maps, lit, points=points + points.new_tensor([offset / 2.0, 0.0, 0.0]).view(1, 3, 1, 1))


def grey_scale_light(white: float = 0.9, height: int = 48, step_px: int = 32,
                     densities: tuple[float, ...] = GREY_SCALE_DENSITIES) -> torch.Tensor:
    """A grey scale photographed in even light, as the sensor sees it: ``(1, 3, height, K · step_px)`` linear, the
    steps side by side, lightest on the left, the lightest at ``white`` of the sensor's white (bright but not white,
    as ``matforge calibrate-camera`` asks)."""
    rho = step_reflectances(densities).float()
    row = (white * rho / rho.max()).repeat_interleave(step_px)
    return row.view(1, 1, 1, -1).expand(1, 3, height, -1).contiguous()


def render_condition(maps: MaterialMaps, condition: Condition, settings: RenderSettings = PAPER) -> torch.Tensor:
    """Render ``maps`` under one :class:`Condition`; linear ``(B, 3, H, W)`` in texture space.

    The falloff, BRDF options and exposure come from ``settings``; the light is a point light. A moved
    camera is rendered by translating the sample so the camera is above the origin, which leaves every
    light and view vector (and the falloff) unchanged.
    """
    point = settings.replace(light="point", light_position=condition.light)
    if condition.camera is None:
        return render(maps, point)
    cx, cy, cz = condition.camera
    if cz <= 0.0:
        raise UserError(f"the camera must be above the sample (z > 0), got {condition.camera}")
    _, h, w = maps.shape
    points = surface_points(h, w, pixel_centers=settings.pixel_centers,
                            device=maps.diffuse.device, dtype=maps.diffuse.dtype)
    shift = points.new_tensor([cx, cy, 0.0]).view(1, 3, 1, 1)
    lx, ly, lz = condition.light
    moved = point.replace(fov_deg=math.degrees(2.0 * math.atan(1.0 / cz)), light_position=(lx - cx, ly - cy, lz))
    return render(maps, moved, points=points - shift)


def render_novel(maps: MaterialMaps, settings: RenderSettings = PAPER,
                 conditions: tuple[Condition, ...] = NOVEL_CONDITIONS) -> dict[str, torch.Tensor]:
    """Renders of ``maps`` under each evaluation condition, ``{name: (B, 3, H, W)}`` in order."""
    return {c.name: render_condition(maps, c, settings) for c in conditions}


def save_flash_photo(maps: MaterialMaps, path, *, seed: int = 0, shoulder: float = 0.0, sharpen: float = 0.0,
                     falloff: str = "none", ambient: float = 0.0):
    """Write an 8-bit sRGB flash photo of ``maps`` (the EGSR 2020 flash with ``falloff``, auto-exposed, sensor noise,
    ``ambient`` room light beside it, through a phone's ``shoulder`` and ``sharpen``: :func:`ambient_light`,
    :func:`shoulder_curve`, :func:`sharpened`) to ``path``."""
    from matforge.io.images import write_png

    encoded, _ = flash_photo(maps, PAPER.replace(falloff=falloff), seed=seed, shoulder=shoulder, sharpen=sharpen,
                             ambient=ambient)
    return write_png(path, encoded.astype("float32") / 255.0, bits=8)


def save_grey_scale_photo(path, *, seed: int = 0, shoulder: float = 0.0, sharpen: float = 0.0,
                          noise_std: float = 0.01):
    """Write the same camera's 8-bit photo of a Kodak Q-13 grey scale in even light (:func:`grey_scale_light`), for
    ``matforge calibrate-camera``, to ``path``."""
    from matforge.io.images import write_png

    light = grey_scale_light()
    gen = torch.Generator().manual_seed(int(seed) + 1)
    noisy = (light + noise_std * torch.randn(light.shape, generator=gen)).clamp(0.0, 1.0)
    encoded = quantise(sharpened(encode_photo(shoulder_curve(noisy, shoulder), "srgb"), sharpen), 8)
    return write_png(path, encoded.astype("float32") / 255.0, bits=8)
