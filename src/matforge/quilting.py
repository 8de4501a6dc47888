"""Image quilting (Efros & Freeman 2001, "Image Quilting for Texture Synthesis and Transfer").

The output is tiled in raster order with square blocks that overlap their left and top neighbours by
``overlap`` pixels. Each block is drawn from the input among the candidates whose sum of squared
differences over the overlap is within ``1 + tolerance`` of the best, and is pasted along the
minimum-error boundary cut through the overlap, found by dynamic programming (paper Sec. 2.1):

    E[i, j] = e[i, j] + min(E[i-1, j-1], E[i-1, j], E[i-1, j+1])

The overlap errors of all candidate positions come at once from FFT correlations:
Σ M (T - O)² = corr(T², M) - 2 corr(T, M·O) + Σ M·O², with M the overlap mask and O the output
already in place. Candidates are the blocks lying wholly inside the input (no wrap-around).

Used by :mod:`matforge.eval.baselines` to enlarge each material map on its own: the paper's
brute-force synthesis baseline (Sec. 4.2, Fig. 12).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from matforge.errors import UserError


def _min_cut(err: np.ndarray) -> np.ndarray:
    """Column of the minimum-cost top-to-bottom path through ``err`` (rows, cols), one per row."""
    rows, cols = err.shape
    cost = err.copy()
    back = np.zeros((rows, cols), dtype=np.int64)
    idx = np.arange(cols)
    for r in range(1, rows):
        prev = cost[r - 1]
        # Candidates j-1, j, j+1 of the previous row; out-of-range neighbours cost infinity.
        left = np.concatenate(([np.inf], prev[:-1]))
        right = np.concatenate((prev[1:], [np.inf]))
        stack = np.stack([left, prev, right])
        choice = np.argmin(stack, axis=0)
        cost[r] += stack[choice, idx]
        back[r] = idx + choice - 1
    path = np.empty(rows, dtype=np.int64)
    path[-1] = int(np.argmin(cost[-1]))
    for r in range(rows - 1, 0, -1):
        path[r - 1] = back[r, path[r]]
    return path


class _Correlator:
    """FFT correlations of a ``(C, H, W)`` texture with block-sized kernels."""

    def __init__(self, tex: np.ndarray) -> None:
        self.shape = tex.shape[1:]
        self.f_tex = np.fft.rfft2(tex)
        self.f_sq = np.fft.rfft2((tex * tex).sum(axis=0))

    def _f(self, kernel: np.ndarray) -> np.ndarray:
        return np.conj(np.fft.rfft2(kernel, s=self.shape))

    def overlap_error(self, mask: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Σ_{u,v,c} mask (tex[c, i+u, j+v] − target[c, u, v])² for every top-left (i, j), (H, W)."""
        spec = self.f_sq * self._f(mask) - 2.0 * (self.f_tex * self._f(mask * target)).sum(axis=0)
        return np.fft.irfft2(spec, s=self.shape) + float((mask * target * target).sum())


def quilt(texture: torch.Tensor, size: int | tuple[int, int], *, block: int = 32, overlap: int | None = None,
          tolerance: float = 0.1, seed: int = 0) -> torch.Tensor:
    """Synthesise a ``size`` = S or (H', W') texture from ``texture`` ``(C, H, W)`` or ``(1, C, H, W)``.

    Args:
        block: block side in pixels (at most the input's smaller side).
        overlap: overlap in pixels; default block / 6, the paper's choice.
        tolerance: candidates within (1 + tolerance) of the best overlap error are equally likely
            (the paper's 0.1).
        seed: seeds the choice of blocks; the same arguments give the same output.

    Returns:
        The synthesised texture with the input's layout, dtype and device.
    """
    batched = texture.dim() == 4
    if batched and texture.shape[0] != 1:
        raise UserError(f"quilting takes one texture at a time, got a batch of {texture.shape[0]}")
    tex = texture[0] if batched else texture
    if tex.dim() != 3:
        raise UserError(f"texture must be (C, H, W) or (1, C, H, W), got {tuple(texture.shape)}")
    out_h, out_w = (size, size) if isinstance(size, int) else size
    c, h, w = tex.shape
    overlap = max(1, block // 6) if overlap is None else overlap
    if not 2 <= block <= min(h, w):
        raise UserError(f"block must be between 2 and the texture's smaller side {min(h, w)}, got {block}")
    if not 1 <= overlap < block:
        raise UserError(f"overlap must be between 1 and block - 1 = {block - 1}, got {overlap}")
    if out_h < block or out_w < block:
        raise UserError(f"output size {(out_h, out_w)} must be at least one block ({block} px)")

    x = tex.detach().cpu().double().numpy()
    rng = np.random.default_rng(seed)
    corr = _Correlator(x)
    step = block - overlap
    ny, nx = math.ceil((out_h - overlap) / step), math.ceil((out_w - overlap) / step)
    canvas = np.zeros((c, ny * step + overlap, nx * step + overlap))
    n_i, n_j = h - block + 1, w - block + 1

    for by in range(ny):
        for bx in range(nx):
            y0, x0 = by * step, bx * step
            target = canvas[:, y0:y0 + block, x0:x0 + block]
            mask = np.zeros((block, block))
            if bx > 0:
                mask[:, :overlap] = 1.0
            if by > 0:
                mask[:overlap, :] = 1.0
            if by == 0 and bx == 0:
                i, j = int(rng.integers(n_i)), int(rng.integers(n_j))
            else:
                err = corr.overlap_error(mask, target)[:n_i, :n_j]
                best = max(float(err.min()), 0.0)
                ok = np.flatnonzero(err.ravel() <= best * (1.0 + tolerance) + 1e-10)
                i, j = divmod(int(rng.choice(ok)), n_j)
            patch = x[:, i:i + block, j:j + block]
            keep_new = np.ones((block, block), dtype=bool)
            diff = ((patch - target) ** 2).sum(axis=0)
            cols = np.arange(block)
            if bx > 0:
                cut = _min_cut(diff[:, :overlap])
                keep_new[:, :overlap] &= cols[None, :overlap] >= cut[:, None]
            if by > 0:
                cut = _min_cut(diff[:overlap, :].T)
                keep_new[:overlap, :] &= cols[:overlap, None] >= cut[None, :]
            canvas[:, y0:y0 + block, x0:x0 + block] = np.where(keep_new, patch, target)

    out = torch.from_numpy(canvas[:, :out_h, :out_w].copy()).to(dtype=texture.dtype, device=texture.device)
    return out.unsqueeze(0) if batched else out


def quilt_together(maps: dict[str, torch.Tensor], size: tuple[int, int], *, block: int = 32,
                   seed: int = 0) -> dict[str, torch.Tensor]:
    """Quilt several maps ``{name: (B, C, H, W)}`` as one stack, so that every output pixel takes all its
    maps from one input pixel (batch item b with seed ``seed + 1000 b``).

    For the block matching each map is scaled so that its channels' variances sum to 1 (constant maps
    are left as they are): every map weighs alike in the overlap error, whatever its channel count and
    value range; the scale is undone after, so the output holds the input's values.
    """
    names = list(maps)
    parts = [maps[n].double() for n in names]
    weights = []
    for x in parts:
        var = float(x.var(dim=(0, 2, 3)).sum()) if x.shape[0] * x.shape[2] * x.shape[3] > 1 else 0.0
        weights.append(1.0 / math.sqrt(var) if var > 1e-12 else 1.0)
    stack = torch.cat([x * wt for x, wt in zip(parts, weights)], dim=1)
    quilted = torch.cat([quilt(stack[i:i + 1], tuple(size), block=block, seed=seed + 1000 * i)
                         for i in range(stack.shape[0])])
    out, c0 = {}, 0
    for name, x, wt in zip(names, parts, weights):
        out[name] = (quilted[:, c0:c0 + x.shape[1]] / wt).to(maps[name].dtype)
        c0 += x.shape[1]
    return out
