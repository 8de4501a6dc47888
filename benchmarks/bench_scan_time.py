"""Benchmark: the shipped flatbed model's size and its CPU inference time on one scan.

    .venv/bin/python benchmarks/bench_scan_time.py [--model PATH] [--backlit | --lamp] [--size 512] [--threads 1]

Prints the model file's size, its parameter count, and the wall time of
:func:`matforge.methods.flatbed.infer.estimate` on a simulated ``--size`` px scan (default tile 512) with
and without the 8-fold test-time augmentation, best of ``--repeat`` runs after a warm-up; any other model is
timed beside the shipped model for a scan alone, in the same run. ``--backlit``:
the model for back-lit scans (without ``--model``, the one shipped for them), given the back-lit scan too.
``--lamp``: the model for a told lamp (without ``--model``, the one shipped for it; its averaging is 2 runs).
"""

from __future__ import annotations

import argparse
import time

import torch

from matforge.methods.flatbed.families import generate_material
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import SHIPPED_MODEL, load_model
from matforge.methods.flatbed.scanners import SCANNERS, backlit_scan, directional_scan


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default=None)
    p.add_argument("--backlit", action="store_true")
    p.add_argument("--lamp", action="store_true")
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeat", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    # the scan below is the ccd_photo scanner's, whose lamp lights it from below
    lamp = SCANNERS["ccd_photo"].lamp_side
    material = generate_material("leather", a.size, 10**6)
    scan = directional_scan(material, SCANNERS["ccd_photo"])
    back = backlit_scan(material, SCANNERS["ccd_photo"]) if a.backlit else None
    models = [load_model(a.model, backlit=a.backlit, lamp=a.lamp)]
    if models[0].path != SHIPPED_MODEL:
        models.append(load_model())   # the baseline, timed in the same run: the shipped model for a scan alone
    for model in models:
        params = sum(t.numel() for m in (model.delighting, model.estimator) for t in m.parameters())
        print(f"model {model.path} ({model.path.stat().st_size / 1e6:.2f} MB, {params / 1e6:.2f} M parameters "
              f"in the delighting model and the estimator)")
        given = back if model.takes_backlit else None
        for tta in (False, True):
            estimate(model, scan[..., :128, :128], tta=tta, backlit=None if given is None else given[..., :128, :128],
                     lamp=lamp)
            best = min(_timed(model, scan, given, tta, lamp) for _ in range(a.repeat))
            runs = 2 if model.lamp_above else 8
            print(f"  {a.size}² scan{' + back-lit scan' if given is not None else ''}, {a.threads} thread(s), "
                  f"TTA {f'on ({runs} runs)' if tta else 'off'}: {best:.1f} s")


def _timed(model, scan, back, tta: bool, lamp: str) -> float:
    t = time.perf_counter()
    estimate(model, scan, tta=tta, backlit=back, lamp=lamp)
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
