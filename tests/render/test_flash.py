"""Properties of the flash / point-light / scanner renderer in :mod:`matforge.render.flash`."""

from __future__ import annotations

import math

import pytest
import torch

from matforge.materials.maps import MaterialMaps, height_to_normal
from matforge.render.brdf import EPS
from matforge.render.flash import (
    PAPER,
    PHYSICAL,
    SCANNER,
    RenderSettings,
    light_and_view,
    parse_vector,
    render,
    shade,
    shade_terms,
    surface_points,
)


def constant_maps(h: int, w: int, diffuse=(1.0, 1.0, 1.0), specular=0.0, roughness=1.0) -> MaterialMaps:
    """A flat, uniform float64 sample (normal +z)."""
    d = torch.tensor(diffuse, dtype=torch.float64).view(1, 3, 1, 1).expand(1, 3, h, w).clone()
    normal = torch.zeros(1, 3, h, w, dtype=torch.float64)
    normal[:, 2] = 1.0
    return MaterialMaps(diffuse=d, specular=torch.full((1, 1, h, w), specular, dtype=torch.float64),
                        roughness=torch.full((1, 1, h, w), roughness, dtype=torch.float64), normal=normal)


def random_maps(seed: int, h: int, w: int, height_scale: float = 3.0) -> MaterialMaps:
    """Random float64 maps whose normals come from a random height map."""
    g = torch.Generator().manual_seed(seed)

    def rand(c: int, lo: float = 0.0, hi: float = 1.0) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(1, c, h, w, generator=g, dtype=torch.float64)

    height = rand(1)
    return MaterialMaps(diffuse=rand(3), specular=rand(1, 0.02, 0.9), roughness=rand(1, 0.2, 0.9), height=height,
                        normal=height_to_normal(height, height_scale))


GRAD_SETTINGS = {
    "paper": PAPER,
    "physical": PHYSICAL,
    "point-cone": PHYSICAL.replace(light="point", light_position=(0.4, -0.3, 1.1), falloff="cone"),
    "scanner": SCANNER,
}


@pytest.mark.parametrize("name", list(GRAD_SETTINGS))
def test_gradcheck_through_height(name):
    """shade() has correct float64 gradients w.r.t. diffuse, specular, roughness and height (via normals)."""
    settings = GRAD_SETTINGS[name]
    maps = random_maps(0, 3, 3)
    points = surface_points(3, 3, pixel_centers=settings.pixel_centers, dtype=torch.float64)
    inputs = (maps.diffuse.clone().requires_grad_(), maps.specular.clone().requires_grad_(),
              (0.2 + 0.7 * maps.roughness).requires_grad_(), maps.height.clone().requires_grad_())

    def fn(diffuse, specular, roughness, height):
        return shade(diffuse, specular, roughness, height_to_normal(height, 3.0), points, settings)

    assert torch.autograd.gradcheck(fn, inputs)
    fn(*inputs).sum().backward()
    for label, t in zip(("diffuse", "specular", "roughness", "height"), inputs):
        assert float(t.grad.abs().sum()) > 0, f"no gradient reaches the {label} map"


def test_gradcheck_light_position():
    """A batch of point-light positions gets correct gradients (random-light training)."""
    settings = PHYSICAL.replace(light="point", falloff="cone")
    maps = random_maps(1, 3, 3).map(lambda t: t.expand(2, -1, -1, -1))
    points = surface_points(3, 3, dtype=torch.float64)
    lights = torch.tensor([[0.3, 0.2, 1.2], [-0.5, 0.1, 0.9]], dtype=torch.float64, requires_grad=True)

    def fn(p):
        return shade(maps.diffuse, maps.specular, maps.roughness, maps.normal, points, settings, p)

    assert torch.autograd.gradcheck(fn, (lights,))


def test_white_lambertian_gives_intensity_at_centre_physical():
    """PHYSICAL: a white Lambertian plane lit head-on gives exactly I at the centre pixel."""
    maps = constant_maps(5, 5)  # odd size: pixel (2, 2)'s centre is the image centre
    img = render(maps, PHYSICAL.replace(intensity=2.5))
    assert float(img[0, :, 2, 2].sub(2.5).abs().max()) < 1e-12
    assert float(img.max()) == float(img[0, 0, 2, 2])


def test_white_lambertian_gives_intensity_at_centre_paper():
    """PAPER: the centre pixel is I up to the spherical-Gaussian Fresnel's residual at F0 = 0."""
    maps = constant_maps(4, 4)  # even size: corner-sampled pixel (2, 2) is the image centre
    img = render(maps, PAPER.replace(intensity=2.5))
    residual = 2.0 ** (-5.55473 - 6.98316)  # F at v·h = 1, F0 = 0; D = 1/(π(1 + 1e-4)²), V = 1 at r = 1
    spec = residual / (math.pi * (1 + 1e-4) ** 2) / 4.0
    expected = 2.5 * math.pi * (1 / math.pi + spec)
    assert float(img[0, :, 2, 2].sub(expected).abs().max()) < 1e-12
    assert expected == pytest.approx(2.5, rel=1e-4)


def test_orthographic_head_on_is_uniform():
    """An orthographic view lit by a head-on directional light renders a uniform sample uniformly, exactly."""
    maps = constant_maps(6, 8, diffuse=(0.2, 0.5, 0.7), specular=0.04, roughness=0.4)
    for settings in (RenderSettings(fov_deg=None, light="directional", light_direction=(0.0, 0.0, 3.0)),
                     RenderSettings(fov_deg=None, light="colocated", falloff="inverse_square")):
        img = render(maps, settings)
        assert torch.equal(img, img[:, :, :1, :1].expand_as(img))
        assert float(img[0, 0, 0, 0]) > 0.2


def paper_pixel(maps: MaterialMaps, r: int, c: int) -> list[float]:
    """The EGSR 2020 renderer for one pixel, by hand: pixel units, y pointing down the image, DirectX normal."""
    _, h, w = maps.shape
    d = w / (2 * math.tan(math.radians(33.0)))
    to_cam = (w / 2 - c, h / 2 - r, d)
    length = math.sqrt(sum(x * x for x in to_cam))
    v = [x / length for x in to_cam]
    nx, ny, nz = (float(maps.normal[0, i, r, c]) for i in range(3))
    n = (nx, -ny, nz)
    ndv = max(sum(a * b for a, b in zip(n, v)), 1e-8)  # l = v = h: every dot product is n·v
    alpha = float(maps.roughness[0, 0, r, c]) ** 2
    s = float(maps.specular[0, 0, r, c])
    dist = alpha ** 2 / (math.pi * (ndv ** 2 * (alpha ** 2 - 1) + 1 + 1e-4) ** 2)
    k = alpha / 2
    vis = 1 / ((ndv * (1 - k) + k) ** 2)
    fres = s + (1 - s) * 2 ** ((-5.55473 - 6.98316) * 1.0)
    return [math.pi * (fres * dist * vis / 4 + float(maps.diffuse[0, ch, r, c]) / math.pi) * ndv for ch in range(3)]


def test_paper_preset_matches_hand_computation():
    """PAPER at a few pixels equals the EGSR 2020 formulas evaluated by hand (66°, corner pixels, π f (n·l))."""
    maps = random_maps(3, 6, 8, height_scale=6.0)
    img = render(maps, PAPER)
    for r, c in [(0, 0), (2, 5), (5, 7), (3, 4)]:
        expected = torch.tensor(paper_pixel(maps, r, c), dtype=torch.float64)
        torch.testing.assert_close(img[0, :, r, c], expected, rtol=1e-12, atol=0)


def test_surface_points_convention():
    """Points span x ∈ [-1, 1] left to right, y = +H/W at the top row, 2/W apart; z = 0."""
    corners = surface_points(4, 8, pixel_centers=False, dtype=torch.float64)
    centres = surface_points(4, 8, pixel_centers=True, dtype=torch.float64)
    assert corners[0, :, 0, 0].tolist() == [-1.0, 0.5, 0.0]
    assert centres[0, :, 0, 0].tolist() == [-1.0 + 0.125, 0.5 - 0.125, 0.0]
    torch.testing.assert_close(centres[0, 0, 0, :], -centres[0, 0, 0, :].flip(0))
    torch.testing.assert_close(centres[0, 1, :, 0], -centres[0, 1, :, 0].flip(0))
    assert torch.allclose(centres[0, 0, :, 1:] - centres[0, 0, :, :-1], torch.tensor(0.25, dtype=torch.float64))
    assert bool((centres[0, 1, :-1] > centres[0, 1, 1:]).all())


def test_camera_distance():
    """The perspective camera sits 1/tan(fov/2) above the centre, so the image spans x ∈ [-1, 1]."""
    assert RenderSettings(fov_deg=66.0).camera_distance == pytest.approx(1 / math.tan(math.radians(33.0)))
    assert RenderSettings(fov_deg=90.0).camera_distance == pytest.approx(1.0)
    assert math.isinf(RenderSettings(fov_deg=None).camera_distance)


def points_along(direction: tuple[float, float], foot: tuple[float, float], steps: int = 9) -> torch.Tensor:
    t = torch.linspace(0.0, 2.0, steps, dtype=torch.float64)
    x, y = foot[0] + t * direction[0], foot[1] + t * direction[1]
    return torch.stack([x, y, torch.zeros_like(x)]).view(1, 3, 1, steps)


@pytest.mark.parametrize("light", [None, (0.3, -0.2, 1.0)])
def test_falloff_modes(light):
    """inverse_square is 1 below the light and falls with distance; cone ≤ inverse_square; none is 1."""
    base = PHYSICAL if light is None else PHYSICAL.replace(light="point", light_position=light)
    foot = (0.0, 0.0) if light is None else light[:2]
    pts = points_along((0.6, 0.8), foot)
    _, _, inv = light_and_view(pts, base)
    _, _, cone = light_and_view(pts, base.replace(falloff="cone", cone_exponent=4.0))
    _, _, none = light_and_view(pts, base.replace(falloff="none"))
    assert float(inv[..., 0]) == pytest.approx(1.0, abs=1e-15)
    assert bool((inv[..., 1:] < inv[..., :-1]).all())
    assert float(cone[..., 0]) == pytest.approx(1.0, abs=1e-15)
    assert bool((cone[..., 1:] < inv[..., 1:]).all())
    assert torch.equal(none, torch.ones_like(none))
    height = base.camera_distance if light is None else light[2]
    dist2 = (pts[:, 0] - foot[0]) ** 2 + (pts[:, 1] - foot[1]) ** 2 + height ** 2
    torch.testing.assert_close(inv[:, 0], height ** 2 / dist2)
    torch.testing.assert_close(cone[:, 0], inv[:, 0] * (height ** 2 / dist2) ** 2)


def test_exposure_doubles_per_stop():
    """Each stop of exposure doubles the image; intensity scales it linearly."""
    maps = random_maps(4, 4, 4)
    base = render(maps, PHYSICAL)
    torch.testing.assert_close(render(maps, PHYSICAL.replace(exposure=1.0)), 2 * base, rtol=1e-14, atol=0)
    torch.testing.assert_close(render(maps, PHYSICAL.replace(exposure=-2.0)), base / 4, rtol=1e-14, atol=0)
    torch.testing.assert_close(render(maps, PHYSICAL.replace(intensity=3.0)), 3 * base, rtol=1e-14, atol=0)


def test_light_below_horizon_is_black():
    """A directional light below the surface leaves a flat sample (clamped n·l = EPS) black."""
    maps = constant_maps(3, 3, specular=0.5, roughness=0.5)
    img = render(maps, SCANNER.replace(light_direction=(0.0, 1.0, -0.5)))
    assert float(img.max()) < 10 * EPS


def test_batched_light_positions_match_single_renders():
    """light_position as a (B, 3) tensor renders each batch item under its own light."""
    maps = random_maps(5, 4, 4)
    settings = PHYSICAL.replace(light="point")
    lights = [(0.3, 0.2, 1.2), (-0.5, 0.1, 0.9)]
    batched = render(maps.map(lambda t: t.expand(2, -1, -1, -1)), settings,
                     light_position=torch.tensor(lights, dtype=torch.float64))
    for i, p in enumerate(lights):
        torch.testing.assert_close(batched[i : i + 1], render(maps, settings.replace(light_position=p)))


def test_opacity_scales_the_render():
    """Maps with an opacity map render as O times the opaque render."""
    maps = random_maps(6, 4, 4)
    opacity = torch.linspace(0, 1, 16, dtype=torch.float64).view(1, 1, 4, 4)
    thin = MaterialMaps(diffuse=maps.diffuse, specular=maps.specular, roughness=maps.roughness,
                        normal=maps.normal, opacity=opacity)
    torch.testing.assert_close(render(thin, PAPER), render(maps, PAPER) * opacity)


@pytest.mark.parametrize("kw,match", [({"fov_deg": 0.0}, "fov_deg"), ({"fov_deg": 180.0}, "fov_deg"),
                                      ({"light": "spot"}, "light"), ({"falloff": "linear"}, "falloff")])
def test_settings_are_validated(kw, match):
    """Invalid RenderSettings raise ValueError naming the field."""
    with pytest.raises(ValueError, match=match):
        RenderSettings(**kw)


def test_settings_round_trip_through_dict():
    """to_dict() holds every field, so a result's manifest can rebuild its settings."""
    assert RenderSettings(**SCANNER.to_dict()) == SCANNER


def test_parse_vector():
    """'X,Y,Z' parses to floats; anything but three numbers is a ValueError."""
    assert parse_vector(" 0.5, -1,2 ") == (0.5, -1.0, 2.0)
    with pytest.raises(ValueError, match="three"):
        parse_vector("1,2")


@pytest.mark.parametrize("settings", [PAPER, PAPER.replace(diffuse_model="energy")])
def test_shade_terms_split_the_render_into_its_diffuse_and_lobe(settings):
    """shade(ρd, ...) = a · ρd + b for any ρd, on a bumped, glossy sample (both diffuse models)."""
    g = torch.Generator().manual_seed(3)
    h = w = 24
    normal = height_to_normal(torch.rand(1, 1, h, w, generator=g, dtype=torch.float64) * 4.0, scale=1.0)
    spec = torch.full((1, 1, h, w), 0.3, dtype=torch.float64)
    rough = 0.2 + 0.6 * torch.rand(1, 1, h, w, generator=g, dtype=torch.float64)
    points = surface_points(h, w, dtype=torch.float64)
    a, b = shade_terms(spec, rough, normal, points, settings)
    diffuse = torch.rand(1, 3, h, w, generator=g, dtype=torch.float64)
    assert torch.allclose(a * diffuse + b, shade(diffuse, spec, rough, normal, points, settings), atol=1e-12)
    assert float(b.max()) > 0.01 and float(a.min()) > 0.0
