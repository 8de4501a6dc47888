"""Evaluation metrics for recovered and synthesised material maps.

Three kinds, for three kinds of result:

1. **Pixel-aligned map errors** (:func:`map_errors`): the result has the reference's size and pixel
   grid (the paper's Sec. 4.2 pixel-aligned variant, Fig. 9). RMSE of diffuse in sRGB, of specular
   and roughness as stored (linear), and the angle between normals in degrees (mean, 95th percentile).
2. **Render errors** (:func:`render_errors`): both map sets rendered with the same renderer under
   the fixed novel conditions of :mod:`matforge.simulation.photo` (four off-axis point lights and
   one off-axis view with its flash), compared by RMSE in sRGB, SSIM and LPIPS.
3. **Synthesis metrics** for results that are not pixel-aligned (the 2x synthesis, brute-force
   quilting; the paper's Fig. 12 shows them without errors): sliced Wasserstein distance
   (:func:`swd_vgg`) and Gram-matrix distance (:func:`gram_distance`) of VGG16 features of renders,
   the cross-map consistency (:func:`cross_map_consistency`: against the truth, and against the
   maps a result was synthesised from, which isolates synthesis) and the tileability seam score
   (:func:`seam_score`).

Convention
----------
Maps are :class:`~matforge.materials.maps.MaterialMaps` (linear, ``(B, C, H, W)``); images are
``(B, 3, H, W)``. "sRGB" means the exact sRGB encoding of a linear value clamped to [0, 1]. Metrics
return ``(B,)`` tensors (one value per batch item) unless they say otherwise; the ``*_errors`` and
``synthesis_metrics`` summaries return plain floats, averaged over the batch.
"""

from __future__ import annotations

import math

import kornia.metrics
import numpy as np
import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.perceptual.features import get_features, get_lpips
from matforge.materials.maps import MaterialMaps, chromaticity, linear_to_srgb
from matforge.simulation.photo import NOVEL_CONDITIONS, Condition, render_novel
from matforge.render.flash import PAPER, RenderSettings, render


# ---------------------------------------------------------------------------------------------
# pixel-aligned map errors
# ---------------------------------------------------------------------------------------------
def rmse(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Root-mean-square difference per batch item of two ``(B, ...)`` tensors; shape ``(B,)``."""
    if a.shape != b.shape:
        raise UserError(f"cannot compare tensors of shapes {tuple(a.shape)} and {tuple(b.shape)}")
    return torch.sqrt(((a - b) ** 2).flatten(1).mean(dim=1))


def angular_error_deg(n_pred: torch.Tensor, n_true: torch.Tensor) -> torch.Tensor:
    """Angle between unit normals ``(B, 3, H, W)`` in degrees, ``(B, 1, H, W)``.

    Uses atan2(|a × b|, a · b), which stays accurate for tiny angles where acos(a · b) does not.
    """
    cross = torch.linalg.cross(n_pred, n_true, dim=1).norm(dim=1, keepdim=True)
    dot = (n_pred * n_true).sum(dim=1, keepdim=True)
    return torch.rad2deg(torch.atan2(cross, dot))


def _check_aligned(pred: MaterialMaps, true: MaterialMaps) -> None:
    if pred.shape != true.shape:
        raise UserError(f"pixel-aligned errors need maps of the same batch and size, got {pred.shape} and "
                        f"{true.shape}; use the synthesis metrics for results of another size")


def map_errors(pred: MaterialMaps, true: MaterialMaps) -> dict[str, float]:
    """Pixel-aligned errors of ``pred`` against ``true``, averaged over the batch.

    Keys: ``diffuse_rmse_srgb``, ``specular_rmse`` (1- and 3-channel specular compared as RGB),
    ``roughness_rmse``, ``normal_mean_deg`` and ``normal_p95_deg`` (per-image mean and 95th percentile
    of the angular error).
    """
    _check_aligned(pred, true)
    spec_p, spec_t = pred.specular, true.specular
    if spec_p.shape[1] != spec_t.shape[1]:
        spec_p, spec_t = pred.specular_rgb(), true.specular_rgb()
    ang = angular_error_deg(pred.normal, true.normal).flatten(1)
    return {
        "diffuse_rmse_srgb": float(rmse(linear_to_srgb(pred.diffuse), linear_to_srgb(true.diffuse)).mean()),
        "specular_rmse": float(rmse(spec_p, spec_t).mean()),
        "roughness_rmse": float(rmse(pred.roughness, true.roughness).mean()),
        "normal_mean_deg": float(ang.mean(dim=1).mean()),
        "normal_p95_deg": float(torch.quantile(ang, 0.95, dim=1).mean()),
    }


# ---------------------------------------------------------------------------------------------
# render errors
# ---------------------------------------------------------------------------------------------
def ssim(a: torch.Tensor, b: torch.Tensor, window_size: int = 11) -> torch.Tensor:
    """Mean SSIM (Wang et al. 2004, Gaussian window σ = 1.5, valid region) of images in [0, 1]; ``(B,)``."""
    return kornia.metrics.ssim(a, b, window_size, max_val=1.0, padding="valid").flatten(1).mean(dim=1)


def lpips(a: torch.Tensor, b: torch.Tensor, net: str = "alex") -> torch.Tensor:
    """LPIPS distance of sRGB images in [0, 1], ``(B,)``; needs ``matforge weights fetch``."""
    model = get_lpips(net).to(a.device)
    with torch.no_grad():
        return model(a, b, normalize=True)


def novel_light_rmse(pred: MaterialMaps, pred_settings: RenderSettings, true: MaterialMaps,
                     true_settings: RenderSettings) -> float:
    """Mean over the novel conditions of the sRGB RMSE between renders (clamped to [0, 1]), each set of maps
    with its own settings (a method's renderer beside the photo's exposed one)."""
    with torch.no_grad():
        rp, rt = render_novel(pred, pred_settings), render_novel(true, true_settings)
    errors = [float(rmse(linear_to_srgb(rp[k]), linear_to_srgb(rt[k])).mean()) for k in rp]
    return sum(errors) / len(errors)


def least_squares_gain(pred: torch.Tensor, true: torch.Tensor, mask: torch.Tensor) -> float:
    """The gain g minimising Σ (g · pred − true)² over ``mask`` (1 where the mask is empty)."""
    m = mask.expand_as(true)
    p, t = pred[m], true[m]
    if p.numel() == 0:
        return 1.0
    return float((p * t).sum() / (p * p).sum().clamp_min(1e-12))


def gain_aligned_rmse(pred: torch.Tensor, true: torch.Tensor, mask: torch.Tensor) -> float:
    """RMSE of ``g · pred`` against ``true`` over ``mask``, g the least-squares gain."""
    m = mask.expand_as(true)
    if not bool(m.any()):
        return math.nan
    g = least_squares_gain(pred, true, mask)
    return float(((g * pred[m] - true[m]) ** 2).mean().sqrt())


def novel_light_rmse_after_gain(pred: MaterialMaps, true: MaterialMaps, settings: RenderSettings) -> float:
    """:func:`novel_light_rmse` of ``pred`` against ``true`` (both under ``settings``) after one least-squares gain
    (linear) on all of ``pred``'s renders: for photos whose exposure the capture cannot know (a phone's, a photo
    under another camera than the suite's), which a user's exposure leaves open anyway."""
    with torch.no_grad():
        rp, rt = render_novel(pred, settings), render_novel(true, settings)
    p, t = torch.cat([rp[k].flatten() for k in rp]), torch.cat([rt[k].flatten() for k in rp])
    g = least_squares_gain(p, t, torch.ones_like(t, dtype=torch.bool))
    errors = [float(rmse(linear_to_srgb((g * rp[k]).clamp(0, 1)), linear_to_srgb(rt[k].clamp(0, 1))).mean())
              for k in rp]
    return sum(errors) / len(errors)


def _mean_std(srgb: torch.Tensor) -> torch.Tensor:
    """Per-channel mean and standard deviation of ``(B, 3, H, W)``, ``(B, 6)``."""
    return torch.cat([srgb.mean((-2, -1)), srgb.std((-2, -1))], 1)


def cross_position_statistic(maps: MaterialMaps, photo: torch.Tensor, settings: RenderSettings = PAPER, *,
                             tile: int = 64, pairs: int = 150, stats=_mean_std) -> float:
    """Mean over random tile pairs (A, B) of |stats(A's maps rendered at B's view and light) − stats(the
    photo's B)|, both clamped to [0, 1] and sRGB-encoded (a stationary material's maps should render
    anywhere as the photo looks there)."""
    from matforge.render.flash import shade, surface_points

    size = photo.shape[-1]
    pts = surface_points(*photo.shape[-2:], pixel_centers=settings.pixel_centers)
    g = torch.Generator().manual_seed(0)
    total = 0.0
    with torch.no_grad():
        for _ in range(pairs):
            ra, ca, rb, cb = torch.randint(0, size - tile, (4,), generator=g).tolist()
            a = (Ellipsis, slice(ra, ra + tile), slice(ca, ca + tile))
            b = (Ellipsis, slice(rb, rb + tile), slice(cb, cb + tile))
            fake = shade(maps.diffuse[a], maps.specular[a], maps.roughness[a], maps.normal[a], pts[b], settings)
            total += float((stats(linear_to_srgb(fake.clamp(0, 1))) - stats(linear_to_srgb(photo[b].clamp(0, 1))))
                           .abs().mean())
    return total / pairs


def render_errors(pred: MaterialMaps, true: MaterialMaps, settings: RenderSettings = PAPER, *,
                  conditions: tuple[Condition, ...] = NOVEL_CONDITIONS,
                  lpips_net: str | None = "alex") -> dict[str, float]:
    """Errors between renders of ``pred`` and ``true`` under each novel condition.

    ``settings`` should be the photo's exposed settings
    (:func:`matforge.simulation.photo.auto_exposure`), so renders are on the photo's scale. Renders
    are clamped to [0, 1] and sRGB-encoded before comparison. Keys ``"{condition}/rmse_srgb"``,
    ``"{condition}/ssim"``, ``"{condition}/lpips"`` and their means over the conditions as
    ``"mean/..."``; ``lpips_net=None`` leaves LPIPS out (it needs the fetched weights).
    """
    _check_aligned(pred, true)
    with torch.no_grad():
        rp = render_novel(pred, settings, conditions)
        rt = render_novel(true, settings, conditions)
    out: dict[str, float] = {}
    for name in rp:
        a, b = linear_to_srgb(rp[name]), linear_to_srgb(rt[name])
        out[f"{name}/rmse_srgb"] = float(rmse(a, b).mean())
        out[f"{name}/ssim"] = float(ssim(a, b).mean())
        if lpips_net is not None:
            out[f"{name}/lpips"] = float(lpips(a, b, lpips_net).mean())
    for key in {k.split("/", 1)[1] for k in out}:
        vals = [v for k, v in out.items() if k.endswith("/" + key)]
        out[f"mean/{key}"] = sum(vals) / len(vals)
    return out


# ---------------------------------------------------------------------------------------------
# distribution distances
# ---------------------------------------------------------------------------------------------
def _quantiles(sorted_x: torch.Tensor, k: int) -> torch.Tensor:
    """``k`` evenly spaced quantiles (at (i + 0.5) / k) of samples sorted along the last dim, linearly
    interpolated."""
    n = sorted_x.shape[-1]
    if n == k:
        return sorted_x
    pos = ((torch.arange(k, device=sorted_x.device, dtype=sorted_x.dtype) + 0.5) * n / k - 0.5).clamp(0, n - 1)
    lo = pos.floor().long()
    hi = (lo + 1).clamp_max(n - 1)
    t = pos - lo
    return sorted_x[..., lo] * (1 - t) + sorted_x[..., hi] * t


def _sorted(x: torch.Tensor) -> torch.Tensor:
    """``x`` sorted along its last dim; on the CPU through NumPy, whose vectorised sort is tens of times
    faster than torch's there (a consistency score sorts millions of values)."""
    if x.device.type != "cpu":
        return torch.sort(x, dim=-1).values
    return torch.from_numpy(np.sort(x.detach().numpy(), axis=-1))


def _sliced_w2_squared(pa: torch.Tensor, pb: torch.Tensor) -> torch.Tensor:
    """Mean over the leading dims of W₂² between 1-D samples ``pa`` (..., N) and ``pb`` (..., M)."""
    pa = _sorted(pa)
    pb = _sorted(pb)
    k = min(pa.shape[-1], pb.shape[-1])
    return ((_quantiles(pa, k) - _quantiles(pb, k)) ** 2).mean()


def sliced_wasserstein(a: torch.Tensor, b: torch.Tensor, n_proj: int = 64, seed: int = 0,
                       directions: torch.Tensor | None = None) -> torch.Tensor:
    """Sliced 2-Wasserstein distance between point sets ``a`` (N, D) and ``b`` (M, D); a scalar.

    SW₂(a, b)² = mean over unit directions θ of W₂²(θ·a, θ·b), each 1-D W₂ computed from sorted
    projections (compared at min(N, M) common quantiles when N ≠ M). Directions are uniform on the
    sphere, drawn from ``seed``, unless given as ``directions`` (D, P).
    """
    if a.dim() != 2 or b.dim() != 2 or a.shape[1] != b.shape[1]:
        raise UserError(f"point sets must be (N, D) and (M, D), got {tuple(a.shape)} and {tuple(b.shape)}")
    if directions is None:
        gen = torch.Generator().manual_seed(seed)
        directions = torch.randn(a.shape[1], n_proj, generator=gen, dtype=torch.float64)
        directions = (directions / directions.norm(dim=0, keepdim=True)).to(a)
    return torch.sqrt(_sliced_w2_squared((a @ directions).T, (b @ directions).T))


def _points(feat: torch.Tensor, max_points: int, gen: torch.Generator) -> torch.Tensor:
    """Feature vectors ``(B, C, H, W)`` as an (N, C) point set, randomly subsampled to ``max_points``."""
    pts = feat.permute(0, 2, 3, 1).reshape(-1, feat.shape[1])
    if pts.shape[0] > max_points:
        pts = pts[torch.randperm(pts.shape[0], generator=gen)[:max_points].to(pts.device)]
    return pts


def vgg_features(img_srgb: torch.Tensor) -> list[torch.Tensor]:
    """The five LPIPS-layer VGG16 features (relu1_2 ... relu5_3) of sRGB images ``(B, 3, H, W)`` in [0, 1]."""
    model = get_features("vgg").to(img_srgb.device)
    with torch.no_grad():
        return model(2.0 * img_srgb - 1.0)


def swd_features(result: list[torch.Tensor], reference: list[torch.Tensor], *, n_proj: int = 64,
                 max_points: int = 4096, seed: int = 0) -> torch.Tensor:
    """Sliced Wasserstein distance between feature lists (one ``(B, C, H, W)`` per layer), averaged over
    layers; each layer's vectors are pooled over batch and positions, so sizes may differ. A scalar."""
    dists = []
    for i, (fa, fb) in enumerate(zip(result, reference)):
        # The same subsampling stream for both sets, so an image compared with itself scores 0.
        pa = _points(fa, max_points, torch.Generator().manual_seed(seed + i))
        pb = _points(fb, max_points, torch.Generator().manual_seed(seed + i))
        dists.append(sliced_wasserstein(pa, pb, n_proj=n_proj, seed=seed + i))
    return torch.stack(dists).mean()


def swd_vgg(result: torch.Tensor, reference: torch.Tensor, **kwargs) -> torch.Tensor:
    """:func:`swd_features` of the :func:`vgg_features` of two sets of sRGB images (sizes may differ)."""
    return swd_features(vgg_features(result), vgg_features(reference), **kwargs)


def gram_matrix(feat: torch.Tensor) -> torch.Tensor:
    """Gram matrices G = F Fᵀ / (H W) of features ``(B, C, H, W)``; ``(B, C, C)`` (Gatys et al. 2016)."""
    f = feat.flatten(2)
    return f @ f.transpose(1, 2) / f.shape[2]


def gram_features(result: list[torch.Tensor], reference: list[torch.Tensor]) -> torch.Tensor:
    """Relative Gram-matrix distance ||G(x) − G(y)||_F / ||G(y)||_F between feature lists, averaged over
    layers (relative, so that every layer weighs the same); Gram matrices are averaged over the batch.
    A scalar."""
    dists = []
    for fa, fb in zip(result, reference):
        ga, gb = gram_matrix(fa).mean(dim=0), gram_matrix(fb).mean(dim=0)
        dists.append((ga - gb).norm() / gb.norm().clamp_min(1e-12))
    return torch.stack(dists).mean()


def gram_distance(result: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    """:func:`gram_features` of the :func:`vgg_features` of two sets of sRGB images (sizes may differ)."""
    return gram_features(vgg_features(result), vgg_features(reference))


# ---------------------------------------------------------------------------------------------
# cross-map consistency
# ---------------------------------------------------------------------------------------------
#: The maps whose dependence on each other the consistency compares.
CONSISTENCY_MAPS = ("diffuse", "specular", "roughness", "normal")

#: A map whose every channel spans at most this range is constant: it has no dependence to keep. One
#: 8-bit step: the map would be constant saved to an 8-bit file, and the rank transform of the
#: consistency would otherwise blow its float noise or faint drift up to full weight.
CONSTANT_RANGE = 1.0 / 255.0


def _varies(x: torch.Tensor) -> bool:
    """Whether some channel of ``(B, C, H, W)`` spans more than :data:`CONSTANT_RANGE`."""
    spans = x.transpose(0, 1).flatten(1)
    return bool(((spans.amax(dim=1) - spans.amin(dim=1)) > CONSTANT_RANGE).any())


def _mid_ranks(y: torch.Tensor) -> torch.Tensor:
    """Ranks in (0, 1) along the last dim of ``y`` (..., N), ties sharing their mean rank; on the CPU.

    In NumPy: its sort is many times faster than torch's on the CPU, and its accumulations do not
    slow down on a busy machine as torch's threaded small ops do.
    """
    a = y.detach().cpu().numpy()
    order = np.argsort(a, axis=-1)
    s = np.take_along_axis(a, order, axis=-1)
    n = a.shape[-1]
    pos = np.broadcast_to(np.arange(n), s.shape)
    starts = np.ones(s.shape, dtype=bool)
    starts[..., 1:] = s[..., 1:] != s[..., :-1]
    ends = np.ones(s.shape, dtype=bool)
    ends[..., :-1] = starts[..., 1:]
    # A run of ties [lo, hi) in sorted order: lo is the last run start so far, hi the next run end.
    lo = np.maximum.accumulate(np.where(starts, pos, 0), axis=-1)
    hi = np.flip(np.minimum.accumulate(np.flip(np.where(ends, pos + 1, n), -1), axis=-1), -1)
    ranks = np.empty(s.shape, dtype=np.float64 if a.dtype == np.float64 else np.float32)
    np.put_along_axis(ranks, order, (lo + hi) / (2.0 * n), axis=-1)
    return torch.from_numpy(ranks)


def _channel_ranks(x: torch.Tensor) -> torch.Tensor:
    """``(B, C, H, W)`` with each channel's values replaced by their mid-ranks among all of that
    channel's values (batch and positions pooled): any increasing remapping of a channel leaves it as is."""
    b, c, h, w = x.shape
    # Ranked in the maps' own precision: a cast first could merge distinct values into ties.
    ranks = _mid_ranks(x.transpose(0, 1).reshape(c, -1).contiguous()).float()
    return ranks.reshape(c, b, h, w).transpose(0, 1)


def _patch_positions(shape: tuple[int, int, int], patch: int, n_points: int, seed: int,
                     mask: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Batch, row and column ``(N,)`` of the top-left corners of up to ``n_points`` random ``patch``²
    neighbourhoods lying wholly inside the maps (no wrap-around, so a result's own seams stay out) and
    inside ``mask`` ``(H, W)`` when given."""
    b, h, w = shape
    if h < patch or w < patch:
        raise UserError(f"maps of size {(h, w)} are too small for {patch}x{patch} patches")
    if mask is None:
        inside = torch.ones(h - patch + 1, w - patch + 1, dtype=torch.bool)
    else:
        if tuple(mask.shape) != (h, w):
            raise UserError(f"the consistency mask has shape {tuple(mask.shape)}, the maps {(h, w)}")
        inside = F.avg_pool2d(mask.float().cpu()[None, None], patch, stride=1)[0, 0] > 1.0 - 1e-6
    allowed = torch.nonzero(inside.flatten().repeat(b)).squeeze(1)
    if allowed.numel() < 2:
        raise UserError(f"fewer than two {patch}x{patch} patches fit in the maps (or their mask)")
    if allowed.numel() > n_points:
        allowed = allowed[torch.randperm(allowed.numel(), generator=torch.Generator().manual_seed(seed))[:n_points]]
    per_item = inside.numel()
    pos = allowed % per_item
    return allowed // per_item, pos // inside.shape[1], pos % inside.shape[1]


def _patches(x: torch.Tensor, where: tuple[torch.Tensor, torch.Tensor, torch.Tensor], patch: int) -> torch.Tensor:
    """The ``patch``² neighbourhoods of ``(B, C, H, W)`` at ``where`` flattened to ``(N, C·patch²)``."""
    bi, yi, xi = (t.to(x.device) for t in where)
    d = torch.arange(patch, device=x.device)
    ys = (yi[:, None, None] + d[None, :, None]).expand(-1, patch, patch)
    xs = (xi[:, None, None] + d[None, None, :]).expand(-1, patch, patch)
    return x[bi[:, None, None], :, ys, xs].reshape(bi.shape[0], -1)  # (N, patch, patch, C) flattened


def _copula(maps: list[torch.Tensor], where, patch: int, dirs: list[torch.Tensor]) -> torch.Tensor:
    """Copula samples (M, K, N): for K slices, the mid-ranks of each of the M maps' patch projections."""
    return torch.stack([_mid_ranks((_patches(x, where, patch) @ d.to(x.device)).T.contiguous())
                        for x, d in zip(maps, dirs)])


def sliced_copula_distance(result: MaterialMaps, reference: MaterialMaps, *, patch: int = 4,
                           n_points: int = 16384, n_slices: int = 16, n_proj: int = 8, seed: int = 0,
                           mask: torch.Tensor | None = None) -> dict[str, float]:
    """How differently the maps of ``result`` and ``reference`` depend on each other (see
    :func:`cross_map_consistency`). Returns ``{"distance": d, "independent": d0, "maps": m}``: the
    distance of the result's copula to the reference's, that of the reference's maps made
    independent, and the number of maps compared (those that vary in both); d and d0 are NaN when
    fewer than two do. ``mask`` ``(H, W)`` (bool, the result's size) limits the result's patches to
    where it is true."""
    for name in CONSISTENCY_MAPS:
        ca, cb = getattr(result, name).shape[1], getattr(reference, name).shape[1]
        if ca != cb:
            raise UserError(f"{name} maps have {ca} and {cb} channels; convert one first")
    gen = torch.Generator().manual_seed(seed)
    # Directions for all four maps whichever vary, so that leaving one out leaves the others' slices alone.
    dirs = {}
    for name in CONSISTENCY_MAPS:
        d = torch.randn(getattr(reference, name).shape[1] * patch * patch, n_slices, generator=gen)
        dirs[name] = d / d.norm(dim=0, keepdim=True)
    names = [n for n in CONSISTENCY_MAPS if _varies(getattr(result, n)) and _varies(getattr(reference, n))]
    if len(names) < 2:
        return {"distance": math.nan, "independent": math.nan, "maps": len(names)}
    # The same sampling stream for both, so a result compared with itself sits at distance 0.
    cu_res = _copula([_channel_ranks(getattr(result, n)) for n in names],
                     _patch_positions(result.shape, patch, n_points, seed + 1, mask), patch, [dirs[n] for n in names])
    cu_ref = _copula([_channel_ranks(getattr(reference, n)) for n in names],
                     _patch_positions(reference.shape, patch, n_points, seed + 1, None), patch,
                     [dirs[n] for n in names])
    m, _, n = cu_ref.shape
    # The product copula: each map's ranks shuffled on their own, which keeps every marginal.
    cu_ind = torch.stack([cu_ref[i][:, torch.randperm(n, generator=gen)] for i in range(m)])
    proj = torch.randn(n_proj, m, generator=gen)
    proj = proj / proj.norm(dim=1, keepdim=True)

    def dist(u: torch.Tensor, v: torch.Tensor) -> float:
        # (M, K, N) copula points projected on the P directions: (P, K, N) 1-D samples.
        pu, pv = torch.einsum("pm,mkn->pkn", proj, u), torch.einsum("pm,mkn->pkn", proj, v)
        return math.sqrt(float(_sliced_w2_squared(pu, pv)))

    return {"distance": dist(cu_res, cu_ref), "independent": dist(cu_ind, cu_ref), "maps": m}


def cross_map_consistency(result: MaterialMaps, reference: MaterialMaps, **kwargs) -> float:
    """Whether the maps of ``result`` depend on each other as those of ``reference`` do: 1 when they do,
    ≈ 0 when they are as unrelated as maps synthesised each on its own, < 0 when further from the
    reference's dependence than unrelated maps; NaN when fewer than two maps vary in both.

    Which reference decides what the score says (the two keys of :func:`synthesis_metrics` and
    ``matforge bench``):

    - ``synthesis_consistency``, reference = the maps the result was synthesised from (its source,
      e.g. the 1x recovery a quilting enlarged): synthesis alone, the paper's Fig. 12 claim. The same
      recovery enlarged jointly (:func:`matforge.eval.baselines.quilt_jointly`, one block choice for
      all maps) scores close to 1, enlarged map by map (the brute force,
      :func:`matforge.eval.baselines.quilt_separately`) close to 0. It cannot tell whether the
      source's own dependence is right: a recovery with unrelated maps, kept unrelated, scores 1.
    - ``truth_consistency``, reference = the ground truth: recovery and synthesis together. A
      recovery whose maps depend on each other otherwise than the truth's scores low however it is
      enlarged, and may score below 0, so that breaking its dependence (separate synthesis) moves the
      score towards 0, i.e. up: this score alone cannot rank synthesis methods.

    Method. Sklar's theorem splits a joint distribution into its marginals and a copula, the
    dependence structure alone. Each channel of each map (diffuse, specular, roughness, normal) is
    first replaced by the ranks of its values, so that any increasing remapping of a map's values
    (sRGB or linear, a gamma, a wrong scale) changes nothing. For each of K random slices, every map
    m is then reduced to one number per location: the projection of its ``patch``² neighbourhood on a
    random direction u_m; replacing each number by its rank among the N sampled locations gives N
    points in [0, 1]^M, the copula of that slice. The copula point sets of result and reference,
    made with the same directions, are compared by the sliced Wasserstein distance, root-mean-square
    over slices: ``d``. The same distance between the reference's copula and the reference with each
    map's ranks shuffled on their own (the product copula: same marginals, no dependence) is ``d0``.
    The score is 1 − d / d0.

    This is the "joint statistics of all maps stacked against their per-map statistics" made exact:
    the copula is what the joint distribution holds beyond the per-map marginals. (A difference of
    stacked and per-map feature distances would mix distances in spaces of different dimension and
    grow with any single map's error.)

    What it cannot see: each map's own values (its marginal; the render SWD and Gram distances
    measure those) and dependence that only shows beyond ``patch``-pixel neighbourhoods. It does see
    maps whose patterns are misaligned by more than their correlation length, wherever that happens.

    Constant maps (every channel within :data:`CONSTANT_RANGE`) in either set have no dependence to
    keep or break and are left out (a flat material's maps give NaN). Patches are sampled at random
    positions, with the same stream for both sets, so a result equal to its reference scores
    exactly 1, and sizes may differ (no pixel alignment needed). Sampling noise keeps an ideal
    synthesis of another size slightly below 1, the more so where the maps depend weakly on each
    other (small d0). ``kwargs`` go to :func:`sliced_copula_distance`; its ``mask`` leaves out
    the part of a result that is a copy of its source (the centre of a 2x GAN result read by centre
    crop, :mod:`matforge.eval.bench`), so that only the synthesised part is scored.
    """
    d = sliced_copula_distance(result, reference, **kwargs)
    if not d["independent"] >= 1e-6:  # NaN (fewer than two varying maps) or no dependence to keep
        return math.nan
    return 1.0 - d["distance"] / d["independent"]


# ---------------------------------------------------------------------------------------------
# tileability
# ---------------------------------------------------------------------------------------------
def seam_score(x: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Tileability of ``(B, C, H, W)``: RMS difference across the wrap-around boundary (last column to
    first, last row to first) over the RMS difference of interior neighbours; ``(B,)``.

    ≈ 1 for a periodic texture (the wrap neighbours are neighbours like any other), ≫ 1 when tiling
    shows a seam. A constant image scores 1. White noise scores ≈ 1 whether it tiles or not: the
    score measures a seam against the texture's own neighbour differences. One boundary line is a
    small sample of a structured pattern: a periodic texture whose own edges (a board joint, a mortar
    line) fall on the wrap scores above (or, inside a flat mortar line, below) 1.
    """
    if x.dim() != 4 or x.shape[-1] < 2 or x.shape[-2] < 2:
        raise UserError(f"expected images of shape (B, C, H, W) with H, W >= 2, got {tuple(x.shape)}")
    wrap = torch.cat([(x[..., :, 0] - x[..., :, -1]).flatten(1), (x[..., 0, :] - x[..., -1, :]).flatten(1)], dim=1)
    inner = torch.cat([(x[..., :, 1:] - x[..., :, :-1]).flatten(1), (x[..., 1:, :] - x[..., :-1, :]).flatten(1)], dim=1)
    return torch.sqrt(((wrap ** 2).mean(dim=1) + eps) / ((inner ** 2).mean(dim=1) + eps))


def seam_scores(maps: MaterialMaps) -> dict[str, float]:
    """:func:`seam_score` of diffuse (sRGB), specular, roughness and normal, averaged over the batch."""
    names = ("diffuse", "specular", "roughness", "normal")
    stack = (linear_to_srgb(maps.diffuse), maps.specular, maps.roughness, maps.normal)
    return {f"seam/{n}": float(seam_score(x).mean()) for n, x in zip(names, stack)}


# ---------------------------------------------------------------------------------------------
# flash imprint
# ---------------------------------------------------------------------------------------------
#: Radii of the flash-imprint score, in short sides S of the map: the disc around the highlight and
#: the ring it is compared with.
IMPRINT_DISC = 0.15
IMPRINT_RING = (0.30, 0.45)
#: Blur of the local contrast (sigma = S / IMPRINT_BLUR) and the floor added to it, so that flat maps score 0.
IMPRINT_BLUR = 64.0
IMPRINT_FLOOR = 0.005
#: The maps the score is taken on (diffuse as linear luminance, specular as its mean).
IMPRINT_MAPS = ("diffuse", "specular", "roughness", "height")


def _radius_px(h: int, w: int, centre: tuple[float, float] | None, device, dtype) -> torch.Tensor:
    cy, cx = ((h - 1) / 2.0, (w - 1) / 2.0) if centre is None else centre
    y = torch.arange(h, device=device, dtype=dtype).view(-1, 1) - cy
    x = torch.arange(w, device=device, dtype=dtype).view(1, -1) - cx
    return torch.sqrt(y * y + x * x)


def local_contrast(x: torch.Tensor) -> torch.Tensor:
    """|x − G_σ(x)| of ``(B, C, H, W)`` with σ = S / :data:`IMPRINT_BLUR` (S the short side), reflected borders."""
    sigma = min(x.shape[-2:]) / IMPRINT_BLUR
    k = 2 * math.ceil(3.0 * sigma) + 1
    return (x - kornia.filters.gaussian_blur2d(x, (k, k), (sigma, sigma), border_type="reflect")).abs()


def flash_imprint(x: torch.Tensor, centre: tuple[float, float] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """How much a map ``(B, 1, H, W)`` depends on where the flash was; ``(mean, contrast)``, each ``(B,)``.

    With S the short side: the map's mean inside r < 0.15 S of the highlight (``centre`` as (row,
    column) pixels; the image centre by default) over its mean in the ring 0.30 S - 0.45 S, minus 1;
    and the same for its local contrast |x - G_σ(x)| + 0.005 (σ = S / 64). 0 for a stationary material
    (its statistics do not depend on the position); a map that carries the flash's highlight scores
    far from 0. Maps smaller than 32 px are refused.
    """
    if x.dim() != 4 or x.shape[1] != 1:
        raise UserError(f"flash_imprint expects one-channel maps (B, 1, H, W), got {tuple(x.shape)}")
    h, w = x.shape[-2:]
    s = min(h, w)
    if s < 32:
        raise UserError(f"the flash imprint needs maps of at least 32 px, got {h}x{w}")
    x = x.float()
    detail = local_contrast(x) + IMPRINT_FLOOR
    r = _radius_px(h, w, centre, x.device, x.dtype)
    disc = (r < IMPRINT_DISC * s).to(x.dtype)
    ring = ((r >= IMPRINT_RING[0] * s) & (r < IMPRINT_RING[1] * s)).to(x.dtype)

    def ratio(v: torch.Tensor) -> torch.Tensor:
        inner = (v * disc).sum(dim=(-3, -2, -1)) / disc.sum().clamp_min(1.0)
        outer = (v * ring).sum(dim=(-3, -2, -1)) / ring.sum().clamp_min(1.0)
        return inner / outer.clamp_min(1e-12) - 1.0

    return ratio(x), ratio(detail)


def _imprint_stack(maps: MaterialMaps) -> dict[str, torch.Tensor]:
    from matforge.materials.maps import luminance

    stack = {"diffuse": luminance(maps.diffuse), "specular": maps.specular.mean(dim=1, keepdim=True),
             "roughness": maps.roughness, "height": maps.height}
    return {k: v for k, v in stack.items() if v is not None}


def radial_profiles(maps: MaterialMaps, bins: int = 24, centre: tuple[float, float] | None = None
                    ) -> dict[str, dict[str, list[float]]]:
    """Each map's mean and local contrast (as :func:`flash_imprint` defines them) in rings around the
    highlight, for a plot: ``{"radius": [r / S ...], map: {"mean": [...], "contrast": [...]}}`` (first item
    of the batch; ``radius`` holds the rings' centres in short sides S)."""
    _, h, w = maps.shape
    s = min(h, w)
    r = _radius_px(h, w, centre, maps.diffuse.device, torch.float32) / s
    edges = torch.linspace(0.0, 0.5, bins + 1)
    out: dict = {"radius": [float(0.5 * (a + c)) for a, c in zip(edges[:-1], edges[1:])]}
    for name, x in _imprint_stack(maps).items():
        x = x[:1].float()
        detail = local_contrast(x)
        means, contrasts = [], []
        for a, c in zip(edges[:-1], edges[1:]):
            m = (r >= a) & (r < c)
            means.append(float(x[0, 0][m].mean()))
            contrasts.append(float(detail[0, 0][m].mean()))
        out[name] = {"mean": means, "contrast": contrasts}
    return out


def imprint_scores(maps: MaterialMaps, centre: tuple[float, float] | None = None) -> dict[str, float]:
    """:func:`flash_imprint` of the maps of :data:`IMPRINT_MAPS`, averaged over the batch:
    ``imprint/{map}/mean`` and ``imprint/{map}/contrast``, plus ``imprint/max`` (largest magnitude)."""
    stack = _imprint_stack(maps)
    out: dict[str, float] = {}
    for name in IMPRINT_MAPS:
        if name not in stack:  # maps given by their normals alone have no height
            continue
        mean, contrast = flash_imprint(stack[name], centre)
        out[f"imprint/{name}/mean"] = float(mean.mean())
        out[f"imprint/{name}/contrast"] = float(contrast.mean())
    out["imprint/max"] = max(abs(v) for v in out.values())
    return out


def imprint_vs_truth(scores: dict[str, float], truth_scores: dict[str, float]) -> float:
    """The largest |difference| between two :func:`imprint_scores` (a result's and its true maps') over the
    scores both have: a texture is not the same everywhere, and at the photo's centre its true maps have a
    score of their own, which is what a faithful capture scores."""
    return max(abs(v - truth_scores[k]) for k, v in scores.items() if k != "imprint/max" and k in truth_scores)


def chroma_imprint(diffuse: torch.Tensor, centre: tuple[float, float] | None = None) -> float:
    """The largest |mean| or |contrast| :func:`flash_imprint` over the three channels of a diffuse map's
    chromaticity (:func:`~matforge.materials.maps.chromaticity`), averaged over the batch: the flash's white light
    left in a coloured diffuse pales it under the highlight, which the per-map scores barely see."""
    c = chromaticity(diffuse)
    return max(abs(float(v.mean())) for ch in range(3) for v in flash_imprint(c[:, ch:ch + 1], centre))


# ---------------------------------------------------------------------------------------------
# synthesis summary
# ---------------------------------------------------------------------------------------------
def _direction(elevation_deg: float, azimuth_deg: float) -> tuple[float, float, float]:
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    return (math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e))


#: Directional lights (elevation, azimuth in degrees) for texture statistics: head-on and three at
#: 45° elevation, 120° apart.
SYNTHESIS_LIGHTS: tuple[tuple[float, float], ...] = ((90.0, 0.0), (45.0, 0.0), (45.0, 120.0), (45.0, 240.0))


def synthesis_renders(maps: MaterialMaps, settings: RenderSettings = PAPER) -> torch.Tensor:
    """sRGB renders ``(B·L, 3, H, W)`` under :data:`SYNTHESIS_LIGHTS`, orthographic camera.

    Distant light and view shade every pixel alike, so the renders are stationary textures whose
    feature statistics do not depend on the image size: a 2x synthesis compares fairly with its
    1x reference. BRDF options, intensity and exposure come from ``settings``.
    """
    renders = []
    for elev, azim in SYNTHESIS_LIGHTS:
        s = settings.replace(fov_deg=None, light="directional", light_direction=_direction(elev, azim),
                             falloff="none")
        renders.append(linear_to_srgb(render(maps, s)))
    return torch.cat(renders)


def synthesis_metrics(result: MaterialMaps, reference: MaterialMaps, settings: RenderSettings = PAPER, *,
                      source: MaterialMaps | None = None, source_mask: torch.Tensor | None = None,
                      **consistency_kwargs) -> dict[str, float]:
    """Metrics for results that need not be pixel-aligned with ``reference`` (the truth).

    Keys: ``swd_vgg`` and ``gram_vgg`` (between :func:`synthesis_renders`), ``truth_consistency``
    (:func:`cross_map_consistency` against ``reference``), ``synthesis_consistency`` (against
    ``source``, the maps the result was synthesised from, with ``source_mask`` as the result's
    ``mask``; NaN without a source) and ``seam/{map}`` of the result. Consistencies are NaN where
    fewer than two maps vary.
    """
    with torch.no_grad():
        fa = vgg_features(synthesis_renders(result, settings))
        fb = vgg_features(synthesis_renders(reference, settings))
        out = {"swd_vgg": float(swd_features(fa, fb)), "gram_vgg": float(gram_features(fa, fb))}
    out["truth_consistency"] = cross_map_consistency(result, reference, **consistency_kwargs)
    out["synthesis_consistency"] = math.nan if source is None else \
        cross_map_consistency(result, source, mask=source_mask, **consistency_kwargs)
    out.update(seam_scores(result))
    return out
