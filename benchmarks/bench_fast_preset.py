"""Benchmark: quality against wall-clock time of per-photo GAN configs, to choose the ``fast`` preset.

For each procedural material (ground truth from :mod:`matforge.materials.procedural`) a simulated flash
photo is made (:func:`matforge.simulation.photo.flash_photo`: the paper's flash, auto-exposed, noise
0.01, sRGB 8-bit) and linearised. Then:

- every candidate config trains on the photo; when its *training* wall time (evaluation excluded)
  passes each budget, the current generator is evaluated;
- the heuristic method and the flat Lambertian baseline (:mod:`matforge.methods.heuristic`) run on it.

Evaluation: novel-light render RMSE (sRGB, renders clamped to [0, 1]; the mean over the conditions of
:func:`matforge.simulation.photo.novel_lights`, four point lights and one novel view) between the
predicted and the true maps. The GAN outputs maps at 2x the photo: for a pixel-to-pixel comparison
the generator runs on the whole photo (:func:`matforge.methods.egsr2020.infer.synthesize`) and its
maps are area-averaged 2x back to the photo's size (diffuse, specular, roughness, height averaged;
normals averaged and renormalised). The GAN's maps reproduce the photo under its training renderer
(exposure 0), the heuristic's under the photo's exposed settings, so each is rendered with its own
settings and the truth with the exposed ones.

Also timed: one inference pass of each candidate's width on a 1024² photo (2048² maps), which must fit
in the 10-minute budget with the training. Writes ``benchmarks/results/fast_preset.json`` and, with
``--readme``, the markdown table between the markers in ``benchmarks/README.md``.

    .venv/bin/python benchmarks/bench_fast_preset.py --size 512 --readme       # the table in README.md
    .venv/bin/python benchmarks/bench_fast_preset.py --size 512 --materials red_bricks --paper-budget 0 \
        --candidates w0.25-t128-lr2e-4,w0.25-t128-lr2e-5 --budgets 30,60,90 --out /tmp/probe.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from matforge.eval.bench import area_downsample_maps
from matforge.eval.metrics import novel_light_rmse as novel_rmse
from matforge.materials.maps import MaterialMaps
from matforge.simulation.photo import auto_exposure, flash_photo, to_linear
from matforge.materials.procedural import preset as material
from matforge.methods.egsr2020.config import FAST, PAPER, TrainConfig
from matforge.methods.egsr2020.infer import synthesize
from matforge.methods.egsr2020.networks import Generator, NetworkConfig, init_weights
from matforge.methods.egsr2020.train import train
from matforge.methods.heuristic import flat_baseline, heuristic_maps
from matforge.render.flash import PAPER as PAPER_RENDERER
from matforge.render.flash import RenderSettings

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "fast_preset.json"
README = HERE / "README.md"
BEGIN, END = "<!-- fast-preset-table:begin -->", "<!-- fast-preset-table:end -->"


def candidate(width: float, tile: int, lr: float, **kw) -> TrainConfig:
    """The paper's method at another width, tile and lr, with ``kw`` changed (trains until stopped)."""
    return PAPER.replace(network=NetworkConfig(width=width), tile=tile, lr=lr, iterations=10**6,
                         preview_every=0, checkpoint_every=0, log_every=50, **kw)


#: The candidates probed so far. Those written as ``FAST.replace(...)`` inherit the options of the
#: current ``fast`` preset that they do not set (guide weight, base relief, clip level), so they no
#: longer reproduce the numbers measured with the preset of their time (``benchmarks/README.md``).
CANDIDATES: dict[str, TrainConfig] = {
    "fast": FAST.replace(iterations=10**6, preview_every=0, checkpoint_every=0, log_every=50),  # the preset
    "w0.125-t128-lr2e-4": candidate(0.125, 128, 2e-4),  # the fast preset's network, tiles and lr
    "w0.25-t128-lr1e-4": candidate(0.25, 128, 1e-4),
    "w0.25-t128-lr2e-4": candidate(0.25, 128, 2e-4),
    "w0.25-t128-lr2e-5": candidate(0.25, 128, 2e-5),
    # matforge's additions (not the paper's): the heuristic's maps as L1 guides, and L_render (eq. 11)
    "w0.125-heur-render": candidate(0.125, 128, 2e-4, guide="heuristic", lambda_render=1.0),
    "w0.125-heur-guide-render": candidate(0.125, 128, 2e-4, guide="heuristic", lambda_guide=1.0, lambda_render=1.0),
    "w0.125-heur-guide": candidate(0.125, 128, 2e-4, guide="heuristic", lambda_guide=1.0),
    "w0.125-up-heur-guide-render": candidate(0.125, 128, 2e-4, guide="heuristic", lambda_guide=1.0,
                                             lambda_render=1.0, align="upsample"),
    "w0.125-up-heur-render": candidate(0.125, 128, 2e-4, guide="heuristic", lambda_render=1.0, align="upsample"),
    "w0.125-up-guessed": candidate(0.125, 128, 2e-4, align="upsample"),
    "w0.125-up-heur-guide-render3-adv0.02": candidate(0.125, 128, 2e-4, guide="heuristic", lambda_guide=1.0,
                                                      lambda_render=3.0, lambda_adv=0.02, align="upsample"),
    # The generator corrects the heuristic's maps instead of making maps from scratch (residual.py).
    "res-adv0.02-render3-guide1": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"),
                                                iterations=10**6, preview_every=0, checkpoint_every=0, log_every=50),
    "res-render": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), loss="adv+render",
                               lambda_render=0.0, lambda_guide=0.0, iterations=10**6, preview_every=0,
                               checkpoint_every=0, log_every=50),
    "res-render-guide0.1": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), loss="adv+render",
                                        lambda_render=0.0, lambda_guide=0.1, iterations=10**6, preview_every=0,
                                        checkpoint_every=0, log_every=50),
    "res-area-render": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), loss="adv+render",
                                    lambda_render=0.0, lambda_guide=0.0, align="area", iterations=10**6,
                                    preview_every=0, checkpoint_every=0, log_every=50),
    "res-area-render-guide0.3": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"),
                                             loss="adv+render", lambda_render=0.0, lambda_guide=0.3, align="area",
                                             iterations=10**6, preview_every=0, checkpoint_every=0, log_every=50),
    "res-area-all": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), align="area",
                                 iterations=10**6, preview_every=0, checkpoint_every=0, log_every=50),
    "res-area-all-adv0": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), align="area",
                                      lambda_adv=0.0, iterations=10**6, preview_every=0, checkpoint_every=0,
                                      log_every=50),
    "res-area-all-111": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), align="area",
                                     steps_nr=1, iterations=10**6, preview_every=0, checkpoint_every=0, log_every=50),
    "res-area-all-lr5e-5": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), align="area",
                                        lr=5e-5, iterations=10**6, preview_every=0, checkpoint_every=0, log_every=50),
    "res-area-nr": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), align="area", steps_ds=0,
                                iterations=10**6, preview_every=0, checkpoint_every=0, log_every=50),
    "res-area-r1": FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), align="area",
                                lambda_render=1.0, iterations=10**6, preview_every=0, checkpoint_every=0, log_every=50),
    # Variations of the current preset.
    "fast-111": FAST.replace(steps_nr=1, iterations=10**6, preview_every=0, checkpoint_every=0, log_every=50),
    "fast-guide2": FAST.replace(lambda_guide=2.0, iterations=10**6, preview_every=0, checkpoint_every=0,
                                log_every=50),
}


def gan_rmse(generator: Generator, photo: torch.Tensor, cfg: TrainConfig, true: MaterialMaps,
             exposed: RenderSettings) -> float:
    maps = synthesize(generator, photo, settings=cfg.render_settings())
    if not cfg.network.pixel_aligned:
        maps = area_downsample_maps(maps)
    return novel_rmse(maps, cfg.render_settings(), true, exposed)


def inference_seconds(width: float, side: int = 1024) -> float:
    """Wall time of one whole-photo pass, side² → (2 side)² maps (random weights: same cost)."""
    g = Generator(NetworkConfig(width=width))
    init_weights(g)
    g.requires_grad_(False)
    photo = torch.rand(1, 3, side, side)
    t = time.perf_counter()
    synthesize(g, photo)
    return time.perf_counter() - t


def run_candidate(name: str, cfg: TrainConfig, photo: torch.Tensor, true: MaterialMaps, exposed: RenderSettings,
                  budgets: list[float], iterations: bool = False) -> list[dict]:
    """Train until the last budget; evaluate whenever the training time (or, with ``iterations``, the
    iteration count: comparable on a shared machine) passes a budget."""
    points: list[dict] = []
    pending = sorted(budgets)
    clock = {"start": time.perf_counter(), "eval": 0.0}

    def on_iteration(iteration: int, trainer) -> bool:
        trained = time.perf_counter() - clock["start"] - clock["eval"]
        if (iteration if iterations else trained) < pending[0]:
            return False
        t = time.perf_counter()
        err = gan_rmse(trainer.generator, photo, cfg, true, exposed)
        clock["eval"] += time.perf_counter() - t
        points.append({"config": name, "budget_s": pending.pop(0), "train_s": round(trained, 1),
                       "iterations": iteration, "rmse": err})
        print(f"  {name:22s} {trained:6.0f} s  {iteration:6d} it  rmse {err:.4f}", flush=True)
        return not pending

    train(photo, cfg, progress=False, callback=on_iteration)
    return points


def markdown(results: dict) -> str:
    mats = list(results["materials"])
    lines = [f"Photos {results['size']}², training on {results['threads']} CPU thread(s); novel-light RMSE "
             f"(sRGB, lower is better). `it` = iterations reached. Inference (2048² maps from a 1024² photo) "
             f"is timed separately.", "",
             "| method | train budget | " + " | ".join(f"{m} it | {m} RMSE" for m in mats) + " | mean RMSE |",
             "|---|---|" + "---|---|" * len(mats) + "---|"]
    rows: dict[tuple[str, float], dict] = {}
    for m in mats:
        for p in results["materials"][m]["gan"]:
            rows.setdefault((p["config"], p["budget_s"]), {})[m] = p
    for (name, budget), per in sorted(rows.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        cells = [f"{per[m]['iterations']} | {per[m]['rmse']:.4f}" if m in per else "– | –" for m in mats]
        mean = sum(p["rmse"] for p in per.values()) / len(per)
        unit = "it" if results.get("iterations") else "s"
        lines.append(f"| {name} | {budget:.0f} {unit} | " + " | ".join(cells) + f" | {mean:.4f} |")
    for method in ("heuristic", "flat"):
        vals = [results["materials"][m][method] for m in mats]
        cells = [f"– | {v['rmse']:.4f}" for v in vals]
        lines.append(f"| {method} | {vals[0]['seconds']:.0f} s | " + " | ".join(cells)
                     + f" | {sum(v['rmse'] for v in vals) / len(vals):.4f} |")
    lines += ["", "| width | inference 1024² → 2048² |", "|---|---|"]
    lines += [f"| {w} | {s:.1f} s |" for w, s in results["inference_s"].items()]
    return "\n".join(lines)


def write_readme(table: str) -> None:
    text = README.read_text() if README.exists() else ""
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        text = head + BEGIN + "\n" + table + "\n" + END + rest.split(END, 1)[1]
    else:
        text += f"\n{BEGIN}\n{table}\n{END}\n"
    README.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--materials", default="red_bricks,brown_leather")
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--candidates", default="fast,w0.125-t128-lr2e-4",
                    help=f"comma-separated, from: {', '.join(CANDIDATES)}")
    ap.add_argument("--budgets", default="60,120", help="training seconds at which to evaluate")
    ap.add_argument("--iterations", action="store_true",
                    help="the budgets are iteration counts, not seconds (for a machine shared with other jobs)")
    ap.add_argument("--paper-budget", type=float, default=120.0, help="train the paper preset this long (0: skip)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--readme", action="store_true", help="write the table into benchmarks/README.md")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    budgets = [float(b) for b in args.budgets.split(",")]
    names = [c for c in args.candidates.split(",") if c]

    results = {"size": args.size, "threads": args.threads, "budgets_s": budgets, "iterations": args.iterations,
               "candidates": {n: CANDIDATES[n].to_dict() for n in names}, "materials": {}, "inference_s": {}}
    for mat in args.materials.split(","):
        true = material(mat, args.size, seed=0)
        encoded, _ = flash_photo(true, PAPER_RENDERER, curve="srgb", bits=8, seed=0)
        photo = to_linear(encoded, "srgb")
        exposed = auto_exposure(true, PAPER_RENDERER)
        print(f"{mat} ({args.size}²)", flush=True)
        entry: dict = {"gan": []}
        for method, fn in (("heuristic", heuristic_maps), ("flat", flat_baseline)):
            t = time.perf_counter()
            maps = fn(photo, settings=exposed)
            seconds = time.perf_counter() - t
            entry[method] = {"rmse": novel_rmse(maps, exposed, true, exposed), "seconds": seconds}
            print(f"  {method:22s} {seconds:6.1f} s            rmse {entry[method]['rmse']:.4f}", flush=True)
        for name in names:
            entry["gan"] += run_candidate(name, CANDIDATES[name], photo, true, exposed, budgets, args.iterations)
        if args.paper_budget > 0:
            paper = PAPER.replace(iterations=10**6, preview_every=0, checkpoint_every=0)
            entry["gan"] += run_candidate("paper", paper, photo, true, exposed, [args.paper_budget])
        results["materials"][mat] = entry
    for width in sorted({CANDIDATES[n].network.width for n in names}):
        results["inference_s"][str(width)] = inference_seconds(width)
        print(f"inference 1024² → 2048², width {width}: {results['inference_s'][str(width)]:.1f} s", flush=True)

    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    table = markdown(results)
    print(table)
    if args.readme:
        write_readme(table)


if __name__ == "__main__":
    main()
