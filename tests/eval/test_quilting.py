"""Image quilting (Efros & Freeman 2001) in :mod:`matforge.quilting`."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from matforge.errors import UserError
from matforge.quilting import _min_cut, quilt


def test_min_cut_follows_the_cheapest_connected_path():
    """The dynamic programme finds the zero-cost path that moves by at most one column per row, and not
    the cheaper-looking but disconnected column."""
    err = np.full((5, 4), 5.0)
    path = [0, 1, 2, 2, 3]
    for r, c in enumerate(path):
        err[r, c] = 0.0
    err[:, 0] = np.where(np.arange(5) == 0, 0.0, 1.0)
    assert _min_cut(err).tolist() == path


def test_output_pixels_are_copies_of_input_pixels():
    """Quilting pastes input blocks: every output value occurs in the input, and the output has the
    requested size."""
    gen = torch.Generator().manual_seed(0)
    tex = torch.randperm(48 * 48, generator=gen).double().view(1, 48, 48)
    out = quilt(tex, (70, 90), block=16, seed=3)
    assert tuple(out.shape) == (1, 70, 90)
    assert bool(torch.isin(out, tex).all())


def test_periodic_input_gives_a_seamless_periodic_output():
    """For an input of period 8 and zero tolerance every overlap can be matched exactly, so the output
    continues the pattern: it is periodic with period 8 everywhere (no visible cut)."""
    y, x = torch.meshgrid(torch.arange(64, dtype=torch.float64) % 8, torch.arange(64, dtype=torch.float64) % 8,
                          indexing="ij")
    tex = torch.stack([torch.sin(2 * math.pi * x / 8) + 0.5 * torch.cos(2 * math.pi * y / 8),
                       torch.cos(2 * math.pi * (x + y) / 8)])
    out = quilt(tex, 120, block=16, overlap=4, tolerance=0.0, seed=1)
    assert torch.allclose(out[:, :, 8:], out[:, :, :-8], atol=1e-9)
    assert torch.allclose(out[:, 8:, :], out[:, :-8, :], atol=1e-9)


def test_seeded_and_batched_layout():
    """The same seed gives the same output, another seed another one; (1, C, H, W) in gives (1, C, H', W')."""
    tex = torch.rand(1, 3, 40, 40, generator=torch.Generator().manual_seed(2))
    a = quilt(tex, 64, block=12, seed=5)
    assert tuple(a.shape) == (1, 3, 64, 64) and a.dtype == tex.dtype
    assert torch.equal(a, quilt(tex, 64, block=12, seed=5))
    assert not torch.equal(a, quilt(tex, 64, block=12, seed=6))


def test_matched_blocks_hide_the_seams():
    """On a smooth texture, quilting keeps the output's mean neighbour difference within 10 % of the
    input's, while pasting random blocks (tolerance so large that any block qualifies) raises it more."""
    y, x = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
    gen = torch.Generator().manual_seed(0)
    phase = torch.rand(6, generator=gen) * 2 * math.pi
    tex = sum(torch.sin(2 * math.pi * (k + 1) * (x * math.cos(k) + y * math.sin(k)) / 64 + phase[k])
              for k in range(6)).view(1, 64, 64).double()

    def grad(t):
        return float((t[..., 1:] - t[..., :-1]).abs().mean() + (t[..., 1:, :] - t[..., :-1, :]).abs().mean())

    matched = grad(quilt(tex, 128, block=24, seed=0))
    random = grad(quilt(tex, 128, block=24, seed=0, tolerance=1e9))
    assert matched < 1.1 * grad(tex) and matched < random


def test_bad_arguments_are_user_errors():
    """Blocks larger than the input, overlaps not smaller than the block, and batches are refused."""
    tex = torch.rand(1, 20, 20)
    with pytest.raises(UserError, match="block"):
        quilt(tex, 40, block=32)
    with pytest.raises(UserError, match="overlap"):
        quilt(tex, 40, block=8, overlap=8)
    with pytest.raises(UserError, match="one texture"):
        quilt(torch.rand(2, 1, 20, 20), 40, block=8)
