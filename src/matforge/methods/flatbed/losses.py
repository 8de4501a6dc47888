"""Loss functions of the flatbed-scanner estimator (supplementary Sec. 2.2; decisions in ``flatbed.md``).

L_G = λ_∠ L_∠(N̂, N) + λ_spec |Ŝ − S|₁ + λ_rough |R̂ − R|₁ + λ_transmittance |T̂ − T|₁ + λ_opacity |Ô − O|₁
      + λ_adv L_adv + λ_style Σ_maps LPIPS_alex + λ_freq Σ_maps |‖FFT(x̂)‖ − ‖FFT(x)‖|₁

with L_∠ the mean angle between predicted and true normals (radians), LPIPS with the AlexNet backbone
(Zhang et al. 2018) and the frequency loss the L1 distance between 2-D FFT amplitude spectra. The
consistency loss λ_cons weighs the discriminator's CutMix regulariser
(:mod:`matforge.methods.flatbed.discriminator`). Also here: the least-squares GAN losses of the
delighting CycleGAN.

Maps are ``(B, C, H, W)``: unit normals (3), specular, roughness, opacity, transmittance in [0, 1].
"""

from __future__ import annotations

import torch

from matforge.errors import UserError
from matforge.methods.flatbed.config import LossWeights

#: The maps supervised with an L1 term; each has the loss weight of the same name.
L1_MAPS = ("specular", "roughness", "transmittance", "opacity")
#: Every predicted map (the style and frequency losses run on all of them).
PREDICTED_MAPS = ("normal", "specular", "roughness", "opacity", "transmittance")
#: The maps a texture set does not give (``target["brdf_known"]`` in :func:`estimator_loss`).
BRDF_MAPS = ("specular", "roughness")


def l1(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Mean absolute difference."""
    return (x - y).abs().mean()


def angular_loss(n_hat: torch.Tensor, n: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Mean angle arccos(clip(N̂·N)) in radians between unit normals ``(B, 3, H, W)``.

    The angle between two normals is the great-circle distance of their polar angles (θ, φ):
    cos Δ = cos θ̂ cos θ + sin θ̂ sin θ cos(φ̂ − φ), which equals N̂·N. It is computed from the dot
    product because atan2 has no gradient at flat normals (N_x = N_y = 0). The clip at 1 − eps keeps
    arccos's gradient finite.
    """
    cos = (n_hat * n).sum(dim=1).clamp(-1.0 + eps, 1.0 - eps)
    return torch.arccos(cos).mean()


def frequency_loss(x_hat: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """L1 between the 2-D FFT amplitudes of ``x_hat`` and ``x`` (orthonormal FFT, float32).

    The amplitude spectrum ignores phase, so a circular shift of ``x`` costs nothing: the loss
    compares the distribution of detail across frequencies, not its placement.
    """
    a = torch.fft.rfft2(x_hat.float(), norm="ortho").abs()
    b = torch.fft.rfft2(x.float(), norm="ortho").abs()
    return (a - b).abs().mean()


def as_style_image(name: str, t: torch.Tensor) -> torch.Tensor:
    """A map as a 3-channel image in [0, 1] for LPIPS: normals as (n + 1) / 2, 1-channel maps repeated."""
    if name == "normal":
        return (t + 1.0) * 0.5
    return t.expand(-1, 3, -1, -1) if t.shape[1] == 1 else t


def style_loss(pred: dict[str, torch.Tensor], target: dict[str, torch.Tensor], lpips) -> torch.Tensor:
    """Σ over the predicted maps of the batch-mean LPIPS distance (the paper's style loss)."""
    return sum(lpips(as_style_image(k, pred[k]), as_style_image(k, target[k]), normalize=True).mean()
               for k in PREDICTED_MAPS)


def load_style_network(weight: float):
    """The frozen LPIPS-AlexNet of :mod:`matforge.perceptual.features`, or None when ``weight`` is 0.

    Raises :class:`UserError` (with the fetch hint) when the weights were never fetched.
    """
    if weight <= 0:
        return None
    from matforge.perceptual.features import get_lpips
    from matforge.perceptual.weights import FETCH_HINT, weight_path, weights_dir

    if not weight_path("alex").is_file():
        raise UserError(f"the style loss (λ_style = {weight}) needs the LPIPS-AlexNet weights, not found in "
                        f"{weights_dir()}; {FETCH_HINT}, or set the style weight to 0")
    # An explicit folder makes the process-wide cache follow $MATFORGE_CACHE.
    return get_lpips("alex", cache_dir=weights_dir())


def estimator_loss(pred: dict[str, torch.Tensor], target: dict[str, torch.Tensor], weights: LossWeights,
                   adversarial: torch.Tensor | None = None, lpips=None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The estimator's total loss L_G (module docstring) and its unweighted parts.

    ``adversarial`` is the generator's U-Net GAN loss (or None); ``lpips`` the style network (or None).
    ``target["brdf_known"]`` ``(B,)``, when given, marks the samples whose specular and roughness are
    known: the others (texture sets, which have neither) leave those two maps out of the L1 and frequency
    terms.
    """
    parts = {"angular": angular_loss(pred["normal"], target["normal"])}
    total = weights.angular * parts["angular"]
    m = weights.target_margin
    known = target.get("brdf_known")
    known = None if known is None or bool((known > 0.5).all()) else known > 0.5

    def pair(name: str) -> tuple[torch.Tensor, torch.Tensor] | None:
        if known is None or name not in BRDF_MAPS:
            return pred[name], target[name]
        return (pred[name][known], target[name][known]) if bool(known.any()) else None

    for name in L1_MAPS:
        pt = pair(name)
        # with no known sample the term is a zero that keeps the head in the graph (DDP wants every gradient)
        parts[name] = (l1(pt[0], pt[1].clamp(m, 1.0 - m) if m > 0 else pt[1]) if pt is not None
                       else 0.0 * pred[name].sum())
        total = total + getattr(weights, name) * parts[name]
    if weights.frequency > 0:
        parts["frequency"] = sum(frequency_loss(*pt) for pt in map(pair, PREDICTED_MAPS) if pt is not None)
        total = total + weights.frequency * parts["frequency"]
    if lpips is not None and weights.style > 0:
        parts["style"] = style_loss(pred, target, lpips)
        total = total + weights.style * parts["style"]
    if adversarial is not None:
        parts["adv"] = adversarial
        total = total + weights.adversarial * adversarial
    return total, parts


def lsgan_d_loss(real: torch.Tensor, fake: torch.Tensor) -> torch.Tensor:
    """Least-squares discriminator loss (Mao et al. 2017, CycleGAN's): ½[(D(real) − 1)² + D(fake)²]."""
    return 0.5 * ((real.float() - 1.0).square().mean() + fake.float().square().mean())


def lsgan_g_loss(fake: torch.Tensor) -> torch.Tensor:
    """Least-squares generator loss: (D(G(x)) − 1)²."""
    return (fake.float() - 1.0).square().mean()
