"""Configuration of the flatbed-scanner estimator (flatbed 2025): networks, losses, augmentation, data, training.

One frozen dataclass per concern, gathered in :class:`TrainConfig` (nanoGPT style). :data:`PRESETS`
names three of them:

- ``paper``: the supplementary's Sec. 2 — loss weights λ_∠ = 3, λ_spec = 1, λ_rough = 1,
  λ_transmittance = 0.33, λ_opacity = 0.5, λ_adv = 0.2, λ_style = 0.2 (LPIPS-AlexNet),
  λ_freq = 0.25, λ_cons = 0.3; AdamW with lr 8e-4 (generators) and 4e-3 (discriminators),
  betas (0.9, 0.99), weight decay 3e-6, batch 46, cosine schedule, orthogonal initialisation, mixed
  precision with gradient scaling on CUDA; 256x256 crops, 300-1200 PPI rescales, ±10° rotations,
  the colour jitter, noise, erasing, blur and CutMix probabilities of the text; GroupNorm(16), SiLU,
  linear attention with 4 heads x 32, a MobileViT bottleneck (d = 128, 4 layers, kernel 3),
  dropout 0.2.
- ``small``: the same model and losses at tiny widths, 64 px crops and batch 2, so that both stages
  train on a CPU in about a minute. Its style loss is off (λ_style = 0) so it needs no pretrained
  weights; the ``paper`` preset needs them (``matforge weights fetch``).
- ``ship``: the model shipped with matforge (``matforge scan`` uses it when no ``--model`` is given),
  sized to train both stages on a 2-core CPU in about an hour: widths 16-32-64, 64 px crops, batch 4,
  2000 steps per stage, 768 procedural 128 px materials x 2 random scanners (data seeds below 10^6;
  the scan suites of :mod:`matforge.eval.scans` start at 10^6), the analytic diffuse target O · A (so
  that delighting aims at the albedo itself), a paired delighting loss of weight 10 (the simulated
  scans come in pairs) with the cycle term at 1 and no identity term (a scan looks like a diffuse
  scan, so the identity term holds M_D at the identity), input degradations scaled to 64 px crops
  (blur σ ≤ 1 px at p 0.2, noise σ 0.02, erasing at p 0.1: the paper's σ ≤ 5 px blur and σ 0.1 noise
  leave a 64 px crop with little to delight, and the simulated scanners already blur, sharpen, add noise
  and compress), and the estimator trained on the delighting model's outputs, given the sample's back-lit
  scan half of the time (``backlit_p`` 0.5: one model for scans with and without one). Style loss off,
  as ``small``; dropout off. Its measurements and the reasons for these choices are in
  ``benchmarks/results/notes/flatbed.md``.

What the paper does not state, we decide (``shared/spec/flatbed.md``) and mark "ours" below: the
encoder widths and depth, the number of training steps, the pooled token count of the linear
attention, the MobileViT patch size, the CycleGAN cycle/identity weights (CycleGAN's own 10 and 5),
the CutMix warm-up length.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field

from matforge.errors import UserError

#: The file a training stage writes its inference weights to (packaged by :func:`.infer.package_model`).
WEIGHTS_NAME = "weights.safetensors"

#: The two training stages: the delighting/relighting CycleGAN and the SVBSDF estimator.
STAGES = ("delighting", "estimator")

#: How the simulated diffuse scan is made (see :func:`matforge.methods.flatbed.scanners.diffuse_scan`).
DIFFUSE_MODES = ("hemisphere", "analytic")

#: Extra estimator input channels of a model that takes back-lit scans: the scan (3) and a "given" flag (1).
BACKLIT_CHANNELS = 4

#: The albedo image the estimator stage is fed: the trained delighting model's output on the scan (what
#: inference gives it) or the simulated diffuse scan (exact, but never seen at inference).
ALBEDO_INPUTS = ("delit", "simulated")


@dataclass(frozen=True)
class NetworkConfig:
    """The U-Net generators of supplementary Figs. 1 and 2.

    Attributes:
        widths: channels of the encoder levels; the image is halved (2x2 max pool, as in U-Net) after
            each, so inputs are padded to a multiple of ``2 ** len(widths)`` (ours: 64-128-256-512).
        groups: GroupNorm groups (paper: 16; a layer narrower than that uses gcd(groups, channels)).
        heads, dim_head: linear attention in every encoder block (paper: 4 x 32).
        attn_tokens: keys and values are average-pooled to ``attn_tokens²`` tokens (ours: 8 -> 64),
            Linformer's fixed-length projection made independent of the image size.
        vit_dim, vit_layers, vit_kernel: the MobileViT bottleneck (paper: 128, 4, 3).
        vit_heads: attention heads in the MobileViT transformer (ours: 4).
        vit_patch: MobileViT patch side (ours: 2, MobileViT's own).
        mlp_hidden: width of the pixel-wise MLP at the end of each estimator decoder (ours: 64).
        dropout: dropout rate (paper: 0.2), in the decoder blocks and the pixel-wise MLPs.
    """

    widths: tuple[int, ...] = (64, 128, 256, 512)
    groups: int = 16
    heads: int = 4
    dim_head: int = 32
    attn_tokens: int = 8
    vit_dim: int = 128
    vit_layers: int = 4
    vit_kernel: int = 3
    vit_heads: int = 4
    vit_patch: int = 2
    mlp_hidden: int = 64
    dropout: float = 0.2

    @property
    def multiple(self) -> int:
        """Input sides are padded to a multiple of this."""
        return 2 ** len(self.widths) * self.vit_patch


@dataclass(frozen=True)
class DiscriminatorConfig:
    """The U-Net discriminator of Fig. 3 and the CycleGAN's PatchGANs.

    Attributes:
        widths: channels of the U-Net discriminator's encoder levels (ours: 64-128-256-512).
        cbam_reduction: reduction of the CBAM block at the bottleneck and of the encoder head's MLP
            (CBAM's 16).
        patch_width, patch_layers: first-layer width and number of 4x4 feature convolutions of the
            PatchGAN (pix2pix's 70x70 PatchGAN: 64, 4).
    """

    widths: tuple[int, ...] = (64, 128, 256, 512)
    cbam_reduction: int = 16
    patch_width: int = 64
    patch_layers: int = 4


@dataclass(frozen=True)
class LossWeights:
    """Loss weights (supplementary Sec. 2.2 for the estimator).

    ``cycle``, ``identity`` weigh the CycleGAN's cycle and identity L1 terms (ours: CycleGAN's 10 and
    0.5 x 10). ``paired`` weighs an L1 between M_D(directional scan) and the simulated diffuse scan,
    possible only because simulated scans come in pairs (the paper's real scans do not: 0 in ``paper``).
    ``target_margin`` m pulls the L1 targets of the sigmoid maps into [m, 1 − m] (ours; 0 in ``paper``):
    most materials are opaque, and an L1 against exactly 1 keeps pushing the opacity logit up without
    bound, until the sigmoid saturates and the few hole pixels get no gradient at all
    (``benchmarks/results/notes/flatbed.md``).
    """

    angular: float = 3.0
    specular: float = 1.0
    roughness: float = 1.0
    transmittance: float = 0.33
    opacity: float = 0.5
    adversarial: float = 0.2
    style: float = 0.2
    frequency: float = 0.25
    consistency: float = 0.3
    cycle: float = 10.0
    identity: float = 5.0
    paired: float = 0.0
    target_margin: float = 0.0


@dataclass(frozen=True)
class AugmentConfig:
    """Data augmentation (supplementary Sec. 2.2, "Data Augmentation"); probabilities per sample.

    Attributes:
        crop: side of the random crops (paper: 256).
        ppi_range: the crops are rescaled to a resolution drawn uniformly in this range (paper: 300-1200 PPI),
            relative to the data's native PPI (recorded with the data).
        rotation_deg: rotations drawn in [-r, r] degrees (paper: 10); normals are rotated with the image.
        hue: hue shift drawn in [-hue, hue] turns (0.5 = the whole hue circle, the paper's).
        saturation, value, contrast: factor ranges (paper: [0.84, 1.16], [0.85, 1.15], [0.9, 1.1]).
        noise_p, noise_sigma: Gaussian noise on the input scan (paper: 0.25, 0.10).
        erase_p: random erasing of the input scan (paper: 0.2).
        blur_p, blur_sigma: Gaussian blur of the input scan, σ ~ U(blur_sigma) pixels (paper: 0.5, (0.1, 5)).
        cutmix_p: CutMix probability for the discriminator (paper: 0.5).
        cutmix_warmup: steps over which the CutMix probability ramps up from 0 (ours, as Schonfeld et al.).
    """

    crop: int = 256
    ppi_range: tuple[float, float] = (300.0, 1200.0)
    rotation_deg: float = 10.0
    hue: float = 0.5
    saturation: tuple[float, float] = (0.84, 1.16)
    value: tuple[float, float] = (0.85, 1.15)
    contrast: tuple[float, float] = (0.9, 1.1)
    noise_p: float = 0.25
    noise_sigma: float = 0.10
    erase_p: float = 0.2
    blur_p: float = 0.5
    blur_sigma: tuple[float, float] = (0.1, 5.0)
    cutmix_p: float = 0.5
    cutmix_warmup: int = 2000


@dataclass(frozen=True)
class DataConfig:
    """The simulated data set (generated once to disk by :func:`matforge.methods.flatbed.data.generate_dataset`).

    Attributes:
        materials: number of procedural materials (MatSynth folders come on top).
        size: side of each material in pixels (MatSynth maps are resized to it).
        native_ppi: the resolution the materials stand for (the PPI rescales are relative to it).
        scanners_per_material: simulated scanners each material is scanned with.
        diffuse_mode: ``"hemisphere"`` (uniform light over the hemisphere, sampled) or ``"analytic"`` (O · A).
        hemisphere_samples: (elevations, azimuths) of the stratified cosine-weighted hemisphere samples.
        shard_size: materials per safetensors shard.
        seed: seeds the materials and the scanners.
    """

    materials: int = 2048
    size: int = 512
    native_ppi: float = 600.0
    scanners_per_material: int = 4
    diffuse_mode: str = "hemisphere"
    hemisphere_samples: tuple[int, int] = (4, 8)
    shard_size: int = 64
    seed: int = 0


@dataclass(frozen=True)
class TrainConfig:
    """Every option of a training run; see the module docstring for the presets.

    Attributes:
        stage: ``"delighting"`` or ``"estimator"``.
        batch: the *global* batch (paper: 46); each of N ranks takes batch / N.
        steps: optimiser steps (ours: 100,000; the paper does not say).
        lr_g, lr_d, betas, weight_decay: AdamW (paper: 8e-4, 4e-3, (0.9, 0.99), 3e-6).
        min_lr_ratio: the cosine schedule decays to lr · min_lr_ratio (ours: 0).
        amp: float16 autocast with gradient scaling when training on CUDA (paper: yes); ignored on CPU.
        seed: seeds the weights (the same on every rank), the data order and every augmentation.
        workers: DataLoader worker processes per rank.
        log_every, checkpoint_every: steps between loss records and checkpoints (0 = only at the end).
        albedo_input: the estimator's albedo image, one of :data:`ALBEDO_INPUTS` (ours: ``"delit"``, so
            the estimator trains on what inference feeds it; the supplementary does not say).
        validate_every: steps between validation figures and errors on held-out materials (0 = only at
            checkpoints and the end).
        backlit_p: probability that an estimator training sample comes with its back-lit scan (ours; 0 in
            ``paper``, whose estimator sees the front scan alone). Above 0 the estimator takes
            :data:`BACKLIT_CHANNELS` more input channels, the back-lit scan and a "given" flag (zeros when
            absent), so one model serves scans with and without a back-lit capture. A front scan alone cannot
            tell a hole over a white lid from white material, nor a hole over a black lid from dark texture;
            the back-lit scan can (light passes through holes, not through opaque texture).
        lamp_above: the estimator's samples whose scanner lights the scan line from below (azimuth in
            (180°, 360°)) are turned by 180° with their maps, so that it only ever sees a lamp from above
            (ours). Under one lamp a bump lit from above looks like a dent lit from below; trained on both
            sides, the estimator cannot use the shading's sign and reads relief from the albedo. Such a
            model must be told which side the lamp is on (``matforge scan --lamp above|below``), and its
            test-time averaging keeps to the flips that keep the lamp where it is.
    """

    stage: str = "estimator"
    network: NetworkConfig = field(default_factory=NetworkConfig)
    discriminator: DiscriminatorConfig = field(default_factory=DiscriminatorConfig)
    losses: LossWeights = field(default_factory=LossWeights)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    data: DataConfig = field(default_factory=DataConfig)
    batch: int = 46
    steps: int = 100_000
    lr_g: float = 8e-4
    lr_d: float = 4e-3
    betas: tuple[float, float] = (0.9, 0.99)
    weight_decay: float = 3e-6
    min_lr_ratio: float = 0.0
    amp: bool = True
    seed: int = 0
    workers: int = 4
    log_every: int = 50
    checkpoint_every: int = 1000
    albedo_input: str = "delit"
    validate_every: int = 0
    backlit_p: float = 0.0
    lamp_above: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.backlit_p <= 1.0:
            raise UserError(f"backlit_p must be a probability in [0, 1], got {self.backlit_p}")
        if self.albedo_input not in ALBEDO_INPUTS:
            raise UserError(f"albedo_input must be one of {', '.join(ALBEDO_INPUTS)}, got {self.albedo_input!r}")
        if self.stage not in STAGES:
            raise UserError(f"stage must be one of {', '.join(STAGES)}, got {self.stage!r}")
        if self.batch < 1 or self.steps < 1:
            raise UserError(f"batch and steps must be positive, got batch={self.batch}, steps={self.steps}")
        if self.data.diffuse_mode not in DIFFUSE_MODES:
            raise UserError(f"diffuse_mode must be one of {', '.join(DIFFUSE_MODES)}, got {self.data.diffuse_mode!r}")
        if self.augment.crop % self.network.multiple:
            raise UserError(f"crop {self.augment.crop} must be a multiple of {self.network.multiple} "
                            f"(2^levels x MobileViT patch)")
        if self.augment.crop > self.data.size:
            raise UserError(f"crop {self.augment.crop} is larger than the materials ({self.data.size} px)")

    @property
    def estimator_channels(self) -> int:
        """Input channels of the estimator: scan and albedo image (6), + :data:`BACKLIT_CHANNELS` when it
        takes back-lit scans (``backlit_p`` > 0)."""
        return 6 + (BACKLIT_CHANNELS if self.backlit_p > 0 else 0)

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        """Rebuild a config written by :meth:`to_dict` (lists become tuples again)."""
        return _build(cls, d)


def _build(cls, d: dict):
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in d:
            continue
        value, hint = d[f.name], hints[f.name]
        if dataclasses.is_dataclass(hint):
            value = _build(hint, value)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[f.name] = value
    unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise UserError(f"unknown {cls.__name__} option(s) {', '.join(unknown)}; the file was written by "
                        "another matforge version")
    return cls(**kwargs)


PAPER = TrainConfig()

SMALL = TrainConfig(
    network=NetworkConfig(widths=(16, 32), heads=2, dim_head=8, attn_tokens=4, vit_dim=32, vit_layers=1,
                          vit_heads=2, mlp_hidden=16),
    discriminator=DiscriminatorConfig(widths=(16, 32), cbam_reduction=4, patch_width=16, patch_layers=4),
    losses=LossWeights(style=0.0, paired=1.0),
    augment=AugmentConfig(crop=64, cutmix_warmup=20),
    data=DataConfig(materials=12, size=128, scanners_per_material=2, hemisphere_samples=(2, 4), shard_size=8),
    batch=2,
    steps=80,
    workers=0,
    log_every=10,
    checkpoint_every=0,
)

SHIP = TrainConfig(
    network=NetworkConfig(widths=(16, 32, 64), groups=8, heads=2, dim_head=16, attn_tokens=4, vit_dim=48,
                          vit_layers=2, vit_heads=2, mlp_hidden=16, dropout=0.0),
    discriminator=DiscriminatorConfig(widths=(16, 32, 64), cbam_reduction=4, patch_width=16, patch_layers=4),
    losses=LossWeights(style=0.0, cycle=1.0, identity=0.0, paired=10.0, opacity=5.0, target_margin=0.02),
    augment=AugmentConfig(crop=64, cutmix_warmup=200, blur_p=0.2, blur_sigma=(0.1, 1.0), noise_sigma=0.02,
                          erase_p=0.1),
    data=DataConfig(materials=768, size=128, scanners_per_material=2, diffuse_mode="analytic", shard_size=64),
    batch=4,
    steps=2000,
    min_lr_ratio=0.05,
    workers=0,
    log_every=10,
    checkpoint_every=250,
    backlit_p=0.5,
)

#: ``SHIP`` is the campaign's current CPU preset. The model in ``weights/ship.safetensors`` was trained by
#: an earlier one (800 steps per stage, 384 materials); this preset's runs measured better normals,
#: roughness and procedural renders but a worse albedo on real texture sets from a scan alone, so the
#: earlier model is still the one shipped for scans alone. ``weights/ship_backlit.safetensors`` (for scans
#: with a back-lit scan) is this preset's estimator trained on the earlier model's M_D, with Red Eclipse's
#: texture sets, for 4000 steps; ``weights/ship_lamp.safetensors`` (for scans whose lamp's side is told) is this
#: preset's estimator for scans alone (``backlit_p`` 0) trained with ``lamp_above`` on the same data, 4000 steps
#: (``benchmarks/results/notes/flatbed.md``, session 23).
PRESETS: dict[str, TrainConfig] = {"paper": PAPER, "small": SMALL, "ship": SHIP}


def preset(name: str, stage: str = "estimator", **changes) -> TrainConfig:
    """The named preset for ``stage``, with top-level ``changes`` (e.g. ``steps=10``)."""
    if name not in PRESETS:
        raise UserError(f"unknown preset {name!r}; use one of {', '.join(PRESETS)}")
    return PRESETS[name].replace(stage=stage, **changes)
