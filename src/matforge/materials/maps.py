"""Material maps and every convention that applies to them.

This module is the one owner of matforge's map conventions; everything else calls it.

Convention
----------
- Maps are linear float tensors of shape ``(B, C, H, W)``.
- ``diffuse``: diffuse albedo, 3 channels, linear, in [0, 1].
- ``specular``: specular albedo F0, 1 or 3 channels, linear, in [0, 1].
- ``roughness``: perceptual roughness r, 1 channel, in [0, 1]; the GGX parameter is alpha = r**2
  (the glTF / Blender / three.js meaning).
- ``height``: 1 channel, in [0, 1] (relative units).
- ``normal``: 3 channels, unit vectors in tangent space: x = image right, y = image **up**,
  z = out of the surface (the OpenGL convention). DirectX-style maps (y = image down) are converted
  at the boundary with :func:`opengl_to_directx` / :func:`directx_to_opengl`.
- ``transmittance`` (1 or 3 channels) and ``opacity`` (1 channel), both in [0, 1]: the thin-layer
  model of the flatbed-scanner paper (flatbed 2025).
- Row 0 of a tensor is the top of the image.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
from dataclasses import dataclass, field
from typing import Iterator

import torch
import torch.nn.functional as F

from matforge.errors import MapError

#: Channels each named map may have.
MAP_CHANNELS: dict[str, tuple[int, ...]] = {
    "diffuse": (3,),
    "specular": (1, 3),
    "roughness": (1,),
    "height": (1,),
    "normal": (3,),
    "transmittance": (1, 3),
    "opacity": (1,),
}

#: Scale the paper's code applies to height differences before normalising (EGSR 2020, egsr2020.md).
PAPER_HEIGHT_SCALE = 32.0

#: Exponent of the paper's gamma curve (x ** 2.2).
PAPER_GAMMA = 2.2


# ---------------------------------------------------------------------------------------------
# colour curves
# ---------------------------------------------------------------------------------------------
def srgb_to_linear(x: torch.Tensor) -> torch.Tensor:
    """Exact sRGB decoding curve (IEC 61966-2-1), elementwise, for values in [0, 1]."""
    x = x.clamp(0.0, 1.0)
    return torch.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x: torch.Tensor) -> torch.Tensor:
    """Exact sRGB encoding curve, elementwise; input clamped to [0, 1]."""
    x = x.clamp(0.0, 1.0)
    return torch.where(x <= 0.0031308, x * 12.92, 1.055 * x.clamp_min(1e-12) ** (1.0 / 2.4) - 0.055)


def gamma_to_linear(x: torch.Tensor, gamma: float = PAPER_GAMMA) -> torch.Tensor:
    """The paper's linearisation, ``x ** 2.2``."""
    return x.clamp(0.0, 1.0) ** gamma


def linear_to_gamma(x: torch.Tensor, gamma: float = PAPER_GAMMA) -> torch.Tensor:
    """The paper's encoding, ``x ** (1 / 2.2)``."""
    x = x.clamp(0.0, 1.0)
    # The floor keeps the gradient finite near 0; the where keeps black exactly 0 (1e-12 ** (1/2.2) is 3.5e-6).
    return torch.where(x > 0.0, x.clamp_min(1e-12) ** (1.0 / gamma), torch.zeros_like(x))


def decode_photo(x: torch.Tensor, curve: str = "srgb") -> torch.Tensor:
    """Linearise an encoded photo with ``curve`` = ``"srgb"`` (exact), ``"gamma2.2"`` or ``"linear"``."""
    if curve == "srgb":
        return srgb_to_linear(x)
    if curve == "gamma2.2":
        return gamma_to_linear(x)
    if curve == "linear":
        return x
    raise MapError(f"unknown colour curve {curve!r}; use srgb, gamma2.2 or linear")


def encode_photo(x: torch.Tensor, curve: str = "srgb") -> torch.Tensor:
    """Inverse of :func:`decode_photo`."""
    if curve == "srgb":
        return linear_to_srgb(x)
    if curve == "gamma2.2":
        return linear_to_gamma(x)
    if curve == "linear":
        return x.clamp(0.0, 1.0)
    raise MapError(f"unknown colour curve {curve!r}; use srgb, gamma2.2 or linear")


def smoothstep(e0: float, e1: float, x: torch.Tensor) -> torch.Tensor:
    """0 below ``e0``, 1 above ``e1`` and the cubic 3t² − 2t³ of t = (x − e0) / (e1 − e0) between: a step with no
    kink at either end (GLSL's ``smoothstep``)."""
    t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def luminance(rgb: torch.Tensor) -> torch.Tensor:
    """Rec. 709 luminance of a linear ``(B, 3, H, W)`` image, shape ``(B, 1, H, W)``."""
    w = rgb.new_tensor([0.2126, 0.7152, 0.0722]).view(1, 3, 1, 1)
    return (rgb * w).sum(dim=1, keepdim=True)


def chromaticity(rgb: torch.Tensor) -> torch.Tensor:
    """``rgb / luminance(rgb)`` per channel ``(B, 3, H, W)``: the colour without its brightness (1 for grey)."""
    return rgb / luminance(rgb).clamp_min(1e-4)


# ---------------------------------------------------------------------------------------------
# roughness
# ---------------------------------------------------------------------------------------------
def roughness_to_glossiness(r: torch.Tensor) -> torch.Tensor:
    """Glossiness / smoothness = 1 - r (Unity, Substance)."""
    return 1.0 - r


def glossiness_to_roughness(g: torch.Tensor) -> torch.Tensor:
    """Roughness r = 1 - glossiness."""
    return 1.0 - g


def roughness_to_alpha(r: torch.Tensor) -> torch.Tensor:
    """GGX alpha = r ** 2."""
    return r * r


# ---------------------------------------------------------------------------------------------
# normals
# ---------------------------------------------------------------------------------------------
def normalize(v: torch.Tensor, dim: int = 1, eps: float = 1e-12) -> torch.Tensor:
    """Unit vectors along ``dim``."""
    return v / torch.sqrt((v * v).sum(dim=dim, keepdim=True).clamp_min(eps))


def height_to_normal(height: torch.Tensor, scale: float = PAPER_HEIGHT_SCALE, mode: str = "forward") -> torch.Tensor:
    """Normal map (OpenGL, y up) from a height map ``(B, 1, H, W)``.

    ``mode="forward"`` is the paper's code: d_col = h[r, c+1] - h[r, c] and d_row = h[r+1, c] - h[r, c]
    (zero in the last column and row), n = normalize(-scale * d_col, -scale * d_row, 1) with y pointing
    *down* the image; we flip y so the result is OpenGL. ``mode="periodic"`` uses wrap-around central
    differences, (h[c+1] - h[c-1]) / 2, for tileable maps.

    The gradient ∂h/∂y with y up is -d_row, so the OpenGL normal is (-s·d_col, +s·d_row, 1) for the
    forward mode.
    """
    if height.dim() != 4 or height.shape[1] != 1:
        raise MapError(f"height must have shape (B, 1, H, W), got {tuple(height.shape)}")
    if mode == "forward":
        d_col = F.pad(height[..., :, 1:] - height[..., :, :-1], (0, 1, 0, 0))
        d_row = F.pad(height[..., 1:, :] - height[..., :-1, :], (0, 0, 0, 1))
    elif mode == "periodic":
        d_col = 0.5 * (torch.roll(height, -1, dims=-1) - torch.roll(height, 1, dims=-1))
        d_row = 0.5 * (torch.roll(height, -1, dims=-2) - torch.roll(height, 1, dims=-2))
    else:
        raise MapError(f"unknown height-to-normal mode {mode!r}; use forward or periodic")
    n = torch.cat([-scale * d_col, scale * d_row, torch.ones_like(height)], dim=1)
    return normalize(n)


def encode_normal(n: torch.Tensor) -> torch.Tensor:
    """Unit normals to colour values, (n + 1) / 2."""
    return (n + 1.0) * 0.5


def decode_normal(rgb: torch.Tensor) -> torch.Tensor:
    """Colour values (n + 1) / 2 to unit normals."""
    return normalize(rgb * 2.0 - 1.0)


def opengl_to_directx(n: torch.Tensor) -> torch.Tensor:
    """Flip the green (y) channel: OpenGL (+y up) to DirectX (+y down). Its own inverse."""
    return n * n.new_tensor([1.0, -1.0, 1.0]).view(1, 3, 1, 1)


directx_to_opengl = opengl_to_directx


#: Tangent-space normal map conventions: +Y up the image (OpenGL: glTF, Blender, Unity, Godot) or down
#: (DirectX: Unreal, Substance).
NORMAL_CONVENTIONS = ("opengl", "directx")


def convert_normal_convention(n: torch.Tensor, source: str, target: str) -> torch.Tensor:
    """Convert normals between ``"opengl"`` and ``"directx"``."""
    for c in (source, target):
        if c not in NORMAL_CONVENTIONS:
            raise MapError(f"unknown normal convention {c!r}; use opengl or directx")
    return n if source == target else opengl_to_directx(n)


# ---------------------------------------------------------------------------------------------
# the container
# ---------------------------------------------------------------------------------------------
#: Whether :class:`MaterialMaps` checks its values (finite, in range, unit normals) on construction. Those
#: checks read the tensors back (a device synchronisation each), so hot loops switch them off with
#: :func:`unchecked_maps`; the structural checks (shapes, channels, dtypes) always run.
_CHECK_VALUES: contextvars.ContextVar[bool] = contextvars.ContextVar("matforge_check_map_values", default=True)


def infer_normal_convention(normal: torch.Tensor, min_z: float = 0.2) -> str:
    """``"opengl"`` or ``"directx"``: the reading of the green channel of ``normal`` ``(1, 3, H, W)``
    (unit vectors, read as OpenGL) under which the map is the normal field of a height map.

    A height field h has slopes p = ∂h/∂x = -n_x/n_z and q = ∂h/∂y = -n_y/n_z (y up) with zero curl,
    ∂p/∂y − ∂q/∂x = 0. Reading the green channel the wrong way flips q and leaves a curl as large as
    the slopes themselves. We pick the reading with the smaller relative curl energy (periodic central
    differences; n_z clamped at ``min_z`` so grazing normals do not dominate).
    """
    n = normal[0].double()
    nz = n[2].clamp_min(min_z)
    p = -n[0] / nz
    scores = {}
    for conv, sign in (("opengl", 1.0), ("directx", -1.0)):
        q = -sign * n[1] / nz
        dp_dy = -(torch.roll(p, -1, 0) - torch.roll(p, 1, 0)) / 2  # rows go down, y goes up
        dq_dx = (torch.roll(q, -1, 1) - torch.roll(q, 1, 1)) / 2
        scores[conv] = float(((dp_dy - dq_dx) ** 2).mean() / ((dp_dy ** 2 + dq_dx ** 2).mean() + 1e-30))
    return min(scores, key=scores.get)


@contextlib.contextmanager
def unchecked_maps() -> Iterator[None]:
    """Inside this block, :class:`MaterialMaps` skips its value checks (for training loops)."""
    token = _CHECK_VALUES.set(False)
    try:
        yield
    finally:
        _CHECK_VALUES.reset(token)


@dataclass
class MaterialMaps:
    """A set of named material maps, validated on construction (see the module docstring).

    ``normal`` may be omitted when ``height`` is given; it is then derived with
    :func:`height_to_normal` (the paper's forward differences and x32 scale).
    """

    diffuse: torch.Tensor
    specular: torch.Tensor
    roughness: torch.Tensor
    normal: torch.Tensor | None = None
    height: torch.Tensor | None = None
    transmittance: torch.Tensor | None = None
    opacity: torch.Tensor | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.normal is None:
            if self.height is None:
                raise MapError("material maps need a normal or a height map")
            self.normal = height_to_normal(self.height)
        shape = None
        for name, t in self.items():
            if not isinstance(t, torch.Tensor):
                raise MapError(f"map {name!r} must be a torch tensor, got {type(t).__name__}")
            if t.dim() != 4:
                raise MapError(f"map {name!r} must have shape (B, C, H, W), got {tuple(t.shape)}")
            if t.shape[1] not in MAP_CHANNELS[name]:
                raise MapError(f"map {name!r} must have {MAP_CHANNELS[name]} channels, got {t.shape[1]}")
            if not t.is_floating_point():
                raise MapError(f"map {name!r} must be floating point, got {t.dtype}")
            b, _, h, w = t.shape
            if shape is None:
                shape = (b, h, w)
            elif (b, h, w) != shape:
                raise MapError(f"map {name!r} has batch/size {(b, h, w)}, the others {shape}")
            if not _CHECK_VALUES.get():
                continue
            if not bool(torch.isfinite(t).all()):
                raise MapError(f"map {name!r} has NaN or infinite values")
            if name != "normal":
                lo, hi = float(t.min()), float(t.max())
                if lo < -1e-4 or hi > 1 + 1e-4:
                    raise MapError(f"map {name!r} must lie in [0, 1], got [{lo:.4g}, {hi:.4g}]")
        if not _CHECK_VALUES.get():
            return
        n_len = self.normal.norm(dim=1)
        if float((n_len - 1).abs().max()) > 1e-3:
            raise MapError("normal map must hold unit vectors; decode colour values with decode_normal")
        if float(self.normal[:, 2].min()) < -1e-6:
            raise MapError("normal map has vectors pointing into the surface (z < 0)")

    def names(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self) if f.name != "extra" and getattr(self, f.name) is not None]

    def items(self) -> Iterator[tuple[str, torch.Tensor]]:
        for name in self.names():
            yield name, getattr(self, name)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(B, H, W)."""
        b, _, h, w = self.diffuse.shape
        return b, h, w

    def map(self, fn) -> "MaterialMaps":
        """Apply ``fn`` to every map (e.g. a crop or a device move); the normal is renormalised."""
        kw = {name: fn(t) for name, t in self.items()}
        kw["normal"] = normalize(kw["normal"])
        return MaterialMaps(**kw, extra=dict(self.extra))

    def to(self, *args, **kwargs) -> "MaterialMaps":
        return self.map(lambda t: t.to(*args, **kwargs))

    def crop(self, top: int, left: int, height: int, width: int) -> "MaterialMaps":
        return self.map(lambda t: t[..., top : top + height, left : left + width])

    def specular_rgb(self) -> torch.Tensor:
        return self.specular.expand(-1, 3, -1, -1) if self.specular.shape[1] == 1 else self.specular

    @classmethod
    def from_generator_outputs(cls, height_rough: torch.Tensor, diffuse_spec: torch.Tensor,
                               height_scale: float = PAPER_HEIGHT_SCALE) -> "MaterialMaps":
        """Maps from the EGSR 2020 decoders' tanh outputs: (height, roughness) and (diffuse RGB, specular).

        Values go from [-1, 1] to [0, 1] by (x + 1) / 2 and the normal comes from the height.
        """
        hr = (height_rough + 1.0) * 0.5
        ds = (diffuse_spec + 1.0) * 0.5
        height = hr[:, 0:1]
        return cls(diffuse=ds[:, 0:3], specular=ds[:, 3:4], roughness=hr[:, 1:2], height=height,
                   normal=height_to_normal(height, height_scale))
