"""Reading a grey scale from an image of it: the steps' reflectances, their mean values, and a curve through them.

A grey scale (the Kodak Q-13 / Q-14 layout by default: :data:`GREY_SCALE_DENSITIES`) is the commonest target of
known reflectances. Both calibrations of the package read one: a scanner's (``methods.flatbed.calibration``, from
its scan) and a camera's (:mod:`matforge.io.camera`, from a photo under even light). Either image is cropped to the
steps, side by side along its width, either end first; :func:`read_steps` locates the steps, takes the mean of each
one's central half over the middle rows, orders them lightest first and keeps those that neither clip nor break
the order. A curve between the steps is interpolated linearly in log-log coordinates (a power law between each
pair of steps, exact for a γ curve) and extended beyond the end steps with the slope of the end three
(:func:`log_log_curve`, :func:`interp_extended`).

**Sharpening.** Along the steps' row-averaged profile, an unsharp mask (radius 1 px, as :func:`~matforge.imaging.
unsharpen` undoes it) adds a · (q − G₁ q) to the encoded profile q of the blurred steps. For each optical blur σ
on a grid, q is the fitted curve applied to the steps blurred by σ, and the amount a that best explains the
profile's detail is a least-squares ratio; the pair with the smallest residual is kept (:func:`fit_sharpening`).
The steps' edges are located in the image itself, so that a hand-cropped strip need not be cut exactly at its
first step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.imaging import UNSHARPEN_PAD, unsharpen

#: Optical densities of the Kodak Q-13 / Q-14 grey scale's 20 steps, nominal: 0.05 to 1.95 in steps of 0.10.
GREY_SCALE_DENSITIES = tuple(round(0.05 + 0.10 * k, 2) for k in range(20))
#: The part of each step's width, centred, whose pixels give its mean (the rest is the edges' blur and overshoot).
STEP_CORE = 0.5
#: Encoded values below which a step is taken as clipped to black, and above which to white.
CLIP_LOW, CLIP_HIGH = 1.5 / 255.0, 253.5 / 255.0
#: Fewest unclipped steps a curve is fitted through.
MIN_STEPS = 4
#: Encoded values are floored here before their logarithm.
MIN_ENCODED = 0.5 / 255.0


def step_reflectances(densities: tuple[float, ...] | list[float]) -> torch.Tensor:
    """Reflectance 10^−D of each step, ``(K,)`` float64."""
    d = torch.as_tensor(list(densities), dtype=torch.float64)
    if d.dim() != 1 or len(d) < MIN_STEPS or not bool(torch.isfinite(d).all()) or bool((d < 0).any()):
        raise UserError(f"a grey scale needs at least {MIN_STEPS} non-negative step densities (--densities), got "
                        f"{list(densities)}")
    return 10.0 ** (-d)


def step_edges(width: int, steps: int) -> torch.Tensor:
    """The nominal boundaries of ``steps`` equal steps across ``width`` pixels, ``(steps + 1,)`` in pixels."""
    return torch.linspace(0.0, float(width), steps + 1, dtype=torch.float64)


def step_means(profile: torch.Tensor, edges: torch.Tensor, image: str = "scan") -> torch.Tensor:
    """Each step's mean over the central :data:`STEP_CORE` of its width, ``(K, C)`` from a profile ``(C, W)``."""
    out = []
    for a, b in zip(edges[:-1].tolist(), edges[1:].tolist()):
        pad = 0.5 * (1.0 - STEP_CORE) * (b - a)
        lo, hi = math.ceil(a + pad), math.floor(b - pad)
        if hi <= lo:
            raise UserError(f"the grey scale's steps are too narrow in this {image} (fewer than 4 pixels each): "
                            "take it at a higher resolution")
        out.append(profile[:, lo:hi].mean(1))
    return torch.stack(out)


def interp_extended(x: torch.Tensor, xs: torch.Tensor, ys: torch.Tensor, lo: float, hi: float) -> torch.Tensor:
    """Piecewise-linear ``ys(xs)`` at ``x`` (``xs`` ascending), extended with slope ``lo`` below and ``hi`` above."""
    i = torch.searchsorted(xs, x.contiguous()).clamp(1, len(xs) - 1)
    x0, x1, y0, y1 = xs[i - 1], xs[i], ys[i - 1], ys[i]
    inner = y0 + (x - x0) * (y1 - y0) / (x1 - x0)
    return torch.where(x < xs[0], ys[0] + lo * (x - xs[0]), torch.where(x > xs[-1], ys[-1] + hi * (x - xs[-1]), inner))


def end_slope(xs: torch.Tensor, ys: torch.Tensor) -> float:
    """The least-squares slope of three points."""
    xc, yc = xs - xs.mean(), ys - ys.mean()
    return float((xc * yc).sum() / (xc * xc).sum().clamp_min(1e-12))


def log_log_curve(encoded: tuple[float, ...], reflectance: tuple[float, ...], dtype: torch.dtype = torch.float64
                  ) -> tuple[torch.Tensor, torch.Tensor, float, float]:
    """One curve through ascending steps: log encoded values, log reflectances and the end slopes below and above
    them (the arguments of :func:`interp_extended`)."""
    x = torch.tensor(encoded, dtype=torch.float64).log()
    y = torch.tensor(reflectance, dtype=torch.float64).log()
    return x.to(dtype), y.to(dtype), end_slope(x[:3], y[:3]), end_slope(x[-3:], y[-3:])


class Curves(Protocol):
    """Tone curves fitted to a grey scale's steps (a scanner's or a camera's calibration): encoded values of
    ``(B, 3, H, W)`` to light and back."""

    def linearise(self, encoded: torch.Tensor) -> torch.Tensor: ...

    def encode(self, linear: torch.Tensor) -> torch.Tensor: ...


@dataclass(frozen=True)
class GreySteps:
    """A grey scale read from an image by :func:`read_steps`.

    Attributes:
        profile: the middle rows' mean, ``(3, W)`` float64, lightest step first.
        edges: the steps' nominal boundaries across the width, ``(K + 1,)``.
        means: each step's mean value, ``(K, 3)``, lightest first.
        reflectance: each step's reflectance, ``(K,)``, lightest first.
        kept: the steps a curve goes through (unclipped, each darker than the last kept one in every channel),
            lightest first.
    """

    profile: torch.Tensor
    edges: torch.Tensor
    means: torch.Tensor
    reflectance: torch.Tensor
    kept: tuple[int, ...]

    def ascending(self) -> tuple[tuple[tuple[float, ...], ...], tuple[float, ...]]:
        """The kept steps darkest first: per channel their mean values, and their reflectances."""
        order = list(reversed(self.kept))
        return (tuple(tuple(float(self.means[i, c]) for i in order) for c in range(3)),
                tuple(float(self.reflectance[i]) for i in order))


def read_steps(image: torch.Tensor, densities: tuple[float, ...] | list[float] = GREY_SCALE_DENSITIES,
               what: str = "scan") -> GreySteps:
    """The grey scale of ``densities`` (in any order) in ``image`` ``(1, 3, H, W)`` (encoded, in [0, 1]), cropped
    to its steps, side by side along the width, either end first (module docstring). ``what`` names the image in
    the one-line errors for a crop whose steps do not darken one after another."""
    if image.dim() != 4 or image.shape[0] != 1 or image.shape[1] != 3:
        raise UserError(f"a grey-scale {what} must be one RGB image, got {tuple(image.shape)}")
    # lightest first, whichever order they were listed in: the strip's own order is read from the image
    rho = step_reflectances(sorted(densities))
    n = len(rho)
    _, _, h, w = image.shape
    if w < 4 * n:
        raise UserError(f"the grey-scale {what} is {w} px wide for {n} steps: crop it to the steps, side by side "
                        "along the width, and take it at a higher resolution if they are narrower than 4 px")
    # rows: the middle 80%, away from the strip's cut edges
    rows = image.detach().double()[0, :, int(0.1 * h):max(int(0.1 * h) + 1, int(0.9 * h))]
    profile = rows.mean(1)                                  # (3, W)
    edges = step_edges(w, n)
    means = step_means(profile, edges, what)                # (K, 3)
    lum = means.mean(1)
    if float(lum[0]) < float(lum[-1]):                      # darkest step first: turn the strip round
        profile, means = profile.flip(-1), means.flip(0)
    keep = [i for i in range(n) if CLIP_LOW < float(means[i].min()) and float(means[i].max()) < CLIP_HIGH]
    kept = [keep[0]] if keep else []
    for i in keep[1:]:
        if bool((means[i] < means[kept[-1]]).all()):
            kept.append(i)
    if len(kept) < MIN_STEPS or len(kept) < 0.6 * len(keep):
        raise UserError(f"the {what}'s {n} steps do not get darker one after another in every channel: crop the "
                        f"{what} to the grey scale's steps, side by side along the width, and give their densities "
                        "(--densities) if they are not a Kodak Q-13 / Q-14's")
    return GreySteps(profile=profile, edges=edges, means=means, reflectance=rho, kept=tuple(kept))


# ---------------------------------------------------------------------------------------------
# the sharpening, read off the steps' edges
# ---------------------------------------------------------------------------------------------
#: The optical blurs (Gaussian σ, pixels) the sharpening fit tries.
BLUR_GRID = tuple(round(0.02 * k, 2) for k in range(81))
#: The unsharp mask's radius (Gaussian σ in pixels) of ``scanners.finish`` and ``imaging.unsharpen``.
SHARPEN_SIGMA = 1.0
#: Detail scale of the sharpening fit: both profiles are high-passed at this σ (pixels), so that slow light
#: variations along the strip (a lamp's fall-off, the glass's glare) stay out of it.
DETAIL_SIGMA = 4.0
def _blur_1d(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """A Gaussian blur of σ pixels along the last axis of ``(C, W)``, reflected at the ends."""
    if sigma <= 0:
        return x
    r = max(1, math.ceil(3.0 * sigma))
    r = min(r, x.shape[-1] - 1)
    t = torch.arange(-r, r + 1, dtype=x.dtype)
    k = torch.exp(-0.5 * (t / sigma) ** 2)
    k = (k / k.sum()).view(1, 1, -1)
    return F.conv1d(F.pad(x.unsqueeze(1), (r, r), mode="reflect"), k).squeeze(1)


def _located_edges(lin_profile: torch.Tensor, edges: torch.Tensor, levels: torch.Tensor) -> torch.Tensor:
    """The steps' inner boundaries in the linear profile ``(W,)`` of steps at ``levels`` ``(K,)``, near the nominal
    ``edges``: between the middles of two steps, the number of pixels' worth of the first step's level the
    profile holds (its area above the second's level over the two levels' difference), which a symmetric blur
    leaves unchanged; the outer two stay at the image's ends."""
    out = edges.clone()
    for k in range(1, len(edges) - 1):
        a = math.floor(0.5 * float(edges[k - 1] + edges[k]))
        b = math.ceil(0.5 * float(edges[k] + edges[k + 1]))
        step = float(levels[k - 1] - levels[k])
        if abs(step) < 1e-9:
            continue
        share = float(((lin_profile[a:b] - levels[k]) / step).sum())
        out[k] = min(max(a + share, float(edges[k - 1])), float(edges[k + 1]))
    return out


def box_steps(levels: torch.Tensor, edges: torch.Tensor, width: int) -> torch.Tensor:
    """Steps of ``levels`` ``(K,)`` between ``edges``, each pixel the area-weighted level it covers, ``(W,)``
    (the outer steps run on to the image's ends)."""
    x0 = torch.arange(width, dtype=torch.float64)
    lo = torch.cat([edges[:1].clamp(max=0.0), edges[1:-1]])
    hi = torch.cat([edges[1:-1], edges[-1:].clamp(min=float(width))])
    # the share of pixel [x, x + 1) that each step covers
    cover = (torch.minimum(x0[:, None] + 1, hi[None]) - torch.maximum(x0[:, None], lo[None])).clamp_min(0)
    return (cover * levels[None]).sum(1)


def _unsharpened_profile(profile: torch.Tensor, amount: float) -> torch.Tensor:
    """A row-averaged profile ``(3, W)`` with an unsharp mask of ``amount`` undone (``imaging.unsharpen`` on
    copies of the row, which is what it does to a scan whose rows are all alike)."""
    rows = 2 * UNSHARPEN_PAD + 1
    block = profile.view(1, 3, 1, -1).expand(1, 3, rows, -1).contiguous()
    return unsharpen(block, amount)[0, :, UNSHARPEN_PAD]


#: Rounds of the sharpening fit: each locates the steps' edges on the profile with the last round's amount
#: undone (an unsharp mask in encoded values overshoots more on an edge's bright side than on its dark one once
#: linearised, which moves the located edge), then fits again.
SHARPENING_ROUNDS = 3


def fit_sharpening(curves: Curves, profile: torch.Tensor, edges: torch.Tensor
                    ) -> tuple[float, float]:
    """The (amount, blur σ) of the module docstring's sharpening fit on the row-averaged profile ``(3, W)``
    (:attr:`GreySteps.profile`), through ``curves`` fitted to the same steps."""
    w = profile.shape[-1]
    margin = max(3, math.ceil(3 * (max(BLUR_GRID) + SHARPEN_SIGMA)))
    inner = slice(margin, w - margin)

    def detail(x: torch.Tensor) -> torch.Tensor:
        return (x - _blur_1d(x, DETAIL_SIGMA))[:, inner]

    p = detail(profile)
    # an overshoot that the file clipped says nothing of the amount: those pixels, and their neighbours, are left out
    near_clip = (profile <= CLIP_LOW) | (profile >= CLIP_HIGH)
    use = ~F.max_pool1d(near_clip.double().unsqueeze(1), 7, stride=1, padding=3).squeeze(1).bool()[:, inner]
    best = (math.inf, 0.0, 0.0)
    for _ in range(SHARPENING_ROUNDS):
        plain = _unsharpened_profile(profile.float(), best[1]).double() if best[1] > 0 else profile
        lin = curves.linearise(plain.view(1, 3, 1, w).float()).double().view(3, w)
        levels = step_means(lin, edges)                    # (K, 3): what the scanner saw of each step
        located = _located_edges(lin.mean(0), edges, levels.mean(1))
        scene = torch.stack([box_steps(levels[:, c], located, w) for c in range(3)])
        best = (math.inf, 0.0, 0.0)
        for sigma in BLUR_GRID:
            q = curves.encode(_blur_1d(scene, sigma).view(1, 3, 1, w)).view(3, w).double()
            u, r = detail(q - _blur_1d(q, SHARPEN_SIGMA)) * use, (p - detail(q)) * use
            amount = float((r * u).sum() / (u * u).sum().clamp_min(1e-12))
            amount = min(max(amount, 0.0), 5.0)
            residual = float(((r - amount * u) ** 2).sum())
            if residual < best[0]:
                best = (residual, amount, sigma)
    return round(best[1], 3), best[2]
