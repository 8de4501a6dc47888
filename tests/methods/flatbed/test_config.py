"""Presets and the config round trip."""

from __future__ import annotations

import pytest

from matforge.errors import UserError
from matforge.methods.flatbed.config import PAPER, PRESETS, SHIP, SMALL, TrainConfig, preset


def test_paper_preset_is_the_supplementary():
    """AdamW lr 8e-4 / 4e-3, betas (0.9, 0.99), weight decay 3e-6, batch 46, mixed precision, 256 crops,
    300-1200 PPI, ±10°, the jitter ranges and probabilities, GroupNorm 16, attention 4 x 32, MobileViT
    128/4/3, dropout 0.2, CBAM bottleneck, LPIPS style on."""
    c = PAPER
    assert (c.lr_g, c.lr_d, c.betas, c.weight_decay, c.batch, c.amp) == (8e-4, 4e-3, (0.9, 0.99), 3e-6, 46, True)
    a = c.augment
    assert (a.crop, a.ppi_range, a.rotation_deg, a.hue, a.saturation, a.value, a.contrast) == (
        256, (300.0, 1200.0), 10.0, 0.5, (0.84, 1.16), (0.85, 1.15), (0.9, 1.1))
    assert (a.noise_p, a.noise_sigma, a.erase_p, a.blur_p, a.blur_sigma, a.cutmix_p) == (
        0.25, 0.1, 0.2, 0.5, (0.1, 5.0), 0.5)
    n = c.network
    assert (n.groups, n.heads, n.dim_head, n.vit_dim, n.vit_layers, n.vit_kernel, n.dropout) == (16, 4, 32, 128, 4, 3, 0.2)
    assert c.losses.style == 0.2


def test_small_preset_is_tiny_and_needs_no_weights():
    """The small preset: 64 px crops, batch 2, narrow layers, style loss off; everything else as the paper."""
    assert (SMALL.augment.crop, SMALL.batch, SMALL.losses.style) == (64, 2, 0.0)
    assert max(SMALL.network.widths) <= 32
    assert (SMALL.lr_g, SMALL.lr_d, SMALL.betas, SMALL.losses.angular) == (PAPER.lr_g, PAPER.lr_d, PAPER.betas, 3.0)


def test_ship_preset_trains_on_held_in_seeds():
    """The shipped model's preset: both stages valid, style loss off (no pretrained weights needed), and its
    training materials (seeds seed·100003 + i, i < materials) stay below the benchmark's held-out seeds (10^6 on)."""
    for stage in ("delighting", "estimator"):
        assert preset("ship", stage).stage == stage
    assert SHIP.losses.style == 0.0 and SHIP.augment.crop % SHIP.network.multiple == 0
    assert SHIP.data.seed * 100_003 + SHIP.data.materials - 1 < 10**6


def test_round_trip_and_preset_lookup():
    """to_dict / from_dict rebuild the same frozen config (tuples included); presets take a stage and changes."""
    for cfg in PRESETS.values():
        assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    c = preset("small", "delighting", steps=7)
    assert (c.stage, c.steps) == ("delighting", 7)


def test_bad_options_are_user_errors():
    """Unknown presets or stages, a crop the U-Net cannot take, unknown keys: one-line UserErrors."""
    with pytest.raises(UserError, match="preset"):
        preset("huge")
    with pytest.raises(UserError, match="stage"):
        SMALL.replace(stage="relight")
    with pytest.raises(UserError, match="multiple"):
        SMALL.replace(augment=SMALL.augment.__class__(crop=60))
    with pytest.raises(UserError, match="unknown"):
        TrainConfig.from_dict({"batchsize": 3})
