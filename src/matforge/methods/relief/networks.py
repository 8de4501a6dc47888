"""The relief U-Net: photo features in, height (in pixel units) out."""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from matforge.materials.maps import height_to_normal

#: Input channels: log shading-normalised RGB (3) and the light's direction in the sample plane (2).
IN_CHANNELS = 5


def _block(c_in: int, c_out: int) -> nn.Sequential:
    groups = 4 if c_out % 4 == 0 else 1
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, padding=1, padding_mode="reflect"), nn.GroupNorm(groups, c_out),
                         nn.SiLU(), nn.Conv2d(c_out, c_out, 3, padding=1, padding_mode="reflect"),
                         nn.GroupNorm(groups, c_out), nn.SiLU())


class ReliefNet(nn.Module):
    """A U-Net with ``len(widths)`` levels; ``forward(x)`` maps ``(B, 5, H, W)`` to a height
    ``(B, 1, H, W)`` in pixel units (its normal is ``height_to_normal(z, 1)``), any H, W."""

    def __init__(self, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.multiple = 2 ** (len(widths) - 1)
        self.down = nn.ModuleList()
        c = IN_CHANNELS
        for w in widths:
            self.down.append(_block(c, w))
            c = w
        self.up = nn.ModuleList(_block(widths[i + 1] + widths[i], widths[i]) for i in reversed(range(len(widths) - 1)))
        self.head = nn.Conv2d(widths[0], 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        ph, pw = (-h) % self.multiple, (-w) % self.multiple
        if ph or pw:
            x = F.pad(x, (0, pw, 0, ph), mode="replicate")
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else F.avg_pool2d(x, 2))
            skips.append(x)
        for block, skip in zip(self.up, reversed(skips[:-1])):
            x = block(torch.cat([F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False), skip], 1))
        return self.head(x)[..., :h, :w]


def predicted_normal(height: torch.Tensor) -> torch.Tensor:
    """The normal the stationary fit will give this height (forward differences, scale 1)."""
    return height_to_normal(height, scale=1.0)
