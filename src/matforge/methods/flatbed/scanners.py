"""Simulated flatbed scanners: directional, diffuse and back-lit scans of thin-layer materials.

A scanner (``flatbed.md``, "Scanner geometry") looks straight down (orthographic) and lights the
sample with a lamp at elevation 45°-65° whose azimuth lies along the scan axis (the image's y axis,
the lamp ahead of or behind the sensor), give or take a few degrees. The model below adds what a real
flatbed puts between the material and the file:

- **A linear lamp.** The lamp is a tube across the bed (along x for a lamp on the y axis) that moves
  with the sensor, so every row is lit from the same offset. Seen from a point of the sample it spans
  the angles α ∈ [−``lamp_spread_deg``, +``lamp_spread_deg``] along its axis; a tube element at α
  subtends a solid angle ∝ cos α dα, so the lamp is a cos α-weighted sum of directional lamps
  l(α) = cos α · u + sin α · a (u the lamp's direction across the tube, a its axis), normalised so
  that a flat white Lambertian layer reads the same as under the single lamp u (spread 0).
- **The glass plate.** The sample lies on it; a parallel plate changes no direction (it shifts rays
  sideways, which a translation-invariant lamp and an orthographic sensor do not show), so its visible
  effect is the light the sample scatters back toward the sensor that the plate reflects onto the
  sample again: ``glass_reflectance`` (both surfaces, ≈ 0.08 for float glass) times the sample's
  albedo times that light spread over ``glass_glare_px`` (Gaussian σ, a few glass thicknesses).
- **The lid** behind the sample, ``"white"`` or ``"black"`` (albedos :data:`LID_ALBEDO`) or None (an
  open lid over a dark room). Light passes the sample where it has holes (1 − O) and through the
  material (O · T · A, diffusely), lands on the lid ``lid_gap_px`` behind it — the holes' light
  shifted by gap · l_xy / l_z away from the lamp, the transmitted light spread over the gap — and the
  sensor sees the lid through the sample again: L · E · l_z · τ_lid · τ with τ = (1 − O) + O · T · A.
  A uniform sheet thus scans as E · l_z · (O · A + L · τ²) (``tests``: the closed form).
- **Processing**: white-balance tint, optical blur, clipping, the tone curve (``"gamma"``: x^(1/γ),
  or ``"srgb"``), unsharp-mask sharpening, sensor noise (σ · √x, shot-noise-like, in encoded units),
  8-bit quantisation and JPEG compression at ``jpeg_quality`` (0 = lossless).

Functions:

- :func:`directional_scan`: :func:`~matforge.render.thin_layer.thin_layer_reflection` under the
  scanner's lamp (a :data:`~matforge.render.flash.SCANNER` variant per lamp direction), plus glass
  and lid, through the processing.
- :func:`diffuse_scan`: a uniform hemisphere of light of radiance 1 ("diffuse" high-end scanners,
  the delighting target), either sampled — twice the mean of the directional renders over K stratified
  directions uniform in solid angle, a quadrature of ∫ f (n·l) dω that keeps the specular haze and the
  darkening of tilted facets that see less of the sky — or ``analytic``: O · A, a flat Lambertian
  layer's exact value. Rendered by the neutral :data:`DIFFUSE_REFERENCE` scanner (no lid, no glass,
  no processing), so the target of delighting is the same whichever scanner made the directional scan.
- :func:`backlit_scan`: :func:`~matforge.render.thin_layer.thin_layer_transmission` with the light
  below the sample (a transparency unit in the lid), E · (O · T · A · |n·l| + (1 − O)), through the
  same processing.

Scans are ``(B, 3, H, W)`` in [0, 1], encoded with the scanner's tone curve. Noise and JPEG make a
scan depend on a generator (``gen``); without one it is seeded from the scanner's name.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import kornia
import torch

from matforge.errors import UserError
from matforge.imaging import UNSHARPEN_PAD, unsharpen  # noqa: F401  (the scanners' sharpening, undone)
from matforge.materials.maps import MaterialMaps, linear_to_srgb
from matforge.render.flash import SCANNER, RenderSettings
from matforge.render.thin_layer import thin_layer_reflection, thin_layer_transmission

#: Effective wavelengths (m) of sRGB's red, green and blue, for the white-balance tint.
_WAVELENGTHS = (610e-9, 550e-9, 465e-9)
#: Second radiation constant h c / k (m K).
_C2 = 1.4388e-2
#: D65's correlated colour temperature: a scanner at this temperature has no tint.
NEUTRAL_KELVIN = 6504.0


def blackbody_tint(kelvin: float) -> tuple[float, float, float]:
    """RGB gains of a black body at ``kelvin`` relative to :data:`NEUTRAL_KELVIN`, green = 1.

    Planck's law sampled at one wavelength per sRGB primary: a coarse but monotone model (below 6504 K
    red > 1 > blue, warm; above, cool).
    """
    if not 1000.0 <= kelvin <= 40000.0:
        raise UserError(f"colour temperature must be in [1000, 40000] K, got {kelvin}")

    def planck(lam: float, t: float) -> float:
        return lam ** -5 / math.expm1(_C2 / (lam * t))

    def rgb(t: float) -> list[float]:
        g = planck(_WAVELENGTHS[1], t)
        return [planck(lam, t) / g for lam in _WAVELENGTHS]

    ref = rgb(NEUTRAL_KELVIN)
    return tuple(c / r for c, r in zip(rgb(kelvin), ref))  # type: ignore[return-value]


#: Albedo of the lids a scanner can have behind the sample (a white lid's diffuse reflectance, a black one's).
LID_ALBEDO = {"white": 0.85, "black": 0.03}
#: Tone curves of :func:`finish`.
TONES = ("gamma", "srgb")


@dataclass(frozen=True)
class Scanner:
    """One scanner model (module docstring). The defaults are an ideal one: a directional lamp, no glass,
    no lid, no processing beyond the tone curve.

    Attributes:
        name: a label recorded with the data.
        elevation_deg: lamp elevation above the glass (45°-65° for common scanners).
        azimuth_deg: lamp azimuth in the sample plane, counter-clockwise from +x (image right); 90 = up
            the image (+y, the scan axis), 270 = down.
        lamp_spread_deg: half the angle the linear lamp spans along its axis, seen from the sample
            (0 = a directional lamp).
        lamp_samples: directional lamps in the quadrature of a linear one.
        kelvin: colour temperature of the lamp as the white balance leaves it. Flatbeds calibrate against a
            white strip under the lid before each scan, so what remains is a small cast (5500-7500 K).
        exposure: exposure in stops.
        gamma: the tone curve x^(1/γ) (``tone="gamma"``).
        tone: ``"gamma"`` or ``"srgb"`` (the sRGB curve; ``gamma`` is then unused).
        blur_sigma: optical blur, Gaussian σ in pixels (0 = none).
        glass_reflectance: fraction of the sample's light the glass sends back onto it (0 = no glass).
        glass_glare_px: spread of that light over the sample, Gaussian σ in pixels.
        lid: ``"white"``, ``"black"`` or None (no lid).
        lid_gap_px: distance from the sample to the lid in pixels (the material's thickness).
        sharpen: unsharp-mask amount on the encoded scan (σ 1 px; 0 = none).
        noise: sensor noise σ · √x in encoded units (0 = none).
        jpeg_quality: JPEG quality of the file (0 = lossless, no quantisation).
    """

    name: str
    elevation_deg: float = 55.0
    azimuth_deg: float = 90.0
    lamp_spread_deg: float = 0.0
    lamp_samples: int = 7
    kelvin: float = NEUTRAL_KELVIN
    exposure: float = 0.0
    gamma: float = 2.2
    tone: str = "gamma"
    blur_sigma: float = 0.0
    glass_reflectance: float = 0.0
    glass_glare_px: float = 24.0
    lid: str | None = None
    lid_gap_px: float = 0.0
    sharpen: float = 0.0
    noise: float = 0.0
    jpeg_quality: int = 0

    def __post_init__(self) -> None:
        if not 0.0 < self.elevation_deg <= 90.0:
            raise UserError(f"lamp elevation must be in (0, 90] degrees, got {self.elevation_deg}")
        if self.gamma <= 0 or self.blur_sigma < 0:
            raise UserError(f"gamma must be positive and blur non-negative, got {self.gamma}, {self.blur_sigma}")
        if not 0.0 <= self.lamp_spread_deg < 90.0 or self.lamp_samples < 1:
            raise UserError(f"the lamp spread must be in [0, 90) degrees with at least one sample, got "
                            f"{self.lamp_spread_deg}, {self.lamp_samples}")
        if self.tone not in TONES:
            raise UserError(f"tone curve must be one of {', '.join(TONES)}, got {self.tone!r}")
        if self.lid is not None and self.lid not in LID_ALBEDO:
            raise UserError(f"lid must be {', '.join(LID_ALBEDO)} or None, got {self.lid!r}")
        if not 0.0 <= self.glass_reflectance < 1.0 or self.glass_glare_px <= 0 or self.lid_gap_px < 0:
            raise UserError("glass reflectance must be in [0, 1), the glare spread positive and the lid gap "
                            "non-negative")
        if self.sharpen < 0 or self.noise < 0 or not (self.jpeg_quality == 0 or 1 <= self.jpeg_quality <= 100):
            raise UserError(f"sharpening and noise must be non-negative and JPEG quality 0 (off) or 1-100, got "
                            f"{self.sharpen}, {self.noise}, {self.jpeg_quality}")
        blackbody_tint(self.kelvin)

    @property
    def light_direction(self) -> tuple[float, float, float]:
        """Unit direction toward the lamp (x right, y up, z out of the glass), across the tube."""
        el, az = math.radians(self.elevation_deg), math.radians(self.azimuth_deg)
        return (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))

    def lamp(self) -> list[tuple[tuple[float, float, float], float]]:
        """The linear lamp as (direction, weight) pairs: l(α) = cos α · u + sin α · a, weights ∝ cos α with
        Σ w cos α = 1, so a flat layer receives the irradiance of the single lamp u."""
        u = self.light_direction
        if self.lamp_spread_deg == 0.0 or self.lamp_samples == 1:
            return [(u, 1.0)]
        az = math.radians(self.azimuth_deg)
        a = (-math.sin(az), math.cos(az), 0.0)
        spread, k = math.radians(self.lamp_spread_deg), self.lamp_samples
        alphas = [spread * (2.0 * (i + 0.5) / k - 1.0) for i in range(k)]
        norm = sum(math.cos(x) ** 2 for x in alphas)
        return [(tuple(math.cos(x) * ui + math.sin(x) * ai for ui, ai in zip(u, a)), math.cos(x) / norm)
                for x in alphas]

    def settings(self) -> RenderSettings:
        """The renderer settings: :data:`~matforge.render.flash.SCANNER` with the lamp's central direction
        and this exposure."""
        return SCANNER.replace(light_direction=self.light_direction, exposure=self.exposure)

    @property
    def lamp_side(self) -> str:
        """``"above"`` or ``"below"``: the side of the scan line the lamp lights it from, in the image
        (:data:`LAMP_SIDES`; y up, so an azimuth in (180°, 360°) is below)."""
        return lamp_side(self.azimuth_deg)

    def replace(self, **changes) -> "Scanner":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Scanner":
        return cls(**{k: v for k, v in d.items() if k in {f.name for f in dataclasses.fields(cls)}})


#: Where a scanner's lamp lies in the image: ahead of the sensor line (image up) or behind it (down).
LAMP_SIDES = ("above", "below")


def lamp_side(azimuth_deg: float) -> str:
    """The :data:`LAMP_SIDES` entry of a lamp azimuth (counter-clockwise from image right, y up)."""
    return "below" if 180.0 < azimuth_deg % 360.0 < 360.0 else "above"


#: The lamp elevation assumed when a scan's scanner is known only by its lamp's side (``matforge scan --lamp``):
#: the middle of common scanners' 45°-65°, which one scan does not tell.
TOLD_LAMP_ELEVATION_DEG = 55.0


def told_scanner(side: str) -> Scanner:
    """The scanner of a scan told only its lamp's side (:data:`LAMP_SIDES`): a directional lamp at
    :data:`TOLD_LAMP_ELEVATION_DEG` straight up or down the image."""
    if side not in LAMP_SIDES:
        raise UserError(f"the lamp's side must be {' or '.join(LAMP_SIDES)}, got {side!r}")
    return Scanner(f"told_{side}", elevation_deg=TOLD_LAMP_ELEVATION_DEG,
                   azimuth_deg=90.0 if side == "above" else 270.0)


def lamp_deshaded(albedo: torch.Tensor, normal: torch.Tensor, scanner: Scanner) -> torch.Tensor:
    """``albedo`` (linear, ``(B, 3, H, W)``) divided by the scanner lamp's cosine on ``normal`` relative to a flat
    sample's (its central direction; floored at 0.05): the albedo that, with those normals, scans as ``albedo``
    does flat."""
    from matforge.render.flash import deshade, light_and_view, surface_points

    h, w = albedo.shape[-2:]
    l_dir = light_and_view(surface_points(h, w, device=albedo.device, dtype=albedo.dtype), scanner.settings())[0]
    return deshade(albedo, normal, l_dir, 0.05).clamp(0.0, 1.0)


def specular_reading(specular: torch.Tensor, roughness: torch.Tensor, normal: torch.Tensor,
                     scanner: Scanner) -> torch.Tensor:
    """The sample's specular reflection under the scanner's lamp (its central direction) over a flat white
    Lambertian sample's, ``(B, 3, H, W)``: what a linear scan in albedo units (a flat white reads 1) shows beyond
    the diffuse reflection of the albedo, for :func:`lamp_deshaded` to leave out."""
    from matforge.render.flash import shade, surface_points

    h, w = normal.shape[-2:]
    settings = scanner.settings()
    points = surface_points(h, w, pixel_centers=settings.pixel_centers, device=normal.device, dtype=normal.dtype)
    flat = torch.zeros_like(normal)
    flat[:, 2] = 1.0
    white = shade(torch.ones_like(normal), torch.zeros_like(specular), roughness, flat, points, settings)
    return shade(torch.zeros_like(normal), specular, roughness, normal, points, settings) / white.clamp_min(1e-8)


#: Named scanner models spanning the variations of the text (lamp 45°-65° ahead of or behind the sensor),
#: with the lamps, glass, lids and processing of common office, photo and portable scanners.
SCANNERS: dict[str, Scanner] = {
    "cis_office": Scanner("cis_office", elevation_deg=45.0, azimuth_deg=90.0, lamp_spread_deg=50.0, kelvin=5900.0,
                          tone="srgb", glass_reflectance=0.08, lid="white", lid_gap_px=3.0, sharpen=0.6,
                          noise=0.006, jpeg_quality=85),
    "ccd_photo": Scanner("ccd_photo", elevation_deg=55.0, azimuth_deg=270.0, lamp_spread_deg=65.0, kelvin=6500.0,
                         gamma=2.2, blur_sigma=0.4, glass_reflectance=0.08, lid="white", lid_gap_px=6.0,
                         noise=0.003),
    "ccd_document": Scanner("ccd_document", elevation_deg=65.0, azimuth_deg=90.0, lamp_spread_deg=60.0,
                            kelvin=5600.0, exposure=0.2, gamma=1.8, glass_reflectance=0.08, lid="black",
                            lid_gap_px=4.0, sharpen=1.0, noise=0.004, jpeg_quality=75),
    "cis_portable": Scanner("cis_portable", elevation_deg=50.0, azimuth_deg=275.0, lamp_spread_deg=40.0,
                            kelvin=7200.0, exposure=-0.2, gamma=2.4, blur_sigma=0.8, glass_reflectance=0.08,
                            noise=0.01, jpeg_quality=80),
    "ccd_archive": Scanner("ccd_archive", elevation_deg=60.0, azimuth_deg=85.0, lamp_spread_deg=70.0, kelvin=5800.0,
                           tone="srgb", glass_reflectance=0.08, lid="black", lid_gap_px=2.0, noise=0.002),
}

#: The neutral "diffuse" scanner whose scans are the delighting target.
DIFFUSE_REFERENCE = Scanner("diffuse_reference", elevation_deg=90.0, azimuth_deg=90.0)


def random_scanner(gen: torch.Generator, name: str = "random") -> Scanner:
    """A scanner drawn from the ranges of :data:`SCANNERS`: elevation U(45°, 65°), azimuth 90° or 270°
    ± U(−10°, 10°), a linear lamp spanning ±U(0°, 70°), a residual cast of U(5500, 7500) K, exposure U(−0.3, 0.3) stops,
    γ U(1.8, 2.4) or the sRGB curve (one in three), blur σ U(0, 1) px, glass reflectance U(0, 0.1),
    lid white, black or none (equally likely) U(0, 8) px behind, sharpening U(0, 1) half the time, noise
    σ U(0, 0.012), JPEG at quality U(60, 95) half the time."""
    r = torch.rand(18, generator=gen).tolist()
    lid = ("white", "black", None)[min(2, int(3 * r[11]))]
    return Scanner(name, elevation_deg=45.0 + 20.0 * r[0],
                   azimuth_deg=(90.0 if r[1] < 0.5 else 270.0) + 20.0 * r[2] - 10.0,
                   lamp_spread_deg=70.0 * r[7], kelvin=5500.0 + 2000.0 * r[3], exposure=0.6 * r[4] - 0.3,
                   gamma=1.8 + 0.6 * r[5], tone="srgb" if r[8] < 1.0 / 3.0 else "gamma", blur_sigma=r[6],
                   glass_reflectance=0.1 * r[9], glass_glare_px=12.0 + 36.0 * r[10], lid=lid,
                   lid_gap_px=8.0 * r[12], sharpen=r[13] if r[14] < 0.5 else 0.0, noise=0.012 * r[15],
                   jpeg_quality=int(60 + 35 * r[16]) if r[17] < 0.5 else 0)


def _blur(img: torch.Tensor, sigma: float) -> torch.Tensor:
    if sigma <= 0:
        return img
    k = 2 * math.ceil(3.0 * sigma) + 1
    if k >= min(img.shape[-2:]):
        k = max(3, (min(img.shape[-2:]) - 1) | 1)
    return kornia.filters.gaussian_blur2d(img, (k, k), (sigma, sigma), border_type="reflect")


def _shift(img: torch.Tensor, dx: float, dy: float) -> torch.Tensor:
    """``img`` sampled at (x + dx, y + dy) pixels (x right, y *up* the image), bilinear, reflected borders."""
    if dx == 0.0 and dy == 0.0:
        return img
    b, _, h, w = img.shape
    ys = torch.linspace(-1.0, 1.0, h, dtype=img.dtype, device=img.device) - 2.0 * dy / max(h - 1, 1)
    xs = torch.linspace(-1.0, 1.0, w, dtype=img.dtype, device=img.device) + 2.0 * dx / max(w - 1, 1)
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    grid = torch.stack([gx, gy], dim=-1).unsqueeze(0).expand(b, h, w, 2)
    return torch.nn.functional.grid_sample(img, grid, mode="bilinear", padding_mode="reflection", align_corners=True)


def _generator(scanner: Scanner, gen: torch.Generator | None) -> torch.Generator:
    if gen is not None:
        return gen
    seed = int.from_bytes(scanner.name.encode()[:8].ljust(8, b"\0"), "little") % 2**63
    return torch.Generator().manual_seed(seed)


def _jpeg(img: torch.Tensor, quality: int) -> torch.Tensor:
    """An 8-bit JPEG round trip (4:2:0 chroma, as scanner software writes), per image of the batch."""
    import cv2
    import numpy as np

    out = []
    for x in img:
        rgb = (x.permute(1, 2, 0).clamp(0, 1).cpu().numpy() * 255.0 + 0.5).astype(np.uint8)
        ok, buf = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        if not ok:
            raise RuntimeError("OpenCV could not encode a JPEG")
        back = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].astype(np.float32) / 255.0
        out.append(torch.from_numpy(back.copy()).permute(2, 0, 1))
    return torch.stack(out).to(img)


#: Lowest frequency (cycles per pixel) of :func:`estimate_sharpening`'s fit: below it an annulus holds too few
#: Fourier coefficients to average, and the Hann window's own spread dominates.
SHARPENING_FIT_LOW = 0.02
#: Step of :func:`estimate_sharpening`'s grid of amounts.
SHARPENING_GRID_STEP = 0.01


def radial_power_spectrum(encoded: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The radially averaged power spectrum of a scan's luminance, ``(f, P(f))`` for f = k / n, k = 1 … n / 2
    (cycles per pixel, n the shorter side), averaged over the batch.

    Luminance takes Rec. 709's weights on the *encoded* values (one channel: itself): the unsharp mask acts on
    each encoded channel alike, so it acts on any fixed mix of them alike. The scan is Hann-windowed first: a scan
    is not periodic, and its borders' jumps would otherwise add a 1/f² leak along the axes.
    """
    if encoded.ndim != 4 or min(encoded.shape[-2:]) < 16:
        raise UserError(f"a scan must be (B, C, H, W) with sides of at least 16 px, got {tuple(encoded.shape)}")
    x = encoded.double()
    if x.shape[1] == 3:
        x = (x * x.new_tensor([0.2126, 0.7152, 0.0722]).view(1, 3, 1, 1)).sum(1, keepdim=True)
    else:
        x = x.mean(1, keepdim=True)
    h, w = x.shape[-2:]
    window = torch.hann_window(h, periodic=False, dtype=x.dtype).view(-1, 1) * \
        torch.hann_window(w, periodic=False, dtype=x.dtype).view(1, -1)
    x = (x - x.mean(dim=(-2, -1), keepdim=True)) * window
    power = torch.fft.fft2(x).abs().pow(2).mean(dim=(0, 1))
    fy = torch.fft.fftfreq(h, dtype=x.dtype).view(-1, 1)
    fx = torch.fft.fftfreq(w, dtype=x.dtype).view(1, -1)
    n = min(h, w)
    ring = torch.round((fy * fy + fx * fx).sqrt() * n).long().flatten()
    keep = (ring >= 1) & (ring <= n // 2)
    total = torch.bincount(ring[keep], weights=power.flatten()[keep], minlength=n // 2 + 1)
    count = torch.bincount(ring[keep], minlength=n // 2 + 1).to(x.dtype)
    k = torch.arange(1, n // 2 + 1, dtype=x.dtype)
    return k / n, total[1:] / count[1:].clamp_min(1.0)


def estimate_sharpening(encoded: torch.Tensor, max_amount: float = 5.0) -> float:
    """A blind estimate of the unsharp-mask amount a of :func:`finish` (σ 1 px) from an encoded scan
    ``(B, C, H, W)``, for :func:`unsharpen`.

    The scan's luminance spectrum (:func:`radial_power_spectrum`) is fitted over f ∈ [:data:`SHARPENING_FIT_LOW`,
    ½] by the log power of an unsharpened texture — a power law with a Gaussian roll-off for the optics,
    c − β log f − γ f² with γ ≥ 0 — plus the mask's 2 log(1 + a (1 − exp(−2π² f²))); a is taken on a grid over
    [0, ``max_amount``], c, β and γ by linear least squares at each. γ is kept non-negative because blur, JPEG
    and resampling only take high frequencies away: sharpening is then the one way the fit can make a spectrum
    fall less steeply toward Nyquist than a blurred power law. Deterministic (no random draws; float64).

    Assumes the mask was applied to the encoded scan with σ 1 px (the scanner model's; another radius or a mask
    applied in linear values is misread), and that the unsharpened texture's log spectrum is close to that
    smooth model. **It fails where the texture itself is not**: a texture whose spectrum flattens toward Nyquist
    (grain, a noise floor) reads as sharpened, one that falls fast (blurred optics, heavy JPEG) hides a real
    mask, and periodic patterns (bricks, weaves) put peaks where the fit expects a smooth curve. Over the band the
    mask is close to a change of the power law's slope (a = 1 differs from the best c − β log f by 0.09 in log
    power, rms), so the estimate rests on a texture's slope being typical. On the SuperTuxKart and procedural
    materials scanned by the :data:`SCANNERS` profiles (``benchmarks/probe_sharpening_estimate.py``) it reads
    up to 0.38 on average, 1.5 at most, where there is no mask (0-0.02 through the blurred portable profile,
    which also hides every mask), and is off by 0.5-0.8 on average for a = 0.6; a known amount is better told
    (``matforge scan --unsharpen AMOUNT``).

    Returns the amount, 0 when the fit prefers no mask.
    """
    if not (math.isfinite(max_amount) and max_amount > 0):
        raise UserError(f"max_amount must be a positive number, got {max_amount}")
    f, power = radial_power_spectrum(encoded)
    # The band runs up to Nyquist: cut at 0.35 cycles/px, above a noise floor, the fit read 0.70 on average
    # instead of 0.19 on unsharpened scans of procedural materials (flatbed.md, session 18).
    band = f >= SHARPENING_FIT_LOW
    f, log_power = f[band], power[band].clamp_min(1e-30).log()
    amounts = torch.arange(0.0, max_amount + 1e-9, SHARPENING_GRID_STEP, dtype=f.dtype)
    mask = 2.0 * torch.log1p(amounts.view(-1, 1) * (1.0 - torch.exp(-2.0 * math.pi ** 2 * f * f)).view(1, -1))
    texture = (log_power.view(1, -1) - mask).unsqueeze(-1)                      # (amounts, f, 1)
    with_rolloff = torch.stack([torch.ones_like(f), -f.log(), -f * f], dim=1)
    best = None
    for basis in (with_rolloff, with_rolloff[:, :2]):
        a = basis.expand(len(amounts), *basis.shape)
        coef = torch.linalg.lstsq(a, texture).solution
        residual = (a @ coef - texture).pow(2).sum(dim=(1, 2))
        if basis.shape[1] == 3:
            # γ < 0 would be an anti-blur, which only the mask may supply: those fits drop the roll-off
            residual = torch.where(coef[:, 2, 0] >= 0, residual, torch.full_like(residual, math.inf))
        best = residual if best is None else torch.minimum(best, residual)
    return float(amounts[int(best.argmin())])


def finish(linear: torch.Tensor, scanner: Scanner, gen: torch.Generator | None = None) -> torch.Tensor:
    """A linear render through the scanner's processing: white-balance tint, optical blur, clipping, the tone
    curve, sharpening, noise, 8-bit quantisation and JPEG (the last three only when the scanner has them)."""
    tint = linear.new_tensor(blackbody_tint(scanner.kelvin)).view(1, 3, 1, 1)
    img = _blur(linear * tint, scanner.blur_sigma).clamp(0.0, 1.0)
    img = linear_to_srgb(img) if scanner.tone == "srgb" else img ** (1.0 / scanner.gamma)
    if scanner.sharpen > 0:
        img = img + scanner.sharpen * (img - _blur(img, 1.0))
    if scanner.noise > 0:
        g = _generator(scanner, gen)
        noise = torch.randn(img.shape, generator=g, dtype=img.dtype).to(img.device)
        img = img + scanner.noise * img.clamp_min(0.0).sqrt() * noise
    img = img.clamp(0.0, 1.0)
    if scanner.jpeg_quality:
        img = _jpeg(img, scanner.jpeg_quality)
    elif scanner.noise > 0 or scanner.sharpen > 0:
        img = torch.round(img * 255.0) / 255.0
    return img


def lid_light(maps: MaterialMaps, scanner: Scanner) -> torch.Tensor:
    """What the sensor sees of the lid through the sample, linear ``(B, 3, H, W)``: L · E · Σ_k w_k l_z,k ·
    τ_lid,k · τ (module docstring), 0 without a lid."""
    if scanner.lid is None:
        return torch.zeros_like(maps.diffuse)
    opacity = maps.opacity if maps.opacity is not None else torch.ones_like(maps.roughness)
    trans = maps.transmittance if maps.transmittance is not None else torch.zeros_like(maps.roughness)
    holes = (1.0 - opacity).expand_as(maps.diffuse)
    through = opacity * trans * maps.diffuse
    diffused = _blur(through, scanner.lid_gap_px)
    e = scanner.settings().intensity * 2.0 ** scanner.exposure
    total = torch.zeros_like(maps.diffuse)
    for (lx, ly, lz), w in scanner.lamp():
        g = scanner.lid_gap_px / max(lz, 1e-3)
        total = total + w * lz * (_shift(holes, lx * g, ly * g) + diffused)
    return LID_ALBEDO[scanner.lid] * e * total * (holes + through)


def front_light(maps: MaterialMaps, scanner: Scanner) -> torch.Tensor:
    """The linear light of a directional scan before processing: the linear lamp's reflection, the glass's
    glare and the lid seen through the sample."""
    base = scanner.settings()
    linear = torch.zeros_like(maps.diffuse)
    for direction, w in scanner.lamp():
        linear = linear + w * thin_layer_reflection(maps, base.replace(light_direction=direction))
    linear = linear + lid_light(maps, scanner)
    if scanner.glass_reflectance > 0:
        opacity = maps.opacity if maps.opacity is not None else torch.ones_like(maps.roughness)
        linear = linear + scanner.glass_reflectance * opacity * maps.diffuse * _blur(linear, scanner.glass_glare_px)
    return linear


def directional_scan(maps: MaterialMaps, scanner: Scanner, gen: torch.Generator | None = None) -> torch.Tensor:
    """The scan under the scanner's lamp, ``(B, 3, H, W)`` encoded."""
    return finish(front_light(maps, scanner), scanner, gen)


def hemisphere_directions(n_theta: int, n_phi: int) -> list[tuple[float, float, float]]:
    """Stratified directions uniform in solid angle over the upper hemisphere.

    Stratum (i, j) takes its centre: z = cos θ = (i + ½) / n_theta (uniform z is uniform solid angle,
    Archimedes' hat-box theorem) and φ = 2π (j + ½) / n_phi. Deterministic; exact for a flat
    Lambertian layer (the mean of cos θ over the strata is ½).
    """
    if n_theta < 1 or n_phi < 1:
        raise UserError(f"hemisphere sampling needs at least one elevation and azimuth, got {n_theta}, {n_phi}")
    out = []
    for i in range(n_theta):
        z = (i + 0.5) / n_theta
        r = math.sqrt(1.0 - z * z)
        for j in range(n_phi):
            phi = 2.0 * math.pi * (j + 0.5) / n_phi
            out.append((r * math.cos(phi), r * math.sin(phi), z))
    return out


def diffuse_scan(maps: MaterialMaps, scanner: Scanner = DIFFUSE_REFERENCE, mode: str = "hemisphere",
                 samples: tuple[int, int] = (4, 8)) -> torch.Tensor:
    """The scan under uniform hemisphere light (module docstring), ``(B, 3, H, W)`` encoded.

    Args:
        mode: ``"hemisphere"`` (sampled, ``samples`` = (elevations, azimuths)) or ``"analytic"`` (O · A).
    """
    if mode == "analytic":
        opacity = maps.opacity if maps.opacity is not None else torch.ones_like(maps.roughness)
        linear = maps.diffuse * opacity * 2.0 ** scanner.exposure
    elif mode == "hemisphere":
        # ∫ f (n·l) dω ≈ (2π / K) Σ f(l_k) (n·l_k), and a directional render is π f (n·l).
        base = scanner.settings()
        linear = torch.zeros_like(maps.diffuse)
        dirs = hemisphere_directions(*samples)
        for direction in dirs:
            linear = linear + thin_layer_reflection(maps, base.replace(light_direction=direction))
        linear = linear * (2.0 / len(dirs))
    else:
        raise UserError(f"diffuse scan mode must be hemisphere or analytic, got {mode!r}")
    return finish(linear, scanner)


def backlit_scan(maps: MaterialMaps, scanner: Scanner, gen: torch.Generator | None = None) -> torch.Tensor:
    """The scan with the light behind the sample (transmittance and holes), ``(B, 3, H, W)`` encoded."""
    return finish(thin_layer_transmission(maps, scanner.settings()), scanner, gen)


def empty_backlit_scan(scanner: Scanner, gen: torch.Generator | None = None, size: int = 64) -> torch.Tensor:
    """The back-lit scan of the empty bed, ``(1, 3, size, size)`` encoded: the back light's level through the glass
    alone (for :func:`~.calibration.backlit_level`)."""
    zeros = torch.zeros(1, 1, size, size)
    empty = MaterialMaps(diffuse=zeros.expand(1, 3, size, size).contiguous(), specular=zeros, roughness=zeros + 1.0,
                         normal=torch.cat([zeros, zeros, zeros + 1.0], dim=1), opacity=zeros, transmittance=zeros)
    return backlit_scan(empty, scanner, gen)


def simulate_scans(maps: MaterialMaps, scanner: Scanner, diffuse_mode: str = "hemisphere",
                   samples: tuple[int, int] = (4, 8), gen: torch.Generator | None = None) -> dict[str, torch.Tensor]:
    """``scan`` (directional), ``backlit_scan`` by ``scanner`` and ``diffuse_scan`` by the reference."""
    return {"scan": directional_scan(maps, scanner, gen), "backlit_scan": backlit_scan(maps, scanner, gen),
            "diffuse_scan": diffuse_scan(maps, DIFFUSE_REFERENCE, diffuse_mode, samples)}
