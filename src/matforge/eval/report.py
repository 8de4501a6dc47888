"""Writing a benchmark run (:mod:`matforge.eval.bench`): ``results.json``, ``report.md`` and figures.

- ``results.json``: ``{"meta": ..., "records": [...]}``, the run's options, machine and cases, and one
  record per (case, method, budget) with its metrics (``null`` where a metric does not apply or its
  weights are missing). Rewritten after every case, so a run that stops keeps what it did.
- ``report.md``: the mean of each metric per method (over the cases where it succeeded), then one
  table per material, then the failures with their errors.
- ``figures/<case>.png``: per material, a row for the truth and one per result: the photo (truth row)
  or the result's re-render under the photo's flash, the diffuse (sRGB), specular, roughness and
  normal maps, and renders under each novel condition of
  :data:`matforge.simulation.photo.NOVEL_CONDITIONS`. A 2x synthesis is shown whole (its scored
  centre crop outlined when the crop was the reading scored); the renders are of the scored maps.
- ``figures/quality_vs_time.png``: with several budgets, mean render RMSE, SSIM, LPIPS and SWD of the
  learned methods against their budget, the learning-free methods as horizontal lines.

Figures use matplotlib's Agg canvas only (no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from matforge.io.atomic import atomic_path, atomic_write_text
from matforge.io.jsonfile import write_json
from matforge.materials.maps import MaterialMaps, encode_normal, linear_to_srgb
from matforge.render.flash import render
from matforge.simulation.photo import NOVEL_CONDITIONS, render_novel

RESULTS_NAME = "results.json"
REPORT_NAME = "report.md"
FIGURES_DIR = "figures"
CURVES_NAME = "quality_vs_time.png"

#: Report columns: (metric key, header, decimals). A column appears when some record has its key.
COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("diffuse_rmse_srgb", "diffuse RMSE", 4),
    ("specular_rmse", "specular RMSE", 4),
    ("roughness_rmse", "roughness RMSE", 4),
    ("normal_mean_deg", "normal °", 2),
    ("diffuse_ncc", "diffuse NCC", 3),
    ("mean/rmse_srgb", "render RMSE", 4),
    ("mean/ssim", "render SSIM", 4),
    ("mean/lpips", "render LPIPS", 4),
    ("swd_vgg", "SWD", 4),
    ("gram_vgg", "Gram", 4),
    ("truth_consistency", "consistency vs truth", 3),
    ("synthesis_consistency", "synthesis consistency", 3),
    ("seam", "seam", 3),
    ("seam/max", "worst seam", 3),
    ("imprint/max", "worst imprint", 2),
    ("imprint_vs_truth", "imprint vs truth's", 2),
    ("imprint/diffuse/contrast", "imprint diffuse", 2),
    ("imprint/specular/contrast", "imprint specular", 2),
    ("imprint/roughness/contrast", "imprint roughness", 2),
    ("imprint/height/contrast", "imprint height", 2),
)

#: Metrics drawn against the budget, and whether lower is better.
CURVE_METRICS: tuple[tuple[str, str], ...] = (("mean/rmse_srgb", "render RMSE ↓"), ("mean/ssim", "render SSIM ↑"),
                                              ("mean/lpips", "render LPIPS ↓"), ("swd_vgg", "SWD ↓"))


# ---------------------------------------------------------------------------------------------
# results.json
# ---------------------------------------------------------------------------------------------
def write_results(folder: Path, meta: dict, records: list[dict]) -> Path:
    """``results.json`` in ``folder`` (atomically replaced)."""
    return write_json(Path(folder) / RESULTS_NAME, {"meta": meta, "records": records}, indent=1, nonfinite="null")


# ---------------------------------------------------------------------------------------------
# report.md
# ---------------------------------------------------------------------------------------------
def run_label(record: dict) -> str:
    """``method`` or ``method @ 120 s``."""
    return record["method"] if record["budget"] is None else f"{record['method']} @ {record['budget']:g} s"


def _runs(records: list[dict]) -> list[tuple[str, float | None]]:
    """(method, budget) pairs in first-seen order."""
    seen: dict[tuple[str, float | None], None] = {}
    for r in records:
        seen.setdefault((r["method"], r["budget"]), None)
    return list(seen)


def mean_metrics(records: list[dict]) -> dict[str, float | None]:
    """Mean of each metric over the successful ``records`` (``None`` where no record has a value)."""
    keys = {k for r in records if r["status"] == "ok" for k in r["metrics"]}
    out: dict[str, float | None] = {}
    for k in sorted(keys):
        vals = [r["metrics"][k] for r in records if r["status"] == "ok" and r["metrics"].get(k) is not None]
        out[k] = sum(vals) / len(vals) if vals else None
    return out


def _fmt(value, decimals: int) -> str:
    return "n/a" if value is None else f"{value:.{decimals}f}"


def _columns(records: list[dict]) -> list[tuple[str, str, int]]:
    present = {k for r in records if r["status"] == "ok" for k in r["metrics"]}
    return [c for c in COLUMNS if c[0] in present]


def _mean_iterations(group: list[dict]) -> str:
    its = [r["info"]["iterations"] for r in group if r["status"] == "ok" and "iterations" in r["info"]]
    return f"{sum(its) / len(its):.0f}" if its else "–"


def mean_table(records: list[dict]) -> str:
    """Markdown table of the mean metrics per (method, budget)."""
    cols = _columns(records)
    head = ["method", "ok", "failed", "iterations", *[c[1] for c in cols], "seconds"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method, budget in _runs(records):
        group = [r for r in records if r["method"] == method and r["budget"] == budget]
        ok = [r for r in group if r["status"] == "ok"]
        means = mean_metrics(group)
        secs = sum(r["seconds"] for r in ok) / len(ok) if ok else None
        row = [run_label(group[0]), str(len(ok)), str(len(group) - len(ok)), _mean_iterations(group),
               *[_fmt(means.get(k), d) for k, _, d in cols], _fmt(secs, 1)]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def _scored_as(record: dict) -> str:
    """Which maps the pixel-aligned metrics saw: the result as is, a reading of a 2x result, or none."""
    if "aligned_by" in record["info"]:
        return record["info"]["aligned_by"]
    return "as is" if "diffuse_rmse_srgb" in record["metrics"] else "–"


def case_table(records: list[dict]) -> str:
    """Markdown table of one case's records."""
    cols = _columns(records)
    head = ["method", "iterations", "scored", *[c[1] for c in cols], "seconds"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in records:
        if r["status"] != "ok":
            lines.append("| " + " | ".join([run_label(r), "failed", "–", *["–"] * len(cols), "–"]) + " |")
            continue
        its = str(r["info"].get("iterations", "–"))
        row = [run_label(r), its, _scored_as(r), *[_fmt(r["metrics"].get(k), d) for k, _, d in cols],
               _fmt(r["seconds"], 1)]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


NOTES = """\
Notes:
- Pixel-aligned metrics (map errors, render RMSE/SSIM/LPIPS under the novel lights and view) of a 2x
  GAN result are taken on a photo-sized reading of its maps: the centre crop (where a converged
  generator places the photo, at the photo's scale) or the 2x area-average (early in training the
  output is the photo's layout enlarged 2x), whichever correlates better with the photo's guessed
  diffuse map (no truth used; `aligned_by` in results.json). `diffuse NCC` (correlation of the
  scored diffuse luminance with the truth's) shows whether it lines up (≈ 1) or only resembles the
  photo (≈ 0). SWD, Gram (VGG16 features of renders under four directional lights), consistency vs
  truth (cross-map copula, 1 = maps depend on each other as the truth's do, 0 = as if made
  separately) and seam (1 = tiles without a seam) compare the whole result with the truth.
  Synthesis consistency compares it with the maps it was synthesised from (brute force and joint
  quilt: the heuristic's 1x maps; the GAN: its photo-sized reading, and when that is the centre
  crop the centre is left out), so it scores synthesis alone; n/a for 1x methods and where fewer
  than two maps vary.
- GAN diffuse and specular maps are divided by the simulated photo's exposure factor 2^e before
  scoring (the baselines know it from their render settings).
- Wall-clock budgets: on a shared machine a budget buys fewer iterations than on an idle one; see
  the iterations column. Learned methods stop at their budget or their preset's iterations.
- RMSE, normal error, LPIPS, SWD, Gram: lower is better; SSIM, NCC, consistencies: higher is better."""


def report_markdown(meta: dict, records: list[dict]) -> str:
    """The whole ``report.md``."""
    m = meta["machine"]
    lines = [f"# Benchmark: suite `{meta['suite']}`", "",
             f"- command: `{meta['command']}`",
             f"- date: {m['date']}",
             f"- machine: {m['cpu_model']}, {m['nproc']} CPU core(s) available, {m['torch_threads']} torch "
             f"threads, torch {m['torch']}" + (f", GPU {m['gpu']}" if "gpu" in m else ""),
             f"- cases: {len(meta['cases'])}; methods: {', '.join(meta['methods'])}; budgets: "
             + ", ".join("preset length" if b is None else f"{b:g} s" for b in meta["budgets"])]
    if "seconds" in meta:
        lines.append(f"- total run time: {meta['seconds'] / 60:.1f} min")
    if meta["lpips"] is None:
        lines.append(f"- LPIPS: n/a (AlexNet/LPIPS weights missing; {meta['weights_hint']})")
    if not meta["vgg"]:
        lines.append(f"- SWD / Gram: n/a (VGG16 weights missing; {meta['weights_hint']})")
    lines += ["", "Methods:", ""] + [f"- `{n}`: {d}" for n, d in meta["method_descriptions"].items()]
    lines += ["", NOTES, "", "## Mean per method", "", mean_table(records), "", "## Per material", ""]
    for case in meta["cases"]:
        group = [r for r in records if r["case"] == case["name"]]
        if not group:
            continue
        seam = case["truth_seam"]
        truth_seam = f", truth seam {sum(seam.values()) / len(seam):.3f}" if seam else ""
        lines += [f"### {case['name']}", "",
                  f"{case['size'][1]}x{case['size'][0]} px, exposure {case['exposure']:+.2f} stops{truth_seam}; "
                  f"{case['licence']}; figure: `{FIGURES_DIR}/{case['name']}.png`", "", case_table(group), ""]
    failed = [r for r in records if r["status"] != "ok"]
    if failed:
        lines += ["## Failures", ""] + [f"- {r['case']} · {run_label(r)}: {r['error']}" for r in failed] + [""]
    return "\n".join(lines)


def write_all(folder: Path, meta: dict, records: list[dict]) -> None:
    """``results.json``, ``report.md`` and, with several budgets, the quality-vs-time figure."""
    folder = Path(folder)
    write_results(folder, meta, records)
    atomic_write_text(folder / REPORT_NAME, report_markdown(meta, records), overwrite=True)
    if len(meta["budgets"]) > 1:
        quality_vs_time(folder / FIGURES_DIR / CURVES_NAME, records)


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------
def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> None:
    with atomic_path(path, overwrite=True) as tmp:
        fig.savefig(tmp, format="png", dpi=90)


def _image(x: torch.Tensor) -> np.ndarray:
    """``(1, C, H, W)`` display values in [0, 1] as an ``H x W x 3`` array."""
    x = x[0].detach().float().clamp(0.0, 1.0)
    if x.shape[0] == 1:
        x = x.expand(3, -1, -1)
    return x.permute(1, 2, 0).cpu().numpy()


def _map_images(maps: MaterialMaps) -> list[np.ndarray]:
    return [_image(linear_to_srgb(maps.diffuse)), _image(maps.specular), _image(maps.roughness),
            _image(encode_normal(maps.normal))]


def _render_images(maps: MaterialMaps, settings) -> list[np.ndarray]:
    with torch.no_grad():
        flash = render(maps, settings)
        novel = render_novel(maps, settings)
    return [_image(linear_to_srgb(flash))] + [_image(linear_to_srgb(r)) for r in novel.values()]


def material_figure(path: Path, case, results: dict) -> Path:
    """The grid of ``case`` (module docstring); ``results`` maps a row label to a
    :class:`matforge.eval.bench.Result`."""
    from matplotlib.patches import Rectangle

    titles = ["photo / flash render", "diffuse", "specular", "roughness", "normal"] + [c.name for c in NOVEL_CONDITIONS]
    rows: list[tuple[str, list[np.ndarray | None], tuple[int, int] | None]] = []
    h, w = case.photo.shape[-2:]
    photo = _image(linear_to_srgb(case.photo))
    if case.maps is not None:
        renders = _render_images(case.maps, case.settings)
        rows.append(("truth", [photo, *_map_images(case.maps), *renders[1:]], None))
    else:
        rows.append(("photo", [photo] + [None] * (len(titles) - 1), None))
    for label, result in results.items():
        _, rh, rw = result.maps.shape
        renders = _render_images(result.aligned, case.settings) if result.aligned is not None else None
        flash = renders[0] if renders is not None else _render_images(result.maps, case.settings)[0]
        novel = renders[1:] if renders is not None else [None] * len(NOVEL_CONDITIONS)
        crop = ((rh - h) // 2, (rw - w) // 2) if result.info.get("aligned_by") == "centre-crop" else None
        rows.append((label, [flash, *_map_images(result.maps), *novel], crop))
    fig = _figure(1.5 * len(titles), 1.55 * len(rows) + 0.3)
    axes = fig.subplots(len(rows), len(titles), squeeze=False)
    for i, (label, images, crop) in enumerate(rows):
        for j, img in enumerate(images):
            ax = axes[i][j]
            ax.set_xticks([])
            ax.set_yticks([])
            if img is None:
                ax.set_axis_off()
                continue
            ax.imshow(img, interpolation="nearest")
            if crop is not None and 1 <= j <= 4:
                ax.add_patch(Rectangle((crop[1] - 0.5, crop[0] - 0.5), w, h, fill=False, ec="yellow", lw=0.8))
            if i == 0:
                ax.set_title(titles[j], fontsize=7)
            if j == 0:
                ax.set_ylabel(label, fontsize=7)
    fig.suptitle(case.name, fontsize=9)
    _save(fig, path)
    return path


def quality_vs_time(path: Path, records: list[dict]) -> Path:
    """Mean metrics of learned methods against their budget; learning-free methods as lines."""
    metrics = [(k, t) for k, t in CURVE_METRICS
               if any(r["status"] == "ok" and r["metrics"].get(k) is not None for r in records)]
    fig = _figure(3.6 * max(len(metrics), 1), 3.0)
    axes = fig.subplots(1, max(len(metrics), 1), squeeze=False)[0]
    methods = list(dict.fromkeys(r["method"] for r in records))
    colours = {m: f"C{i % 10}" for i, m in enumerate(methods)}
    for ax, (key, title) in zip(axes, metrics):
        for method in methods:
            group = [r for r in records if r["method"] == method]
            budgets = sorted({r["budget"] for r in group if r["budget"] is not None})
            if budgets:
                ys = [mean_metrics([r for r in group if r["budget"] == b]).get(key) for b in budgets]
                pts = [(b, y) for b, y in zip(budgets, ys) if y is not None]
                if pts:
                    ax.plot(*zip(*pts), marker="o", color=colours[method], label=method)
            else:
                y = mean_metrics(group).get(key)
                if y is not None:
                    ax.axhline(y, ls="--", lw=1, color=colours[method], label=method)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("training budget per capture (s)")
    if metrics:
        axes[0].legend(fontsize=7)
    _save(fig, path)
    return path
