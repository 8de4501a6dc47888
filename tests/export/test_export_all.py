"""Tests for matforge.export.export_all: a result folder with every requested format and a manifest describing it."""

import json

import pytest
import torch

from matforge.errors import UserError
from matforge.export import export_all
from matforge.materials.maps import MaterialMaps
from matforge.render.flash import RenderSettings


def _maps(h=16, w=16):
    g = torch.Generator().manual_seed(0)
    r = lambda c: torch.rand(1, c, h, w, generator=g)  # noqa: E731
    return MaterialMaps(diffuse=r(3), specular=r(3), roughness=r(1), height=r(1))


def test_all_formats_and_manifest(tmp_path):
    """Every format is written; the manifest lists every file (paths relative, all existing) with its settings."""
    out = tmp_path / "result"
    written = export_all(_maps(), out, ["png", "exr", "gltf", "usd", "preview"], normal_convention="directx",
                         config={"iterations": 20000}, renderer_settings=RenderSettings(), extra={"photo": "a.jpg"})
    assert set(written) == {"png", "exr", "gltf", "usd", "preview", "manifest"}
    assert (out / "gltf" / "material.gltf").is_file() and (out / "usd" / "material.usda").is_file()
    manifest = json.loads((out / "manifest.json").read_text())
    listed = {f["file"] for f in manifest["files"]}
    on_disk = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} - {"manifest.json"}
    assert listed == on_disk
    assert all(p.is_file() for paths in written.values() for p in paths)
    assert manifest["normal_convention"]["normal_directx.png"] == "directx"
    assert manifest["normal_convention"]["gltf/material_normal.png"] == "opengl"
    assert manifest["config"] == {"iterations": 20000} and manifest["photo"] == "a.jpg"
    assert manifest["size_px"] == [16, 16] and manifest["renderer"]["fov_deg"] == 66.0


def test_existing_output_refused_before_anything_is_written(tmp_path):
    """If any target (here the USD file) exists, nothing is written; overwrite=True replaces it."""
    (tmp_path / "usd").mkdir()
    (tmp_path / "usd" / "material.usda").write_text("old")
    with pytest.raises(UserError, match="material.usda already exists"):
        export_all(_maps(), tmp_path, ["png", "usd"])
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["material.usda", "usd"]
    export_all(_maps(), tmp_path, ["png", "usd"], overwrite=True)
    assert (tmp_path / "usd" / "material.usda").read_text().startswith("#usda 1.0")


def test_bad_options(tmp_path):
    """Unknown formats and bit depths, and an output path that is a file, raise UserError."""
    with pytest.raises(UserError, match=r"unknown format\(s\) fbx"):
        export_all(_maps(), tmp_path, ["png", "fbx"])
    with pytest.raises(UserError, match="8 or 16"):
        export_all(_maps(), tmp_path, ["png"], bits=32)
    (tmp_path / "f").write_text("x")
    with pytest.raises(UserError, match="is a file"):
        export_all(_maps(), tmp_path / "f", ["png"])
