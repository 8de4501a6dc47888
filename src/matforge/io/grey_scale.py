"""Reading a grey scale from an image of it: the steps' reflectances, their mean values, and a curve through them.

A grey scale (the Kodak Q-13 / Q-14 layout by default: :data:`GREY_SCALE_DENSITIES`) is the commonest target of
known reflectances. Both calibrations of the package read one: a scanner's (``methods.flatbed.calibration``, from
its scan) and a camera's (:mod:`matforge.io.camera`, from a photo under even light). Either image is cropped to the
steps, side by side along its width, either end first; :func:`read_steps` locates the steps, takes the mean of each
one's central half over the middle rows, orders them lightest first and keeps those that neither clip nor break
the order. A curve between the steps is interpolated linearly in log-log coordinates (a power law between each
pair of steps, exact for a γ curve) and extended beyond the end steps with the slope of the end three
(:func:`log_log_curve`, :func:`interp_extended`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from matforge.errors import UserError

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
