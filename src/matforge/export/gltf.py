"""glTF 2.0 export: the material on a quad, as a ``.gltf`` with PNG textures beside it, or one ``.glb``.

The material is core metal/rough, so that every glTF client (Unity's glTFast, Godot, Unreal's importer)
gets metals and dielectrics right, with KHR_materials_specular and KHR_materials_ior on top, so that
clients that read them (Blender, three.js, Babylon.js) get the captured F0 back exactly:

- ``pbrMetallicRoughness``: ``baseColorTexture`` = the metal/rough base colour (sRGB) and
  ``metallicRoughnessTexture`` = an ORM texture, R = ambient occlusion, G = roughness, B = metallic
  (:mod:`matforge.materials.derived`); glTF's roughness is the perceptual one (GGX alpha = r²), as ours.
- ``occlusionTexture``: the same ORM texture (glTF reads occlusion from R).
- ``normalTexture``: (n + 1) / 2 in the OpenGL convention (+Y up), which glTF requires.
- ``KHR_materials_ior`` with ior = 1000 and ``KHR_materials_specular`` with a ``specularColorTexture``:
  a client computes F0 = m·B + (1 − m)·((ior − 1) / (ior + 1))²·S, and S is chosen so that this is the
  captured F0 (:func:`matforge.materials.derived.dielectric_specular`; for dielectrics, m = 0, B = the
  diffuse albedo and S = F0 / 0.996, the mapping gltf-transform uses).
  ``KHR_materials_pbrSpecularGlossiness`` is archived and not used.
- Opacity, when present, goes into the base colour's alpha with ``alphaMode`` BLEND.
- Height has no glTF slot: it is written beside the ``.gltf`` as a 16-bit PNG (inside a ``.glb`` it
  is left out; take it from the map set).

Differences that remain: glTF weights the diffuse lobe by (1 − F), the paper's model does not.

Geometry: one quad lying as a floor (glTF is +Y up): the XZ plane facing +Y, long side 1 m (the maps'
aspect ratio is kept), the image's top toward −Z, so that Blender (Z up) imports it flat with the image's
top toward +Y. Normals, tangents (w = +1, so the bitangent points to the image's top as glTF's +Y-up
normal maps need) and UVs (glTF's UV origin is the image's top-left corner).
"""

from __future__ import annotations

import base64
import json
import os
from pathlib import Path

import numpy as np
import pygltflib as gl
import torch

from matforge._version import __version__
from matforge.export.pngset import check_single_material
from matforge.io.atomic import atomic_write_bytes, atomic_write_text, ensure_absent
from matforge.io.images import encode_png, write_all, write_png
from matforge.materials.derived import EngineMaps, dielectric_specular, engine_maps
from matforge.materials.maps import MaterialMaps, encode_normal, linear_to_srgb

#: KHR_materials_ior's index of refraction: ((ior - 1) / (ior + 1))² = 0.996, so S ≈ F0 for dielectrics.
IOR = 1000.0
IOR_F0_SCALE = ((IOR - 1.0) / (IOR + 1.0)) ** 2

#: Texture roles and the suffix of their file names.
TEXTURES = ("baseColor", "occlusionRoughnessMetallic", "normal", "specularColor")


def gltf_targets(maps: MaterialMaps, path: str | os.PathLike) -> list[Path]:
    """The paths :func:`write_gltf` would write (a ``.glb`` is one file)."""
    path = Path(path)
    if path.suffix.lower() == ".glb":
        return [path]
    names = [f"{path.stem}_{role}.png" for role in TEXTURES]
    if maps.height is not None:
        names.append(f"{path.stem}_height.png")
    return [path] + [path.with_name(n) for n in names]


def _quad(height: int, width: int) -> list[tuple[np.ndarray, str, int]]:
    """The quad's parts (array, accessor type, buffer-view target)."""
    sx, sz = (0.5, 0.5 * height / width) if width >= height else (0.5 * width / height, 0.5)
    # Vertices: image top-left, top-right, bottom-left, bottom-right; the image's top is toward -Z.
    positions = np.array([[-sx, 0, -sz], [sx, 0, -sz], [-sx, 0, sz], [sx, 0, sz]], dtype=np.float32)
    normals = np.tile(np.array([0, 1, 0], dtype=np.float32), (4, 1))
    tangents = np.tile(np.array([1, 0, 0, 1], dtype=np.float32), (4, 1))  # bitangent = N x T = -Z
    uvs = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=np.float32)
    indices = np.array([2, 3, 1, 2, 1, 0], dtype=np.uint16)  # counter-clockwise seen from +Y
    return [(positions, gl.VEC3, gl.ARRAY_BUFFER), (normals, gl.VEC3, gl.ARRAY_BUFFER),
            (tangents, gl.VEC4, gl.ARRAY_BUFFER), (uvs, gl.VEC2, gl.ARRAY_BUFFER),
            (indices, gl.SCALAR, gl.ELEMENT_ARRAY_BUFFER)]


def _document(maps: MaterialMaps, textures: dict[str, str | bytes], binary: bool) -> tuple[gl.GLTF2, bytes]:
    """The glTF document and its buffer; ``textures`` are URIs, or PNG bytes to embed (``binary``)."""
    _, h, w = maps.shape
    parts = [(a.tobytes(), kind, target, a) for a, kind, target in _quad(h, w)]
    views, accessors, chunks, offset = [], [], [], 0
    for i, (data, kind, target, array) in enumerate(parts):
        views.append(gl.BufferView(buffer=0, byteOffset=offset, byteLength=len(data), target=target))
        accessor = gl.Accessor(bufferView=i, byteOffset=0, count=len(array), type=kind,
                               componentType=gl.UNSIGNED_SHORT if array.dtype == np.uint16 else gl.FLOAT)
        if i == 0:  # POSITION needs its bounds
            accessor.min, accessor.max = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        accessors.append(accessor)
        chunks.append(data)
        offset += len(data)
    images = []
    for role in TEXTURES:
        if binary:
            pad = (-offset) % 4  # buffer views of images start on 4-byte boundaries
            chunks.append(b"\0" * pad)
            offset += pad
            data = textures[role]
            views.append(gl.BufferView(buffer=0, byteOffset=offset, byteLength=len(data)))
            images.append(gl.Image(bufferView=len(views) - 1, mimeType="image/png", name=role))
            chunks.append(data)
            offset += len(data)
        else:
            images.append(gl.Image(uri=textures[role], mimeType="image/png", name=role))
    blob = b"".join(chunks)
    blob += b"\0" * ((-len(blob)) % 4)
    buffer = gl.Buffer(byteLength=len(blob))
    if not binary:
        buffer.uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()

    gl_textures = [gl.Texture(source=i, sampler=0, name=role) for i, role in enumerate(TEXTURES)]
    index = {role: i for i, role in enumerate(TEXTURES)}
    material = gl.Material(
        name="matforge",
        pbrMetallicRoughness=gl.PbrMetallicRoughness(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=1.0, roughnessFactor=1.0,
            baseColorTexture=gl.TextureInfo(index=index["baseColor"]),
            metallicRoughnessTexture=gl.TextureInfo(index=index["occlusionRoughnessMetallic"])),
        occlusionTexture=gl.OcclusionTextureInfo(index=index["occlusionRoughnessMetallic"], strength=1.0),
        normalTexture=gl.NormalMaterialTexture(index=index["normal"], scale=1.0),
        alphaMode=gl.BLEND if maps.opacity is not None else gl.OPAQUE,
        extensions={
            "KHR_materials_specular": {"specularFactor": 1.0, "specularColorFactor": [1.0, 1.0, 1.0],
                                       "specularColorTexture": {"index": index["specularColor"]}},
            "KHR_materials_ior": {"ior": IOR},
        },
    )
    primitive = gl.Primitive(attributes=gl.Attributes(POSITION=0, NORMAL=1, TANGENT=2, TEXCOORD_0=3),
                             indices=4, material=0, mode=gl.TRIANGLES)
    document = gl.GLTF2(
        asset=gl.Asset(version="2.0", generator=f"matforge {__version__}"),
        extensionsUsed=["KHR_materials_specular", "KHR_materials_ior"],
        scene=0, scenes=[gl.Scene(nodes=[0])], nodes=[gl.Node(mesh=0, name="material_quad")],
        meshes=[gl.Mesh(primitives=[primitive], name="material_quad")],
        materials=[material], textures=gl_textures, images=images,
        samplers=[gl.Sampler(magFilter=gl.LINEAR, minFilter=gl.LINEAR_MIPMAP_LINEAR, wrapS=gl.REPEAT, wrapT=gl.REPEAT)],
        buffers=[buffer], bufferViews=views, accessors=accessors,
    )
    return document, blob


def _texture_images(maps: MaterialMaps, engine: EngineMaps) -> dict[str, tuple[torch.Tensor, str, str]]:
    """Role -> (image, colour space, what it holds)."""
    base, metallic, ao = engine.base_color, engine.metallic, engine.ao
    base_srgb = linear_to_srgb(base[0])
    base_color = base_srgb if maps.opacity is None else torch.cat([base_srgb, maps.opacity[0]], dim=0)
    spec = dielectric_specular(maps, base, metallic, IOR_F0_SCALE)
    return {
        "baseColor": (base_color, "srgb", "basecolor" if maps.opacity is None else "basecolor+opacity"),
        "occlusionRoughnessMetallic": (torch.cat([ao[0], maps.roughness[0], metallic[0]], dim=0), "linear",
                                       "ao+roughness+metallic"),
        "normal": (encode_normal(maps.normal[0]), "linear", "normal"),
        "specularColor": (linear_to_srgb(spec[0]), "srgb", "specular"),
    }


def write_gltf(maps: MaterialMaps, path: str | os.PathLike, *, bits: int = 8, periodic: bool = False,
               engine: EngineMaps | None = None, overwrite: bool = False) -> list[dict]:
    """Write ``path`` (a ``.gltf`` with textures beside it, or a self-contained ``.glb``).

    Args:
        maps: a single material (batch size 1).
        bits: bit depth of the textures, 8 (what every glTF client reads) or 16.
        periodic: the maps wrap (tileable results), so the ambient occlusion wraps too.
        engine: the derived maps, when the caller has them (:func:`matforge.materials.derived.engine_maps`).
        overwrite: replace existing files instead of raising :class:`UserError`.

    Returns:
        One dict per file, ``file`` relative to ``path``'s folder, with ``map``, ``format``,
        ``color_space``, ``bit_depth`` and ``channels`` (see :func:`matforge.export.pngset.write_png_set`).
    """
    check_single_material(maps)
    path = Path(path)
    binary = path.suffix.lower() == ".glb"
    ensure_absent(gltf_targets(maps, path), overwrite)
    images = _texture_images(maps, engine or engine_maps(maps, periodic=periodic))
    if binary:
        encoded = dict(zip(TEXTURES, write_all([lambda r=role: encode_png(images[r][0], bits) for role in TEXTURES])))
        document, blob = _document(maps, encoded, binary=True)
        document.set_binary_blob(blob)
        atomic_write_bytes(path, b"".join(document.save_to_bytes()), overwrite)
        return [{"file": path.name, "map": "material", "format": "glb", "bit_depth": bits,
                 "contains": list(TEXTURES)}]
    names = {role: f"{path.stem}_{role}.png" for role in TEXTURES}
    written = []
    write_all([lambda r=role: write_png(path.with_name(names[r]), images[r][0], bits, overwrite=overwrite)
               for role in TEXTURES])
    for role in TEXTURES:
        image, color_space, map_name = images[role]
        entry = {"file": names[role], "map": map_name, "format": "png", "color_space": color_space,
                 "bit_depth": bits, "channels": int(image.shape[0]), "gltf_slot": role}
        if role == "normal":
            entry.update(encoding="(n + 1) / 2", normal_convention="opengl")
        written.append(entry)
    if maps.height is not None:
        height_name = f"{path.stem}_height.png"
        write_png(path.with_name(height_name), maps.height[0], 16, overwrite=overwrite)
        written.append({"file": height_name, "map": "height", "format": "png", "color_space": "linear",
                        "bit_depth": 16, "channels": 1})
    document, _ = _document(maps, names, binary=False)
    text = json.dumps(json.loads(document.to_json()), indent=2) + "\n"
    atomic_write_text(path, text, overwrite)
    written.insert(0, {"file": path.name, "map": "material", "format": "gltf"})
    return written
