"""The relief prior's height of a flash photo (used as the default capture's starting height)."""

from __future__ import annotations

import copy
import os

import torch
import torch.nn.functional as F

from matforge.methods.relief.data import relief_input
from matforge.methods.relief.model_io import load_model
from matforge.render.flash import PAPER, RenderSettings

#: Photos larger than this (long side) are read at this size and the height enlarged: the network was
#: trained at 128-192 px crops, and its receptive field is a fixed number of pixels.
MAX_SIDE = 512


def learned_height(linear_photo: torch.Tensor, settings: RenderSettings = PAPER, *,
                   model: str | os.PathLike | None = None, max_side: int = MAX_SIDE) -> torch.Tensor:
    """Height ``(1, 1, H, W)`` of one linear flash photo ``(1, 3, H, W)`` in the photo's pixel units
    (its normal map is ``height_to_normal(z, 1)``), zero mean."""
    net = load_model(model)
    if linear_photo.device.type != "cpu":
        # the cached network stays on the CPU; a small copy runs where the photo is
        net = copy.deepcopy(net).to(linear_photo.device)
    _, _, h, w = linear_photo.shape
    f = min(1.0, max_side / max(h, w))
    photo = linear_photo if f == 1.0 else F.interpolate(linear_photo, size=(max(16, round(h * f)), max(16, round(w * f))),
                                                          mode="area")
    with torch.no_grad():
        z = net(relief_input(photo.float(), settings)).to(linear_photo.dtype)
    if f != 1.0:
        # heights are in pixel units: a photo k times larger has k times the height for the same slope
        z = F.interpolate(z, size=(h, w), mode="bilinear", align_corners=False) * (max(h, w) / max(photo.shape[-2:]))
    return z - z.mean()

