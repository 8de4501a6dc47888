"""The SVBSDF estimator (supplementary Sec. 2.2, Fig. 2) and the normals' elliptical-grid parameterisation.

One shared U-Net encoder (:class:`~.generators.UNetEncoder`) and one decoder per map — normal,
specular, roughness, opacity, transmittance — each ending in a pixel-wise MLP with dropout. The
albedo is not estimated here: it comes from the delighting model (:func:`albedo_from_delit`).

Normals (Fig. 6, "elliptical grid mapping and polar θ, ϕ coordinates"): the normal decoder ends in
tanh, a point (x, y) of the square (-1, 1)², mapped to the unit disc by Fong's (2015) elliptical grid
mapping

    u = x √(1 − y²/2),   v = y √(1 − x²/2),

and lifted to the hemisphere, N = (u, v, √(1 − u² − v²)) (OpenGL: x right, y up, z out of the
surface). Every tanh output is a valid normal; the square's edges map to the horizon. The polar
angles θ = arccos N_z, φ = atan2(N_y, N_x) describe the same normal (:func:`polar_angles`).

Input: the directional scan and an albedo image (``(B, 6, H, W)``, both scanner-encoded in [0, 1]);
the albedo image is the delighting model's output (or, with ``albedo_input="simulated"``, the
simulated diffuse scan). A model trained with ``backlit_p`` > 0 takes four more channels
(:func:`estimator_input`): the back-lit scan (the sample lit from below; light passes straight through
holes) and a flag, 1 where it was given, 0 (with zeros for the scan) where it was not.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn

from matforge.errors import UserError
from matforge.imaging import push_pull_fill
from matforge.methods.flatbed.blocks import orthogonal_init_
from matforge.methods.flatbed.config import NetworkConfig
from matforge.methods.flatbed.generators import UNetDecoder, UNetEncoder, pad_to_multiple

#: Channels of each decoder's raw output (the normal decoder gives the square point (x, y)).
DECODER_CHANNELS = {"normal": 2, "specular": 1, "roughness": 1, "opacity": 1, "transmittance": 1}

#: Channels of :func:`discriminator_input`: scan (3), normal (3), specular, roughness, opacity, transmittance.
DISCRIMINATOR_CHANNELS = 10

#: Below this estimated opacity the albedo is not divided by it (the pixel is a hole).
MIN_OPACITY = 0.05
#: A = I_d^γ / O is trusted from the scan's 90th opacity percentile (at most this) down to three quarters of
#: that; below, the albedo is blended with the surrounding material's (:func:`albedo_from_delit`).
TRUSTED_OPACITY = 0.8


def square_to_disc(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Elliptical grid mapping (Fong 2015) of the square [-1, 1]² onto the unit disc."""
    u = x * torch.sqrt((1.0 - 0.5 * y * y).clamp_min(0.0))
    v = y * torch.sqrt((1.0 - 0.5 * x * x).clamp_min(0.0))
    return u, v


def disc_to_square(u: torch.Tensor, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of :func:`square_to_disc`:
    x = ½√(2 + u² − v² + 2√2 u) − ½√(2 + u² − v² − 2√2 u), y likewise with u and v swapped.

    The difference of square roots cancels near the square's corners: in float32 the round trip is good
    to about 1e-4 there (1e-9 in float64).
    """
    r2 = 2.0 * math.sqrt(2.0)
    a = 2.0 + u * u - v * v
    b = 2.0 - u * u + v * v
    x = 0.5 * torch.sqrt((a + r2 * u).clamp_min(0.0)) - 0.5 * torch.sqrt((a - r2 * u).clamp_min(0.0))
    y = 0.5 * torch.sqrt((b + r2 * v).clamp_min(0.0)) - 0.5 * torch.sqrt((b - r2 * v).clamp_min(0.0))
    return x, y


def normal_from_square(square: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Unit normals ``(B, 3, H, W)`` from square points ``(B, 2, H, W)`` in [-1, 1]² (module docstring)."""
    u, v = square_to_disc(square[:, 0:1], square[:, 1:2])
    z = torch.sqrt((1.0 - u * u - v * v).clamp_min(eps))
    return torch.cat([u, v, z], dim=1)


def square_from_normal(normal: torch.Tensor) -> torch.Tensor:
    """Square points ``(B, 2, H, W)`` of unit normals (the inverse of :func:`normal_from_square` for z ≥ 0)."""
    x, y = disc_to_square(normal[:, 0:1], normal[:, 1:2])
    return torch.cat([x, y], dim=1)


def polar_angles(normal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """θ = arccos N_z (from the surface normal, [0, π/2]) and φ = atan2(N_y, N_x) ((-π, π]), each ``(B, 1, H, W)``."""
    theta = torch.arccos(normal[:, 2:3].clamp(-1.0, 1.0))
    phi = torch.atan2(normal[:, 1:2], normal[:, 0:1])
    return theta, phi


class SVBSDFEstimator(nn.Module):
    """Fig. 2: shared encoder, one decoder + pixel-wise MLP per map.

    ``forward(x)`` with ``x`` ``(B, in_channels, H, W)`` (any size) returns a dict of ``(B, C, H, W)``
    maps: ``normal`` (unit, 3), ``specular``, ``roughness``, ``opacity``, ``transmittance`` (sigmoid,
    in (0, 1), 1 channel each) and ``normal_square`` (the tanh output, 2).
    """

    def __init__(self, cfg: NetworkConfig, in_channels: int = 6) -> None:
        super().__init__()
        self.multiple = cfg.multiple
        self.encoder = UNetEncoder(in_channels, cfg)
        self.decoders = nn.ModuleDict({name: UNetDecoder(c, cfg, pixel_mlp=True) for name, c in DECODER_CHANNELS.items()})

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        x, (h, w) = pad_to_multiple(x, self.multiple)
        feats = self.encoder(x)
        out = {}
        for name, decoder in self.decoders.items():
            raw = decoder(feats)[..., :h, :w]
            if name == "normal":
                out["normal_square"] = torch.tanh(raw)
                out["normal"] = normal_from_square(out["normal_square"].float())
            else:
                out[name] = torch.sigmoid(raw)
        return out


def build_estimator(cfg: NetworkConfig, in_channels: int = 6) -> SVBSDFEstimator:
    """An orthogonally initialised :class:`SVBSDFEstimator` (supplementary Sec. 2.2)."""
    return orthogonal_init_(SVBSDFEstimator(cfg, in_channels))


#: The refusal of a back-lit scan by a model trained without them.
NO_BACKLIT = ("this flatbed model was trained without back-lit scans and cannot use one; leave the back-lit scan "
              "out or use a model trained with backlit_p > 0 (the ship preset)")


def estimator_input(scan: torch.Tensor, albedo: torch.Tensor, backlit: torch.Tensor | None = None, *,
                    takes_backlit: bool = False, given: torch.Tensor | None = None) -> torch.Tensor:
    """The estimator's input: directional scan and albedo image, both in [0, 1] (``(B, 6, H, W)``), and,
    for a model that ``takes_backlit``, the back-lit scan and its flag (``(B, 10, H, W)``).

    ``given`` ``(B,)`` (bool) says which samples' back-lit scans count (default: all of them when
    ``backlit`` is given, none when it is None); the others get zeros and flag 0.
    """
    if not takes_backlit:
        if backlit is not None:
            raise UserError(NO_BACKLIT)
        return torch.cat([scan, albedo], dim=1)
    b = scan.shape[0]
    if backlit is None:
        backlit, given = torch.zeros_like(scan), torch.zeros(b, dtype=torch.bool, device=scan.device)
    elif given is None:
        given = torch.ones(b, dtype=torch.bool, device=scan.device)
    flag = given.to(scan.dtype).view(b, 1, 1, 1)
    return torch.cat([scan, albedo, backlit * flag, flag.expand(b, 1, *scan.shape[-2:])], dim=1)


def albedo_from_delit(delit: torch.Tensor, opacity: torch.Tensor, gamma: float) -> torch.Tensor:
    """Linear diffuse albedo A from the delighting output.

    The simulated diffuse scan is (O · A + specular haze)^(1/γ) of the reference scanner
    (:data:`~.scanners.DIFFUSE_REFERENCE`), so A ≈ delit^γ / O where the layer is opaque. In a hole the
    albedo is not observed at all, and where the layer is much thinner than the scan's opaque parts (holes
    and their rims) the division amplifies whatever the delit scan still shows of the lid; there the
    albedo is the surrounding material's, filled in by :func:`~matforge.imaging.push_pull_fill`. The
    confidence in the division rises smoothly from 0 at three quarters of the trusted opacity T to 1 at T,
    the scan's 90th opacity percentile but at most :data:`TRUSTED_OPACITY`: relative, so that a layer that
    is thin everywhere (a veil) keeps its own albedo. The lid can only add light to what the delit scan shows, so
    the fill only ever lowers the division's albedo: where the division is darker than the surroundings
    (holes over a black lid), O · A stays what the scan shows. Clamped to [0, 1].
    """
    return albedo_over_opacity(delit.clamp(0.0, 1.0) ** gamma, opacity)


def albedo_over_opacity(linear: torch.Tensor, opacity: torch.Tensor) -> torch.Tensor:
    """:func:`albedo_from_delit`'s A = linear / Ô with the fill where the opacity is low, for an image that is
    already linear (a scan linearised by a scanner calibration, :mod:`~.calibration`)."""
    direct = (linear / opacity.clamp_min(MIN_OPACITY)).clamp(0.0, 1.0)
    step = max(1, round((opacity.numel() / 2 ** 20) ** 0.5))    # torch.quantile takes at most 2^24 values
    trusted = opacity[..., ::step, ::step].flatten(1).quantile(0.9, dim=1).clamp(2 * MIN_OPACITY, TRUSTED_OPACITY)
    t = ((opacity / trusted.view(-1, 1, 1, 1) - 0.75) / 0.25).clamp(0.0, 1.0)
    confidence = t * t * (3.0 - 2.0 * t)
    if bool((confidence >= 1.0).all()):
        return direct
    return torch.minimum(direct, push_pull_fill(direct, confidence)).clamp(0.0, 1.0)


def discriminator_input(scan: torch.Tensor, maps: dict[str, torch.Tensor]) -> torch.Tensor:
    """What the U-Net discriminator judges: the scan and the maps, ``(B, 10, H, W)`` in [-1, 1].

    The discriminator is conditional (pix2pix-style): real and fake maps come with the same scan, so a
    CutMix of the two stays consistent with it.
    """
    parts = [2.0 * scan - 1.0, maps["normal"]]
    parts += [2.0 * maps[k] - 1.0 for k in ("specular", "roughness", "opacity", "transmittance")]
    return torch.cat([p.float() for p in parts], dim=1)
