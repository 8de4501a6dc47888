"""Held-out validation while the flatbed models train (flatbed 2025): errors and a figure as it goes.

A few materials that no training run draws (seeds from :data:`VALIDATION_SEED`, above the training
seeds and the held-out benchmark's, ``tests/methods/flatbed/test_config.py``), one per family of
:data:`VALIDATION_FAMILIES`, each scanned by one of the named :data:`~.scanners.SCANNERS` (lids,
glass, JPEG and all) and by the diffuse reference. The training loop scores its networks on them
at every checkpoint and draws them in ``validation.png``, so a long run shows whether it still
improves without waiting for the benchmark.
"""

from __future__ import annotations

import torch

from matforge.methods.flatbed.augment import half_turn
from matforge.methods.flatbed.families import generate_material
from matforge.methods.flatbed.scanners import SCANNERS, backlit_scan, diffuse_scan, directional_scan

#: First material seed of the validation set.
VALIDATION_SEED = 2 * 10**6
#: One validation material per family, in this order.
VALIDATION_FAMILIES = ("lace", "leather", "paper", "wood")
MAP_KEYS = ("diffuse", "normal", "specular", "roughness", "opacity", "transmittance")


def validation_batch(size: int, n: int = len(VALIDATION_FAMILIES), lamp_above: bool = False) -> dict[str, torch.Tensor]:
    """``n`` validation materials at ``size`` px: ``scan``, ``backlit_scan``, ``diffuse_scan`` and the true maps,
    ``(n, C, S, S)``; with ``lamp_above``, those scanned with the lamp below turned by 180° (as the training
    data of :attr:`~.config.TrainConfig.lamp_above`)."""
    scanners = list(SCANNERS.values())
    out: dict[str, list[torch.Tensor]] = {k: [] for k in ("scan", "backlit_scan", "diffuse_scan", *MAP_KEYS)}
    for i in range(n):
        maps = generate_material(VALIDATION_FAMILIES[i % len(VALIDATION_FAMILIES)], size, VALIDATION_SEED + i)
        scanner = scanners[i % len(scanners)]
        out["scan"].append(directional_scan(maps, scanner, torch.Generator().manual_seed(VALIDATION_SEED + i)))
        # Its own generator, so that the directional scans stay what they were before back-lit scans came in.
        out["backlit_scan"].append(backlit_scan(maps, scanner, torch.Generator().manual_seed(VALIDATION_SEED + 100 + i)))
        out["diffuse_scan"].append(diffuse_scan(maps, samples=(2, 4)))
        for k in MAP_KEYS:
            t = getattr(maps, k)
            out[k].append(t if t is not None else torch.zeros_like(maps.roughness))
        if lamp_above and scanner.lamp_side == "below":
            for k, v in half_turn({k: v[-1] for k, v in out.items()}).items():
                out[k][-1] = v
    return {k: torch.cat(v) for k, v in out.items()}
