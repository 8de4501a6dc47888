"""Networks of the per-photo GAN (Zhao et al., EGSR 2020), as its published code builds them.

Generator (Sec. 3.1, eq. 2-3): a random, frozen encoder En and two decoders, De_{n,α} (height and
roughness) and De_{ρd,ρs} (diffuse RGB and specular). Discriminator: a PatchGAN giving 16x16 logits
for a 256x256 render. Facts (channel counts, kernel sizes, 'SAME' padding, N(0, 0.02) init, no biases,
pre-activation LeakyReLU 0.2, affine instance norm) are listed in ``shared/spec/egsr2020.md``.

``width`` scales every hidden channel count (1.0 is the paper; the CPU ``fast`` preset uses less).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.methods.egsr2020.residual import check_base

LEAK = 0.2


def tf_same_padding(size: int, kernel: int, stride: int) -> tuple[int, int]:
    """TensorFlow 'SAME' padding (before, after) of one axis: output = ceil(size / stride)."""
    out = -(-size // stride)
    total = max((out - 1) * stride + kernel - size, 0)
    return total // 2, total - total // 2


class SameConv2d(nn.Conv2d):
    """Bias-free convolution with TensorFlow 'SAME' zero padding (asymmetric when TF's is)."""

    def __init__(self, c_in: int, c_out: int, kernel: int, stride: int = 1):
        super().__init__(c_in, c_out, kernel, stride=stride, padding=0, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        k, s = self.kernel_size[0], self.stride[0]
        top, bottom = tf_same_padding(x.shape[-2], k, s)
        left, right = tf_same_padding(x.shape[-1], k, s)
        return super().forward(F.pad(x, (left, right, top, bottom)))


class InstanceNorm(nn.Module):
    """Affine instance norm (eps 1e-5) whose statistics can be fixed from outside.

    Normally the mean and variance are taken over each image's H and W. Exact tiled inference
    (:mod:`matforge.methods.egsr2020.tiled`) first gathers the whole image's statistics and then
    sets ``fixed_stats = (mean, var)`` (each ``(B, C, 1, 1)``) so that tiles are normalised as the
    whole image would be. ``observer``, when set, is called with each input (for streaming statistics).
    """

    def __init__(self, channels: int, eps: float = 1e-5):
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))
        self.fixed_stats: tuple[torch.Tensor, torch.Tensor] | None = None
        self.observer = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.observer is not None:
            self.observer(self, x)
        if self.fixed_stats is None:
            return F.instance_norm(x, weight=self.weight, bias=self.bias, eps=self.eps)
        mean, var = self.fixed_stats
        x = (x - mean) * torch.rsqrt(var + self.eps)
        return x * self.weight.view(1, -1, 1, 1) + self.bias.view(1, -1, 1, 1)


class Encoder(nn.Module):
    """The random encoder En: conv5x5→9, then pre-activated conv3x3→64, 3x3/2→128, 3x3/2→256 with IN."""

    def __init__(self, width: float = 1.0, in_channels: int = 3):
        super().__init__()
        c = [9, ch(64, width), ch(128, width), ch(256, width)]  # the 9-channel stem is kept at every width
        self.conv1 = SameConv2d(in_channels, c[0], 5)
        self.conv2, self.norm2 = SameConv2d(c[0], c[1], 3), InstanceNorm(c[1])
        self.conv3, self.norm3 = SameConv2d(c[1], c[2], 3, stride=2), InstanceNorm(c[2])
        self.conv4, self.norm4 = SameConv2d(c[2], c[3], 3, stride=2), InstanceNorm(c[3])
        self.out_channels = c[3]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.conv1(x)
        x = self.norm2(self.conv2(F.leaky_relu(x, LEAK)))
        x = self.norm3(self.conv3(F.leaky_relu(x, LEAK)))
        return self.norm4(self.conv4(F.leaky_relu(x, LEAK)))


def _phase_taps(k: torch.Tensor, phase: int, dim: int) -> torch.Tensor:
    """Fold a 4-tap kernel axis onto the low-resolution pixels that one output phase of a nearest x2
    upsampling sees: phase 0 sees x[i-1], x[i], x[i+1] with taps (w0, w1 + w2, w3); phase 1 sees
    x[i], x[i+1] with (w0 + w1, w2 + w3). (TF 'SAME' pads a 4x4 conv by 1 before and 2 after.)"""
    w = k.unbind(dim)
    taps = (w[0], w[1] + w[2], w[3]) if phase == 0 else (w[0] + w[1], w[2] + w[3])
    return torch.stack(taps, dim=dim)


def upsample_conv4x4(x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``conv4x4_SAME(nearest_upsample_x2(x))`` computed at the input's resolution, exactly.

    Each of the four output phases (row parity a, column parity b) is a small convolution of ``x``
    with taps summed from ``weight`` (3x3, 3x2, 2x3 or 2x2): 25 taps per 2x2 output block instead of 64,
    and no upsampled copy of ``x``. Zero padding of ``x`` matches zero padding of the upsampled image.
    """
    _, _, h, w = x.shape
    xp = F.pad(x, (1, 1, 1, 1))
    rows = {0: xp[:, :, : h + 2], 1: xp[:, :, 1 : h + 2]}
    phases = []
    for a in (0, 1):
        ka = _phase_taps(weight, a, dim=2)
        pair = []
        for b in (0, 1):
            kab = _phase_taps(ka, b, dim=3)
            src = rows[a][..., : w + 2] if b == 0 else rows[a][..., 1 : w + 2]
            pair.append(F.conv2d(src, kab))
        phases.append(torch.stack(pair, dim=-1))  # (B, C, H, W, 2): column parity last
    out = torch.stack(phases, dim=3)  # (B, C, H, 2, W, 2)
    return out.reshape(out.shape[0], out.shape[1], 2 * h, 2 * w)


class UpBlock(nn.Module):
    """lrelu → nearest x2 (skipped when ``upsample=False``) → conv4x4 → conv4x4 (→ IN unless last).

    The upsampling and the first conv are evaluated together by :func:`upsample_conv4x4`, which gives
    the same numbers as upsampling first (up to float rounding) at 25/64 of the first conv's cost.
    """

    def __init__(self, c_in: int, c_out: int, norm: bool, upsample: bool = True):
        super().__init__()
        self.upsample = upsample
        self.conv_a = SameConv2d(c_in, c_out, 4)
        self.conv_b = SameConv2d(c_out, c_out, 4)
        self.norm = InstanceNorm(c_out) if norm else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.leaky_relu(x, LEAK)
        x = upsample_conv4x4(x, self.conv_a.weight) if self.upsample else self.conv_a(x)
        x = self.conv_b(x)
        return self.norm(x) if self.norm is not None else x


class Decoder(nn.Module):
    """A decoder De: conv3x3→512 + IN, up blocks →256, →64 (IN), → ``out_channels`` then tanh.

    The output is twice the input image's side (adversarial expansion), or the same side when
    ``pixel_aligned`` (Sec. 4.2: the last block does not upsample).
    """

    def __init__(self, in_channels: int, out_channels: int, width: float = 1.0, pixel_aligned: bool = False):
        super().__init__()
        c1, c2, c3 = ch(512, width), ch(256, width), ch(64, width)
        self.conv1, self.norm1 = SameConv2d(in_channels, c1, 3), InstanceNorm(c1)
        self.up2 = UpBlock(c1, c2, norm=True)
        self.up3 = UpBlock(c2, c3, norm=True)
        self.up4 = UpBlock(c3, out_channels, norm=False, upsample=not pixel_aligned)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        x = self.norm1(self.conv1(features))
        return torch.tanh(self.up4(self.up3(self.up2(x))))


class PatchDiscriminator(nn.Module):
    """PatchGAN: conv4x4/2→64; lrelu, conv4x4/2 + IN →128, →256, →512; lrelu, conv4x4/1 →1 logits.

    The sigmoid lives inside the binary cross-entropy (as in the code; the prose's 1x1 conv is absent).
    """

    def __init__(self, width: float = 1.0, in_channels: int = 3):
        super().__init__()
        c = [ch(64, width), ch(128, width), ch(256, width), ch(512, width)]
        self.conv1 = SameConv2d(in_channels, c[0], 4, stride=2)
        self.conv2, self.norm2 = SameConv2d(c[0], c[1], 4, stride=2), InstanceNorm(c[1])
        self.conv3, self.norm3 = SameConv2d(c[1], c[2], 4, stride=2), InstanceNorm(c[2])
        self.conv4, self.norm4 = SameConv2d(c[2], c[3], 4, stride=2), InstanceNorm(c[3])
        self.conv5 = SameConv2d(c[3], 1, 4)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.conv1(x)
        x = self.norm2(self.conv2(F.leaky_relu(x, LEAK)))
        x = self.norm3(self.conv3(F.leaky_relu(x, LEAK)))
        x = self.norm4(self.conv4(F.leaky_relu(x, LEAK)))
        return self.conv5(F.leaky_relu(x, LEAK))


@dataclass(frozen=True)
class NetworkConfig:
    """Architecture options; the defaults are the paper's.

    Attributes:
        width: multiplier of hidden channel counts (1.0 = paper).
        two_stream: two decoders (paper) or one decoder for all six channels (Sec. 4.3 ablation).
        train_encoder: optimise the encoder too (Sec. 4.3 ablation); the paper's is frozen.
        pixel_aligned: output at the input's size (Sec. 4.2) instead of 2x.
        base: ``"none"`` (paper: the decoders output the maps) or ``"heuristic"`` (they output
            corrections of the heuristic method's maps, :mod:`matforge.methods.egsr2020.residual`).
        base_relief: the relief of the heuristic's normals in the base (and in the heuristic guides of
            training), relative to the heuristic's own (``heuristic_maps(relief=...)``; 1 = unchanged,
            0 = flat).
    """

    width: float = 1.0
    two_stream: bool = True
    train_encoder: bool = False
    pixel_aligned: bool = False
    base: str = "none"
    base_relief: float = 1.0

    def __post_init__(self) -> None:
        check_base(self.base)
        if not (isinstance(self.base_relief, (int, float)) and self.base_relief >= 0):
            raise UserError(f"base_relief must be a non-negative number, got {self.base_relief!r}")
        if self.base != "none" and self.pixel_aligned:
            raise UserError("a base is enlarged 2x; it cannot be used with the pixel-aligned (1x) variant")

    def to_dict(self) -> dict:
        return asdict(self)


def ch(channels: int, width: float) -> int:
    """A hidden channel count scaled by ``width`` (at least 4)."""
    return max(4, int(round(channels * width)))


class Generator(nn.Module):
    """The two-stream (or one-stream) generator.

    ``forward(x_c)`` returns ``(height_rough, diffuse_spec)``: tanh outputs in [-1, 1] with 2 and 4
    channels (eq. 2 and 3). With one stream a single 6-channel decoder produces both groups.
    """

    def __init__(self, config: NetworkConfig = NetworkConfig()):
        super().__init__()
        self.config = config
        self.encoder = Encoder(config.width)
        c = self.encoder.out_channels
        if config.two_stream:
            self.decoder_nr = Decoder(c, 2, config.width, config.pixel_aligned)
            self.decoder_ds = Decoder(c, 4, config.width, config.pixel_aligned)
        else:
            self.decoder = Decoder(c, 6, config.width, config.pixel_aligned)
        if not config.train_encoder:
            self.encoder.requires_grad_(False)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """En(x_c); without gradients when the encoder is frozen."""
        if self.config.train_encoder:
            return self.encoder(x)
        with torch.no_grad():
            return self.encoder(x)

    def decode(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.config.two_stream:
            return self.decoder_nr(features), self.decoder_ds(features)
        out = self.decoder(features)
        return out[:, :2], out[:, 2:]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.decode(self.encode(x))

    def zero_output_layers(self) -> None:
        """Zero the decoders' last convolutions: every output is tanh(0) = 0 until they train."""
        decoders = [self.decoder_nr, self.decoder_ds] if self.config.two_stream else [self.decoder]
        with torch.no_grad():
            for d in decoders:
                d.up4.conv_b.weight.zero_()


def init_weights(module: nn.Module, generator: torch.Generator | None = None) -> None:
    """The code's initialisation: conv weights ~ N(0, 0.02); IN scale ~ N(1, 0.02), offset 0."""
    for m in module.modules():
        if isinstance(m, nn.Conv2d):
            with torch.no_grad():
                m.weight.normal_(0.0, 0.02, generator=generator)
        elif isinstance(m, InstanceNorm):
            with torch.no_grad():
                m.weight.normal_(1.0, 0.02, generator=generator)
                m.bias.zero_()


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def input_multiple() -> int:
    """Input sides must be a multiple of this for the output to be exactly 2x (two stride-2 convs)."""
    return 4


__all__ = [
    "Decoder", "Encoder", "Generator", "InstanceNorm", "NetworkConfig", "PatchDiscriminator", "SameConv2d",
    "UpBlock", "count_parameters", "upsample_conv4x4", "init_weights", "input_multiple", "tf_same_padding",
]
