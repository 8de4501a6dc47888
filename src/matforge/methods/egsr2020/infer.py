"""Prediction with a trained EGSR 2020 generator: whole-photo 2x synthesis and iterative expansion.

Sec. 3.3: the fully convolutional generator, trained on 128² tiles, runs on the whole photo and
gives maps at twice its size. Sec. 4.1 / Fig. 8 (iterative expansion): to go further, render the
2x maps under the training flash and feed the render back in; 512² → 4096² takes three passes.

Conventions: photos are linear ``(B, 3, H, W)`` tensors (``B`` is 1 in practice); maps are returned
on the CPU as :class:`matforge.materials.maps.MaterialMaps` built by
:meth:`~matforge.materials.maps.MaterialMaps.from_generator_outputs`.

Sizes: the network maps an input side that is a multiple of 4 to exactly twice that (two stride-2
convolutions). Other sizes are reflection-padded at the bottom and right up to the next multiple
of 4 and the output is cropped back to exactly ``2H x 2W``: the maps are those of the padded photo
(whose ≤ 3 mirrored rows and columns also enter the instance-norm statistics), the same whether
tiled or not.
"""

from __future__ import annotations

import copy
import math

import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps
from matforge.methods.egsr2020.networks import Generator, input_multiple
from matforge.methods.egsr2020.residual import base_from_maps, combine_rows, heuristic_base
from matforge.methods.egsr2020.tiled import output_scale, tiled_generate
from matforge.render.flash import PAPER, RenderSettings, render, surface_points

#: Scales :func:`expand` offers (powers of two: one 2x pass each).
EXPAND_SCALES = (2, 4, 8, 16)

#: Default side of a tile, in input pixels, for passes that are tiled.
DEFAULT_TILE = 512

#: Passes whose input has more pixels than this are tiled. Untiled at the paper's width, a 256²
#: input adds 0.3 GB of peak memory on a CPU, growing with the pixel count (~1.2 GB at 512²).
DEFAULT_UNTILED_PIXELS = 512 * 512


def _check_photo(photo: torch.Tensor) -> None:
    if not isinstance(photo, torch.Tensor) or photo.dim() != 4 or photo.shape[1] != 3:
        shape = tuple(photo.shape) if isinstance(photo, torch.Tensor) else type(photo).__name__
        raise UserError(f"photo must be a linear (B, 3, H, W) tensor, got {shape}")
    if not photo.is_floating_point():
        raise UserError(f"photo must be floating point (linear values in [0, 1]), got {photo.dtype}")
    if min(photo.shape[-2:]) < input_multiple():
        raise UserError(f"photo must be at least {input_multiple()} pixels on each side, got "
                        f"{photo.shape[-2]}x{photo.shape[-1]}")


def pad_to_multiple(photo: torch.Tensor, multiple: int = 4) -> torch.Tensor:
    """Reflection-pad ``(B, C, H, W)`` at the bottom and right so both sides are multiples of ``multiple``."""
    h, w = photo.shape[-2:]
    pad_h, pad_w = -h % multiple, -w % multiple
    if pad_h == 0 and pad_w == 0:
        return photo
    return F.pad(photo, (0, pad_w, 0, pad_h), mode="reflect")


def _on_device(generator: Generator, device) -> Generator:
    """The generator on ``device`` (a copy when it lives elsewhere, so the caller's model is not moved)."""
    if device is None:
        return generator
    device = torch.device(device)
    current = next(generator.parameters()).device
    if current.type == device.type and (device.index is None or current.index == device.index):
        return generator
    return copy.deepcopy(generator).to(device)


def synthesize(generator: Generator, photo_linear: torch.Tensor, *, tile: int | None = None,
               halo: int | None = None, device=None, progress=None, settings: RenderSettings = PAPER,
               base: torch.Tensor | None = None) -> MaterialMaps:
    """Maps at 2x the photo's size from one pass of the generator over the whole photo.

    Args:
        generator: a trained :class:`~matforge.methods.egsr2020.networks.Generator`.
        photo_linear: ``(B, 3, H, W)`` linear photo (any device).
        tile: ``None`` runs the whole photo at once; an int (a multiple of 4) runs exact tiles of
            that side (:func:`matforge.methods.egsr2020.tiled.tiled_generate`): same maps, bounded memory.
        halo: the tiles' halo (default: the smallest exact one).
        device: where the network runs (default: the generator's device).
        progress: a :class:`rich.progress.Progress` for the tiled passes, or ``None``.
        settings: the flash renderer the generator was trained with; a generator with a base
            (``config.base = "heuristic"``) computes the heuristic's maps of the photo under it.
        base: for such a generator, its base at the photo's size ``(B, 6, H, W)``
            (:mod:`~matforge.methods.egsr2020.residual`) instead of the heuristic's.

    Returns:
        :class:`MaterialMaps` of size ``2H x 2W`` (``H x W`` for the pixel-aligned variant) on the CPU.
    """
    _check_photo(photo_linear)
    generator = _on_device(generator, device)
    run_device = next(generator.parameters()).device
    b, _, h, w = photo_linear.shape
    scale = output_scale(generator)
    out_h, out_w = scale * h, scale * w
    padded = pad_to_multiple(photo_linear, input_multiple())
    # outputs are assembled in ordinary (non-inference) CPU tensors so the maps stay usable with autograd
    height_rough = torch.empty(b, 2, out_h, out_w)
    diffuse_spec = torch.empty(b, 4, out_h, out_w)
    if tile is None:
        with torch.inference_mode():
            hr, ds = generator(padded.to(device=run_device, dtype=torch.float32))
            height_rough.copy_(hr[..., :out_h, :out_w])
            diffuse_spec.copy_(ds[..., :out_h, :out_w])
            del hr, ds
    else:
        def write(top: int, left: int, hr: torch.Tensor, ds: torch.Tensor) -> None:
            height_rough[..., top : top + hr.shape[-2], left : left + hr.shape[-1]].copy_(hr)
            diffuse_spec[..., top : top + ds.shape[-2], left : left + ds.shape[-1]].copy_(ds)

        tiled_generate(generator, padded, write, tile=tile, halo=halo, out_size=(out_h, out_w), progress=progress)
    del padded
    if generator.config.base != "none":
        if base is None:
            base = heuristic_base(photo_linear.cpu(), settings, relief=generator.config.base_relief)
        return combine_rows(height_rough, diffuse_spec, base.cpu())
    with torch.no_grad():
        return MaterialMaps.from_generator_outputs(height_rough, diffuse_spec)


def render_rows(maps: MaterialMaps, settings: RenderSettings = PAPER, rows: int = 256) -> torch.Tensor:
    """:func:`matforge.render.flash.render` of ``maps``, computed in strips of ``rows`` rows.

    Shading is per pixel, so the strips (each given its own rows of the whole image's surface
    points) make the same image as one call while the renderer's temporaries stay a strip's size.
    Returns linear ``(B, 3, H, W)`` on the maps' device.
    """
    b, h, w = maps.shape
    points = surface_points(h, w, pixel_centers=settings.pixel_centers, device=maps.diffuse.device,
                            dtype=maps.diffuse.dtype)
    image = maps.diffuse.new_empty(b, 3, h, w)
    with torch.no_grad():
        for r0 in range(0, h, rows):
            r = slice(r0, min(r0 + rows, h))
            strip = MaterialMaps(**{name: t[..., r, :] for name, t in maps.items()})
            image[..., r, :] = render(strip, settings, points=points[..., r, :])
    return image


def expand(generator: Generator, photo_linear: torch.Tensor, scale: int, settings: RenderSettings = PAPER, *,
           tile: int = DEFAULT_TILE, untiled_pixels: int = DEFAULT_UNTILED_PIXELS, halo: int | None = None,
           device=None, progress=None, base: torch.Tensor | None = None) -> MaterialMaps:
    """Iterative expansion (Sec. 4.1, Fig. 8): maps at ``scale`` x the photo's size in log2(scale) passes.

    Each pass is :func:`synthesize` (2x). Between passes the 2x maps are rendered under ``settings``
    at their new size — the co-located flash above the centre of the larger image, as the training
    renders were made — and the render, clipped to [0, 1] as a camera would record it (the network
    only ever saw photos in that range), is the next pass's input. The last pass's maps are returned.

    Args:
        generator: a trained 2x generator (not the pixel-aligned variant).
        photo_linear: ``(B, 3, H, W)`` linear photo.
        scale: 2, 4, 8 or 16.
        settings: the flash renderer the generator was trained with (default: the paper's).
        tile, halo: tiles of passes whose input has more than ``untiled_pixels`` pixels (exact, see
            :mod:`matforge.methods.egsr2020.tiled`).
        device: where the network runs.
        progress: a :class:`rich.progress.Progress` on which the passes (and their tiles) are shown.
        base: for a generator with a base, the first pass's base at the photo's size (as
            :func:`synthesize` takes it; e.g. the trainer's, :attr:`TrainResult.base`), instead of
            computing the heuristic's maps of the photo again.
    """
    if scale not in EXPAND_SCALES:
        raise UserError(f"scale must be one of {', '.join(map(str, EXPAND_SCALES))}, got {scale}")
    if output_scale(generator) != 2:
        raise UserError("iterative expansion needs a 2x generator; this one is pixel-aligned (1x)")
    _check_photo(photo_linear)
    generator = _on_device(generator, device)
    passes = int(math.log2(scale))
    task = progress.add_task("expansion", total=passes) if progress is not None else None
    x = photo_linear
    for number in range(passes):
        h, w = x.shape[-2:]
        if task is not None:
            progress.update(task, description=f"expansion: pass {number + 1}/{passes} ({w}x{h} → {2 * w}x{2 * h})")
        maps = synthesize(generator, x, tile=tile if h * w > untiled_pixels else None, halo=halo,
                          progress=progress, settings=settings, base=base)
        del x
        if number + 1 < passes:
            x = render_rows(maps, settings).clamp_(0.0, 1.0)
            if generator.config.base != "none":
                # The next pass corrects these maps (enlarged), not a heuristic estimate of their render.
                base = base_from_maps(maps, maps.extra["height_scale"])
            del maps
        if task is not None:
            progress.update(task, advance=1)
    return maps


__all__ = ["DEFAULT_TILE", "DEFAULT_UNTILED_PIXELS", "EXPAND_SCALES", "expand", "pad_to_multiple",
           "render_rows", "synthesize"]
