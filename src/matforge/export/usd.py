"""USD export: a ``.usda`` with a UsdPreviewSurface material on a quad, textures beside it.

The material uses the specular workflow (``useSpecularWorkflow = 1``):

- ``diffuseColor`` and ``specularColor`` from sRGB textures (``sourceColorSpace = "sRGB"``);
- ``roughness`` (perceptual, as ours) from a raw texture's r;
- ``normal`` from a raw (n + 1) / 2 texture with ``scale = (2, 2, 2, 1)`` and
  ``bias = (-1, -1, -1, 0)``, OpenGL convention: UsdPreviewSurface's tangent frame follows +s and
  +t, and +t points to the image's top;
- ``ior = 1000``: the UsdPreviewSurface specification and Storm take F0 = ``specularColor`` in the
  specular workflow and use ``ior`` only for refraction, but Blender's importer reads ``specularColor``
  as a tint on the F0 of ``ior`` (0.04 at the default 1.5, 25x too weak); at ior 1000 that F0 is 0.996,
  so both readings agree (the glTF export does the same);
- ``occlusion`` from the ambient occlusion derived from the height (raw r);
- ``displacement`` only when asked (``displacement`` = a depth in metres): the height, in [0, 1], is
  scaled to ±depth / 2 around the quad (``scale`` = depth, ``bias`` = −depth / 2). Unasked, the height
  ships beside the file but is not wired: UsdPreviewSurface displacement is in scene units, and the raw
  height would be up to 1 m of relief on the 1 m quad;
- ``opacity`` from the thin-layer opacity (raw r), when present. UsdPreviewSurface has no
  transmittance input; that map ships in the PNG set only.

USD's texture coordinate origin is the image's bottom-left corner, so the quad's bottom-left
vertex has st = (0, 0). The stage is Z-up and the quad lies as a floor in the XY plane facing +Z,
long side 1 m, keeping the maps' aspect ratio, the image's top toward +Y.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from matforge._version import __version__
from matforge.errors import UserError
from matforge.export.pngset import check_single_material
from matforge.io.atomic import atomic_write_text, ensure_absent
from matforge.io.images import check_bits, write_png
from matforge.materials.derived import EngineMaps, material_ambient_occlusion
from matforge.materials.maps import MaterialMaps, encode_normal, linear_to_srgb

if TYPE_CHECKING:  # usd-core is optional (matforge[usd]); imported where it is used
    from pxr import Usd

#: Textures: role -> (map, color space, the UsdUVTexture output used, the UsdPreviewSurface input).
TEXTURES = {
    "diffuse": ("diffuse", "sRGB", "rgb", "diffuseColor"),
    "specular": ("specular", "sRGB", "rgb", "specularColor"),
    "roughness": ("roughness", "raw", "r", "roughness"),
    "normal": ("normal", "raw", "rgb", "normal"),
    "occlusion": ("ao", "raw", "r", "occlusion"),
    "height": ("height", "raw", "r", "displacement"),
    "opacity": ("opacity", "raw", "r", "opacity"),
}

#: UsdPreviewSurface ``ior`` (see the module docstring).
IOR = 1000.0


def _roles(maps: MaterialMaps) -> list[str]:
    def present(name: str) -> bool:
        return name == "ao" or getattr(maps, name) is not None

    return [role for role, (name, *_rest) in TEXTURES.items() if present(name)]


def usd_targets(maps: MaterialMaps, path: str | os.PathLike) -> list[Path]:
    """The paths :func:`write_usd` would write."""
    path = Path(path)
    return [path] + [path.with_name(f"{path.stem}_{role}.png") for role in _roles(maps)]


def _texture_image(maps: MaterialMaps, role: str, periodic: bool, engine: EngineMaps | None):
    if role == "diffuse":
        return linear_to_srgb(maps.diffuse[0])
    if role == "specular":
        return linear_to_srgb(maps.specular_rgb()[0])
    if role == "normal":
        return encode_normal(maps.normal[0])
    if role == "occlusion":
        return (engine.ao if engine is not None else material_ambient_occlusion(maps, periodic=periodic))[0]
    return getattr(maps, role)[0]


#: What to install when the USD library is missing.
USD_HINT = "USD export needs usd-core: pip install 'matforge[usd]' (or leave usd out of --formats)"


def usd_available() -> bool:
    """Whether the USD library (usd-core's ``pxr``) can be imported."""
    import importlib.util

    return importlib.util.find_spec("pxr") is not None


def _pxr():
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt
    except ImportError:
        raise UserError(USD_HINT) from None
    return Gf, Sdf, Usd, UsdGeom, UsdShade, Vt


def _stage(maps: MaterialMaps, names: dict[str, str], displacement: float | None) -> Usd.Stage:
    Gf, Sdf, Usd, UsdGeom, UsdShade, Vt = _pxr()
    _, h, w = maps.shape
    sx, sy = (0.5, 0.5 * h / w) if w >= h else (0.5 * w / h, 0.5)
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.LinearUnits.meters)  # the sample's physical size is unknown
    root = UsdGeom.Xform.Define(stage, "/Root")
    stage.SetDefaultPrim(root.GetPrim())
    stage.GetRootLayer().documentation = f"matforge {__version__} material export"

    mesh = UsdGeom.Mesh.Define(stage, "/Root/Quad")
    # Bottom-left, bottom-right, top-right, top-left: counter-clockwise from +Z.
    corners = [(-sx, -sy), (sx, -sy), (sx, sy), (-sx, sy)]
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(x, y, 0) for x, y in corners]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    mesh.CreateNormalsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0, 1)] * 4))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-sx, -sy, 0), Gf.Vec3f(sx, sy, 0)]))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
    st.Set(Vt.Vec2fArray([Gf.Vec2f(0, 0), Gf.Vec2f(1, 0), Gf.Vec2f(1, 1), Gf.Vec2f(0, 1)]))

    material = UsdShade.Material.Define(stage, "/Root/Material")
    surface = UsdShade.Shader.Define(stage, "/Root/Material/PreviewSurface")
    surface.CreateIdAttr("UsdPreviewSurface")
    surface.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
    surface.CreateInput("ior", Sdf.ValueTypeNames.Float).Set(IOR)
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    wired = dict(names)
    if displacement is None:
        wired.pop("height", None)
    elif "height" in wired:
        material.CreateDisplacementOutput().ConnectToSource(surface.ConnectableAPI(), "displacement")

    reader = UsdShade.Shader.Define(stage, "/Root/Material/stReader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    reader_out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)

    for role, file_name in wired.items():
        _, color_space, output, surface_input = TEXTURES[role]
        tex = UsdShade.Shader.Define(stage, f"/Root/Material/{role}Texture")
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(f"./{file_name}"))
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader_out)
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(color_space)
        tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
        tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
        if role == "normal":
            tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(2, 2, 2, 1))
            tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(-1, -1, -1, 0))
        if role == "height":
            tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(displacement, displacement, displacement, 1))
            tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*(3 * [-displacement / 2]), 0))
        value_type = Sdf.ValueTypeNames.Float3 if output == "rgb" else Sdf.ValueTypeNames.Float
        tex_out = tex.CreateOutput(output, value_type)
        kind = Sdf.ValueTypeNames.Normal3f if role == "normal" else (
            Sdf.ValueTypeNames.Color3f if output == "rgb" else Sdf.ValueTypeNames.Float)
        surface.CreateInput(surface_input, kind).ConnectToSource(tex_out)

    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    return stage


def write_usd(maps: MaterialMaps, path: str | os.PathLike, *, bits: int = 16, displacement: float | None = None,
              periodic: bool = False, engine: EngineMaps | None = None, overwrite: bool = False) -> list[dict]:
    """Write ``path`` (a ``.usda``) and its PNG textures beside it (see the module docstring).

    Args:
        displacement: wire the height to ``displacement`` with this total depth in metres (none: not wired).
        periodic: the maps wrap (tileable results), so the ambient occlusion wraps too.
        engine: the derived maps, when the caller has them (:func:`matforge.materials.derived.engine_maps`).

    Returns:
        One dict per file, ``file`` relative to ``path``'s folder (see
        :func:`matforge.export.pngset.write_png_set`). ``height`` is always 16-bit.
    """
    check_single_material(maps)
    check_bits(bits)
    if displacement is not None and not (0.0 < displacement <= 1.0):
        raise UserError(f"displacement is a depth in metres on the 1 m quad, in (0, 1]; got {displacement}")
    _pxr()  # before any texture is written
    path = Path(path)
    ensure_absent(usd_targets(maps, path), overwrite)
    names = {role: f"{path.stem}_{role}.png" for role in _roles(maps)}
    written = []
    for role, file_name in names.items():
        image = _texture_image(maps, role, periodic, engine)
        depth = 16 if role == "height" else bits
        write_png(path.with_name(file_name), image, depth, overwrite=overwrite)
        entry = {"file": file_name, "map": TEXTURES[role][0], "format": "png",
                 "color_space": "srgb" if TEXTURES[role][1] == "sRGB" else "linear",
                 "bit_depth": depth, "channels": int(image.shape[0])}
        if role != "height" or displacement is not None:
            entry["usd_input"] = TEXTURES[role][3]
        if role == "normal":
            entry.update(encoding="(n + 1) / 2", normal_convention="opengl")
        written.append(entry)
    stage = _stage(maps, names, displacement)  # held: the root layer is released with the stage
    atomic_write_text(path, stage.GetRootLayer().ExportToString(), overwrite)
    written.insert(0, {"file": path.name, "map": "material", "format": "usda"})
    return written
