import math

import pytest
import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.imaging import FFT_TAPS, blur, guessed_diffuse, normalized_image


def _dense_blur(x: torch.Tensor, k: int, sigma: float) -> torch.Tensor:
    """Reference: one dense k x k Gaussian correlation with zero padding."""
    t = torch.arange(k, dtype=torch.float64) - (k - 1) / 2
    g = torch.exp(-0.5 * (t / sigma) ** 2)
    g2 = torch.outer(g, g)
    g2 = g2 / g2.sum()
    c = x.shape[1]
    w = g2.expand(c, 1, k, k).to(x.dtype)
    return F.conv2d(x, w, padding=k // 2, groups=c)


def _textured(h: int = 96, w: int = 96) -> tuple[torch.Tensor, torch.Tensor]:
    """A sinusoid texture on a constant colour, under a smooth brightness ramp; returns (image, texture)."""
    yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                            indexing="ij")
    texture = torch.sin(2 * math.pi * xx / 8) * torch.sin(2 * math.pi * yy / 11)
    ramp = 0.2 + 1.6 * (xx + yy) / (h + w)
    colour = torch.tensor([0.5, 0.3, 0.2]).view(1, 3, 1, 1)
    image = colour * (1.0 + 0.3 * texture) * ramp
    return image, texture


def _corr(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.flatten() - a.mean(), b.flatten() - b.mean()
    return float((a * b).sum() / (a.norm() * b.norm()))


def test_range_is_exactly_zero_to_one_per_channel():
    """Every channel of every image of the guess spans exactly [0, 1]."""
    x = torch.rand(2, 3, 40, 50, generator=torch.Generator().manual_seed(0)) ** 2.2
    g = guessed_diffuse(x)
    assert g.shape == x.shape
    assert torch.allclose(g.amin(dim=(-2, -1)), torch.zeros(2, 3), atol=1e-6)
    assert torch.allclose(g.amax(dim=(-2, -1)), torch.ones(2, 3), atol=1e-6)


def test_blur_matches_dense_zero_padded_convolution():
    """The separable blur equals a dense 2-D Gaussian convolution with zero padding (kernel > image)."""
    x = torch.rand(1, 3, 37, 45, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    assert torch.allclose(blur(x), _dense_blur(x, 101, 101.0), atol=1e-5)
    assert torch.allclose(blur(x, 7, 2.0), _dense_blur(x, 7, 2.0), atol=1e-5)


def test_guess_matches_dense_reference_pipeline():
    """Eq. 4-7 with the separable blur equal the same equations computed with dense convolutions."""
    x = torch.rand(1, 3, 33, 33, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    mu = _dense_blur(x, 101, 101.0)
    sd = torch.sqrt(_dense_blur((x - mu) ** 2, 101, 101.0))
    ref = (x - mu) / (sd + 1e-4)
    ref = (ref - ref.amin(dim=(-2, -1), keepdim=True)) / (
        ref.amax(dim=(-2, -1), keepdim=True) - ref.amin(dim=(-2, -1), keepdim=True))
    assert torch.allclose(normalized_image(x), (x - mu) / (sd + 1e-4), atol=1e-5)
    assert torch.allclose(guessed_diffuse(x), ref, atol=1e-5)


def test_zero_padding_darkens_the_border_mean():
    """With zero padding the blurred constant image is darker at the corner than at the centre (as the code)."""
    x = torch.ones(1, 1, 160, 160)
    m = blur(x)
    assert float(m[0, 0, 80, 80]) > 0.99
    assert float(m[0, 0, 0, 0]) < 0.3
    assert torch.allclose(blur(x, border="normalized"), x, atol=1e-5)


def test_guess_removes_a_smooth_brightness_ramp():
    """Under a strong ramp the guess correlates with the texture far better than the raw image does."""
    image, texture = _textured()
    g = guessed_diffuse(image, kernel_size=31, sigma=8.0, border="normalized")
    inner = (slice(None), slice(None), slice(16, -16), slice(16, -16))
    raw = _corr(image[:, 1:2][inner], texture[16:-16, 16:-16])
    guess = _corr(g[:, 1:2][inner], texture[16:-16, 16:-16])
    assert guess > 0.95
    assert guess > raw + 0.3


def test_guess_removes_the_ramp_with_the_paper_blur():
    """With the paper's own 101 / 101 zero-padded blur the guess still tracks the texture better than the image."""
    image, texture = _textured(160, 160)
    g = guessed_diffuse(image)
    inner = (slice(None), slice(None), slice(30, -30), slice(30, -30))
    assert _corr(g[:, 0:1][inner], texture[30:-30, 30:-30]) > _corr(image[:, 0:1][inner], texture[30:-30, 30:-30]) + 0.2


@pytest.mark.parametrize("kwargs", [{"kernel_size": 100}, {"kernel_size": 0}, {"sigma": 0.0}, {"border": "reflect"}])
def test_bad_arguments_raise_user_error(kwargs):
    """Even or non-positive kernels, non-positive sigma and unknown borders are user errors."""
    with pytest.raises(UserError):
        guessed_diffuse(torch.rand(1, 3, 8, 8), **kwargs)


def test_bad_image_raises_user_error():
    """A 3-D or integer image is a user error."""
    with pytest.raises(UserError):
        guessed_diffuse(torch.rand(3, 8, 8))
    with pytest.raises(UserError):
        guessed_diffuse(torch.zeros(1, 3, 8, 8, dtype=torch.uint8))


def test_blur_matches_kornia_constant_border():
    """The blur equals kornia's Gaussian blur with its zero ('constant') border."""
    kornia = pytest.importorskip("kornia")
    x = torch.rand(2, 3, 50, 70, generator=torch.Generator().manual_seed(3))
    ref = kornia.filters.gaussian_blur2d(x, (101, 101), (101.0, 101.0), border_type="constant")
    assert torch.allclose(blur(x), ref, atol=1e-5)


def test_normalized_border_is_a_weighted_mean():
    """With the normalized border, blurring keeps a constant image constant and stays within its range."""
    x = torch.rand(1, 3, 30, 40, generator=torch.Generator().manual_seed(4))
    y = blur(x, 11, 3.0, border="normalized")
    assert torch.allclose(blur(torch.full_like(x, 0.7), 11, 3.0, border="normalized"), torch.full_like(x, 0.7))
    assert float(y.min()) >= float(x.min()) - 1e-6 and float(y.max()) <= float(x.max()) + 1e-6


def test_fft_and_direct_paths_agree():
    """Kernels just below and above the FFT threshold give the dense zero-padded result."""
    x = torch.rand(1, 2, 40, 57, generator=torch.Generator().manual_seed(5))
    for k in (FFT_TAPS, FFT_TAPS + 2, 151):
        assert torch.allclose(blur(x, k, k / 3.0), _dense_blur(x, k, k / 3.0), atol=1e-5), k
