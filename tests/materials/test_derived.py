"""Tests for matforge.materials.derived: the metal/rough conversion and the ambient occlusion."""

import math

import pytest
import torch

from matforge.materials import procedural
from matforge.materials.derived import (DIELECTRIC_F0, ambient_occlusion, base_color, curvature, height_texel_scale,
                                        material_ambient_occlusion, metal_rough, metallic_from_specular,
                                        specular_from_metal_rough)
from matforge.materials.maps import MaterialMaps, height_to_normal

GOLD_F0 = (1.0, 0.78, 0.34)


@pytest.mark.parametrize("name", ["red_bricks", "white_tiles", "brown_leather", "varnished_oak", "denim",
                                  "polished_marble", "sandstone", "granite"])
def test_dielectric_captures_export_metallic_zero_and_base_equal_to_diffuse(name):
    """Every dielectric of the procedural presets (F0 0.02–0.06) exports metallic 0 everywhere, base = diffuse."""
    maps = procedural.preset(name, 96)
    base, metallic = metal_rough(maps)
    assert float(metallic.max()) == 0.0
    assert torch.allclose(base, maps.diffuse)


def test_coloured_metal_exports_metallic_one_and_base_equal_to_f0():
    """A gold-coloured, high F0 over a near-black diffuse: metallic ≈ 1, base colour ≈ F0."""
    plates = procedural.preset("metal_plates", 96)
    f0 = torch.tensor(GOLD_F0).view(1, 3, 1, 1) * (0.9 + 0.1 * plates.specular / plates.specular.max())
    maps = MaterialMaps(diffuse=plates.diffuse * 0.2, specular=f0, roughness=plates.roughness, normal=plates.normal)
    base, metallic = metal_rough(maps)
    assert float(metallic.min()) > 0.97
    assert (base - f0).abs().max() < 0.03


def test_round_trip_reproduces_both_lobes_where_the_model_can():
    """Metal/rough values made by an engine convert back to themselves: 0.04 dielectrics of any colour, and metals
    as bright as real ones (F0 ≥ 0.5; darker "metals" fall in the dielectric fade, a loss the rule documents)."""
    g = torch.Generator().manual_seed(0)
    m = (torch.rand(1, 1, 16, 16, generator=g) > 0.5).float()  # pure metals and pure dielectrics
    b = torch.where(m > 0, 0.5 + 0.45 * torch.rand(1, 3, 16, 16, generator=g),
                    0.05 + 0.9 * torch.rand(1, 3, 16, 16, generator=g))
    diffuse, f0 = specular_from_metal_rough(b, m)
    m2 = metallic_from_specular(diffuse, f0)
    assert torch.allclose(m2[m == 0], torch.zeros(()), atol=1e-6)
    metal = (m == 1).expand_as(b)
    assert (m2[m == 1] > 0.99).all()
    assert (base_color(diffuse, f0, m2) - b)[metal].abs().max() < 0.02


def test_exact_solution_satisfies_the_luminance_equations():
    """For strongly specular texels (past the dielectric fade), (1 − m)·B and 0.04·(1 − m) + m·B give back d and s."""
    d = torch.full((1, 3, 1, 1), 0.1)
    s = torch.full((1, 3, 1, 1), 0.6)
    m = metallic_from_specular(d, s)
    bb = base_color(d, s, m)
    assert float(((1 - m) * bb).mean()) == pytest.approx(0.1, abs=0.01)
    assert float((DIELECTRIC_F0 * (1 - m) + m * bb).mean()) == pytest.approx(0.6, abs=0.01)


def test_height_scale_is_found_from_the_normals():
    """The texel scale that relates height to normals is recovered for normals made with a known scale."""
    h = procedural.preset("red_bricks", 64).height
    for scale in (3.0, 32.0):
        assert height_texel_scale(h, height_to_normal(h, scale, mode="periodic")) == pytest.approx(scale, rel=1e-6)


def test_ambient_occlusion_of_flat_pit_and_groove():
    """A flat plane is open (1); the bottom of a pit is darker than its rim; a V groove matches the closed form."""
    flat = torch.zeros(1, 1, 32, 32)
    assert torch.allclose(ambient_occlusion(flat, 10.0), torch.ones_like(flat))
    yy, xx = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
    pit = (((yy - 32) ** 2 + (xx - 32) ** 2).sqrt() / 8).clamp(max=1.0)[None, None]
    ao = ambient_occlusion(pit, 8.0, radius=16)
    assert float(ao[0, 0, 32, 32]) < 0.6 and float(ao[0, 0, 0, 0]) > 0.99
    # An infinite V groove of slope 1 (45°): along the groove the horizon is flat, across it is 45°;
    # the mean over azimuths of 1 / (1 + tan²θ) with tanθ = |cos φ| is the mean of 1 / (1 + cos²φ) = 1 / √2.
    groove = (xx - 32).abs()[None, None] / 64
    ao = ambient_occlusion(groove, 64.0, radius=16, directions=64)
    assert float(ao[0, 0, 32, 32]) == pytest.approx(1 / math.sqrt(2), abs=0.03)


def test_material_without_height_is_unoccluded_and_periodic_ao_wraps():
    """No height: AO = 1. With periodic=True, a pit on the border darkens the opposite border too."""
    maps = procedural.preset("denim", 32)
    no_height = MaterialMaps(diffuse=maps.diffuse, specular=maps.specular, roughness=maps.roughness,
                             normal=maps.normal)
    assert torch.equal(material_ambient_occlusion(no_height), torch.ones_like(maps.roughness))
    h = torch.ones(1, 1, 32, 32)
    h[..., :, :2] = 0.0  # a groove along the left edge
    wrapped = ambient_occlusion(h, 8.0, radius=4, periodic=True)
    clamped = ambient_occlusion(h, 8.0, radius=4, periodic=False)
    assert float(wrapped[0, 0, 16, 0]) < 0.99 and float(clamped[0, 0, 16, 31]) == 1.0
    assert float(wrapped[0, 0, 16, 31]) == 1.0  # the rim is open either way


def test_curvature_is_bright_on_a_dome_dark_in_a_bowl_and_grey_on_a_plane():
    """A dome (convex) reads above 0.5 at its top, a bowl below; a plane is 0.5 everywhere."""
    yy, xx = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
    dome = torch.exp(-((yy - 32) ** 2 + (xx - 32) ** 2) / (2 * 8.0 ** 2))[None, None]
    cdome = curvature(height_to_normal(dome, 8.0, mode="periodic"))
    cbowl = curvature(height_to_normal(-dome, 8.0, mode="periodic"))
    assert float(cdome[0, 0, 32, 32]) > 0.6 and float(cbowl[0, 0, 32, 32]) < 0.4
    plane = curvature(height_to_normal(torch.zeros(1, 1, 16, 16), 8.0))
    assert torch.allclose(plane, torch.full_like(plane, 0.5))
