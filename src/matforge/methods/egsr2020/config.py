"""Training configuration of the per-photo GAN (Zhao et al., EGSR 2020).

One small dataclass holds every option of a run (nanoGPT style). :data:`PRESETS` names two of them:

- ``paper``: exactly as published (Sec. 3.3 and the authors' code, see ``shared/spec/egsr2020.md``):
  256x256 candidate tiles whose 128x128 centre the generator sees, 20,000 iterations of 5 steps on
  De_{n,α}, 1 on De_{ρd,ρs} and 1 on the discriminator, Adam(lr 2e-5, β = (0, 0.9)), λ = 0.1,
  L_adv + L_d, seed 24, photos linearised with x^2.2, the code's renderer.
- ``fast``: for a CPU, chosen by measurement with ``benchmarks/bench_fast_preset.py`` (numbers in
  ``benchmarks/README.md``): a narrower network, smaller tiles, fewer iterations, a higher learning rate.

A run writes ``to_dict()`` next to its results; ``from_dict()`` rebuilds the config.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from matforge.errors import UserError
from matforge.methods.egsr2020.networks import NetworkConfig
from matforge.render.flash import PRESETS as RENDER_PRESETS
from matforge.render.flash import RenderSettings

#: L_adv + L_d (eq. 8, the paper's), L_adv + L_render (eq. 11) and L_adv alone (Sec. 4.3).
LOSS_VARIANTS = ("adv+diffuse", "adv+render", "adv")

#: Renderer presets a flash photo can be trained with (:data:`matforge.render.flash.PRESETS`).
FLASH_RENDERERS = ("paper", "physical")

AUTOCAST_DTYPES = (None, "bf16")

PHOTO_CURVES = ("gamma2.2", "srgb", "linear")

#: Options that change the numbers a run computes. A checkpoint can only be resumed with a config
#: that agrees on all of them; the others (length, logging, speed knobs) may change between sessions.
RESULT_FIELDS = ("network", "tile", "crops", "steps_nr", "steps_ds", "steps_d", "lr", "betas", "lambda_adv", "loss",
                 "seed", "renderer", "fov_deg", "guess_kernel", "guess_sigma", "guide", "lambda_guide",
                 "lambda_render", "align", "clip_level")

#: Targets of the L1 guide terms: the paper's guessed diffuse map X* (eq. 7), or the maps of the
#: heuristic method (its colour-matched diffuse for L_d, and its specular, roughness and normal for
#: the ``lambda_guide`` term).
GUIDES = ("guessed", "heuristic")

#: What the L1 terms compare the 2x output with: the candidate tile at the photo's scale (the paper's
#: adversarial expansion); the generator input's own region enlarged 2x (so the output follows the
#: photo's layout at twice its resolution); or that region at the photo's own size, the 2x maps and
#: their render averaged over 2x2 blocks (the photo as the area average of a twice finer surface).
ALIGNS = ("tile", "upsample", "area")

#: Which steps share a candidate tile: none (every optimiser step draws its own and the discriminator's
#: step renders a fresh fake for its own, as the authors' code runs), or all steps of an iteration.
CROPS = ("per_step", "per_iteration")


@dataclass(frozen=True)
class TrainConfig:
    """Every option of a training run; the defaults are the paper's (:data:`PAPER`).

    Attributes:
        network: generator/discriminator architecture (width, two-stream, trained encoder, pixel-aligned).
        tile: side of the candidate tile x, the discriminator's input (paper: 256). The generator sees
            its centre of side ``tile // 2`` and outputs ``tile`` (2x); with ``network.pixel_aligned``
            the generator sees the whole candidate tile and outputs the same size.
        iterations: training iterations (paper: 20,000).
        crops: ``"per_step"`` (each of an iteration's optimiser steps on its own random candidate tile, the
            discriminator's on its own with a fake rendered for it: the authors' code) or
            ``"per_iteration"`` (one tile for all steps of an iteration), see :data:`CROPS`.
        steps_nr, steps_ds, steps_d: Adam steps per iteration on De_{n,α}, De_{ρd,ρs} and the
            discriminator (paper: 5, 1, 1). A one-stream generator takes ``steps_nr + steps_ds`` steps
            on its single decoder.
        lr, betas: Adam learning rate and betas of all optimisers (paper: 2e-5, (0, 0.9)).
        lambda_adv: λ of eq. 8 (paper: 0.1).
        loss: ``"adv+diffuse"`` (eq. 8), ``"adv+render"`` (L_adv + eq. 11) or ``"adv"``.
        seed: seeds the weight initialisation and the tile sampler (paper: 24).
        photo_curve: how the photo was linearised (paper: ``"gamma2.2"``, x^2.2); recorded with the
            model, applied by the caller.
        renderer: a flash renderer preset of :mod:`matforge.render.flash` (paper: ``"paper"``).
        fov_deg: the camera's horizontal field of view (paper: 66°).
        guess_kernel, guess_sigma: the Gaussian of the guessed diffuse map (paper: 101, 101).
        guide: target of L_d (eq. 10): ``"guessed"`` (X*, the paper's) or ``"heuristic"`` (the heuristic
            method's diffuse, which keeps the photo's colour and brightness).
        lambda_guide: weight of an L1 term pulling specular, roughness and normal toward the heuristic
            method's maps (needs ``guide="heuristic"``; paper: 0).
        lambda_render: weight of L_render (eq. 11) added to the loss variant (paper: 0).
        align: targets of the L1 terms (L_d, L_render, the guide): ``"tile"`` (the candidate tile, paper)
            or ``"upsample"`` (the generator input's region enlarged 2x, bilinear; the render then uses
            that region's surface points at twice the density) or ``"area"`` (that region at 1x, the 2x
            maps and render averaged over 2x2 blocks, see :data:`ALIGNS`).
        clip_level: photo pixels whose brightest channel reaches this were clipped by the camera and
            only bound L_render from below (:func:`~matforge.methods.egsr2020.losses.render_loss`);
            ``None`` (paper) compares them like the others.
        min_photo_std: photos whose linear values vary less than this (spatial standard deviation of
            the most varied channel) are refused as too uniform to train on.
        autocast: ``None`` (float32) or ``"bf16"`` (networks in bfloat16; maps and renderer stay float32).
        channels_last: NHWC memory format for the networks.
        compile: wrap the decoders and discriminator in :func:`torch.compile`.
        log_every: iterations between copies of the losses to the history (one device sync each).
        preview_every, checkpoint_every: iterations between preview PNGs / checkpoints (0 = never).
    """

    network: NetworkConfig = field(default_factory=NetworkConfig)
    tile: int = 256
    crops: str = "per_step"
    iterations: int = 20000
    steps_nr: int = 5
    steps_ds: int = 1
    steps_d: int = 1
    lr: float = 2e-5
    betas: tuple[float, float] = (0.0, 0.9)
    lambda_adv: float = 0.1
    loss: str = "adv+diffuse"
    seed: int = 24
    photo_curve: str = "gamma2.2"
    renderer: str = "paper"
    fov_deg: float = 66.0
    guess_kernel: int = 101
    guess_sigma: float = 101.0
    guide: str = "guessed"
    lambda_guide: float = 0.0
    lambda_render: float = 0.0
    align: str = "tile"
    clip_level: float | None = None
    min_photo_std: float = 1e-3
    autocast: str | None = None
    channels_last: bool = False
    compile: bool = False
    log_every: int = 10
    preview_every: int = 1000
    checkpoint_every: int = 1000

    def __post_init__(self) -> None:
        multiple = 4 if self.network.pixel_aligned else 8  # the generator input must be a multiple of 4
        if self.tile < 16 or self.tile % multiple:
            raise UserError(f"tile must be a multiple of {multiple} and at least 16, got {self.tile}")
        for name in ("iterations", "steps_nr", "steps_ds", "steps_d"):
            if getattr(self, name) < 0:
                raise UserError(f"{name} must be non-negative, got {getattr(self, name)}")
        if not self.lr > 0:
            raise UserError(f"lr must be positive, got {self.lr}")
        if self.loss not in LOSS_VARIANTS:
            raise UserError(f"loss must be one of {', '.join(LOSS_VARIANTS)}, got {self.loss!r}")
        if self.renderer not in FLASH_RENDERERS:
            raise UserError(f"renderer must be one of {', '.join(FLASH_RENDERERS)}, got {self.renderer!r}")
        if self.photo_curve not in PHOTO_CURVES:
            raise UserError(f"photo_curve must be one of {', '.join(PHOTO_CURVES)}, got {self.photo_curve!r}")
        if self.guide not in GUIDES:
            raise UserError(f"guide must be one of {', '.join(GUIDES)}, got {self.guide!r}")
        if self.lambda_guide and self.guide != "heuristic":
            raise UserError("lambda_guide needs guide='heuristic' (the guessed diffuse map has no other maps)")
        if self.crops not in CROPS:
            raise UserError(f"crops must be one of {', '.join(CROPS)}, got {self.crops!r}")
        if self.align not in ALIGNS:
            raise UserError(f"align must be one of {', '.join(ALIGNS)}, got {self.align!r}")
        if self.network.base != "none" and self.align == "tile":
            raise UserError("a generator with a base follows the photo's layout at 2x; use align='upsample' or 'area'")
        if self.lambda_guide < 0 or self.lambda_render < 0:
            raise UserError("lambda_guide and lambda_render must be non-negative")
        if self.clip_level is not None and not 0.0 < self.clip_level <= 1.0:
            raise UserError(f"clip_level must be in (0, 1] or None, got {self.clip_level}")
        if self.autocast not in AUTOCAST_DTYPES:
            raise UserError(f"autocast must be None or 'bf16', got {self.autocast!r}")

    @property
    def input_size(self) -> int:
        """Side of the generator's input x_c (the centre of the candidate tile)."""
        return self.tile if self.network.pixel_aligned else self.tile // 2

    @property
    def min_photo_side(self) -> int:
        """Smallest photo side: the paper wants the photo at least 4x the generator tile, 2x the candidate."""
        return 2 * self.tile

    def render_settings(self) -> RenderSettings:
        return RENDER_PRESETS[self.renderer].replace(fov_deg=self.fov_deg)

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["betas"] = list(self.betas)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise UserError(f"unknown training options {sorted(unknown)}; this config was written by another version")
        d = dict(d)
        if "network" in d:
            d["network"] = NetworkConfig(**d["network"])
        if "betas" in d:
            d["betas"] = tuple(d["betas"])
        return cls(**d)

    def result_dict(self) -> dict:
        """The options of :data:`RESULT_FIELDS` (what a resumed run must share)."""
        d = self.to_dict()
        return {k: d[k] for k in RESULT_FIELDS}


#: Exactly as published.
PAPER = TrainConfig()

#: For CPUs, chosen by measurement (``benchmarks/results/notes/egsr_gan.md``, "Choosing the fast preset" and
#: "The fast preset's settings"): 1/8 of the width, 128² tiles, lr 2e-4, the paper's 5:1:1 schedule and
#: renderer, plus matforge's additions (none of them in the paper): the decoders output corrections of the
#: heuristic method's maps (``network.base``, :mod:`~matforge.methods.egsr2020.residual`), so training
#: starts from a complete estimate; that base commits to half the heuristic's relief (whether dark is deep,
#: and how deep, is not in one photo, and a wrong relief costs novel lights more than a shallow one); the
#: heuristic's maps as L1 guides (weight 3: lighter guides let the adversarial and render terms bend a
#: metal's normals); L_render (eq. 11) with clipped photo pixels only bounding the render from below; all
#: compared at the photo's own pixels (``align="area"``); the exact sRGB curve; 200 iterations (the
#: held-out error is lowest there and rises later); one tile per iteration, as the measurements were made.
FAST = TrainConfig(network=NetworkConfig(width=0.125, base="heuristic", base_relief=0.5), tile=128,
                   crops="per_iteration", iterations=200,
                   lr=2e-4, lambda_adv=0.02, guide="heuristic", lambda_guide=3.0, lambda_render=1.0, align="area",
                   clip_level=0.98, photo_curve="srgb", preview_every=100, checkpoint_every=100)

PRESETS: dict[str, TrainConfig] = {"paper": PAPER, "fast": FAST}


def preset(name: str, **overrides) -> TrainConfig:
    """A named preset with some options replaced (e.g. ``preset("fast", iterations=500)``)."""
    if name not in PRESETS:
        raise UserError(f"unknown preset {name!r}; use one of {', '.join(PRESETS)}")
    return PRESETS[name].replace(**overrides)
