"""Properties of the Cook-Torrance terms in :mod:`matforge.render.brdf`."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from matforge.materials.maps import normalize
from matforge.render.brdf import (
    cook_torrance,
    fresnel_schlick,
    fresnel_schlick_sg,
    ggx_distribution,
    ggx_distribution_paper,
    smith_g1_ggx,
    visibility_smith_exact,
    visibility_smith_schlick,
)

OPTIONS = list(itertools.product(("paper", "ggx"), ("smith_schlick", "smith_exact"), ("schlick_sg", "schlick"),
                                 ("lambert", "energy")))


def f64(x) -> torch.Tensor:
    return torch.tensor(x, dtype=torch.float64)


def upper_directions(g: torch.Generator) -> torch.Tensor:
    """Random unit vectors ``(1, 3, 2, 2)`` around +z."""
    v = torch.randn(1, 3, 2, 2, generator=g, dtype=torch.float64)
    v[:, 2] = v[:, 2].abs() + 2.0
    return normalize(v)


def tiny_inputs(seed: int = 0, specular_channels: int = 1):
    """ρd, F0, r, n, l, v on a 2x2 image, with every dot product well above the EPS clamp (no kinks)."""
    g = torch.Generator().manual_seed(seed)
    diffuse = torch.rand(1, 3, 2, 2, generator=g, dtype=torch.float64)
    specular = 0.1 + 0.8 * torch.rand(1, specular_channels, 2, 2, generator=g, dtype=torch.float64)
    roughness = 0.3 + 0.6 * torch.rand(1, 1, 2, 2, generator=g, dtype=torch.float64)
    n, l, v = (upper_directions(g) for _ in range(3))
    assert min(float((a * b).sum(1).min()) for a, b in ((n, l), (n, v), (l, v))) > 0.1
    return diffuse, specular, roughness, n, l, v


@pytest.mark.parametrize("distribution,visibility,fresnel,diffuse_model", OPTIONS)
def test_gradcheck_every_option(distribution, visibility, fresnel, diffuse_model):
    """Both lobes have correct float64 gradients w.r.t. ρd, F0, r, n, l and v for every option."""
    inputs = tuple(t.requires_grad_() for t in tiny_inputs())

    def fn(*args):
        return cook_torrance(*args, distribution=distribution, visibility=visibility, fresnel=fresnel,
                             diffuse_model=diffuse_model)

    assert torch.autograd.gradcheck(fn, inputs)


@pytest.mark.parametrize("distribution,visibility,fresnel,diffuse_model", OPTIONS)
def test_reciprocity(distribution, visibility, fresnel, diffuse_model):
    """f(l, v) = f(v, l) (Helmholtz reciprocity) for every option."""
    diffuse, specular, roughness, n, l, v = tiny_inputs(1, specular_channels=3)
    kw = dict(distribution=distribution, visibility=visibility, fresnel=fresnel, diffuse_model=diffuse_model)
    a = cook_torrance(diffuse, specular, roughness, n, l, v, **kw)
    b = cook_torrance(diffuse, specular, roughness, n, v, l, **kw)
    torch.testing.assert_close(a, b, rtol=1e-12, atol=0)


@pytest.mark.parametrize("alpha", [0.1, 0.5, 1.0])
def test_ggx_is_normalised(alpha):
    """The projected GGX distribution integrates to one: ∫ D(m) (n·m) dω_m = 1."""
    theta = torch.linspace(0.0, math.pi / 2, 400_001, dtype=torch.float64)
    c = torch.cos(theta)
    integrand = ggx_distribution(c, torch.tensor(alpha, dtype=torch.float64)) * c * torch.sin(theta)
    assert float(2 * math.pi * torch.trapezoid(integrand, theta)) == pytest.approx(1.0, abs=1e-5)


@pytest.mark.parametrize("alpha,theta_v_deg", [(0.2, 30.0), (0.5, 60.0), (0.9, 75.0)])
def test_smith_g1_matches_ggx(alpha, theta_v_deg):
    """Exact Smith masking is the one of GGX: ∫ G1(v) max(0, v·m) D(m) dω_m = v·n (Heitz 2014, eq. 2)."""
    n_theta, n_phi = 1500, 720
    theta = (torch.arange(n_theta, dtype=torch.float64) + 0.5) * (math.pi / 2) / n_theta
    phi = (torch.arange(n_phi, dtype=torch.float64) + 0.5) * (2 * math.pi) / n_phi
    th, ph = torch.meshgrid(theta, phi, indexing="ij")
    m = torch.stack([th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()])
    tv = math.radians(theta_v_deg)
    v = torch.tensor([math.sin(tv), 0.0, math.cos(tv)], dtype=torch.float64).view(3, 1, 1)
    a = torch.tensor(alpha, dtype=torch.float64)
    d_omega = th.sin() * (math.pi / 2 / n_theta) * (2 * math.pi / n_phi)
    projected = ((v * m).sum(0).clamp_min(0.0) * ggx_distribution(m[2], a) * d_omega).sum()
    g1 = smith_g1_ggx(torch.tensor(math.cos(tv), dtype=torch.float64), a)
    assert float(g1 * projected) == pytest.approx(math.cos(tv), rel=2e-3)


def test_smith_g1_limits():
    """G1 is 1 at normal incidence, decreases with the angle and vanishes at grazing."""
    a = torch.tensor(0.5, dtype=torch.float64)
    c = torch.cos(torch.deg2rad(torch.tensor([0.0, 30.0, 60.0, 85.0, 89.999], dtype=torch.float64)))
    g = smith_g1_ggx(c, a)
    assert float(g[0]) == pytest.approx(1.0, abs=1e-15)
    assert bool((g[1:] < g[:-1]).all())
    assert float(g[-1]) < 1e-3


def test_paper_distribution_formula():
    """The EGSR 2020 D adds 1e-4 inside the squared denominator: α² / (π ((n·h)²(α² − 1) + 1 + 1e-4)²)."""
    for c, r in [(1.0, 0.3), (0.9, 0.5), (0.5, 0.8)]:
        a2 = (r * r) ** 2
        expected = a2 / (math.pi * (c * c * (a2 - 1) + 1 + 1e-4) ** 2)
        got = ggx_distribution_paper(f64(c), f64(r * r))
        assert float(got) == pytest.approx(expected, rel=1e-13)
        exact = ggx_distribution(f64(c), f64(r * r))
        assert float(got) < float(exact)


def test_smith_schlick_uses_half_alpha():
    """The paper's visibility is 1 / ((n·l (1 − k) + k)(n·v (1 − k) + k)) with k = α/2."""
    nl, nv, alpha = 0.7, 0.4, 0.36
    k = alpha / 2
    expected = 1.0 / ((nl * (1 - k) + k) * (nv * (1 - k) + k))
    assert float(visibility_smith_schlick(f64(nl), f64(nv), f64(alpha))) == pytest.approx(expected, rel=1e-13)
    g = smith_g1_ggx(f64(nl), f64(alpha)) * smith_g1_ggx(f64(nv), f64(alpha)) / (nl * nv)
    assert float(visibility_smith_exact(f64(nl), f64(nv), f64(alpha))) == pytest.approx(float(g), rel=1e-13)


def test_fresnel_at_normal_and_grazing_incidence():
    """Schlick's F is F0 at v·h = 1 and 1 at v·h = 0; the spherical-Gaussian fit is within 2e-4 of both.

    At v·h = 1 the fit gives F0 + (1 − F0)·2^(−12.53789), not F0 exactly.
    """
    f0 = torch.tensor([0.0, 0.04, 0.5, 1.0], dtype=torch.float64)
    one, zero = torch.ones_like(f0), torch.zeros_like(f0)
    torch.testing.assert_close(fresnel_schlick(one, f0), f0, rtol=0, atol=0)
    torch.testing.assert_close(fresnel_schlick(zero, f0), one, rtol=0, atol=0)
    residual = 2.0 ** (-5.55473 - 6.98316)
    torch.testing.assert_close(fresnel_schlick_sg(one, f0), f0 + (1 - f0) * residual, rtol=1e-14, atol=0)
    assert float((fresnel_schlick_sg(one, f0) - f0).abs().max()) < 2e-4
    torch.testing.assert_close(fresnel_schlick_sg(zero, f0), one, rtol=0, atol=0)
    x = torch.linspace(0, 1, 101, dtype=torch.float64)
    assert float((fresnel_schlick_sg(x, zero[:1]) - fresnel_schlick(x, zero[:1])).abs().max()) < 0.01


def test_diffuse_models():
    """'lambert' is ρd/π (the paper); 'energy' is ρd (1 − ρs)/π (Deschaintre 2018)."""
    diffuse, specular, roughness, n, l, v = tiny_inputs(2)
    lam, spec_a = cook_torrance(diffuse, specular, roughness, n, l, v, diffuse_model="lambert")
    energy, spec_b = cook_torrance(diffuse, specular, roughness, n, l, v, diffuse_model="energy")
    torch.testing.assert_close(lam, diffuse / math.pi)
    torch.testing.assert_close(energy, diffuse * (1 - specular) / math.pi)
    torch.testing.assert_close(spec_a, spec_b)


def test_scalar_specular_expands_to_rgb():
    """A 1-channel F0 gives the same 3-channel specular lobe as the grey RGB F0."""
    diffuse, specular, roughness, n, l, v = tiny_inputs(3)
    _, s1 = cook_torrance(diffuse, specular, roughness, n, l, v)
    _, s3 = cook_torrance(diffuse, specular.expand(-1, 3, -1, -1), roughness, n, l, v)
    assert s1.shape == (1, 3, 2, 2)
    torch.testing.assert_close(s1, s3, rtol=0, atol=0)


@pytest.mark.parametrize("option,value", [("distribution", "beckmann"), ("visibility", "height_correlated"),
                                          ("fresnel", "none"), ("diffuse_model", "oren_nayar")])
def test_unknown_option_is_named(option, value):
    """An unknown option raises ValueError naming the option and the value."""
    with pytest.raises(ValueError, match=rf"{option} must be .* got '{value}'"):
        cook_torrance(*tiny_inputs(), **{option: value})
