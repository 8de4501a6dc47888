"""Weights of the relief prior: one safetensors file with the network and its config."""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from matforge.errors import UserError
from matforge.io.atomic import atomic_path
from matforge.methods.relief.config import ReliefConfig
from matforge.methods.relief.networks import ReliefNet

#: The prior matforge ships (trained by ``matforge train-relief``).
SHIPPED_MODEL = Path(__file__).parent / "weights" / "relief.safetensors"
FORMAT = "matforge-relief-1"


def save_model(net: ReliefNet, cfg: ReliefConfig, path: str | os.PathLike, extra: dict | None = None) -> Path:
    """Write ``net`` and ``cfg`` to ``path`` atomically (replacing a file there)."""
    tensors = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    meta = {"format": FORMAT, "config": json.dumps(cfg.to_dict()), "extra": json.dumps(extra or {})}
    with atomic_path(path, overwrite=True) as tmp:
        save_file(tensors, str(tmp), metadata=meta)
    return Path(path)


def load_model(path: str | os.PathLike | None = None) -> ReliefNet:
    """The network in ``path`` (the shipped prior by default), in eval mode."""
    return _load(str(Path(path or SHIPPED_MODEL).resolve()))


@lru_cache(maxsize=4)
def _load(path: str) -> ReliefNet:
    if not Path(path).is_file():
        raise UserError(f"no relief model at {path}; train one with `matforge train-relief` or reinstall matforge")
    try:
        from safetensors import safe_open

        with safe_open(path, "pt") as f:
            meta = f.metadata() or {}
        tensors = load_file(path)
    except (SafetensorError, OSError) as e:
        raise UserError(f"{path} is not a readable relief model ({e}); train it again") from None
    if meta.get("format") != FORMAT:
        raise UserError(f"{path} is not a matforge relief model (format {meta.get('format')!r})")
    cfg = ReliefConfig.from_dict(json.loads(meta["config"]))
    net = ReliefNet(cfg.widths)
    net.load_state_dict(tensors)
    net.eval()
    for p in net.parameters():
        p.requires_grad_(False)
    return net


def parameter_count(net: torch.nn.Module) -> int:
    return sum(p.numel() for p in net.parameters())
