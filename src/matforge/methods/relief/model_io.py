"""Weights of the relief prior: one safetensors file with the network and its config."""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path

import torch

from matforge.io.weights import read_weights, state_tensors, write_weights
from matforge.methods.relief.config import ReliefConfig
from matforge.methods.relief.networks import ReliefNet

#: The prior matforge ships (trained by ``matforge train-relief``).
SHIPPED_MODEL = Path(__file__).parent / "weights" / "relief.safetensors"
#: Names another prior (a ``train-relief`` run's ``relief.safetensors``) for every run of the process that
#: does not name one: benchmarks and ``matforge bench`` compare a trained prior with the shipped one this way.
MODEL_ENV = "MATFORGE_RELIEF_MODEL"
FORMAT = "matforge-relief-1"


def save_model(net: ReliefNet, cfg: ReliefConfig, path: str | os.PathLike, extra: dict | None = None) -> Path:
    """Write ``net`` and ``cfg`` to ``path`` atomically (replacing a file there)."""
    meta = {"format": FORMAT, "config": json.dumps(cfg.to_dict()), "extra": json.dumps(extra or {})}
    return write_weights(path, state_tensors(net), meta)


def load_model(path: str | os.PathLike | None = None) -> ReliefNet:
    """The network in ``path`` (default: ``$MATFORGE_RELIEF_MODEL``, else the shipped prior), in eval mode."""
    return _load(str(Path(path or os.environ.get(MODEL_ENV) or SHIPPED_MODEL).resolve()))


@lru_cache(maxsize=4)
def _load(path: str) -> ReliefNet:
    tensors, meta = read_weights(path, what="relief model", fmt=FORMAT,
                                 hint="train one with `matforge train-relief` or reinstall matforge")
    cfg = ReliefConfig.from_dict(json.loads(meta["config"]))
    net = ReliefNet(cfg.widths)
    net.load_state_dict(tensors)
    net.eval()
    for p in net.parameters():
        p.requires_grad_(False)
    return net


def parameter_count(net: torch.nn.Module) -> int:
    return sum(p.numel() for p in net.parameters())
