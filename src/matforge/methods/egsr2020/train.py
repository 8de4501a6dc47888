"""Training the per-photo GAN (Zhao et al., EGSR 2020, Sec. 3.3), as the authors' code does it.

:meth:`Trainer.iteration` is the paper's iteration:

1. Draw a candidate tile x (256² in the paper): a random crop of the linear photo, with the same crop of
   the per-pixel surface points (so the render sees that tile's own view directions) and of the guessed
   diffuse map X* (eq. 7, computed once on the whole photo). The random, frozen encoder En (Sec. 3.1)
   encodes its 128² centre x_c once.
2. ``steps_nr`` (5) Adam steps on De_{n,α} with De_{ρd,ρs} fixed, then ``steps_ds`` (1) on De_{ρd,ρs} with
   De_{n,α} fixed. The tanh outputs become maps by ``(t + 1) / 2``, with the normal taken from the height
   by forward differences x32 (eq. 2-3). The paper's renderer turns the maps into the fake image y, and
   the loss is λ·L_adv + L_d (eq. 8-10). D's weights get no gradient, and only De_{ρd,ρs} gets the L1
   gradient, since it outputs ρd.
3. ``steps_d`` (1) Adam step on D: BCE(D(x), 1) + BCE(D(y), 0) (eq. 9).

Each step computes only what it needs: the frozen features and the fixed stream's output once per tile.
The authors' code evaluates its random-crop op anew each time its graph runs. So in the paper preset,
each of the seven steps draws its own tile, and the discriminator's step renders a fresh fake for its
own tile.

matforge's additions are named pieces that the config selects and the trainer is given. The loop
branches on none of them:

- a crop policy (``crops``): :func:`tile_per_step` (the paper's) or :func:`tile_per_iteration` (one tile
  for all steps of an iteration, the fast preset; D then judges the last generator step's render);
- a tile layout (``align``): where the 2x maps lie, what the L1 terms compare them with and what D
  judges: :class:`CandidateTile` (the paper's), :class:`UpsampledInput` or :class:`AreaAverage`;
- a residual base (``network.base``): :class:`ResidualBase` reads the outputs as corrections of the
  heuristic method's maps (the paper's are the maps themselves, :func:`paper_maps`);
- extra loss terms added to the paper's (``lambda_render``, ``lambda_guide``): :class:`RenderTerm` and
  :class:`GuideTerm`.

The paper's own variants (Sec. 4.2-4.3) are configs too:

- a trained encoder: the features are recomputed with gradients in every generator step, the other
  decoder is rerun on them without gradients, and a fourth Adam steps the encoder with every generator
  step (its gradient is the one through the stepped decoder);
- one stream: a single 6-channel decoder takes all ``steps_nr + steps_ds`` generator steps under one Adam;
- ``loss``: L_adv + L_render, or L_adv alone;
- pixel-aligned maps: the generator sees the whole candidate tile and returns maps of its size.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from matforge.devices import resolve_device
from matforge.errors import UserError
from matforge.imaging import guessed_diffuse
from matforge.io.atomic import atomic_path
from matforge.materials.maps import PAPER_HEIGHT_SCALE, MaterialMaps, encode_normal, encode_photo, unchecked_maps
from matforge.methods.egsr2020.checkpoint import (CHECKPOINT_NAME, TrainingState, load_checkpoint,
                                                  photo_fingerprint, save_checkpoint)
from matforge.methods.egsr2020.config import TrainConfig
from matforge.methods.egsr2020.losses import discriminator_loss, generator_loss, guide_loss, render_loss
from matforge.methods.egsr2020.model_io import save_generator
from matforge.methods.egsr2020.networks import Generator, PatchDiscriminator, init_weights
from matforge.methods.egsr2020.residual import combine, heuristic_base
from matforge.methods.egsr2020.residual import enlarge as enlarge_base
from matforge.progress import progress_bar
from matforge.render.flash import RenderSettings, shade, surface_points

PREVIEW_NAME = "preview.png"
CURVES_NAME = "training_curves.png"

#: Iterations timed (after a warm-up one) for the projected training time printed at the start.
PROJECT_AFTER = 3

#: A checkpoint at least this often (seconds), whatever ``checkpoint_every`` says: on a CPU the paper
#: preset's 1,000 iterations take hours, and a killed run should lose minutes, not hours.
CHECKPOINT_S = 600.0

#: The stream held fixed while a decoder of the two-stream generator steps (Sec. 3.3).
OTHER_STREAM = {"nr": "ds", "ds": "nr"}

Maps = tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def check_photo(photo: torch.Tensor, config: TrainConfig) -> None:
    """Refuse photos the GAN cannot train on, with a message saying what to do."""
    if not isinstance(photo, torch.Tensor) or photo.dim() != 4 or photo.shape[:2] != (1, 3):
        shape = tuple(photo.shape) if isinstance(photo, torch.Tensor) else type(photo).__name__
        raise UserError(f"the photo must be a linear (1, 3, H, W) tensor, got {shape}")
    if not photo.is_floating_point() or not bool(torch.isfinite(photo).all()):
        raise UserError("the photo must hold finite floating-point linear values")
    h, w = photo.shape[-2:]
    need = config.min_photo_side
    if min(h, w) < need:
        raise UserError(f"the photo is {w}x{h} but training with {config.tile}px candidate tiles needs at least "
                        f"{need}x{need} (2x the tile on each side, paper Sec. 3.1); use a larger photo, "
                        f"or a preset with smaller tiles")
    std = float(photo.std(dim=(-2, -1)).max())
    if std < config.min_photo_std:
        raise UserError(f"the photo is almost uniform (spatial standard deviation {std:.2g} of its linear values, below "
                        f"{config.min_photo_std:g}); photograph a textured surface with the flash on")


def maps_from_outputs(height_rough: torch.Tensor, diffuse_spec: torch.Tensor
                      ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Decoder tanh outputs to ``(diffuse, specular, roughness, normal)`` in float32:
    :meth:`MaterialMaps.from_generator_outputs` with its value checks off (:func:`unchecked_maps`), which
    would synchronise the device several times per step."""
    with unchecked_maps():
        m = MaterialMaps.from_generator_outputs(height_rough.float(), diffuse_spec.float(), PAPER_HEIGHT_SCALE)
    return m.diffuse, m.specular, m.roughness, m.normal


def paper_maps(height_rough: torch.Tensor, diffuse_spec: torch.Tensor, base: None = None) -> Maps:
    """The paper's maps (eq. 2-3): the decoders' outputs are the maps themselves (``base`` is unused; it is
    :meth:`ResidualBase.maps`'s)."""
    return maps_from_outputs(height_rough, diffuse_spec)


def centre_crop(x: torch.Tensor, size: int) -> torch.Tensor:
    """The ``size`` x ``size`` centre of ``(B, C, H, W)``."""
    top, left = (x.shape[-2] - size) // 2, (x.shape[-1] - size) // 2
    return x[..., top : top + size, left : left + size]


def enlarged_centre(x: torch.Tensor, size: int) -> torch.Tensor:
    """The ``size`` x ``size`` centre of ``(B, C, H, W)`` enlarged 2x (bilinear)."""
    return F.interpolate(centre_crop(x, size), scale_factor=2, mode="bilinear")


def loss_names(config: TrainConfig) -> list[str]:
    """Keys of the history: the D loss, the generator loss after each group of steps, and its terms."""
    groups = ["loss_g_nr", "loss_g_ds"] if config.network.two_stream else ["loss_g"]
    terms = {"adv+diffuse": ["adv", "l_d"], "adv+render": ["adv", "l_render"], "adv": ["adv"]}[config.loss]
    return ["loss_d", *groups, *terms]


@dataclass
class Tile:
    """One candidate tile and what a step needs of it.

    ``x``: the candidate tile (what the discriminator compares with); ``x_c``: the generator's input;
    ``features``: the frozen encoder's features of ``x_c`` (None when the encoder trains); ``target``,
    ``points``, ``guess``: what the L1 terms compare with, the render's surface points and the guides under
    the output, as the tile layout places them; ``base``: the residual base under the output (or None).
    """

    x: torch.Tensor
    x_c: torch.Tensor
    features: torch.Tensor | None
    target: torch.Tensor
    points: torch.Tensor
    guess: torch.Tensor
    base: torch.Tensor | None


class Compared(NamedTuple):
    """What the L1 terms of a generator step compare: the render and maps at the target's pixels
    (:meth:`CandidateTile.views`), the target, and the guides (X* (3) or the heuristic method's diffuse (3),
    specular, roughness and normal (3))."""

    render: torch.Tensor
    diffuse: torch.Tensor
    specular: torch.Tensor
    roughness: torch.Tensor
    normal: torch.Tensor
    target: torch.Tensor
    guess: torch.Tensor


@dataclass
class GeneratorStep:
    """What the iteration keeps of its last generator step: the loss and its terms (λ·L_adv and the
    variant's second term, :func:`loss_names`), detached; the render D judged; and its tile."""

    loss: torch.Tensor
    terms: list[torch.Tensor]
    seen: torch.Tensor
    tile: Tile


# -------------------------------------------------------------------------------------------------
# crop policies: where each step's candidate tile comes from
# -------------------------------------------------------------------------------------------------
def tile_per_step(draw: Callable[[], Tile]) -> Callable[[], Tile]:
    """Each step of the iteration gets a new candidate tile: the authors' code, the paper preset."""
    return draw


def tile_per_iteration(draw: Callable[[], Tile]) -> Callable[[], Tile]:
    """All steps of the iteration share one candidate tile (matforge's; the fast preset's measurements
    were made so)."""
    tile = draw()
    return lambda: tile


#: The crop policy of each :data:`~matforge.methods.egsr2020.config.CROPS` value.
CROP_POLICIES = {"per_step": tile_per_step, "per_iteration": tile_per_iteration}


# -------------------------------------------------------------------------------------------------
# tile layouts: where the maps of a candidate tile lie, and what the losses compare them with
# -------------------------------------------------------------------------------------------------
class CandidateTile:
    """The paper's layout (``align="tile"``, Sec. 3.3): the generator's 2x output of x_c covers the candidate
    tile x. It is rendered with x's surface points, the L1 terms compare it with x and its guides, and D
    compares the render with x. The pixel-aligned variant (Sec. 4.2), whose output is x's own size, has
    this layout whatever ``align`` says. The other layouts override what differs."""

    #: Whether D compares renders at the photo's pixels (:class:`AreaAverage`).
    judge_at_1x = False

    def place(self, x: torch.Tensor, x_c: torch.Tensor, points: torch.Tensor, guess: torch.Tensor,
              top: int, left: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(target, points, guides)`` of the candidate tile at ``(top, left)``, from its crops."""
        return x, points, guess

    def views(self, render: torch.Tensor, maps: Maps) -> tuple[torch.Tensor, Maps, torch.Tensor]:
        """``(render, maps, seen)``: the render and maps that the L1 terms compare with the target, and
        the render that D judges."""
        return render, maps, render

    def real(self, tile: Tile) -> torch.Tensor:
        """What D compares the render it judges with."""
        return tile.x


class UpsampledInput(CandidateTile):
    """``align="upsample"`` (matforge's): the output follows the photo's layout at twice its resolution.
    It lies over the generator input's own region, so the target, the render's surface points and the
    guides are that region enlarged 2x (bilinear)."""

    def __init__(self, input_size: int):
        self.input_size = input_size

    def place(self, x, x_c, points, guess, top, left):
        n = self.input_size
        return enlarged_centre(x, n), enlarged_centre(points, n), enlarged_centre(guess, n)


class AreaAverage(CandidateTile):
    """``align="area"`` (matforge's; the fast preset): the photo as the area average of a twice finer
    surface. The output lies over the generator input's region at 2x, rendered with the surface points
    sampled twice as densely; the L1 terms compare the 2x maps and render, averaged over 2x2 blocks, with
    that region at the photo's pixels. D sees the averaged render beside the generator input x_c: a 2x
    render judged against 1x photo tiles would compare textures at two scales. D's four stride-2 layers
    need at least 32 px, so smaller inputs keep the 2x render beside x.

    Args:
        input_size: side of x_c.
        points2x: the 2x surface points under the generator input of the tile at ``(top, left)``.
    """

    def __init__(self, input_size: int, points2x: Callable[[int, int], torch.Tensor]):
        self.input_size = input_size
        self.points2x = points2x
        self.judge_at_1x = input_size >= 32

    def place(self, x, x_c, points, guess, top, left):
        return x_c, self.points2x(top, left), centre_crop(guess, self.input_size)

    def views(self, render, maps):
        render_1x, *maps_1x = (F.avg_pool2d(t, 2) for t in (render, *maps))
        return render_1x, tuple(maps_1x), render_1x if self.judge_at_1x else render

    def real(self, tile):
        return tile.x_c if self.judge_at_1x else tile.x


def tile_layout(config: TrainConfig, points2x: Callable[[int, int], torch.Tensor]) -> CandidateTile:
    """The layout of ``config.align`` (:data:`~matforge.methods.egsr2020.config.ALIGNS`)."""
    if config.network.pixel_aligned or config.align == "tile":
        return CandidateTile()
    if config.align == "upsample":
        return UpsampledInput(config.input_size)
    return AreaAverage(config.input_size, points2x)


# -------------------------------------------------------------------------------------------------
# the residual base (matforge's): the decoders' outputs as corrections
# -------------------------------------------------------------------------------------------------
class ResidualBase:
    """The decoders' outputs as corrections of the heuristic method's maps enlarged 2x
    (``network.base="heuristic"``, the fast preset; :mod:`~matforge.methods.egsr2020.residual`), so that
    training starts from a complete estimate.

    Args:
        photo_base: the base at the photo's size on the CPU (what synthesis after training takes).
        device: where the enlarged base lives.
        window: index of the 2x output of the candidate tile at ``(top, left)`` in a 2x image.
    """

    def __init__(self, photo_base: torch.Tensor, device: torch.device, window: Callable[[int, int], tuple]):
        self.photo_base = photo_base
        self.enlarged = enlarge_base(photo_base).to(device)
        self.window = window

    def crop(self, top: int, left: int) -> torch.Tensor:
        """The 2x base under the generator input of the candidate tile at ``(top, left)``."""
        return self.enlarged[self.window(top, left)]

    @staticmethod
    def maps(height_rough: torch.Tensor, diffuse_spec: torch.Tensor, base: torch.Tensor) -> Maps:
        """``(diffuse, specular, roughness, normal)`` of the outputs over the base crop ``base``."""
        diffuse, specular, roughness, _, normal = combine(height_rough, diffuse_spec, base)
        return diffuse, specular, roughness, normal


# -------------------------------------------------------------------------------------------------
# the loss: the paper's, and the terms matforge adds to it
# -------------------------------------------------------------------------------------------------
def paper_loss(config: TrainConfig, fake_logits: torch.Tensor, c: Compared
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """The paper's generator loss, λ·L_adv + L_d (eq. 8-10), or the Sec. 4.3 variant ``config.loss``:
    ``(total, λ·L_adv, second term or None)``."""
    return generator_loss(config.loss, config.lambda_adv, fake_logits, diffuse=c.diffuse, guessed=c.guess[:, :3],
                          render=c.render, photo=c.target, clip_level=config.clip_level)


@dataclass(frozen=True)
class RenderTerm:
    """``weight · L_render`` (eq. 11) added to the paper's loss (``lambda_render``): the render against
    the target. Photo pixels at ``clip_level`` bound the render only from below
    (:func:`~matforge.methods.egsr2020.losses.render_loss`)."""

    weight: float
    clip_level: float | None = None

    def __call__(self, c: Compared) -> torch.Tensor:
        return self.weight * render_loss(c.render, c.target, self.clip_level)


@dataclass(frozen=True)
class GuideTerm:
    """``weight`` times the L1 distance of the specular, roughness and normal maps to the heuristic method's
    (``lambda_guide``, with ``guide="heuristic"``)."""

    weight: float

    def __call__(self, c: Compared) -> torch.Tensor:
        return self.weight * guide_loss(c.specular, c.roughness, c.normal, c.guess[:, 3:])


def extra_terms(config: TrainConfig) -> list[Callable[[Compared], torch.Tensor]]:
    """The terms added to the paper's loss, in the order they are added (none for the paper preset)."""
    terms: list[Callable[[Compared], torch.Tensor]] = []
    if config.lambda_render:
        terms.append(RenderTerm(config.lambda_render, config.clip_level))
    if config.lambda_guide:
        terms.append(GuideTerm(config.lambda_guide))
    return terms


# -------------------------------------------------------------------------------------------------
# the trainer
# -------------------------------------------------------------------------------------------------
class Trainer:
    """The models, optimisers, data and pieces of one run; :meth:`iteration` is one 5:1:1 iteration.

    Args:
        photo: the linear photo ``(1, 3, H, W)``.
        config: the training options.
        device: where to train.
        settings: the lighting the photo was taken under, when it is not the config's flash renderer
            (a flatbed scanner's lamp, to score the method on scans); None: ``config.render_settings()``.
    """

    def __init__(self, photo: torch.Tensor, config: TrainConfig, device: torch.device,
                 settings: RenderSettings | None = None):
        check_photo(photo, config)
        self.config = config
        self.device = device
        self.settings: RenderSettings = config.render_settings() if settings is None else settings
        self.memory_format = torch.channels_last if config.channels_last else torch.contiguous_format
        self.autocast = config.autocast == "bf16"

        torch.manual_seed(config.seed)
        # Weights are drawn on the CPU from their own generator, so CPU and CUDA runs start equal.
        init_rng = torch.Generator().manual_seed(config.seed)
        generator = Generator(config.network)
        discriminator = PatchDiscriminator(config.network.width)
        init_weights(generator, init_rng)
        init_weights(discriminator, init_rng)
        if config.network.base != "none":
            # A correction starts at zero (the base itself), as residual branches are initialised.
            generator.zero_output_layers()
        generator.to(device, memory_format=self.memory_format)
        discriminator.to(device, memory_format=self.memory_format)

        def adam(module: nn.Module) -> torch.optim.Adam:
            return torch.optim.Adam(module.parameters(), lr=config.lr, betas=config.betas)

        if config.network.two_stream:
            optimizers = {"nr": adam(generator.decoder_nr), "ds": adam(generator.decoder_ds)}
        else:
            optimizers = {"g": adam(generator.decoder)}
        if config.network.train_encoder:
            optimizers["encoder"] = adam(generator.encoder)
        optimizers["d"] = adam(discriminator)
        tile_rng = torch.Generator().manual_seed(config.seed)
        self.state = TrainingState(generator, discriminator, optimizers, tile_rng,
                                   history={k: [] for k in loss_names(config)})
        #: (decoder stream, Adam steps) of one iteration: the two-stream generator's 5:1 (Sec. 3.3), or
        #: all generator steps on the one-stream decoder (Sec. 4.3).
        self.schedule = ([("nr", config.steps_nr), ("ds", config.steps_ds)] if config.network.two_stream
                         else [("g", config.steps_nr + config.steps_ds)])

        self.photo = photo.to(device, torch.float32)
        h, w = photo.shape[-2:]
        self.points = surface_points(h, w, pixel_centers=self.settings.pixel_centers, device=device)
        heur = None
        if config.guide == "heuristic" or config.network.base == "heuristic":
            from matforge.methods.heuristic import heuristic_maps

            # once, for the guides and the base; with the base's relief (1 = the heuristic's own)
            heur = heuristic_maps(self.photo.cpu(), settings=self.settings, relief=config.network.base_relief)
        if config.guide == "guessed":
            self.guess = guessed_diffuse(self.photo, config.guess_kernel, config.guess_sigma)
        else:
            # The heuristic's maps of the whole photo: diffuse (3), specular, roughness, normal (3).
            self.guess = torch.cat([heur.diffuse, heur.specular[:, :1], heur.roughness, heur.normal], dim=1).to(device)
        self.corner = (0, 0)
        self.points2x: torch.Tensor | None = None

        # matforge's pieces (the paper preset: tile_per_step, CandidateTile, paper_maps, no extra terms)
        self.crops = CROP_POLICIES[config.crops]
        self.layout = tile_layout(config, self.points2x_crop)
        self.residual = (ResidualBase(heuristic_base(self.photo, self.settings, heur, config.network.base_relief).cpu(),
                                      device, self._output_window)
                         if config.network.base == "heuristic" else None)
        self.to_maps = paper_maps if self.residual is None else self.residual.maps
        self.extra_terms = extra_terms(config)
        #: The base at the photo's size (what synthesis after training takes), or None.
        self.photo_base = None if self.residual is None else self.residual.photo_base

        compile_ = torch.compile if config.compile else (lambda m: m)
        if config.network.two_stream:
            self.decoders = {"nr": compile_(generator.decoder_nr), "ds": compile_(generator.decoder_ds)}
        else:
            self.decoders = {"g": compile_(generator.decoder)}
        self.disc = compile_(discriminator)

    @property
    def generator(self) -> Generator:
        return self.state.generator

    @property
    def discriminator(self) -> PatchDiscriminator:
        return self.state.discriminator

    # ---------------------------------------------------------------------------------------------
    # the paper's loop (Sec. 3.3)
    # ---------------------------------------------------------------------------------------------
    def iteration(self) -> torch.Tensor:
        """One iteration (Sec. 3.3): ``steps_nr`` (5) Adam steps on De_{n,α} with De_{ρd,ρs} fixed, ``steps_ds``
        (1) on De_{ρd,ρs} with De_{n,α} fixed, ``steps_d`` (1) on D. Each step is on the candidate tile the
        crop policy gives, whose centre the frozen encoder has encoded (:meth:`draw_tile`). Returns the
        losses of :func:`loss_names`, detached."""
        next_tile = self.crops(self.draw_tile)
        nan = torch.full((), math.nan, device=self.device)
        group_losses, last = [], None
        for stream, steps in self.schedule:
            step = self.generator_steps(stream, steps, next_tile)
            group_losses.append(nan if step is None else step.loss)
            last = step if step is not None else last
        loss_d = self.discriminator_steps(self.config.steps_d, next_tile, last)
        self.state.iteration += 1
        n_terms = len(loss_names(self.config)) - 1 - len(self.schedule)
        terms = [nan] * n_terms if last is None else last.terms
        return torch.stack([nan if loss_d is None else loss_d.detach(), *group_losses, *terms])

    def generator_steps(self, stream: str, steps: int, next_tile: Callable[[], Tile]) -> GeneratorStep | None:
        """``steps`` Adam steps on decoder ``stream`` (``"nr"``: De_{n,α}; ``"ds"``: De_{ρd,ρs}; ``"g"``: the
        one-stream decoder) with the other stream fixed, each on the tile ``next_tile()`` gives. The loss is
        the paper's, λ·L_adv + L_d (eq. 8, or the Sec. 4.3 variant ``loss``), plus :attr:`extra_terms`. D's
        weights get no gradient. Returns the last step (None without steps)."""
        if not steps:
            return None
        cfg = self.config
        optimizers = [self.state.optimizers[stream]]
        if cfg.network.train_encoder:
            optimizers.append(self.state.optimizers["encoder"])
        fixed: dict = {}  # the other stream's output and the tile it is of (:meth:`_outputs`)
        self.discriminator.requires_grad_(False)
        for _ in range(steps):
            tile = next_tile()
            hr, ds = self._outputs(stream, tile, fixed)
            render, maps, seen = self.layout.views(*self._render(hr, ds, tile.points, tile.base))
            compared = Compared(render, *maps, tile.target, tile.guess)
            loss, adv, second = paper_loss(cfg, self._logits(seen), compared)
            for term in self.extra_terms:
                loss = loss + term(compared)
            loss.backward()
            for opt in optimizers:
                opt.step()
                opt.zero_grad(set_to_none=True)  # frees the gradients before the next forward
        self.discriminator.requires_grad_(True)
        return GeneratorStep(loss.detach(), [t.detach() for t in (adv, second) if t is not None], seen.detach(), tile)

    def discriminator_steps(self, steps: int, next_tile: Callable[[], Tile],
                            last: GeneratorStep | None) -> torch.Tensor | None:
        """``steps`` Adam steps on D, BCE(D(x), 1) + BCE(D(y), 0) (eq. 9), each on the tile ``next_tile()``
        gives and a fake of it. When the last generator step had the same tile, its render is the fake: one
        De_{ρd,ρs} update older than a new render would be, and a decoder forward cheaper. Otherwise the fake
        is rendered with the current weights. Returns the last loss (None without steps)."""
        loss = None
        opt = self.state.optimizers["d"]
        for _ in range(steps):
            tile = next_tile()
            fake = last.seen if last is not None and last.tile is tile else self._fake_now(tile)
            logits = self._logits(torch.cat([self.layout.real(tile), fake], dim=0))
            loss = discriminator_loss(logits[:1], logits[1:])
            loss.backward()
            opt.step()
            opt.zero_grad(set_to_none=True)
        return loss

    # ---------------------------------------------------------------------------------------------
    # what the steps are made of
    # ---------------------------------------------------------------------------------------------
    def sample_tile(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One random candidate tile: crops of the photo, the surface points and the guessed diffuse."""
        t = self.config.tile
        h, w = self.photo.shape[-2:]
        top = int(torch.randint(0, h - t + 1, (1,), generator=self.state.tile_rng))
        left = int(torch.randint(0, w - t + 1, (1,), generator=self.state.tile_rng))
        crop = (Ellipsis, slice(top, top + t), slice(left, left + t))
        self.corner = (top, left)
        return self.photo[crop], self.points[crop], self.guess[crop]

    def draw_tile(self) -> Tile:
        """A new candidate tile, its centre x_c, the frozen encoder's features of x_c (computed once for all
        steps on the tile), and the target, points and guides its layout gives (see :class:`Tile`)."""
        x, points, guess = self.sample_tile()
        top, left = self.corner
        x_c = centre_crop(x, self.config.input_size).contiguous(memory_format=self.memory_format)
        features = None if self.config.network.train_encoder else self._features(x_c)
        target, points, guess = self.layout.place(x, x_c, points, guess, top, left)
        return Tile(x, x_c, features, target, points, guess, self.base_crop(top, left))

    def points2x_crop(self, top: int, left: int) -> torch.Tensor:
        """The surface points of the photo sampled twice as densely, under the generator input of the
        candidate tile at ``(top, left)``: the points of its 2x output."""
        if self.points2x is None:
            h, w = self.photo.shape[-2:]
            self.points2x = surface_points(2 * h, 2 * w, pixel_centers=self.settings.pixel_centers,
                                           device=self.device)
        return self.points2x[self._output_window(top, left)]

    def base_crop(self, top: int, left: int) -> torch.Tensor | None:
        """The 2x base under the generator input of the candidate tile at ``(top, left)`` (or None)."""
        return None if self.residual is None else self.residual.crop(top, left)

    def _output_window(self, top: int, left: int) -> tuple:
        """Index of the 2x output of the candidate tile at ``(top, left)`` in a twice-as-large image."""
        offset, side = (self.config.tile - self.config.input_size) // 2, 2 * self.config.input_size
        r, c = 2 * (top + offset), 2 * (left + offset)
        return (Ellipsis, slice(r, r + side), slice(c, c + side))

    @property
    def judge_at_1x(self) -> bool:
        """Whether D sees renders averaged to the photo's pixels beside the generator input (:class:`AreaAverage`)."""
        return self.layout.judge_at_1x

    def _amp(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.autocast)

    def _features(self, x_c: torch.Tensor) -> torch.Tensor:
        with self._amp():
            return self.generator.encode(x_c)

    def _decode(self, name: str, features: torch.Tensor) -> torch.Tensor:
        with self._amp():
            return self.decoders[name](features)

    def _outputs(self, stream: str, tile: Tile, fixed: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """``(height_rough, diffuse_spec)`` of ``tile``: decoder ``stream`` with gradients, the other stream
        without. The other decoder does not change during ``stream``'s steps, so ``fixed`` keeps its output
        for the tile it was computed for; a trained encoder changes the features, and it is rerun."""
        features = self._features(tile.x_c) if tile.features is None else tile.features
        if stream not in OTHER_STREAM:
            out = self._decode(stream, features)
            return out[:, :2], out[:, 2:]
        if fixed.get("tile") is not tile or tile.features is None:
            with torch.no_grad():
                fixed.update(tile=tile, out=self._decode(OTHER_STREAM[stream], features.detach()))
        out = self._decode(stream, features)
        return (out, fixed["out"]) if stream == "nr" else (fixed["out"], out)

    def _render(self, height_rough: torch.Tensor, diffuse_spec: torch.Tensor, points: torch.Tensor,
                base: torch.Tensor | None = None) -> tuple[torch.Tensor, Maps]:
        """The fake image y and the maps (ρd, ρs, r, n), float32 (the renderer never runs in bfloat16)."""
        maps = self.to_maps(height_rough, diffuse_spec, base)
        return shade(*maps, points, self.settings), maps

    def _logits(self, image: torch.Tensor) -> torch.Tensor:
        with self._amp():
            return self.disc(image.contiguous(memory_format=self.memory_format)).float()

    def _fake_now(self, tile: Tile) -> torch.Tensor:
        """A render of ``tile`` with the current weights, as D sees it (for a D step with no generator step
        on its tile)."""
        with torch.no_grad():
            features = tile.features if tile.features is not None else self._features(tile.x_c)
            with self._amp():
                hr, ds = self.generator.decode(features)
            return self.layout.views(*self._render(hr.float(), ds.float(), tile.points, tile.base))[2]

    # ---------------------------------------------------------------------------------------------
    @torch.no_grad()
    def preview(self) -> np.ndarray:
        """An 8-bit BGR mosaic of the photo's centre tile: photo | render | diffuse / normal | roughness | specular."""
        cfg = self.config
        x = centre_crop(self.photo, cfg.tile)
        points = centre_crop(self.points, cfg.tile)
        with self._amp():  # the features are bfloat16 under autocast; decode them as training does
            hr, ds = self.generator.decode(self._features(centre_crop(x, cfg.input_size)))
        hr, ds = hr.float(), ds.float()
        base = self.base_crop((self.photo.shape[-2] - cfg.tile) // 2, (self.photo.shape[-1] - cfg.tile) // 2)
        if base is not None:
            # The maps follow the generator input's layout at 2x: show and light that region.
            x, points = enlarged_centre(x, cfg.input_size), enlarged_centre(points, cfg.input_size)
        render, (diffuse, specular, roughness, normal) = self._render(hr, ds, points, base)
        curve = cfg.photo_curve
        tiles = [encode_photo(x, curve), encode_photo(render, curve), encode_photo(diffuse, curve),
                 encode_normal(normal), roughness.expand(-1, 3, -1, -1), specular.expand(-1, 3, -1, -1)]
        rgb = [t[0].clamp(0, 1).permute(1, 2, 0).cpu().numpy() for t in tiles]
        mosaic = np.concatenate([np.concatenate(rgb[:3], axis=1), np.concatenate(rgb[3:], axis=1)], axis=0)
        return (mosaic[..., ::-1] * 255.0 + 0.5).astype(np.uint8)


# -------------------------------------------------------------------------------------------------
# outputs of a run
# -------------------------------------------------------------------------------------------------
def write_png(path: Path, bgr: np.ndarray) -> None:
    """Write an 8-bit image atomically."""
    import cv2

    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise OSError(f"could not encode {path}")
    with atomic_path(path, overwrite=True) as tmp:
        tmp.write_bytes(buf.tobytes())


def plot_history(path: Path, history: dict[str, list[float]]) -> None:
    """Training curves (one panel per loss, with a running mean) as a PNG, written atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = [k for k, v in history.items() if v]
    fig = Figure(figsize=(4 * max(len(names), 1), 3.2), layout="constrained")
    FigureCanvasAgg(fig)
    for i, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), i + 1)
        y = np.asarray(history[name], dtype=np.float64)
        ax.plot(np.arange(1, len(y) + 1), y, lw=0.5, alpha=0.4)
        k = max(1, len(y) // 50)
        if k > 1:
            smooth = np.convolve(y, np.ones(k) / k, mode="valid")
            ax.plot(np.arange(k, len(y) + 1), smooth, lw=1.5)
        ax.set_title(name)
        ax.set_xlabel("iteration")
    with atomic_path(path, overwrite=True) as tmp:
        fig.savefig(tmp, format="png", dpi=100)


class _StopRequest:
    """Signal handler that records SIGINT/SIGTERM; a second signal interrupts at once."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __call__(self, signum, frame) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum


@contextlib.contextmanager
def _stop_signals(stop: _StopRequest):
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in previous:
        signal.signal(s, stop)
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        generator, discriminator: the trained networks (on the training device, eval mode).
        history: per-iteration losses (:func:`loss_names`).
        config: the config of the run.
        status: ``"completed"`` or ``"interrupted"`` (a signal or the callback stopped it; the
            checkpoint, when ``out_dir`` was given, lets ``resume=True`` continue).
        iteration: iterations done.
        seconds: wall time of this call.
        out_dir: where the outputs went (or None).
        base: for a generator with a base, that base at the photo's size ``(1, 6, H, W)`` on the CPU
            (for :func:`~matforge.methods.egsr2020.infer.synthesize` / ``expand`` of the same photo).
    """

    generator: Generator
    discriminator: PatchDiscriminator
    history: dict[str, list[float]]
    config: TrainConfig
    status: str
    iteration: int
    seconds: float
    out_dir: Path | None = None
    base: torch.Tensor | None = None


def train(photo_linear: torch.Tensor, config: TrainConfig, *, out_dir: str | Path | None = None,
          progress: bool = True, resume: bool = False, device: str | torch.device = "cpu",
          callback: Callable[[int, Trainer], bool | None] | None = None,
          settings: RenderSettings | None = None) -> TrainResult:
    """Train the GAN on one linear photo ``(1, 3, H, W)``.

    With ``out_dir``: a preview PNG every ``config.preview_every`` iterations, a checkpoint (full
    state) and the training curves every ``config.checkpoint_every`` and on SIGINT/SIGTERM, and at the
    end ``model.safetensors`` + ``model.json``, the curves, a preview and a last checkpoint.
    ``resume=True`` continues from ``out_dir``'s checkpoint (made with the same photo and result
    options; ``iterations`` may grow) to the same result as an uninterrupted run.

    ``callback(iteration, trainer)`` runs after each iteration; a true return stops the run as a
    signal would. A stopped run returns ``status="interrupted"``.

    ``settings`` replaces the config's renderer (see :class:`Trainer`); checkpoints and saved models
    record only the config, so such a run keeps no output folder.
    """
    if settings is not None and out_dir is not None:
        raise ValueError("a run with its own render settings cannot be saved (its model would record the config's)")
    start = time.perf_counter()
    dev = resolve_device(device)
    trainer = Trainer(photo_linear, config, dev, settings)
    state = trainer.state
    out = Path(out_dir) if out_dir is not None else None
    photo_hash = photo_fingerprint(photo_linear)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    if resume:
        if out is None:
            raise UserError("resuming needs the output folder that holds the checkpoint")
        ckpt = load_checkpoint(out / CHECKPOINT_NAME)
        if ckpt["photo_sha256"] != photo_hash:
            raise UserError(f"the checkpoint in {out} was trained on another photo; resume with that photo "
                            f"or start again without resume")
        saved = TrainConfig.from_dict(ckpt["config"])
        if saved.result_dict() != config.result_dict():
            diff = sorted(k for k, v in config.result_dict().items() if saved.result_dict()[k] != v)
            raise UserError(f"the checkpoint in {out} was made with other training options ({', '.join(diff)}); "
                            f"resume with the same preset and options, or start again without resume")
        state.load_state_dict(ckpt)

    names = loss_names(config)
    pending: list[torch.Tensor] = []

    def flush() -> None:
        if pending:
            for row in torch.stack(pending).cpu().tolist():
                for k, v in zip(names, row):
                    state.history[k].append(v)
            pending.clear()

    def save_all() -> None:
        flush()
        if out is not None:
            save_checkpoint(out / CHECKPOINT_NAME, state, config.to_dict(), photo_hash)
            plot_history(out / CURVES_NAME, state.history)

    def every(n: int) -> bool:
        return n > 0 and state.iteration % n == 0

    stop = _StopRequest()
    status = "completed"
    trainer.generator.train()
    first = state.iteration
    timer = time.perf_counter()
    last_save = timer
    with _stop_signals(stop), progress_bar("training", enabled=progress, fields=("losses",)) as bar:
        task = bar.add_task("", total=config.iterations, completed=state.iteration, losses="")
        while state.iteration < config.iterations:
            pending.append(trainer.iteration())
            if state.iteration - first == 1:
                timer = time.perf_counter()  # the first iteration warms up; time the next ones
            elif state.iteration - first == 1 + PROJECT_AFTER and progress:
                per_it = (time.perf_counter() - timer) / PROJECT_AFTER
                left = config.iterations - state.iteration
                bar.console.print(f"projected: {per_it:.2f} s per iteration on {dev.type}, the remaining "
                                  f"{left:,} iterations in about {_duration(per_it * left)}; Ctrl-C keeps a "
                                  "checkpoint that --resume continues")
            if every(config.log_every):
                flush()
                bar.update(task, losses="  ".join(f"{k} {state.history[k][-1]:.3f}" for k in names))
            bar.update(task, completed=state.iteration)
            if out is not None and every(config.preview_every):
                write_png(out / PREVIEW_NAME, trainer.preview())
            if out is not None and (every(config.checkpoint_every) or time.perf_counter() - last_save > CHECKPOINT_S):
                save_all()
                last_save = time.perf_counter()
            stopped_by_callback = callback is not None and bool(callback(state.iteration, trainer))
            if stopped_by_callback or stop.signum is not None:
                status = "interrupted"
                break
        save_all()
    if out is not None and status == "completed":
        write_png(out / PREVIEW_NAME, trainer.preview())
        save_generator(trainer.generator, out, config)
    trainer.generator.eval()
    return TrainResult(trainer.generator, trainer.discriminator, state.history, config, status,
                       state.iteration, time.perf_counter() - start, out, base=trainer.photo_base)
