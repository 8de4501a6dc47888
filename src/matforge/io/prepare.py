"""Photo preparation before capture (EGSR 2020, Sec. 4.1).

The paper prepares its phone photos as follows: "We discard the outer 37% of the 3264×2448 images,
move the brightest part to image center and then resize the remaining part to 1632×1224". Here:

1. ``discard_border`` removes that fraction of each side's length, half from each edge (0.37 of
   3264×2448 keeps the central 2056×1542, which resizes to 1632×1224 as in the paper).
2. The flash highlight: a model of the flash's light on a flat sample (falloff and lobe, fitted by
   least squares for every candidate centre on a small copy) finds the lit region from the whole
   photo, and the maximum of a strongly blurred luminance near it is the highlight
   (:func:`find_highlight`).
3. The largest window centred on the highlight that fits in the kept region is cropped, so the
   highlight sits at the centre of the result, as the co-located flash model expects (a highlight
   within the search's own scatter of the centre, :data:`CENTRE_TOLERANCE`, keeps the whole region).
4. The crop is resized (bilinear, antialiased) to the working size.

Every choice is returned in a JSON-serialisable record, so a result can be traced back to the
pixels of the original photo.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from kornia.filters import gaussian_blur2d

from matforge.errors import UserError
from matforge.materials.maps import luminance


def _resize(image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    if tuple(image.shape[-2:]) == tuple(size):
        return image
    return F.interpolate(image, size=size, mode="bilinear", antialias=True, align_corners=False)


def _parabola_peak(left: torch.Tensor, center: torch.Tensor, right: torch.Tensor) -> float:
    """Offset in [-0.5, 0.5] of the maximum of the parabola through three equally spaced samples."""
    curvature = float(left - 2 * center + right)
    if curvature >= 0:
        return 0.0
    return max(-0.5, min(0.5, 0.5 * float(left - right) / curvature))


#: Long sides of the copies on which the flash model is fitted (step 2 of the module docstring): all
#: centres on the first, then those near the first's best on the second.
FIT_SIZES = (48, 128)
#: Each finer search covers this many cells of the coarser copy around its best centre.
REFINE_CELLS = 2


def _window(best: int, cells: int, coarse: int, fine: int) -> tuple[int, int]:
    """Cells ``[lo, hi)`` of a copy with ``fine`` cells that lie within ``cells`` cells of cell ``best``
    of a copy with ``coarse`` cells."""
    f = fine / coarse
    return max(0, math.floor((best - cells) * f)), min(fine, math.ceil((best + 1 + cells) * f))


def _flash_model_fit(lum: torch.Tensor, lobe_sigma: float, fov_deg: float,
                     rows: tuple[int, int] | None = None, cols: tuple[int, int] | None = None,
                     with_strength: bool = False):
    """Cell ``(row, col)`` of ``lum`` ``(h, w)`` (within ``rows`` x ``cols`` when given) whose flash
    model fits best (least squares).

    The model of a flat sample under a flash at candidate centre c is
    L(x) ≈ b + a·(1 + r²/D²)^(-1) + s·exp(−r² / 2σ²) with r = |x − c| and D the camera's distance in
    pixels (from the horizontal field of view): the irradiance (between the cosine alone, (·)^(-1/2), and the
    cosine with inverse-square falloff, (·)^(-3/2)) and a highlight lobe of the blur's width. The
    whole image constrains c, so a bright patch of albedo far from the centre cannot win as it can a
    local maximum. Fits that need a dark falloff or lobe (a < 0 or s < 0) are refused.

    With ``with_strength``, returns ``(cell, strength)``: the best fit's lobe peak s over its
    level b + a at the centre, how much the highlight stands out of the lit surface.
    """
    h, w = lum.shape
    dist = 0.5 * w / math.tan(math.radians(fov_deg) / 2)
    yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij")
    y = lum.double().flatten()
    best, best_cell, strength = math.inf, ((h - 1) // 2, (w - 1) // 2), 0.0
    centre_cell = ((h - 1) // 2, (w - 1) // 2)
    centre_residual = math.inf
    r0, r1 = rows or (0, h)
    c0, c1 = cols or (0, w)
    cells = torch.stack([yy[r0:r1, c0:c1].flatten(), xx[r0:r1, c0:c1].flatten()], dim=1)
    py, px = yy.flatten()[None], xx.flatten()[None]
    for chunk in cells.split(256):
        r2 = (py - chunk[:, :1]) ** 2 + (px - chunk[:, 1:]) ** 2
        q = 1.0 + r2 / dist ** 2
        basis = torch.stack([torch.ones_like(r2), 1.0 / q, torch.exp(-r2 / (2 * lobe_sigma ** 2))], dim=1)
        gram = basis @ basis.transpose(1, 2) + 1e-9 * torch.eye(3, dtype=basis.dtype)
        rhs = basis @ y
        beta = torch.linalg.solve(gram, rhs)
        residual = (y @ y) - (beta * rhs).sum(dim=1)
        at_centre = ((chunk[:, 0] == centre_cell[0]) & (chunk[:, 1] == centre_cell[1])).nonzero()
        if len(at_centre):   # without the sign constraints: how well a flash at the centre explains it at all
            centre_residual = float(residual[int(at_centre[0])])
        residual = torch.where((beta[:, 1:] >= 0).all(dim=1), residual, torch.full_like(residual, math.inf))
        k = int(torch.argmin(residual))
        if float(residual[k]) < best:
            best, best_cell = float(residual[k]), (int(chunk[k, 0]), int(chunk[k, 1]))
            b, a, s = (float(v) for v in beta[k])
            strength = s / max(b + a, 1e-12)
    if with_strength:
        gain = 0.0 if not math.isfinite(centre_residual) else (centre_residual - best) / max(centre_residual, 1e-30)
        return best_cell, strength, gain
    return best_cell


#: A highlight lobe weaker than this fraction of the lit surface's level does not stand out (a matte
#: material: the fitted lobe then follows albedo, not the flash); the photo's centre is used instead.
MIN_HIGHLIGHT_STRENGTH = 0.02
#: The flash model placed anywhere must fit the photo this much better (relative residual) than the
#: model at the photo's centre for the crop to leave the centre: the flash is held over the sample,
#: and on rough or matte materials bright albedo fits a lobe almost as well anywhere
#: (``benchmarks/bench_highlight.py``: off-centre highlights gain 0.5-0.7, wandering fits 0.1-0.3).
MIN_OFF_CENTRE_GAIN = 0.35
#: Nor does it leave the centre for a lobe weaker than this fraction of the lit level: the off-centre gain of a
#: faint lobe is the albedo's layout fitted by the falloff (glmark2's grass at 256 px: gain 0.55 for a lobe of 0.05,
#: placed 34 px off; 512 px photos with the highlight off the centre: leather and wood 1.4-2.7, stone 0.12-0.28;
#: ``benchmarks/results/notes/highlight.md``).
MIN_OFF_CENTRE_STRENGTH = 0.1
#: A highlight found within this fraction of the kept region's short side from its centre is taken to be at the
#: centre, and the whole kept region is used: closer than that the search cannot tell it from the centre (on
#: simulated photos whose flash is over the centre it lands up to 1.5% of the side away: procedural families and
#: Cube 2 at 256 and 512 px, ``benchmarks/results/notes/highlight.md``), and a crop would only cut the photo to an
#: odd size (the demo photo's 512 px to 505, so that its maps came out 1010 px) and move the flash off its centre.
CENTRE_TOLERANCE = 0.02


def find_highlight(photo: torch.Tensor, *, blur_sigma_frac: float = 0.05, analysis_size: int = 256,
                   fov_deg: float = 66.0) -> tuple[int, int]:
    """Pixel ``(row, col)`` of the flash highlight (:func:`locate_highlight` without its strength)."""
    row, col, _ = locate_highlight(photo, blur_sigma_frac=blur_sigma_frac, analysis_size=analysis_size,
                                   fov_deg=fov_deg)
    return row, col


def locate_highlight(photo: torch.Tensor, *, blur_sigma_frac: float = 0.05, analysis_size: int = 256,
                     fov_deg: float = 66.0) -> tuple[int, int, float]:
    """Pixel ``(row, col)`` of the flash highlight and how much it stands out (the fitted lobe's peak
    over the lit surface's level).

    When the lobe is weaker than :data:`MIN_HIGHLIGHT_STRENGTH` no highlight stands out (a matte
    material) and the photo's centre is returned: the flash was held over it.

    First the flash model of :func:`_flash_model_fit` is fitted on small copies (:data:`FIT_SIZES`),
    which finds the region the flash lights from the falloff across the whole photo; then the
    highlight is the maximum of the blurred luminance within a cell of the finer fit, with
    sub-pixel precision. (The maximum over the whole photo, as the paper's "move the brightest
    part to image center" reads, picks bright albedo — a light brick, a pale stone — where the
    highlight is weak.)

    Args:
        photo: linear image ``(1, 3, H, W)``.
        blur_sigma_frac: Gaussian sigma as a fraction of the long side. Strong blur makes the broad
            flash lobe win over small bright texture details.
        analysis_size: long side of the downsampled copy searched (the result is mapped back to
            ``photo``'s pixels).
        fov_deg: the camera's horizontal field of view over ``photo``, for the flash model's falloff.
    """
    if photo.dim() != 4 or photo.shape[:2] != (1, 3):
        raise UserError(f"photo must have shape (1, 3, H, W), got {tuple(photo.shape)}")
    if blur_sigma_frac <= 0:
        raise UserError(f"blur_sigma_frac must be positive, got {blur_sigma_frac}")
    _, _, h, w = photo.shape
    scale = min(1.0, analysis_size / max(h, w))
    small_size = (max(1, round(h * scale)), max(1, round(w * scale)))
    small = _resize(luminance(photo.float()), small_size)
    sigma = blur_sigma_frac * max(small_size)
    kernel = 2 * math.ceil(3 * sigma) + 1
    blurred = gaussian_blur2d(small, (kernel, kernel), (sigma, sigma), border_type="replicate")
    grid = blurred[0, 0]

    # The flash model, over all centres of a coarse copy, then near the best of them on a finer one.
    rows = cols = None
    previous = None
    for side in FIT_SIZES:
        f = min(1.0, side / max(small_size))
        size = (max(1, round(small_size[0] * f)), max(1, round(small_size[1] * f)))
        if previous is not None:
            (pr, pc), psize = previous
            rows = _window(pr, REFINE_CELLS, psize[0], size[0])
            cols = _window(pc, REFINE_CELLS, psize[1], size[1])
        best, strength, gain = _flash_model_fit(_resize(small, size)[0, 0], blur_sigma_frac * max(size), fov_deg,
                                                rows, cols, with_strength=True)
        if previous is None:
            first_gain = gain   # the whole photo searched: how much better than a flash at the centre
        previous = best, size
    if strength < MIN_HIGHLIGHT_STRENGTH:
        return (h - 1) // 2, (w - 1) // 2, strength
    # The highlight: the blurred luminance's maximum within a cell of the finest fit.
    (fr, fc), fsize = previous
    if first_gain < MIN_OFF_CENTRE_GAIN or strength < MIN_OFF_CENTRE_STRENGTH:
        fr, fc = (fsize[0] - 1) // 2, (fsize[1] - 1) // 2   # the maximum is then looked for at the centre
    r0, r1 = _window(fr, 1, fsize[0], small_size[0])
    c0, c1 = _window(fc, 1, fsize[1], small_size[1])
    window = grid[r0:r1, c0:c1]
    index = int(torch.argmax(window.flatten()))
    r_small, c_small = divmod(index, window.shape[1])
    r_small, c_small = r_small + r0, c_small + c0
    # Sub-cell position from a parabola through the peak and its neighbours: one small cell spans
    # many original pixels (about 13 for a 3264-px photo).
    up, down = max(r_small - 1, 0), min(r_small + 1, small_size[0] - 1)
    left, right = max(c_small - 1, 0), min(c_small + 1, small_size[1] - 1)
    peak = grid[r_small, c_small]
    dr = _parabola_peak(grid[up, c_small], peak, grid[down, c_small])
    dc = _parabola_peak(grid[r_small, left], peak, grid[r_small, right])
    row = min(h - 1, max(0, math.floor((r_small + dr + 0.5) * h / small_size[0])))
    col = min(w - 1, max(0, math.floor((c_small + dc + 0.5) * w / small_size[1])))
    return row, col, strength


def _centred_window(center2: int, lo: int, hi: int, size: int | None = None) -> tuple[int, int]:
    """``(start, length)`` of the longest window in ``[lo, hi)`` centred on ``center2 / 2``, or of ``size`` if given.

    Centres are doubled so that pixel centres (odd) and pixel edges (even) are both exact; the
    window's length has the parity of ``center2`` so that its start is an integer.
    """
    longest = min(center2 - 2 * lo, 2 * hi - center2)
    length = longest if size is None else min(size, longest)
    if (length - center2) % 2:
        length -= 1
    length = max(length, 1 if center2 % 2 else 2)
    return (center2 - length) // 2, length


def _box(top: int, left: int, height: int, width: int) -> dict:
    return {"top": int(top), "left": int(left), "height": int(height), "width": int(width)}


def cropped_fov(fov_deg: float, width_fraction: float) -> float:
    """Horizontal field of view of a crop ``width_fraction`` of the photo's width wide, centred on the camera's
    axis: tan(fov' / 2) = fraction · tan(fov / 2) (resizing the crop does not change it)."""
    return math.degrees(2.0 * math.atan(width_fraction * math.tan(math.radians(fov_deg) / 2.0)))


def prepare_photo(photo: torch.Tensor, *, discard_border: float = 0.0,
                  working_size: int | tuple[int, int] | None = None, center_highlight: bool = True,
                  blur_sigma_frac: float = 0.05, analysis_size: int = 256,
                  min_crop_frac: float = 0.25, allow_upscale: bool = True,
                  edge_highlight: str = "error", fov_deg: float = 66.0) -> tuple[torch.Tensor, dict]:
    """Crop a flash photo around its highlight and resize it to a working size (see the module docstring).

    Args:
        photo: linear image ``(1, 3, H, W)``.
        discard_border: fraction of each side's length removed, half from each edge, in [0, 1).
            The paper uses 0.37.
        working_size: ``None`` (keep the crop's size), an int (the long side; the aspect ratio of
            the crop is kept) or ``(height, width)`` (the crop takes that aspect ratio).
        center_highlight: centre the crop on the flash highlight (one within :data:`CENTRE_TOLERANCE` of the kept
            region's centre counts as there, and the whole kept region is used); otherwise on the kept region.
        blur_sigma_frac, analysis_size: see :func:`find_highlight`.
        fov_deg: the camera's horizontal field of view over the whole photo; the kept region's
            (narrower when a border is discarded) is what :func:`find_highlight` is given.
        edge_highlight: what to do when the highlight is so near the edge that the centred crop would be
            too small (an evenly lit photo, a highlight outside the frame): ``"error"`` raises
            :class:`UserError`; ``"centre"`` crops around the kept region's centre instead and records it.
        allow_upscale: with an int ``working_size``, whether a smaller crop is enlarged to it
            (``False``: the working size is an upper bound, as the capture pipeline uses it).
        min_crop_frac: refuse (with :class:`UserError`) a highlight so near the edge that the centred
            crop would keep less than this fraction of the kept region's height or width.

    Returns:
        ``(prepared, record)``: the ``(1, 3, h, w)`` result and a JSON-serialisable dict with
        ``input_size``, ``discard_border``, ``kept_box``, ``highlight`` (row, col in the input's
        pixels), ``center_highlight``, ``highlight_near_centre``, ``crop_box``, ``output_size``, ``scale``
        (output / crop, per axis), ``resize``, ``fov_deg`` (the prepared photo's own horizontal field of view,
        which renders of it must use: :func:`cropped_fov`) and the search settings.
    """
    if photo.dim() != 4 or photo.shape[:2] != (1, 3):
        raise UserError(f"photo must have shape (1, 3, H, W), got {tuple(photo.shape)}")
    if not 0.0 <= discard_border < 1.0:
        raise UserError(f"discard_border must be in [0, 1), got {discard_border}")
    if isinstance(working_size, (tuple, list)):
        if len(working_size) != 2 or min(working_size) < 1:
            raise UserError(f"working_size must be an int or (height, width) of positive ints, got {working_size}")
    elif working_size is not None and working_size < 1:
        raise UserError(f"working_size must be positive, got {working_size}")
    _, _, h, w = photo.shape

    kept_h = max(1, round(h * (1.0 - discard_border)))
    kept_w = max(1, round(w * (1.0 - discard_border)))
    kept_top, kept_left = (h - kept_h) // 2, (w - kept_w) // 2
    kept = photo[..., kept_top : kept_top + kept_h, kept_left : kept_left + kept_w]
    kept_fov = cropped_fov(fov_deg, kept_w / w)
    hl_row, hl_col, strength = locate_highlight(kept, blur_sigma_frac=blur_sigma_frac, analysis_size=analysis_size,
                                                fov_deg=kept_fov)
    hl_row, hl_col = hl_row + kept_top, hl_col + kept_left

    kept_centre2 = (2 * kept_top + kept_h, 2 * kept_left + kept_w)
    # doubled coordinates: half the largest difference is the offset in pixels
    offset = max(abs(2 * hl_row + 1 - kept_centre2[0]), abs(2 * hl_col + 1 - kept_centre2[1])) / 2
    near_centre = offset <= CENTRE_TOLERANCE * min(kept_h, kept_w)
    center2 = (2 * hl_row + 1, 2 * hl_col + 1) if center_highlight and not near_centre else kept_centre2
    rows = (kept_top, kept_top + kept_h)
    cols = (kept_left, kept_left + kept_w)

    def window(center2: tuple[int, int]) -> tuple[int, int, int, int]:
        """The largest crop of the kept region centred on ``center2`` (doubled coordinates)."""
        _, max_h = _centred_window(center2[0], *rows)
        _, max_w = _centred_window(center2[1], *cols)
        size_h, size_w = max_h, max_w
        if isinstance(working_size, (tuple, list)):
            aspect = working_size[1] / working_size[0]
            if max_w / max_h > aspect:
                size_w = round(max_h * aspect)
            else:
                size_h = round(max_w / aspect)
        top, crop_h = _centred_window(center2[0], *rows, size_h)
        left, crop_w = _centred_window(center2[1], *cols, size_w)
        return top, left, crop_h, crop_w

    top, left, crop_h, crop_w = window(center2)
    fallback = None
    if (crop_h < min_crop_frac * kept_h or crop_w < min_crop_frac * kept_w) and edge_highlight == "centre":
        fallback = (f"highlight found at row {hl_row}, column {hl_col}, too near the edge to centre on; "
                    "cropped around the image centre instead")
        top, left, crop_h, crop_w = window(kept_centre2)
    if crop_h < min_crop_frac * kept_h or crop_w < min_crop_frac * kept_w:
        raise UserError(
            f"the flash highlight is at row {hl_row}, column {hl_col} of the {h}x{w} photo, so near the edge "
            f"that a crop centred on it keeps only {crop_h}x{crop_w} px; retake the photo with the highlight "
            "nearer the centre, or turn highlight centring off")
    crop = photo[..., top : top + crop_h, left : left + crop_w]

    if working_size is None:
        out_size = (crop_h, crop_w)
    elif isinstance(working_size, int):
        s = working_size / max(crop_h, crop_w)
        if not allow_upscale:
            s = min(s, 1.0)
        out_size = (max(1, round(crop_h * s)), max(1, round(crop_w * s)))
    else:
        out_size = (int(working_size[0]), int(working_size[1]))
    prepared = _resize(crop, out_size)

    record = {
        "input_size": [int(h), int(w)],
        "discard_border": float(discard_border),
        "kept_box": _box(kept_top, kept_left, kept_h, kept_w),
        "highlight": {"row": int(hl_row), "col": int(hl_col)},
        "center_highlight": bool(center_highlight and fallback is None),
        "highlight_fallback": fallback,
        "highlight_near_centre": bool(near_centre),
        "highlight_strength": float(strength),
        "highlight_stands_out": bool(strength >= MIN_HIGHLIGHT_STRENGTH),
        "crop_box": _box(top, left, crop_h, crop_w),
        "output_size": [int(out_size[0]), int(out_size[1])],
        "scale": [out_size[0] / crop_h, out_size[1] / crop_w],
        "resize": "bilinear, antialiased" if out_size != (crop_h, crop_w) else "none",
        "fov_deg": cropped_fov(fov_deg, crop_w / w),
        "blur_sigma_frac": float(blur_sigma_frac),
        "analysis_size": int(analysis_size),
    }
    return prepared, record
