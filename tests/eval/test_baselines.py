"""The baselines of :mod:`matforge.eval.baselines`."""

from __future__ import annotations

import pytest
import torch

from matforge.errors import UserError
from matforge.eval.baselines import brute_force, flat, heuristic, joint_quilt, quilt_jointly, quilt_separately
from matforge.eval.metrics import cross_map_consistency
from matforge.simulation.photo import flash_photo, to_linear
from matforge.materials.procedural import preset


@pytest.fixture(scope="module")
def photo_case():
    maps = preset("red_bricks", 64, seed=0)
    encoded, _ = flash_photo(maps, seed=0)
    return maps, to_linear(encoded)


def test_flat_and_heuristic_are_pixel_aligned(photo_case):
    """Both 1x baselines return maps of the photo's size; the flat one is constant with flat normals."""
    _, photo = photo_case
    for maps in (flat(photo), heuristic(photo)):
        assert maps.shape == (1, 64, 64)
    f = flat(photo)
    assert float(f.diffuse.std(dim=(-2, -1)).max()) == 0.0
    assert torch.allclose(f.normal[:, 2], torch.ones(1, 64, 64))


def test_brute_force_doubles_the_maps(photo_case):
    """Brute force: heuristic at 1x, then each of the four maps quilted to 2x; normals stay unit."""
    _, photo = photo_case
    out = brute_force(photo, block=16, seed=0)
    assert out.shape == (1, 128, 128)
    assert torch.allclose(out.normal.norm(dim=1), torch.ones(1, 128, 128), atol=1e-5)
    assert out.height is None and out.extra["baseline"] == "brute_force"


def test_brute_force_takes_any_recovery(photo_case):
    """A custom 1x recovery (here the ground truth itself, as a perfect recovery would give) is used."""
    maps, photo = photo_case
    out = brute_force(photo, recover=lambda p: maps, block=16, seed=0)
    assert bool(torch.isin(out.roughness, maps.roughness).all())


def test_joint_quilt_doubles_the_maps(photo_case):
    """Joint quilting of the heuristic: 2x maps, unit normals, marked as the joint baseline."""
    _, photo = photo_case
    out = joint_quilt(photo, block=16, seed=0)
    assert out.shape == (1, 128, 128) and out.extra["baseline"] == "joint_quilt"
    assert torch.allclose(out.normal.norm(dim=1), torch.ones(1, 128, 128), atol=1e-5)


def _pixels(maps) -> set[tuple[float, ...]]:
    """The (diffuse, specular, roughness) vectors of all pixels of ``maps``."""
    stack = torch.cat([maps.diffuse, maps.specular, maps.roughness], dim=1)
    return set(map(tuple, stack[0].flatten(1).T.tolist()))


def test_joint_quilting_keeps_every_pixel_whole():
    """Jointly quilted, every output pixel takes all its maps' values from one input pixel (exactly: the
    per-map weighting of the block matching is undone); separately quilted, most pixels mix maps of
    different input pixels."""
    ref = preset("red_bricks", 48, seed=1)
    source = _pixels(ref)
    joint, separate = _pixels(quilt_jointly(ref, 2, block=16)), _pixels(quilt_separately(ref, 2, block=16))
    assert joint <= source
    assert len(separate - source) > 0.5 * len(separate)


def test_separate_synthesis_breaks_cross_map_consistency():
    """Against the maps they were quilted from, separately quilted maps (the paper's brute force, Fig. 12)
    score near 0 and jointly quilted ones (one stack, one block choice) near 1."""
    ref = preset("brown_leather", 64, seed=1)
    c_joint = cross_map_consistency(quilt_jointly(ref, 2, block=16, seed=0), ref)
    c_sep = cross_map_consistency(quilt_separately(ref, 2, block=16, seed=0), ref)
    assert c_joint > 0.6 and abs(c_sep) < 0.2, (c_joint, c_sep)


def test_scale_must_be_a_positive_integer():
    """A fractional or zero scale is a user error."""
    for synthesise in (quilt_separately, quilt_jointly):
        with pytest.raises(UserError, match="scale"):
            synthesise(preset("granite", 32, seed=0), 0)
