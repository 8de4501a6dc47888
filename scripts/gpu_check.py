"""GPU check of the EGSR 2020 per-photo GAN training on a CUDA machine, in one call; run it through gpu_check.sh.

1. Agreement: the paper preset for a few iterations on the CPU and on CUDA (TF32 off for this part),
   same seed and photo: every logged loss must agree within ``--tol``.
2. Speed and memory: the paper preset for ``--iterations`` iterations on CUDA after a warm-up, for
   each of ``--variants`` (fp32 = float32 with cuDNN's default TF32 convolutions, bf16 = autocast,
   cl = channels_last, compile = torch.compile): it/s, the projected time of 20,000 iterations and
   ``torch.cuda.max_memory_allocated``.
3. A learning curve: the paper preset (the fastest variant of step 2) trained for ``--curve-iterations``
   on a simulated flash photo of a procedural material with known maps; every ``--curve-every``
   iterations the generator's maps of the centre candidate tile are rendered under the novel lights of
   the benchmark and compared with the true maps' renders (sRGB RMSE), beside the heuristic's error.
4. The full ``train()`` path on CUDA (checkpoints, previews, model files, resume) for a few iterations.
5. The flatbed 2025 model (``matforge train-scan --preset paper``): ``--flatbed-steps`` steps of each stage
   (delighting CycleGAN, then the estimator on its outputs) on a small simulated data set, s/step and
   ``torch.cuda.max_memory_allocated`` per stage, and the projected time of the paper's batch-46 steps.

``--dry-run`` runs all five on the CPU with tiny sizes (the networks at 1/8 width, 32 px tiles, a few
iterations), so CI checks that the script works end to end and prints what it would print on a GPU.

Prints a summary and writes ``gpu_check.json``, the preview and the training curves to ``--out``
(default: $OUT when set, else ./gpu-check). Exit status 1 when the agreement check fails.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch

from matforge.eval.metrics import render_errors
from matforge.materials.maps import MaterialMaps
from matforge.simulation.photo import auto_exposure, flash_photo, to_linear
from matforge.materials.procedural import preset as material
from matforge.methods.egsr2020.config import PAPER, TrainConfig
from matforge.methods.egsr2020.networks import NetworkConfig
from matforge.methods.egsr2020.train import Trainer, centre_crop, maps_from_outputs, train
from matforge.methods.heuristic import heuristic_maps
from matforge.render.flash import PAPER as PAPER_RENDERER

#: The dry run's stand-in for the paper preset: its schedule and losses, tiny networks and tiles.
DRY = PAPER.replace(network=NetworkConfig(width=0.125), tile=32)

VARIANTS = {
    "fp32": {},
    "bf16": {"autocast": "bf16"},
    "bf16-cl": {"autocast": "bf16", "channels_last": True},
    "fp32-cl": {"channels_last": True},
    "bf16-cl-compile": {"autocast": "bf16", "channels_last": True, "compile": True},
}


def photo(side: int, name: str = "red_bricks") -> torch.Tensor:
    """A simulated flash photo (paper renderer, sRGB 8-bit) of a procedural material, linearised."""
    encoded, _ = flash_photo(material(name, side, seed=0), PAPER_RENDERER, curve="srgb", bits=8, seed=0)
    return to_linear(encoded, "srgb")


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def agreement(x: torch.Tensor, base: TrainConfig, iterations: int, tol: float, device: torch.device) -> dict:
    """Losses of a short paper run on the CPU and on ``device`` (TF32 off), and their largest difference."""
    cudnn_tf32, matmul_tf32 = torch.backends.cudnn.allow_tf32, torch.backends.cuda.matmul.allow_tf32
    torch.backends.cudnn.allow_tf32 = torch.backends.cuda.matmul.allow_tf32 = False
    try:
        cfg = base.replace(iterations=iterations, log_every=1, preview_every=0, checkpoint_every=0)
        runs = {dev: train(x, cfg, progress=False, device=dev).history for dev in ("cpu", device.type)}
    finally:
        torch.backends.cudnn.allow_tf32, torch.backends.cuda.matmul.allow_tf32 = cudnn_tf32, matmul_tf32
    other = device.type
    diff = max(abs(a - b) for k in runs["cpu"] for a, b in zip(runs["cpu"][k], runs[other][k]))
    return {"iterations": iterations, "max_abs_loss_diff": diff, "tolerance": tol, "ok": diff <= tol,
            "cpu": runs["cpu"], other: runs[other]}


def speed(x: torch.Tensor, cfg: TrainConfig, iterations: int, warmup: int, device: torch.device) -> dict:
    """Seconds per iteration (after ``warmup``) and peak allocated GPU memory of ``cfg`` on ``device``."""
    trainer = Trainer(x, cfg, device)
    for _ in range(warmup):
        trainer.iteration()
    sync(device)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    t = time.perf_counter()
    for _ in range(iterations):
        losses = trainer.iteration()
    sync(device)
    s = (time.perf_counter() - t) / iterations
    memory = torch.cuda.max_memory_allocated() / 2**30 if device.type == "cuda" else float("nan")
    return {"s_per_it": s, "it_per_s": 1.0 / s, "projected_20000_h": s * 20000 / 3600,
            "max_memory_allocated_gib": memory, "last_losses": [float(v) for v in losses.cpu()]}


def learning_curve(cfg: TrainConfig, side: int, iterations: int, every: int, device: torch.device) -> dict:
    """Novel-light render error of the generator's maps of the centre candidate tile over the iterations."""
    truth = material("brown_leather", side, seed=1)
    encoded, _ = flash_photo(truth, PAPER_RENDERER, curve="srgb", bits=8, seed=1)
    x = to_linear(encoded, "srgb")
    exposed = auto_exposure(truth, PAPER_RENDERER)  # the photo's exposure, so renders are on its scale
    trainer = Trainer(x, cfg.replace(iterations=iterations), device)
    t = cfg.tile
    top, left = (side - t) // 2, (side - t) // 2
    tile_truth = truth.crop(top, left, t, t)
    heur = heuristic_maps(x, settings=PAPER_RENDERER).crop(top, left, t, t)
    heuristic = render_errors(heur, tile_truth, exposed, lpips_net=None)["mean/rmse_srgb"]
    points = []
    start = time.perf_counter()
    for i in range(iterations + 1):
        if i % every == 0 or i == iterations:
            with torch.no_grad():
                x_c = centre_crop(centre_crop(trainer.photo, t), cfg.input_size)
                hr, ds = trainer.generator.decode(trainer.generator.encode(x_c))
                diffuse, specular, roughness, normal = maps_from_outputs(hr.float(), ds.float())
            maps = MaterialMaps(diffuse=diffuse, specular=specular, roughness=roughness, normal=normal).to("cpu")
            err = render_errors(maps, tile_truth, exposed, lpips_net=None)["mean/rmse_srgb"]
            points.append({"iteration": i, "rmse_srgb": err, "seconds": time.perf_counter() - start})
            print(f"  learning curve: iteration {i:6d}: novel-light RMSE {err:.4f} (heuristic {heuristic:.4f}) "
                  f"[{time.perf_counter() - start:.0f} s]", flush=True)
        if i < iterations:
            trainer.iteration()
    return {"material": "brown_leather (seed 1)", "tile": t, "heuristic_rmse_srgb": heuristic, "points": points}


def full_path(x: torch.Tensor, base: TrainConfig, out: Path, device: torch.device) -> dict:
    """train() with checkpoints and previews, then a resume that extends the run."""
    work = Path(tempfile.mkdtemp(prefix="gpu_check_"))
    cfg = base.replace(iterations=40, preview_every=20, checkpoint_every=20, log_every=10)
    first = train(x, cfg, out_dir=work, progress=False, device=device)
    second = train(x, cfg.replace(iterations=60), out_dir=work, progress=False, device=device, resume=True)
    for name in ("preview.png", "training_curves.png", "model.json"):
        shutil.copy(work / name, out / name)
    result = {"first": first.status, "resumed": second.status, "iterations": second.iteration,
              "history_length": len(second.history["loss_d"]), "files": sorted(p.name for p in work.iterdir())}
    shutil.rmtree(work)
    return result


def flatbed(device: torch.device, steps: int, dry_run: bool, out: Path) -> dict:
    """Step 5 of the module docstring: both flatbed stages for ``steps`` steps on ``device``."""
    import dataclasses

    from matforge.methods.flatbed import ddp
    from matforge.methods.flatbed.config import preset
    from matforge.methods.flatbed.data import generate_dataset
    from matforge.methods.flatbed.train import train as train_stage

    from matforge.perceptual.weights import weight_path

    name = "small" if dry_run else "paper"
    cfgs = {s: preset(name, s, steps=steps, checkpoint_every=0, log_every=1, workers=0) for s in ("delighting",
                                                                                                  "estimator")}
    style = weight_path("alex").is_file()
    if not style:  # the LPIPS style loss needs weights this machine may not have; time the rest
        cfgs = {s: c.replace(losses=dataclasses.replace(c.losses, style=0.0)) for s, c in cfgs.items()}
    data_cfg = dataclasses.replace(cfgs["delighting"].data, materials=4 if dry_run else 16,
                                   size=max(cfgs["delighting"].augment.crop, 64 if dry_run else 256), shard_size=8)
    root = out / "flatbed"
    data = root / "data"
    if not (data / "index.json").is_file():
        generate_dataset(data, data_cfg, overwrite=True)
    ctx = ddp.DistContext(device=device)
    result = {"preset": name, "style_loss": style}
    for stage, cfg in cfgs.items():
        if (root / stage).exists():
            shutil.rmtree(root / stage)
        if device.type == "cuda":
            torch.cuda.reset_peak_memory_stats()
        sync(device)
        t = time.perf_counter()
        run = train_stage(cfg, data, root / stage, ctx=ctx, delighting=root / "delighting")
        sync(device)
        seconds = (time.perf_counter() - t) / steps
        result[stage] = {"s_per_step": seconds, "batch": cfg.batch, "loss_first": run.history[0]["loss_g"],
                         "loss_last": run.history[-1]["loss_g"],
                         "projected_100k_h": seconds * 100_000 / 3600,
                         "max_memory_allocated_gib": (torch.cuda.max_memory_allocated() / 2**30
                                                      if device.type == "cuda" else None)}
    return result


def default_capture(side: int, device: torch.device) -> dict:
    """The default capture's fit (stationary, learned relief prior) on the CPU and on ``device``: largest map
    difference and both wall times."""
    from matforge.methods.stationary import StationaryConfig, stationary_maps

    x = photo(side, "brown_leather")
    out = {}
    for dev in (torch.device("cpu"), device):
        sync(dev)
        t = time.perf_counter()
        m = stationary_maps(x.to(dev), config=StationaryConfig(iterations=50))
        sync(dev)
        out[dev.type] = (m, time.perf_counter() - t)
    (a, ta), (b, tb) = out["cpu"], out[device.type]
    diff = max(float((getattr(a, k) - getattr(b, k).cpu()).abs().max()) for k in ("diffuse", "normal", "height"))
    return {"side": side, "max_map_diff": diff, "cpu_s": ta, f"{device.type}_s": tb}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--iterations", type=int, default=300, help="timed paper iterations per variant")
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--variants", default="fp32,bf16,bf16-cl,bf16-cl-compile",
                    help=f"comma-separated, from {', '.join(VARIANTS)}")
    ap.add_argument("--compare-iterations", type=int, default=2, help="paper iterations run on CPU and CUDA")
    ap.add_argument("--tol", type=float, default=2e-3, help="largest allowed CPU/CUDA loss difference")
    ap.add_argument("--photo-size", type=int, default=1024)
    ap.add_argument("--curve-iterations", type=int, default=3000, help="paper iterations of the learning curve")
    ap.add_argument("--curve-every", type=int, default=250)
    ap.add_argument("--flatbed-steps", type=int, default=50, help="steps of each flatbed stage (paper preset)")
    ap.add_argument("--dry-run", action="store_true", help="everything on the CPU with tiny sizes (for CI)")
    ap.add_argument("--out", type=Path, default=Path(os.environ.get("OUT", "gpu-check")))
    args = ap.parse_args()
    if args.dry_run:
        device, base = torch.device("cpu"), DRY
        args.iterations, args.warmup, args.photo_size = min(args.iterations, 3), min(args.warmup, 1), 96
        args.curve_iterations, args.curve_every, args.compare_iterations = min(args.curve_iterations, 4), 2, 1
        args.variants = "fp32,bf16"
        args.flatbed_steps = min(args.flatbed_steps, 2)
    elif torch.cuda.is_available():
        device, base = torch.device("cuda"), PAPER
    else:
        print("no CUDA device: run this on a machine with an NVIDIA GPU (or pass --dry-run)", file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"torch": torch.__version__, "dry_run": args.dry_run, "cpu_threads": torch.get_num_threads()}
    if device.type == "cuda":
        props = torch.cuda.get_device_properties(0)
        summary.update(device=props.name, capability=list(torch.cuda.get_device_capability()))
        print(f"torch {torch.__version__}, {props.name}, {props.total_memory / 2**30:.0f} GiB, "
              f"{torch.get_num_threads()} CPU threads", flush=True)
    else:
        summary["device"] = "cpu (dry run)"
        print(f"torch {torch.__version__}, CPU dry run (tiny networks and tiles; figures are not the paper "
              "preset's)", flush=True)
    x = photo(args.photo_size)

    t = time.perf_counter()
    summary["agreement"] = agree = agreement(photo(2 * base.tile), base, args.compare_iterations, args.tol, device)
    print(f"CPU vs {device.type}, {agree['iterations']} paper iterations: largest loss difference "
          f"{agree['max_abs_loss_diff']:.2e} (tolerance {args.tol:g}): {'OK' if agree['ok'] else 'FAILED'} "
          f"[{time.perf_counter() - t:.0f} s]", flush=True)

    summary["speed"] = {}
    for name in [v for v in args.variants.split(",") if v]:
        r = speed(x, base.replace(**VARIANTS[name]), args.iterations, args.warmup, device)
        summary["speed"][name] = r
        print(f"paper preset, {name:16s}: {r['it_per_s']:6.2f} it/s ({r['s_per_it'] * 1000:.1f} ms/it), "
              f"20,000 iterations in {r['projected_20000_h'] * 60:.1f} min, max_memory_allocated "
              f"{r['max_memory_allocated_gib']:.2f} GiB", flush=True)
    fastest = min(summary["speed"], key=lambda k: summary["speed"][k]["s_per_it"])

    print(f"learning curve ({fastest}, {args.curve_iterations} iterations):", flush=True)
    summary["learning_curve"] = learning_curve(base.replace(**VARIANTS[fastest]), 2 * base.tile + base.tile // 2,
                                               args.curve_iterations, args.curve_every, device)

    summary["train_path"] = full_path(x, base, args.out, device)
    print(f"train() on {device.type} with checkpoints and resume: {summary['train_path']}", flush=True)
    summary["default_capture"] = dc = default_capture(min(args.photo_size, 512), device)
    print(f"default capture fit (50 steps, {dc['side']} px) CPU vs {device.type}: largest map difference "
          f"{dc['max_map_diff']:.2e}; {dc['cpu_s']:.1f} s vs {dc[device.type + '_s']:.1f} s", flush=True)
    summary["flatbed"] = fb = flatbed(device, args.flatbed_steps, args.dry_run, args.out)
    for stage in ("delighting", "estimator"):
        r = fb[stage]
        memory = f", max_memory_allocated {r['max_memory_allocated_gib']:.2f} GiB" if r["max_memory_allocated_gib"] else ""
        print(f"flatbed {fb['preset']} preset, {stage}: {r['s_per_step']:.3f} s/step at batch {r['batch']} "
              f"(100,000 steps in {r['projected_100k_h']:.1f} h){memory}; loss {r['loss_first']:.3f} -> "
              f"{r['loss_last']:.3f}", flush=True)
    (args.out / "gpu_check.json").write_text(json.dumps(summary, indent=2) + "\n")
    return 0 if agree["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
