"""Per-photo inverse rendering under a stationarity prior: maps of the material, not of the flash.

In one flash photo every pixel is seen under one light and view direction, so the maps are not
determined by the photo alone; the heuristic method (:mod:`matforge.methods.heuristic`) fills the
gap with rules that hold far from the highlight and fail inside it, where the specular lobe turns
small tilts of the surface into strong brightness changes: its maps carry the flash (a high-contrast
blob in the diffuse and height where the highlight was, a ring in the roughness).

The material is stationary, so the statistics of its maps cannot depend on where the flash was
(the premise of the EGSR 2020 paper's render-and-discriminate loop, here as an explicit loss).
This method optimises the maps of the photo with Adam, starting from its base (the heuristic's
diffuse, specular and roughness with the learned relief prior's height, see below), under four terms:

- **L_render**: the maps rendered under the photo's flash against the photo (L1 in sRGB); clipped
  photo pixels only bound the render from below.
- **L_stationary**: for each colour channel of the diffuse, its luminance and the height, the local
  contrast |m − G_σ(m)| (σ = S/64, S the short side) and, for the diffuse, the map itself, averaged
  in soft rings around the highlight; the logs of the ring means must agree (their variance is
  penalised). Only the dependence on the distance to the flash is penalised: a material's own
  large-scale layout (a board, a row of bricks) is not flattened.
- **L_base**: the diffuse, in logit space, stays near its base where the base's fit sees no
  highlight (weight (1 − share)²): there the photo already gives the diffuse; inside the highlight
  the other terms decide. With ``deshade`` (the default) the diffuse is the flat-lit diffuse divided
  by the shading of the *current* relief, times a fitted correction, and L_base holds the correction:
  the diffuse follows the relief, so that it does not keep the shading of the starting relief.
  With ``from_photo`` (the default) the diffuse it starts from is, away from the highlight, the one
  that renders the photo exactly under the current relief *and lobe* (the render is linear in the
  diffuse): it follows the lobe too, so that a lobe the fit changes from the base's does not leave the
  base's guess of the specular in the diffuse, and L_render, with nothing left to say there, no longer
  pulls the relief flat.
- the joint term: per ring, the correlation of the diffuse's detail with the height's and the
  skewness of the diffuse's detail must agree too (dark outlines and bright rims have the same
  contrast but not the same shape);
- the chromaticity term: L_stationary of the diffuse's colour without its brightness, ρd / lum(ρd)
  (weight ``lambda_chroma``): the flash's white light that the fit cannot render (glints on groove
  walls a too shallow relief cannot make) would otherwise stay in the diffuse under the highlight
  as a paler, yellower disc, which the channels' own contrasts barely show on a dark channel;
- an L2 penalty on the per-pixel height correction, which keeps it a correction.

The specular and roughness maps are stationary by construction: each is a global value plus a global
linear function (in logit space) of the relief's and the diffuse's values at each pixel
(:func:`_brdf_features`), fitted by L_render where the highlight shows them (the linear function's weights in the
first ``detail_steps`` steps only, then held: past them they follow the relief's errors); what a material is made
of at a place (a groove rougher and less specular than the grain around it) shows in its relief and diffuse
everywhere, while the highlight shows the lobe only in one place. Their maps join L_stationary, since the
features are only as stationary as the maps they come from. The height is a gain on a starting height plus the
per-pixel correction: the highlight constrains the relief, and L_stationary keeps its contrast the
same everywhere. The starting height (``relief_prior``) is the learned relief prior's
(:mod:`matforge.methods.relief`, shape from shading with the flash's known direction at every pixel),
the heuristic's (dark = deep, at half its relief, its contrast first equalised over the rings, since the
heuristic reads the highlight's sparkle as relief) or, the default, both, each with its own gain. The
default fits both gains and the per-pixel correction (:data:`DEFAULT_FITTED`); without ``from_photo`` the
gains must stay frozen: there L_render shrinks a relief whose shape is not quite the photo's.

The result is pixel-aligned with the photo (1x); :mod:`matforge.sizing` makes it larger.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.imaging import smooth_chromaticity
from matforge.materials.maps import MaterialMaps, chromaticity, height_to_normal, linear_to_srgb, luminance, normalize
from matforge.methods.heuristic import CLIP_LEVEL, HEIGHT_RELIEF, flat_terms, heuristic_maps
from matforge.render.flash import (PAPER, RenderSettings, deshade, light_and_view, shade, shade_terms,
                                   surface_points)

#: The fitted roughness's lower bound (a mirror-like lobe narrower than one photo's pixels can show).
ROUGHNESS_FLOOR = 0.05
#: Where the starting height comes from (:class:`StationaryConfig`).
RELIEF_PRIORS = ("learned", "heuristic", "both")
#: The parameter groups the fit can optimise (:attr:`StationaryConfig.fitted`): the per-pixel diffuse,
#: the gain on the starting height (the learned prior's; the heuristic's with ``relief_prior="heuristic"``),
#: the gain of the heuristic's height beside the learned one (``"both"``), the per-pixel height correction,
#: the global specular and roughness, the global tilt (the mean normal's slope: baked normal maps of
#: real sets can lean as a whole, which no periodic height can), and the specular's and the roughness's
#: dependence on the relief and the diffuse at each pixel (:func:`_brdf_features`). A group left out keeps
#: its base value (ablations: what each adds).
FIT_GROUPS = ("diffuse", "relief_gain", "heuristic_gain", "relief_detail", "specular", "roughness", "tilt",
              "specular_detail", "roughness_detail")
#: What the default capture fits: everything but the tilt. The relief's gains are fitted since the diffuse
#: comes from the photo (:attr:`StationaryConfig.from_photo`); with the diffuse held to the base's instead
#: they shrink the prior's relief wherever its shape is not the photo's (a smaller wrong relief mis-renders
#: the highlight less), down to a tenth on strongly bumped sets (notes/relief.md), so that configuration
#: fits :data:`HELD_FITTED`.
DEFAULT_FITTED = ("diffuse", "relief_gain", "heuristic_gain", "relief_detail", "specular", "roughness",
                  "specular_detail", "roughness_detail")
#: The default until session 15: the relief's gains frozen (with ``from_photo=False``).
HELD_FITTED = tuple(g for g in DEFAULT_FITTED if g not in ("relief_gain", "heuristic_gain"))

#: The steps in which the specular's and roughness's detail weights are fitted (:attr:`StationaryConfig.detail_steps`).
DETAIL_STEPS = 200

#: Relief of the base (the heuristic's normals at half their strength, see ``benchmarks/README.md``).
BASE_RELIEF = 0.5
#: Soft rings around the highlight in which the statistics are compared.
RINGS = 8
#: Grid the local statistics are pooled to before the ring means (keeps the cost independent of size).
GRID = 32
LAMBDA_STATIONARY = 1.0
LAMBDA_BASE = 1.0
LAMBDA_HEIGHT = 100.0
LAMBDA_JOINT = 1.0
LAMBDA_TILT = 0.0
#: With :data:`CORRECTION_REACH`, chosen on SuperTuxKart and procedural seed 2 at 200 steps, checked on seed 0
#: (novel-light RMSE against the session-18 default 0.0362 → 0.0339, 0.0466 → 0.0456, 0.0463 → 0.0452; its
#: error below its base on SuperTuxKart and falling to 800 steps there; ``benchmarks/probe_fit_curve.py``,
#: ``benchmarks/results/notes/capture_maps.md``, sessions 18 and 19).
LAMBDA_GAIN = 0.001
#: The roughness whose lobe bounds the reach of the diffuse's correction (:attr:`StationaryConfig.correction_reach`).
CORRECTION_REACH = 0.5
#: Chosen on procedural materials of seed 2 (no bench suite): at 0.3 their diffuse's chromaticity imprint
#: falls from 0.30 to 0.05 for a novel-light error 0.2% higher; at 1 and 3, 0.04 and 0.03 for 1.2% and 2.6%
#: (``benchmarks/probe_loss_weight.py --term chroma``).
LAMBDA_CHROMA = 0.3
#: The starting diffuse under the highlight is at least this times the lobe's share of the pixel times the
#: channel's mean (:attr:`StationaryConfig.diffuse_floor`); on procedural materials of seed 2 it leaves the
#: novel-light error as it is (0.0481) and lowers the chromaticity imprint (0.049 to 0.044; the demo photo's
#: 0.13 to 0.05; ``benchmarks/probe_loss_weight.py --term floor``).
DIFFUSE_FLOOR = 0.3
#: The result's diffuse chromaticity smoothing (:func:`smooth_chromaticity`): reach σ in pixels and range in the
#: log intensity. Chosen on procedural materials of seed 2 at 200 steps (0.0444 → 0.0431; σ 1-4 px and ranges
#: 0.03-0.17 all 0.0430-0.0434; a Gaussian without the range, 0.0452 at σ 1 px, blurs denim's and the bricks'
#: colour edges; ``benchmarks/results/notes/capture_maps.md``, session 37).
CHROMA_SIGMA = 2.0
CHROMA_RANGE = 0.1


@dataclass(frozen=True)
class StationaryConfig:
    """Options of :func:`stationary_maps`.

    Attributes:
        iterations: Adam steps.
        lr: learning rate of the per-pixel maps (logits and height corrections, in pixel units).
        lambda_stationary, lambda_base, lambda_height: weights of L_stationary, L_base and an L2
            penalty on the per-pixel height correction (in the normal map's pixel units).
        relief_prior: ``"learned"`` (the relief prior's height, :func:`learned_base`), ``"heuristic"``
            (the heuristic's maps at ``relief``) or ``"both"`` (the learned base, plus the heuristic's
            equalised height at ``relief`` as a second pattern with its own fitted gain, starting at
            ``heuristic_mix``): neither cue holds on every material (the heuristic's "dark is deep" fails
            on bright grooves, the prior on reliefs unlike its training sets), and the render loss weighs them.
        heuristic_mix: the starting gain of the heuristic's height with ``"both"``.
        relief: the heuristic base's relief (1 = the heuristic's); the learned base's relief is its own.
        equalise_base: start from the base's height with its contrast equalised over the rings
            (:func:`equalise_contrast`): the heuristic's height is most contrasted under the highlight,
            the learned prior's least.
        lambda_joint: weight of :func:`joint_stationarity_loss` (the shape of the detail, not only its size).
        lambda_chroma: weight of L_stationary on the diffuse's chromaticity ρd / lum(ρd)
            (:func:`~matforge.materials.maps.chromaticity`): light the flash leaves unexplained (glints on
            groove walls the relief is too shallow to render) is white, so in the diffuse it desaturates the
            detail under the highlight, which the channels' contrasts barely show on a dark channel.
        diffuse_floor: the flat-lit diffuse the fit starts from is at least ``diffuse_floor`` · share · its
            channel's mean, share the base's fitted lobe's part of the pixel: the heuristic's guess clips dark
            channels to 0 under the highlight, where no logit step brings them back (and away from it, where
            L_base holds the diffuse, a floor would keep a material's own dark gaps out).
        correction_reach: with a roughness r, the diffuse's fitted correction acts in proportion to where a lobe
            of roughness r stands out from the diffuse (its ratio to a flat sample's irradiance, 1 at its peak), or
            the base's highlight share where that is larger; None: everywhere alike. Away from the highlight the
            photo gives the diffuse, and there the rings' terms move it off the photo (``benchmarks/results/notes/
            capture_maps.md``, session 18).
        lambda_gain: weight of an L2 penalty on the fitted relief gains, log g for the prior's and
            (g − ``heuristic_mix``) / ``heuristic_mix`` for the heuristic's: a prior that holds them where the
            photo's evidence has become too weak to move them.
        lambda_lobe: weight of an L2 penalty on the global lobe's logits (specular, roughness) moving from the
            base's, and on the specular's and roughness's detail weights: one photo's evidence on a lobe's
            width and level runs out after a few hundred steps (a glossy black leather's lobe narrows and
            brightens at the optimiser's pace), and a prior holds it there. 0 (off): it also holds wrong base
            lobes (``benchmarks/results/notes/capture_maps.md``, session 20).
        lambda_leak: weight of :func:`shading_leak`, the squared correlation between the diffuse's detail and
            the relief's lean toward the flash: which way a normal leans relative to the flash cannot predict
            the albedo of a material whose maps do not depend on where the flash was. 0 (off): a correlation is
            both shading left in the diffuse and a relief that follows the albedo (:func:`shading_leak`), and
            through the diffuse the fit meets it by deepening the relief it has, right or wrong (sessions 20
            and 21, as above).
        held_implied_lobe: the diffuse from the photo (``from_photo``) is solved with the lobe's value but not
            its gradient, so that the lobe answers to the render and not to the rings' terms through the
            diffuse it implies away from the highlight (measured, not kept: ``benchmarks/results/notes/
            capture_maps.md``, session 20).
        placebo: L_stationary judged against the same terms around four other centres, ``placebo`` · the
            short side above, below, left and right of the highlight (their value taken as given): only what
            the rings around the highlight show beyond what rings anywhere else show is penalised. A texture
            is not stationary at every scale (on 256² photos, the true maps of half the SuperTuxKart sets score
            an imprint above 0.15), and rings that must be alike pull the maps off the photo where the
            material itself varies. None (the default; measured, not better: ``benchmarks/results/notes/
            capture_maps.md``, session 19): the rings around the highlight alone, held to no spread at all.
        lambda_tilt: weight of an L2 penalty on the fitted tilt (the mean normal's slope, when ``"tilt"``
            is in ``fitted``): real normal maps rarely lean, so a lean needs the photo's evidence.
        free_highlight: L_base holds the diffuse only where the base's fit sees no highlight (weight
            (1 - share)², share = the fitted lobe's part of the pixel); everywhere alike when False.
        coarse_side, coarse_share: photos larger than ``coarse_side`` take the first ``coarse_share``
            of the steps on a copy of that size (None: all steps at full size).
        fitted: the parameter groups optimised (:data:`FIT_GROUPS`; :data:`DEFAULT_FITTED` by default);
            the others keep their base values.
        deshade: the diffuse is the flat-lit diffuse of the learned base divided by the shading of the
            current relief, times a fitted correction (which L_base holds near 1 outside the highlight),
            instead of a free map started from the base's: a diffuse that keeps the shading of the
            starting relief makes every other relief render the photo worse, and the fit then flattens
            the relief rather than move the shading out of the diffuse.
        from_photo: away from the highlight, the diffuse the fit starts each step from is the one that
            renders the photo exactly under the current relief and lobe (the render is linear in the
            diffuse, photo = A · ρd + B, so ρd = (photo − B) / A), blended toward the deshaded flat-lit
            diffuse by the base's highlight share (where the lobe dominates, (photo − B) / A divides the
            photo's noise and the lobe's error by little); then L_render no longer pulls the relief
            flat there, and the relief's gains can be fitted (``relief_gain``, ``heuristic_gain``) by
            what the other terms say of the diffuse (chosen on procedural materials of seed 2, 0.0481
            to 0.0466; ``benchmarks/probe_from_photo.py``, ``benchmarks/results/notes/capture_maps.md``).
        level_start: with ``from_photo`` (the default), the deshaded flat-lit diffuse that stands in where the lobe
            dominates is scaled, per channel and at every step, to the level of the diffuse solved from the photo
            where the base's fit sees no highlight (weights (1 − share)², clipped pixels left out). The flat-lit
            diffuse keeps what the base's lobe does not explain of the highlight (on a glossy near-black leather the
            base's specular is half the truth's and its diffuse three times the truth's), and the rings' mean terms
            then pull the diffuse solved from the photo up to it; the material's level is one number the photo
            gives where it is well conditioned (chosen on procedural seed 2, 0.0461 → 0.0444 at 200 steps;
            ``benchmarks/results/notes/capture_maps.md``, session 28).
        detail_steps: the specular's and roughness's dependence on the relief and the diffuse (``spec_w``,
            ``rough_w``) is fitted in the first ``detail_steps`` steps (coarse and fine stages counted as one budget),
            then held while everything else goes on, the global lobe included; None: fitted to the end. Past that
            budget the weights grow to make a too shallow relief glint as the true one does, through a specular that
            follows the diffuse's brightness: procedural seed 0's black leather, 200 → 800 steps, the weight on the
            log luminance 0.40 → 1.09 and the specular's std 0.027 → 0.102 (the truth's 0.003), its 800-step maps
            with the 200-step lobe put back 0.1023 against 0.1231; held, 0.1039 → 0.1034, while glmark2's grass at
            128 px, whose global lobe starts far from the truth's, still falls 0.0713 → 0.0626 (held with the global
            lobe: 0.0712). Chosen on procedural seed 2 (``benchmarks/probe_fit_curve.py --set detail_steps=...``,
            ``benchmarks/results/notes/capture_maps.md``, session 29).
        relief_model: the learned relief prior's weights (a ``matforge train-relief`` run's
            ``relief.safetensors``); None: ``$MATFORGE_RELIEF_MODEL``, else the shipped prior.
        chroma_sigma, chroma_range: the result's diffuse keeps its intensity at each pixel and takes its chromaticity
            smoothed (:func:`smooth_chromaticity`, reach ``chroma_sigma`` px, range ``chroma_range`` in the log
            intensity; 0: not smoothed). One photo's colour at a pixel is the material's times the flash's plus
            the sensor's noise, strongest in a dark material's weakest channel, and the flash's white where the
            relief does not render a glint, while a material's colour changes at its features' edges, where the
            intensity changes too.
    """

    iterations: int = 200
    relief_prior: str = "both"
    lr: float = 0.02
    lambda_stationary: float = LAMBDA_STATIONARY
    lambda_base: float = LAMBDA_BASE
    lambda_height: float = LAMBDA_HEIGHT
    relief: float = BASE_RELIEF
    free_highlight: bool = True
    equalise_base: bool = True
    lambda_joint: float = LAMBDA_JOINT
    lambda_tilt: float = LAMBDA_TILT
    lambda_gain: float = LAMBDA_GAIN
    lambda_lobe: float = 0.0
    lambda_leak: float = 0.0
    correction_reach: float | None = CORRECTION_REACH
    placebo: float | None = None
    held_implied_lobe: bool = False
    lambda_chroma: float = LAMBDA_CHROMA
    diffuse_floor: float = DIFFUSE_FLOOR
    deshade: bool = True
    from_photo: bool = True
    level_start: bool = True
    detail_steps: int | None = DETAIL_STEPS
    heuristic_mix: float = 0.5
    coarse_side: int | None = 512
    coarse_share: float = 0.75
    fitted: tuple[str, ...] = DEFAULT_FITTED
    relief_model: str | None = None
    chroma_sigma: float = CHROMA_SIGMA
    chroma_range: float = CHROMA_RANGE

    def __post_init__(self) -> None:
        object.__setattr__(self, "fitted", tuple(self.fitted))
        unknown = [g for g in self.fitted if g not in FIT_GROUPS]
        if unknown or not self.fitted:
            raise UserError(f"fitted must name one or more of {', '.join(FIT_GROUPS)}, got {list(self.fitted)}")
        if self.relief_prior not in RELIEF_PRIORS:
            raise UserError(f"unknown relief prior {self.relief_prior!r}; use one of {', '.join(RELIEF_PRIORS)}")
        if self.iterations < 0:
            raise UserError(f"iterations must be non-negative, got {self.iterations}")
        if not self.lr > 0:
            raise UserError(f"lr must be positive, got {self.lr}")
        if min(self.lambda_stationary, self.lambda_base, self.lambda_height, self.lambda_joint,
               self.lambda_chroma, self.lambda_gain, self.lambda_lobe, self.lambda_leak) < 0:
            raise UserError("the loss weights must be non-negative")
        if not (math.isfinite(self.relief) and 0.0 <= self.relief <= 4.0):
            raise UserError(f"relief must be between 0 and 4, got {self.relief}")
        if self.coarse_side is not None and self.coarse_side < 64:
            raise UserError(f"coarse_side must be at least 64 pixels or None, got {self.coarse_side}")
        if not 0.0 <= self.diffuse_floor < 1.0:
            raise UserError(f"diffuse_floor must be in [0, 1), got {self.diffuse_floor}")
        if self.correction_reach is not None and not 0.05 <= self.correction_reach <= 1.0:
            raise UserError(f"correction_reach must be a roughness in [0.05, 1] or None, got {self.correction_reach}")
        if self.placebo is not None and not 0.05 <= self.placebo <= 0.5:
            raise UserError(f"placebo must be a fraction of the short side in [0.05, 0.5] or None, got {self.placebo}")
        if self.detail_steps is not None and self.detail_steps < 0:
            raise UserError(f"detail_steps must be non-negative or None, got {self.detail_steps}")
        if not 0.0 <= self.coarse_share < 1.0:
            raise UserError(f"coarse_share must be in [0, 1), got {self.coarse_share}")
        if not (0.0 <= self.chroma_sigma <= 16.0 and self.chroma_range > 0):
            raise UserError(f"chroma_sigma must be in [0, 16] px and chroma_range positive, got {self.chroma_sigma} "
                            f"and {self.chroma_range}")


def _gauss(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """Gaussian blur of ``(B, C, H, W)`` with reflected borders, as a product in the Fourier domain.

    The losses blur every step with kernels of up to S/64 sigma; in the Fourier domain the cost (and
    that of the gradient) does not depend on the kernel's width.
    """
    r = min(math.ceil(3.0 * sigma), x.shape[-2] - 1, x.shape[-1] - 1)
    xp = F.pad(x, (r, r, r, r), mode="reflect")
    h, w = xp.shape[-2:]
    fy = torch.fft.fftfreq(h, device=x.device, dtype=x.dtype).view(-1, 1)
    fx = torch.fft.rfftfreq(w, device=x.device, dtype=x.dtype).view(1, -1)
    transfer = torch.exp(-2.0 * (math.pi * sigma) ** 2 * (fy * fy + fx * fx))
    out = torch.fft.irfft2(torch.fft.rfft2(xp) * transfer, s=(h, w))
    return out[..., r:h - r, r:w - r]


def ring_weights(h: int, w: int, centre: tuple[float, float] | None, rings: int = RINGS,
                 grid: int = GRID, device=None, dtype=torch.float32) -> torch.Tensor:
    """Soft ring memberships ``(rings, gh, gw)`` of the cells of a pooled grid, each ring summing to 1.

    Rings are centred on the highlight (``centre`` in photo pixels, (row, column); the photo centre
    by default) and spaced evenly up to the farthest cell.
    """
    gh, gw = max(4, round(grid * h / min(h, w))), max(4, round(grid * w / min(h, w)))
    cy, cx = ((h - 1) / 2.0, (w - 1) / 2.0) if centre is None else centre
    ys = (torch.arange(gh, device=device, dtype=dtype) + 0.5) * h / gh - 0.5 - cy
    xs = (torch.arange(gw, device=device, dtype=dtype) + 0.5) * w / gw - 0.5 - cx
    r = torch.sqrt(ys.view(-1, 1) ** 2 + xs.view(1, -1) ** 2)
    edges = torch.linspace(0.0, float(r.max()), rings, device=device, dtype=dtype)
    width = float(edges[1] - edges[0]) if rings > 1 else 1.0
    m = torch.exp(-0.5 * ((r.unsqueeze(0) - edges.view(-1, 1, 1)) / (0.6 * width)) ** 2)
    return m / m.sum(dim=(-2, -1), keepdim=True)


def placebo_rings(h: int, w: int, centre: tuple[float, float] | None, offset: float,
                  device=None, dtype=torch.float32) -> torch.Tensor:
    """``(5, rings, gh, gw)``: the :func:`ring_weights` around the highlight, then around four placebo centres
    ``offset`` · the short side above, below, left and right of it (:attr:`StationaryConfig.placebo`)."""
    cy, cx = ((h - 1) / 2.0, (w - 1) / 2.0) if centre is None else centre
    d = offset * min(h, w)
    return torch.stack([ring_weights(h, w, (cy + dy, cx + dx), device=device, dtype=dtype)
                        for dy, dx in ((0.0, 0.0), (-d, 0.0), (d, 0.0), (0.0, -d), (0.0, d))])


def calibrated_stationarity(l_stat: torch.Tensor) -> torch.Tensor:
    """L_stationary over :func:`placebo_rings` ``(5,)``: what the highlight's rings show beyond the placebos'
    mean, which is taken as given (a map cannot lower its loss by varying more elsewhere)."""
    return (l_stat[0] - l_stat[1:].mean().detach()).clamp_min(0.0)


def equalise_contrast(x: torch.Tensor, rings: torch.Tensor, sigma: float) -> torch.Tensor:
    """``x`` ``(1, 1, H, W)`` with its detail x − G_σ(x) rescaled, ring by ring, to the mean contrast of
    all rings: a map whose contrast depends on the distance to the flash made stationary in that
    respect (the gain varies smoothly, the pattern is kept)."""
    smooth = _gauss(x, sigma)
    detail = x - smooth
    ring_contrast = _ring_means(detail.abs(), rings)[..., 0, :].clamp_min(1e-12)
    membership = rings / rings.amax(dim=(-2, -1), keepdim=True)      # each ring's own shape, peak 1
    gain = (membership * (ring_contrast.mean() / ring_contrast).view(-1, 1, 1)).sum(0) / membership.sum(0)
    gain = F.interpolate(gain.view(1, 1, *gain.shape), size=x.shape[-2:], mode="bilinear", align_corners=False)
    return smooth + detail * gain


def _ring_means(field: torch.Tensor, rings: torch.Tensor) -> torch.Tensor:
    """Means of each channel of ``field`` ``(1, C, h, w)`` (pooled to the rings' grid) over each ring, ``(C, rings)``;
    for several sets of rings ``(S, rings, gh, gw)``, ``(S, C, rings)``."""
    pooled = F.adaptive_avg_pool2d(field, rings.shape[-2:])[0]
    return torch.einsum("chw,...rhw->...cr", pooled, rings)


def ring_spread(field: torch.Tensor, rings: torch.Tensor) -> torch.Tensor:
    """Variance over the rings of the log of the ring means of a positive ``field`` ``(1, C, h, w)``,
    summed over the channels. Means first, then the log: a log before averaging would let a few strong
    cells hide among weak ones (a geometric mean stays level while the mean rises)."""
    means = torch.log(_ring_means(field, rings) + 1e-6)
    return ((means - means.mean(dim=-1, keepdim=True)) ** 2).mean(dim=-1).sum(dim=-1)


def stationarity_loss(m: torch.Tensor, rings: torch.Tensor, sigma: float, with_mean: bool) -> torch.Tensor:
    """L_stationary of a map ``(1, C, H, W)``: spread over the rings of each channel's local contrast
    |m − G_σ(m)| (and, ``with_mean``, of the map itself), summed over the channels (:func:`ring_spread`)."""
    loss = ring_spread((m - _gauss(m, sigma)).abs(), rings)
    return loss + ring_spread(m, rings) if with_mean else loss


def joint_stationarity_loss(d: torch.Tensor, z: torch.Tensor, rings: torch.Tensor, sigma: float) -> torch.Tensor:
    """The shape of the detail must not depend on the distance to the flash either: per ring, the
    correlation of the diffuse luminance's detail with the height's, and the skewness of the diffuse
    detail (dark outlines and bright rims have the same contrast, not the same skew); their variance
    over the rings."""
    dd, dz = d - _gauss(d, sigma), z - _gauss(z, sigma)
    v_d, v_z = _ring_means(dd * dd, rings)[..., 0, :], _ring_means(dz * dz, rings)[..., 0, :]
    corr = _ring_means(dd * dz, rings)[..., 0, :] / torch.sqrt(v_d * v_z + 1e-12)
    skew = _ring_means(dd ** 3, rings)[..., 0, :] / (v_d + 1e-12) ** 1.5
    return (((corr - corr.mean(dim=-1, keepdim=True)) ** 2).mean(dim=-1)
            + 0.1 * ((skew - skew.mean(dim=-1, keepdim=True)) ** 2).mean(dim=-1))


#: The learned height loses what varies more slowly than a Gaussian of this fraction of the short side.
LEARNED_HIGHPASS = 1.0 / 16.0


def shading_leak(diffuse: torch.Tensor, normal: torch.Tensor, l_dir: torch.Tensor, sigma: float) -> torch.Tensor:
    """The correlation, over the map, between the detail of the diffuse's luminance and that of the normal's
    lean toward the flash, n_xy · l_xy (each less a Gaussian blur of ``sigma``); ``(B,)``.

    Under a co-located flash the shading of a pixel rises as its normal leans toward the light, which
    points at the flash from every pixel: the lean's sign flips across the highlight, the albedo's
    pattern does not. The true maps of the bench suites' 53 photos (procedural seeds 0 and 1, SuperTuxKart,
    glmark2, Cube 2) score within ±0.06. A high score has two causes that it cannot tell apart: shading of
    the true relief left in the diffuse, and a normal map whose relief follows the albedo's pattern (a shape
    from shading that read bright albedo as a lean toward the flash), against which even the true diffuse
    scores high. On the default capture both are there (``benchmarks/probe_leak_sources.py``: the true
    diffuse against the fitted normals +0.16 on SuperTuxKart, +0.24 on procedural seed 0; the fitted diffuse
    against the true normals +0.24 and +0.21).
    """
    a = luminance(diffuse)
    t = (normal[:, :2] * l_dir[:, :2]).sum(dim=1, keepdim=True)
    a = a - _gauss(a, sigma)
    t = t - _gauss(t, sigma)
    a = a - a.mean(dim=(-2, -1), keepdim=True)
    t = t - t.mean(dim=(-2, -1), keepdim=True)
    cov = (a * t).mean(dim=(1, 2, 3))
    return cov / torch.sqrt((a * a).mean(dim=(1, 2, 3)) * (t * t).mean(dim=(1, 2, 3))).clamp_min(1e-12)


def shading_leak_under(diffuse: torch.Tensor, normal: torch.Tensor, settings: RenderSettings = PAPER) -> float:
    """:func:`shading_leak` of one map pair ``(1, C, H, W)`` under the flash of ``settings``, with the flash-imprint
    score's blur (σ = S/64, S the short side), as the fit and the probes score it."""
    h, w = normal.shape[-2:]
    l_dir = light_and_view(surface_points(h, w, pixel_centers=settings.pixel_centers, device=normal.device,
                                          dtype=normal.dtype), settings)[0]
    return float(shading_leak(diffuse, normal, l_dir, min(h, w) / 64.0))


def learned_base(photo: torch.Tensor, settings: RenderSettings = PAPER, highpass: float | None = LEARNED_HIGHPASS,
                 model: str | None = None) -> MaterialMaps:
    """The base of the learned relief prior: the relief prior's height and normal, the heuristic's
    diffuse (at relief 0) divided by the cosine the learned tilt costs under the flash (so the input view
    still re-renders as the photo), the heuristic's global specular and roughness.

    The height is high-passed (minus its Gaussian blur of σ = ``highpass`` · short side): one flash photo
    does not tell the relief's slowest variations, and what the network reads there follows the flash
    (a dip under the highlight, the height-mean imprint). ``model`` is the prior's weights file
    (:func:`matforge.methods.relief.model_io.load_model`'s default when None).
    """
    from matforge.methods.relief.infer import learned_height

    flat = heuristic_maps(photo, settings=settings, relief=0.0)
    _, _, h, w = photo.shape
    z = learned_height(photo, settings, model=model)
    if highpass:
        z = z - _gauss(z, highpass * min(h, w))
    lo, hi = torch.quantile(z.flatten(), torch.tensor([0.001, 0.999], dtype=z.dtype, device=z.device))
    span = float((hi - lo).clamp_min(1e-6))
    height = ((z - lo) / span).clamp(0.0, 1.0)
    # the normal of the stored height (the fit starts from height · span)
    normal = height_to_normal(height * span, scale=1.0)
    l, _, _ = light_and_view(surface_points(h, w, pixel_centers=settings.pixel_centers, device=photo.device,
                                            dtype=photo.dtype), settings)
    diffuse = deshade(flat.diffuse, normal, l, 1e-2).clamp(0.0, 1.0)
    return MaterialMaps(diffuse=diffuse, specular=flat.specular, roughness=flat.roughness, normal=normal,
                        height=height,
                        extra={**flat.extra, "method": "learned-base", "height_scale": span, "height_offset": float(lo),
                               # the heuristic's height is the same at every relief: "both" reuses it
                               "heuristic_height": flat.height, "flat_diffuse": flat.diffuse})


def _brdf_features(z: torch.Tensor, diffuse: torch.Tensor) -> torch.Tensor:
    """``(1, 2, H, W)``: the height and the diffuse's log luminance, each less its mean over its
    standard deviation, detached. The specular and roughness of a material follow what it is made of at each
    place (a groove rougher than the grain around it), which the relief and the diffuse show everywhere
    while the highlight shows the lobe in one place only."""
    logl = torch.log(luminance(diffuse).clamp_min(1e-4))
    f = torch.cat([z, logl], dim=1).detach()
    return (f - f.mean(dim=(-2, -1), keepdim=True)) / f.std(dim=(-2, -1), keepdim=True).clamp_min(1e-6)


def floor_passing_gradient(x: torch.Tensor, floor: float) -> torch.Tensor:
    """``x`` clamped from below at ``floor``, with the gradient of ``x`` itself (straight through): a value held at
    the floor still learns which way to go."""
    return x + (x.clamp_min(floor) - x).detach()


def _logit(x: torch.Tensor, eps: float = 1e-3) -> torch.Tensor:
    return torch.logit(x.clamp(eps, 1.0 - eps))


def stationary_maps(linear_photo: torch.Tensor, *, settings: RenderSettings = PAPER,
                    config: StationaryConfig = StationaryConfig(), centre: tuple[float, float] | None = None,
                    base: MaterialMaps | None = None, progress=None, history: list | None = None,
                    snapshots: dict[int, MaterialMaps] | None = None, state: dict | None = None) -> MaterialMaps:
    """Maps of one linear flash photo ``(1, 3, H, W)`` taken under ``settings`` (module docstring).

    ``centre`` is the highlight in pixels (row, column; the photo centre by default, where
    :func:`matforge.io.prepare.prepare_photo` puts it). ``base`` is the heuristic's maps at
    ``config.relief`` (computed when ``None``). ``progress(i, n)`` is called after each step;
    ``history`` (a list) receives ``(step, loss terms)`` every 10 steps. ``snapshots``, a dict whose
    keys are step counts, receives the maps after that many steps (for curves of error against
    iterations from one run); the keys beyond ``config.iterations`` are left alone.

    Photos larger than ``config.coarse_side`` take the first ``coarse_share`` of the steps on a copy
    of that size (the global values and the per-pixel corrections carry over, enlarged), the rest
    at full size; ``state`` (a dict) receives the optimised variables, and, when it holds them on
    entry, starts from them.
    """
    if linear_photo.dim() != 4 or linear_photo.shape[0] != 1:
        raise UserError(f"stationary_maps takes one photo (1, 3, H, W), got {tuple(linear_photo.shape)}")
    photo = linear_photo.detach().clamp_min(0.0)
    _, _, h, w = photo.shape
    if (config.coarse_side is not None and max(h, w) > config.coarse_side and config.iterations > 1
            and config.coarse_share > 0 and snapshots is None):
        return _coarse_to_fine(photo, settings, config, centre, base, progress, history, state)
    learned = config.relief_prior in ("learned", "both")
    if base is None:
        base = (learned_base(photo, settings, model=config.relief_model) if learned
                else heuristic_maps(photo, settings=settings, relief=config.relief))
    fit = base.extra.get("fit")
    s_g, r_g = (float(fit[0, 1]), float(fit[0, 2])) if fit is not None else (0.04, 0.5)
    # a fit without any highlight gives s = 0; the logits below need an open interval
    s_g, r_g = min(max(s_g, 0.005), 0.995), min(max(r_g, ROUGHNESS_FLOOR), 0.995)
    dev, dt = photo.device, photo.dtype
    points = surface_points(h, w, pixel_centers=settings.pixel_centers, device=dev, dtype=dt)
    l_dir = light_and_view(points, settings)[0]
    short = min(h, w)
    sigma = short / 64.0   # the blur of the flash-imprint score
    # the rings L_stationary is taken over: the highlight's, and the placebo centres' after them
    if config.placebo is None:
        rings = stat_rings = ring_weights(h, w, centre, device=dev, dtype=dt)
    else:
        stat_rings = placebo_rings(h, w, centre, config.placebo, device=dev, dtype=dt)
        rings = stat_rings[0]
    clipped = (photo.amax(dim=1, keepdim=True) >= CLIP_LEVEL).to(dt)
    target = linear_to_srgb(photo.clamp(0.0, 1.0))

    # The base's height in the normal map's pixel units (its normal is height_to_normal(z0, 1)).
    z0 = base.height * float(base.extra.get("height_scale", HEIGHT_RELIEF * config.relief * w))
    if config.equalise_base:
        # both starting heights carry the flash: the heuristic's contrast is highest under the highlight
        # (it reads the sparkle as relief), the learned prior's lowest (there a tilt barely changes the
        # brightness, so the network sees less relief)
        z0 = equalise_contrast(z0, rings, sigma)
    # "both": the heuristic's (equalised) height as a second pattern with its own fitted gain
    z_h = None
    if config.relief_prior == "both" and base.extra.get("method") == "learned-base":
        z_h = equalise_contrast(base.extra["heuristic_height"] * (HEIGHT_RELIEF * config.relief * w), rings, sigma)
        z_h = z_h - z_h.mean()
    d_base = _logit(base.diffuse)
    # How much of each pixel the base's fit calls highlight: there the diffuse is left to the other terms.
    irr, lobe = flat_terms(h, w, torch.tensor([r_g]), settings, photo)
    share = (s_g * lobe / (s_g * lobe + max(float(fit[0, 0]) if fit is not None else 0.1, 1e-3) * irr)).clamp(0, 1)
    base_weight = (1.0 - share) ** 2 if config.free_highlight else torch.ones_like(share)
    reach = 1.0
    if config.correction_reach is not None:
        # the irradiance of a flat sample does not depend on the roughness: the base's fit's is reused
        ratio = flat_terms(h, w, torch.tensor([config.correction_reach]), settings, photo)[1] / irr.clamp_min(1e-12)
        reach = torch.maximum(ratio / ratio.amax(), share)
    fitted = set(config.fitted)
    params = {
        "diffuse": d_base.clone().requires_grad_("diffuse" in fitted),
        "dz": torch.zeros_like(z0, requires_grad="relief_detail" in fitted),
        "log_gain": torch.zeros((), device=dev, dtype=dt, requires_grad="relief_gain" in fitted),
        "h_gain": torch.full((), config.heuristic_mix, device=dev, dtype=dt,
                             requires_grad=z_h is not None and "heuristic_gain" in fitted),
        "spec": torch.tensor(math.log(s_g / (1 - s_g)), device=dev, dtype=dt, requires_grad="specular" in fitted),
        "rough": torch.tensor(math.log(r_g / (1 - r_g)), device=dev, dtype=dt, requires_grad="roughness" in fitted),
        "tilt": torch.zeros(2, device=dev, dtype=dt, requires_grad="tilt" in fitted),
        # logit(specular) and logit(roughness) as global linear functions of the relief's and the diffuse's
        # (normalised) values at each pixel (:func:`_brdf_features`)
        "spec_w": torch.zeros(2, device=dev, dtype=dt, requires_grad="specular_detail" in fitted),
        "rough_w": torch.zeros(2, device=dev, dtype=dt, requires_grad="roughness_detail" in fitted),
    }
    follows_relief = config.deshade and "flat_diffuse" in base.extra
    if follows_relief:
        # the diffuse is the photo's flat-lit diffuse divided by the current relief's shading (times a
        # fitted correction): a change of relief changes the diffuse with it, so that the input view
        # alone cannot prefer one relief over another and the relief is decided by what can tell
        flat_d = base.extra["flat_diffuse"]
        # the heuristic's guess clips dark channels to 0 under the highlight (its detail's z-scores reach
        # -3 there), and a diffuse started at 0 stays there: the logit's slope is nil (gold grooves on a
        # brown leather, where blue is clipped first)
        flat_d = torch.maximum(flat_d, config.diffuse_floor * share * flat_d.mean(dim=(-2, -1), keepdim=True))
        params["diffuse"] = torch.zeros_like(d_base, requires_grad="diffuse" in fitted)
    if state is not None and "dz" in state:
        with torch.no_grad():
            params["diffuse"].copy_(state["diffuse_offset"] + (0.0 if follows_relief else d_base))
            params["dz"].copy_(state["dz"])
            for k in ("log_gain", "h_gain", "spec", "rough", "tilt", "spec_w", "rough_w"):
                if k in state:
                    params[k].copy_(state[k])
    opt = torch.optim.Adam([p for p in params.values() if p.requires_grad], lr=config.lr)
    lobe0 = (math.log(s_g / (1 - s_g)), math.log(r_g / (1 - r_g)))   # the base's lobe, whatever state says
    brdf_detail = params["spec_w"].requires_grad or params["rough_w"].requires_grad

    # where the level of the start is read (``level_start``): the same at every step; a photo whose lobe dominates
    # nearly everywhere gives no level to go by
    level_trust = (1.0 - share) ** 2 * (1.0 - clipped) if config.level_start else None
    if level_trust is not None and float(level_trust.mean()) <= 0.01:
        level_trust = None

    def current() -> dict[str, torch.Tensor]:
        z = params["log_gain"].exp() * z0 + params["dz"]
        if z_h is not None:
            z = z + params["h_gain"] * z_h
        normal = height_to_normal(z, scale=1.0)
        if params["tilt"].requires_grad:
            # the tilt is a slope added to the relief's (x right, y up), not a plane in the height
            t = params["tilt"].view(1, 2, 1, 1)
            normal = normalize(torch.cat([normal[:, :2] / normal[:, 2:3] + t, torch.ones_like(z)], dim=1))
        if follows_relief:
            start = deshade(flat_d, normal, l_dir, 0.05).clamp(1e-3, 1.0 - 1e-3)
            diffuse = torch.sigmoid(_logit(start) + reach * params["diffuse"])
        else:
            diffuse = torch.sigmoid(params["diffuse"])
        # specular and roughness are global functions of stationary maps: stationary by construction,
        # fitted where the highlight shows them (their features come from the deshaded diffuse, which does
        # not depend on the lobe; the diffuse from the photo does)
        spec, rough = params["spec"], params["rough"]
        if brdf_detail:
            f = _brdf_features(z, diffuse)
            spec = spec + (params["spec_w"].view(1, 2, 1, 1) * f).sum(1, keepdim=True)
            rough = rough + (params["rough_w"].view(1, 2, 1, 1) * f).sum(1, keepdim=True)
        specular = torch.sigmoid(spec).expand_as(z)
        # the floor passes the gradient through: a pixel the detail sends below it (an outlier of the features)
        # would otherwise never come back, and the detail's weights grow on the others (seed 0's weathered pine
        # went to roughness 0.05-0.63 by 800 steps, the truth's 0.65-0.8; notes/capture_maps.md, session 28)
        roughness = floor_passing_gradient(torch.sigmoid(rough), ROUGHNESS_FLOOR).expand_as(z)
        out = dict(diffuse=diffuse, z=z, specular=specular, roughness=roughness, normal=normal)
        if config.from_photo and follows_relief:
            # the render is linear in the diffuse, A · ρd + B: the diffuse that renders the photo is
            # (photo − B) / A, trusted by the share of the pixel the lobe leaves to it; clipped pixels
            # do not tell it
            a_term, b_term = shade_terms(specular, roughness, normal, points, settings)
            a_imp, b_imp = a_term, b_term
            if config.held_implied_lobe:
                a_imp, b_imp = shade_terms(specular.detach(), roughness.detach(), normal, points, settings)
            implied = ((photo - b_imp) / a_imp.clamp_min(1e-6)).clamp(1e-3, 1.0 - 1e-3)
            if level_trust is not None:
                level = ((level_trust * implied).sum(dim=(-2, -1), keepdim=True)
                         / (level_trust * start).sum(dim=(-2, -1), keepdim=True).clamp_min(1e-8))
                start = (start * level).clamp(1e-3, 1.0 - 1e-3)
            implied = torch.where(clipped > 0, start, (1.0 - share) * implied + share * start)
            out["diffuse"] = torch.sigmoid(_logit(implied) + reach * params["diffuse"])
            out["render_terms"] = (a_term, b_term)
        return out

    def result() -> MaterialMaps:
        with torch.no_grad():
            m = current()
            z = m["z"]
            diffuse = smooth_chromaticity(m["diffuse"], config.chroma_sigma, config.chroma_range)
            lo, hi = torch.quantile(z.flatten(), torch.tensor([0.001, 0.999], dtype=dt, device=dev))
            span = float((hi - lo).clamp_min(1e-6))
            height = ((z - lo) / span).clamp(0.0, 1.0)
            a_fit = float(fit[0, 0]) if fit is not None else 0.0
            return MaterialMaps(diffuse=diffuse, specular=m["specular"].contiguous().clone(),
                                roughness=m["roughness"].contiguous().clone(), normal=m["normal"], height=height,
                                extra={"method": "stationary", "settings": settings.to_dict(), "height_scale": span,
                                       "relief_gain": float(params["log_gain"].exp()) * config.relief,
                                       # logit-space weights of the (height, log luminance) features
                                       "brdf_detail": {"specular": [float(v) for v in params["spec_w"]],
                                                       "roughness": [float(v) for v in params["rough_w"]]},
                                       "tilt": [float(v) for v in params["tilt"]],
                                       "fit": torch.tensor([[a_fit, float(torch.sigmoid(params["spec"])),
                                                             float(torch.sigmoid(params["rough"]))]])})

    if snapshots is not None and 0 in snapshots:
        snapshots[0] = result()
    for step in range(config.iterations):
        m = current()
        if "render_terms" in m:
            img = m["render_terms"][0] * m["diffuse"] + m["render_terms"][1]
        else:
            img = shade(m["diffuse"], m["specular"], m["roughness"], m["normal"], points, settings)
        rendered = linear_to_srgb(img.clamp(0.0, 1.0))
        diff = rendered - target
        # clipped pixels only bound the render from below
        l_render = torch.where(clipped > 0, (-diff).clamp_min(0.0), diff.abs()).mean()
        # each colour channel and the luminance: channels can keep their contrast while their sum does not
        l_stat = (stationarity_loss(torch.cat([m["diffuse"], luminance(m["diffuse"])], dim=1), stat_rings, sigma,
                                    with_mean=True)
                  + stationarity_loss(m["z"], stat_rings, sigma, with_mean=False)
                  + config.lambda_joint * joint_stationarity_loss(luminance(m["diffuse"]), m["z"], stat_rings, sigma))
        if config.lambda_chroma > 0:
            l_stat = l_stat + config.lambda_chroma * stationarity_loss(chromaticity(m["diffuse"]), stat_rings, sigma,
                                                                       with_mean=True)
        l_base = (base_weight * (params["diffuse"] - (0.0 if follows_relief else d_base)) ** 2).mean()
        l_height = (params["dz"] ** 2).mean()
        if brdf_detail:
            # the features are stationary only as far as the maps they come from are: the maps they make
            # are held to it too
            l_stat = l_stat + stationarity_loss(torch.cat([m["specular"], m["roughness"]], dim=1), stat_rings, sigma,
                                                with_mean=True)
        if config.placebo is not None:
            l_stat = calibrated_stationarity(l_stat)
        if config.lambda_leak > 0:
            # through the diffuse alone (the lean detached): the diffuse solved from the photo drops the shading
            # when the relief renders it, which a normal turned away from the diffuse's pattern would not do
            l_stat = l_stat + config.lambda_leak * shading_leak(m["diffuse"], m["normal"].detach(), l_dir,
                                                                sigma).pow(2).sum()
        loss = (l_render + config.lambda_stationary * l_stat + config.lambda_base * l_base
                + config.lambda_height * l_height + config.lambda_tilt * (params["tilt"] ** 2).sum())
        if config.lambda_gain > 0:
            h_change = (params["h_gain"] - config.heuristic_mix) / max(config.heuristic_mix, 0.1)
            loss = loss + config.lambda_gain * (params["log_gain"] ** 2 + h_change ** 2)
        if config.lambda_lobe > 0:
            loss = loss + config.lambda_lobe * ((params["spec"] - lobe0[0]) ** 2 + (params["rough"] - lobe0[1]) ** 2
                                                + (params["spec_w"] ** 2).sum() + (params["rough_w"] ** 2).sum())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if config.detail_steps is not None and step >= config.detail_steps:
            # the detail weights are held from here on (:attr:`StationaryConfig.detail_steps`); a parameter without a
            # gradient is left alone by Adam, moments included
            params["spec_w"].grad = params["rough_w"].grad = None
        opt.step()
        if history is not None and step % 10 == 0:
            history.append((step, {"render": float(l_render.detach()), "stationary": float(l_stat.detach()),
                                   "base": float(l_base.detach()), "gain": float(params["log_gain"].detach().exp())}))
        if snapshots is not None and step + 1 in snapshots:
            snapshots[step + 1] = result()
        if progress is not None:
            progress(step + 1, config.iterations)
    if state is not None:
        state.update({k: v.detach().clone() for k, v in params.items() if k != "diffuse"})
        state["diffuse_offset"] = (params["diffuse"] - (0.0 if follows_relief else d_base)).detach().clone()
    return result()


def _coarse_to_fine(photo, settings, config, centre, base, progress, history, state) -> MaterialMaps:
    """:func:`stationary_maps` on a copy of ``config.coarse_side``, then the remaining steps at full size."""
    _, _, h, w = photo.shape
    f = config.coarse_side / max(h, w)
    size = (max(16, round(h * f)), max(16, round(w * f)))
    small = F.interpolate(photo, size=size, mode="area")
    n_coarse = max(1, round(config.iterations * config.coarse_share))
    carried: dict = {}
    small_centre = None if centre is None else ((centre[0] + 0.5) * size[0] / h - 0.5,
                                                (centre[1] + 0.5) * size[1] / w - 0.5)
    total = config.iterations
    # the coarse result itself is not used (only ``carried``): its chromaticity is not smoothed
    stationary_maps(small, settings=settings, config=dataclasses.replace(config, iterations=n_coarse, coarse_side=None,
                                                                         chroma_sigma=0.0),
                    centre=small_centre, progress=None if progress is None else (lambda i, n: progress(i, total)),
                    history=history, state=carried)
    # per-pixel corrections enlarged; heights are in pixel units, so they grow with the pixel count
    grow = max(h / size[0], w / size[1])
    carried["diffuse_offset"] = F.interpolate(carried["diffuse_offset"], size=(h, w), mode="bilinear",
                                              align_corners=False)
    carried["dz"] = grow * F.interpolate(carried["dz"], size=(h, w), mode="bilinear", align_corners=False)
    fine = dataclasses.replace(config, iterations=total - n_coarse, coarse_side=None,
                               detail_steps=None if config.detail_steps is None
                               else max(0, config.detail_steps - n_coarse))
    out = stationary_maps(photo, settings=settings, config=fine, centre=centre, base=base,
                          progress=None if progress is None else (lambda i, n: progress(n_coarse + i, total)),
                          history=history, state=carried)
    if state is not None:
        state.update(carried)
    return out
