"""Saving and loading a trained per-photo generator.

A model is two files side by side: ``model.safetensors`` (the generator's weights) and ``model.json``
(what is needed to use them: the :class:`NetworkConfig`, the renderer settings the maps were trained
with, the photo curve, the output scale, the matforge version and the full training config). The same
JSON is also stored in the safetensors metadata, so the weights file alone is enough to load.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file

from matforge._version import __version__
from matforge.errors import UserError
from matforge.io.atomic import atomic_write_text
from matforge.io.weights import read_metadata, state_tensors, write_weights
from matforge.methods.egsr2020.config import TrainConfig
from matforge.methods.egsr2020.networks import Generator, NetworkConfig
from matforge.render.flash import RenderSettings

FORMAT = "matforge.egsr2020.model/1"
WEIGHTS_NAME = "model.safetensors"
META_NAME = "model.json"


def model_metadata(config: TrainConfig) -> dict:
    """The JSON written beside the weights."""
    return {
        "format": FORMAT,
        "matforge_version": __version__,
        "network": config.network.to_dict(),
        "scale": 1 if config.network.pixel_aligned else 2,
        "renderer": {"preset": config.renderer, "settings": config.render_settings().to_dict()},
        "photo_curve": config.photo_curve,
        "training": config.to_dict(),
    }


def save_generator(generator: Generator, path: str | Path, config: TrainConfig) -> Path:
    """Write ``model.safetensors`` and ``model.json`` (``path`` is the weights file or a folder)."""
    if generator.config != config.network:
        raise ValueError(f"the generator's {generator.config} differs from the config's {config.network}")
    path = Path(path)
    if path.suffix != ".safetensors":
        path = path / WEIGHTS_NAME
    meta = model_metadata(config)
    text = json.dumps(meta, indent=2)
    write_weights(path, state_tensors(generator), {"matforge": json.dumps(meta)})
    atomic_write_text(path.with_name(META_NAME), text + "\n", overwrite=True)
    return path



def load_generator(path: str | Path, device: str | torch.device = "cpu") -> tuple[Generator, dict]:
    """Load a saved generator; ``path`` is ``model.safetensors`` or the folder holding it.

    Returns ``(generator, meta)``: the generator in eval mode with frozen weights, and the JSON
    metadata with ``meta["network"]`` as a :class:`NetworkConfig` and ``meta["settings"]`` as the
    :class:`RenderSettings` the model was trained with.
    """
    path = Path(path)
    if path.is_dir():
        path = path / WEIGHTS_NAME
    if not path.is_file():
        if (path.parent / "manifest.json").is_file() or (path.parent.parent / "manifest.json").is_file():
            raise UserError(f"no trained model at {path}: only `--method gan` captures keep one; capture again "
                            "with --scale or --output-size for larger maps, or with --method gan for a model")
        raise UserError(f"no model at {path}; give a model.safetensors file or the folder of a capture")
    try:
        json_path = path.with_name(META_NAME)
        if json_path.is_file():
            meta = json.loads(json_path.read_text())
        else:
            meta = json.loads(read_metadata(path)["matforge"])
        tensors = load_file(str(path), device="cpu")
    except (SafetensorError, KeyError, json.JSONDecodeError, OSError) as e:
        raise UserError(f"{path} is not a readable matforge model ({type(e).__name__}: {e})") from e
    if meta.get("format") != FORMAT:
        raise UserError(f"{path} is not a per-photo GAN model (format {meta.get('format')!r})")
    network = NetworkConfig(**meta["network"])
    generator = Generator(network)
    try:
        generator.load_state_dict(tensors)
    except RuntimeError as e:
        raise UserError(f"the weights in {path} do not match its model.json ({str(e).splitlines()[0]})") from e
    generator.requires_grad_(False).eval().to(device)
    meta = {**meta, "network": network, "settings": RenderSettings.from_dict(meta["renderer"]["settings"])}
    return generator, meta
