"""Probe: variants of the ``fast`` preset on a suite, scored at iteration counts (not wall time).

Each case's photo trains one variant once; at each check the generator's 2x maps are read at the
photo's size as ``matforge bench`` reads them (:func:`matforge.eval.bench.gan_result`) and their mean
novel-light render RMSE (sRGB) is printed with the heuristic's (relief 1) and the heuristic's at the
variant's base relief, one JSON line per case. Iteration counts make the numbers independent of the
machine's load.

    .venv/bin/python benchmarks/probe_fast_variants.py g3clip '{"base_relief": 0.5}' \\
        '{"lambda_guide": 3.0, "clip_level": 0.98}' proc1 100,200,400
    # arguments: label, NetworkConfig changes, TrainConfig changes, suite (proc<seed> or a suite
    # name of matforge bench), iteration counts
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time

import torch

from matforge.eval.bench import fitted_config, gan_result, load_cases
from matforge.eval.metrics import render_errors
from matforge.eval.suites import procedural
from matforge.methods.egsr2020.config import FAST
from matforge.methods.egsr2020.infer import synthesize
from matforge.methods.egsr2020.train import train
from matforge.methods.heuristic import heuristic_maps


def main() -> None:
    if len(sys.argv) != 6:
        sys.exit(__doc__)
    label, net_kw, kw, suite = sys.argv[1], json.loads(sys.argv[2]), json.loads(sys.argv[3]), sys.argv[4]
    checks = sorted(int(x) for x in sys.argv[5].split(","))
    torch.set_num_threads(1)
    cfg = FAST.replace(network=dataclasses.replace(FAST.network, **net_kw), iterations=checks[-1],
                       preview_every=0, checkpoint_every=0, **kw)
    cases = procedural(12, 256, seed=int(suite[4:])) if suite.startswith("proc") else load_cases(suite, 256, None)
    relief = cfg.network.base_relief

    def score(maps) -> float:
        return round(render_errors(maps, case.maps, case.settings, lpips_net=None)["mean/rmse_srgb"], 5)

    for case in cases:
        config = fitted_config(cfg, case.photo)
        out: dict[int, float] = {}
        start = time.time()

        def callback(iteration: int, trainer) -> bool:
            if iteration in checks:
                maps = synthesize(trainer.generator, case.photo, settings=config.render_settings())
                out[iteration] = score(gan_result(maps, 0, 0, iteration, case, config).aligned)
            return False

        train(case.photo, config, progress=False, device="cpu", callback=callback)
        print(json.dumps(dict(label=label, suite=suite, case=case.name,
                              heur=score(heuristic_maps(case.photo, settings=case.settings)),
                              heur_r=score(heuristic_maps(case.photo, settings=case.settings, relief=relief)),
                              gan=out, s=round(time.time() - start))), flush=True)


if __name__ == "__main__":
    main()
