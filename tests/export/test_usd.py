"""Tests for matforge.export.usd: the UsdPreviewSurface network matches conventions.md and passes USD's validators."""

import pytest
import torch
from pxr import Gf, Usd, UsdGeom, UsdShade, UsdValidation

from matforge.errors import UserError
from matforge.export.usd import write_usd
from matforge.io.images import read_image
from matforge.materials.maps import MaterialMaps, decode_normal


def _maps(h=32, w=48, seed=0, **extra):
    g = torch.Generator().manual_seed(seed)
    r = lambda c: torch.rand(1, c, h, w, generator=g)  # noqa: E731
    return MaterialMaps(diffuse=r(3), specular=r(1), roughness=r(1), height=r(1), **{k: r(c) for k, c in extra.items()})


def _source(shader_input):
    """(texture shader, its file, its output name) feeding a surface input."""
    (source,) = shader_input.GetConnectedSources()[0]
    tex = UsdShade.Shader(source.source.GetPrim())
    return tex, tex.GetInput("file").Get().path, source.sourceName


@pytest.fixture
def exported(tmp_path):
    maps = _maps(opacity=1)
    path = tmp_path / "material.usda"
    files = write_usd(maps, path)
    return maps, path, files, Usd.Stage.Open(str(path))


def test_preview_surface_inputs_and_color_spaces(exported):
    """Specular workflow on, ior 1000; each input is fed by the right texture, output and color space; normal has
    scale 2, bias -1; the height ships beside the file but is not wired to displacement unless asked."""
    _, path, _, stage = exported
    surface = UsdShade.Shader(stage.GetPrimAtPath("/Root/Material/PreviewSurface"))
    assert surface.GetIdAttr().Get() == "UsdPreviewSurface"
    assert surface.GetInput("useSpecularWorkflow").Get() == 1
    assert surface.GetInput("ior").Get() == 1000.0
    assert not surface.GetInput("displacement") and (path.parent / "material_height.png").is_file()
    assert not UsdShade.Material(stage.GetPrimAtPath("/Root/Material")).GetDisplacementOutput().HasConnectedSource()
    expected = {"diffuseColor": ("material_diffuse.png", "rgb", "sRGB"),
                "specularColor": ("material_specular.png", "rgb", "sRGB"),
                "roughness": ("material_roughness.png", "r", "raw"),
                "normal": ("material_normal.png", "rgb", "raw"),
                "occlusion": ("material_occlusion.png", "r", "raw"),
                "opacity": ("material_opacity.png", "r", "raw")}
    for name, (file, output, color_space) in expected.items():
        tex, asset, source_name = _source(surface.GetInput(name))
        assert asset == f"./{file}" and (path.parent / file).is_file()
        assert source_name == output
        assert tex.GetInput("sourceColorSpace").Get() == color_space
        st_source = tex.GetInput("st").GetConnectedSources()[0][0]
        assert UsdShade.Shader(st_source.source.GetPrim()).GetInput("varname").Get() == "st"
    normal_tex, _, _ = _source(surface.GetInput("normal"))
    assert normal_tex.GetInput("scale").Get() == Gf.Vec4f(2, 2, 2, 1)
    assert normal_tex.GetInput("bias").Get() == Gf.Vec4f(-1, -1, -1, 0)


def test_displacement_when_asked_is_scaled_to_the_depth(tmp_path):
    """--displacement 0.01 wires the height with scale 0.01 and bias -0.005 (±5 mm around the quad); out of range refused."""
    maps = _maps()
    path = tmp_path / "m.usda"
    write_usd(maps, path, displacement=0.01)
    stage = Usd.Stage.Open(str(path))
    surface = UsdShade.Shader(stage.GetPrimAtPath("/Root/Material/PreviewSurface"))
    tex, asset, output = _source(surface.GetInput("displacement"))
    assert asset == "./m_height.png" and output == "r"
    assert tex.GetInput("scale").Get()[0] == pytest.approx(0.01) and tex.GetInput("bias").Get()[0] == pytest.approx(-0.005)
    assert UsdShade.Material(stage.GetPrimAtPath("/Root/Material")).GetDisplacementOutput().HasConnectedSource()
    with pytest.raises(UserError, match="displacement"):
        write_usd(maps, tmp_path / "x" / "m.usda", displacement=2.0)


def test_mesh_binding_and_st_orientation(exported):
    """The quad is bound to the material; st = (0, 0) sits at its bottom-left corner (USD's texture origin); the
    stage is Z-up, so the quad (XY plane, facing +Z) lies as a floor."""
    _, _, _, stage = exported
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Root/Quad"))
    material, _ = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()
    assert material.GetPath() == "/Root/Material"
    points = mesh.GetPointsAttr().Get()
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st").Get()
    origin = [i for i, uv in enumerate(st) if uv == Gf.Vec2f(0, 0)][0]
    assert points[origin][0] == min(p[0] for p in points) and points[origin][1] == min(p[1] for p in points)
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    assert {p[2] for p in points} == {0.0} and tuple(mesh.GetNormalsAttr().Get()[0]) == (0, 0, 1)


def test_textures_hold_the_maps(exported, tmp_path):
    """The normal texture decodes to the OpenGL normals; with bits=8 the height texture stays 16-bit."""
    maps, path, _, _ = exported
    normal = torch.from_numpy(read_image(path.parent / "material_normal.png")[0]).permute(2, 0, 1)[None]
    assert (decode_normal(normal) - maps.normal).abs().max() < 1e-3
    write_usd(maps, tmp_path / "eight" / "m.usda", bits=8)
    assert read_image(tmp_path / "eight" / "m_roughness.png")[1]["bit_depth"] == 8
    assert read_image(tmp_path / "eight" / "m_height.png")[1]["bit_depth"] == 16


def test_usd_validators_report_no_issues(exported, tmp_path):
    """USD's own validators (shader Sdr compliance, normal-map texture rules, stage metadata, ...) report nothing,
    not even a warning, with and without displacement."""
    maps, _, _, stage = exported
    write_usd(maps, tmp_path / "d" / "m.usda", displacement=0.01)
    registry = UsdValidation.ValidationRegistry()
    for s in (stage, Usd.Stage.Open(str(tmp_path / "d" / "m.usda"))):
        issues = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators()).Validate(s)
        assert [(str(e.GetType()), e.GetMessage()) for e in issues] == []


def test_refuses_to_overwrite(exported):
    """Exporting again into the same place raises UserError."""
    maps, path, _, _ = exported
    with pytest.raises(UserError, match="already exists"):
        write_usd(maps, path)
