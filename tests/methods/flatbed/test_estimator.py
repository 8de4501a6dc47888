"""The SVBSDF estimator and the elliptical-grid normal parameterisation."""

from __future__ import annotations

import math

import pytest
import torch

from matforge.errors import UserError
from matforge.methods.flatbed.estimator import (DECODER_CHANNELS, SVBSDFEstimator, albedo_from_delit, disc_to_square,
                                                discriminator_input, estimator_input, normal_from_square,
                                                polar_angles, square_from_normal, square_to_disc)
from matforge.methods.flatbed.losses import angular_loss

from .helpers import tiny_config, tiny_network


def test_square_disc_round_trip_and_boundary():
    """Fong's mapping is a bijection between the open square and the open disc: round trips are exact (1e-9 in
    float64), the square's edges land on the unit circle and its centre lines on the disc's axes."""
    g = torch.linspace(-0.999, 0.999, 41, dtype=torch.float64)
    x, y = torch.meshgrid(g, g, indexing="ij")
    u, v = square_to_disc(x, y)
    assert float((u * u + v * v).max()) <= 1.0
    x2, y2 = disc_to_square(u, v)
    assert torch.allclose(x2, x, atol=1e-9) and torch.allclose(y2, y, atol=1e-9)
    t = torch.linspace(-1, 1, 11)
    ue, ve = square_to_disc(torch.ones_like(t), t)
    assert torch.allclose(ue * ue + ve * ve, torch.ones_like(t), atol=1e-6)
    u0, v0 = square_to_disc(t, torch.zeros_like(t))
    assert torch.allclose(u0, t) and torch.equal(v0, torch.zeros_like(t))


def test_normals_from_square_are_unit_upper_hemisphere():
    """Every point of the square gives a unit normal with z ≥ 0; the centre is the flat normal (0, 0, 1);
    square_from_normal inverts it."""
    sq = torch.rand(2, 2, 9, 9) * 1.98 - 0.99
    n = normal_from_square(sq)
    assert torch.allclose(n.norm(dim=1), torch.ones(2, 9, 9), atol=1e-5)
    assert float(n[:, 2].min()) >= 0.0
    assert torch.allclose(normal_from_square(torch.zeros(1, 2, 1, 1)).flatten(), torch.tensor([0.0, 0.0, 1.0]))
    assert torch.allclose(square_from_normal(n), sq, atol=1e-4)


def test_polar_angles_give_the_angle_the_loss_uses():
    """The angle between two normals from their polar angles (spherical law of cosines) equals the angular
    loss's arccos of their dot product; θ of a normal tilted by 30° toward +y is 30°, φ is 90°."""
    torch.manual_seed(0)
    a = normal_from_square(torch.rand(1, 2, 4, 4) * 1.6 - 0.8)
    b = normal_from_square(torch.rand(1, 2, 4, 4) * 1.6 - 0.8)
    ta, pa = polar_angles(a)
    tb, pb = polar_angles(b)
    cos = torch.cos(ta) * torch.cos(tb) + torch.sin(ta) * torch.sin(tb) * torch.cos(pa - pb)
    assert torch.allclose(torch.arccos(cos.clamp(-1, 1)).mean(), angular_loss(a, b), atol=1e-4)
    tilted = torch.tensor([0.0, math.sin(math.radians(30)), math.cos(math.radians(30))]).view(1, 3, 1, 1)
    theta, phi = polar_angles(tilted)
    assert math.degrees(theta.item()) == pytest.approx(30.0, abs=1e-4)
    assert math.degrees(phi.item()) == pytest.approx(90.0, abs=1e-4)


def test_estimator_outputs_one_decoder_per_map():
    """Five decoders (normal, specular, roughness, opacity, transmittance) each end in a pixel-wise MLP; outputs
    have the input's size (odd sizes too), scalar maps lie in (0, 1) and normals are unit with z > 0."""
    torch.manual_seed(0)
    est = SVBSDFEstimator(tiny_network()).eval()
    assert set(est.decoders) == set(DECODER_CHANNELS)
    assert all(type(d.head).__name__ == "PixelMLP" for d in est.decoders.values())
    with torch.no_grad():
        out = est(estimator_input(torch.rand(2, 3, 30, 21), torch.rand(2, 3, 30, 21)))
    assert out["normal"].shape == (2, 3, 30, 21) and out["normal_square"].shape == (2, 2, 30, 21)
    for k in ("specular", "roughness", "opacity", "transmittance"):
        assert out[k].shape == (2, 1, 30, 21) and 0.0 < float(out[k].min()) and float(out[k].max()) < 1.0
    assert torch.allclose(out["normal"].norm(dim=1), torch.ones(2, 30, 21), atol=1e-4)
    assert float(out["normal_square"].abs().max()) < 1.0


def test_estimator_decoders_are_separate():
    """Each map has its own decoder: a loss on the roughness alone gives gradients to the shared encoder and the
    roughness decoder, none to the normal decoder."""
    torch.manual_seed(0)
    est = SVBSDFEstimator(tiny_network())
    est(torch.rand(1, 6, 16, 16))["roughness"].mean().backward()
    assert est.encoder.stem.weight.grad.abs().sum() > 0
    assert est.decoders["roughness"].head.net[0].weight.grad.abs().sum() > 0
    assert est.decoders["normal"].head.net[0].weight.grad is None


def test_a_backlit_model_takes_the_backlit_scan_and_a_flag():
    """A model trained with back-lit scans gets 10 channels: scan, albedo, back-lit scan and a flag that is 1
    where the back-lit scan was given (zeros and 0 where not); a front-only model refuses a back-lit scan."""
    scan, albedo, back = torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8)
    assert estimator_input(scan, albedo).shape == (2, 6, 8, 8)
    with pytest.raises(UserError, match="without back-lit"):
        estimator_input(scan, albedo, back)
    x = estimator_input(scan, albedo, back, takes_backlit=True, given=torch.tensor([True, False]))
    assert x.shape == (2, 10, 8, 8)
    assert torch.equal(x[0, 6:9], back[0]) and bool((x[0, 9] == 1).all())
    assert bool((x[1, 6:] == 0).all())
    assert bool((estimator_input(scan, albedo, takes_backlit=True)[:, 6:] == 0).all())
    assert bool((estimator_input(scan, albedo, back, takes_backlit=True)[:, 9] == 1).all())
    cfg = tiny_config(backlit_p=0.5)
    assert cfg.estimator_channels == 10 and tiny_config().estimator_channels == 6
    with pytest.raises(UserError, match="backlit_p"):
        tiny_config(backlit_p=1.5)


def test_albedo_undoes_the_diffuse_scan_encoding():
    """A diffuse scan (O · A)^(1/γ) gives back A where the layer is opaque enough, and stays in [0, 1] in holes."""
    a = torch.rand(1, 3, 4, 4) * 0.8 + 0.1
    o = torch.full((1, 1, 4, 4), 0.7)
    o[..., 0, 0] = 0.0
    delit = (a * o) ** (1 / 2.2)
    out = albedo_from_delit(delit, o, 2.2)
    assert torch.allclose(out[..., 1:, :], a[..., 1:, :], atol=1e-5)
    assert float(out.min()) >= 0.0 and float(out.max()) <= 1.0


def test_albedo_in_holes_is_the_surrounding_material_not_the_lid():
    """A white lid still showing through the delit scan in a hole must not make the hole's albedo white:
    where the opacity says nothing is there, the albedo comes from the threads around it."""
    a = torch.full((1, 3, 32, 32), 0.3)
    o = torch.ones(1, 1, 32, 32)
    o[..., 8:20, 8:20] = 0.02                     # a hole
    o[..., 6:8, 6:22] = 0.2                       # its faint rim
    delit = (a * o) ** (1 / 2.2)
    delit[..., 8:20, 8:20] = 0.9                  # the lid, left over by the delighting
    out = albedo_from_delit(delit, o, 2.2)
    assert float((out - 0.3).abs().max()) < 0.02
    assert torch.equal(out[..., 24:, :], albedo_from_delit(delit[..., 24:, :], o[..., 24:, :], 2.2))
    # a veil, thin everywhere, keeps its own albedo: the trust is relative to the scan's opaque parts
    a = torch.rand(1, 3, 32, 32) * 0.8 + 0.1
    o = torch.full((1, 1, 32, 32), 0.3)
    assert torch.allclose(albedo_from_delit((a * o) ** (1 / 2.2), o, 2.2), a, atol=1e-5)


def test_discriminator_input_stacks_scan_and_maps():
    """The conditional discriminator sees 10 channels in [-1, 1]: scan (3), normal (3) and four scalar maps."""
    maps = {"normal": normal_from_square(torch.zeros(1, 2, 4, 4)), **{k: torch.ones(1, 1, 4, 4)
            for k in ("specular", "roughness", "opacity", "transmittance")}}
    x = discriminator_input(torch.zeros(1, 3, 4, 4), maps)
    assert x.shape == (1, 10, 4, 4)
    assert torch.equal(x[:, :3], -torch.ones(1, 3, 4, 4)) and torch.equal(x[:, 6:], torch.ones(1, 4, 4, 4))
