"""Estimating thin-layer maps from a flatbed scan with a trained model (``matforge scan``).

A model file (``model.safetensors``, written by :func:`~.model_io.package_model` after both stages trained) holds
the delighting model M_D, the relighting model M_R and the estimator, with their configs. matforge
ships one (:data:`~.model_io.SHIPPED_MODEL`, trained by ``matforge train-scan`` with an earlier ``ship`` preset), used when no
model is given. Inference:

1. delight: I_d = M_D(scan), the diffuse scan of the reference scanner;
2. estimate: the estimator on (scan, I_d, and the back-lit scan when the model takes one and it is
   given) under the 8 flips and rotations of the square (test-time
   augmentation), each result mapped back (normals' (N_x, N_y) included), giving a per-pixel mean and an
   uncertainty — the variance for scalar maps, 1 − |mean normal| for normals (0 when all agree) — in
   the spirit of UMat's uncertainty (``flatbed.md``);
3. albedo (``albedo``, :data:`ALBEDO_SOURCES`): the supplementary's is the delit scan's, A = I_d^γ / Ô
   (:func:`~.estimator.albedo_from_delit`, ``"delit"``). The shipped M_D does not learn to delight: its output is
   further from the true albedo than the scan itself on every opaque material of the scan suites
   (``benchmarks/results/notes/flatbed.md``, "Session 24"). So by default (``"auto"``) the albedo is the scan's own,
   A = I^γ / Ô (``"scan"``), and for a model that reads the shading's sign (one trained on lamps from above, told
   the lamp) that albedo with the lamp's shading of the estimated relief divided out, and with a calibration less
   the estimated specular reflection (:func:`~.scanners.specular_reading`) too (``"deshaded"``: the albedo which,
   with the estimated maps, scans as the scan does flat; the told lamp at
   :data:`~.scanners.TOLD_LAMP_ELEVATION_DEG`, since one scan does not tell the elevation). With a scanner
   calibration (:mod:`~.calibration`, ``matforge calibrate-scanner``) the scan is linearised by the scanner's
   own tone curves and white balance instead of the reference γ.

A model trained on scans all lit from above (:attr:`~.config.TrainConfig.lamp_above`) is told where the
scan's lamp is (``lamp``): a scan lit from below is turned by 180° before step 1 and its maps turned back
after step 3, and step 2 averages over the two symmetries that keep a lamp above where it is
(:data:`LAMP_SYMMETRIES`: the identity and the left-right mirror); the other six would show it a lamp
from the side or from below, which it never saw.

Tiling: GroupNorm and the attention layers see the whole input, so a network's output at a pixel depends
on the extent of the image around it, and a large scan does not fit in memory anyway. Steps 1 and 2 run
on overlapping square tiles (:func:`tile_windows`; tile sides a multiple of the networks' padding
multiple), and the tiles' outputs are blended with raised-cosine hand-overs inside each overlap, weights
that sum to one everywhere (:func:`blend_weights`), so there is no seam. Memory grows with the tile, not
the scan: only the blended results are scan-sized, on the CPU (measured in
``benchmarks/results/notes/flatbed.md``). Step 1 is blended over the whole scan before step 2 starts,
so the estimator's input has no seam either.

Precision (``precision``): ``auto`` is float16 autocast on CUDA (supplementary: "half precision for
model evaluation") and float32 on the CPU, where bfloat16 gained little and moved the maps measurably
(``benchmarks/results/flatbed_precision.json``); ask for ``bf16`` to take it.

The scan's values are used as stored (scanner-encoded); float (linear) files are encoded with the
reference scanner's γ first.
"""

from __future__ import annotations

import math
import os
from typing import Callable

import torch

from matforge.errors import UserError
from matforge.io.images import read_image
from matforge.materials.maps import MaterialMaps, normalize
from matforge.methods.flatbed.augment import half_turn
from matforge.methods.flatbed.calibration import ScannerCalibration
from matforge.methods.flatbed.estimator import NO_BACKLIT, albedo_from_delit, albedo_over_opacity, estimator_input
from matforge.methods.flatbed.model_io import FlatbedModel
from matforge.methods.flatbed.scanners import LAMP_SIDES, lamp_deshaded, specular_reading, told_scanner

#: The 8 symmetries of the square as (quarter turns counter-clockwise, mirror left-right first).
DIHEDRAL = tuple((k, flip) for flip in (False, True) for k in range(4))
#: The symmetries that keep a lamp above the scan line where it is: the identity and the left-right mirror.
LAMP_SYMMETRIES = ((0, False), (0, True))

PRECISIONS = ("auto", "fp32", "fp16", "bf16")
_DTYPES = {"fp16": torch.float16, "bf16": torch.bfloat16}

#: The maps :func:`estimate` returns.
MAP_FIELDS = ("diffuse", "specular", "roughness", "normal", "opacity", "transmittance")
NEEDS_LAMP = ("this model was trained on scans lit from above (train-scan --lamp-above): say where your scanner's "
              "lamp lights the scan from, --lamp above or --lamp below (scan an embossed card once: the edges "
              "that face the lamp come out bright)")

#: Where :func:`estimate`'s albedo comes from (module docstring, step 3).
ALBEDO_SOURCES = ("auto", "delit", "scan", "deshaded")

#: Default tile side of :func:`estimate` and ``matforge scan --tile`` (pixels).
DEFAULT_TILE = 512
#: Tiles smaller than this leave too little room for the overlap.
MIN_TILE = 128
#: The smallest overlap between neighbouring tiles (pixels).
MIN_OVERLAP = 64


# ---------------------------------------------------------------------------------------------
# test-time augmentation
# ---------------------------------------------------------------------------------------------
def transform_image(x: torch.Tensor, k: int, flip: bool) -> torch.Tensor:
    """Mirror left-right (if ``flip``), then turn ``k`` quarter turns counter-clockwise, ``(B, C, H, W)``."""
    x = x.flip(-1) if flip else x
    return torch.rot90(x, k, dims=(-2, -1))


def inverse_image(x: torch.Tensor, k: int, flip: bool) -> torch.Tensor:
    """Undo :func:`transform_image`."""
    x = torch.rot90(x, -k, dims=(-2, -1))
    return x.flip(-1) if flip else x


def transform_normals(n: torch.Tensor, k: int, flip: bool) -> torch.Tensor:
    """The normal vectors of an image transformed by :func:`transform_image` (OpenGL, y up).

    A mirror left-right negates N_x; a quarter turn counter-clockwise maps (N_x, N_y) to (−N_y, N_x).
    Apply it to the transformed image's pixels: ``transform_normals(transform_image(n, k, f), k, f)``.
    """
    x, y, z = n[:, 0:1], n[:, 1:2], n[:, 2:3]
    if flip:
        x = -x
    for _ in range(k % 4):
        x, y = -y, x
    return torch.cat([x, y, z], dim=1)


def inverse_normals(n: torch.Tensor, k: int, flip: bool) -> torch.Tensor:
    """Undo :func:`transform_normals`."""
    x, y, z = n[:, 0:1], n[:, 1:2], n[:, 2:3]
    for _ in range(k % 4):
        x, y = y, -x
    if flip:
        x = -x
    return torch.cat([x, y, z], dim=1)


# ---------------------------------------------------------------------------------------------
# precision and tiles
# ---------------------------------------------------------------------------------------------
def autocast_dtype(precision: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype of ``precision`` on ``device`` (module docstring); None means float32."""
    if precision not in PRECISIONS:
        raise UserError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return torch.float16 if device.type == "cuda" else None
    return _DTYPES.get(precision)


def tile_windows(length: int, tile: int, overlap: int) -> list[tuple[int, int]]:
    """``(start, size)`` of the tiles covering ``[0, length)``: one when ``length <= tile``, else
    n = ⌈(length − overlap) / (tile − overlap)⌉ tiles of side ``tile`` at evenly spaced starts from 0 to
    ``length − tile``, so neighbours overlap by at least ``overlap`` (rounding may take one pixel)."""
    if length <= tile:
        return [(0, length)]
    n = math.ceil((length - overlap) / (tile - overlap))
    return [(round(i * (length - tile) / (n - 1)), tile) for i in range(n)]


def _ramp(n: int) -> torch.Tensor:
    """Raised cosine rising over ``n`` pixels, r(j) = ½ − ½ cos(π (j + ½) / n); r(j) + r(n − 1 − j) = 1."""
    j = torch.arange(n, dtype=torch.float64)
    return (0.5 - 0.5 * torch.cos(math.pi * (j + 0.5) / n)).float()


def blend_weights(windows: list[tuple[int, int]]) -> list[torch.Tensor]:
    """1-D blending weights ``(size,)`` of each window of :func:`tile_windows`, a partition of unity.

    Between neighbours the hand-over is a raised cosine of length a = min(overlap, step between their
    starts), centred in their overlap: the first window's weight falls over it as the second's rises, the
    two summing to one, and each is 0 beyond (the pixels nearest a tile's edge, which saw the least
    context, count for nothing) and 1 elsewhere, the scan's borders included. Taking a no longer than
    the step keeps one window's two hand-overs apart, so at most two windows share a pixel.
    """
    out = [torch.ones(size) for _, size in windows]
    for i in range(len(windows) - 1):
        (s0, n0), (s1, _) = windows[i], windows[i + 1]
        overlap = s0 + n0 - s1
        a = min(overlap, s1 - s0)
        r0 = s1 + (overlap - a) // 2
        ramp = _ramp(a)
        out[i][r0 - s0:r0 - s0 + a] *= ramp.flip(0)
        out[i][r0 - s0 + a:] = 0.0
        out[i + 1][:r0 - s1] = 0.0
        out[i + 1][r0 - s1:r0 - s1 + a] *= ramp
    return out


def _tile_grid(h: int, w: int, tile: int, overlap: int) -> list[tuple[slice, slice, torch.Tensor]]:
    """(rows, columns, weight ``(1, 1, th, tw)``) of every tile of an ``h`` x ``w`` scan."""
    rows, cols = tile_windows(h, tile, overlap), tile_windows(w, tile, overlap)
    wr, wc = blend_weights(rows), blend_weights(cols)
    return [(slice(y, y + th), slice(x, x + tw), (ry[:, None] * rx[None, :]).view(1, 1, th, tw))
            for (y, th), ry in zip(rows, wr) for (x, tw), rx in zip(cols, wc)]


def _blend(fn: Callable[[torch.Tensor], dict[str, torch.Tensor]], image: torch.Tensor,
           grid: list[tuple[slice, slice, torch.Tensor]], advance: Callable[[], None]) -> dict[str, torch.Tensor]:
    """Σ_t w_t · fn(tile_t) / Σ_t w_t for every output of ``fn``, accumulated on ``image``'s device (the CPU)."""
    acc: dict[str, torch.Tensor] = {}
    total = torch.zeros(1, 1, *image.shape[-2:])
    for rows, cols, weight in grid:
        out = fn(image[..., rows, cols])
        for name, v in out.items():
            if name not in acc:
                acc[name] = torch.zeros(1, v.shape[1], *image.shape[-2:])
            acc[name][..., rows, cols] += v.float().cpu() * weight
        total[..., rows, cols] += weight
        advance()
    return {name: v.div_(total) for name, v in acc.items()}


def _tta_estimate(model: FlatbedModel, inp: torch.Tensor, tta: bool) -> dict[str, torch.Tensor]:
    """The estimator over the 8 flips/rotations of ``inp`` (:data:`LAMP_SYMMETRIES` for a model of scans lit
    from above), or once: mean maps (the normal's mean vector unnormalised) and ``uncertainty_<map>`` (module
    docstring), running sums so that memory stays one run."""
    runs = (LAMP_SYMMETRIES if model.lamp_above else DIHEDRAL) if tta else DIHEDRAL[:1]
    total: dict[str, torch.Tensor] = {}
    squares: dict[str, torch.Tensor] = {}
    for k, flip in runs:
        out = model.estimator(transform_image(inp, k, flip))
        for name, v in out.items():
            if name == "normal_square":
                continue
            v = inverse_image(v.float(), k, flip)
            if name == "normal":
                v = inverse_normals(v, k, flip)
            else:
                squares[name] = squares.get(name, 0.0) + v * v
            total[name] = total.get(name, 0.0) + v
    mean = {name: t / len(runs) for name, t in total.items()}
    result = dict(mean)
    result["uncertainty_normal"] = 1.0 - mean["normal"].norm(dim=1, keepdim=True).clamp(0.0, 1.0)
    for name, sq in squares.items():
        variance = (sq / len(runs) - mean[name] ** 2).clamp_min(0.0)
        result[f"uncertainty_{name}"] = variance.mean(dim=1, keepdim=True)
    return result


@torch.no_grad()
def estimate(model: FlatbedModel, scan: torch.Tensor, tta: bool = True, *, tile: int = DEFAULT_TILE,
             overlap: int | None = None, precision: str = "auto", progress=None,
             backlit: torch.Tensor | None = None, lamp: str | None = None,
             albedo: str = "auto", calibration: ScannerCalibration | None = None,
             albedo_with_specular: bool = False) -> tuple[MaterialMaps, dict[str, torch.Tensor]]:
    """Maps and per-pixel uncertainties from a scan ``(1, 3, H, W)`` in [0, 1] (module docstring).

    Args:
        tta: average over the 8 flips/rotations (else one run; the uncertainties are then 0).
        tile: tile side (rounded up to a multiple of ``model.multiple``); 0 runs the whole scan at once.
        overlap: between neighbouring tiles (default max(64, tile / 8)).
        precision: ``auto``, ``fp32``, ``fp16`` or ``bf16`` (autocast; module docstring).
        progress: a :class:`rich.progress.Progress` on which the tiles are counted, or None.
        backlit: the back-lit scan ``(1, 3, H, W)`` of the same sample, for a model that takes one
            (:attr:`~.model_io.FlatbedModel.takes_backlit`); None: the front scan alone.
        lamp: where the scanner's lamp lights the scan from, ``"above"`` or ``"below"`` (the scan's top or
            bottom side); needed by a model of scans lit from above (:attr:`~.model_io.FlatbedModel.lamp_above`),
            ignored by the others, which read both sides alike (but ``albedo="deshaded"`` needs it).
        albedo: :data:`ALBEDO_SOURCES` (module docstring, step 3): ``auto`` is ``deshaded`` for a model
            trained on lamps from above and ``scan`` for the others.
        calibration: the scanner's :class:`~.calibration.ScannerCalibration`: an albedo from the scan (``scan``,
            ``deshaded``) is then the scan linearised by its tone curves (white balance included) instead of
            decoded with the reference γ; with ``backlit`` and the empty bed's back-lit level in it, the opacity is at
            least :meth:`~.calibration.ScannerCalibration.opacity_floor`. ``scan`` must already have the
            calibration's sharpening undone (:func:`~.scanners.unsharpen`); the networks see it as given.
        albedo_with_specular: ``extra`` also holds ``albedo_with_specular``, the albedo before the specular
            reflection was taken out (what turned scans register on); the albedo where none was.

    Returns ``(maps, extra)`` on the CPU; ``extra`` holds ``delit`` (the delighting output) and
    ``uncertainty_<map>`` for normal, specular, roughness, opacity and transmittance, each ``(1, 1, H, W)``.
    The blending weights sum to one at every pixel, so a scan that fits in one tile gives exactly what
    ``tile=0`` gives.
    """
    if lamp is not None and lamp not in LAMP_SIDES:
        raise UserError(f"--lamp must be {' or '.join(LAMP_SIDES)} (where the scanner's lamp lights the scan from), "
                        f"got {lamp!r}")
    if model.lamp_above and lamp is None:
        raise UserError(NEEDS_LAMP)
    albedo = albedo_source(albedo, model, lamp)
    if model.lamp_above and lamp == "below":
        # the model knows lamps from above only: the sample turned round on the bed, then its maps turned back
        inputs = half_turn({"scan": scan} if backlit is None else {"scan": scan, "backlit": backlit})
        maps, extra = estimate(model, inputs["scan"], tta, tile=tile, overlap=overlap, precision=precision,
                               progress=progress, lamp="above", backlit=inputs.get("backlit"), albedo=albedo,
                               calibration=calibration, albedo_with_specular=albedo_with_specular)
        return MaterialMaps(**half_turn({f: getattr(maps, f) for f in MAP_FIELDS})), half_turn(extra)
    device = next(model.estimator.parameters()).device
    dtype = autocast_dtype(precision, device)
    if tile and tile < MIN_TILE:
        raise UserError(f"tile must be 0 (no tiling) or at least {MIN_TILE} pixels, got {tile}")
    scan = scan.detach().to("cpu", torch.float32)
    h, w = scan.shape[-2:]
    if tile:
        tile = -(-tile // model.multiple) * model.multiple
        overlap = max(MIN_OVERLAP, tile // 8) if overlap is None else overlap
        if not 0 < overlap < tile:
            raise UserError(f"tile overlap must be between 1 and the tile side {tile} - 1, got {overlap}")
        grid = _tile_grid(h, w, tile, overlap)
    else:
        grid = [(slice(0, h), slice(0, w), torch.ones(1, 1, h, w))]

    task = progress.add_task("flatbed scan: tiles", total=2 * len(grid)) if progress is not None else None

    def advance() -> None:
        if task is not None:
            progress.advance(task)

    def autocast():
        return torch.autocast(device.type, dtype=dtype or torch.bfloat16, enabled=dtype is not None)

    def delight(x: torch.Tensor) -> dict[str, torch.Tensor]:
        with autocast():
            return {"delit": model.delighting(x.to(device)).float().clamp(0.0, 1.0)}

    def estimator(x: torch.Tensor) -> dict[str, torch.Tensor]:
        with autocast():
            return _tta_estimate(model, x.to(device), tta)

    if backlit is not None:
        # checked before the delighting pass, so that a wrong input costs nothing
        if not model.takes_backlit:
            raise UserError(NO_BACKLIT)
        backlit = backlit.detach().to("cpu", torch.float32)
        if backlit.shape != scan.shape:
            raise UserError(f"the back-lit scan is {tuple(backlit.shape[-2:])} px, the scan {tuple(scan.shape[-2:])}; "
                            "give both at the same size")
    delit = _blend(delight, scan, grid, advance)["delit"]
    inp = estimator_input(scan, delit, backlit, takes_backlit=model.takes_backlit)
    mean = _blend(estimator, inp, grid, advance)
    extra = {"delit": delit, **{k: v for k, v in mean.items() if k.startswith("uncertainty_")}}
    # Every run's normal has z > 0, so their blended mean does too.
    normal = normalize(mean["normal"])
    floor = None if backlit is None or calibration is None else calibration.opacity_floor(backlit)
    if floor is not None:
        # what light the back-lit scan shows through the sample bounds its opacity from below
        mean["opacity"] = torch.maximum(mean["opacity"], floor.to(mean["opacity"].dtype))
    if albedo == "delit":
        diffuse = albedo_from_delit(delit, mean["opacity"], model.gamma)
    elif calibration is not None:
        diffuse = albedo_over_opacity(calibration.linearise(scan), mean["opacity"])
    else:
        diffuse = albedo_from_delit(scan, mean["opacity"], model.gamma)
    if albedo == "deshaded":
        told = told_scanner(lamp)
        if calibration is not None:
            # in a calibrated scan's albedo units the sample's own specular reflection under the told lamp is known,
            # and it is not albedo (without a calibration the scan's level is not, and taking it out cost 2-3%;
            # notes/flatbed.md, session 30)
            if albedo_with_specular:
                extra["albedo_with_specular"] = lamp_deshaded(diffuse, normal, told)
            diffuse = (diffuse - specular_reading(mean["specular"], mean["roughness"], normal, told)).clamp(0.0, 1.0)
        diffuse = lamp_deshaded(diffuse, normal, told)
    if albedo_with_specular and "albedo_with_specular" not in extra:
        extra["albedo_with_specular"] = diffuse
    maps = MaterialMaps(diffuse=diffuse, specular=mean["specular"], roughness=mean["roughness"], normal=normal,
                        opacity=mean["opacity"], transmittance=mean["transmittance"])
    return maps, extra


def albedo_source(albedo: str, model: FlatbedModel, lamp: str | None) -> str:
    """The albedo source :func:`estimate` uses for ``albedo`` (:data:`ALBEDO_SOURCES`): ``auto`` resolved for
    ``model``; a one-line error for an unknown source or ``deshaded`` without the lamp's side."""
    if albedo not in ALBEDO_SOURCES:
        raise UserError(f"--albedo must be one of {', '.join(ALBEDO_SOURCES)}, got {albedo!r}")
    if albedo == "auto":
        return "deshaded" if model.lamp_above else "scan"
    if albedo == "deshaded" and lamp is None:
        raise UserError("--albedo deshaded divides the lamp's shading out: say where your scanner's lamp lights the "
                        "scan from, --lamp above or --lamp below")
    return albedo


# ---------------------------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------------------------
def read_scan(path: str | os.PathLike, gamma: float) -> tuple[torch.Tensor, dict]:
    """A scan as ``(1, 3, H, W)`` scanner-encoded values; float files are encoded with x^(1/γ)."""
    image, info = read_image(path, min_side=16)
    t = torch.from_numpy(image).permute(2, 0, 1).unsqueeze(0).contiguous()
    if info["color_space"] == "linear":
        t = t.clamp(0.0, 1.0) ** (1.0 / gamma)
    return t, info
