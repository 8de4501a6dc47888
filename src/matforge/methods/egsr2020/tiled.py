"""Exact tiled inference of the EGSR 2020 generator, for outputs larger than memory allows at once.

Why tiling is not trivial
-------------------------
The generator is fully convolutional, but its instance norms normalise with the mean and variance
over the *whole* image, so running tiles independently changes every value. Everything else is
local: once the statistics of every norm are fixed (``InstanceNorm.fixed_stats``), an output pixel
depends only on a window of input pixels (:func:`receptive_reach`), and a tile with a large enough
halo reproduces the whole-image result exactly.

Design: recompute, don't store
------------------------------
The norms are visited in forward order (encoder norm2, norm3, norm4, then the decoders' norm1,
up2, up3 — the same norm of both decoders in one pass). For each, every tile is run (with its halo)
up to that norm, with the statistics of all earlier norms already fixed; the norm's input over the
tile's valid centre is folded into float64 per-channel moments (Chan's pairwise update of count,
mean and sum of squared deviations) and the forward is cut short there. A last pass runs the whole
network per tile and hands the valid centre of the outputs to a ``write`` callback.

Storing each stage's full output instead would save the recomputation but not memory: at the
paper's width a 4096² input makes, per decoder, a 512-channel 1024² map after the first norm
(1 GiB in float16), a 256-channel 2048² one after ``up2`` and a 64-channel 4096² one after ``up3``
(2 GiB each), beyond a 6 GB budget for two decoders. Recomputing keeps the working memory at one
tile's activations whatever the image size, for about 2.8x the arithmetic of one forward (the up2
and up3 passes nearly repeat the decoders) plus the halos' share, (1 + 2 halo / tile)².

Exactness at the borders
------------------------
Tiles lie on a grid aligned to multiples of 4 input pixels (the two stride-2 convolutions and the
nearest-neighbour x2 upsamplings then map tile edges to whole pixels at every level), crops are
clipped to the image, and each crop is run through the unchanged ``SameConv2d`` layers. Where a
crop edge is the image edge, its TensorFlow-'SAME' zero padding is exactly the whole image's (the
padding depends only on kernel, stride and size parity, and every crop side is a multiple of 4);
where it is inside the image, the padding is wrong but only within the halo, which is discarded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
import torch.nn as nn

from matforge.errors import UserError
from matforge.methods.egsr2020.networks import Decoder, Generator, InstanceNorm, tf_same_padding

#: Tile edges are aligned to this many input pixels (two stride-2 convolutions).
ALIGN = 4

#: ``write(top, left, height_rough, diffuse_spec)``: the outputs ``(B, 2, h, w)`` and ``(B, 4, h, w)``
#: (tanh values) of the output pixels ``[top, top + h) x [left, left + w)``.
TileWriter = Callable[[int, int, torch.Tensor, torch.Tensor], None]


# ---------------------------------------------------------------------------------------------
# receptive field
# ---------------------------------------------------------------------------------------------
def _decoders(generator: Generator) -> list[Decoder]:
    return [generator.decoder_nr, generator.decoder_ds] if generator.config.two_stream else [generator.decoder]


def _layer_chain(generator: Generator) -> list[tuple[str, int, int]]:
    """The spatial operations from input to output in forward order: ``("conv", k, s)`` or ``("up", 0, 0)``."""
    enc, dec = generator.encoder, _decoders(generator)[0]
    chain = [("conv", c.kernel_size[0], c.stride[0]) for c in (enc.conv1, enc.conv2, enc.conv3, enc.conv4)]
    chain.append(("conv", dec.conv1.kernel_size[0], dec.conv1.stride[0]))
    for block in (dec.up2, dec.up3, dec.up4):
        if block.upsample:
            chain.append(("up", 0, 0))
        chain += [("conv", c.kernel_size[0], c.stride[0]) for c in (block.conv_a, block.conv_b)]
    return chain


def output_scale(generator: Generator) -> int:
    """Output side / input side: 2, or 1 for the pixel-aligned variant."""
    return 1 if generator.config.pixel_aligned else 2


def receptive_reach(generator: Generator) -> tuple[int, int]:
    """Input pixels an output tile depends on beyond its own input span, ``(before, after)``.

    For a tile whose input span is ``[x0, x1)`` with ``x0`` and ``x1`` multiples of 4, the outputs
    depend (with fixed norm statistics) on input pixels ``[x0 - before, x1 - 1 + after]`` along
    each axis. Found by pulling the interval back through every layer: a convolution with kernel
    k, stride s and 'SAME' padding p before maps output ``[a, b]`` to input ``[s a - p, s b - p + k - 1]``
    (p taken for an even size, which every level of an aligned tile has); a nearest x2 upsampling
    maps ``[a, b]`` to ``[a // 2, b // 2]``. Paper network: (15, 26).
    """
    x0, x1 = 16 * ALIGN, 17 * ALIGN
    scale = output_scale(generator)
    a, b = scale * x0, scale * x1 - 1
    for kind, k, s in reversed(_layer_chain(generator)):
        if kind == "up":
            a, b = a // 2, b // 2
        else:
            p = tf_same_padding(2 * ALIGN, k, s)[0]
            a, b = s * a - p, s * b - p + k - 1
    return x0 - a, b - (x1 - 1)


def required_halo(generator: Generator) -> int:
    """The smallest halo (a multiple of 4 input pixels, the same on every side) giving exact tiles."""
    reach = max(receptive_reach(generator))
    return -(-reach // ALIGN) * ALIGN


# ---------------------------------------------------------------------------------------------
# tiles
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Tile:
    """One tile in input pixels: its valid span ``[top, bottom) x [left, right)`` and the crop around it."""

    top: int
    left: int
    bottom: int
    right: int
    crop_top: int
    crop_left: int
    crop_bottom: int
    crop_right: int

    def crop(self, image: torch.Tensor) -> torch.Tensor:
        return image[..., self.crop_top : self.crop_bottom, self.crop_left : self.crop_right]

    def valid(self, x: torch.Tensor) -> torch.Tensor:
        """The part of an activation of this tile's crop (at any level of the network) over the valid span."""
        crop_h, crop_w = self.crop_bottom - self.crop_top, self.crop_right - self.crop_left
        h, w = x.shape[-2:]
        # every level's size is the crop's times 1/4, 1/2, 1 or 2, and every offset a multiple of 4
        rows = slice((self.top - self.crop_top) * h // crop_h, (self.bottom - self.crop_top) * h // crop_h)
        cols = slice((self.left - self.crop_left) * w // crop_w, (self.right - self.crop_left) * w // crop_w)
        return x[..., rows, cols]


def plan_tiles(height: int, width: int, tile: int, halo: int) -> list[Tile]:
    """Row-major tiles of side ``tile`` (smaller at the bottom and right) covering a ``height x width`` input."""
    for name, v in (("image height", height), ("image width", width), ("tile", tile), ("halo", halo)):
        if v % ALIGN or v < 0:
            raise UserError(f"{name} must be a non-negative multiple of {ALIGN}, got {v}; "
                            "pad the photo with matforge.methods.egsr2020.infer.pad_to_multiple")
    if tile == 0 or height == 0 or width == 0:
        raise UserError(f"tile and image sides must be positive, got tile {tile} for a {height}x{width} image")
    tiles = []
    for top in range(0, height, tile):
        for left in range(0, width, tile):
            bottom, right = min(top + tile, height), min(left + tile, width)
            tiles.append(Tile(top, left, bottom, right, max(top - halo, 0), max(left - halo, 0),
                              min(bottom + halo, height), min(right + halo, width)))
    return tiles


# ---------------------------------------------------------------------------------------------
# whole-image statistics
# ---------------------------------------------------------------------------------------------
class _Moments:
    """Per-(batch, channel) count, mean and sum of squared deviations, merged tile by tile in float64."""

    def __init__(self) -> None:
        self.count = 0
        self.mean: torch.Tensor | None = None
        self.m2: torch.Tensor | None = None

    def add(self, x: torch.Tensor) -> None:
        if x.device.type == "mps":  # no float64 there
            x = x.cpu()
        x = x.double()
        n = x.shape[-2] * x.shape[-1]
        var, mean = torch.var_mean(x, dim=(-2, -1), correction=0)
        m2 = var * n
        if self.mean is None:
            self.count, self.mean, self.m2 = n, mean, m2
            return
        total = self.count + n
        delta = mean - self.mean
        self.mean = self.mean + delta * (n / total)
        self.m2 = self.m2 + m2 + delta * delta * (self.count * n / total)
        self.count = total

    def stats(self, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, biased variance), each ``(B, C, 1, 1)`` float32 on ``device``."""
        var = self.m2 / self.count
        return (self.mean[..., None, None].to(device, torch.float32), var[..., None, None].to(device, torch.float32))


class _Reached(Exception):
    """Raised by an observer to cut a forward short once the norm being measured has seen its input."""


def norm_groups(generator: Generator) -> list[list[InstanceNorm]]:
    """The generator's instance norms in forward order, the same norm of every decoder grouped together."""
    enc, decs = generator.encoder, _decoders(generator)
    return [[enc.norm2], [enc.norm3], [enc.norm4],
            [d.norm1 for d in decs], [d.up2.norm for d in decs], [d.up3.norm for d in decs]]


def _all_norms(generator: Generator) -> list[InstanceNorm]:
    return [m for m in generator.modules() if isinstance(m, InstanceNorm)]


# ---------------------------------------------------------------------------------------------
# the tiled forward
# ---------------------------------------------------------------------------------------------
def _device_of(generator: nn.Module) -> torch.device:
    return next(generator.parameters()).device


def tiled_generate(generator: Generator, photo: torch.Tensor, write: TileWriter, *, tile: int = 512,
                   halo: int | None = None, out_size: tuple[int, int] | None = None, progress=None) -> None:
    """Run ``generator`` on ``photo`` tile by tile, exactly as on the whole image, streaming the outputs.

    Args:
        generator: the (two- or one-stream) generator; it is used on its own device and left as
            found (its norms' ``fixed_stats`` and ``observer`` are reset on return).
        photo: ``(B, 3, H, W)`` linear input, H and W multiples of 4 (see
            :func:`matforge.methods.egsr2020.infer.pad_to_multiple`); may live on the CPU.
        write: receives each tile's outputs, see :data:`TileWriter`; tiles come in row-major order.
        tile: side of a tile in input pixels (a multiple of 4); memory grows with (tile + 2 halo)².
        halo: input pixels added around each tile (a multiple of 4); default and minimum
            :func:`required_halo`.
        out_size: ``(height, width)`` of the output to keep; tiles are clipped to it (default: all
            of ``scale x (H, W)``).
        progress: a :class:`rich.progress.Progress` to report the passes on, or ``None``.
    """
    if photo.dim() != 4 or photo.shape[1] != 3:
        raise UserError(f"photo must have shape (B, 3, H, W), got {tuple(photo.shape)}")
    need = required_halo(generator)
    halo = need if halo is None else halo
    if halo < need:
        raise UserError(f"halo must be at least {need} input pixels for exact tiles, got {halo}")
    height, width = photo.shape[-2:]
    tiles = plan_tiles(height, width, tile, halo)
    scale = output_scale(generator)
    out_h, out_w = out_size if out_size is not None else (scale * height, scale * width)
    device = _device_of(generator)
    groups = norm_groups(generator)
    task = None
    if progress is not None:
        task = progress.add_task("tiled: statistics", total=len(tiles) * (len(groups) + 1))

    def crop(t: Tile) -> torch.Tensor:
        return t.crop(photo).to(device=device, dtype=torch.float32)

    norms = _all_norms(generator)
    try:
        with torch.inference_mode():
            for number, group in enumerate(groups):
                moments = {norm: _Moments() for norm in group}
                for t in tiles:
                    _measure(generator, crop(t), t, group, moments)
                    if task is not None:
                        progress.update(task, advance=1,
                                        description=f"tiled: statistics {number + 1}/{len(groups)}")
                for norm in group:
                    norm.fixed_stats = moments[norm].stats(device)
            for t in tiles:
                height_rough, diffuse_spec = generator(crop(t))
                top, left = scale * t.top, scale * t.left
                h, w = min(scale * t.bottom, out_h) - top, min(scale * t.right, out_w) - left
                if h > 0 and w > 0:
                    write(top, left, t.valid(height_rough)[..., :h, :w], t.valid(diffuse_spec)[..., :h, :w])
                del height_rough, diffuse_spec
                if task is not None:
                    progress.update(task, advance=1, description="tiled: maps")
    finally:
        for norm in norms:
            norm.fixed_stats = None
            norm.observer = None


def _measure(generator: Generator, x: torch.Tensor, t: Tile, group: list[InstanceNorm],
             moments: dict[InstanceNorm, _Moments]) -> None:
    """Run one crop up to the norms of ``group`` and add their inputs over the valid span to ``moments``."""

    def observe(norm: InstanceNorm, inp: torch.Tensor) -> None:
        moments[norm].add(t.valid(inp))
        raise _Reached

    for norm in group:
        norm.observer = observe
    try:
        if group[0] in list(generator.encoder.modules()):
            try:
                generator.encoder(x)
            except _Reached:
                pass
            return
        features = generator.encoder(x)
        for decoder in _decoders(generator):
            try:
                decoder(features)
            except _Reached:
                pass
    finally:
        for norm in group:
            norm.observer = None


__all__ = [
    "ALIGN", "Tile", "TileWriter", "norm_groups", "output_scale", "plan_tiles", "receptive_reach",
    "required_halo", "tiled_generate",
]
