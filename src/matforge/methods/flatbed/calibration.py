"""Calibrating a scanner from a scanned grey scale: its tone curve, white balance and sharpening.

A scanner's file is not the light it measured. Its software applies a tone curve, leaves a white-balance
cast and sharpens (``scanners.py``, "Processing"); on the scan suites those three are a larger part of the raw
scan's albedo error than the shading (``benchmarks/probe_scan_albedo_budget.py``), and none can be read off a
scan of an unknown material: a warmer scan of a grey cloth looks like a scan of a beige one. Digitisation
practice (FADGI, ISO 19264-1) measures them instead, once per scanner setting, on a scanned target of known
reflectances. This module does it with the commonest such target, a grey scale of steps of known optical
density (the Kodak Q-13 / Q-14 layout by default: :data:`GREY_SCALE_DENSITIES`):

- **Tone curve and white balance.** The mean of each step's central half, per channel, against the step's
  reflectance 10^−D gives each channel's curve from encoded value to reflectance at the steps; between them it
  is interpolated linearly in log-log coordinates (a power law, exact for a γ curve, between each pair of
  steps) and extended beyond the end steps with the slope of the end three (the grey-scale reading is
  :mod:`matforge.io.grey_scale`, shared with the camera's calibration). The grey steps are neutral, so a
  channel's curve undoes its cast too, and the reflectance comes out absolute (the target's, not up to a gain).
- **Sharpening.** Along the steps' row-averaged profile, the scanner's unsharp mask (radius 1 px, as
  ``matforge scan --unsharpen`` undoes it) adds a · (q − G₁ q) to the encoded profile q of the blurred steps.
  For each optical blur σ on a grid, q is the fitted curve applied to the steps blurred by σ, and the amount a
  that best explains the profile's detail is a least-squares ratio; the pair with the smallest residual is
  kept (``io.grey_scale.fit_sharpening``, shared with the camera's calibration). The blur is reported, not undone
  (deblurring amplifies the noise), and the steps' edges are located in the scan itself, so that a hand-cropped
  strip need not be cut exactly at its first step.

:func:`calibrate` fits a :class:`ScannerCalibration` from the strip's scan (cropped to its steps, steps side by
side along the image's width, either end first); :meth:`ScannerCalibration.linearise` maps a scan of the same
scanner with the same settings to reflectance, after :func:`~.scanners.unsharpen` with the calibration's
amount. Software that adapts its curve to each scan (auto levels, auto exposure) makes any calibration
meaningless: switch it off, as for any colour-managed scanning. :func:`grey_scale_maps` is the target as
material maps, for the simulated scanners of ``scanners.py`` to scan.

- **The back light.** Given a back-lit scan of the empty bed (:func:`backlit_level`), the calibration also holds the
  back light's level, and a back-lit scan of a sample then bounds its opacity from below
  (:meth:`ScannerCalibration.opacity_floor`): where almost no light comes through, the sample is opaque whatever a
  model reads.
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
from matforge.io.jsonfile import read_tagged_json
from matforge.io.grey_scale import (GREY_SCALE_DENSITIES, MIN_ENCODED, MIN_STEPS, box_steps, fit_sharpening,
                                    interp_extended, log_log_curve, read_steps, step_edges, step_reflectances)
from matforge.materials.maps import MaterialMaps, luminance
from matforge.methods.flatbed.scanners import DIFFUSE_REFERENCE, unsharpen

#: The least luminance (through the curves) a back-lit scan of the empty bed may read: below it the back light is
#: off, or the scan is of something on the glass.
MIN_BACKLIT_WHITE = 0.1
def grey_scale_maps(height: int, width: int, densities: tuple[float, ...] = GREY_SCALE_DENSITIES) -> MaterialMaps:
    """The grey scale as flat, opaque, matte thin-layer maps ``(1, ·, height, width)``: the steps side by side,
    lightest on the left, each pixel the area-weighted reflectance of the steps it covers."""
    rho = step_reflectances(densities)
    row = box_steps(rho, step_edges(width, len(rho)), width).float()
    diffuse = row.view(1, 1, 1, width).expand(1, 3, height, width).contiguous()
    ones = torch.ones(1, 1, height, width)
    normal = torch.cat([torch.zeros(1, 2, height, width), ones], dim=1)
    return MaterialMaps(diffuse=diffuse, specular=0.0 * ones, roughness=ones.clone(), normal=normal,
                        opacity=ones.clone(), transmittance=0.0 * ones)


@dataclass(frozen=True)
class ScannerCalibration:
    """One scanner setting's tone curves (per channel, encoded value → reflectance at the grey scale's unclipped
    steps), its unsharp-mask amount and its optical blur (module docstring).

    Attributes:
        encoded: per channel, the steps' mean encoded values, ascending, ``[[r...], [g...], [b...]]``.
        reflectance: the steps' reflectances in the same (ascending) order.
        sharpen: the unsharp-mask amount (radius 1 px) the scanner's software applied.
        blur_sigma: the optical blur (Gaussian σ, pixels) before the tone curve; reported, not undone.
        backlit_white: the luminance a back-lit scan of the empty bed reads through these curves
            (:func:`backlit_level`); None: not measured. With it, a back-lit scan bounds the opacity from below
            (:meth:`opacity_floor`).
    """

    encoded: tuple[tuple[float, ...], ...]
    reflectance: tuple[float, ...]
    sharpen: float = 0.0
    blur_sigma: float = 0.0
    backlit_white: float | None = None

    def __post_init__(self) -> None:
        k = len(self.reflectance)
        if len(self.encoded) != 3 or any(len(c) != k for c in self.encoded) or k < MIN_STEPS:
            raise UserError(f"a scanner calibration needs 3 curves of at least {MIN_STEPS} steps each, as many as "
                            "its reflectances")
        for c in (*self.encoded, self.reflectance):
            if any(not math.isfinite(v) or v <= 0 for v in c) or any(b <= a for a, b in zip(c, c[1:])):
                raise UserError("a scanner calibration's curves must be positive and rising from step to step")
        if not (math.isfinite(self.sharpen) and 0 <= self.sharpen <= 5 and math.isfinite(self.blur_sigma)
                and self.blur_sigma >= 0):
            raise UserError(f"a scanner calibration's sharpening must be in [0, 5] and its blur non-negative, got "
                            f"{self.sharpen}, {self.blur_sigma}")
        if self.backlit_white is not None and not (math.isfinite(self.backlit_white)
                                                   and self.backlit_white > MIN_BACKLIT_WHITE):
            raise UserError(f"the empty bed's back-lit reading must be above {MIN_BACKLIT_WHITE} of white, got "
                            f"{self.backlit_white}: scan the empty bed with the transparency unit on and nothing on "
                            "the glass")

    def _log_curves(self, dtype: torch.dtype = torch.float64) -> list[tuple[torch.Tensor, torch.Tensor, float, float]]:
        """Per channel: log encoded values, log reflectances and the end slopes below and above them."""
        return [log_log_curve(c, self.reflectance, dtype) for c in self.encoded]

    def linearise(self, scan: torch.Tensor) -> torch.Tensor:
        """Reflectance of a scan ``(B, 3, H, W)`` (encoded, its sharpening already undone), clamped to [0, 1]."""
        if scan.dim() != 4 or scan.shape[1] != 3:
            raise UserError(f"a scan to linearise must be (B, 3, H, W), got {tuple(scan.shape)}")
        # in the scan's own precision: a large scan in float64 would take twice the memory for nothing
        dtype = scan.dtype if scan.is_floating_point() else torch.float32
        log_v = scan.detach().to(dtype).clamp_min(MIN_ENCODED).log()
        curves = enumerate(self._log_curves(dtype))
        out = [interp_extended(log_v[:, i], x, y, lo, hi).exp() for i, (x, y, lo, hi) in curves]
        return torch.stack(out, dim=1).clamp(0.0, 1.0).to(scan.dtype)

    def opacity_floor(self, backlit: torch.Tensor) -> torch.Tensor | None:
        """The least opacity a back-lit scan ``(B, 3, H, W)`` (encoded, its sharpening undone) allows, ``(B, 1, H, W)``;
        None without :attr:`backlit_white`. A thin layer of opacity O and transmittance T passes 1 − O + O T of the
        back light, so O ≥ 1 − b / b_empty whatever T is."""
        if self.backlit_white is None:
            return None
        through = luminance(self.linearise(backlit)) / self.backlit_white
        return (1.0 - through).clamp(0.0, 1.0)

    def encode(self, reflectance: torch.Tensor) -> torch.Tensor:
        """The calibrated curves' inverse: the encoded values of reflectances ``(B, 3, ...)`` (before sharpening)."""
        log_r = reflectance.double().clamp_min(1e-6).log()
        out = []
        for i, (x, y, lo, hi) in enumerate(self._log_curves()):
            out.append(interp_extended(log_r[:, i], y, x, 1.0 / lo, 1.0 / hi).exp())
        return torch.stack(out, dim=1).clamp(0.0, 1.0).to(reflectance.dtype)

    def summary(self) -> dict[str, float]:
        """What a user reads: each channel's γ (the curve's log-log slope between the steps of reflectance 0.1 and
        0.6, or the nearest ones), the channels' white balance at mid grey (their reflectance at the green
        channel's encoded value of 18% grey, over 0.18), the sharpening amount and the blur."""
        out: dict[str, float] = {}
        for name, (x, y, _, _) in zip("rgb", self._log_curves()):
            a, b = int((y - math.log(0.1)).abs().argmin()), int((y - math.log(0.6)).abs().argmin())
            out[f"gamma_{name}"] = float((y[b] - y[a]) / (x[b] - x[a])) if b != a else float("nan")
        grey = self.encode(torch.full((1, 3, 1, 1), 0.18, dtype=torch.float64))[0, 1, 0, 0]
        lin = self.linearise(grey.view(1, 1, 1, 1).expand(1, 3, 1, 1)).view(3)
        for name, v in zip("rgb", lin):
            out[f"white_balance_{name}"] = float(v / 0.18)
        out["sharpen"], out["blur_sigma"] = self.sharpen, self.blur_sigma
        return out

    def to_dict(self) -> dict:
        return {"format": "matforge-scanner-calibration/1", "encoded": [list(c) for c in self.encoded],
                "reflectance": list(self.reflectance), "sharpen": self.sharpen, "blur_sigma": self.blur_sigma,
                "backlit_white": self.backlit_white, "summary": self.summary()}

    @classmethod
    def from_dict(cls, d: dict) -> "ScannerCalibration":
        try:
            return cls(encoded=tuple(tuple(float(v) for v in c) for c in d["encoded"]),
                       reflectance=tuple(float(v) for v in d["reflectance"]), sharpen=float(d.get("sharpen", 0.0)),
                       blur_sigma=float(d.get("blur_sigma", 0.0)),
                       backlit_white=None if d.get("backlit_white") is None else float(d["backlit_white"]))
        except (KeyError, TypeError, ValueError) as e:
            raise UserError(f"not a scanner calibration (from `matforge calibrate-scanner`): {e}") from None


def save_calibration(calibration: ScannerCalibration, path: str | os.PathLike) -> Path:
    """Write ``calibration`` as JSON to ``path`` atomically (a temporary file moved into place)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(json.dumps(calibration.to_dict(), indent=1))
    os.replace(tmp, path)
    return path


def load_calibration(path: str | os.PathLike) -> ScannerCalibration:
    """A calibration written by :func:`save_calibration`; a one-line error for a missing or foreign file."""
    d = read_tagged_json(path, "matforge-scanner-calibration/1",
                         missing=f"scanner calibration {path} not found: make one with `matforge calibrate-scanner "
                         "GREY_SCALE_SCAN -o scanner.json`",
                         foreign=f"{path} is not a scanner calibration (JSON from `matforge calibrate-scanner`)")
    return ScannerCalibration.from_dict(d)


def calibrate(scan: torch.Tensor, densities: tuple[float, ...] | list[float] = GREY_SCALE_DENSITIES
              ) -> ScannerCalibration:
    """A :class:`ScannerCalibration` from a scan ``(1, 3, H, W)`` (encoded, in [0, 1]) of a grey scale of
    ``densities`` (in any order), cropped to its steps, the steps side by side along the width, either end first
    (module docstring). One-line errors for a scan whose steps do not darken one after another."""
    steps = read_steps(scan, densities, "scan")
    encoded, reflectance = steps.ascending()
    calibration = ScannerCalibration(encoded=encoded, reflectance=reflectance)
    profile, edges = steps.profile, steps.edges
    sharpen, blur = fit_sharpening(calibration, profile, edges)
    return ScannerCalibration(calibration.encoded, calibration.reflectance, sharpen=sharpen, blur_sigma=blur)


def backlit_level(calibration: ScannerCalibration, empty: torch.Tensor) -> ScannerCalibration:
    """``calibration`` with :attr:`~ScannerCalibration.backlit_white` read from a back-lit scan of the empty bed
    ``(1, 3, H, W)`` (encoded, by the same scanner and settings): the median luminance through its curves, after its
    sharpening is undone. A one-line error for a reading too dark to be an empty bed."""
    lum = luminance(calibration.linearise(unsharpen(empty.detach().float(), calibration.sharpen)))
    level = float(lum.median())
    if not level > MIN_BACKLIT_WHITE:
        raise UserError(f"the empty bed's back-lit scan reads {level:.3f} of white: scan the bed with the transparency "
                        "unit on and nothing on the glass, with the settings of your back-lit scans")
    return dataclasses.replace(calibration, backlit_white=level)


def curves_plot(calibration: ScannerCalibration, path: str | os.PathLike) -> Path:
    """A picture of the calibration: each channel's curve through its steps (encoded value against reflectance,
    log-log) beside the reference γ of ``scanners.DIFFUSE_REFERENCE``, with the sharpening and blur in the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4), dpi=100)
    r = torch.logspace(-2.2, 0, 200, dtype=torch.float64)
    curve = calibration.encode(r.view(1, 1, -1).expand(1, 3, -1))[0]
    for i, (name, colour) in enumerate(zip("RGB", ("#c62828", "#2e7d32", "#1565c0"))):
        gamma = calibration.summary()["gamma_" + name.lower()]
        ax.plot(r, curve[i], color=colour, lw=1.2, label=f"{name} (γ {gamma:.2f})")
        ax.plot(calibration.reflectance, calibration.encoded[i], "o", color=colour, ms=3)
    ax.plot(r, r ** (1.0 / DIFFUSE_REFERENCE.gamma), "k--", lw=0.8, label=f"reference γ {DIFFUSE_REFERENCE.gamma:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("reflectance of the step")
    ax.set_ylabel("value in the scan")
    ax.set_title(f"sharpening {calibration.sharpen:.2f} (radius 1 px), blur σ {calibration.blur_sigma:.2f} px",
                 fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
    return path
