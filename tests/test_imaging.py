"""The shared image operations of :mod:`matforge.imaging` that no single method owns."""

import pytest
import torch

from matforge.errors import UserError
from matforge.imaging import push_pull_fill


def test_push_pull_fills_holes_of_any_size_from_their_surroundings():
    """Known pixels stay as they are; a small and a large hole take the values around them, an odd-sized
    image included."""
    x = torch.linspace(0.0, 1.0, 37).view(1, 1, 1, 37).expand(1, 2, 45, 37).clone()
    w = torch.ones(1, 1, 45, 37)
    w[..., 3:5, 3:5] = 0.0
    w[..., 10:40, 5:30] = 0.0
    holed = x * w + 5.0 * (1 - w)                     # garbage where nothing is known
    out = push_pull_fill(holed, w)
    assert torch.equal(out[w.expand_as(out) == 1], x[w.expand_as(x) == 1])
    assert float((out - x).abs()[..., 3:5, 3:5].max()) < 0.05
    assert float((out - x).abs()[..., 10:40, 5:30].max()) < 0.35 and 0.0 <= float(out.min()) <= float(out.max()) <= 1.0
    assert torch.equal(push_pull_fill(holed, torch.zeros_like(w)), torch.zeros_like(holed))


def test_push_pull_checks_the_weight_shape():
    with pytest.raises(UserError, match="weight"):
        push_pull_fill(torch.zeros(1, 3, 8, 8), torch.ones(1, 3, 8, 8))
