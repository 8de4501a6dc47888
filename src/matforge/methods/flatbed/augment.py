"""Data augmentation of the flatbed data (supplementary Sec. 2.2, "Data Augmentation"), with kornia.

A training sample holds scans (``scan`` = directional, ``diffuse_scan``, ``backlit_scan``; encoded
RGB) and data maps (``normal``, ``specular``, ``roughness``, ``opacity``, ``transmittance``), each
``(C, H, W)``. :func:`augment_sample` applies, in order:

1. geometry, the same for every image and map, in one bilinear resampling: a rescale to a PPI drawn
   uniformly in ``ppi_range`` (relative to the data's native PPI), a rotation in ±``rotation_deg`` and a
   random ``crop`` x ``crop`` crop. The normals' (N_x, N_y) are rotated with the image (OpenGL frame,
   y up: a counter-clockwise rotation of the picture on screen rotates them counter-clockwise, see
   :func:`rotate_normals`); rescaling changes no normal (the same surface seen at another resolution);
2. colour jitter of the scans only — hue over the whole circle, saturation, value and contrast with
   the paper's factors, the same draw for the three scans of a sample (it is one material seen three
   ways) — never of the data maps;
3. degradations of the network input (the directional scan) only: Gaussian blur (p 0.5, σ ~ U(0.1, 5)
   px), Gaussian noise (p 0.25, σ 0.1) and random erasing (p 0.2; Zhong et al. 2020: an area of 2-33 %
   with aspect ratio 0.3-3.3, filled with uniform noise).

Lamp note: rotating a scan also rotates its lamp azimuth by the same angle (within the ±10° the
simulated scanners already vary).

The discriminator's CutMix masks (:func:`cutmix_mask`) live here too. Every draw comes from an explicit
``torch.Generator``; :func:`sample_generator` seeds one per (seed, epoch or step, data-set index), so a
sample is augmented the same way whatever rank or worker loads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import kornia
import torch

from matforge.materials.maps import normalize
from matforge.methods.flatbed.config import AugmentConfig

#: Encoded RGB images of a sample (colour-jittered together).
SCAN_KEYS = ("scan", "diffuse_scan", "backlit_scan")
#: Data maps (geometry only).
MAP_KEYS = ("normal", "specular", "roughness", "opacity", "transmittance")
#: Images the networks take as input (degraded).
INPUT_KEYS = ("scan",)


def sample_generator(seed: int, round_: int, index: int) -> torch.Generator:
    """A generator for one sample in one epoch (or step), the same on every rank and worker."""
    return torch.Generator().manual_seed(((seed * 1_000_003 + round_) * 2_000_003 + index) % 2**63)


def _uniform(gen: torch.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return lo + (hi - lo) * torch.rand(1, generator=gen).item()


# ---------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Geometry:
    """A rescale, rotation and crop: output pixel p maps to source c + s · R(−θ) (p − c_out) (pixel
    coordinates, rows down). ``scale`` s is source pixels per output pixel, ``angle_deg`` θ the
    counter-clockwise rotation of the picture, ``center`` c = (x, y) the crop centre in the source."""

    scale: float
    angle_deg: float
    center: tuple[float, float]

    def matrix(self, crop: int) -> torch.Tensor:
        """The source-to-crop affine matrix ``(1, 2, 3)`` for :func:`kornia.geometry.transform.warp_affine`
        (pixel centres at integer coordinates, ``align_corners=True``)."""
        t = math.radians(self.angle_deg)
        c, s = math.cos(t), math.sin(t)
        # Rows point down, so a counter-clockwise turn on screen is [[c, s], [-s, c]] in pixel coordinates.
        a = torch.tensor([[c, s], [-s, c]], dtype=torch.float64) / self.scale
        src = torch.tensor(self.center, dtype=torch.float64)
        dst = torch.full((2,), (crop - 1) / 2.0, dtype=torch.float64)
        shift = dst - a @ src
        return torch.cat([a, shift[:, None]], dim=1).unsqueeze(0).float()


def random_geometry(gen: torch.Generator, src_hw: tuple[int, int], cfg: AugmentConfig, native_ppi: float) -> Geometry:
    """Draw a rescale (PPI ~ U(ppi_range), s = native / target), a rotation and a crop centre.

    The rotated crop must lie inside the source: when it would not, s is lowered to the largest value
    that fits (a zoom-in instead of reflected borders, which would mirror the normals wrongly).
    """
    h, w = src_hw
    target_ppi = _uniform(gen, cfg.ppi_range)
    angle = _uniform(gen, (-cfg.rotation_deg, cfg.rotation_deg))
    t = math.radians(angle)
    spread = (cfg.crop - 1) / 2.0 * (abs(math.cos(t)) + abs(math.sin(t)))
    scale = min(native_ppi / target_ppi, (min(h, w) - 1) / 2.0 / spread)
    r = scale * spread
    cx = r + (w - 1 - 2 * r) * torch.rand(1, generator=gen).item()
    cy = r + (h - 1 - 2 * r) * torch.rand(1, generator=gen).item()
    return Geometry(scale, angle, (cx, cy))


def warp(images: torch.Tensor, geometry: Geometry, crop: int) -> torch.Tensor:
    """Resample ``(B, C, H, W)`` images bilinearly into ``(B, C, crop, crop)``."""
    m = geometry.matrix(crop).to(images).expand(images.shape[0], -1, -1)
    return kornia.geometry.transform.warp_affine(images, m, (crop, crop), mode="bilinear",
                                                 padding_mode="border", align_corners=True)


def rotate_normals(normal: torch.Tensor, angle_deg: float) -> torch.Tensor:
    """Rotate (N_x, N_y) of OpenGL normals ``(B, 3, H, W)`` counter-clockwise by ``angle_deg``, renormalised."""
    t = math.radians(angle_deg)
    c, s = math.cos(t), math.sin(t)
    x, y, z = normal[:, 0:1], normal[:, 1:2], normal[:, 2:3]
    return normalize(torch.cat([c * x - s * y, s * x + c * y, z], dim=1))


def half_turn(sample: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A sample's images and maps (``(C, H, W)`` or ``(B, C, H, W)``) turned by 180°, its normals' (N_x, N_y)
    with them: the same material on the bed the other way round, so a lamp from below the scan line lights
    it from above."""
    out = {k: v.flip(-1).flip(-2) for k, v in sample.items()}
    if "normal" in out:
        n = out["normal"]
        out["normal"] = torch.cat([-n[..., :2, :, :], n[..., 2:, :, :]], dim=-3)
    return out


# ---------------------------------------------------------------------------------------------
# colour
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ColourJitter:
    """Hue shift (turns), saturation, value and contrast factors (torchvision ColorJitter's meaning)."""

    hue: float
    saturation: float
    value: float
    contrast: float


def random_colour_jitter(gen: torch.Generator, cfg: AugmentConfig) -> ColourJitter:
    return ColourJitter(_uniform(gen, (-cfg.hue, cfg.hue)), _uniform(gen, cfg.saturation), _uniform(gen, cfg.value),
                        _uniform(gen, cfg.contrast))


def colour_jitter(images: torch.Tensor, jitter: ColourJitter) -> torch.Tensor:
    """Hue, saturation, value (a gain), contrast (a blend with the mean grey) of ``(B, 3, H, W)`` in [0, 1]."""
    x = kornia.enhance.adjust_hue(images.clamp(0.0, 1.0), 2.0 * math.pi * jitter.hue)
    x = kornia.enhance.adjust_saturation(x, jitter.saturation)
    x = (x * jitter.value).clamp(0.0, 1.0)
    return kornia.enhance.adjust_contrast_with_mean_subtraction(x, jitter.contrast).clamp(0.0, 1.0)


# ---------------------------------------------------------------------------------------------
# degradations of the input
# ---------------------------------------------------------------------------------------------
def gaussian_blur(images: torch.Tensor, sigma: float) -> torch.Tensor:
    """Gaussian blur with a kernel of 2⌈3σ⌉ + 1 (at most the image side minus one, odd), reflected borders."""
    side = min(images.shape[-2:])
    k = min(2 * math.ceil(3.0 * sigma) + 1, side - 1 if side % 2 == 0 else side - 2)
    return kornia.filters.gaussian_blur2d(images, (k, k), (sigma, sigma), border_type="reflect")


def random_erase(images: torch.Tensor, gen: torch.Generator, area: tuple[float, float] = (0.02, 0.33),
                 ratio: tuple[float, float] = (0.3, 3.3)) -> torch.Tensor:
    """Random erasing (Zhong et al.): one box of relative ``area`` and aspect ``ratio`` (log-uniform),
    filled with uniform noise; the same box in every channel."""
    _, _, h, w = images.shape
    a = _uniform(gen, area) * h * w
    r = math.exp(_uniform(gen, (math.log(ratio[0]), math.log(ratio[1]))))
    bh, bw = min(h, max(1, round(math.sqrt(a * r)))), min(w, max(1, round(math.sqrt(a / r))))
    top = int(torch.randint(0, h - bh + 1, (1,), generator=gen))
    left = int(torch.randint(0, w - bw + 1, (1,), generator=gen))
    out = images.clone()
    out[..., top:top + bh, left:left + bw] = torch.rand(out[..., top:top + bh, left:left + bw].shape, generator=gen)
    return out


def degrade(images: torch.Tensor, gen: torch.Generator, cfg: AugmentConfig) -> torch.Tensor:
    """Blur, noise and erasing of a network input, each with its probability."""
    x = images
    coins = torch.rand(3, generator=gen).tolist()
    if coins[0] < cfg.blur_p:
        x = gaussian_blur(x, _uniform(gen, cfg.blur_sigma))
    if coins[1] < cfg.noise_p:
        x = x + cfg.noise_sigma * torch.randn(x.shape, generator=gen)
    if coins[2] < cfg.erase_p:
        x = random_erase(x, gen)
    return x


# ---------------------------------------------------------------------------------------------
# one sample
# ---------------------------------------------------------------------------------------------
def augment_sample(sample: dict[str, torch.Tensor], cfg: AugmentConfig, gen: torch.Generator,
                   native_ppi: float) -> dict[str, torch.Tensor]:
    """Augment one sample of ``(C, H, W)`` tensors (module docstring); returns ``(C, crop, crop)`` tensors.

    Keys other than :data:`SCAN_KEYS` and :data:`MAP_KEYS` are refused (they would escape the geometry).
    """
    unknown = set(sample) - set(SCAN_KEYS) - set(MAP_KEYS)
    if unknown:
        raise KeyError(f"augment_sample does not know how to transform {sorted(unknown)}")
    keys = list(sample)
    h, w = sample[keys[0]].shape[-2:]
    geometry = random_geometry(gen, (h, w), cfg, native_ppi)
    jitter = random_colour_jitter(gen, cfg)
    stacked = warp(torch.cat([sample[k] for k in keys]).unsqueeze(0), geometry, cfg.crop)
    out, c = {}, 0
    for k in keys:
        n = sample[k].shape[0]
        out[k] = stacked[:, c:c + n]
        c += n
    if "normal" in out:
        out["normal"] = rotate_normals(out["normal"], geometry.angle_deg)
    for k in SCAN_KEYS:
        if k in out:
            out[k] = colour_jitter(out[k], jitter)
    for k in INPUT_KEYS:
        if k in out:
            out[k] = degrade(out[k], gen, cfg)
    for k in MAP_KEYS:
        if k in out and k != "normal":
            out[k] = out[k].clamp(0.0, 1.0)
    return {k: v[0] for k, v in out.items()}


# ---------------------------------------------------------------------------------------------
# CutMix for the discriminator
# ---------------------------------------------------------------------------------------------
def cutmix_mask(height: int, width: int, gen: torch.Generator) -> torch.Tensor:
    """One CutMix mask ``(1, H, W)`` (Yun et al. 2019, as Schonfeld et al. use it): 1 outside a box, 0 inside,
    flipped with probability ½.

    λ ~ Beta(1, 1) = U(0, 1); the box is W√(1−λ) x H√(1−λ) at a uniform centre, clipped to the image.
    """
    lam, cy, cx, flip = torch.rand(4, generator=gen).tolist()
    bh, bw = height * math.sqrt(1.0 - lam), width * math.sqrt(1.0 - lam)
    cy, cx = cy * height, cx * width
    top, bottom = round(max(0.0, cy - bh / 2)), round(min(float(height), cy + bh / 2))
    left, right = round(max(0.0, cx - bw / 2)), round(min(float(width), cx + bw / 2))
    mask = torch.ones(1, height, width)
    mask[:, top:bottom, left:right] = 0.0
    return 1.0 - mask if flip < 0.5 else mask


def cutmix_masks(indices: torch.Tensor, height: int, width: int, seed: int, step: int) -> torch.Tensor:
    """Masks ``(B, 1, H, W)`` for the samples of data-set ``indices`` at ``step``."""
    return torch.stack([cutmix_mask(height, width, sample_generator(seed, step, int(i))) for i in indices])


def cutmix_coin(seed: int, step: int, probability: float) -> bool:
    """Whether CutMix is applied at ``step``: one draw per step, identical on every rank."""
    gen = torch.Generator().manual_seed((seed * 7_919 + step) % 2**63 + 1)
    return bool(torch.rand(1, generator=gen).item() < probability)
