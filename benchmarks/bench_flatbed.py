"""Benchmark: a trained flatbed model on held-out simulated scans, against constant baselines.

Each held-out material (the families in turn, seeds never used for training data) is scanned by a
random scanner and estimated with :func:`matforge.methods.flatbed.infer.estimate` (8-fold TTA). The
baseline predicts a flat normal and, for each other map, the held-out set's own mean value (an oracle
constant a model must beat). Reported, per material and as means over the materials
(:mod:`matforge.eval.flatbed`):

- per-map errors: the mean angular error of the normals (degrees) and the MAE and RMSE of albedo
  (linear), specular, roughness, opacity and transmittance;
- render errors: RMSE (sRGB) and LPIPS-AlexNet between renders of the estimated and the true maps under
  the evaluation lamps, reflection only (BRDF), back-lit only (BTDF) and both (BSDF);
- cross-scanner spread: ``--spread-materials`` materials each scanned by ``--spread-scanners`` scanners
  (the named models of :data:`~matforge.methods.flatbed.scanners.SCANNERS` first, then random ones),
  the per-pixel spread of the estimates across scanners (normals: mean angle to the mean normal, in
  degrees; other maps: standard deviation) next to the spread of the scans and the mean error.

    .venv/bin/python -m matforge.methods.flatbed.train --out /tmp/fb --preset small
    .venv/bin/python benchmarks/bench_flatbed.py --model /tmp/fb/model.safetensors --json /tmp/fb/bench.json

Without ``--model`` the shipped model is evaluated. The JSON records the checkpoint's path and SHA-256
and the arguments, so a result can be re-run from its own file.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps
from matforge.eval.flatbed import KINDS, SCALAR_MAPS, render_metrics, scanner_spread
from matforge.methods.flatbed.families import ALL_FAMILIES, generate_material
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import file_sha256, load_model
from matforge.methods.flatbed.scanners import SCANNERS, directional_scan, random_scanner


def constant_baseline(truths: list[MaterialMaps]) -> list[MaterialMaps]:
    """For each truth, a flat normal and every other map at its mean over all ``truths`` (one scalar per map)."""
    means = {name: sum(float(getattr(t, name).mean()) for t in truths) / len(truths) for name in SCALAR_MAPS}
    out = []
    for t in truths:
        normal = torch.zeros_like(t.normal)
        normal[:, 2] = 1.0
        out.append(MaterialMaps(normal=normal, **{n: torch.full_like(getattr(t, n), v) for n, v in means.items()}))
    return out


def mean_of(rows: list[dict]) -> dict[str, float]:
    """Key-wise mean of metric dicts (their float entries)."""
    keys = [k for k, v in rows[0].items() if isinstance(v, float)]
    return {k: sum(r[k] for r in rows) / len(rows) for k in keys}


def spread_scanners(k: int, gen: torch.Generator) -> list:
    """The first ``k`` named scanners, then random ones."""
    named = list(SCANNERS.values())[:k]
    return named + [random_scanner(gen, f"random_{i}") for i in range(k - len(named))]


def print_tables(result: dict) -> None:
    model, base = result["render"]["model"], result["render"]["baseline"]
    print(f"per-map errors, mean over {result['materials']} held-out materials")
    print(f"{'metric':<22}{'model':>10}{'baseline':>10}")
    for k in [k for k in model if "/" in k and k.split("/")[0] not in KINDS]:
        print(f"{k:<22}{model[k]:>10.4f}{base[k]:>10.4f}")
    print("\nrender errors (sRGB RMSE, LPIPS-AlexNet)")
    print(f"{'renders':<10}{'model rmse':>12}{'lpips':>9}{'base rmse':>12}{'lpips':>9}")
    for kind in KINDS:
        print(f"{kind:<10}{model[f'{kind}/rmse_srgb']:>12.4f}{model[f'{kind}/lpips']:>9.4f}"
              f"{base[f'{kind}/rmse_srgb']:>12.4f}{base[f'{kind}/lpips']:>9.4f}")
    print("\nper material: model / baseline")
    print(f"{'#':<4}{'family':<10}" + "".join(f"{kind + ' rmse':>18}{kind + ' lpips':>18}" for kind in KINDS))
    for i, row in enumerate(result["per_material"]):
        m, b = row["model"], row["baseline"]
        cells = "".join(f"{m[f'{k}/{q}']:>9.4f}/{b[f'{k}/{q}']:<8.4f}" for k in KINDS for q in ("rmse_srgb", "lpips"))
        print(f"{i:<4}{row['family']:<10}{cells}")
    if result.get("note"):
        print(f"\nnote: {result['note']}")
    spread = result.get("spread")
    if spread:
        print(f"\ncross-scanner spread: {spread['materials']} materials x {len(spread['scanners'])} scanners "
              f"({', '.join(spread['scanners'])})")
        print(f"{'map':<16}{'spread':>10}{'mean error':>12}  (normal: degrees; others: std / MAE)")
        s, e = spread["mean"]["spread"], spread["mean"]["error"]
        print(f"{'scan':<16}{s['scan']:>10.4f}")
        print(f"{'normal (deg)':<16}{s['normal']:>10.4f}{e['normal/deg']:>12.4f}")
        for name in SCALAR_MAPS:
            print(f"{name:<16}{s[name]:>10.4f}{e[f'{name}/mae']:>12.4f}")


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", help="a model.safetensors or its run folder (default: the shipped model)")
    p.add_argument("--materials", type=int, default=16)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--seed", type=int, default=10**6)
    p.add_argument("--no-tta", action="store_true")
    p.add_argument("--spread-materials", type=int, default=4, help="materials of the cross-scanner spread (0: skip)")
    p.add_argument("--spread-scanners", type=int, default=5, help="scanners per material (at least 2)")
    p.add_argument("--json", help="also write the results to this file")
    a = p.parse_args(argv)
    if a.materials < 1 or (a.spread_materials > 0 and a.spread_scanners < 2):
        p.error("need at least one material, and at least two scanners for the spread")

    model = load_model(a.model)
    gen = torch.Generator().manual_seed(a.seed)
    truths, preds, scanners, seconds = [], [], [], 0.0
    for i in range(a.materials):
        maps = generate_material(ALL_FAMILIES[i % len(ALL_FAMILIES)], a.size, a.seed + i)
        scanner = random_scanner(gen)
        scan = directional_scan(maps, scanner)
        t = time.perf_counter()
        est, _ = estimate(model, scan, tta=not a.no_tta)
        seconds += time.perf_counter() - t
        truths.append(maps)
        preds.append(est)
        scanners.append(scanner.to_dict())

    rows = []
    for truth, est, base, scanner in zip(truths, preds, constant_baseline(truths), scanners):
        rows.append({"family": truth.extra["family"], "seed": truth.extra["seed"], "scanner": scanner,
                     "model": render_metrics(est, truth), "baseline": render_metrics(base, truth)})
    render = {who: mean_of([r[who] for r in rows]) for who in ("model", "baseline")}
    # The summary of the first version of this benchmark (normal degrees, MAE per map), kept for comparisons.
    legacy = {who: {"normal_deg": render[who]["normal/deg"], **{n: render[who][f"{n}/mae"] for n in SCALAR_MAPS}}
              for who in ("model", "baseline")}
    digest = file_sha256(Path(model.path))
    result = {"checkpoint": {"path": str(model.path), "sha256": digest}, "args": vars(a),
              "materials": a.materials, "size": a.size, "tta": not a.no_tta,
              "seconds_per_scan": seconds / a.materials, **legacy, "render": render, "per_material": rows,
              "note": rows[0]["model"].get("note")}

    if a.spread_materials > 0:
        sgen = torch.Generator().manual_seed(a.seed + 1)
        chosen = spread_scanners(a.spread_scanners, sgen)
        per = []
        for i in range(a.spread_materials):
            family = ALL_FAMILIES[i % len(ALL_FAMILIES)]
            maps = generate_material(family, a.size, a.seed + i)
            per.append({"family": family, "seed": a.seed + i,
                        **scanner_spread(model, maps, chosen, tta=not a.no_tta)})
        result["spread"] = {"materials": a.spread_materials, "scanners": [s.name for s in chosen],
                            "scanner_settings": [s.to_dict() for s in chosen], "per_material": per,
                            "mean": {k: mean_of([r[k] for r in per]) for k in ("spread", "error")}}

    print(f"checkpoint {result['checkpoint']['path']} (sha256 {digest[:12]})")
    print_tables(result)
    text = json.dumps(result)
    print(text)
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    try:
        main()
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
