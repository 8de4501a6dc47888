"""Image operations shared by the methods: wide Gaussian blurs, local mean and deviation, hole filling
(:func:`push_pull_fill`), undoing a JPEG's chroma subsampling (:func:`guided_chroma_upsampling`), an
edge-preserving smoothing of the chromaticity (:func:`smooth_chromaticity`) and an unsharp mask (:func:`unsharpen`),
and the guessed diffuse map of the per-photo GAN (EGSR 2020, paper eq. 4-7), which the heuristic method also builds
on.

The paper normalises the linear photo X by a strong local mean and standard deviation (after
[AAL16]) and uses the result as the target of the diffuse map:

    X_mean = blur(X)                                   (5)
    X_sigma = sqrt(blur((X - X_mean)^2))               (6)
    X* = (X - X_mean) / (X_sigma + 1e-4)               (4)
    guessed rho_d = X*                                 (7)

As in the authors' code, this is computed once on the *whole* linear image, blur is a 101 x 101
Gaussian with sigma = 101 (close to a box filter) and **zero padding**, and X* is then min-max rescaled
to [0, 1] per image and channel. Zero padding darkens X_mean within half a kernel of the border, so
the guess is brighter there; ``border="zeros"`` keeps that behaviour, ``border="normalized"`` divides
by the blurred all-ones image instead (a true local mean up to the border), for callers that want a
guess without the border artefact.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from kornia.filters import joint_bilateral_blur

from matforge.errors import UserError

#: The paper code's blur: a 101 x 101 Gaussian with sigma = 101.
PAPER_KERNEL_SIZE = 101
PAPER_SIGMA = 101.0

#: Added to X_sigma in eq. 4 so flat regions do not divide by zero.
SIGMA_EPS = 1e-4

BORDERS = ("zeros", "normalized")

#: Kernels longer than this are applied through the FFT (faster, same result up to rounding).
FFT_TAPS = 31


def _check(image: torch.Tensor, kernel_size: int, sigma: float, border: str) -> None:
    if not isinstance(image, torch.Tensor) or image.dim() != 4:
        shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
        raise UserError(f"the image must be a (B, C, H, W) tensor, got {shape}")
    if not image.is_floating_point():
        raise UserError(f"the image must be floating point (linear values), got {image.dtype}")
    if not isinstance(kernel_size, int) or kernel_size < 1 or kernel_size % 2 == 0:
        raise UserError(f"kernel_size must be a positive odd integer, got {kernel_size!r}")
    if not sigma > 0:
        raise UserError(f"sigma must be positive, got {sigma!r}")
    if border not in BORDERS:
        raise UserError(f"border must be one of {', '.join(BORDERS)}, got {border!r}")


def gaussian_kernel1d(kernel_size: int, sigma: float, *, dtype=torch.float32, device=None) -> torch.Tensor:
    """A ``kernel_size``-tap Gaussian of standard deviation ``sigma``, centred, summing to 1."""
    t = torch.arange(kernel_size, dtype=dtype, device=device) - (kernel_size - 1) / 2.0
    g = torch.exp(-0.5 * (t / sigma) ** 2)
    return g / g.sum()


def _blur_rows(x: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
    """Correlate every row of ``(..., W)`` with the symmetric 1-D kernel ``g``, zero padding.

    Long kernels go through the FFT (a linear convolution: the rows are zero-padded to W + k - 1, so
    nothing wraps around), short ones through :func:`torch.nn.functional.conv1d`; both give the same
    numbers up to rounding.
    """
    shape, k = x.shape, g.numel()
    if k > FFT_TAPS:
        n = shape[-1] + k - 1
        full = torch.fft.irfft(torch.fft.rfft(x, n=n) * torch.fft.rfft(g, n=n), n=n)
        return full[..., k // 2: k // 2 + shape[-1]]
    rows = x.reshape(-1, 1, shape[-1])
    return F.conv1d(rows, g.view(1, 1, -1), padding=k // 2).view(shape)


def blur(image: torch.Tensor, kernel_size: int = PAPER_KERNEL_SIZE, sigma: float = PAPER_SIGMA,
         border: str = "zeros") -> torch.Tensor:
    """Separable Gaussian blur of ``(B, C, H, W)`` with zero padding (the paper's), same shape out.

    The kernel is normalised to sum 1 over its ``kernel_size`` taps; kernels larger than the image are
    allowed. Two 1-D passes over all rows (the second on the transposed image) cost 2k instead of k²
    multiply-adds per pixel, or O(log(W + k)) with the FFT that kernels longer than
    :data:`FFT_TAPS` use; as single large calls they stay fast on a shared CPU, where kornia's
    per-tap loop and a 1 x k ``conv2d`` are several times slower. ``border="normalized"`` divides by
    the blur of an all-ones image, so the border is averaged over the pixels that exist.
    """
    _check(image, kernel_size, sigma, border)
    h, w = image.shape[-2:]
    g = gaussian_kernel1d(kernel_size, float(sigma), dtype=image.dtype, device=image.device)
    x = _blur_rows(image, g)
    out = _blur_rows(x.transpose(-1, -2).contiguous(), g).transpose(-1, -2)
    if border == "normalized":
        # The blurred all-ones image is separable too: the outer product of two blurred ones vectors.
        ones_h = _blur_rows(image.new_ones(h), g).view(h, 1)
        ones_w = _blur_rows(image.new_ones(w), g).view(1, w)
        out = out / (ones_h * ones_w)
    return out


def local_statistics(linear_image: torch.Tensor, kernel_size: int = PAPER_KERNEL_SIZE,
                     sigma: float = PAPER_SIGMA, border: str = "zeros") -> tuple[torch.Tensor, torch.Tensor]:
    """X_mean (eq. 5) and X_sigma (eq. 6) of a ``(B, C, H, W)`` image, each the same shape."""
    mean = blur(linear_image, kernel_size, sigma, border)
    centred = linear_image - mean
    # Rounding can push the blurred square a hair below zero; sqrt needs it non-negative.
    std = torch.sqrt(blur(centred * centred, kernel_size, sigma, border).clamp_min(0.0))
    return mean, std


def normalized_image(linear_image: torch.Tensor, kernel_size: int = PAPER_KERNEL_SIZE,
                     sigma: float = PAPER_SIGMA, border: str = "zeros") -> torch.Tensor:
    """X* of eq. 4 for a linear ``(B, C, H, W)`` image: the local z-score, same shape, unbounded."""
    mean, std = local_statistics(linear_image, kernel_size, sigma, border)
    return (linear_image - mean) / (std + SIGMA_EPS)


def minmax_per_channel(x: torch.Tensor) -> torch.Tensor:
    """Rescale each image and channel of ``(B, C, H, W)`` to [0, 1]; a constant channel becomes 0."""
    lo = x.amin(dim=(-2, -1), keepdim=True)
    hi = x.amax(dim=(-2, -1), keepdim=True)
    return (x - lo) / (hi - lo).clamp_min(1e-12)


def guessed_diffuse(linear_image: torch.Tensor, kernel_size: int = PAPER_KERNEL_SIZE,
                    sigma: float = PAPER_SIGMA, border: str = "zeros") -> torch.Tensor:
    """The guessed diffuse map (eq. 7): X* min-max rescaled to [0, 1] per channel.

    Args:
        linear_image: the *linearised* photo, ``(B, 3, H, W)`` (any channel count works).
        kernel_size, sigma: the Gaussian of eq. 5-6 (the paper: 101 and 101.0).
        border: ``"zeros"`` (the paper's code) or ``"normalized"`` (see the module docstring).

    Returns:
        ``(B, 3, H, W)`` in [0, 1], with minimum 0 and maximum 1 in every non-constant channel.
    """
    return minmax_per_channel(normalized_image(linear_image, kernel_size, sigma, border))


def push_pull_fill(values: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Fill ``values`` ``(B, C, H, W)`` where ``weight`` ``(B, 1, H, W)`` in [0, 1] is low, from where it is high.

    The push-pull of Gortler et al. (1996, "The Lumigraph"): *pull* builds a pyramid of weighted means
    (2 x 2 averages of value x weight over averages of weight, the weight doubled per level and capped at
    1, so that a level counts as known once a quarter of it was); *push* walks back up, each level keeping
    its own mean in proportion to its weight and taking the rest from the coarser level, bilinearly
    upsampled. Holes of any size are filled from their surroundings in O(N); where ``weight`` is 1 the
    values are returned unchanged. Differentiable; an all-zero weight gives zeros.
    """
    if weight.shape[0] != values.shape[0] or weight.shape[1] != 1 or weight.shape[-2:] != values.shape[-2:]:
        raise UserError(f"the weight must be (B, 1, H, W) beside values {tuple(values.shape)}, "
                        f"got {tuple(weight.shape)}")
    weight = weight.clamp(0.0, 1.0)
    if min(values.shape[-2:]) <= 1:
        return values * weight
    w_sum = F.avg_pool2d(weight, 2, ceil_mode=True)
    coarse_values = F.avg_pool2d(values * weight, 2, ceil_mode=True) / w_sum.clamp_min(1e-8)
    coarse = push_pull_fill(coarse_values, (4.0 * w_sum).clamp(max=1.0))
    up = F.interpolate(coarse, size=values.shape[-2:], mode="bilinear", align_corners=False)
    return weight * values + (1.0 - weight) * up


#: The chroma planes' subsampling (rows, columns) of each JPEG sampling scheme.
CHROMA_FACTORS = {"4:4:4": (1, 1), "4:2:2": (1, 2), "4:4:0": (2, 1), "4:2:0": (2, 2)}
#: The guided chroma upsampling's regulariser ε (encoded units squared): below this luma variance in a window
#: the chroma is left as decoded, so that sensor noise and JPEG's ringing in flat regions do not print into it.
CHROMA_EPS = 1e-4


def guided_chroma_upsampling(encoded: torch.Tensor, scheme: str = "4:2:0", radius: int = 1,
                             eps: float = CHROMA_EPS) -> torch.Tensor:
    """Full-resolution colour for an image decoded from subsampled chroma (a JPEG saved 4:2:0, as phones do):
    guided upsampling with the full-resolution luma as guide.

    A JPEG keeps its luma Y at full resolution and its chroma Cb, Cr at half (4:2:0: each 2 × 2 block averaged);
    the decoder interpolates them back, so colour edges finer than two pixels are smeared (a blue-and-white weave
    comes out pale blue). Within a small window colour varies with luma along a line (the colour-lines prior of
    He et al.'s guided filter, TPAMI 2013), so at the chroma's own resolution each window's slope a of Cb against
    the luma averaged as the chroma was is fitted by least squares, and, averaged over the windows and brought to
    full resolution, it carries into the chroma what the same interpolation loses of the luma:
    Cb = Cb_decoded + a · (Y − up(Y_coarse)). Edges that the luma shows come back into the colour; where the luma
    is flat (variance below ``eps``) a → 0 and the chroma stays as decoded.

    Args:
        encoded: ``(B, 3, H, W)`` RGB as the file holds it (encoded, in [0, 1]); the luma is JPEG's (ITU-T T.871).
        scheme: ``"4:2:0"``, ``"4:2:2"`` (columns halved), ``"4:4:0"`` (rows halved: a 4:2:2 file turned by its
            EXIF orientation) or ``"4:4:4"`` (returned unchanged).
        radius: the window's radius in chroma pixels.

    Returns:
        ``(B, 3, H, W)`` in [0, 1]: the same luma, the chroma replaced.
    """
    from kornia.color import rgb_to_ycbcr, ycbcr_to_rgb
    from kornia.filters import box_blur

    if scheme not in CHROMA_FACTORS:
        raise UserError(f"unknown chroma subsampling {scheme!r}; use one of {', '.join(CHROMA_FACTORS)}")
    fy, fx = CHROMA_FACTORS[scheme]
    if (fy, fx) == (1, 1):
        return encoded
    if encoded.dim() != 4 or encoded.shape[1] != 3:
        raise UserError(f"guided chroma upsampling needs (B, 3, H, W) RGB, got {tuple(encoded.shape)}")
    h, w = encoded.shape[-2:]
    ycc = rgb_to_ycbcr(encoded)
    y = ycc[:, :1]
    k = 2 * radius + 1

    def coarse(x: torch.Tensor) -> torch.Tensor:
        return F.avg_pool2d(x, (fy, fx), ceil_mode=True)

    def mean(x: torch.Tensor) -> torch.Tensor:
        return box_blur(x, k, border_type="replicate")

    def up(x: torch.Tensor) -> torch.Tensor:
        return F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)

    y_c, c_c = coarse(y), coarse(ycc[:, 1:])
    mean_y, mean_c = mean(y_c), mean(c_c)
    a = (mean(y_c * c_c) - mean_y * mean_c) / (mean(y_c * y_c) - mean_y * mean_y + eps)
    # what the decoder's interpolation lost of the luma, carried into the chroma along each window's line: the
    # decoded chroma stays wherever a = 0 (flat luma), up to the image's edges
    chroma = ycc[:, 1:] + up(mean(a)) * (y - up(y_c))
    # the change only: the colour transform's round trip then adds nothing where the chroma is left as it was
    out = encoded + ycbcr_to_rgb(torch.cat([y, chroma], dim=1)) - ycbcr_to_rgb(ycc)
    return out.clamp(0.0, 1.0)


#: Border reflected around an image before :func:`unsharpen`'s transform (pixels).
UNSHARPEN_PAD = 32


def unsharpen(encoded: torch.Tensor, amount: float) -> torch.Tensor:
    """The inverse of an unsharp mask y = x + amount · (x − G₁ x) on encoded values ``(B, C, H, W)`` (G₁ a
    Gaussian of σ 1 px; what a scanner's software (``methods.flatbed.scanners.finish``) or a phone's camera app
    applies): in the Fourier domain its transfer 1 + amount · (1 − Ĝ₁) is at least 1, so the division is stable and
    damps the noise added after it rather than amplifying it. The inverse's kernel is a few pixels wide (for amounts
    up to 5, well inside :data:`UNSHARPEN_PAD`), so reflecting that many pixels at the borders keeps the transform's
    wrap-around out, at the image's own size. ``amount`` 0 returns ``encoded``."""
    if amount < 0:
        raise UserError(f"the sharpening amount must be non-negative, got {amount}")
    if amount == 0:
        return encoded
    h, w = encoded.shape[-2:]
    pad = min(UNSHARPEN_PAD, h - 1, w - 1)
    big = F.pad(encoded, (pad, pad, pad, pad), mode="reflect")
    hp, wp = big.shape[-2:]
    fy = torch.fft.fftfreq(hp, device=encoded.device, dtype=encoded.dtype).view(-1, 1)
    fx = torch.fft.rfftfreq(wp, device=encoded.device, dtype=encoded.dtype).view(1, -1)
    blur = torch.exp(-2.0 * math.pi ** 2 * (fy * fy + fx * fx))
    out = torch.fft.irfft2(torch.fft.rfft2(big) / (1.0 + amount * (1.0 - blur)), s=(hp, wp))
    return out[..., pad:pad + h, pad:pad + w].clamp(0.0, 1.0)


def smooth_chromaticity(rgb: torch.Tensor, sigma: float, range_: float) -> torch.Tensor:
    """``rgb`` ``(B, 3, H, W)`` with its intensity r + g + b kept at each pixel and its chromaticity rgb / (r + g + b)
    smoothed by a bilateral filter guided by the log intensity (reach ``sigma`` px, range ``range_``): colour noise
    goes, colour edges that come with an intensity edge stay. ``sigma`` 0 returns ``rgb``."""
    if sigma <= 0:
        return rgb
    intensity = rgb.sum(dim=1, keepdim=True).clamp_min(1e-6)
    k = 2 * math.ceil(3.0 * sigma) + 1
    chroma = joint_bilateral_blur(rgb / intensity, intensity.clamp_min(1e-4).log(), (k, k), range_, (sigma, sigma),
                                  border_type="reflect")
    return (chroma * intensity).clamp(0.0, 1.0)
