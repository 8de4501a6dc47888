"""Conventions and validation of :mod:`matforge.materials.maps`."""

from __future__ import annotations

import math

import pytest
import torch

from matforge.errors import MapError, UserError
from matforge.materials.maps import (
    PAPER_HEIGHT_SCALE,
    MaterialMaps,
    convert_normal_convention,
    decode_normal,
    decode_photo,
    directx_to_opengl,
    encode_normal,
    encode_photo,
    gamma_to_linear,
    glossiness_to_roughness,
    height_to_normal,
    linear_to_gamma,
    linear_to_srgb,
    luminance,
    normalize,
    opengl_to_directx,
    roughness_to_alpha,
    roughness_to_glossiness,
    srgb_to_linear,
)

F64 = torch.float64


def f64(*values: float) -> torch.Tensor:
    return torch.tensor(values, dtype=F64)


def valid(h: int = 4, w: int = 4, **overrides) -> dict:
    g = torch.Generator().manual_seed(0)
    normal = torch.zeros(1, 3, h, w, dtype=F64)
    normal[:, 2] = 1.0
    kw = dict(diffuse=torch.rand(1, 3, h, w, generator=g, dtype=F64),
              specular=torch.rand(1, 1, h, w, generator=g, dtype=F64),
              roughness=torch.rand(1, 1, h, w, generator=g, dtype=F64), normal=normal)
    kw.update(overrides)
    return kw


def random_unit_normals(seed: int, h: int = 5, w: int = 6) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    n = torch.randn(2, 3, h, w, generator=g, dtype=F64)
    n[:, 2] = n[:, 2].abs() + 0.1
    return normalize(n)


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------
BAD_MAPS = {
    "size mismatch": (dict(roughness=torch.rand(1, 1, 4, 5, dtype=F64)), r"'roughness' has batch/size \(1, 4, 5\)"),
    "batch mismatch": (dict(specular=torch.rand(2, 1, 4, 4, dtype=F64)), r"'specular' has batch/size \(2, 4, 4\)"),
    "diffuse channels": (dict(diffuse=torch.rand(1, 4, 4, 4, dtype=F64)), r"'diffuse' must have \(3,\) channels, got 4"),
    "roughness channels": (dict(roughness=torch.rand(1, 3, 4, 4, dtype=F64)), r"'roughness' must have \(1,\) channels"),
    "specular channels": (dict(specular=torch.rand(1, 2, 4, 4, dtype=F64)), r"'specular' must have \(1, 3\) channels"),
    "three dims": (dict(diffuse=torch.rand(3, 4, 4, dtype=F64)), r"'diffuse' must have shape \(B, C, H, W\)"),
    "not a tensor": (dict(roughness=[[0.5]]), r"'roughness' must be a torch tensor, got list"),
    "integer": (dict(diffuse=torch.ones(1, 3, 4, 4, dtype=torch.uint8)), r"'diffuse' must be floating point"),
    "nan": (dict(roughness=torch.full((1, 1, 4, 4), float("nan"), dtype=F64)), r"'roughness' has NaN"),
    "inf normal": (dict(normal=torch.full((1, 3, 4, 4), float("inf"), dtype=F64)), r"'normal' has NaN or infinite"),
    "above one": (dict(roughness=torch.full((1, 1, 4, 4), 1.5, dtype=F64)), r"'roughness' must lie in \[0, 1\], got \[1.5, 1.5\]"),
    "negative": (dict(diffuse=torch.full((1, 3, 4, 4), -0.2, dtype=F64)), r"'diffuse' must lie in \[0, 1\]"),
    "opacity range": (dict(opacity=torch.full((1, 1, 4, 4), 2.0, dtype=F64)), r"'opacity' must lie in \[0, 1\]"),
    "encoded normal": (dict(normal=torch.full((1, 3, 4, 4), 0.5, dtype=F64)), r"normal map must hold unit vectors; decode"),
    "inward normal": (dict(normal=torch.tensor([0.0, 0.6, -0.8], dtype=F64).view(1, 3, 1, 1).expand(1, 3, 4, 4)),
                      r"pointing into the surface"),
    "no normal": (dict(normal=None), r"need a normal or a height map"),
}


@pytest.mark.parametrize("case", list(BAD_MAPS))
def test_invalid_maps_raise_map_error(case):
    """Each broken convention raises MapError (a UserError) with a one-line message naming the map."""
    overrides, message = BAD_MAPS[case]
    with pytest.raises(MapError, match=message) as info:
        MaterialMaps(**valid(**overrides))
    assert isinstance(info.value, UserError)
    assert "\n" not in str(info.value)


def test_valid_maps_and_tolerances():
    """Values within 1e-4 of [0, 1] and normals within 1e-3 of unit length are accepted."""
    n = torch.zeros(1, 3, 4, 4, dtype=F64)
    n[:, 2] = 1.0005
    maps = MaterialMaps(**valid(roughness=torch.full((1, 1, 4, 4), 1.00005, dtype=F64), normal=n,
                                specular=torch.rand(1, 3, 4, 4, dtype=F64)))
    assert maps.shape == (1, 4, 4)
    assert maps.names() == ["diffuse", "specular", "roughness", "normal"]


def test_height_only_maps_get_the_paper_normal():
    """Without a normal, MaterialMaps derives it from the height with the paper's forward differences, x32."""
    height = torch.rand(1, 1, 5, 5, dtype=F64) * 0.05
    maps = MaterialMaps(**valid(5, 5, normal=None, height=height))
    torch.testing.assert_close(maps.normal, height_to_normal(height, PAPER_HEIGHT_SCALE, "forward"))


def test_height_must_be_single_channel():
    """height_to_normal names the expected shape."""
    with pytest.raises(MapError, match=r"height must have shape \(B, 1, H, W\), got \(1, 3, 4, 4\)"):
        height_to_normal(torch.rand(1, 3, 4, 4))
    with pytest.raises(MapError, match="forward or periodic"):
        height_to_normal(torch.rand(1, 1, 4, 4), mode="sobel")


def test_map_crop_and_to():
    """crop() slices every map, map() renormalises the normal, to() converts dtype."""
    maps = MaterialMaps(**valid(6, 6, normal=random_unit_normals(0, 6, 6)[:1], opacity=torch.ones(1, 1, 6, 6, dtype=F64)))
    crop = maps.crop(1, 2, 3, 4)
    assert crop.shape == (1, 3, 4)
    torch.testing.assert_close(crop.opacity, maps.opacity[..., 1:4, 2:6])
    blurred = maps.map(lambda t: 0.5 * (t + t.roll(1, -1)))
    torch.testing.assert_close(blurred.normal.norm(dim=1), torch.ones(1, 6, 6, dtype=F64))
    assert maps.to(torch.float32).diffuse.dtype == torch.float32
    assert maps.specular_rgb().shape == (1, 3, 6, 6)


def test_from_generator_outputs():
    """tanh outputs map to [0, 1] by (x + 1)/2: channel 0 height, 1 roughness; diffuse RGB then specular."""
    hr = torch.tensor([-1.0, 1.0], dtype=F64).view(1, 2, 1, 1).expand(1, 2, 3, 3)
    ds = torch.tensor([-1.0, 0.0, 1.0, 0.5], dtype=F64).view(1, 4, 1, 1).expand(1, 4, 3, 3)
    maps = MaterialMaps.from_generator_outputs(hr, ds)
    assert float(maps.height.max()) == 0.0 and float(maps.roughness.min()) == 1.0
    assert maps.diffuse[0, :, 0, 0].tolist() == [0.0, 0.5, 1.0]
    assert float(maps.specular[0, 0, 0, 0]) == 0.75
    torch.testing.assert_close(maps.normal[:, 2], torch.ones(1, 3, 3, dtype=F64))


# --------------------------------------------------------------------------------------------
# height to normal
# --------------------------------------------------------------------------------------------
def test_forward_mode_matches_the_paper_formula_on_a_ramp():
    """A column ramp h = a·c gives normalize(−s·a, 0, 1), and (0, 0, 1) in the last column (zero pad)."""
    a, s = 0.01, 32.0
    h = (a * torch.arange(5, dtype=F64)).view(1, 1, 1, 5).expand(1, 1, 4, 5)
    n = height_to_normal(h, s)
    expected = torch.tensor([-s * a, 0.0, 1.0], dtype=F64) / math.sqrt((s * a) ** 2 + 1)
    torch.testing.assert_close(n[0, :, :, :4], expected.view(3, 1, 1).expand(3, 4, 4))
    torch.testing.assert_close(n[0, :, :, 4], torch.tensor([0.0, 0.0, 1.0], dtype=F64).view(3, 1).expand(3, 4))


def test_height_rising_toward_the_top_tilts_the_normal_down():
    """Height increasing toward row 0 (up the image) faces the slope toward the bottom: n_y < 0 (OpenGL).

    The surface is z = s·h over x right, y up, one unit per pixel; moving up one row adds s·b to z,
    so its tangent is (0, 1, s·b) and the normal (0, −s·b, 1) points down the image.
    """
    b, s = 0.02, 32.0
    h = (b * torch.arange(4, 0, -1, dtype=F64)).view(1, 1, 4, 1).expand(1, 1, 4, 3)  # row 0 highest
    n = height_to_normal(h, s)[0, :, :3]
    assert bool((n[1] < 0).all())
    torch.testing.assert_close(n[1], torch.full((3, 3), -s * b / math.sqrt((s * b) ** 2 + 1), dtype=F64))
    tangent_up = torch.tensor([0.0, 1.0, s * b], dtype=F64).view(3, 1, 1)
    torch.testing.assert_close((n * tangent_up).sum(0), torch.zeros(3, 3, dtype=F64), rtol=0, atol=1e-15)


def test_forward_mode_is_the_paper_code_in_directx():
    """The paper's normalize(−s·d_col, −s·d_row, 1) (y down) is our normal with the green channel flipped."""
    g = torch.Generator().manual_seed(1)
    h = torch.rand(2, 1, 6, 7, generator=g, dtype=F64)
    s = 32.0
    d_col = torch.zeros_like(h)
    d_row = torch.zeros_like(h)
    d_col[..., :, :-1] = h[..., :, 1:] - h[..., :, :-1]
    d_row[..., :-1, :] = h[..., 1:, :] - h[..., :-1, :]
    paper = normalize(torch.cat([-s * d_col, -s * d_row, torch.ones_like(h)], dim=1))
    torch.testing.assert_close(directx_to_opengl(paper), height_to_normal(h, s))


def test_normals_are_perpendicular_to_the_surface():
    """Forward-mode normals are perpendicular to both forward tangents of z = s·h (x right, y up)."""
    g = torch.Generator().manual_seed(2)
    h = torch.rand(1, 1, 5, 5, generator=g, dtype=F64)
    s = 4.0
    n = height_to_normal(h, s)[0, :, :-1, :-1]
    right = torch.stack([torch.ones(4, 4, dtype=F64), torch.zeros(4, 4, dtype=F64), s * (h[0, 0, :-1, 1:] - h[0, 0, :-1, :-1])])
    down = torch.stack([torch.zeros(4, 4, dtype=F64), -torch.ones(4, 4, dtype=F64), s * (h[0, 0, 1:, :-1] - h[0, 0, :-1, :-1])])
    torch.testing.assert_close((n * right).sum(0), torch.zeros(4, 4, dtype=F64), rtol=0, atol=1e-14)
    torch.testing.assert_close((n * down).sum(0), torch.zeros(4, 4, dtype=F64), rtol=0, atol=1e-14)


def test_periodic_mode_is_wrap_consistent():
    """Periodic normals equal the centre tile of the 3x3-tiled height's, and commute with torch.roll."""
    g = torch.Generator().manual_seed(3)
    h = torch.rand(1, 1, 6, 8, generator=g, dtype=F64)
    n = height_to_normal(h, 8.0, mode="periodic")
    tiled = height_to_normal(h.repeat(1, 1, 3, 3), 8.0, mode="periodic")
    torch.testing.assert_close(tiled[..., 6:12, 8:16], n)
    rolled = height_to_normal(torch.roll(h, (2, -3), dims=(-2, -1)), 8.0, mode="periodic")
    torch.testing.assert_close(rolled, torch.roll(n, (2, -3), dims=(-2, -1)))


def test_periodic_mode_central_differences():
    """Periodic mode uses (h[c+1] − h[c−1]) / 2, wrapping at the border, with y up."""
    w = 8
    h = torch.sin(2 * math.pi * torch.arange(w, dtype=F64) / w).view(1, 1, 1, w).expand(1, 1, 3, w)
    s = 2.0
    n = height_to_normal(h, s, mode="periodic")
    dx = 0.5 * (torch.roll(h, -1, -1) - torch.roll(h, 1, -1))
    torch.testing.assert_close(n[:, 0] / n[:, 2], -s * dx[:, 0])
    torch.testing.assert_close(n[:, 1], torch.zeros(1, 3, w, dtype=F64))
    hr = h.transpose(-1, -2)  # the same wave down the rows: rising toward row 2, falling toward row 6
    nr = height_to_normal(hr, s, mode="periodic")
    dy_up = -0.5 * (torch.roll(hr, -1, -2) - torch.roll(hr, 1, -2))
    torch.testing.assert_close(nr[:, 1] / nr[:, 2], -s * dy_up[:, 0])


# --------------------------------------------------------------------------------------------
# encodings
# --------------------------------------------------------------------------------------------
def test_directx_opengl_round_trip():
    """The DirectX/OpenGL switch negates y only and is its own inverse."""
    n = random_unit_normals(4)
    dx = opengl_to_directx(n)
    torch.testing.assert_close(dx[:, 1], -n[:, 1], rtol=0, atol=0)
    torch.testing.assert_close(dx[:, 0::2], n[:, 0::2], rtol=0, atol=0)
    torch.testing.assert_close(directx_to_opengl(dx), n, rtol=0, atol=0)
    torch.testing.assert_close(convert_normal_convention(n, "opengl", "directx"), dx)
    torch.testing.assert_close(convert_normal_convention(n, "directx", "directx"), n)
    with pytest.raises(MapError, match="unknown normal convention 'unreal'; use opengl or directx"):
        convert_normal_convention(n, "unreal", "opengl")


def test_encode_decode_normal_round_trip():
    """(n + 1)/2 lies in [0, 1] and decodes back to n; flat (0.5, 0.5, 1) decodes to (0, 0, 1)."""
    n = random_unit_normals(5)
    rgb = encode_normal(n)
    assert float(rgb.min()) >= 0.0 and float(rgb.max()) <= 1.0
    torch.testing.assert_close(decode_normal(rgb), n)
    flat = decode_normal(torch.tensor([0.5, 0.5, 1.0], dtype=F64).view(1, 3, 1, 1))
    assert flat.flatten().tolist() == [0.0, 0.0, 1.0]
    quantised = torch.round(rgb * 255) / 255
    torch.testing.assert_close(decode_normal(quantised).norm(dim=1), torch.ones(2, 5, 6, dtype=F64))


def test_srgb_known_values():
    """sRGB 0.5 is linear 0.21404; the curve's linear toe is x/12.92 up to 0.04045; 0 and 1 are fixed."""
    assert float(srgb_to_linear(f64(0.5))) == pytest.approx(0.214041, abs=1e-6)
    assert float(linear_to_srgb(f64(0.214041))) == pytest.approx(0.5, abs=1e-6)
    assert float(srgb_to_linear(f64(0.04))) == pytest.approx(0.04 / 12.92, rel=1e-12)
    torch.testing.assert_close(srgb_to_linear(f64(0.0, 1.0)), f64(0.0, 1.0))
    torch.testing.assert_close(linear_to_srgb(f64(0.0, 1.0)), f64(0.0, 1.0))
    edge = srgb_to_linear(f64(0.04045 - 1e-9, 0.04045 + 1e-9))
    assert float(edge[1] - edge[0]) < 1e-6


def test_srgb_and_gamma_round_trips():
    """Each photo curve's encode undoes its decode over [0, 1]; out-of-range input is clamped."""
    x = torch.linspace(0, 1, 1001, dtype=F64)
    torch.testing.assert_close(linear_to_srgb(srgb_to_linear(x)), x)
    torch.testing.assert_close(srgb_to_linear(linear_to_srgb(x)), x)
    torch.testing.assert_close(linear_to_gamma(gamma_to_linear(x)), x)
    assert float(gamma_to_linear(torch.tensor(0.5, dtype=F64))) == pytest.approx(0.5 ** 2.2)
    for curve in ("srgb", "gamma2.2", "linear"):
        torch.testing.assert_close(encode_photo(decode_photo(x, curve), curve), x)
    assert float(srgb_to_linear(torch.tensor(1.7, dtype=F64))) == 1.0
    with pytest.raises(MapError, match="unknown colour curve 'rec709'"):
        decode_photo(x, "rec709")
    with pytest.raises(MapError, match="unknown colour curve"):
        encode_photo(x, "rec709")


def test_srgb_has_finite_gradients():
    """The encoding curve is differentiable at 0 (no infinite slope from x^(1/2.4))."""
    x = torch.linspace(0, 1, 11, dtype=F64, requires_grad=True)
    linear_to_srgb(x).sum().backward()
    assert bool(torch.isfinite(x.grad).all())


def test_roughness_glossiness_alpha():
    """Glossiness = 1 − r both ways; GGX alpha = r²."""
    r = torch.linspace(0, 1, 11, dtype=F64)
    torch.testing.assert_close(roughness_to_glossiness(r), 1 - r)
    torch.testing.assert_close(glossiness_to_roughness(roughness_to_glossiness(r)), r)
    torch.testing.assert_close(roughness_to_alpha(r), r * r)


def test_luminance():
    """Rec. 709 luminance: white is 1, green weighs most."""
    rgb = torch.eye(3, dtype=F64).view(3, 3, 1, 1)
    lum = luminance(rgb).flatten()
    assert lum.tolist() == pytest.approx([0.2126, 0.7152, 0.0722])
    assert float(luminance(torch.ones(1, 3, 1, 1, dtype=F64))) == pytest.approx(1.0)


def test_gamma_encoding_keeps_black_and_has_finite_gradients():
    """linear_to_gamma(0) is exactly 0 and its gradient is finite on [0, 1]."""
    x = torch.linspace(0, 1, 11, dtype=F64, requires_grad=True)
    y = linear_to_gamma(x)
    assert float(y[0].detach()) == 0.0
    y.sum().backward()
    assert bool(torch.isfinite(x.grad).all())


def test_value_checks_can_be_switched_off_for_hot_loops():
    """unchecked_maps() skips the value checks (which read the tensors back) but never the structural ones, and
    only inside its block."""
    from matforge.materials.maps import unchecked_maps

    one = torch.ones(1, 1, 4, 4)
    bad = dict(diffuse=2.0 * one.repeat(1, 3, 1, 1), specular=one, roughness=one,
               normal=torch.cat([one, one, one], dim=1))
    with pytest.raises(MapError):
        MaterialMaps(**bad)
    with unchecked_maps():
        MaterialMaps(**bad)
        with pytest.raises(MapError, match="channels"):
            MaterialMaps(**{**bad, "roughness": one.repeat(1, 2, 1, 1)})
    with pytest.raises(MapError):
        MaterialMaps(**bad)
