"""Loss functions and their weights."""

from __future__ import annotations

import math

import pytest
import torch

from matforge.errors import UserError
from matforge.perceptual.weights import weight_path
from matforge.methods.flatbed.config import PAPER, LossWeights
from matforge.methods.flatbed.estimator import normal_from_square
from matforge.methods.flatbed.losses import (PREDICTED_MAPS, angular_loss, estimator_loss, frequency_loss,
                                             load_style_network, lsgan_d_loss, lsgan_g_loss, style_loss)


def _maps(seed: int, size: int = 16) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    out = {"normal": normal_from_square(torch.rand(1, 2, size, size, generator=g) * 1.6 - 0.8)}
    out.update({k: torch.rand(1, 1, size, size, generator=g) for k in PREDICTED_MAPS[1:]})
    return out


def test_angular_loss_in_radians():
    """Identical normals cost 0, perpendicular ones π/2, opposite ones ≈ π; gradients stay finite at 0."""
    z = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1).repeat(1, 1, 2, 2)
    x = torch.tensor([1.0, 0.0, 0.0]).view(1, 3, 1, 1).repeat(1, 1, 2, 2)
    assert angular_loss(z, z).item() == pytest.approx(0.0, abs=3e-3)
    assert angular_loss(x, z).item() == pytest.approx(math.pi / 2, abs=1e-6)
    assert angular_loss(-z, z).item() == pytest.approx(math.pi, abs=3e-3)
    n = z.clone().requires_grad_(True)
    angular_loss(n, z).backward()
    assert bool(torch.isfinite(n.grad).all())


def test_frequency_loss_ignores_shifts_but_not_blur():
    """The FFT amplitude spectrum is shift-invariant: a circular shift costs (numerically) nothing although the
    pixels differ, while blurring the same map, which removes high frequencies, costs clearly more."""
    torch.manual_seed(0)
    x = torch.rand(1, 1, 32, 32)
    shifted = torch.roll(x, shifts=(5, 11), dims=(-2, -1))
    blurred = torch.nn.functional.avg_pool2d(x, 3, 1, 1, count_include_pad=False)
    assert (shifted - x).abs().mean() > 0.2
    assert frequency_loss(shifted, x).item() < 1e-6
    assert frequency_loss(blurred, x).item() > 0.05


def test_estimator_loss_uses_the_paper_weights():
    """The total is Σ λ_k · part_k with the supplementary's λ (3, 1, 1, 0.33, 0.5, 0.2, 0.25), and 0 for a
    perfect estimate without adversarial term."""
    w = PAPER.losses
    assert (w.angular, w.specular, w.roughness, w.transmittance, w.opacity, w.adversarial, w.style, w.frequency,
            w.consistency) == (3, 1, 1, 0.33, 0.5, 0.2, 0.2, 0.25, 0.3)
    pred, target = _maps(0), _maps(1)
    adv = torch.tensor(0.7)
    total, parts = estimator_loss(pred, target, w, adversarial=adv)
    expected = (3 * parts["angular"] + parts["specular"] + parts["roughness"] + 0.33 * parts["transmittance"]
                + 0.5 * parts["opacity"] + 0.25 * parts["frequency"] + 0.2 * adv)
    assert total.item() == pytest.approx(expected.item(), rel=1e-6)
    perfect, _ = estimator_loss(target, target, LossWeights(style=0.0))
    assert perfect.item() == pytest.approx(0.0, abs=1e-2)


def test_target_margin_keeps_a_sigmoid_from_saturating():
    """With the targets in [m, 1 − m] the L1 has its minimum at a finite logit: a prediction above 1 − m is
    pulled back down (without the margin every logit is pushed up for an opaque target, without bound), and
    the paper's preset has no margin."""
    assert PAPER.losses.target_margin == 0.0
    target = {k: torch.ones(1, 1, 4, 4) for k in PREDICTED_MAPS[1:]}
    target["normal"] = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1).repeat(1, 1, 4, 4)
    for margin, sign in ((0.0, -1.0), (0.02, 1.0)):
        logit = torch.full((1, 1, 4, 4), 6.0, requires_grad=True)  # sigmoid 0.9975, above 1 − m
        pred = {**target, "opacity": torch.sigmoid(logit)}
        _, parts = estimator_loss(pred, target, LossWeights(style=0.0, frequency=0.0, target_margin=margin))
        parts["opacity"].backward()
        assert bool((torch.sign(logit.grad) == sign).all()), margin


def test_lsgan_losses():
    """Least squares: D's loss is 0 for D(real) = 1, D(fake) = 0; G's is 0 when its fakes score 1."""
    one, zero = torch.ones(2, 1, 3, 3), torch.zeros(2, 1, 3, 3)
    assert lsgan_d_loss(one, zero).item() == 0.0 and lsgan_d_loss(zero, one).item() == 1.0
    assert lsgan_g_loss(one).item() == 0.0 and lsgan_g_loss(zero).item() == 1.0


def test_style_loss_needs_weights_or_a_zero_weight(tmp_path, monkeypatch):
    """Without the LPIPS weights the style loss raises a UserError naming the fetch command; weight 0 disables it."""
    monkeypatch.setenv("MATFORGE_CACHE", str(tmp_path))
    with pytest.raises(UserError, match="matforge weights fetch"):
        load_style_network(0.2)
    assert load_style_network(0.0) is None


@pytest.mark.skipif(not weight_path("alex").is_file(), reason="LPIPS weights not fetched")
def test_style_loss_is_lpips_alexnet_per_map():
    """With the weights, the style loss is 0 for identical maps and positive for different ones."""
    lpips = load_style_network(0.2)
    a, b = _maps(0, 32), _maps(1, 32)
    assert style_loss(a, a, lpips).item() == pytest.approx(0.0, abs=1e-6)
    assert style_loss(a, b, lpips).item() > 0.01


def test_samples_without_known_brdf_leave_specular_and_roughness_out():
    """``brdf_known`` 0 (a texture set's random specular and roughness) takes those two maps out of the L1 and
    frequency terms for that sample; the other maps, and the known samples, are scored as before; with no
    known sample the terms are zero but still reach the heads."""
    pred = {k: torch.cat([a, b]) for (k, a), b in zip(_maps(0).items(), _maps(2).values())}
    target = {k: torch.cat([a, b]) for (k, a), b in zip(_maps(1).items(), _maps(3).values())}
    for k in ("specular", "roughness"):
        target[k][1] = 1.0 - target[k][1]          # the unknown sample's "truth" is something else
    w = LossWeights(style=0.0)
    first = {k: v[:1] for k, v in pred.items()}, {k: v[:1] for k, v in target.items()}
    _, parts = estimator_loss(pred, {**target, "brdf_known": torch.tensor([1.0, 0.0])}, w)
    _, alone = estimator_loss(*first, w)
    _, full = estimator_loss(pred, target, w)
    assert parts["roughness"].item() == pytest.approx(alone["roughness"].item(), rel=1e-6)
    assert parts["opacity"].item() == pytest.approx(full["opacity"].item(), rel=1e-6)
    p = {k: v.clone().requires_grad_(True) for k, v in pred.items()}
    total, none = estimator_loss(p, {**target, "brdf_known": torch.zeros(2)}, w)
    total.backward()
    assert none["roughness"].item() == 0.0 and p["roughness"].grad is not None
