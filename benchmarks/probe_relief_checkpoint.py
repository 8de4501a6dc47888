"""Probe: is a relief-prior training run's checkpoint better than the shipped prior, so far?

Reads a ``matforge train-relief`` run's ``state.pt`` (any step), and prints the mean angle between the true
normal and the learned height's normal (no fit) for a flat normal, the shipped prior and the checkpoint on
SuperTuxKart (256 px), procedural seed 1 (256 px) and glmark2 (128 px), with the number of photos on which
the checkpoint is closer than the shipped prior. Mid-run figures: the schedule's learning rate may still be high.

    .venv/bin/python benchmarks/probe_relief_checkpoint.py runs/w24_s4000/state.pt
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

import torch

from matforge.eval.suites import load_suite
from matforge.methods.relief.config import ReliefConfig
from matforge.methods.relief.infer import learned_height
from matforge.methods.relief.model_io import SHIPPED_MODEL, save_model
from matforge.methods.relief.networks import ReliefNet
from matforge.methods.relief.train import angular_error_deg

SUITES = (("supertuxkart", {"size": 256}), ("procedural", {"size": 256, "seed": 1}), ("glmark2", {}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state", type=Path, help="a train-relief run's state.pt")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    state = torch.load(args.state, weights_only=False)
    cfg = ReliefConfig.from_dict(state["config"])
    net = ReliefNet(cfg.widths)
    net.load_state_dict(state["net"])
    with tempfile.TemporaryDirectory() as tmp:
        model = save_model(net, cfg, Path(tmp) / "relief.safetensors", extra={"steps": state["step"]})
        print(f"checkpoint at step {state['step']}/{cfg.steps}, validation {state['validation'][-1]['val_angle_deg']:.2f}°")
        for suite, kwargs in SUITES:
            cases = load_suite(suite, **kwargs)
            shipped = [angular_error_deg(learned_height(c.photo, c.settings, model=SHIPPED_MODEL), c.maps.normal)
                       for c in cases]
            run = [angular_error_deg(learned_height(c.photo, c.settings, model=model), c.maps.normal) for c in cases]
            flat = [angular_error_deg(torch.zeros_like(c.photo[:, :1]), c.maps.normal) for c in cases]
            print(f"{suite:14s} flat {statistics.mean(flat):.2f}°  shipped {statistics.mean(shipped):.2f}°  "
                  f"checkpoint {statistics.mean(run):.2f}°  (closer on {sum(b < a for a, b in zip(shipped, run))}"
                  f"/{len(cases)})", flush=True)


if __name__ == "__main__":
    main()
