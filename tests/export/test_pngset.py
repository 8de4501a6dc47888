"""Tests for matforge.export.pngset: the map set reads back in the conventions its manifest entries claim."""

import numpy as np
import pytest
import torch

from matforge.errors import UserError
from matforge.export.pngset import write_png_set
from matforge.io.images import read_image
from matforge.materials.maps import MaterialMaps, decode_normal, srgb_to_linear


def _maps(h=32, w=24, batch=1, seed=0, **extra):
    g = torch.Generator().manual_seed(seed)
    r = lambda c: torch.rand(batch, c, h, w, generator=g)  # noqa: E731
    return MaterialMaps(diffuse=r(3), specular=r(1), roughness=r(1), height=r(1), **{k: r(c) for k, c in extra.items()})


def _tensor(path):
    return torch.from_numpy(read_image(path)[0]).permute(2, 0, 1)[None]


def test_png_set_reads_back_in_declared_conventions(tmp_path):
    """sRGB files decode to the linear maps, linear files hold them directly, within 16-bit precision."""
    maps = _maps(opacity=1, transmittance=3)
    files = write_png_set(maps, tmp_path)
    by_map = {f["map"]: f for f in files}
    assert {f["file"] for f in files} == {"diffuse.png", "specular.png", "roughness.png", "normal_opengl.png",
                                           "height.png", "basecolor.png", "metallic.png", "ao.png", "curvature.png", "opacity.png",
                                           "transmittance.png"}
    assert by_map["diffuse"]["color_space"] == "srgb" and by_map["specular"]["color_space"] == "srgb"
    assert all(by_map[m]["color_space"] == "linear" for m in ("roughness", "normal", "height", "opacity"))
    assert all(f["bit_depth"] == 16 for f in files)
    tol = 1e-4
    assert (srgb_to_linear(_tensor(tmp_path / "diffuse.png")) - maps.diffuse).abs().max() < tol
    assert (srgb_to_linear(_tensor(tmp_path / "specular.png")) - maps.specular_rgb()).abs().max() < tol
    assert (_tensor(tmp_path / "roughness.png")[:, :1] - maps.roughness).abs().max() < tol
    assert (_tensor(tmp_path / "height.png")[:, :1] - maps.height).abs().max() < tol
    assert (_tensor(tmp_path / "transmittance.png") - maps.transmittance).abs().max() < tol
    assert (decode_normal(_tensor(tmp_path / "normal_opengl.png")) - maps.normal).abs().max() < 1e-3


def test_directx_flips_green_and_is_named(tmp_path):
    """normal_convention='directx' writes normal_directx.png whose green is 1 - the OpenGL green."""
    maps = _maps()
    write_png_set(maps, tmp_path / "gl")
    files = write_png_set(maps, tmp_path / "dx", normal_convention="directx")
    normal = [f for f in files if f["map"] == "normal"][0]
    assert normal["file"] == "normal_directx.png" and normal["normal_convention"] == "directx"
    gl, dx = _tensor(tmp_path / "gl" / "normal_opengl.png"), _tensor(tmp_path / "dx" / "normal_directx.png")
    assert torch.allclose(dx[:, 1], 1 - gl[:, 1], atol=2 / 65535)
    assert torch.equal(dx[:, 0], gl[:, 0]) and torch.equal(dx[:, 2], gl[:, 2])


def test_8_bit_keeps_height_16_bit_and_exr_is_exact(tmp_path):
    """bits=8 writes 8-bit maps but a 16-bit height; EXR files hold the linear float32 maps exactly."""
    maps = _maps()
    files = write_png_set(maps, tmp_path, bits=8, formats=("png", "exr"))
    depths = {(f["map"], f["format"]): f["bit_depth"] for f in files}
    assert depths[("diffuse", "png")] == 8 and depths[("height", "png")] == 16 and depths[("height", "exr")] == 32
    assert read_image(tmp_path / "height.png")[1]["bit_depth"] == 16
    assert read_image(tmp_path / "roughness.png")[1]["bit_depth"] == 8
    diffuse_exr, info = read_image(tmp_path / "diffuse.exr")
    assert info["color_space"] == "linear"
    assert np.array_equal(diffuse_exr, maps.diffuse[0].permute(1, 2, 0).numpy())


def test_existing_files_refused_before_writing_and_batch_refused(tmp_path):
    """With one target present nothing is written and UserError is raised; a batch of 2 is refused."""
    (tmp_path / "roughness.png").write_bytes(b"keep")
    with pytest.raises(UserError, match="roughness.png already exists"):
        write_png_set(_maps(), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["roughness.png"]
    write_png_set(_maps(), tmp_path, overwrite=True)
    assert (tmp_path / "roughness.png").read_bytes() != b"keep"
    with pytest.raises(UserError, match="batch of 2"):
        write_png_set(_maps(batch=2), tmp_path / "b")
    with pytest.raises(UserError, match="opengl or directx"):
        write_png_set(_maps(), tmp_path / "c", normal_convention="y-up")


def test_name_prefixes_every_file_and_tiff_jpeg_read_back(tmp_path):
    """name='leather_01' prefixes every file; TIFF is 16-bit with the PNG's values; JPEG is 8-bit and close."""
    maps = _maps()
    files = write_png_set(maps, tmp_path, name="leather_01", formats=("png", "tiff", "jpeg"))
    assert all(f["file"].startswith("leather_01_") for f in files)
    assert {f["file"] for f in files if f["format"] == "tiff"} >= {"leather_01_diffuse.tif", "leather_01_height.tif"}
    png, tif = _tensor(tmp_path / "leather_01_roughness.png"), _tensor(tmp_path / "leather_01_roughness.tif")
    assert torch.equal(png, tif) and read_image(tmp_path / "leather_01_height.tif")[1]["bit_depth"] == 16
    jpg = _tensor(tmp_path / "leather_01_diffuse.jpg")
    assert read_image(tmp_path / "leather_01_diffuse.jpg")[1]["bit_depth"] == 8
    smooth = MaterialMaps(diffuse=torch.full_like(maps.diffuse, 0.3), specular=maps.specular, roughness=maps.roughness,
                          normal=maps.normal)
    write_png_set(smooth, tmp_path / "s", formats=("jpeg",))
    assert (srgb_to_linear(_tensor(tmp_path / "s" / "diffuse.jpg")) - 0.3).abs().max() < 0.01
    assert jpg.shape == png.shape[:1] + (3,) + png.shape[2:]
