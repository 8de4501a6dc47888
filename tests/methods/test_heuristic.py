from dataclasses import replace

import pytest
import torch

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps
from matforge.simulation.photo import auto_exposure, flash_photo, render_novel, to_linear
from matforge.materials.procedural import preset
from matforge.methods.heuristic import (ROUGH_RANGE, ROUGHNESS_GRID, SPEC_RANGE, fit_highlight,
                                        flat_baseline, heuristic_maps)
from matforge.render.flash import PAPER, PHYSICAL, render


def _uniform(albedo=(0.4, 0.3, 0.2), specular=0.0, roughness=1.0, size=96) -> MaterialMaps:
    ones = torch.ones(1, 1, size, size)
    return MaterialMaps(diffuse=torch.tensor(albedo).view(1, 3, 1, 1) * ones, specular=specular * ones,
                        roughness=roughness * ones, height=0.5 * ones)


def _rmse(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(((a.clamp(0, 1) - b.clamp(0, 1)) ** 2).mean().sqrt())


def _photo(maps: MaterialMaps, settings=PAPER):
    enc, clean = flash_photo(maps, settings, noise_std=0.01, seed=1)
    return to_linear(enc), clean, auto_exposure(maps, settings)


@pytest.fixture(scope="module")
def bricks():
    gt = preset("red_bricks", 128, seed=0)
    photo, clean, settings = _photo(gt)
    return gt, photo, clean, settings, heuristic_maps(photo, settings=settings)


def test_maps_have_the_photo_size_and_documented_ranges(bricks):
    """Every map is (1, C, H, W) and lies in its documented range; the normal is a unit OpenGL normal."""
    _, photo, _, _, maps = bricks
    assert maps.shape == (1, 128, 128)
    assert maps.diffuse.shape[1] == 3 and maps.specular.shape[1] == 1 and maps.roughness.shape[1] == 1
    assert SPEC_RANGE[0] - 1e-6 <= float(maps.specular.min()) and float(maps.specular.max()) <= SPEC_RANGE[1] + 1e-6
    assert ROUGH_RANGE[0] - 1e-6 <= float(maps.roughness.min()) and float(maps.roughness.max()) <= ROUGH_RANGE[1] + 1e-6
    assert 0.0 <= float(maps.height.min()) and float(maps.height.max()) <= 1.0
    assert torch.allclose(maps.normal.norm(dim=1), torch.ones(1, 128, 128), atol=1e-5)
    assert float(maps.normal[:, 2].min()) > 0.5
    assert maps.extra["fit"].shape == (1, 3)


def test_rerender_beats_the_flat_baseline(bricks):
    """Rendered at the input light, the heuristic maps are much closer to the photo than the best flat
    Lambertian material."""
    _, photo, clean, settings, maps = bricks
    ours = _rmse(render(maps, settings), clean)
    flat = _rmse(render(flat_baseline(photo, settings=settings), settings), clean)
    assert ours < 0.5 * flat


def test_rerender_beats_the_flat_baseline_on_cloth_with_physical_flash():
    """The same holds for denim photographed with an inverse-square flash (falloff in the settings)."""
    gt = preset("denim", 96, seed=0)
    photo, clean, settings = _photo(gt, PHYSICAL)
    ours = _rmse(render(heuristic_maps(photo, settings=settings), settings), clean)
    flat = _rmse(render(flat_baseline(photo, settings=settings), settings), clean)
    assert ours < 0.5 * flat


def test_diffuse_has_the_colour_of_the_material(bricks):
    """The diffuse has the ground truth's mean colour."""
    gt, _, _, _, maps = bricks
    assert torch.allclose(maps.diffuse.mean(dim=(2, 3)), gt.diffuse.mean(dim=(2, 3)), rtol=0.2, atol=0.01)


def test_dark_is_deep():
    """Dark grout between light tiles becomes low in the height map (and light grout would not: the
    heuristic's assumption, stated in the module docstring)."""
    gt = preset("white_tiles", 96, seed=0)
    photo, _, settings = _photo(gt)
    maps = heuristic_maps(photo, settings=settings)
    grout = gt.height < 0.3
    assert float(maps.height[grout].mean()) < float(maps.height[~grout].mean()) - 0.2


def test_highlight_fit_recovers_a_uniform_glossy_material():
    """On a uniform material the global fit finds its albedo, specular and roughness."""
    gt = _uniform(specular=0.3, roughness=0.35)
    photo, _, settings = _photo(gt)
    a, s, r = fit_highlight(photo, settings)
    true_lum = 0.2126 * 0.4 + 0.7152 * 0.3 + 0.0722 * 0.2
    assert a == pytest.approx(true_lum, rel=0.1)
    assert s == pytest.approx(0.3, rel=0.2)
    assert r == pytest.approx(0.35, abs=0.06)


def test_lambertian_material_gets_no_highlight_and_its_albedo():
    """A matte uniform material: the fit finds (almost) no specular and the diffuse is its albedo."""
    gt = _uniform()
    photo, _, settings = _photo(gt)
    maps = heuristic_maps(photo, settings=settings)
    assert float(maps.specular.max()) < 0.03
    assert torch.allclose(maps.diffuse.mean(dim=(2, 3)), torch.tensor([[0.4, 0.3, 0.2]]), rtol=0.05)


def test_a_photo_without_a_highlight_gets_a_broad_lobe_not_a_mirror():
    """Where no lobe improves the fit (a matte material, or the broad lobe of a rough one whose highlight a camera's
    tone curve rolled off: the photo is then flatter than the flash's falloff) every roughness gives specular 0,
    and the fit takes the roughest: a narrow lobe at the specular floor would still show a sharp highlight the photo
    does not have."""
    for gt in (_uniform(), _uniform(specular=0.04, roughness=0.8)):
        photo, _, settings = _photo(gt)
        rolled_off = 2.0 * photo / (1.0 + photo)
        _, s, r = fit_highlight(rolled_off, settings)
        assert s == 0.0 and r == pytest.approx(float(ROUGHNESS_GRID[-1]))
    _, s, r = fit_highlight(_photo(_uniform())[0], settings)
    assert s < 1e-3 and r == pytest.approx(float(ROUGHNESS_GRID[-1]))


def test_flat_baseline_is_the_least_squares_albedo():
    """The flat baseline of a uniform Lambertian photo is exactly its albedo, with no specular."""
    gt = _uniform(size=32)
    clean = render(gt, PAPER)
    flat = flat_baseline(clean, settings=PAPER)
    # 1e-4: the Fresnel floor of F0 = 0 adds a faint specular to the photo.
    assert torch.allclose(flat.diffuse, gt.diffuse, atol=1e-4)
    assert float(flat.specular.max()) == 0.0


def test_exposure_is_undone_by_the_settings(bricks):
    """Twice the light with one more stop in the settings gives the same maps (without clipped pixels)."""
    _, photo, _, settings, _ = bricks
    dim = 0.4 * photo
    base = heuristic_maps(dim, settings=settings.replace(exposure=settings.exposure - 1.0))
    brighter = heuristic_maps(2.0 * dim, settings=settings)
    for name, t in base.items():
        assert torch.allclose(getattr(brighter, name), t, atol=1e-4), name


def test_batches_are_estimated_image_by_image(bricks):
    """A batch of two photos gives, per image, the maps of that photo alone."""
    _, photo, _, settings, maps = bricks
    other = torch.flip(photo, dims=[-1])
    both = heuristic_maps(torch.cat([photo, other]), settings=settings)
    assert both.shape == (2, 128, 128)
    assert torch.allclose(both.diffuse[:1], maps.diffuse, atol=1e-6)
    assert torch.allclose(both.roughness[1:], heuristic_maps(other, settings=settings).roughness, atol=1e-6)


def test_novel_lights_render(bricks):
    """The estimate can be evaluated under the novel conditions (finite renders of the photo's size)."""
    _, _, _, settings, maps = bricks
    out = render_novel(maps, settings)
    assert all(torch.isfinite(v).all() and v.shape == (1, 3, 128, 128) for v in out.values())


@pytest.mark.parametrize("photo", [torch.rand(3, 32, 32), torch.rand(1, 1, 32, 32),
                                   torch.zeros(1, 3, 32, 32, dtype=torch.uint8), torch.rand(1, 3, 8, 8),
                                   torch.full((1, 3, 32, 32), float("nan"))])
def test_bad_photos_are_user_errors(photo):
    """Wrong shapes, integer (encoded) images, tiny images and NaNs raise UserError."""
    with pytest.raises(UserError):
        heuristic_maps(photo)


def test_blown_out_photo_is_a_user_error():
    """A photo that is clipped almost everywhere cannot be estimated and says so."""
    with pytest.raises(UserError, match="clipped"):
        heuristic_maps(torch.ones(1, 3, 32, 32))


def test_relief_scales_the_normals_and_keeps_the_input_view(bricks):
    """``relief`` scales the normals' slopes (0 = flat) and leaves the height; the diffuse compensates the
    tilt's diffuse shading, so the input view stays close to the photo (the highlight on the tilted
    facets is what changes) while novel lights see different reliefs."""
    _, photo, clean, settings, maps = bricks
    flat = heuristic_maps(photo, settings=settings, relief=0.0)
    half = heuristic_maps(photo, settings=settings, relief=0.5)
    assert torch.equal(flat.height, maps.height) and torch.equal(half.height, maps.height)
    assert torch.allclose(flat.normal[:, 2], torch.ones(1, 128, 128))
    slope = lambda m: m.normal[:, :2] / m.normal[:, 2:]  # noqa: E731
    assert torch.allclose(slope(half), 0.5 * slope(maps), atol=1e-5)
    assert half.extra["height_scale"] == pytest.approx(0.5 * maps.extra["height_scale"])
    own = _rmse(render(maps, settings), clean)
    assert _rmse(render(half, settings), clean) < 1.2 * own and _rmse(render(flat, settings), clean) < 1.5 * own
    novel = lambda m: torch.stack(list(render_novel(m, settings).values()))  # noqa: E731
    assert _rmse(novel(flat), novel(maps)) > 0.01


@pytest.mark.parametrize("relief", [-0.5, float("nan"), "1"])
def test_bad_relief_is_a_user_error(bricks, relief):
    with pytest.raises(UserError, match="relief"):
        heuristic_maps(bricks[1], relief=relief)


@pytest.mark.parametrize("falloff, cone_exponent, expected", [("none", 4.0, (-2.0, -2.0)),
                                                               ("inverse_square", 4.0, (-0.5, 0.5)),
                                                               ("cone", 4.0, (3.0, 5.0))])
def test_the_flashs_falloff_is_fitted_to_the_photo(falloff, cone_exponent, expected):
    """A photo of red bricks under the paper's light (no falloff), a point source's (inverse square) and an LED's beam
    (cone exponent 4) gets its falloff back as a cone exponent (−2 none, 0 inverse square), and the settings to render
    it with; a light that is not a co-located flash is left as given."""
    from matforge.methods.heuristic import falloff_settings, fit_falloff

    maps = preset("red_bricks", 128, seed=3)
    true = auto_exposure(maps, PAPER.replace(falloff=falloff, cone_exponent=cone_exponent))
    encoded, _ = flash_photo(maps, true, seed=1, auto_expose=False)
    settings, record = fit_falloff(to_linear(encoded), PAPER)
    assert expected[0] <= record["cone_exponent"] <= expected[1], record
    assert settings == falloff_settings(PAPER, record["cone_exponent"])
    assert falloff_settings(PAPER, -2.0).falloff == "none" and falloff_settings(PAPER, 0.0).falloff == "inverse_square"
    directional = PAPER.replace(light="directional")
    assert fit_falloff(to_linear(encoded), directional) == (directional, {"fitted": False})


def test_the_photos_colour_tells_the_falloff_where_its_luminance_does_not():
    """Brown leather under an LED's beam (cone exponent 4): the highlight's lobe trades with the falloff, so every
    falloff fits the luminance within a few percent; the colour (the photo less its luminance) holds the diffuse and
    the highlight's tint, which the fit takes out, and reads the beam. A highlight left warm by the white balance does
    not make a metal's colour read a falloff (without the tint it reads k = 8). A grey material under a strong, sharp
    white highlight has no colour at all, so that term then costs nothing."""
    from matforge.methods.heuristic import falloff_reading, fit_falloff

    maps = preset("brown_leather", 128, seed=3)
    true = auto_exposure(maps, PAPER.replace(falloff="cone", cone_exponent=4.0))
    encoded, _ = flash_photo(maps, true, seed=1, auto_expose=False)
    _, record = fit_falloff(to_linear(encoded), PAPER)
    assert falloff_reading([list(record["luminance_costs"].values())]) == (False, 0.0), record
    assert record["identified"] and 3.0 <= record["cone_exponent"] <= 5.0, record

    # a white balance that leaves the flash's highlight warm: metal plates, whose photo is mostly that highlight
    maps = preset("metal_plates", 128, seed=3)
    true = auto_exposure(maps, PAPER.replace(falloff="inverse_square"))
    diffuse = render(replace(maps, specular=0.0 * maps.specular), true)
    lobe = render(replace(maps, diffuse=0.0 * maps.diffuse), true)
    warm = (diffuse + lobe * torch.tensor([1.08, 1.0, 0.88]).view(1, 3, 1, 1)).clamp(0.0, 1.0)
    _, record = fit_falloff(warm, PAPER)
    assert record["cone_exponent"] == 0.0, record

    grey = _uniform(albedo=(0.3, 0.3, 0.3), specular=0.4, roughness=0.2)
    _, clean = flash_photo(grey, PAPER.replace(falloff="inverse_square"), noise_std=0.0)
    _, record = fit_falloff(clean.clamp(0.0, 1.0), PAPER)
    assert max(record["chroma_costs"].values()) < 1e-9 * min(record["luminance_costs"].values()), record


def test_a_photo_that_does_not_tell_its_falloff_gets_a_point_sources():
    """Metal plates under the paper's light: the dark diffuse leaves the lobe all the fit sees, every falloff fits
    within a few percent, and the fit takes a point source's inverse square rather than the steepest."""
    from matforge.methods.heuristic import fit_falloff

    maps = preset("metal_plates", 128, seed=3)
    encoded, _ = flash_photo(maps, auto_exposure(maps, PAPER), seed=1, auto_expose=False)
    settings, record = fit_falloff(to_linear(encoded), PAPER)
    assert not record["identified"] and record["cone_exponent"] == 0.0 and settings.falloff == "inverse_square"
