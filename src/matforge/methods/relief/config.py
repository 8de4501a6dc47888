"""Options of the learned relief prior (:mod:`matforge.methods.relief`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from matforge.errors import UserError


@dataclass(frozen=True)
class ReliefConfig:
    """Network and training options.

    Attributes:
        widths: channels of the U-Net's levels (each level halves the resolution).
        materials: procedural materials rendered for training (seeds from ``seed``).
        size: side of the training photos.
        crop: side of the random training crops (the light-direction channels are cropped with the
            photo, so a crop keeps its place under the flash).
        batch, steps, lr: Adam on the mean of 1 - cos(angle) and the L1 of the normals' slopes.
        fov_deg: range of the cameras' horizontal field of view of the training photos.
        noise_std: range of the photos' sensor noise (linear units).
        generic_share: share of the materials that are random reliefs under unrelated or randomly
            related albedo (:func:`~.data.generic_material`) rather than a family's.
        flat_share: share of the training photos (procedural and texture-set alike) whose material is
            rendered with a flat normal map and taught as flat: a photo of an albedo pattern without relief
            (printed paper, polished stone, varnished wood) shows no shading of its own, and a prior that
            has seen only reliefs reads its bright and dark places as slopes toward and away from the flash.
        seed: seeds materials, photos and crops; materials use seeds from ``seed`` on, which the
            evaluation suites (seeds 0-23) never reach.
        checkpoint_every: steps between resumable checkpoints.
    """

    widths: tuple[int, ...] = (16, 32, 48, 64)
    materials: int = 1200
    size: int = 192
    crop: int = 128
    batch: int = 8
    steps: int = 2000
    lr: float = 2e-3
    fov_deg: tuple[float, float] = (50.0, 75.0)
    noise_std: tuple[float, float] = (0.003, 0.02)
    generic_share: float = 0.0
    flat_share: float = 0.0
    seed: int = 1_000_000
    checkpoint_every: int = 250

    def __post_init__(self) -> None:
        if not self.widths or min(self.widths) < 1:
            raise UserError(f"widths must be positive channel counts, got {self.widths}")
        if self.crop > self.size or self.crop % 2 ** (len(self.widths) - 1):
            raise UserError(f"crop must be at most size and a multiple of {2 ** (len(self.widths) - 1)}, "
                            f"got crop {self.crop}, size {self.size}")
        if not 0.0 <= self.flat_share < 1.0:
            raise UserError(f"flat_share must be in [0, 1), got {self.flat_share}")
        if min(self.materials, self.batch, self.steps, self.checkpoint_every) < 1 or not self.lr > 0:
            raise UserError("materials, batch, steps, checkpoint_every and lr must be positive")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ReliefConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in known})


#: The shipped prior's options.
SHIP = ReliefConfig()
