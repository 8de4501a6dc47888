import dataclasses
import math

import numpy as np
import pytest
import torch

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps, linear_to_srgb, normalize
from matforge.simulation.photo import (EXPOSURE_TARGET, Condition, auto_exposure, flash_photo, grey_scale_light,
                                       novel_lights, render_condition, render_novel, shoulder_curve, to_linear)
from matforge.materials.procedural import generate, preset
from matforge.render.brdf import cook_torrance
from matforge.render.flash import PAPER, PHYSICAL, render, surface_points


def _grey(h: int = 48, w: int = 64, albedo: float = 0.5) -> MaterialMaps:
    ones = torch.ones(1, 1, h, w)
    return MaterialMaps(diffuse=albedo * ones.expand(1, 3, h, w).clone(), specular=0.0 * ones, roughness=ones,
                        height=0.5 * ones)


@pytest.fixture(scope="module")
def leather() -> MaterialMaps:
    return generate("leather", 64, seed=2)


def test_same_seed_same_photo_other_seed_other_noise(leather):
    """The photo is a function of the maps, settings and seed; the clean render does not depend on the seed."""
    a, ca = flash_photo(leather, seed=3)
    b, cb = flash_photo(leather, seed=3)
    c, cc = flash_photo(leather, seed=4)
    assert np.array_equal(a, b) and torch.equal(ca, cc)
    assert not np.array_equal(a, c)


def test_noise_is_zero_mean_with_the_requested_std():
    """With a linear 16-bit encoding the photo minus the clean render has mean ~0 and std ~noise_std."""
    enc, clean = flash_photo(_grey(128, 128), noise_std=0.01, seed=0, bits=16, curve="linear")
    resid = enc.astype(np.float64) / 65535.0 - clean[0].permute(1, 2, 0).double().numpy()
    assert abs(resid.mean()) < 3e-4
    assert resid.std() == pytest.approx(0.01, rel=0.03)


def test_noise_free_photo_is_the_srgb_encoded_quantised_render(leather):
    """noise_std=0: the 8-bit photo equals round(255 · sRGB(clean)); 16 bits decode back within quantisation."""
    enc, clean = flash_photo(leather, noise_std=0.0)
    assert enc.dtype == np.uint8 and enc.shape == (64, 64, 3)
    expected = torch.round(linear_to_srgb(clean.clamp(0, 1)) * 255)[0].permute(1, 2, 0).numpy().astype(np.uint8)
    assert np.array_equal(enc, expected)
    enc16, clean16 = flash_photo(leather, noise_std=0.0, bits=16)
    assert enc16.dtype == np.uint16
    back = to_linear(enc16)
    assert torch.allclose(back, clean16.clamp(0, 1), atol=2e-4)


def test_gamma_curve_is_an_option(leather):
    """curve='gamma2.2' encodes with x^(1/2.2), which differs from sRGB in the darks."""
    enc, clean = flash_photo(leather, noise_std=0.0, bits=16, curve="gamma2.2")
    assert torch.allclose(to_linear(enc, "gamma2.2"), clean.clamp(0, 1), atol=2e-4)
    assert not np.array_equal(enc, flash_photo(leather, noise_std=0.0, bits=16)[0])


def test_exposure_puts_the_highlight_just_below_white(leather):
    """The clean render's 99.5th percentile (brightest channel) is 0.95; auto_exposure's settings reproduce it."""
    _, clean = flash_photo(leather, noise_std=0.0)
    peak = clean.amax(dim=1).flatten()
    assert float(peak.quantile(0.995)) == pytest.approx(EXPOSURE_TARGET, abs=0.01)
    assert torch.allclose(render(leather, auto_exposure(leather)), clean, rtol=1e-4, atol=1e-6)
    _, raw = flash_photo(leather, noise_std=0.0, auto_expose=False)
    assert torch.allclose(raw, render(leather, PAPER))


def test_novel_conditions_are_off_axis_and_documented():
    """Four point lights away from the camera axis and one novel view with its own camera."""
    conds = novel_lights()
    lights = [c for c in conds if c.camera is None]
    views = [c for c in conds if c.camera is not None]
    assert len(lights) == 4 and len(views) == 1
    assert all(math.hypot(c.light[0], c.light[1]) > 0.3 and c.light[2] > 0 for c in conds)
    assert len({c.name for c in conds}) == len(conds)


def test_render_novel_gives_one_render_per_condition(leather):
    """render_novel returns a (1, 3, H, W) render for every condition, and they differ from each other."""
    out = render_novel(leather, PHYSICAL)
    assert list(out) == [c.name for c in novel_lights()]
    assert all(v.shape == (1, 3, 64, 64) for v in out.values())
    values = list(out.values())
    assert not torch.allclose(values[0], values[1])


def test_the_photo_camera_as_a_condition_gives_the_photo_render(leather):
    """A condition with the settings' own camera and a flash there reproduces the plain render."""
    d = PAPER.camera_distance
    same = render_condition(leather, Condition("flash", (0.0, 0.0, d), camera=(0.0, 0.0, d)), PAPER)
    assert torch.allclose(same, render(leather, PAPER), rtol=1e-4, atol=1e-6)


def test_moved_camera_uses_the_view_from_that_camera(leather):
    """An off-axis camera renders with v = normalize(camera − point), computed here directly."""
    cam, light = (0.9, -0.3, 1.3), (0.2, 0.5, 1.1)
    got = render_condition(leather, Condition("v", light, camera=cam), PHYSICAL)
    pts = surface_points(64, 64, pixel_centers=PHYSICAL.pixel_centers)
    to_l = torch.tensor(light).view(1, 3, 1, 1) - pts
    l, v = normalize(to_l), normalize(torch.tensor(cam).view(1, 3, 1, 1) - pts)
    diff, spec = cook_torrance(leather.diffuse, leather.specular, leather.roughness, leather.normal, l, v,
                               distribution=PHYSICAL.distribution, visibility=PHYSICAL.visibility,
                               fresnel=PHYSICAL.fresnel)
    falloff = light[2] ** 2 / (to_l * to_l).sum(dim=1, keepdim=True)
    n_dot_l = (leather.normal * l).sum(dim=1, keepdim=True).clamp_min(1e-8)
    expected = math.pi * (diff + spec) * n_dot_l * falloff * leather.opacity
    assert torch.allclose(got, expected, rtol=1e-4, atol=1e-6)


def test_a_white_balance_off_the_flash_tints_the_whole_photo(leather):
    """The camera's gains multiply the render, the flash's highlight with the diffuse."""
    settings = auto_exposure(leather, PAPER)
    _, white = flash_photo(leather, settings, noise_std=0.0, auto_expose=False)
    _, warm = flash_photo(leather, settings, noise_std=0.0, auto_expose=False, white_balance=(1.1, 1.0, 0.85))
    assert torch.allclose(warm, white * torch.tensor([1.1, 1.0, 0.85]).view(1, 3, 1, 1))


@pytest.mark.parametrize("kwargs", [{"bits": 12}, {"noise_std": -0.1}, {"curve": "log"},
                                    {"white_balance": (1.0, 0.0, 1.0)}, {"white_balance": (1.0, 1.0)}])
def test_bad_photo_options_are_user_errors(leather, kwargs):
    """Unsupported bit depths, negative noise, unknown curves and white balances that are not three gains raise
    UserError."""
    with pytest.raises(UserError):
        flash_photo(leather, **kwargs)


def test_a_batch_of_materials_is_a_user_error():
    """One photo is made from one material."""
    two = _grey().map(lambda t: torch.cat([t, t]))
    with pytest.raises(UserError):
        flash_photo(two)


def test_to_linear_rejects_non_rgb_arrays():
    """to_linear wants an H x W x 3 uint8 / uint16 array."""
    with pytest.raises(UserError):
        to_linear(np.zeros((4, 4), np.uint8))
    with pytest.raises(UserError):
        to_linear(np.zeros((4, 4, 3), np.float32))


def test_a_phones_shoulder_keeps_black_and_white_and_lifts_the_mid_tones():
    """t(x) = (1 + k) x / (1 + k x): 0 and 1 stay, k = 1 takes 0.25 to 0.4, the highlight's slope at white falls to
    1 / (1 + k); k = 0 is the identity, a negative k one line."""
    x = torch.tensor([0.0, 0.25, 1.0])
    assert torch.allclose(shoulder_curve(x, 1.0), torch.tensor([0.0, 0.4, 1.0]))
    assert torch.equal(shoulder_curve(x, 0.0), x)
    top = torch.tensor([0.999, 1.0])
    assert float((shoulder_curve(top, 3.0)[1] - shoulder_curve(top, 3.0)[0]) / 0.001) == pytest.approx(0.25, rel=0.01)
    with pytest.raises(UserError, match="shoulder"):
        shoulder_curve(x, -0.5)


def test_the_grey_scale_in_even_light_has_its_steps_reflectances():
    """Each step reads its reflectance 10^−D over the lightest step's, times the white asked for."""
    light = grey_scale_light(white=0.8, step_px=8)
    assert light.shape == (1, 3, 48, 160)
    steps = light[0, 1, 0, ::8]
    assert torch.allclose(steps, 0.8 * 10.0 ** -(0.1 * torch.arange(20.0)), rtol=1e-5)


def test_room_light_adds_the_sky_to_the_diffuse_and_the_specular():
    """The ambient image of a flat white-diffuse sample is its sky radiance everywhere (a tilted normal sees less sky,
    the specular adds F0); in a flash photo it lifts the edges, which the flash leaves darker than the centre."""
    from matforge.simulation.photo import ambient_light

    flat = MaterialMaps(diffuse=torch.ones(1, 3, 8, 8), specular=torch.zeros(1, 1, 8, 8),
                        roughness=torch.full((1, 1, 8, 8), 0.5), normal=torch.tensor([0.0, 0.0, 1.0])
                        .view(1, 3, 1, 1).expand(1, 3, 8, 8).contiguous())
    assert torch.allclose(ambient_light(flat, 0.3), torch.full((1, 3, 8, 8), 0.3))
    tilted = dataclasses.replace(flat, normal=torch.tensor([0.6, 0.0, 0.8]).view(1, 3, 1, 1).expand(1, 3, 8, 8),
                                 specular=torch.full((1, 1, 8, 8), 0.04))
    assert torch.allclose(ambient_light(tilted, 1.0), torch.full((1, 3, 8, 8), 0.9 + 0.04))
    maps = preset("denim", 64)
    _, dark = flash_photo(maps, PAPER, noise_std=0.0, auto_expose=False)
    _, lit = flash_photo(maps, PAPER, noise_std=0.0, auto_expose=False, ambient=0.2)
    ratio = lambda x: float(x[..., :8, :8].mean() / x[..., 28:36, 28:36].mean())  # noqa: E731
    assert ratio(lit) > ratio(dark) + 0.02
    with pytest.raises(UserError):
        ambient_light(flat, -1.0)


def test_a_flash_beside_the_lens_keeps_the_highlight_at_the_centre_and_lights_its_own_side_more():
    """With the flash ``offset`` beside the lens, a flat glossy sample's highlight is still at the photo's centre (the
    mirror point between the two; within a pixel, as the flash's cosine leans it toward the flash), while the
    diffuse's shading peaks under the flash: the flash's side is brighter."""
    ones = torch.ones(1, 1, 65, 65)
    flat = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1).expand(1, 3, 65, 65).contiguous()
    glossy = MaterialMaps(diffuse=0.0 * ones.expand(1, 3, 65, 65), specular=0.5 * ones, roughness=0.1 * ones,
                          normal=flat)
    matte = MaterialMaps(diffuse=0.5 * ones.expand(1, 3, 65, 65).clone(), specular=0.0 * ones, roughness=ones,
                         normal=flat)
    for offset in (0.0, 0.3):
        _, shine = flash_photo(glossy, PAPER, noise_std=0.0, auto_expose=False, flash_offset=offset)
        row, col = divmod(int(shine[0, 0].argmax()), 65)
        assert row == 32 and abs(col - 32) <= (1 if offset else 0)
    centres = PAPER.replace(pixel_centers=True)   # the paper's corner-sampled pixels are not symmetric
    _, centred = flash_photo(matte, centres, noise_std=0.0, auto_expose=False)
    _, beside = flash_photo(matte, centres, noise_std=0.0, auto_expose=False, flash_offset=0.3)
    side = lambda x: float(x[0, 0, :, 48:].mean() / x[0, 0, :, :17].mean())  # noqa: E731  flash's side over the other
    assert side(centred) == pytest.approx(1.0, abs=1e-4)
    assert side(beside) > 1.02
    with pytest.raises(UserError):
        flash_photo(matte, PAPER.replace(fov_deg=None), flash_offset=0.3)
