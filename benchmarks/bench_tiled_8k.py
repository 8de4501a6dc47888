"""Benchmark: 8192² maps from a 4096² photo by exact tiled inference, with peak memory and wall time.

The EGSR 2020 generator (untrained, the code's N(0, 0.02) initialisation: weights do not change the
cost) runs through :func:`matforge.methods.egsr2020.tiled.tiled_generate`; each tile's outputs go
straight into preallocated numpy arrays (uint16 for the PNGs, float32 only for the height, whose
forward differences give the normals afterwards in strips of rows), never into whole-image float32
torch tensors. Maps are written as 16-bit PNGs with ``cv2.imwrite``: diffuse sRGB-encoded, the others
linear, the normal OpenGL-style (n + 1) / 2. Target: peak RSS ≤ 6 GB.

The paper's width (1.0) costs ~80 TFLOP per 4096² pass, far too slow for a 2-core CPU; the default
is the ``fast`` training preset's width (0.25, ~16x less).

    .venv/bin/python benchmarks/bench_tiled_8k.py --out /tmp/bench8k            # fast width, 4096² → 8192²
    .venv/bin/python benchmarks/bench_tiled_8k.py --width 1.0 --device cuda      # the paper's width on a GPU
"""

from __future__ import annotations

import argparse
import math
import resource
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from matforge.materials.maps import encode_normal, height_to_normal, linear_to_srgb
from matforge.methods.egsr2020.config import FAST
from matforge.methods.egsr2020.networks import Generator, NetworkConfig, init_weights
from matforge.methods.egsr2020.tiled import receptive_reach, required_halo, tiled_generate


def peak_rss_gb() -> float:
    """Peak resident set size of this process (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9


def synthetic_photo(size: int, seed: int = 0) -> torch.Tensor:
    """A linear ``(1, 3, size, size)`` flash-photo-like texture: woven stripes, noise, a central highlight."""
    g = torch.Generator().manual_seed(seed)
    coords = torch.arange(size, dtype=torch.float32)
    rows, cols = coords.view(-1, 1), coords.view(1, -1)
    weave = 0.5 + 0.25 * torch.sin(2 * math.pi * cols / 37.0) * torch.sin(2 * math.pi * rows / 23.0)
    noise = torch.nn.functional.interpolate(torch.rand(1, 1, size // 16, size // 16, generator=g),
                                            size=(size, size), mode="bilinear", align_corners=False)[0, 0]
    r2 = ((rows - size / 2) ** 2 + (cols - size / 2) ** 2) / (size / 3) ** 2
    flash = 0.4 + 0.6 * torch.exp(-r2)
    grey = (weave * (0.7 + 0.3 * noise) * flash).clamp(0.0, 1.0)
    del weave, noise, r2, flash
    colour = torch.tensor([0.8, 0.55, 0.35]).view(1, 3, 1, 1)
    return grey[None, None] * colour


def quantize(x: torch.Tensor) -> np.ndarray:
    """[0, 1] floats to uint16."""
    return (x.clamp(0.0, 1.0) * 65535.0 + 0.5).to(torch.int32).numpy().astype(np.uint16)


class MapArrays:
    """Preallocated whole-size map arrays that tiles of generator outputs are written into."""

    def __init__(self, height: int, width: int):
        self.height = np.empty((height, width), np.float32)  # (h + 1) / 2, kept in float for the normals
        self.roughness = np.empty((height, width), np.uint16)
        self.specular = np.empty((height, width), np.uint16)
        self.diffuse_bgr = np.empty((height, width, 3), np.uint16)
        self.normal_bgr = np.empty((height, width, 3), np.uint16)

    def write(self, top: int, left: int, height_rough: torch.Tensor, diffuse_spec: torch.Tensor) -> None:
        h, w = height_rough.shape[-2:]
        rows, cols = slice(top, top + h), slice(left, left + w)
        hr = (height_rough[0].float().cpu() + 1.0) * 0.5
        ds = (diffuse_spec[0].float().cpu() + 1.0) * 0.5
        self.height[rows, cols] = hr[0].numpy()
        self.roughness[rows, cols] = quantize(hr[1])
        self.diffuse_bgr[rows, cols] = quantize(linear_to_srgb(ds[:3]).flip(0).permute(1, 2, 0))
        self.specular[rows, cols] = quantize(ds[3])

    def fill_normals(self, rows: int = 512) -> None:
        """Normals from the height by the paper's forward differences, a strip (plus one row) at a time."""
        n_rows = self.height.shape[0]
        for r0 in range(0, n_rows, rows):
            r1 = min(r0 + rows, n_rows)
            strip = torch.from_numpy(self.height[r0 : min(r1 + 1, n_rows)])[None, None]
            normal = encode_normal(height_to_normal(strip))[0, :, : r1 - r0]
            self.normal_bgr[r0:r1] = quantize(normal.flip(0).permute(1, 2, 0))

    def save(self, folder: Path) -> list[Path]:
        folder.mkdir(parents=True, exist_ok=True)
        height16 = np.empty(self.height.shape, np.uint16)
        for r0 in range(0, height16.shape[0], 512):
            height16[r0 : r0 + 512] = quantize(torch.from_numpy(self.height[r0 : r0 + 512]))
        files = {"diffuse.png": self.diffuse_bgr, "specular.png": self.specular, "roughness.png": self.roughness,
                 "height.png": height16, "normal_opengl.png": self.normal_bgr}
        paths = []
        for name, array in files.items():
            path = folder / name
            if not cv2.imwrite(str(path), array):
                raise OSError(f"cv2.imwrite could not write {path}")
            paths.append(path)
        return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("/tmp/bench_tiled_8k"), help="folder for the PNGs")
    parser.add_argument("--size", type=int, default=4096, help="input side (output is twice)")
    parser.add_argument("--width", type=float, default=FAST.network.width,
                        help="network width (1.0 = paper; default: the fast preset's)")
    parser.add_argument("--tile", type=int, default=1024, help="tile side in input pixels")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()

    start = time.perf_counter()
    torch.manual_seed(24)
    generator = Generator(NetworkConfig(width=args.width))
    init_weights(generator, torch.Generator().manual_seed(24))
    generator.to(args.device)
    photo = synthetic_photo(args.size)
    out = MapArrays(2 * args.size, 2 * args.size)
    print(f"input {args.size}² → maps {2 * args.size}², width {args.width}, tile {args.tile}, "
          f"halo {required_halo(generator)} (reach {receptive_reach(generator)}), device {args.device}, "
          f"{torch.get_num_threads()} threads")

    t0 = time.perf_counter()
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn()]
    with Progress(*columns) as progress:
        tiled_generate(generator, photo, out.write, tile=args.tile, progress=progress)
    t1 = time.perf_counter()
    del photo
    out.fill_normals()
    t2 = time.perf_counter()
    paths = out.save(args.out)
    t3 = time.perf_counter()

    print(f"tiled inference {t1 - t0:.1f} s, normals {t2 - t1:.1f} s, PNG writing {t3 - t2:.1f} s, "
          f"total wall {t3 - start:.1f} s")
    print(f"peak RSS {peak_rss_gb():.2f} GB")
    for p in paths:
        print(f"  {p} ({p.stat().st_size / 1e6:.0f} MB)")


if __name__ == "__main__":
    main()
