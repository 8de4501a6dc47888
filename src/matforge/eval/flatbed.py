"""Render-aware evaluation of estimated thin-layer maps and their consistency across scanners (flatbed 2025).

Three questions, three functions:

- :func:`bsdf_renders`: how do the maps look? Renders with the thin-layer renderer
  (:mod:`matforge.render.thin_layer`) under the fixed :data:`EVAL_LIGHTS`, seen straight down
  (orthographic, like a scanner): **BRDF** renders (front lamps only: reflection
  O · (A/π + s)), **BTDF** renders (back lamps only: transmission O · T · A · |n·l| + (1 − O)) and
  **BSDF** renders (a front and a back lamp at once, the sum of the two).
- :func:`render_metrics`: how far are predicted maps from the truth? RMSE (sRGB) and LPIPS (AlexNet)
  between the renders of each kind, plus per-map errors (:func:`map_errors`).
- :func:`scanner_spread`: is the estimate scanner-invariant? The same material scanned by several
  simulated scanners (:mod:`~.scanners`) and estimated from each scan: the per-pixel spread of the
  estimates across scanners (supplementary Figs. 8-9 show it qualitatively; their real scans are not
  pixel-aligned across scanners, simulated ones are, so here the spread is measured per pixel).

Convention
----------
Maps are :class:`~matforge.materials.maps.MaterialMaps` (linear, ``(B, C, H, W)``); maps without
opacity are opaque (O = 1) and without transmittance transmit nothing (T = 0), as in
:mod:`matforge.render.thin_layer`. Renders are linear values clamped to [0, 1] and sRGB-encoded
(:func:`~matforge.materials.maps.linear_to_srgb`). Lamps are (elevation, azimuth) in degrees: azimuth
counter-clockwise from +x (image right), 90 = up the image (the scan axis); front elevations are
measured above the sample, back elevations below it. Summaries are plain floats averaged over the
batch (and over the lamps of a kind).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from matforge.errors import UserError
from matforge.eval.metrics import angular_error_deg, lpips, rmse
from matforge.perceptual.weights import FETCH_HINT, weight_path
from matforge.materials.maps import MaterialMaps, linear_to_srgb, normalize
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import FlatbedModel
from matforge.methods.flatbed.scanners import Scanner, directional_scan
from matforge.render.flash import SCANNER
from matforge.render.thin_layer import thin_layer_reflection, thin_layer_transmission

#: The render kinds of :func:`bsdf_renders`.
KINDS = ("brdf", "btdf", "bsdf")
#: The scalar maps of :func:`map_errors` (diffuse = the albedo A, linear).
SCALAR_MAPS = ("diffuse", "specular", "roughness", "opacity", "transmittance")


@dataclass(frozen=True)
class EvalLights:
    """Directional lamps of the evaluation renders, each (elevation, azimuth) in degrees.

    Attributes:
        front: lamps above the sample (the BRDF renders).
        back: lamps below it (the BTDF renders).
        both_weight: the BSDF render of front lamp i is ``both_weight`` · (front_i + back_{i mod len(back)}):
            at ½ the pair delivers as much light as one lamp, so a white Lambertian layer or a hole stays
            below 1 instead of clipping.
    """

    front: tuple[tuple[float, float], ...]
    back: tuple[tuple[float, float], ...]
    both_weight: float = 0.5

    def __post_init__(self) -> None:
        if not self.front or not self.back:
            raise UserError("evaluation lights need at least one front and one back lamp")
        for elevation, _ in self.front + self.back:
            if not 0.0 < elevation <= 90.0:
                raise UserError(f"lamp elevations must be in (0, 90] degrees, got {elevation}")


#: Head-on, the two scanner-like lamps (55° along the scan axis, ahead and behind) and two grazing side
#: lamps (35°, left and right) that bring out relief; back-lit head-on and at 60° from below.
EVAL_LIGHTS = EvalLights(front=((90.0, 0.0), (55.0, 90.0), (55.0, 270.0), (35.0, 0.0), (35.0, 180.0)),
                         back=((90.0, 0.0), (60.0, 45.0)))


def _direction(elevation_deg: float, azimuth_deg: float, side: float) -> tuple[float, float, float]:
    """Unit vector toward a lamp; ``side`` = +1 above the sample, −1 below."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    return (math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), side * math.sin(e))


def _thin_layer(maps: MaterialMaps) -> MaterialMaps:
    """``maps`` with the opaque, non-transmitting defaults filled in (module docstring)."""
    if maps.opacity is not None and maps.transmittance is not None:
        return maps
    return MaterialMaps(diffuse=maps.diffuse, specular=maps.specular, roughness=maps.roughness, normal=maps.normal,
                        opacity=maps.opacity if maps.opacity is not None else torch.ones_like(maps.roughness),
                        transmittance=(maps.transmittance if maps.transmittance is not None
                                       else torch.zeros_like(maps.roughness)))


def bsdf_renders(maps: MaterialMaps, lights: EvalLights = EVAL_LIGHTS) -> dict[str, torch.Tensor]:
    """BRDF, BTDF and BSDF renders of thin-layer maps (module docstring), sRGB in [0, 1].

    Returns ``{"brdf": (Lf·B, 3, H, W), "btdf": (Lb·B, 3, H, W), "bsdf": (Lf·B, 3, H, W)}``, lamp-major
    (rows l·B to l·B + B − 1 are lamp l). Lamps have intensity 1 and the exposure is 0, so a white
    Lambertian layer lit head-on from the front, or a hole lit head-on from behind, renders as 1.
    """
    maps = _thin_layer(maps)
    base = SCANNER.replace(exposure=0.0, intensity=1.0)
    front = [thin_layer_reflection(maps, base.replace(light_direction=_direction(e, a, 1.0))) for e, a in lights.front]
    back = [thin_layer_transmission(maps, base, back_direction=_direction(e, a, -1.0)) for e, a in lights.back]
    both = [lights.both_weight * (f + back[i % len(back)]) for i, f in enumerate(front)]

    def encode(renders: list[torch.Tensor]) -> torch.Tensor:
        return linear_to_srgb(torch.cat(renders).clamp(0.0, 1.0))

    return {"brdf": encode(front), "btdf": encode(back), "bsdf": encode(both)}


def _check_aligned(pred: MaterialMaps, true: MaterialMaps) -> None:
    if pred.shape != true.shape:
        raise UserError(f"render metrics need maps of the same batch and size, got {pred.shape} and {true.shape}")


def map_errors(pred: MaterialMaps, true: MaterialMaps) -> dict[str, float]:
    """Per-map errors of thin-layer maps, averaged over the batch.

    Keys: ``normal/deg`` (mean angle between the normals, degrees) and, for each of
    :data:`SCALAR_MAPS`, ``<map>/mae`` and ``<map>/rmse`` on the stored (linear) values; 1- and
    3-channel specular maps are compared as RGB. Missing opacity / transmittance take the defaults of
    the module docstring.
    """
    _check_aligned(pred, true)
    pred, true = _thin_layer(pred), _thin_layer(true)
    out = {"normal/deg": float(angular_error_deg(pred.normal, true.normal).mean())}
    for name in SCALAR_MAPS:
        a, b = getattr(pred, name), getattr(true, name)
        if a.shape[1] != b.shape[1]:
            a, b = a.expand(-1, 3, -1, -1), b.expand(-1, 3, -1, -1)
        out[f"{name}/mae"] = float((a - b).abs().mean())
        out[f"{name}/rmse"] = float(rmse(a, b).mean())
    return out


def render_metrics(pred: MaterialMaps, true: MaterialMaps, lights: EvalLights = EVAL_LIGHTS,
                   lpips_net: str | None = "alex") -> dict[str, float | str]:
    """Render errors (BRDF, BTDF, BSDF) and per-map errors of ``pred`` against ``true``.

    Keys: ``<kind>/rmse_srgb`` and ``<kind>/lpips`` for each of :data:`KINDS` (between
    :func:`bsdf_renders` of the two, mean over lamps and batch) and the keys of :func:`map_errors`.
    LPIPS needs the pretrained weights (``matforge weights fetch``): when they are missing the LPIPS
    values are NaN and a ``note`` says how to get them; ``lpips_net=None`` leaves LPIPS out.
    """
    _check_aligned(pred, true)
    out: dict[str, float | str] = {}
    use_lpips = lpips_net is not None and weight_path(lpips_net).is_file()
    if lpips_net is not None and not use_lpips:
        out["note"] = f"LPIPS not computed: {FETCH_HINT}"
    with torch.no_grad():
        rp, rt = bsdf_renders(pred, lights), bsdf_renders(true, lights)
        for kind in KINDS:
            out[f"{kind}/rmse_srgb"] = float(rmse(rp[kind], rt[kind]).mean())
            if lpips_net is not None:
                out[f"{kind}/lpips"] = float(lpips(rp[kind], rt[kind], lpips_net).mean()) if use_lpips else math.nan
    out.update(map_errors(pred, true))
    return out


def map_spread(estimates: Sequence[MaterialMaps]) -> dict[str, float]:
    """How much estimates of one material disagree, averaged over pixels and batch; lower = more alike.

    ``normal``: the mean angle (degrees) between each estimate's normal and the normalised mean normal;
    each of :data:`SCALAR_MAPS`: the per-pixel standard deviation across the estimates (population,
    mean over channels).
    """
    if len(estimates) < 2:
        raise UserError(f"a spread needs at least two estimates, got {len(estimates)}")
    estimates = [_thin_layer(e) for e in estimates]
    normals = torch.stack([e.normal for e in estimates])
    mean_normal = normalize(normals.mean(dim=0))
    out = {"normal": float(torch.stack([angular_error_deg(n, mean_normal) for n in normals]).mean())}
    for name in SCALAR_MAPS:
        out[name] = float(torch.stack([getattr(e, name) for e in estimates]).std(dim=0, unbiased=False).mean())
    return out


def scanner_spread(model: FlatbedModel | Callable[[torch.Tensor], MaterialMaps], maps: MaterialMaps,
                   scanners: Sequence[Scanner], *, tta: bool = True) -> dict[str, dict[str, float]]:
    """Scan ``maps`` with each of ``scanners``, estimate each scan, and measure the disagreement.

    Args:
        model: a trained :class:`~.infer.FlatbedModel` (estimated with :func:`~.infer.estimate`, 8-fold
            TTA unless ``tta`` is False) or any function from a scan ``(B, 3, H, W)`` to maps.
        maps: the true material.
        scanners: at least two scanner models.

    Returns ``{"spread": ..., "error": ...}``: ``spread`` holds :func:`map_spread` of the estimates and
    ``scan``, the per-pixel standard deviation of the scans themselves (what the model has to see past);
    ``error`` holds :func:`map_errors` of each estimate against ``maps``, averaged over the scanners (a
    model that ignores its input has no spread, but not a small error).
    """
    if len(scanners) < 2:
        raise UserError(f"a cross-scanner spread needs at least two scanners, got {len(scanners)}")
    if isinstance(model, FlatbedModel):
        flatbed = model

        def run(scan: torch.Tensor) -> MaterialMaps:
            return estimate(flatbed, scan, tta=tta)[0].to(scan.device)
    else:
        run = model
    with torch.no_grad():
        scans = [directional_scan(maps, s) for s in scanners]
        estimates = [run(scan) for scan in scans]
    spread = map_spread(estimates)
    spread["scan"] = float(torch.stack(scans).std(dim=0, unbiased=False).mean())
    errors = [map_errors(e, maps) for e in estimates]
    return {"spread": spread, "error": {k: sum(e[k] for e in errors) / len(errors) for k in errors[0]}}
