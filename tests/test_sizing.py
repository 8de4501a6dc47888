"""Upscaling, synthesis, square outputs and seamless tiling of material maps."""

import pytest
import torch

from matforge import sizing
from matforge.errors import UserError
from matforge.eval.metrics import seam_scores
from matforge.materials.maps import height_to_normal
from matforge.materials.procedural import preset


@pytest.fixture(scope="module")
def maps():
    return preset("red_bricks", 96, seed=0)


def test_upscale_keeps_the_layout(maps):
    up = sizing.enlarge(maps, 2, "upscale")
    assert up.shape == (1, 192, 192)
    back = torch.nn.functional.avg_pool2d(up.diffuse, 2)
    assert float((back - maps.diffuse).abs().mean()) < 0.02
    assert float((up.normal.norm(dim=1) - 1).abs().max()) < 1e-4


def test_synthesis_makes_new_texture_with_maps_that_agree(maps):
    syn = sizing.enlarge(maps, 2, "synthesis", seed=3)
    assert syn.shape == (1, 192, 192)
    # every output pixel takes all its maps from one input pixel: the diffuse-height pairs of the result
    # exist in the input
    pairs = torch.cat([maps.diffuse, maps.height], 1).flatten(2)[0].T
    out = torch.cat([syn.diffuse, syn.height], 1).flatten(2)[0].T[::97]
    nearest = torch.cdist(out.double(), pairs.double()).min(dim=1).values
    assert float(nearest.max()) < 1e-4
    # and it is not the input's layout enlarged
    up = sizing.enlarge(maps, 2, "upscale")
    assert float((up.diffuse - syn.diffuse).abs().mean()) > 0.02


def test_unknown_mode(maps):
    with pytest.raises(UserError, match="upscale"):
        sizing.enlarge(maps, 2, "stretch")


def test_square_crops_the_centre_and_resamples():
    m = preset("denim", 64, seed=0).crop(0, 0, 64, 48)
    sq = sizing.square(m, None)
    assert sq.shape == (1, 48, 48)
    assert torch.equal(sq.diffuse, m.diffuse[..., 8:56, :])
    assert sizing.square(m, 128).shape == (1, 128, 128)


@pytest.mark.parametrize("name", ["brown_leather", "granite", "denim", "varnished_oak"])
def test_tileable_wraps_every_map_with_one_seam(name):
    maps = preset(name, 128, seed=0)
    tiled = sizing.make_tileable(maps)
    after = seam_scores(tiled)
    assert max(after.values()) <= 1.1, after
    # pixel-aligned: the layout stays, only a slow correction near the borders
    assert tiled.shape == maps.shape
    assert float((tiled.diffuse - maps.diffuse)[..., 32:96, 32:96].abs().mean()) < 0.02


def test_tileable_bricks_lose_their_seam(maps):
    """A wrap line of a strongly structured texture (a mortar joint or none) is a small sample: the score
    only has to come near 1, from far above it."""
    before, after = seam_scores(maps), seam_scores(sizing.make_tileable(maps))
    assert max(before.values()) > 1.5
    assert max(after.values()) < 1.4 and max(after.values()) < max(before.values())


def test_tileable_on_a_height_derived_normal():
    m = preset("weathered_pine", 80, seed=1)
    m.normal = height_to_normal(m.height, 20.0)
    assert max(seam_scores(sizing.make_tileable(m)).values()) <= 1.1


def test_periodic_component_removes_the_wrap_jump_of_a_ramp():
    yy, xx = torch.meshgrid(torch.arange(32.0), torch.arange(48.0), indexing="ij")
    ramp = (xx / 48).view(1, 1, 32, 48)   # a ramp has a jump at the wrap; its periodic part has none
    p = sizing.periodic_component(ramp)
    assert float((p[..., 0] - p[..., -1]).abs().mean()) < 0.2 * float((ramp[..., 0] - ramp[..., -1]).abs().mean())
    assert abs(float(p.mean() - ramp.mean())) < 1e-6   # the mean is kept


def test_the_banded_correction_keeps_the_wrap_and_leaves_the_inside_alone():
    """Faded out beyond the band, the correction is Moisan's on the borders (the same wrap-around) and
    nothing inside: a ramp's slow part is not moved there."""
    yy, xx = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
    img = (xx / 64 + 0.1 * torch.sin(yy)).view(1, 1, 64, 64)
    full, banded = sizing.periodic_component(img), sizing.periodic_component(img, band=0.125)
    edge = torch.ones(64, 64, dtype=torch.bool)
    edge[1:-1, 1:-1] = False
    assert torch.allclose(banded[..., edge], full[..., edge], atol=1e-6)
    assert torch.equal(banded[..., 8:-8, 8:-8], img[..., 8:-8, 8:-8])
    assert float((full - img)[..., 8:-8, 8:-8].abs().mean()) > 0.05   # Moisan's moves the inside
    with pytest.raises(UserError, match="band"):
        sizing.periodic_component(img, band=0.0)


def test_too_small_to_tile():
    with pytest.raises(UserError):
        sizing.make_tileable(preset("denim", 64, seed=0).crop(0, 0, 2, 64))
