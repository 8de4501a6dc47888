"""Pretrained VGG16 and AlexNet feature extractors and the LPIPS metric (Zhang et al. 2018).

Convention
----------
Inputs are ``(B, 3, H, W)`` RGB images in **[-1, 1]** (sRGB-encoded values v mapped by 2 v - 1), as
LPIPS expects; each extractor first applies LPIPS's scaling layer, (x - shift) / scale with
shift = (-0.030, -0.088, -0.188) and scale = (0.458, 0.448, 0.450), which is ImageNet's mean / std
normalisation rewritten for [-1, 1] inputs. Each extractor returns the five ReLU outputs LPIPS taps:

- VGG16: relu1_2, relu2_2, relu3_3, relu4_3, relu5_3 (64, 128, 256, 512, 512 channels);
- AlexNet: relu1 ... relu5 (64, 192, 384, 256, 256 channels).

Layers follow torchvision's ``features`` numbering so the converted weights load by name. The weights
come from :mod:`matforge.perceptual.weights`; parameters are frozen, gradients still flow to the inputs.
"""

from __future__ import annotations

import functools
import os

import torch
import torch.nn as nn

from matforge.perceptual.weights import load_weights

#: LPIPS's input normalisation for images in [-1, 1].
LPIPS_SHIFT = (-0.030, -0.088, -0.188)
LPIPS_SCALE = (0.458, 0.448, 0.450)

#: VGG16 configuration D (Simonyan & Zisserman 2015): conv widths, "M" = 2x2 max pool.
VGG16_CFG = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512)
#: Indices in ``features`` of the ReLUs LPIPS taps.
VGG16_TAPS = (3, 8, 15, 22, 29)
ALEXNET_TAPS = (1, 4, 7, 9, 11)


def scale_input(x: torch.Tensor) -> torch.Tensor:
    """LPIPS's scaling layer for ``(B, 3, H, W)`` inputs in [-1, 1]."""
    shift = x.new_tensor(LPIPS_SHIFT).view(1, 3, 1, 1)
    scale = x.new_tensor(LPIPS_SCALE).view(1, 3, 1, 1)
    return (x - shift) / scale


class _Tapped(nn.Module):
    """A ``features`` stack returning the activations at ``taps``."""

    taps: tuple[int, ...]
    features: nn.Sequential

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        if x.dim() != 4 or x.shape[1] != 3:
            raise ValueError(f"expected images of shape (B, 3, H, W), got {tuple(x.shape)}")
        h = scale_input(x)
        out = []
        for i, layer in enumerate(self.features[: self.taps[-1] + 1]):
            h = layer(h)
            if i in self.taps:
                out.append(h)
        return out

    def _load(self, state: dict[str, torch.Tensor]) -> None:
        self.load_state_dict({k: v for k, v in state.items() if k.startswith("features.")})
        self.requires_grad_(False)
        self.eval()


class VGG16Features(_Tapped):
    """VGG16 conv layers (3x3, padding 1, ReLU; 2x2 max pools); see the module docstring."""

    def __init__(self) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 3
        for v in VGG16_CFG:
            if v == "M":
                layers.append(nn.MaxPool2d(2, 2))
            else:
                layers += [nn.Conv2d(c_in, int(v), 3, padding=1), nn.ReLU()]
                c_in = int(v)
        self.features = nn.Sequential(*layers)
        self.taps = VGG16_TAPS

    @classmethod
    def pretrained(cls, cache_dir: str | os.PathLike | None = None) -> "VGG16Features":
        """ImageNet weights; raises :class:`~matforge.errors.UserError` if they were never fetched."""
        model = cls()
        model._load(load_weights("vgg", cache_dir))
        return model


class AlexNetFeatures(_Tapped):
    """AlexNet conv layers as in torchvision (Krizhevsky 2014 "one weird trick" widths 64-192-384-256-256)."""

    def __init__(self) -> None:
        super().__init__()
        self.features = nn.Sequential(
            nn.Conv2d(3, 64, 11, stride=4, padding=2), nn.ReLU(), nn.MaxPool2d(3, 2),
            nn.Conv2d(64, 192, 5, padding=2), nn.ReLU(), nn.MaxPool2d(3, 2),
            nn.Conv2d(192, 384, 3, padding=1), nn.ReLU(),
            nn.Conv2d(384, 256, 3, padding=1), nn.ReLU(),
            nn.Conv2d(256, 256, 3, padding=1), nn.ReLU(),
        )
        self.taps = ALEXNET_TAPS

    @classmethod
    def pretrained(cls, cache_dir: str | os.PathLike | None = None) -> "AlexNetFeatures":
        """ImageNet weights; raises :class:`~matforge.errors.UserError` if they were never fetched."""
        model = cls()
        model._load(load_weights("alex", cache_dir))
        return model


_BACKBONES = {"vgg": VGG16Features, "alex": AlexNetFeatures}


def unit_normalize(f: torch.Tensor, eps: float = 1e-10) -> torch.Tensor:
    """Unit length along channels, f / (||f|| + eps), as LPIPS normalises each feature vector."""
    return f / (torch.sqrt((f * f).sum(dim=1, keepdim=True)) + eps)


class LPIPS(nn.Module):
    """Learned Perceptual Image Patch Similarity, version 0.1 (linear layers on normalised features).

    d(x, y) = sum_l mean_{h,w} || w_l ⊙ (f̂_l(x) - f̂_l(y)) ||², f̂ the unit-normalised features.

    Args:
        net: ``"alex"`` (LPIPS's default) or ``"vgg"``.
        cache_dir: where :func:`matforge.perceptual.weights.fetch_weights` stored the weights.
    """

    def __init__(self, net: str = "alex", cache_dir: str | os.PathLike | None = None) -> None:
        super().__init__()
        if net not in _BACKBONES:
            raise ValueError(f"net must be 'alex' or 'vgg', got {net!r}")
        state = load_weights(net, cache_dir)
        self.net = _BACKBONES[net]()
        self.net._load(state)
        channels = [state[f"lin.{k}.weight"].shape[1] for k in range(5)]
        self.lin = nn.ModuleList(nn.Conv2d(c, 1, 1, bias=False) for c in channels)
        for k, conv in enumerate(self.lin):
            conv.weight.data.copy_(state[f"lin.{k}.weight"])
        self.requires_grad_(False)
        self.eval()

    def forward(self, x: torch.Tensor, y: torch.Tensor, normalize: bool = False) -> torch.Tensor:
        """Distances ``(B,)`` between ``x`` and ``y`` ``(B, 3, H, W)`` in [-1, 1] ([0, 1] if ``normalize``)."""
        if x.shape != y.shape:
            raise ValueError(f"LPIPS needs images of the same shape, got {tuple(x.shape)} and {tuple(y.shape)}")
        if normalize:
            x, y = 2.0 * x - 1.0, 2.0 * y - 1.0
        total = x.new_zeros(x.shape[0])
        for lin, fx, fy in zip(self.lin, self.net(x), self.net(y)):
            d = (unit_normalize(fx) - unit_normalize(fy)) ** 2
            total = total + lin(d).mean(dim=(1, 2, 3))
        return total


@functools.lru_cache(maxsize=4)
def _cached(kind: str, net: str, cache_dir: str | None) -> nn.Module:
    if kind == "lpips":
        return LPIPS(net, cache_dir)
    return _BACKBONES[net].pretrained(cache_dir)


def get_lpips(net: str = "alex", cache_dir: str | os.PathLike | None = None) -> LPIPS:
    """A shared, frozen :class:`LPIPS` (loaded once per process)."""
    return _cached("lpips", net, None if cache_dir is None else str(cache_dir))  # type: ignore[return-value]


def get_features(net: str = "vgg", cache_dir: str | os.PathLike | None = None) -> _Tapped:
    """A shared, frozen pretrained feature extractor (loaded once per process)."""
    if net not in _BACKBONES:
        raise ValueError(f"net must be 'alex' or 'vgg', got {net!r}")
    return _cached("features", net, None if cache_dir is None else str(cache_dir))  # type: ignore[return-value]
