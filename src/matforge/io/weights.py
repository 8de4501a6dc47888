"""Weights files: safetensors with a format tag and JSON-able metadata, written atomically.

Every trained model matforge writes or ships (the per-photo generator of EGSR 2020, the relief prior,
the flatbed 2025 networks) is one safetensors file whose string metadata names its format. This module
owns writing them (on the CPU, contiguous, through :mod:`matforge.io.atomic`) and reading them back with
the same three user errors everywhere: no file, not a safetensors file, another format.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from matforge.errors import UserError
from matforge.io.atomic import atomic_path


def state_tensors(modules: dict[str, torch.nn.Module] | torch.nn.Module) -> dict[str, torch.Tensor]:
    """The modules' parameters and buffers by name: ``<name>.<param>`` for a dict of modules, the bare
    state-dict keys for one module (:func:`write_weights` moves them to the CPU)."""
    if isinstance(modules, torch.nn.Module):
        return dict(modules.state_dict())
    return {f"{name}.{k}": v for name, m in modules.items() for k, v in m.state_dict().items()}


def sub_state(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """The tensors stored under ``<prefix>.`` (by :func:`state_tensors` with a dict), prefix removed."""
    return {k[len(prefix) + 1:]: v for k, v in tensors.items() if k.startswith(prefix + ".")}


def write_weights(path: str | os.PathLike, tensors: dict[str, torch.Tensor], metadata: dict[str, str]) -> Path:
    """Write ``tensors`` with string ``metadata`` to ``path`` atomically, replacing a file there."""
    tensors = {k: v.detach().to("cpu").contiguous() for k, v in tensors.items()}
    with atomic_path(path, overwrite=True) as tmp:
        save_file(tensors, str(tmp), metadata=metadata)
    return Path(path)


def read_metadata(path: str | os.PathLike) -> dict[str, str]:
    """The string metadata of a safetensors file (without reading its tensors)."""
    with safe_open(str(path), framework="pt") as f:
        return dict(f.metadata() or {})


def read_weights(path: str | os.PathLike, *, what: str, hint: str, fmt: str | None = None,
                 fmt_key: str = "format", as_float: bool = False) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """``(tensors, metadata)`` of the weights file ``path``.

    Raises :class:`UserError` (``"... {what} ...; {hint}"``) when there is no file, when it is not a
    readable safetensors file, or when ``fmt`` is given and ``metadata[fmt_key]`` differs from it.
    ``as_float`` loads half-precision tensors as float32.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"no {what} at {path}; {hint}")
    try:
        meta = read_metadata(path)
        tensors = load_file(str(path), device="cpu")
    except (SafetensorError, OSError) as e:
        raise UserError(f"{path} is not a readable {what} ({type(e).__name__}: {e}); {hint}") from None
    if fmt is not None and meta.get(fmt_key) != fmt:
        raise UserError(f"{path} is not a {what} (format {meta.get(fmt_key)!r}, expected {fmt!r}); {hint}")
    if as_float:
        tensors = {k: v.float() if v.is_floating_point() else v for k, v in tensors.items()}
    return tensors, meta
