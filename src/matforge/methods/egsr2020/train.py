"""Training the per-photo GAN (Zhao et al., EGSR 2020, Sec. 3.3), as the authors' code does it.

A step's candidate tile x (256² in the paper) is a random crop of the linear photo, with the same crop
of the per-pixel surface points (so the render sees that tile's own view directions) and of the guessed
diffuse map X* (eq. 7, computed once on the whole photo). As in the authors' code (every run of their
graph evaluates its random-crop op anew), each of an iteration's seven optimiser steps draws its own
tile, and the discriminator's step renders a fresh fake for its own tile (``crops="per_step"``, the
paper preset). ``crops="per_iteration"`` draws one tile per iteration for all its steps (the fast preset,
whose measurements were made so). The generator sees the
centre x_c (128²) and returns 256² maps; ``(t + 1) / 2`` takes them to [0, 1], the normal comes from
the height (forward differences, x32) and the paper's renderer turns them into the fake image y.

The 5:1:1 schedule of one iteration, each step computing only what it needs (with one tile per
iteration; with a tile per step, the encoder and the other decoder run again for each new tile):

1. En(x_c) once, without gradients (the encoder is random and frozen).
2. De_{ρd,ρs}(features) once without gradients, then 5 Adam steps on De_{n,α}, each a fresh
   De_{n,α} forward, render, D forward and backward to the decoder (D's weights get no gradient).
3. De_{n,α}(features) once without gradients (its weights changed), then 1 Adam step on De_{ρd,ρs}
   with λ·L_adv + L_d (only this decoder receives the L1 gradient: it outputs ρd).
4. 1 Adam step on D: BCE(D(x), 1) + BCE(D(y), 0), with y the last step's render, detached (it is one
   De_{ρd,ρs} update older than a recomputation would give, which saves a decoder forward).

Variants (Sec. 4.3) are configs, not forks:

- trained encoder: the features are recomputed with gradients in every generator step, the other
  decoder is rerun (without gradients) on them, and a fourth Adam on the encoder steps with every
  generator step (its gradient is the one through the stepped decoder);
- one-stream: a single 6-channel decoder takes all ``steps_nr + steps_ds`` generator steps with the
  full loss, under one Adam;
- ``loss``: L_adv + L_d, L_adv + L_render (the render's gradient reaches whichever decoder is
  stepped), or L_adv alone;
- pixel-aligned (Sec. 4.2): the generator sees the whole candidate tile and returns maps of its size.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from matforge.devices import resolve_device
from matforge.errors import UserError
from matforge.io.atomic import atomic_path
from matforge.materials.maps import PAPER_HEIGHT_SCALE, MaterialMaps, encode_normal, encode_photo, unchecked_maps
from matforge.methods.egsr2020.checkpoint import (CHECKPOINT_NAME, TrainingState, load_checkpoint,
                                                  photo_fingerprint, save_checkpoint)
from matforge.methods.egsr2020.config import TrainConfig
from matforge.imaging import guessed_diffuse
from matforge.methods.egsr2020.losses import discriminator_loss, generator_loss, guide_loss, render_loss
from matforge.methods.egsr2020.model_io import save_generator
from matforge.methods.egsr2020.networks import Generator, PatchDiscriminator, init_weights
from matforge.methods.egsr2020.residual import combine, enlarge as enlarge_base, heuristic_base
from matforge.render.flash import RenderSettings, shade, surface_points
from matforge.progress import progress_bar

PREVIEW_NAME = "preview.png"
CURVES_NAME = "training_curves.png"

#: Iterations timed (after a warm-up one) for the projected training time printed at the start.
PROJECT_AFTER = 3

#: A checkpoint at least this often (seconds), whatever ``checkpoint_every`` says: on a CPU the paper
#: preset's 1,000 iterations take hours, and a killed run should lose minutes, not hours.
CHECKPOINT_S = 600.0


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


def centre_crop(x: torch.Tensor, size: int) -> torch.Tensor:
    """The ``size`` x ``size`` centre of ``(B, C, H, W)``."""
    top, left = (x.shape[-2] - size) // 2, (x.shape[-1] - size) // 2
    return x[..., top : top + size, left : left + size]


@dataclass
class Tile:
    """One candidate tile and what a step needs of it.

    ``x``: the candidate tile (what the discriminator compares with); ``x_c``: the generator's input;
    ``features``: the frozen encoder's features of ``x_c`` (None when the encoder trains); ``target``: what
    the L1 terms compare with (:data:`~matforge.methods.egsr2020.config.ALIGNS`); ``points``, ``guess``:
    the render's surface points and the guides under the output; ``base``: the 2x base (or None).
    """

    x: torch.Tensor
    x_c: torch.Tensor
    features: torch.Tensor | None
    target: torch.Tensor
    points: torch.Tensor
    guess: torch.Tensor
    base: torch.Tensor | None


def loss_names(config: TrainConfig) -> list[str]:
    """Keys of the history: the D loss, the generator loss after each group of steps, and its terms."""
    groups = ["loss_g_nr", "loss_g_ds"] if config.network.two_stream else ["loss_g"]
    terms = {"adv+diffuse": ["adv", "l_d"], "adv+render": ["adv", "l_render"], "adv": ["adv"]}[config.loss]
    return ["loss_d", *groups, *terms]


class Trainer:
    """The models, optimisers and data of one run; :meth:`iteration` is one 5:1:1 iteration.

    Args:
        photo: the linear photo ``(1, 3, H, W)``.
        config: the training options.
        device: where to train.
    """

    def __init__(self, photo: torch.Tensor, config: TrainConfig, device: torch.device):
        check_photo(photo, config)
        self.config = config
        self.device = device
        self.settings: RenderSettings = config.render_settings()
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
        # With a base the decoders output corrections of the heuristic's maps enlarged 2x (residual.py).
        #: The base at the photo's size (what synthesis after training takes), and enlarged 2x.
        self.photo_base = (heuristic_base(self.photo, self.settings, heur, config.network.base_relief).cpu()
                           if config.network.base == "heuristic" else None)
        self.base = enlarge_base(self.photo_base).to(device) if self.photo_base is not None else None
        self.corner = (0, 0)
        self.points2x: torch.Tensor | None = None

        compile_ = torch.compile if config.compile else (lambda m: m)
        if config.network.two_stream:
            self.decoders = {"nr": compile_(generator.decoder_nr), "ds": compile_(generator.decoder_ds)}
        else:
            self.decoders = {"g": compile_(generator.decoder)}
        self.disc = compile_(discriminator)

    # ---------------------------------------------------------------------------------------------
    @property
    def generator(self) -> Generator:
        return self.state.generator

    @property
    def discriminator(self) -> PatchDiscriminator:
        return self.state.discriminator

    def _amp(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.autocast)

    def sample_tile(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One random candidate tile: crops of the photo, the surface points and the guessed diffuse."""
        t = self.config.tile
        h, w = self.photo.shape[-2:]
        top = int(torch.randint(0, h - t + 1, (1,), generator=self.state.tile_rng))
        left = int(torch.randint(0, w - t + 1, (1,), generator=self.state.tile_rng))
        crop = (Ellipsis, slice(top, top + t), slice(left, left + t))
        self.corner = (top, left)
        return self.photo[crop], self.points[crop], self.guess[crop]

    def draw_tile(self) -> "Tile":
        """A new candidate tile with everything a step needs of it (see :class:`Tile`)."""
        cfg = self.config
        x, points, guess = self.sample_tile()
        base = self.base_crop(*self.corner)
        x_c = centre_crop(x, cfg.input_size).contiguous(memory_format=self.memory_format)
        features = None if cfg.network.train_encoder else self._features(x_c)
        target = x
        if cfg.align == "upsample" and not cfg.network.pixel_aligned:
            def enlarge(t: torch.Tensor) -> torch.Tensor:
                return F.interpolate(centre_crop(t, cfg.input_size), scale_factor=2, mode="bilinear")

            points, guess, target = enlarge(points), enlarge(guess), enlarge(x)
        if cfg.align == "area" and not cfg.network.pixel_aligned:
            points = self.points2x_crop(*self.corner)
            guess, target = centre_crop(guess, cfg.input_size), x_c
        return Tile(x, x_c, features, target, points, guess, base)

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
        if self.base is None:
            return None
        return self.base[self._output_window(top, left)]

    def _output_window(self, top: int, left: int) -> tuple:
        """Index of the 2x output of the candidate tile at ``(top, left)`` in a twice-as-large image."""
        offset, side = (self.config.tile - self.config.input_size) // 2, 2 * self.config.input_size
        r, c = 2 * (top + offset), 2 * (left + offset)
        return (Ellipsis, slice(r, r + side), slice(c, c + side))

    def _features(self, x_c: torch.Tensor) -> torch.Tensor:
        with self._amp():
            return self.generator.encode(x_c)

    def _decode(self, name: str, features: torch.Tensor) -> torch.Tensor:
        with self._amp():
            return self.decoders[name](features)

    def _render(self, height_rough: torch.Tensor, diffuse_spec: torch.Tensor, points: torch.Tensor,
                base: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The fake image y and the maps (ρd, ρs, r, n), float32 (the renderer never runs in bfloat16)."""
        if base is None:
            diffuse, specular, roughness, normal = maps_from_outputs(height_rough, diffuse_spec)
        else:
            diffuse, specular, roughness, _, normal = combine(height_rough, diffuse_spec, base)
        return shade(diffuse, specular, roughness, normal, points, self.settings), (diffuse, specular, roughness, normal)

    def _logits(self, image: torch.Tensor) -> torch.Tensor:
        with self._amp():
            return self.disc(image.contiguous(memory_format=self.memory_format)).float()

    def _generator_steps(self, stepped: str, steps: int, next_tile: Callable[[], "Tile"]):
        """``steps`` Adam steps on decoder ``stepped`` ('nr', 'ds' or the one-stream 'g'), each on the tile
        ``next_tile()`` gives (the same one, or a new one per step).

        A tile's ``features`` are the frozen encoder's (None when the encoder is trained: then they are
        recomputed with gradients per step). Returns the last ``(loss, adv, second, fake)``.
        """
        cfg = self.config
        area = cfg.align == "area" and not cfg.network.pixel_aligned
        other = {"nr": "ds", "ds": "nr"}.get(stepped)
        opts = [self.state.optimizers[stepped]]
        if cfg.network.train_encoder:
            opts.append(self.state.optimizers["encoder"])
        fixed, fixed_for = None, None
        last = None
        self.discriminator.requires_grad_(False)
        for _ in range(steps):
            tile = next_tile()
            x_c, features, x, points, guess, base = (tile.x_c, tile.features, tile.target, tile.points, tile.guess,
                                                     tile.base)
            f = self._features(x_c) if features is None else features
            if other is not None and (fixed_for is not tile or features is None):
                with torch.no_grad():
                    fixed, fixed_for = self._decode(other, f.detach()), tile
            out = self._decode(stepped, f)
            if stepped == "g":
                hr, ds = out[:, :2], out[:, 2:]
            else:
                hr, ds = (out, fixed) if stepped == "nr" else (fixed, out)
            fake, (diffuse, specular, roughness, normal) = self._render(hr, ds, points, base)
            seen = fake
            if area:
                # The photo's pixels are 2x2 blocks of the maps' (ALIGNS). The discriminator sees the
                # render at the photo's texel density too, beside the generator's input region: a 2x
                # render judged against 1x photo tiles would compare textures at two scales.
                fake, diffuse, specular, roughness, normal = (F.avg_pool2d(t, 2) for t in
                                                              (fake, diffuse, specular, roughness, normal))
                if self.judge_at_1x:
                    seen = fake
            loss, adv, second = generator_loss(cfg.loss, cfg.lambda_adv, self._logits(seen), diffuse=diffuse,
                                               guessed=guess[:, :3], render=fake, photo=x, clip_level=cfg.clip_level)
            if cfg.lambda_render:
                loss = loss + cfg.lambda_render * render_loss(fake, x, cfg.clip_level)
            if cfg.lambda_guide:
                loss = loss + cfg.lambda_guide * guide_loss(specular, roughness, normal, guess[:, 3:])
            loss.backward()
            for opt in opts:
                opt.step()
                opt.zero_grad(set_to_none=True)  # frees the gradients before the next forward
            last = (loss.detach(), adv.detach(), None if second is None else second.detach(), seen.detach())
        self.discriminator.requires_grad_(True)
        return last

    @property
    def judge_at_1x(self) -> bool:
        """Whether the discriminator sees the render averaged to the photo's pixels beside the generator's
        input region (area alignment), rather than the 2x render beside the candidate tile. Its four
        stride-2 layers need at least 32 px, so smaller inputs keep the 2x comparison."""
        cfg = self.config
        return cfg.align == "area" and not cfg.network.pixel_aligned and cfg.input_size >= 32

    def _fake_now(self, tile: "Tile") -> torch.Tensor:
        """A render of ``tile`` with the current weights (for a discriminator step without a fresh generator step)."""
        with torch.no_grad():
            features = tile.features if tile.features is not None else self._features(tile.x_c)
            with self._amp():
                hr, ds = self.generator.decode(features)
            return self._render(hr.float(), ds.float(), tile.points, tile.base)[0]

    def iteration(self) -> torch.Tensor:
        """One training iteration (5:1:1 steps on their tiles); returns the losses of :func:`loss_names`, detached."""
        cfg = self.config
        per_step = cfg.crops == "per_step"
        shared = None if per_step else self.draw_tile()
        next_tile = self.draw_tile if per_step else (lambda: shared)

        logged: list[torch.Tensor] = []
        last = None
        groups = [("nr", cfg.steps_nr), ("ds", cfg.steps_ds)] if cfg.network.two_stream \
            else [("g", cfg.steps_nr + cfg.steps_ds)]
        nan = torch.full((), math.nan, device=self.device)
        for name, steps in groups:
            result = self._generator_steps(name, steps, next_tile) if steps else None
            logged.append(result[0] if result is not None else nan)
            last = result or last
        loss_d = nan
        for _ in range(cfg.steps_d):
            if per_step or last is None:
                # The discriminator's own tile, and a fake rendered for it with the current weights.
                tile = next_tile()
                fake = self._fake_now(tile)
                if self.judge_at_1x:
                    fake = F.avg_pool2d(fake, 2)
            else:
                tile, fake = shared, last[3]  # the last generator step's render, one update old
            real = tile.x_c if self.judge_at_1x else tile.x  # at the fake's texel density
            logits = self._logits(torch.cat([real, fake], dim=0))
            loss_d = discriminator_loss(logits[:1], logits[1:])
            opt = self.state.optimizers["d"]
            loss_d.backward()
            opt.step()
            opt.zero_grad(set_to_none=True)
        n_terms = len(loss_names(cfg)) - 1 - len(groups)
        terms = [nan] * n_terms if last is None else [t for t in last[1:3] if t is not None]
        self.state.iteration += 1
        return torch.stack([loss_d.detach(), *logged, *terms])

    # ---------------------------------------------------------------------------------------------
    @torch.no_grad()
    def preview(self) -> np.ndarray:
        """An 8-bit BGR mosaic of the photo's centre tile: photo | render | diffuse / normal | roughness | specular."""
        cfg = self.config
        x = centre_crop(self.photo, cfg.tile)
        points = centre_crop(self.points, cfg.tile)
        hr, ds = self.generator.decode(self._features(centre_crop(x, cfg.input_size)))
        base = self.base_crop((self.photo.shape[-2] - cfg.tile) // 2, (self.photo.shape[-1] - cfg.tile) // 2)
        if base is not None:
            # The maps follow the generator input's layout at 2x: show and light that region.
            def enlarge2(t: torch.Tensor) -> torch.Tensor:
                return F.interpolate(centre_crop(t, cfg.input_size), scale_factor=2, mode="bilinear")

            x, points = enlarge2(x), enlarge2(points)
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
          callback: Callable[[int, Trainer], bool | None] | None = None) -> TrainResult:
    """Train the GAN on one linear photo ``(1, 3, H, W)``.

    With ``out_dir``: a preview PNG every ``config.preview_every`` iterations, a checkpoint (full
    state) and the training curves every ``config.checkpoint_every`` and on SIGINT/SIGTERM, and at the
    end ``model.safetensors`` + ``model.json``, the curves, a preview and a last checkpoint.
    ``resume=True`` continues from ``out_dir``'s checkpoint (made with the same photo and result
    options; ``iterations`` may grow) to the same result as an uninterrupted run.

    ``callback(iteration, trainer)`` runs after each iteration; a true return stops the run as a
    signal would. A stopped run returns ``status="interrupted"``.
    """
    start = time.perf_counter()
    dev = resolve_device(device)
    trainer = Trainer(photo_linear, config, dev)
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
