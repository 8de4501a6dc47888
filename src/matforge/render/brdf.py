"""Reflectance models as pure, batched, differentiable functions.

Convention
----------
All vectors are ``(B, 3, H, W)`` unit vectors in the tangent frame of the flat sample (x = image
right, y = image up, z = out of the surface); ``n`` is the shading normal, ``l`` the direction to the
light and ``v`` the direction to the camera. Roughness is perceptual, GGX alpha = r**2. Dot products
are clamped at ``EPS`` (1e-8) as in the EGSR 2020 authors' code.

Cook-Torrance: f = D·G·F / (4 (n·l)(n·v)) + diffuse; we write the specular term as F·D·V/4 with the
visibility V = G / ((n·l)(n·v)).
"""

from __future__ import annotations

import math

import torch

EPS = 1e-8


def dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Channel-wise dot product of ``(B, 3, H, W)`` tensors, shape ``(B, 1, H, W)``, clamped at EPS."""
    return (a * b).sum(dim=1, keepdim=True).clamp_min(EPS)


def ggx_distribution(n_dot_h: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """GGX / Trowbridge-Reitz D = α² / (π ((n·h)² (α² − 1) + 1)²).

    The EGSR 2020 code adds 1e-4 inside the square of the denominator; :func:`ggx_distribution_paper`
    reproduces that.
    """
    a2 = alpha * alpha
    denom = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0
    return a2 / (math.pi * denom * denom)


def ggx_distribution_paper(n_dot_h: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """The EGSR 2020 code's D = α² / (π ((n·h)² (α² − 1) + 1 + 1e-4)²)."""
    a2 = alpha * alpha
    denom = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0 + 1e-4
    return a2 / (math.pi * denom * denom)


def visibility_smith_schlick(n_dot_l: torch.Tensor, n_dot_v: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """Smith–Schlick visibility with k = α/2 (the paper's): V = 1 / ((n·l(1−k)+k)(n·v(1−k)+k))."""
    k = alpha * 0.5
    return 1.0 / ((n_dot_l * (1.0 - k) + k) * (n_dot_v * (1.0 - k) + k))


def smith_g1_ggx(n_dot_w: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """Exact Smith masking for GGX: G1 = 2 / (1 + sqrt(1 + α² tan²θ))."""
    c2 = n_dot_w * n_dot_w
    tan2 = (1.0 - c2).clamp_min(0.0) / c2
    return 2.0 / (1.0 + torch.sqrt(1.0 + alpha * alpha * tan2))


def visibility_smith_exact(n_dot_l: torch.Tensor, n_dot_v: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """Uncorrelated exact Smith GGX: V = G1(l) G1(v) / ((n·l)(n·v))."""
    return smith_g1_ggx(n_dot_l, alpha) * smith_g1_ggx(n_dot_v, alpha) / (n_dot_l * n_dot_v)


def fresnel_schlick_sg(v_dot_h: torch.Tensor, f0: torch.Tensor) -> torch.Tensor:
    """The paper's spherical-Gaussian Schlick: F = F0 + (1 − F0) 2^((−5.55473 v·h − 6.98316) v·h)."""
    return f0 + (1.0 - f0) * torch.pow(2.0, (-5.55473 * v_dot_h - 6.98316) * v_dot_h)


def fresnel_schlick(v_dot_h: torch.Tensor, f0: torch.Tensor) -> torch.Tensor:
    """Schlick's Fresnel: F = F0 + (1 − F0)(1 − v·h)^5."""
    return f0 + (1.0 - f0) * (1.0 - v_dot_h).clamp_min(0.0) ** 5


def cook_torrance(
    diffuse: torch.Tensor,
    specular: torch.Tensor,
    roughness: torch.Tensor,
    n: torch.Tensor,
    l: torch.Tensor,
    v: torch.Tensor,
    *,
    distribution: str = "paper",
    visibility: str = "smith_schlick",
    fresnel: str = "schlick_sg",
    diffuse_model: str = "lambert",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Cook-Torrance BRDF value split into its (diffuse, specular) lobes, each ``(B, 3, H, W)``.

    Args:
        diffuse: ρd, ``(B, 3, H, W)`` linear.
        specular: F0, ``(B, 1 or 3, H, W)``.
        roughness: r, ``(B, 1, H, W)``; α = r².
        n, l, v: unit vectors ``(B, 3, H, W)`` (or broadcastable).
        distribution: ``"paper"`` (GGX with the code's +1e-4) or ``"ggx"``.
        visibility: ``"smith_schlick"`` (k = α/2, paper) or ``"smith_exact"``.
        fresnel: ``"schlick_sg"`` (paper) or ``"schlick"`` ((1 − v·h)^5).
        diffuse_model: ``"lambert"`` (ρd/π, paper) or ``"energy"`` (ρd (1 − ρs)/π, Deschaintre 2018).
    """
    alpha = roughness * roughness
    h = l + v
    h = h / torch.sqrt((h * h).sum(dim=1, keepdim=True).clamp_min(1e-12))
    n_dot_h, n_dot_l, n_dot_v, v_dot_h = dot(n, h), dot(n, l), dot(n, v), dot(v, h)

    if distribution == "paper":
        d = ggx_distribution_paper(n_dot_h, alpha)
    elif distribution == "ggx":
        d = ggx_distribution(n_dot_h, alpha)
    else:
        raise ValueError(f"distribution must be 'paper' or 'ggx', got {distribution!r}")
    if visibility == "smith_schlick":
        vis = visibility_smith_schlick(n_dot_l, n_dot_v, alpha)
    elif visibility == "smith_exact":
        vis = visibility_smith_exact(n_dot_l, n_dot_v, alpha)
    else:
        raise ValueError(f"visibility must be 'smith_schlick' or 'smith_exact', got {visibility!r}")
    if fresnel == "schlick_sg":
        f = fresnel_schlick_sg(v_dot_h, specular)
    elif fresnel == "schlick":
        f = fresnel_schlick(v_dot_h, specular)
    else:
        raise ValueError(f"fresnel must be 'schlick_sg' or 'schlick', got {fresnel!r}")
    spec = f * d * vis / 4.0
    if diffuse_model == "lambert":
        diff = diffuse / math.pi
    elif diffuse_model == "energy":
        diff = diffuse * (1.0 - specular) / math.pi
    else:
        raise ValueError(f"diffuse_model must be 'lambert' or 'energy', got {diffuse_model!r}")
    return diff, spec if spec.shape[1] == 3 else spec.expand(-1, 3, -1, -1)
