"""Benchmark: the cost of one per-photo GAN training iteration (EGSR 2020), counted and timed.

1. FLOPs of one ``paper`` iteration (torch.utils.flop_counter.FlopCounterMode, convolutions and
   matrix products; elementwise work is not counted), on the meta device (no arithmetic is done):
   - naive: each of the 7 steps (5 on De_{n,α}, 1 on De_{ρd,ρs}, 1 on D) recomputes the encoder,
     both decoders, the render and D, and backpropagates into every trainable weight;
   - as implemented (:class:`matforge.methods.egsr2020.train.Trainer`): the frozen encoder once,
     the non-stepped decoder once without gradients per group of steps, no weight gradients for D
     in generator steps, and the D step on the last fake.
2. Seconds per iteration on this machine for ``paper`` and ``fast`` (a few iterations after one
   warm-up), and the projected time of 20,000 paper iterations / the fast preset's iterations.

    .venv/bin/python benchmarks/bench_egsr_speed.py                 # CPU, 1 thread (see README)
    .venv/bin/python benchmarks/bench_egsr_speed.py --threads 2 --paper-iters 2 --fast-iters 20
    .venv/bin/python benchmarks/bench_egsr_speed.py --device cuda   # on a GPU
"""

from __future__ import annotations

import argparse
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from matforge.methods.egsr2020.config import FAST, PAPER, TrainConfig
from matforge.methods.egsr2020.losses import discriminator_loss, generator_loss
from matforge.methods.egsr2020.networks import Generator, PatchDiscriminator
from matforge.methods.egsr2020.train import Trainer, centre_crop, maps_from_outputs
from matforge.render.flash import shade, surface_points


def naive_iteration_flops(cfg: TrainConfig) -> tuple[float, dict[str, float]]:
    """FLOPs of one iteration where every step recomputes everything, and of each network's forward."""
    with torch.device("meta"):
        g, d = Generator(cfg.network), PatchDiscriminator(cfg.network.width)
        x = torch.empty(1, 3, cfg.tile, cfg.tile)
        points = surface_points(cfg.tile, cfg.tile)
        guess = torch.empty(1, 3, cfg.tile, cfg.tile)
    settings = cfg.render_settings()
    x_c = centre_crop(x, cfg.input_size)

    def full_step(discriminator_step: bool) -> None:
        hr, ds = g(x_c)
        diffuse, spec, rough, normal = maps_from_outputs(hr, ds)
        fake = shade(diffuse, spec, rough, normal, points, settings)
        if discriminator_step:
            loss = discriminator_loss(d(x), d(fake))
        else:
            loss = generator_loss(cfg.loss, cfg.lambda_adv, d(fake), diffuse=diffuse, guessed=guess,
                                  render=fake, photo=x)[0]
        loss.backward()

    counter = FlopCounterMode(display=False)
    with counter:
        for _ in range(cfg.steps_nr + cfg.steps_ds):
            full_step(False)
        for _ in range(cfg.steps_d):
            full_step(True)
    naive = counter.get_total_flops()

    parts = {}
    with torch.no_grad():
        for name, fn in (("encoder", lambda: g.encoder(x_c)),
                         ("decoder (each)", lambda: g.decoder_nr(g.encoder(x_c))),
                         ("discriminator", lambda: d(x))):
            c = FlopCounterMode(display=False)
            with c:
                fn()
            parts[name] = c.get_total_flops()
    parts["decoder (each)"] -= parts["encoder"]
    return naive, parts


def measure(cfg: TrainConfig, iterations: int, device: torch.device) -> tuple[float, float | None]:
    """FLOPs of one :meth:`Trainer.iteration` (the warm-up, counted) and seconds per iteration of the
    next ``iterations`` (None when 0). The photo is the smallest the config accepts: the cost depends
    only on the tile."""
    side = cfg.min_photo_side
    photo = torch.rand(1, 3, side, side, generator=torch.Generator().manual_seed(0))
    trainer = Trainer(photo, cfg, device)
    counter = FlopCounterMode(display=False)
    with counter:
        trainer.iteration()
    if iterations == 0:
        return counter.get_total_flops(), None
    if device.type == "cuda":
        torch.cuda.synchronize()
    t = time.perf_counter()
    for _ in range(iterations):
        trainer.iteration()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return counter.get_total_flops(), (time.perf_counter() - t) / iterations


def hms(seconds: float) -> str:
    h, rest = divmod(int(round(seconds)), 3600)
    return f"{h}h{rest // 60:02d}m" if h < 48 else f"{seconds / 86400:.1f} days"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (1 is fastest on a busy machine)")
    ap.add_argument("--paper-iters", type=int, default=1, help="timed paper iterations after the counted one (0: FLOPs only)")
    ap.add_argument("--fast-iters", type=int, default=10, help="timed fast iterations after a warm-up")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)

    naive, parts = naive_iteration_flops(PAPER)
    implemented, paper_s = measure(PAPER, args.paper_iters, device)
    print(f"paper preset: tile {PAPER.tile}, generator input {PAPER.input_size}, width {PAPER.network.width}")
    for name, f in parts.items():
        print(f"  forward FLOPs, {name:15s} {f / 1e9:8.1f} GFLOP")
    print(f"  one iteration, naive (7 full recomputations): {naive / 1e12:.3f} TFLOP")
    print(f"  one iteration, as implemented:                {implemented / 1e12:.3f} TFLOP "
          f"({naive / implemented:.2f}x less)")
    print(f"  20,000 iterations: naive {naive * 2e4 / 1e15:.1f} PFLOP, as implemented {implemented * 2e4 / 1e15:.1f} PFLOP")
    fast_flops, fast_s = measure(FAST, args.fast_iters, device)
    print(f"fast preset: tile {FAST.tile}, width {FAST.network.width}, {FAST.iterations} iterations, "
          f"{fast_flops / 1e9:.1f} GFLOP per iteration")

    print(f"timing on {device} ({torch.get_num_threads()} CPU threads)")
    if paper_s is not None:
        print(f"  paper: {paper_s:.2f} s/iteration ({implemented / paper_s / 1e9:.0f} GFLOP/s); "
              f"20,000 iterations: {hms(paper_s * PAPER.iterations)}")
    if fast_s is not None:
        print(f"  fast:  {fast_s:.3f} s/iteration ({fast_flops / fast_s / 1e9:.0f} GFLOP/s); "
              f"{FAST.iterations} iterations: {hms(fast_s * FAST.iterations)}")


if __name__ == "__main__":
    main()
