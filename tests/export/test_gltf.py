"""Tests for matforge.export.gltf: the glTF loads back with the specular-workflow mapping of conventions.md."""

import base64
import os
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pygltflib
import pytest
import torch

from matforge.errors import UserError
from matforge.export.gltf import IOR, IOR_F0_SCALE, write_gltf
from matforge.io.images import read_image
from matforge.materials.derived import material_ambient_occlusion
from matforge.materials.maps import MaterialMaps, decode_normal, srgb_to_linear

REPO = Path(__file__).resolve().parents[2]
VALIDATE = REPO / "scripts" / "validate_gltf.sh"
NPM_PREFIX = Path(os.environ.get("MATFORGE_NPM_PREFIX", REPO / ".cache" / "npm"))


def _maps(h=32, w=48, seed=0, **extra):
    g = torch.Generator().manual_seed(seed)
    r = lambda c: torch.rand(1, c, h, w, generator=g)  # noqa: E731
    return MaterialMaps(diffuse=r(3), specular=r(1), roughness=r(1), height=r(1), **{k: r(c) for k, c in extra.items()})


def _texture(gltf, path, texture_info):
    uri = gltf.images[gltf.textures[texture_info.index].source].uri
    return torch.from_numpy(read_image(path.parent / uri)[0]).permute(2, 0, 1)[None]


def _accessor(gltf, index):
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    data = base64.b64decode(gltf.buffers[0].uri.split(",", 1)[1])
    dtype = np.uint16 if acc.componentType == pygltflib.UNSIGNED_SHORT else np.float32
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc.type]
    start = view.byteOffset + acc.byteOffset
    return np.frombuffer(data[start : start + view.byteLength], dtype=dtype).reshape(acc.count, width)


def _dielectric(h=32, w=48, seed=0):
    g = torch.Generator().manual_seed(seed)
    r = lambda c, lo=0.0, hi=1.0: lo + (hi - lo) * torch.rand(1, c, h, w, generator=g)  # noqa: E731
    return MaterialMaps(diffuse=r(3, 0.05, 0.9), specular=r(1, 0.02, 0.07), roughness=r(1), height=r(1))


def test_material_fields(tmp_path):
    """Core metal/rough (factors 1) with the ORM texture in MR and occlusion; specular and ior extensions declared."""
    path = tmp_path / "material.gltf"
    files = write_gltf(_maps(), path)
    gltf = pygltflib.GLTF2().load(str(path))
    mat = gltf.materials[0]
    pbr = mat.pbrMetallicRoughness
    assert pbr.metallicFactor == 1.0 and pbr.roughnessFactor == 1.0
    assert {pbr.baseColorTexture.index, pbr.metallicRoughnessTexture.index, mat.normalTexture.index,
            mat.extensions["KHR_materials_specular"]["specularColorTexture"]["index"]} == {0, 1, 2, 3}
    assert mat.occlusionTexture.index == pbr.metallicRoughnessTexture.index
    assert mat.extensions["KHR_materials_ior"] == {"ior": IOR} and IOR == 1000.0
    assert set(gltf.extensionsUsed) == {"KHR_materials_specular", "KHR_materials_ior"}
    assert mat.alphaMode == "OPAQUE"
    assert all((tmp_path / f["file"]).is_file() for f in files)


def _written(maps, tmp_path):
    """The glTF of ``maps`` read back: ``(base colour linear, ORM, specular colour linear, material, gltf, path)``."""
    path = tmp_path / "material.gltf"
    write_gltf(maps, path)
    gltf = pygltflib.GLTF2().load(str(path))
    mat = gltf.materials[0]
    base = srgb_to_linear(_texture(gltf, path, mat.pbrMetallicRoughness.baseColorTexture))
    orm = _texture(gltf, path, mat.pbrMetallicRoughness.metallicRoughnessTexture)
    spec_info = pygltflib.TextureInfo(**mat.extensions["KHR_materials_specular"]["specularColorTexture"])
    return base, orm, srgb_to_linear(_texture(gltf, path, spec_info)), mat, gltf, path


def test_dielectric_texture_contents(tmp_path):
    """A dielectric: base colour = diffuse, metallic 0, ORM's R = AO and G = roughness, specular ≈ F0 / 0.996."""
    maps = _dielectric()
    base, orm, spec, mat, gltf, path = _written(maps, tmp_path)
    step = 1 / 255
    assert (base - maps.diffuse).abs().max() < 2 * step
    assert torch.all(orm[:, 2] == 0)
    assert (orm[:, 1:2] - maps.roughness).abs().max() <= step / 2 + 1e-6
    assert (orm[:, 0:1] - material_ambient_occlusion(maps)).abs().max() <= step / 2 + 1e-6
    assert (IOR_F0_SCALE * spec - maps.specular_rgb()).abs().max() < 2 * step
    normal = decode_normal(_texture(gltf, path, mat.normalTexture))
    assert (normal - maps.normal).abs().max() < 0.02


def test_extension_reader_gets_the_captured_f0_back(tmp_path):
    """On any maps, a KHR_materials_specular reader's F0 = m·B + (1 − m)·0.996·S is the captured F0 where representable."""
    maps = _maps()
    base, orm, s, _, _, _ = _written(maps, tmp_path)
    m = orm[:, 2:3]
    f0 = m * base + (1 - m) * IOR_F0_SCALE * s
    exact_s = (maps.specular_rgb() - m * base) / ((1 - m) * IOR_F0_SCALE).clamp_min(1e-6)
    representable = ((exact_s >= 0) & (exact_s <= 1)).all(dim=1, keepdim=True).expand_as(f0) & (m < 0.9)
    assert representable.float().mean() > 0.5
    assert (f0 - maps.specular_rgb())[representable].abs().max() < 0.02


def test_quad_lies_as_a_floor_with_image_up_tangent_frame(tmp_path):
    """The quad faces +Y (glTF's up); triangles wind counter-clockwise seen from above; UV (0, 0) at the image's
    top-left toward -Z; the bitangent points to the image top."""
    path = tmp_path / "material.gltf"
    write_gltf(_maps(h=32, w=64), path)
    gltf = pygltflib.GLTF2().load(str(path))
    attrs = gltf.meshes[0].primitives[0].attributes
    pos, uv = _accessor(gltf, attrs.POSITION), _accessor(gltf, attrs.TEXCOORD_0)
    normal, tangent = _accessor(gltf, attrs.NORMAL), _accessor(gltf, attrs.TANGENT)
    tris = _accessor(gltf, gltf.meshes[0].primitives[0].indices).reshape(-1, 3)
    assert np.allclose(normal, [0, 1, 0]) and np.allclose(pos[:, 1], 0)
    for a, b, c in tris:
        assert np.cross(pos[b] - pos[a], pos[c] - pos[a])[1] > 0
    assert np.ptp(pos[:, 0]) == pytest.approx(1.0) and np.ptp(pos[:, 2]) == pytest.approx(0.5)  # aspect kept
    top_left = np.argmin(uv[:, 0] + uv[:, 1])
    assert pos[top_left, 0] == pos[:, 0].min() and pos[top_left, 2] == pos[:, 2].min()
    bitangent = np.cross(normal[0], tangent[0, :3]) * tangent[0, 3]
    assert np.allclose(bitangent, [0, 0, -1])  # toward decreasing V = the image's top


def test_glb_is_one_file_with_the_textures_inside(tmp_path):
    """A .glb holds the document and the four PNG textures in its binary chunk; nothing is written beside it."""
    maps = _dielectric()
    path = tmp_path / "m.glb"
    files = write_gltf(maps, path)
    assert [f["file"] for f in files] == ["m.glb"] and sorted(p.name for p in tmp_path.iterdir()) == ["m.glb"]
    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob()
    assert len(gltf.images) == 4 and all(im.uri is None and im.bufferView is not None for im in gltf.images)
    view = gltf.bufferViews[gltf.images[gltf.textures[gltf.materials[0].pbrMetallicRoughness.baseColorTexture.index]
                                        .source].bufferView]
    png = blob[view.byteOffset:view.byteOffset + view.byteLength]
    decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)[..., ::-1] / 255.0
    base = torch.from_numpy(decoded.copy()).permute(2, 0, 1)[None].float()
    assert (srgb_to_linear(base) - maps.diffuse).abs().max() < 2 / 255


def test_opacity_goes_to_base_colour_alpha(tmp_path):
    """With an opacity map the base colour texture has it as alpha and alphaMode is BLEND."""
    maps = _maps(opacity=1)
    path = tmp_path / "m.gltf"
    files = write_gltf(maps, path)
    gltf = pygltflib.GLTF2().load(str(path))
    assert gltf.materials[0].alphaMode == "BLEND"
    _, info = read_image(tmp_path / "m_baseColor.png")
    assert info["had_alpha"]
    assert [f for f in files if f.get("gltf_slot") == "baseColor"][0]["channels"] == 4


def test_refuses_to_overwrite(tmp_path):
    """An existing texture blocks the export before the .gltf is written."""
    (tmp_path / "material_normal.png").write_bytes(b"x")
    with pytest.raises(UserError, match="material_normal.png already exists"):
        write_gltf(_maps(), tmp_path / "material.gltf")
    assert not (tmp_path / "material.gltf").exists()


_HAVE_VALIDATOR = shutil.which("node") is not None and (NPM_PREFIX / "node_modules" / "gltf-validator").is_dir()


@pytest.mark.skipif(not _HAVE_VALIDATOR, reason="needs node and gltf-validator (npm install --prefix .cache/npm gltf-validator)")
@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_khronos_validator_reports_no_errors_or_warnings(tmp_path, suffix):
    """The Khronos glTF validator finds no errors and no warnings in the .gltf and the single-file .glb, and does flag
    a broken .gltf (a missing texture)."""
    path = tmp_path / f"material{suffix}"
    write_gltf(_maps(opacity=1), path)
    run = subprocess.run(["bash", str(VALIDATE), str(path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "errors=0 warnings=0" in run.stdout
    if suffix == ".gltf":
        (tmp_path / "material_normal.png").unlink()
        run = subprocess.run(["bash", str(VALIDATE), str(path)], capture_output=True, text=True, timeout=120)
        assert run.returncode == 1 and "errors=0" not in run.stdout
