"""Tests for matforge.export.presets: each engine preset's files have the channel layout its table says."""

import cv2
import numpy as np
import pytest
import torch

from matforge.export import export_all
from matforge.export.presets import PRESETS
from matforge.io.images import read_image
from matforge.materials import procedural
from matforge.materials.derived import engine_maps
from matforge.materials.maps import decode_normal, linear_to_srgb, opengl_to_directx

TOL = 1.5 / 65535 + 1e-6  # 16-bit files


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    maps = procedural.preset("metal_plates", 64)  # metals and dielectric mortar: metallic varies
    out = tmp_path_factory.mktemp("presets")
    export_all(maps, out, formats=["png"], name="plates_01", presets=list(PRESETS))
    return maps, engine_maps(maps), out


def _read(path):
    """The file's channels as stored (alpha included), in [0, 1], and read_image's info."""
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    raw = raw[..., None] if raw.ndim == 2 else raw[..., [2, 1, 0, 3][:raw.shape[2]]]
    array = raw.astype(np.float32) / np.iinfo(raw.dtype).max
    return torch.from_numpy(array).permute(2, 0, 1)[None], read_image(path)[1]


def _expect(maps, engine, source, convention="opengl"):
    normal = maps.normal if convention == "opengl" else opengl_to_directx(maps.normal)
    return {"basecolor": linear_to_srgb(engine.base_color), "specular": linear_to_srgb(maps.specular_rgb()),
            "normal": (normal + 1) / 2, "roughness": maps.roughness, "smoothness": 1 - maps.roughness,
            "metallic": engine.metallic, "ao": engine.ao, "one": torch.ones_like(maps.roughness),
            "height": maps.height}[source]


LAYOUTS = {
    "unreal": {"BaseColor": ("basecolor",), "Normal": ("normal",), "ORM": ("ao", "roughness", "metallic"),
               "Height": ("height",)},
    "unity-urp": {"BaseMap": ("basecolor",), "MetallicSmoothness": ("metallic", "metallic", "metallic", "smoothness"),
                  "Normal": ("normal",), "Occlusion": ("ao",), "Height": ("height",)},
    "unity-hdrp": {"BaseMap": ("basecolor",), "MaskMap": ("metallic", "ao", "one", "smoothness"),
                   "Normal": ("normal",), "Height": ("height",)},
    "godot": {"albedo": ("basecolor",), "orm": ("ao", "roughness", "metallic"), "normal": ("normal",),
              "height": ("height",)},
    "blender": {"basecolor": ("basecolor",), "metallic": ("metallic",), "roughness": ("roughness",),
                "normal": ("normal",), "height": ("height",), "ao": ("ao",), "specular": ("specular",)},
}
CONVENTION = {"unreal": "directx"}


@pytest.mark.parametrize("preset", list(LAYOUTS))
def test_preset_files_hold_the_documented_channels(result, preset):
    """Every file of the preset exists with the engine's name and holds, channel by channel, what the table says."""
    maps, engine, out = result
    files = sorted(p.name for p in (out / preset).iterdir())
    assert files == sorted(f"plates_01_{suffix}.png" for suffix in LAYOUTS[preset])
    for suffix, sources in LAYOUTS[preset].items():
        image, info = _read(out / preset / f"plates_01_{suffix}.png")
        assert info["bit_depth"] == 16
        if len(sources) == 1 and sources[0] in ("basecolor", "specular", "normal"):
            expected = _expect(maps, engine, sources[0], CONVENTION.get(preset, "opengl"))
            if sources[0] == "basecolor" and maps.opacity is not None:  # opacity rides in alpha
                expected = torch.cat([expected, maps.opacity], dim=1)
        else:
            expected = torch.cat([_expect(maps, engine, s) for s in sources], dim=1)
        assert image.shape[1] == expected.shape[1], (preset, suffix)
        assert (image - expected).abs().max() <= TOL, (preset, suffix)
    assert float(engine.metallic.max()) > 0.9 and float(engine.metallic.min()) < 0.1  # the layout test bites


def test_unreal_normal_is_directx_and_manifest_lists_layouts(result):
    """Unreal's normal has green flipped from Blender's; the manifest names each channel of the ORM."""
    import json

    maps, _, out = result
    ue, _ = _read(out / "unreal" / "plates_01_Normal.png")
    bl, _ = _read(out / "blender" / "plates_01_normal.png")
    assert torch.allclose(ue[:, 1], 1 - bl[:, 1], atol=2 / 65535)
    assert (decode_normal(bl) - maps.normal).abs().max() < 1e-3
    entries = {e["file"]: e for e in json.loads((out / "manifest.json").read_text())["files"]}
    assert entries["unreal/plates_01_ORM.png"]["layout"] == {"R": "ao", "G": "roughness", "B": "metallic"}
    assert entries["unreal/plates_01_Normal.png"]["normal_convention"] == "directx"


def test_gltf_preset_writes_glb_and_gltf(result):
    """The gltf preset holds a single-file GLB and a .gltf with its textures."""
    _, _, out = result
    names = {p.name for p in (out / "gltf").iterdir()}
    assert {"plates_01.glb", "plates_01.gltf", "plates_01_baseColor.png"} <= names
    assert np.frombuffer((out / "gltf" / "plates_01.glb").read_bytes()[:4], np.uint8).tobytes() == b"glTF"
