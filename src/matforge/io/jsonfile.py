"""JSON files: one converter to strict JSON types and one atomic writer, for every record matforge keeps."""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
from pathlib import Path

import numpy as np
import torch

from matforge.io.atomic import atomic_write_text

#: Tensors up to this many elements are written as (nested) lists; larger ones are refused.
_MAX_TENSOR_ELEMENTS = 64


def to_jsonable(value, where: str = "manifest", *, nonfinite: str = "string"):
    """``value`` as plain JSON types: dataclasses, paths, tuples, enums, numpy and small torch values.

    Raises :class:`TypeError` naming the offending key for anything else (a programming error, not
    a user one). Non-finite floats become strings (``nonfinite="string"``) or ``null`` (``"null"``) so
    the file stays strict JSON.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, f"{where}.{k}", nonfinite=nonfinite) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v, f"{where}[{i}]", nonfinite=nonfinite) for i, v in enumerate(value)]
    if isinstance(value, enum.Enum):
        return to_jsonable(value.value, where, nonfinite=nonfinite)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, torch.Tensor):
        if value.numel() > _MAX_TENSOR_ELEMENTS:
            raise TypeError(f"{where} is a tensor of shape {tuple(value.shape)}; store a summary, not the data")
        return to_jsonable(value.detach().cpu().tolist(), where, nonfinite=nonfinite)
    if isinstance(value, np.ndarray):
        return to_jsonable(torch.from_numpy(value), where, nonfinite=nonfinite)
    if isinstance(value, np.generic):
        return to_jsonable(value.item(), where, nonfinite=nonfinite)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value) if nonfinite == "string" else None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"{where} has type {type(value).__name__}, which cannot be written to JSON")




def write_json(path: str | os.PathLike, data, *, indent: int = 2, nonfinite: str = "string",
               overwrite: bool = True) -> Path:
    """Write ``data`` (converted by :func:`to_jsonable`) as strict JSON, atomically."""
    text = json.dumps(to_jsonable(data, Path(path).stem, nonfinite=nonfinite), indent=indent, allow_nan=False)
    return atomic_write_text(path, text + "\n", overwrite)


def read_tagged_json(path: str | os.PathLike, fmt: str, *, missing: str, foreign: str) -> dict:
    """The JSON object of ``path`` whose ``"format"`` is ``fmt`` (a calibration's, say); one-line errors: ``missing``
    for no such file, ``foreign`` for a file that is not such an object (unreadable, not JSON, another format)."""
    from matforge.errors import UserError

    path = Path(path)
    if not path.is_file():
        raise UserError(missing)
    try:
        d = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        d = None
    if not isinstance(d, dict) or d.get("format") != fmt:
        raise UserError(foreign)
    return d
