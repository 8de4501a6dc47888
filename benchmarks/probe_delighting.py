"""Probe: can the ship-sized delighting network beat the raw scan on albedo when trained on paired scans alone?

    .venv/bin/python benchmarks/probe_delighting.py --data RUN/data [--steps 800] [--lr 4e-4] [--init zero]

M_D alone (no cycle, no discriminator) trained with the paired L1 to the simulated diffuse scan on a
``matforge train-scan`` data folder (the ship preset's augmentation, hue jitter off), one thread, batch 4.
Every 200 steps: the gain-aligned linear albedo RMSE of M_D(scan)^γ against the diffuse target on 26
unaugmented items of the data, beside the raw scan's. ``--init`` ``ortho`` is the supplementary's
orthogonal initialisation (the residual starts far from zero), ``zero`` zeroes the last layer so M_D
starts as the identity. ``--loss gain-l1`` takes the L1 after one least-squares gain per image (a scan
cannot tell its scanner's exposure, and the albedo measure ignores it).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import torch

from matforge.methods.flatbed.blocks import orthogonal_init_
from matforge.methods.flatbed.config import SHIP
from matforge.methods.flatbed.data import ScanDataset
from matforge.methods.flatbed.generators import ImageGenerator


def gained_rmse(pred: torch.Tensor, true: torch.Tensor, mask: torch.Tensor, gamma: float = 2.2) -> float:
    p, t = pred.clamp(0, 1) ** gamma, true.clamp(0, 1) ** gamma
    out = []
    for i in range(p.shape[0]):
        m = mask[i].expand_as(t[i])
        pp, tt = p[i][m], t[i][m]
        g = (pp * tt).sum() / (pp * pp).sum().clamp_min(1e-12)
        out.append(float(((g * pp - tt) ** 2).mean().sqrt()))
    return sum(out) / len(out)


def gain_invariant_l1(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """L1 of ``g · x`` against ``y``, g the least-squares gain of each image (a scale-invariant error, as in
    Grosse et al. 2009; a gain on encoded values is one on linear values too)."""
    g = (x * y).sum(dim=(1, 2, 3), keepdim=True) / (x * x).sum(dim=(1, 2, 3), keepdim=True).clamp_min(1e-8)
    return (g * x - y).abs().mean()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True)
    p.add_argument("--steps", type=int, default=800)
    p.add_argument("--lr", type=float, default=4e-4)
    p.add_argument("--init", choices=("ortho", "zero", "default"), default="zero")
    p.add_argument("--loss", choices=("l1", "gain-l1"), default="l1",
                   help="l1: the plain paired L1; gain-l1: the paired L1 after one least-squares gain per image "
                        "(exposure is unknowable from one scan) plus a tenth of the plain L1 to hold the "
                        "output's level")
    a = p.parse_args()
    torch.set_num_threads(1)
    ds = ScanDataset(a.data, dataclasses.replace(SHIP.augment, hue=0.0), 0)
    plain = ScanDataset(a.data, None, 0)
    items = [plain.raw(i) for i in range(1, len(plain), max(1, len(plain) // 26))][:26]
    vx, vy = torch.stack([i["scan"] for i in items]), torch.stack([i["diffuse_scan"] for i in items])
    vo = torch.stack([i["opacity"] for i in items]) > 0.5
    torch.manual_seed(0)
    net = ImageGenerator(SHIP.network)
    if a.init == "ortho":
        orthogonal_init_(net)
    elif a.init == "zero":
        torch.nn.init.zeros_(net.decoder.head.weight)
        torch.nn.init.zeros_(net.decoder.head.bias)
    opt = torch.optim.AdamW(net.parameters(), a.lr, (0.9, 0.99), weight_decay=3e-6)
    gen = torch.Generator().manual_seed(1)

    def score() -> float:
        net.eval()
        with torch.no_grad():
            e = gained_rmse(net(vx), vy, vo)
        net.train()
        return e

    print(f"raw scan {gained_rmse(vx, vy, vo):.4f}, M_D at step 0 {score():.4f}")
    start = time.perf_counter()
    for step in range(a.steps):
        batch = [ds[i] for i in torch.randint(len(ds), (4,), generator=gen).tolist()]
        x, y = torch.stack([b["scan"] for b in batch]), torch.stack([b["diffuse_scan"] for b in batch])
        out = net(x)
        loss = (out - y).abs().mean()
        if a.loss == "gain-l1":
            loss = gain_invariant_l1(out, y) + 0.1 * loss
        opt.zero_grad()
        loss.backward()
        opt.step()
        if (step + 1) % 200 == 0:
            print(f"step {step + 1}: M_D {score():.4f} ({time.perf_counter() - start:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
