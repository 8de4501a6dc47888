"""The glTF and USD exports in real Blender: imported, rendered with Cycles, compared with matforge's renderer.

Blender runs as a Python module (the ``bpy`` wheel) in its own virtual environment, made on first use by
``scripts/blender_env.sh`` (it needs python3.11 or python3.13 and the package registry; without them the
test is skipped and says why). ``scripts/blender_render.py`` imports the file, puts a perspective camera
straight above the quad and a point light beside the axis, and renders on the CPU. matforge renders the
same maps (read back from the exported PNG set) under the same camera and light with the single-scattering
GGX model glTF describes. Blender's point light of power P has radiant intensity P / 4π, so the light that
gives a head-on white Lambertian pixel the value 1 at height z (metres) has P = 4π²z².
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from matforge.export import export_all
from matforge.io.images import read_image
from matforge.io.mapset import read_map_set
from matforge.materials import procedural
from matforge.materials.maps import linear_to_srgb
from matforge.render.flash import RenderSettings, render

REPO = Path(__file__).resolve().parents[2]
SIZE = 128
FOV = 66.0
LIGHT = (0.3, 0.2, 1.2)  # sample units (image width 2); the quad is 1 m wide, so metres = LIGHT / 2
#: The single-scattering GGX / Smith / Schlick model glTF describes, with the light's inverse-square falloff.
GLTF_MODEL = RenderSettings(fov_deg=FOV, light="point", light_position=LIGHT, falloff="inverse_square",
                            distribution="ggx", visibility="smith_exact", fresnel="schlick", diffuse_model="lambert",
                            pixel_centers=True)


@pytest.fixture(scope="module")
def blender_python() -> str:
    run = subprocess.run(["bash", str(REPO / "scripts" / "blender_env.sh")], capture_output=True, text=True,
                         timeout=1200)
    if run.returncode != 0:
        pytest.skip("Blender's bpy wheel could not be installed (scripts/blender_env.sh): "
                    + (run.stderr.strip().splitlines() or ["no output"])[-1])
    return run.stdout.strip().splitlines()[-1]


def _blender(python: str, tmp: Path, file: Path, tag: str) -> tuple[np.ndarray, dict]:
    z_m = LIGHT[2] / 2
    job = {"file": str(file), "out": str(tmp / f"{tag}.exr"), "size": [SIZE, SIZE], "fov_deg": FOV,
           "light_m": [c / 2 for c in LIGHT], "power_w": 4 * math.pi ** 2 * z_m ** 2, "samples": 32,
           "report": str(tmp / f"{tag}.json")}
    (tmp / f"{tag}_job.json").write_text(json.dumps(job))
    run = subprocess.run([python, str(REPO / "scripts" / "blender_render.py"), str(tmp / f"{tag}_job.json")],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    image, _ = read_image(job["out"])
    srgb = linear_to_srgb(torch.from_numpy(image).clamp(0, 1)).numpy() * 255
    return srgb, json.loads(Path(job["report"]).read_text())


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("blender")
    results = {}
    for name in ("brown_leather", "metal_plates"):  # a dielectric with opacity, and a metal
        maps = procedural.preset(name, SIZE)
        export_all(maps, out / name, formats=["png", "gltf", "usd"])
        back, _ = read_map_set(out / name)
        reference = linear_to_srgb(render(back, GLTF_MODEL).clamp(0, 1))[0].permute(1, 2, 0).numpy() * 255
        results[name] = (out / name, reference)
    return results


@pytest.mark.parametrize("fmt", ["gltf", "usd"])
@pytest.mark.parametrize("material", ["brown_leather", "metal_plates"])
def test_blender_render_matches_matforge(blender_python, exported, tmp_path, fmt, material):
    """Cycles' render of the imported file is within 5/255 (mean absolute, sRGB) of matforge's; the quad lies
    flat, facing up; base colour and specular tint read sRGB textures, roughness and normal non-colour ones."""
    folder, reference = exported[material]
    file = folder / ("gltf/material.gltf" if fmt == "gltf" else "usd/material.usda")
    image, report = _blender(blender_python, tmp_path, file, f"{material}_{fmt}")
    error = float(np.abs(image - reference).mean())
    assert error <= 5.0, f"{fmt} {material}: mean abs error {error:.2f}/255"
    assert float(np.abs(image - reference).mean(axis=(0, 1)).max()) <= 6.0  # no channel far off
    assert float(reference.mean()) > 20  # lit: the comparison has something to compare
    (mesh,) = report["objects"]
    assert mesh["normal_z"] == pytest.approx(1.0) and mesh["dimensions"][:2] == pytest.approx([1.0, 1.0])
    (bsdf,) = report["principled"]
    linked = {k: {i["color_space"] for i in v} for k, v in bsdf["linked"].items()}
    assert linked["Base Color"] == {"sRGB"} and linked["Specular Tint"] == {"sRGB"}
    assert linked["Roughness"] == {"Non-Color"} and linked["Normal"] == {"Non-Color"}
    assert bsdf["values"]["IOR"] == pytest.approx(1000.0)
    if fmt == "gltf":
        assert linked["Metallic"] == {"Non-Color"}
