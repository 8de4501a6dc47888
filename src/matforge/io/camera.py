"""A camera's tone curve measured from its photo of a grey scale, to linearise its flash photos with.

A phone's camera app does not save the light its sensor measured through the sRGB curve alone: it lifts the
mid-tones and rolls the highlight off (a shoulder). Decoded as sRGB, such a photo's flash highlight is flatter and
wider than the material made it, and every map reads it (``benchmarks/probe_camera_pipeline.py``: a shoulder
t(x) = 2x / (1 + x) and JPEG 90 raise the default capture's novel-light error by 40% on the SuperTuxKart suite,
JPEG 90 alone by 9%). A curve
that is the same for every photo of a camera mode can be measured once, as digitisation practice measures a
scanner's: photograph a grey scale of known reflectances (a Kodak Q-13 / Q-14 by default) in even light with the
mode of the flash photos (exposure locked or not: a fixed curve of the sensor's value reads the same whatever
the exposure), crop the photo to the steps, side by side along the width, and fit.

- **The curve.** The steps' mean values (:func:`~matforge.io.grey_scale.read_steps`), averaged over the three
  channels, against their reflectances 10^−D: one curve from encoded value to relative light, linear in log-log
  coordinates between the steps and extended beyond the end steps with the end three's slope. One curve for
  all channels: the grey scale's light is not the flash, so a white balance read from it would be the wrong one
  for the flash photos; their own white balance is kept.
- **The sharpening.** Camera apps sharpen (an unsharp mask on the encoded image), and a photo's halos read as relief
  and as texture in every map (``benchmarks/probe_camera_pipeline.py``). The amount is read off the steps' edges as
  for a scanner (:func:`~matforge.io.grey_scale.fit_sharpening`, radius 1 px) and undone before the curve.
- **The scale.** Light is known only up to the exposure, so :meth:`CameraResponse.linearise` scales the curve to
  take the file's white (1.0) to 1.0, as a colour curve does. Above the lightest unclipped step the curve is the
  extension only: the grey scale's white step should be photographed just below white.

Software that adapts its curve to each scene (HDR modes, local tone mapping) has no one curve to measure: turn it
off for the calibration and for the flash photos, or give RAW developed linearly (``--curve linear``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import torch

from matforge.errors import UserError
from matforge.io.atomic import atomic_write_bytes
from matforge.imaging import unsharpen
from matforge.io.jsonfile import read_tagged_json
from matforge.io.grey_scale import (GREY_SCALE_DENSITIES, MIN_ENCODED, MIN_STEPS, fit_sharpening, interp_extended,
                                    log_log_curve, read_steps)
from matforge.materials.maps import srgb_to_linear

#: What :func:`save_response` writes into its JSON, and :func:`load_response` asks of one.
FORMAT = "matforge-camera-response/1"
#: The file ``matforge calibrate-camera`` writes in its folder.
RESPONSE_FILE = "camera.json"
#: Below this encoded value of the lightest unclipped step the curve's top is mostly extension: a warning.
SHORT_RANGE = 0.75


@dataclass(frozen=True)
class CameraResponse:
    """A camera mode's tone curve and sharpening (module docstring).

    Attributes:
        encoded: the grey scale's unclipped steps, darkest first, as the mean encoded value over the channels, in
            (0, 1].
        reflectance: the steps' reflectances, in the same order.
        sharpen: the unsharp-mask amount (radius 1 px, in encoded values) the camera applied, which
            :meth:`decode` undoes first.
        blur_sigma: the optical blur (Gaussian σ, pixels) read with it; reported, not undone.
    """

    encoded: tuple[float, ...]
    reflectance: tuple[float, ...]
    sharpen: float = 0.0
    blur_sigma: float = 0.0

    def __post_init__(self) -> None:
        if len(self.encoded) != len(self.reflectance) or len(self.encoded) < MIN_STEPS:
            raise UserError(f"a camera response needs at least {MIN_STEPS} steps, as many encoded values as "
                            "reflectances")
        for c in (self.encoded, self.reflectance):
            if any(not math.isfinite(v) or v <= 0 or v > 1 for v in c) or any(b <= a for a, b in zip(c, c[1:])):
                raise UserError("a camera response's steps must be in (0, 1] and rising from step to step")
        if not (math.isfinite(self.sharpen) and 0 <= self.sharpen <= 5 and math.isfinite(self.blur_sigma)
                and self.blur_sigma >= 0):
            raise UserError(f"a camera response's sharpening must be in [0, 5] and its blur non-negative, got "
                            f"{self.sharpen}, {self.blur_sigma}")

    def _curve(self, dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor, float, float]:
        return log_log_curve(self.encoded, self.reflectance, dtype)

    def _log_white(self) -> float:
        """The log light the curve gives the file's white, 1.0."""
        x, y, lo, hi = self._curve()
        return float(interp_extended(torch.zeros(1, dtype=torch.float64), x, y, lo, hi))

    def linearise(self, photo: torch.Tensor) -> torch.Tensor:
        """Linear light of encoded values ``(B, 3, H, W)`` in [0, 1] through the curve alone (a photo's sharpening
        undone first: :meth:`decode`), 1.0 at the file's white; in [0, 1]."""
        if photo.dim() != 4 or photo.shape[1] != 3:
            raise UserError(f"a photo to linearise must be (B, 3, H, W), got {tuple(photo.shape)}")
        dtype = photo.dtype if photo.is_floating_point() else torch.float32
        x, y, lo, hi = self._curve(dtype)
        log_v = photo.detach().to(dtype).clamp_min(MIN_ENCODED).log()
        return (interp_extended(log_v, x, y, lo, hi) - self._log_white()).exp().clamp(0.0, 1.0)

    def decode(self, photo: torch.Tensor) -> torch.Tensor:
        """Linear light of a photo ``(B, 3, H, W)`` as the camera saved it (encoded, in [0, 1]): its unsharp mask
        undone (:func:`~matforge.imaging.unsharpen`), then :meth:`linearise`."""
        return self.linearise(unsharpen(photo, self.sharpen))

    def encode(self, linear: torch.Tensor) -> torch.Tensor:
        """The inverse of :meth:`linearise`: encoded values of linear light (1.0 at the file's white)."""
        x, y, lo, hi = self._curve()
        log_l = linear.double().clamp_min(1e-6).log() + self._log_white()
        return interp_extended(log_l, y, x, 1.0 / lo, 1.0 / hi).exp().clamp(0.0, 1.0).to(linear.dtype)

    def summary(self) -> dict[str, float]:
        """What a user reads: the curve's γ in the mid-tones (its log-log slope between the steps of reflectance 0.1
        and 0.6, or the nearest ones; sRGB's is about 2.2), at the top (the end slope it is extended with: above
        the mid-tones' γ for a shoulder) and the lightest step's encoded value (how far up it was measured)."""
        x, y, _, hi = self._curve()
        a, b = int((y - math.log(0.1)).abs().argmin()), int((y - math.log(0.6)).abs().argmin())
        return {"gamma_mid": float((y[b] - y[a]) / (x[b] - x[a])) if b != a else float("nan"), "gamma_top": hi,
                "top_encoded": self.encoded[-1], "sharpen": self.sharpen, "blur_sigma": self.blur_sigma}

    def to_dict(self) -> dict:
        return {"format": FORMAT, "encoded": list(self.encoded), "reflectance": list(self.reflectance),
                "sharpen": self.sharpen, "blur_sigma": self.blur_sigma, "summary": self.summary()}

    @classmethod
    def from_dict(cls, d: dict) -> CameraResponse:
        try:
            return cls(encoded=tuple(float(v) for v in d["encoded"]),
                       reflectance=tuple(float(v) for v in d["reflectance"]),
                       sharpen=float(d.get("sharpen", 0.0)), blur_sigma=float(d.get("blur_sigma", 0.0)))
        except (KeyError, TypeError, ValueError) as e:
            raise UserError(f"not a camera response (from `matforge calibrate-camera`): {e}") from None


def fit_response(photo: torch.Tensor, densities: tuple[float, ...] | list[float] = GREY_SCALE_DENSITIES
                 ) -> CameraResponse:
    """A :class:`CameraResponse` from a photo ``(1, 3, H, W)`` (encoded, in [0, 1]) of a grey scale of ``densities``
    in even light, cropped to its steps, side by side along the width, either end first (module docstring)."""
    steps = read_steps(photo, densities, "photo")
    encoded, reflectance = steps.ascending()
    mean = tuple(sum(c[i] for c in encoded) / 3.0 for i in range(len(reflectance)))
    curve = CameraResponse(encoded=mean, reflectance=reflectance)
    sharpen, blur = fit_sharpening(curve, steps.profile, steps.edges)
    return dataclasses.replace(curve, sharpen=sharpen, blur_sigma=blur)


def save_response(response: CameraResponse, path: str | os.PathLike) -> Path:
    """Write ``response`` as JSON to ``path`` atomically."""
    return atomic_write_bytes(path, json.dumps(response.to_dict(), indent=1).encode())


def load_response(path: str | os.PathLike) -> CameraResponse:
    """A response written by :func:`save_response` (its file or the folder holding :data:`RESPONSE_FILE`); a one-line
    error for a missing or foreign file."""
    path = Path(path)
    if path.is_dir():
        path = path / RESPONSE_FILE
    d = read_tagged_json(path, FORMAT, missing=f"camera response {path} not found: make one with `matforge "
                         "calibrate-camera GREY_SCALE_PHOTO -o camera/`",
                         foreign=f"{path} is not a camera response (JSON from `matforge calibrate-camera`)")
    return CameraResponse.from_dict(d)


def response_plot(response: CameraResponse, path: str | os.PathLike) -> Path:
    """A picture of the response: encoded value against linear light (log-log) through the steps, beside sRGB's."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    v = torch.logspace(-2.3, 0, 200, dtype=torch.float64)
    lin = response.linearise(v.view(1, 1, 1, -1).expand(1, 3, 1, -1))[0, 0, 0]
    white = math.exp(response._log_white())
    s = response.summary()
    ax.plot(lin, v, color="#1565c0", lw=1.2, label=f"measured (γ {s['gamma_mid']:.2f}, top {s['gamma_top']:.2f})")
    ax.plot([r / white for r in response.reflectance], response.encoded, "o", color="#1565c0", ms=3)
    ax.plot(srgb_to_linear(v), v, "k--", lw=0.8, label="sRGB")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("linear light (1 = the file's white)")
    ax.set_ylabel("value in the photo")
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return atomic_write_bytes(path, buf.getvalue())
