"""The shared image operations of :mod:`matforge.imaging` that no single method owns."""

import numpy as np
import pytest
import torch

from matforge.errors import UserError
from matforge.imaging import guided_chroma_upsampling, push_pull_fill, smooth_chromaticity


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


def _jpeg_420(rgb: np.ndarray, quality: int = 100) -> np.ndarray:
    """``rgb`` (H, W, 3) uint8 through a JPEG with 4:2:0 chroma, decoded."""
    import cv2

    options = [cv2.IMWRITE_JPEG_QUALITY, quality,
               cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420]
    buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), options)[1]
    return np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])


def _tensor(rgb: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(rgb.astype(np.float32) / 255).permute(2, 0, 1).unsqueeze(0)


def test_guided_chroma_upsampling_brings_back_colour_edges_the_luma_shows():
    """A blue-and-white weave of 1-px threads, saved 4:2:0: the decoder's colour is smeared (pale blue everywhere);
    guided by the luma, the colour comes back at least a quarter closer to the original."""
    yy, xx = np.meshgrid(np.arange(64), np.arange(64), indexing="ij")
    weave = ((yy + xx) % 3 == 0)[..., None]
    rgb = np.where(weave, np.array([40, 60, 170]), np.array([235, 235, 230])).astype(np.uint8)
    decoded = _tensor(_jpeg_420(rgb))
    restored = guided_chroma_upsampling(decoded, "4:2:0")
    original = _tensor(rgb)
    err = lambda x: float(((x - original) ** 2).mean().sqrt())  # noqa: E731
    assert err(restored) < 0.75 * err(decoded)


def test_guided_chroma_upsampling_leaves_flat_luma_and_full_chroma_alone():
    """Where the luma is flat the chroma stays as decoded (a colour ramp of one luma comes back unchanged), and a
    4:4:4 image is returned as it is; a 4:4:0 image is a transposed 4:2:2 one."""
    ramp = torch.linspace(0.0, 1.0, 32)
    y = torch.full((1, 1, 32, 32), 0.5)
    cb = (0.5 + 0.3 * (ramp - 0.5)).view(1, 1, 1, 32).expand(1, 1, 32, 32)
    from kornia.color import ycbcr_to_rgb

    colour = ycbcr_to_rgb(torch.cat([y, cb, torch.full_like(y, 0.5)], dim=1)).clamp(0, 1)
    assert torch.allclose(guided_chroma_upsampling(colour, "4:2:0"), colour, atol=1e-5)
    x = torch.rand(1, 3, 16, 24, generator=torch.Generator().manual_seed(0))
    assert guided_chroma_upsampling(x, "4:4:4") is x
    turned = guided_chroma_upsampling(x.transpose(-1, -2).contiguous(), "4:4:0").transpose(-1, -2)
    assert torch.allclose(turned, guided_chroma_upsampling(x, "4:2:2"), atol=1e-5)
    with pytest.raises(UserError, match="chroma subsampling"):
        guided_chroma_upsampling(x, "4:1:1")


def test_smooth_chromaticity_takes_colour_noise_out_and_keeps_intensity_and_colour_edges():
    """A brown and a blue half of different brightness, with colour noise of a dark channel: every pixel keeps its
    r + g + b, the noise's spread falls at least threefold, and the colours on either side of the edge stay within
    0.02 of their own chromaticity (a Gaussian blur of the colour would mix them half and half there)."""
    g = torch.Generator().manual_seed(0)
    brown, blue = torch.tensor([0.30, 0.10, 0.03]), torch.tensor([0.05, 0.08, 0.20])
    left = (torch.arange(64) < 32).view(1, 1, 1, 64)
    clean = torch.where(left, brown.view(1, 3, 1, 1), blue.view(1, 3, 1, 1)).expand(1, 3, 64, 64).clone()
    noisy = clean.clone()
    noisy[:, 2] += 0.01 * torch.randn(64, 64, generator=g)
    out = smooth_chromaticity(noisy, 2.0, 0.1)
    assert torch.allclose(out.sum(dim=1), noisy.sum(dim=1), atol=1e-5)
    chroma = lambda x: x / x.sum(dim=1, keepdim=True)  # noqa: E731
    spread = lambda x: float(chroma(x)[:, :, :, 4:28].std(dim=(-2, -1)).mean())  # noqa: E731
    assert spread(out) < spread(noisy) / 3
    for col, colour in ((31, brown), (32, blue)):
        got = chroma(out)[0, :, 8:56, col].mean(dim=-1)
        assert torch.allclose(got, colour / colour.sum(), rtol=0.0, atol=0.02)
    assert smooth_chromaticity(noisy, 0.0, 0.1) is noisy

