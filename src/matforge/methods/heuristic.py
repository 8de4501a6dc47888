"""A heuristic single-flash-photo material estimate: no learning, a few seconds on a CPU.

The photo is modelled as I = E · (ρd + s · L_r) per pixel, where E is the known irradiance of the flat
sample under the flash (cosine and falloff of the render settings) and L_r the known specular lobe of
a flat sample of roughness r (F0 = 1) divided by E. Steps:

1. **Highlight fit.** On a downsampled copy of the photo, a grid search over the roughness r and a
   box-constrained linear least-squares fit of the mean albedo a >= 0 and the specular
   0 <= s <= 0.6 to lum(I) ≈ a · E + s · E · L_r give the global roughness r_g and specular s_g;
   clipped pixels only bound the model from below (:func:`fit_highlight`).
2. **Flattening.** Q = I · a_c / (a_c · E + s_g · E · L_r), with a_c the per-channel mean albedo under
   the fitted highlight, divides the photo by its modelled shading: where a pixel matches the model Q
   is its albedo, and unlike subtracting the lobe it never goes negative where bumps scatter the
   highlight away (creases next to sparkling bumps would otherwise turn black).
3. **Diffuse.** The guessed diffuse map of the per-photo GAN (EGSR 2020, eq. 4-7) computed on Q (a
   Gaussian as wide as 0.4 of the photo with sigma = its width, like the paper's 101 / 101, so it
   removes shading at the scale of the photo whatever the resolution; border ``"normalized"``, so
   there is no artificial bright border),
   standardised and rescaled to Q's per-channel mean and mean local standard deviation (eq. 6): the
   photo's colour and brightness with the remaining low-frequency shading removed.
4. **Height.** The high-passed luminance of Q (blurred by W / 256 pixels, at least one, against
   sensor noise, minus its Gaussian blur of sigma = W / 32), rescaled to [0, 1] between its 1st and
   99th percentiles: dark = deep, which holds for grout, creases and weave gaps and fails for light
   mortar or dark raised grain. The normal uses :func:`~matforge.materials.maps.height_to_normal` with scale
   ``HEIGHT_RELIEF · W`` (the height range is 0.2 % of the image width: visible, and small enough
   not to invent strong relief), and the diffuse is divided by the cosine the tilt costs under the
   flash, so the input view still re-renders as the photo.
5. **Specular and roughness maps.** Smooth modulations of s_g and r_g: specular rises or falls by up
   to ``SPEC_MODULATION`` (relative) where Q is locally brighter or darker than its surroundings
   (glossy coatings brighten the surface they cover); roughness falls by up to ``ROUGH_MODULATION``
   where, inside the highlight, the local contrast of the photo exceeds that of Q (a sharp
   highlight). Both are clamped to plausible ranges: specular [0.01, 0.6], roughness [0.1, 0.95].

:func:`flat_baseline` is the reference every estimate should beat: the constant Lambertian albedo that
best re-renders the photo (least squares), with no specular and flat normals.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps, height_to_normal, luminance
from matforge.imaging import SIGMA_EPS, blur, local_statistics, minmax_per_channel
from matforge.render.flash import PAPER, RenderSettings, deshade, light_and_view, shade, surface_points

#: Roughness values tried by the highlight fit.
ROUGHNESS_GRID = torch.linspace(0.1, 0.9, 33)
#: Long side of the image the highlight fit runs on.
FIT_SIDE = 128
#: Pixels whose brightest channel reaches this are treated as clipped.
CLIP_LEVEL = 0.98
#: Active-set rounds of the highlight fit that bring clipped pixels in as lower bounds.
CLIP_ROUNDS = 3
#: Relative slack on the fit's gain within which the least specular roughness is preferred.
FIT_TOLERANCE = 0.02
#: Side of the guessed diffuse map's Gaussian as a fraction of the photo's long side (sigma = side,
#: as the paper's 101 / 101); the paper's fixed 101 px is this fraction of a 256 px photo.
GUESS_KERNEL_FRACTION = 0.4
#: Height range of the height map in image widths (normal-map scale = HEIGHT_RELIEF · W).
HEIGHT_RELIEF = 0.002
#: Relative range of the specular and roughness modulations.
SPEC_MODULATION = 0.3
ROUGH_MODULATION = 0.3
SPEC_RANGE = (0.01, 0.6)
ROUGH_RANGE = (0.1, 0.95)


def _check_photo(photo: torch.Tensor) -> None:
    if not isinstance(photo, torch.Tensor) or photo.dim() != 4 or photo.shape[1] != 3:
        shape = tuple(photo.shape) if isinstance(photo, torch.Tensor) else type(photo).__name__
        raise UserError(f"the photo must be a linear (B, 3, H, W) tensor, got {shape}")
    if not photo.is_floating_point():
        raise UserError(f"the photo must be a float tensor of linear values, got {photo.dtype}; decode it first")
    if min(photo.shape[-2:]) < 16:
        raise UserError(f"the photo is too small ({photo.shape[-2]}x{photo.shape[-1]}); use at least 16x16 pixels")
    if not bool(torch.isfinite(photo).all()):
        raise UserError("the photo has NaN or infinite values")


def flat_terms(h: int, w: int, roughness: torch.Tensor, settings: RenderSettings, like: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Irradiance E ``(1, 1, H, W)`` and specular lobes E·L_r ``(K, 1, H, W)`` of a flat sample.

    E is the render of a white Lambertian plane; E·L_r the render of a black plane with F0 = 1 and
    roughness ``roughness[k]``.
    """
    k = roughness.numel()
    dev, dt = like.device, like.dtype
    points = surface_points(h, w, pixel_centers=settings.pixel_centers, device=dev, dtype=dt)
    flat = torch.zeros(1, 3, h, w, device=dev, dtype=dt)
    flat[:, 2] = 1.0
    ones = torch.ones(1, 1, h, w, device=dev, dtype=dt)
    irradiance = shade(torch.ones_like(flat), 0.0 * ones, ones, flat, points, settings)[:, :1]
    r = roughness.to(dev, dt).view(k, 1, 1, 1).expand(k, 1, h, w)
    lobes = shade(torch.zeros(k, 3, h, w, device=dev, dtype=dt), torch.ones_like(r), r,
                  flat.expand(k, -1, -1, -1), points, settings)[:, :1]
    return irradiance, lobes


def _box_least_squares(weight: torch.Tensor, y: torch.Tensor, irr: torch.Tensor, lobes: torch.Tensor,
                       s_max: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Per lobe k, (a, s) minimising Σ weight (y − a·E − s·L_k)² subject to a >= 0, 0 <= s <= s_max.

    The optimum of a convex quadratic on a box is the unconstrained one or lies on an edge: each
    candidate is solved in closed form from the 2 x 2 normal equations and the best feasible one kept.
    ``weight`` and ``y`` broadcast against ``lobes`` ``(K, 1, h, w)``; returns ``(K,)`` tensors.
    """
    def wsum(x: torch.Tensor) -> torch.Tensor:
        return (weight * x).sum(dim=(-3, -2, -1)).expand(lobes.shape[0])

    see, sll, sel = wsum(irr * irr), wsum(lobes * lobes), wsum(irr * lobes)
    sey, sly, syy = wsum(irr * y), wsum(lobes * y), wsum(y * y)
    det = (see * sll - sel * sel).clamp_min(1e-20)
    zero = torch.zeros_like(see)
    cand_a = torch.stack([(sll * sey - sel * sly) / det, sey / see.clamp_min(1e-20),
                          ((sey - s_max * sel) / see.clamp_min(1e-20)).clamp_min(0.0), zero])
    cand_s = torch.stack([(see * sly - sel * sey) / det, zero, zero + s_max,
                          (sly / sll.clamp_min(1e-20)).clamp(0.0, s_max)])
    cost = (syy - 2 * cand_a * sey - 2 * cand_s * sly + cand_a ** 2 * see + 2 * cand_a * cand_s * sel
            + cand_s ** 2 * sll)
    feasible = (cand_a >= 0) & (cand_s >= 0) & (cand_s <= s_max)
    pick = torch.where(feasible, cost, torch.full_like(cost, math.inf)).argmin(dim=0, keepdim=True)
    return cand_a.gather(0, pick)[0], cand_s.gather(0, pick)[0]


def fit_highlight(photo: torch.Tensor, settings: RenderSettings = PAPER) -> tuple[float, float, float]:
    """Global (albedo luminance a, specular s, roughness r) with lum(I) ≈ a·E + s·E·L_r (module step 1).

    ``photo`` is one linear ``(1, 3, H, W)`` image; the fit runs at :data:`FIT_SIDE` pixels on the long
    side. Clipped pixels only bound the model from below: a few active-set rounds add those the model
    renders darker than the photo. Among the roughness values whose gain over the Lambertian fit is
    within :data:`FIT_TOLERANCE` of the best, the least specular wins, since a broad weak lobe and a
    stronger one both explain a slowly varying image equally well and real dielectrics are weakly
    specular (the paper notes that its GAN over-estimates specular on fabric).
    """
    return _highlight_fit(_fit_grid(photo), settings)[:3]


#: The flash falloffs :func:`fit_falloff` tries, as cone exponents k of the renderer's ``"cone"`` falloff: for a
#: co-located flash a flat sample's irradiance is then cos^(3 + k) of the angle from the flash's axis; k = −2 is the
#: EGSR 2020 paper's light (the cosine alone, no falloff), 0 a point source's inverse square, k > 0 an LED's beam
#: that narrows toward its axis, k < 0 a beam widened to light the frame's edges.
FALLOFF_GRID = (-2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
#: :func:`fit_falloff` reads the falloff only where the worst falloff of :data:`FALLOFF_GRID` fits this much worse
#: (relative cost, of the luminance or of the colour) than the best; else a point source's (k = 0). Where the photo's
#: diffuse is dark (a metal, a glossy black leather) the highlight's lobe is all the fit sees, and the falloff then
#: trades with its width: every k fits within a few percent and the steepest tends to win (k = 8 makes the diffuse
#: solved from the photo 20 times too bright at the corners).
FALLOFF_IDENTIFIED = 0.05


def falloff_settings(settings: RenderSettings, cone_exponent: float) -> RenderSettings:
    """``settings`` with the flash falloff of cone exponent k (:data:`FALLOFF_GRID`), named as the renderer names it
    where it can: k = −2 as ``"none"``, 0 as ``"inverse_square"``."""
    if cone_exponent == -2.0:
        return settings.replace(falloff="none")
    if cone_exponent == 0.0:
        return settings.replace(falloff="inverse_square")
    return settings.replace(falloff="cone", cone_exponent=float(cone_exponent))


def fit_falloff(photo: torch.Tensor, settings: RenderSettings = PAPER) -> tuple[RenderSettings, dict]:
    """The flash's falloff that best explains the photo, with :func:`fit_highlight`'s model: ``settings`` with it,
    and a record (``cone_exponent``, ``falloff`` and the fit's cost at each exponent tried).

    A real flash is a small source whose light falls with the square of the distance, and an LED's beam with the
    angle from its axis, while the EGSR 2020 paper's light has no falloff; how fast a photo darkens toward its edges
    is the falloff times the mean albedo, since the material's statistics are the same everywhere, and the
    highlight's lobe falls much faster (a broad lobe and a steep falloff can trade: the fit takes the least squares;
    where no falloff fits much better than another, :data:`FALLOFF_IDENTIFIED`, a point source's, the physics of
    any small flash). The cost is the luminance fit's plus :func:`_chroma_cost`, the colour's, which the lobe does not
    reach, where the diffuse rather than the highlight's tint gives the photo its colour; both are in the record. Only
    for a co-located flash seen in perspective; other settings come back as given.
    """
    if settings.light != "colocated" or settings.fov_deg is None:
        return settings, {"fitted": False}
    grid = _fit_grid(photo)
    fits = [_highlight_fit(grid, falloff_settings(settings, k)) for k in FALLOFF_GRID]
    luminance_costs = [fit.cost for fit in fits]
    chroma = [_chroma_cost(grid, fit) for fit in fits]
    # where the tint explains more of the colour than the diffuse does (a metal, a black leather under a white
    # balance off the flash's), what is left is the lobe's shape, not the falloff's
    colour_told = min(chroma, key=lambda c: c[0])[1] >= 0.5
    chroma_costs = [c if colour_told else 0.0 for c, _ in chroma]
    identified, best = falloff_reading([luminance_costs, chroma_costs])
    fitted = falloff_settings(settings, best)
    costs = [a + b for a, b in zip(luminance_costs, chroma_costs)]
    return fitted, {"fitted": True, "identified": identified, "cone_exponent": best, "falloff": fitted.falloff,
                    "costs": dict(zip(map(str, FALLOFF_GRID), costs)),
                    "luminance_costs": dict(zip(map(str, FALLOFF_GRID), luminance_costs)),
                    "chroma_costs": dict(zip(map(str, FALLOFF_GRID), chroma_costs)), "colour_used": colour_told}


def falloff_reading(terms: list[list[float]]) -> tuple[bool, float]:
    """Whether the costs of :func:`fit_falloff`'s terms (each a cost per exponent of :data:`FALLOFF_GRID`) tell the
    falloff, and its cone exponent: the least summed cost's where one term tells it, else a point source's (0).

    A term tells it where its worst exponent costs :data:`FALLOFF_IDENTIFIED` more than its best, each term on its
    own: a colour that follows no falloff (a weave of blue and white threads) adds a large flat cost that would hide
    what the luminance tells, and a grey's colour costs nothing but rounding, which tells nothing either.
    """
    floor = 1e-6 * min(terms[0])
    identified = any(max(c) - min(c) > FALLOFF_IDENTIFIED * min(c) + floor for c in terms)
    costs = [sum(c) for c in zip(*terms)]
    return identified, (FALLOFF_GRID[min(range(len(costs)), key=costs.__getitem__)] if identified else 0.0)


class _FitGrid(NamedTuple):
    """The photo as the highlight fit sees it (:func:`_fit_grid`)."""

    #: ``(1, 3, h, w)``: the average over the photo's unclipped pixels.
    kept: torch.Tensor
    #: ``(1, 1, h, w)``: the share of unclipped pixels.
    coverage: torch.Tensor
    #: ``(1, 3, h, w)``: the full average, clipped pixels included.
    full: torch.Tensor


class _HighlightFit(NamedTuple):
    """:func:`_highlight_fit`'s global material and what :func:`_chroma_cost` needs of it."""

    albedo: float
    specular: float
    roughness: float
    #: The weighted squared residual, clipped pixels as lower bounds.
    cost: float
    #: s·E·L_r ``(1, 1, h, w)``.
    lobe: torch.Tensor
    #: E ``(1, 1, h, w)``.
    irradiance: torch.Tensor


def _fit_grid(photo: torch.Tensor) -> _FitGrid:
    """The photo at :data:`FIT_SIDE` pixels on the long side, once for every falloff the fit tries."""
    h, w = photo.shape[-2:]
    f = min(1.0, FIT_SIDE / max(h, w))
    size = (max(4, round(h * f)), max(4, round(w * f)))
    unclipped = (photo.amax(dim=1, keepdim=True) < CLIP_LEVEL).to(photo.dtype)
    coverage = F.interpolate(unclipped, size=size, mode="area")
    kept = F.interpolate(photo * unclipped, size=size, mode="area") / coverage.clamp_min(1e-6)
    return _FitGrid(kept, coverage, F.interpolate(photo, size=size, mode="area"))


#: The most the highlight's tint may set each channel of the photo's colour off its luminance, as a share of the lobe
#: (:func:`_chroma_cost`'s γ_c = t_c − lum(t) for a flash of colour t after the white balance): a white balance within
#: about 15% of the flash's. A free tint also takes the falloff's colour (a broad bright lobe at a wrong falloff has
#: nearly the falloff's shape), which is what the colour term is there to read.
TINT_MAX = 0.15


def _chroma_cost(grid: _FitGrid, fit: _HighlightFit) -> tuple[float, float]:
    """How badly the flash's irradiance E of ``settings`` explains the photo's colour, Σ_c Σ w (d_c − β_c·E − γ_c·L)²,
    and the diffuse's share of what is explained, Σ w (β·E)² / (Σ w (β·E)² + Σ w (γ·L)²),
    with d = I − lum(I) per channel, E and L the highlight ``fit``'s irradiance and lobe (s·E·L_r) and β_c, γ_c their
    least-squares gains, |γ_c| <= :data:`TINT_MAX`.

    The dichromatic model: the specular reflection has the flash's colour and the diffuse the material's, so
    d_c = (ρ_c − lum(ρ))·E + (t_c − lum(t))·L for a flash of colour t. There the falloff cannot trade with the lobe's
    width, as it can in :func:`fit_highlight`'s luminance. The camera's white balance makes t nearly white, but not
    quite (a warmer room light it balanced for), and a metal's or a black leather's photo is then mostly the lobe's
    tint: γ takes it, so that the diffuse's colour reads the falloff. A grey material has d = 0 and adds nothing.
    """
    weight = (grid.coverage > 0.5).to(grid.kept.dtype) * grid.coverage
    d = grid.kept - luminance(grid.kept)
    irr, lobe = fit.irradiance, fit.lobe

    def wsum(x: torch.Tensor) -> torch.Tensor:
        return (weight * x).sum(dim=(-2, -1), keepdim=True)

    see, sll, sel, sed, sld = wsum(irr * irr), wsum(lobe * lobe), wsum(irr * lobe), wsum(irr * d), wsum(lobe * d)
    det = see * sll - sel * sel
    if float(det) <= 1e-9 * float(see * sll):  # no lobe (s = 0), or one the shape of E: β alone
        beta, gamma = sed / see.clamp_min(1e-20), torch.zeros_like(sed)
    else:
        beta, gamma = (sll * sed - sel * sld) / det, (see * sld - sel * sed) / det
        clamped = gamma.clamp(-TINT_MAX, TINT_MAX)
        beta = torch.where(clamped == gamma, beta, (sed - clamped * sel) / see.clamp_min(1e-20))
        gamma = clamped
    diffuse, tint = float((weight * (beta * irr) ** 2).sum()), float((weight * (gamma * lobe) ** 2).sum())
    return float((weight * (d - beta * irr - gamma * lobe) ** 2).sum()), diffuse / max(diffuse + tint, 1e-30)


def _highlight_fit(grid: _FitGrid, settings: RenderSettings) -> _HighlightFit:
    """:func:`fit_highlight` on the photo's :func:`_fit_grid`, with the fit's cost, lobe and irradiance."""
    kept, coverage, full = grid
    hf, wf = kept.shape[-2:]
    lum, lum_all = luminance(kept), luminance(full)
    weight = (coverage > 0.5).to(kept.dtype) * coverage
    clipped = (coverage <= 0.5).to(kept.dtype)
    irr, lobes = flat_terms(hf, wf, ROUGHNESS_GRID, settings, kept)
    s_max = SPEC_RANGE[1]

    def model(a: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        return a.view(-1, 1, 1, 1) * irr + s.view(-1, 1, 1, 1) * lobes

    def cost(a: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        m = model(a, s)
        return (weight * (lum - m) ** 2 + clipped * (lum_all - m).clamp_min(0.0) ** 2).sum(dim=(-3, -2, -1))

    a, s = _box_least_squares(weight, lum, irr, lobes, s_max)
    for _ in range(CLIP_ROUNDS):
        active = clipped * (model(a, s) < lum_all).to(kept.dtype)
        a, s = _box_least_squares(weight + active, torch.where(active > 0, lum_all, lum), irr, lobes, s_max)
    a_lambert = (weight * irr * lum).sum() / (weight * irr * irr).sum().clamp_min(1e-20)
    gain = cost(a_lambert.view(1), torch.zeros(1, dtype=kept.dtype)) - cost(a, s)
    near = gain >= (1.0 - FIT_TOLERANCE) * gain.max()
    score = torch.where(near, s, torch.full_like(s, math.inf))
    # ties, above all no lobe at any roughness (s = 0 everywhere: a photo whose highlight a tone curve rolled off
    # looks so), go to the roughest: at the specular floor a narrow lobe would still show as a sharp highlight
    best = int(torch.nonzero(score <= score.min()).max())
    return _HighlightFit(float(a[best]), float(s[best]), float(ROUGHNESS_GRID[best]), float(cost(a, s)[best]),
                         s[best] * lobes[best:best + 1], irr)


def _percentile_rescale(x: torch.Tensor, lo: float = 0.01, hi: float = 0.99) -> torch.Tensor:
    """Each image of ``(B, 1, H, W)`` mapped so its ``lo`` / ``hi`` quantiles go to 0 / 1, clamped."""
    flat = x.flatten(1)
    n = flat.shape[1]
    q_lo = flat.kthvalue(max(1, int(lo * n)), dim=1).values.view(-1, 1, 1, 1)
    q_hi = flat.kthvalue(max(1, int(hi * n)), dim=1).values.view(-1, 1, 1, 1)
    return ((x - q_lo) / (q_hi - q_lo).clamp_min(1e-12)).clamp(0.0, 1.0)


def _gaussian(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """Gaussian blur with a +-3 sigma kernel and a border averaged over the existing pixels."""
    k = 2 * math.ceil(3.0 * sigma) + 1
    return blur(x, k, sigma, border="normalized")


def _one(photo: torch.Tensor, settings: RenderSettings, relief: float) -> dict[str, torch.Tensor]:
    _, _, h, w = photo.shape
    if float((photo.amax(dim=1) < CLIP_LEVEL).float().mean()) < 0.05:
        raise UserError("the photo is almost entirely clipped (over-exposed); take it with a shorter exposure")
    a, s_g, r_g = fit_highlight(photo, settings)
    irr, lobe = flat_terms(h, w, torch.tensor([r_g]), settings, photo)
    irr = irr.clamp_min(1e-6)
    unclipped = photo.amax(dim=1, keepdim=True) < CLIP_LEVEL

    # Step 2: per-channel mean albedo with the fitted highlight, then Q = I · a_c / (a_c E + s L).
    valid = unclipped.to(photo.dtype)
    a_c = ((valid * irr * (photo - s_g * lobe)).sum(dim=(-2, -1), keepdim=True)
           / (valid * irr * irr).sum(dim=(-2, -1), keepdim=True)).clamp_min(1e-4)
    flat = photo * a_c / (a_c * irr + s_g * lobe)
    unclipped = unclipped.flatten()

    # Step 3: the guessed diffuse of Q, given Q's mean colour and its mean local contrast (eq. 6), which
    # unlike a global std ignores what is left of the highlight.
    k = 2 * max(1, round(GUESS_KERNEL_FRACTION * max(h, w) / 2)) + 1
    local_mean, local_std = local_statistics(flat, k, float(k), border="normalized")
    guess = minmax_per_channel((flat - local_mean) / (local_std + SIGMA_EPS))   # eq. 4 and 7
    z = (guess - guess.mean(dim=(-2, -1), keepdim=True)) / guess.std(dim=(-2, -1), keepdim=True).clamp_min(1e-12)
    mean = flat.flatten(2)[..., unclipped].mean(dim=-1).view(1, 3, 1, 1)
    std = local_std.flatten(2)[..., unclipped].mean(dim=-1).view(1, 3, 1, 1)
    diffuse = mean + std * z

    # Step 4: dark is deep; a slight blur keeps sensor noise out of the normals.
    lum = luminance(flat)
    smooth = _gaussian(lum, max(1.0, w / 256.0))
    height = _percentile_rescale(smooth - _gaussian(smooth, max(1.0, w / 32.0)))
    normal = height_to_normal(height, scale=HEIGHT_RELIEF * relief * w)
    # Tilted normals receive less flash light; brighten the diffuse to keep the photo's shading.
    l, _, _ = light_and_view(surface_points(h, w, pixel_centers=settings.pixel_centers, device=photo.device,
                                            dtype=photo.dtype), settings)
    diffuse = deshade(diffuse, normal, l, 1e-2).clamp(0.0, 1.0)

    # Step 5: smooth modulations of the global specular and roughness.
    sigma_m = max(1.0, w / 64.0)
    brighter = torch.tanh(torch.log(lum.clamp_min(1e-6) / _gaussian(lum, sigma_m).clamp_min(1e-6)))
    specular = (s_g * (1.0 + SPEC_MODULATION * _gaussian(brighter, 1.0))).clamp(*SPEC_RANGE)

    def contrast(x: torch.Tensor) -> torch.Tensor:
        m = _gaussian(x, sigma_m)
        return torch.sqrt(_gaussian((x - m) ** 2, sigma_m).clamp_min(0.0)) / m.clamp_min(1e-6)

    # How much of the pixel is highlight, and how much sharper the photo is there than Q.
    share = (s_g * lobe[:, :1] / (a * irr)).clamp(0.0, 1.0) if a > 0 else torch.ones_like(lum)
    sharp = torch.tanh((contrast(luminance(photo)) - contrast(lum)).clamp_min(0.0) / 0.1) * share
    roughness = (r_g * (1.0 - ROUGH_MODULATION * sharp)).clamp(*ROUGH_RANGE)
    return dict(diffuse=diffuse, specular=specular, roughness=roughness, height=height, normal=normal,
                fit=torch.tensor([a, s_g, r_g]))


def heuristic_maps(linear_photo: torch.Tensor, *, settings: RenderSettings = PAPER, relief: float = 1.0) -> MaterialMaps:
    """Material maps from one linear flash photo ``(B, 3, H, W)`` taken under ``settings``.

    ``relief`` scales the normals' relief (the normal map's scale is ``relief · HEIGHT_RELIEF · W``;
    1 = the method as described above, 0 = flat normals); the diffuse keeps compensating the tilt's
    diffuse shading, so the input view changes only where the highlight falls on tilted facets. The
    height map is the same for all values; ``extra["height_scale"]`` is the normal map's scale.

    The photo must be on the scale of ``settings`` (a white Lambertian sample lit head-on gives
    ``intensity · 2^exposure``). Returns diffuse, specular (1 channel), roughness, height and an
    OpenGL normal, all ``(B, ·, H, W)``; ``extra["fit"]`` holds the global (albedo luminance,
    specular, roughness) of each image's highlight fit, ``(B, 3)``.
    """
    _check_photo(linear_photo)
    if not (isinstance(relief, (int, float)) and math.isfinite(relief) and relief >= 0):
        raise UserError(f"relief must be a non-negative number (1 = the heuristic's own), got {relief!r}")
    photo = linear_photo.detach().clamp_min(0.0)
    parts = [_one(photo[i:i + 1], settings, float(relief)) for i in range(photo.shape[0])]
    maps = {k: torch.cat([p[k] for p in parts]) for k in parts[0] if k != "fit"}
    fit = torch.stack([p["fit"] for p in parts])
    return MaterialMaps(**maps, extra={"method": "heuristic", "fit": fit, "settings": settings.to_dict(),
                                       "height_scale": HEIGHT_RELIEF * relief * photo.shape[-1]})


def flat_baseline(linear_photo: torch.Tensor, *, settings: RenderSettings = PAPER) -> MaterialMaps:
    """The best constant Lambertian material for re-rendering the photo: albedo_c = Σ E·I_c / Σ E²
    per image and channel (least squares), specular 0, roughness 1, flat normal, height 0.5."""
    _check_photo(linear_photo)
    b, _, h, w = linear_photo.shape
    irr, _ = flat_terms(h, w, torch.tensor([1.0]), settings, linear_photo)
    albedo = (irr * linear_photo).sum(dim=(-2, -1), keepdim=True) / (irr * irr).sum(dim=(-2, -1), keepdim=True)
    ones = torch.ones(b, 1, h, w, dtype=linear_photo.dtype, device=linear_photo.device)
    return MaterialMaps(diffuse=albedo.clamp(0.0, 1.0).expand(-1, -1, h, w).contiguous(), specular=0.0 * ones,
                        roughness=ones, height=0.5 * ones,
                        extra={"method": "flat", "settings": settings.to_dict()})
