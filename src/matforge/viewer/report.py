"""The per-capture report: one static ``report.html`` with its images in ``report_files/`` beside it.

It shows the input photo and the prepared crop, every recovered map, the relit renders, the training
curves, the timings, the metrics (when there are any) and the full configuration, so a result can be
judged and reproduced from its folder alone. Images are 8-bit PNG previews: colour (photos, renders,
diffuse, specular, transmittance) sRGB-encoded, data maps (roughness, height, opacity) linear, normals
(n + 1) / 2 OpenGL. The exported maps themselves are the export's files, not these.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
from pathlib import Path
from urllib.parse import quote

import numpy as np
import torch

from matforge._version import __version__
from matforge.errors import UserError
from matforge.export.manifest import to_jsonable
from matforge.io.atomic import atomic_write_text
from matforge.io.images import read_photo_tensor, write_png
from matforge.materials.maps import MaterialMaps, encode_normal, linear_to_srgb

REPORT_NAME = "report.html"
ASSETS_DIR = "report_files"

#: How each map is made viewable, and what its caption says about it.
_MAP_PREVIEWS = {
    "diffuse": (linear_to_srgb, "sRGB"),
    "specular": (linear_to_srgb, "sRGB"),
    "roughness": (lambda t: t, "linear, α = r²"),
    "normal": (encode_normal, "(n + 1) / 2, OpenGL +Y up"),
    "height": (lambda t: t, "linear"),
    "transmittance": (linear_to_srgb, "sRGB"),
    "opacity": (lambda t: t, "linear"),
}

_STYLE = """
body { font: 14px/1.45 system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; padding: 0 1em; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.8em; border-bottom: 1px solid #ddd; }
.grid { display: flex; flex-wrap: wrap; gap: 1em; }
figure { margin: 0; width: 260px; } figure img { width: 100%; image-rendering: auto; border: 1px solid #ccc; }
figure.wide { width: 100%; max-width: 900px; }
figcaption { font-size: 0.9em; color: #555; }
table { border-collapse: collapse; } td, th { padding: 0.2em 0.8em; border-bottom: 1px solid #eee; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
pre { background: #f6f6f6; padding: 1em; overflow: auto; }
"""


def _slug(name: str) -> str:
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("._")
    return slug or "image"


def _seconds(s: float) -> str:
    s = float(s)
    if s < 60:
        return f"{s:.2f} s"
    minutes, rest = divmod(s, 60)
    if minutes < 60:
        return f"{int(minutes)} min {rest:.0f} s"
    hours, minutes = divmod(minutes, 60)
    return f"{int(hours)} h {int(minutes)} min"


def _number(value) -> str:
    if isinstance(value, (int, float, np.generic)) and not isinstance(value, bool):
        return f"{float(value):.4g}"
    return str(value)


class _Assets:
    """Writes preview images into ``report_files/`` under unique names and returns their hrefs."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.folder = out_dir / ASSETS_DIR
        self.used: set[str] = set()

    def _target(self, name: str) -> Path:
        stem, n = _slug(name), 1
        candidate = f"{stem}.png"
        while candidate in self.used:
            n += 1
            candidate = f"{stem}_{n}.png"
        self.used.add(candidate)
        return self.folder / candidate

    def href(self, path: Path) -> str:
        return quote(path.relative_to(self.out_dir).as_posix())

    def image(self, name: str, encoded: torch.Tensor) -> str:
        """Write an encoded (display-ready) ``(1, C, H, W)`` image in [0, 1]."""
        target = self._target(name)
        write_png(target, encoded, bits=8, overwrite=True)
        return self.href(target)

    def photo(self, name: str, photo: torch.Tensor | str | os.PathLike) -> str:
        """A linear photo tensor, or an image file read as a photo, as an sRGB preview."""
        if not isinstance(photo, torch.Tensor):
            photo, _ = read_photo_tensor(photo)
        return self.image(name, linear_to_srgb(photo))

    def file(self, path: str | os.PathLike) -> str:
        """An existing PNG: referenced in place inside the report's folder, else copied beside it."""
        path = Path(path)
        resolved, root = path.resolve(), self.out_dir.resolve()
        if resolved.is_relative_to(root):
            return quote(resolved.relative_to(root).as_posix())
        target = self._target(path.stem)
        self.folder.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
        return self.href(target)


def _figure(href: str, caption: str, wide: bool = False) -> str:
    cls = ' class="wide"' if wide else ""
    cap = html.escape(caption)
    return f'<figure{cls}><a href="{href}"><img src="{href}" alt="{cap}" loading="lazy"></a><figcaption>{cap}</figcaption></figure>'


def _table(rows: list[tuple[str, str]], head: tuple[str, str]) -> str:
    body = "".join(f"<tr><td>{html.escape(k)}</td><td class=\"num\">{html.escape(v)}</td></tr>" for k, v in rows)
    return f"<table><thead><tr><th>{head[0]}</th><th>{head[1]}</th></tr></thead><tbody>{body}</tbody></table>"


def imprint_plot(path: Path, maps: MaterialMaps) -> Path:
    """The radial profile of every map around the highlight (mean and local contrast, each over its
    ring 0.30 S - 0.45 S), with the disc and ring of the flash-imprint score shaded: a map of the
    material is flat here, a map that carries the flash bends near r = 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from matforge.eval.metrics import IMPRINT_DISC, IMPRINT_FLOOR, IMPRINT_RING, radial_profiles

    prof = radial_profiles(maps)
    r = np.asarray(prof["radius"])
    ring = (r >= IMPRINT_RING[0]) & (r < IMPRINT_RING[1])
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), dpi=100)
    for name, p in prof.items():
        if name == "radius":
            continue
        for ax, key, floor in ((axes[0], "mean", 0.0), (axes[1], "contrast", IMPRINT_FLOOR)):
            v = np.asarray(p[key]) + floor
            ref = v[ring].mean() if ring.any() and abs(v[ring].mean()) > 1e-12 else 1.0
            ax.plot(r, v / ref, label=name)
    for ax, title in zip(axes, ("mean / ring mean", "local contrast / ring contrast")):
        ax.axvspan(0, IMPRINT_DISC, color="#f4c7c3", alpha=0.5, lw=0)
        ax.axvspan(*IMPRINT_RING, color="#c8e6c9", alpha=0.5, lw=0)
        ax.axhspan(0.85, 1.15, color="#eeeeee", lw=0)
        ax.set_xlabel("distance from the highlight (short sides)")
        ax.set_title(title, fontsize=10)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def write_report(out_dir: str | os.PathLike, *,
                 photo: torch.Tensor | str | os.PathLike | None,
                 prepared: torch.Tensor | str | os.PathLike | None,
                 maps: MaterialMaps | None,
                 renders: dict[str, torch.Tensor],
                 curves_png: str | os.PathLike | None,
                 timings: dict[str, float],
                 config: dict,
                 metrics: dict | None = None) -> Path:
    """Write ``out_dir/report.html`` and its preview images in ``out_dir/report_files/``.

    Args:
        photo: the input photo, a linear ``(1, 3, H, W)`` tensor or its file.
        prepared: the prepared (cropped, resized) photo the method saw, linear ``(1, 3, H, W)``.
        maps: the recovered maps (batch 1).
        renders: ``{name: linear (1, 3, H, W) render}``, e.g. relit under other lights.
        curves_png: the training-curves plot, if the method trained.
        timings: ``{stage: seconds}`` of disjoint stages, and optionally ``total_s``, the run's wall clock.
        config: the full configuration of the capture, shown as JSON (converted as the manifest's,
            :func:`matforge.export.manifest.to_jsonable`).
        metrics: ``{name: value}`` when the capture was evaluated.

    Returns:
        The path of ``report.html`` (replaced atomically if it exists).
    """
    if curves_png is not None and not Path(curves_png).is_file():
        raise UserError(f"training curves image {curves_png} does not exist; write it before the report")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    assets = _Assets(out_dir)
    sections: list[str] = []

    inputs = []
    if photo is not None:
        inputs.append(_figure(assets.photo("photo", photo), "input photo"))
    if prepared is not None:
        inputs.append(_figure(assets.photo("prepared", prepared), "prepared crop (what the method saw)"))
    if inputs:
        sections.append("<h2>Input</h2><div class=\"grid\">" + "".join(inputs) + "</div>")

    if maps is not None:
        figures = []
        for name, tensor in maps.items():
            encode, meaning = _MAP_PREVIEWS[name]
            figures.append(_figure(assets.image(f"map_{name}", encode(tensor)), f"{name} ({meaning})"))
        _, h, w = maps.shape
        sections.append(f"<h2>Maps</h2><p>{w}×{h} pixels</p><div class=\"grid\">" + "".join(figures) + "</div>")

    if maps is not None and min(maps.shape[1:]) >= 32:
        plot = imprint_plot(assets._target("imprint_profiles"), maps)
        scores = (config.get("scores") or {}).get("result", {}) if isinstance(config, dict) else {}
        rows = [(k.removeprefix("imprint/"), _number(v)) for k, v in scores.items() if k.startswith("imprint/")]
        rows += [(k, _number(v)) for k, v in scores.items() if k.startswith("seam/")]
        sections.append("<h2>Flash imprint and seams</h2><p>Each map's mean and local contrast around the flash "
                        "highlight, over the same in a ring 0.30–0.45 short sides away: a map of the material "
                        "stays within ±0.15 (grey band); a seam score near 1 tiles without a visible seam.</p>"
                        + _figure(assets.href(plot), "radial profiles around the highlight", wide=True)
                        + (_table(rows, ("score", "value")) if rows else ""))

    if renders:
        figures = [_figure(assets.image(f"render_{name}", linear_to_srgb(img)), str(name))
                   for name, img in renders.items()]
        sections.append("<h2>Relit renders</h2><div class=\"grid\">" + "".join(figures) + "</div>")

    if curves_png is not None:
        sections.append("<h2>Training curves</h2>" + _figure(assets.file(curves_png), "training curves", wide=True))

    if timings:
        # Stages are disjoint; the run's own wall-clock total (``total_s``, which also holds the gaps
        # between stages) is stated once, never added to the stages again.
        stages = {k: float(v) for k, v in timings.items() if k != "total_s"}
        rows = [(str(k).removesuffix("_s"), _seconds(v)) for k, v in stages.items()]
        rows.append(("total", _seconds(float(timings.get("total_s", sum(stages.values()))))))
        sections.append("<h2>Timings</h2>" + _table(rows, ("stage", "time")))

    if metrics:
        sections.append("<h2>Metrics</h2>" + _table([(str(k), _number(v)) for k, v in metrics.items()],
                                                    ("metric", "value")))

    config_text = json.dumps(to_jsonable(config, "config"), indent=2, allow_nan=False)
    sections.append(f"<h2>Configuration</h2><pre id=\"config\">{html.escape(config_text)}</pre>")

    page = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        f"<title>matforge capture report</title><style>{_STYLE}</style></head><body>"
        f"<h1>matforge capture report</h1><p>matforge {html.escape(__version__)}</p>"
        + "\n".join(sections)
        + "\n</body></html>\n"
    )
    return atomic_write_text(out_dir / REPORT_NAME, page, overwrite=True)
