"""Checkpoints of a per-photo GAN training run: the full state, so that a resumed run is the same run.

A checkpoint holds every model's weights, every Adam state, the RNG states (torch's global CPU and
CUDA generators and the tile sampler's own generator), the iteration reached, the loss history, the
training config and a fingerprint of the photo. It is one ``torch.save`` file written atomically
(a temporary file moved into place), so an interruption while saving leaves the previous checkpoint.
Resuming from it on the same device continues to bit-identical weights on the CPU.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import torch
import torch.nn as nn

from matforge._version import __version__
from matforge.errors import UserError
from matforge.io.atomic import atomic_path

FORMAT = "matforge.egsr2020.checkpoint/1"
CHECKPOINT_NAME = "checkpoint.pt"


def photo_fingerprint(photo: torch.Tensor) -> str:
    """SHA-256 of a photo tensor's shape and float32 values (to refuse resuming on another photo)."""
    t = photo.detach().to("cpu", torch.float32).contiguous()
    h = hashlib.sha256(repr(tuple(t.shape)).encode())
    h.update(t.numpy().tobytes())
    return h.hexdigest()


@dataclass
class TrainingState:
    """Everything a training run changes: models, optimisers, the tile sampler, progress and history."""

    generator: nn.Module
    discriminator: nn.Module
    optimizers: dict[str, torch.optim.Optimizer]
    tile_rng: torch.Generator
    iteration: int = 0
    history: dict[str, list[float]] = field(default_factory=dict)

    def state_dict(self) -> dict:
        rng = {"torch": torch.get_rng_state(), "tiles": self.tile_rng.get_state()}
        if torch.cuda.is_available() and torch.cuda.is_initialized():
            rng["cuda"] = torch.cuda.get_rng_state_all()
        return {
            "generator": self.generator.state_dict(),
            "discriminator": self.discriminator.state_dict(),
            "optimizers": {name: opt.state_dict() for name, opt in self.optimizers.items()},
            "rng": rng,
            "iteration": self.iteration,
            "history": {k: list(v) for k, v in self.history.items()},
        }

    def load_state_dict(self, d: dict) -> None:
        self.generator.load_state_dict(d["generator"])
        self.discriminator.load_state_dict(d["discriminator"])
        if set(d["optimizers"]) != set(self.optimizers):
            raise UserError(f"the checkpoint has optimisers {sorted(d['optimizers'])}, this run "
                            f"{sorted(self.optimizers)}; resume with the config it was made with")
        for name, opt in self.optimizers.items():
            opt.load_state_dict(d["optimizers"][name])
        torch.set_rng_state(d["rng"]["torch"])
        self.tile_rng.set_state(d["rng"]["tiles"])
        if "cuda" in d["rng"] and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(d["rng"]["cuda"])
        self.iteration = int(d["iteration"])
        self.history = {k: list(v) for k, v in d["history"].items()}


def save_checkpoint(path: str | Path, state: TrainingState, config_dict: dict, photo_hash: str) -> Path:
    """Write ``state`` with its config and photo fingerprint to ``path`` atomically."""
    payload = {"format": FORMAT, "matforge_version": __version__, "config": config_dict,
               "photo_sha256": photo_hash, **state.state_dict()}
    with atomic_path(path, overwrite=True) as tmp:
        torch.save(payload, tmp)
    return Path(path)


def load_checkpoint(path: str | Path) -> dict:
    """Read a checkpoint written by :func:`save_checkpoint` (tensors on the CPU)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"no checkpoint at {path}; start the training without resume")
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # a truncated or foreign file: say so in one line
        raise UserError(f"{path} is not a readable checkpoint ({type(e).__name__}); delete it and start again") from e
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise UserError(f"{path} is not a matforge per-photo GAN checkpoint")
    return d
