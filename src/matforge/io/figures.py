"""Figures a training run writes as it goes: loss curves and image grids, as PNG, atomically.

matplotlib's Agg canvas only (no display); the writes go through :mod:`matforge.io.atomic`, so a
viewer never sees half a file.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from matforge.io.atomic import atomic_write_bytes


def write_curves(path: str | os.PathLike, records: Sequence[Mapping[str, float]], keys: Sequence[str] | None = None,
                 *, x: str = "step", title: str = "") -> Path:
    """One subplot per key of ``records`` (a list of dicts sharing ``x``), log-scaled where all values are positive."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    keys = list(keys) if keys is not None else sorted({k for r in records for k in r if k != x})
    cols = min(4, max(1, len(keys)))
    rows = max(1, -(-len(keys) // cols))
    fig = Figure(figsize=(3.2 * cols, 2.4 * rows), dpi=100)
    FigureCanvasAgg(fig)
    for i, key in enumerate(keys):
        ax = fig.add_subplot(rows, cols, i + 1)
        pts = [(r[x], r[key]) for r in records if key in r and r[key] == r[key]]
        if pts:
            xs, ys = zip(*pts)
            ax.plot(xs, ys, lw=1.0)
            if min(ys) > 0:
                ax.set_yscale("log")
        ax.set_title(key, fontsize=9)
        ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return atomic_write_bytes(Path(path), buf.getvalue(), overwrite=True)


def image_grid(rows: Sequence[Sequence[torch.Tensor]], pad: int = 2) -> np.ndarray:
    """Tiles ``(C, H, W)`` in [0, 1] (C = 1 or 3, equal H and W) as one ``uint8`` RGB grid, row by row."""
    h, w = rows[0][0].shape[-2:]
    cols = max(len(r) for r in rows)
    grid = np.full((len(rows) * (h + pad) + pad, cols * (w + pad) + pad, 3), 255, np.uint8)
    for i, row in enumerate(rows):
        for j, tile in enumerate(row):
            t = tile.detach().float().cpu().clamp(0, 1)
            t = t.expand(3, -1, -1) if t.shape[0] == 1 else t[:3]
            y, xx = pad + i * (h + pad), pad + j * (w + pad)
            grid[y:y + h, xx:xx + w] = (t.permute(1, 2, 0).numpy() * 255.0 + 0.5).astype(np.uint8)
    return grid


def write_png(path: str | os.PathLike, rgb: np.ndarray) -> Path:
    """An 8-bit RGB array as a PNG, atomically."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    return atomic_write_bytes(Path(path), buf.getvalue(), overwrite=True)
