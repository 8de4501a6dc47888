"""``manifest.json``: what every exported file is, and everything needed to reproduce it.

A result folder is self-describing: the manifest names each file with its color space, bit depth
and (for normals) convention, and records the renderer settings and the full configuration the
maps were made with, plus the matforge version.
"""

from __future__ import annotations

import datetime
import json
import os
from pathlib import Path

from matforge._version import __version__
from matforge.io.atomic import atomic_write_text
from matforge.io.jsonfile import to_jsonable
from matforge.io.outdir import MANIFEST_NAME


def build_manifest(files: list[dict], config: dict | None = None, renderer=None, extra: dict | None = None) -> dict:
    """The manifest as a dict (see :func:`write_manifest`)."""
    # One convention for the whole folder when there is one; otherwise per file (e.g. a DirectX PNG
    # set beside glTF's OpenGL normal texture).
    per_file = {f["file"]: f["normal_convention"] for f in files if "normal_convention" in f}
    conventions = sorted(set(per_file.values()))
    manifest = {
        "matforge_version": __version__,
        "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "normal_convention": conventions[0] if len(conventions) == 1 else per_file,
        "files": files,
        "renderer": renderer,
        "config": config or {},
    }
    for key, value in (extra or {}).items():
        if key in manifest:
            raise ValueError(f"extra manifest key {key!r} would replace a standard entry")
        manifest[key] = value
    return to_jsonable(manifest)


def write_manifest(out_dir: str | os.PathLike, files: list[dict], config: dict | None = None, renderer=None,
                   extra: dict | None = None, *, overwrite: bool = False) -> Path:
    """Write ``out_dir/manifest.json`` atomically and return its path.

    Args:
        files: entries as returned by the writers (``file`` relative to ``out_dir``, ``map``,
            ``format``, ``color_space``, ``bit_depth``, ...).
        config: the full configuration of the run that made the maps.
        renderer: the renderer settings (a dict or a dataclass such as
            :class:`matforge.render.flash.RenderSettings`).
        extra: more top-level entries (e.g. the photo-preparation record, the physical size).
    """
    manifest = build_manifest(files, config, renderer, extra)
    text = json.dumps(manifest, indent=2, allow_nan=False) + "\n"
    return atomic_write_text(Path(out_dir) / MANIFEST_NAME, text, overwrite)
