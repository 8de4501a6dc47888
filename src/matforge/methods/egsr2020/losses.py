"""Losses of the per-photo GAN (Zhao et al., EGSR 2020, Sec. 3.2).

The discriminator returns logits; the sigmoid lives inside the binary cross-entropy, as in the
authors' code. Every term is a mean over its tensor (batch, logit map, channels, pixels).

    L_final = λ·L_GAN(G, D) + L_d(G)                  (8)
    L_d     = E[ |ρ̃d − ρd|₁ ]                         (10)  ρ̃d = X*, the guessed diffuse map (eq. 7)
    L_render = E[ |x − y|₁ ]                          (11)  x the candidate tile, y the render
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def discriminator_loss(real_logits: torch.Tensor, fake_logits: torch.Tensor) -> torch.Tensor:
    """BCE(D(x), 1) + BCE(D(y), 0) on logit maps of any shape (eq. 9 for the discriminator)."""
    real = F.binary_cross_entropy_with_logits(real_logits, torch.ones_like(real_logits))
    fake = F.binary_cross_entropy_with_logits(fake_logits, torch.zeros_like(fake_logits))
    return real + fake


def adversarial_loss(fake_logits: torch.Tensor) -> torch.Tensor:
    """The generator's side of eq. 9, non-saturating: BCE(D(y), 1)."""
    return F.binary_cross_entropy_with_logits(fake_logits, torch.ones_like(fake_logits))


def diffuse_loss(diffuse: torch.Tensor, guessed: torch.Tensor) -> torch.Tensor:
    """L_d (eq. 10): mean |ρd − X*| between ``(B, 3, H, W)`` diffuse maps."""
    return (diffuse - guessed).abs().mean()


def render_loss(render: torch.Tensor, photo: torch.Tensor, clip_level: float | None = None) -> torch.Tensor:
    """L_render (eq. 11): mean |x − y| between the candidate tile and the render, ``(B, 3, H, W)``.

    With ``clip_level`` (matforge's, not the paper's), a pixel whose brightest photo channel reaches it
    was clipped by the camera: it says only that the render is at least as bright, so there the term is
    max(0, x − y). Without it, a flash highlight that clipped pulls the maps to render it no brighter
    than the sensor's white.
    """
    if clip_level is None:
        return (render - photo).abs().mean()
    clipped = photo.amax(dim=1, keepdim=True) >= clip_level
    return torch.where(clipped, (photo - render).clamp_min(0.0), (render - photo).abs()).mean()


def generator_loss(variant: str, lambda_adv: float, fake_logits: torch.Tensor, *, diffuse: torch.Tensor,
                   guessed: torch.Tensor, render: torch.Tensor, photo: torch.Tensor,
                   clip_level: float | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """The generator loss of a variant: ``(total, λ·L_adv, second term or None)``.

    ``variant`` is ``"adv+diffuse"`` (eq. 8: λ·L_adv + L_d), ``"adv+render"`` (λ·L_adv + L_render)
    or ``"adv"`` (λ·L_adv alone, no second term in the graph).
    """
    adv = lambda_adv * adversarial_loss(fake_logits)
    if variant == "adv+diffuse":
        second = diffuse_loss(diffuse, guessed)
    elif variant == "adv+render":
        second = render_loss(render, photo, clip_level)
    elif variant == "adv":
        return adv, adv, None
    else:
        raise ValueError(f"unknown loss variant {variant!r}")
    return adv + second, adv, second


def guide_loss(specular: torch.Tensor, roughness: torch.Tensor, normal: torch.Tensor,
               target: torch.Tensor) -> torch.Tensor:
    """Mean L1 of specular, roughness and normal to a guide ``target`` = cat(specular, roughness, normal)
    ``(B, 5, H, W)`` (matforge's ``fast`` preset; not in the paper)."""
    return ((specular - target[:, 0:1]).abs().mean() + (roughness - target[:, 1:2]).abs().mean()
            + (normal - target[:, 2:5]).abs().mean())
