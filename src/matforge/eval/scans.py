"""Scoring flatbed scans (flatbed 2025): scan suites, real baselines and the error measures.

A method on scans is a function ``scan (1, 3, H, W) encoded -> MaterialMaps`` (thin layer). Suites
(:data:`SCAN_SUITES`) give scans of materials with known maps, made by the simulated scanners of
:mod:`matforge.methods.flatbed.scanners` (the named :data:`~matforge.methods.flatbed.scanners.SCANNERS`
in turn: lamps, glass, lids, tone curves, sharpening, noise, JPEG); none of their materials is drawn
by training:

- ``scans-procedural``: every flatbed family (procedural and thin-layer) at the held-out benchmark seeds
  (from 10^6; training uses seeds below it);
- ``scans-supertuxkart``: the real texture sets of the SuperTuxKart suite (:mod:`~.suites`), a source
  the shipped model never trained on;
- ``scans-0ad``: the terrain texture sets of the 0 A.D. suite (textures made from photographs), another source
  none of the shipped models trained on;
- ``scans-lace``: lace (holes and threads) on a white and on a black lid, for the opacity check.

Every case also holds the back-lit scan of the same sample by the same scanner (light from below, a
transparency unit), for the methods that take one (``flatbed-backlit``, ``classical-backlit``).

Baselines (:data:`BASELINES`), each what a user could do without a learned model:

- ``raw``: the scan itself as albedo (decoded with the reference γ 2.2), flat normals, constant maps
  (specular 0.04, roughness 0.5, opaque, no transmittance);
- ``classical``: a classical delighting — the scan divided by its low-frequency shading (luminance
  blurred with σ = S/32, over its mean) — and the heuristic normal from the scan's shading: under a
  lamp at elevation e and azimuth φ, I / Ī − 1 ≈ tan e · (n · d_φ) with d_φ the lamp's horizontal
  direction, so the normal tilts along d_φ by that much (the lamp given from the scanner: an oracle, in
  the baseline's favour);
- ``heuristic``: the photo method's learning-free estimate on the decoded scan, told the scanner's lamp
  (a directional light, orthographic view) — what a photo tool makes of a scan;
- ``fast``: the EGSR 2020 per-photo GAN (its ``fast`` preset) trained on the decoded scan under the
  scanner's lamp; its 2x maps (which follow the scan's layout) are area-averaged to the scan's size;
- ``constant``: the best single constant of each map *per material* (the truth's median, which
  minimises the MAE; an oracle) with flat normals and the raw scan's albedo;
- ``relief``: the raw baseline with the normals of the photo capture's learned relief prior, given the scanner's
  lamp as its light direction (an oracle, as for ``classical``) and its height times
  :data:`SCAN_RELIEF_SCALE`, and the raw albedo divided by the lamp's shading on those normals
  (:func:`~matforge.methods.flatbed.scanners.lamp_deshaded`): what shape from shading learned on flash photos
  makes of a scan;
- ``classical-backlit``: ``classical`` with the opacity read off the back-lit scan,
  O = 1 − b / b_empty (luminance, decoded with the scanner's tone curve; b_empty the scanner's empty bed,
  an oracle exposure): exact for holes and opaque material, low where light passes through the material;
- ``suite-constant``: one constant per map for the whole suite (the median over all its materials: the
  best a model that ignores the scan can do), flat normals, the raw albedo.

``raw`` and the flatbed models also run with a scanner calibration (``raw+cal``, ``flatbed-lamp+cal``, ...;
:data:`CALIBRATABLE`): each case's scanner scans a grey scale as ``matforge calibrate-scanner`` asks
(:meth:`ScanCase.calibration`), the sharpening it measures is undone on the scans, and the albedo from the scan
is linearised by its curves instead of the reference γ (:func:`calibrated_case`).

Measures (:func:`scan_errors`): albedo RMSE (linear) over the material's opaque pixels (true O > 0.5)
after one least-squares gain per image (a scanner's absolute exposure is unknowable from one scan);
the mean normal angle (degrees); MAEs of specular, roughness, opacity and transmittance; the
supplementary's render errors (sRGB RMSE of the maps rendered under fixed front lamps, BRDF, and back
lamps, BTDF, :func:`matforge.eval.flatbed.bsdf_renders`, the albedo at the same gain); and, where the
truth has holes and threads, the mean estimated opacity in the holes (O < 0.1) and on the threads
(O > 0.9).
"""

from __future__ import annotations

import math
from collections.abc import Callable
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import kornia
import torch

from matforge.errors import UserError
from matforge.eval.metrics import angular_error_deg, gain_aligned_rmse, least_squares_gain  # noqa: F401  (re-exported)
from matforge.materials.maps import MaterialMaps, height_to_normal, luminance, normalize, srgb_to_linear
from matforge.methods.flatbed.calibration import ScannerCalibration, backlit_level, calibrate, grey_scale_maps
from matforge.methods.flatbed.families import ALL_FAMILIES, generate_material
from matforge.methods.flatbed.scanners import (DIFFUSE_REFERENCE, SCANNERS, Scanner, backlit_scan, directional_scan,
                                               empty_backlit_scan, finish, lamp_deshaded, unsharpen)

SCAN_SUITES = ("scans-procedural", "scans-supertuxkart", "scans-0ad", "scans-lace")
BASELINES = ("raw", "classical", "constant", "suite-constant")
#: The methods that also take the case's turned scans (:mod:`matforge.methods.flatbed.turns`), with the quarter turns
#: each takes, whether it registers them and whether it takes the back-lit scan too: ``turns`` (their mean as albedo
#: and the photometric normals where the four readings are Lambertian, flat elsewhere; constants: the base of the
#: next), ``flatbed-turns`` (the lamp model on each of the four, combined), ``flatbed-turns180`` (the same with the
#: 180° turn only), ``flatbed-turns-registered`` (``flatbed-turns`` with the scans registered, as for scans placed by
#: hand: the simulated ones are aligned, so what it loses is the registration's own error) and
#: ``flatbed-turns-backlit`` (``flatbed-turns`` with the first placement's back-lit scan, through the model shipped
#: for back-lit scans; ``flatbed-turns-backlit-registered``: the same with the turns registered). Each is told the
#: turns, as a user can say them (``--turns``).
TURNED_METHODS = {"turns": ((1, 2, 3), False, False), "flatbed-turns": ((1, 2, 3), False, False),
                  "flatbed-turns180": ((2,), False, False), "flatbed-turns-registered": ((1, 2, 3), True, False),
                  "flatbed-turns-backlit": ((1, 2, 3), False, True),
                  "flatbed-turns-backlit-registered": ((1, 2, 3), True, True)}
#: Methods ``matforge bench`` runs on scan suites: the baselines, the photo heuristic given the scanner's lamp
#: (``heuristic``), the EGSR 2020 GAN's ``fast`` preset given the lamp (``fast``) and the flatbed estimator
#: (``flatbed``: the model given with ``--model``, else the shipped one; ``flatbed-ship``: always the shipped one;
#: ``flatbed-backlit``: the ``--model``, else the one shipped for back-lit scans, given the back-lit scan too;
#: ``flatbed-lamp``: the ``--model``, else the one shipped for a told lamp, told the scanner's lamp side),
#: the back-lit classical baseline and ``relief`` (the raw baseline with the photo capture's relief prior told
#: the lamp) and the methods that take turned scans too (:data:`TURNED_METHODS`).
SCAN_METHODS = BASELINES + ("classical-backlit", "relief", "heuristic", "fast", "flatbed", "flatbed-ship",
                            "flatbed-backlit", "flatbed-lamp", *TURNED_METHODS)
#: The methods that also run with the case scanner's calibration, named with :data:`CALIBRATED` after them
#: (``raw+cal``, ``flatbed-lamp+cal``): the sharpening it measured undone on the scans, the albedo from the scan
#: linearised by its curves (:mod:`matforge.methods.flatbed.calibration`).
CALIBRATABLE = ("raw", "flatbed", "flatbed-ship", "flatbed-backlit", "flatbed-lamp", *TURNED_METHODS)
CALIBRATED = "+cal"
#: The grey scale each case's scanner scans for its calibration, (height, width): 20 steps of about 51 px.
CALIBRATION_CHART = (96, 1024)
#: First material seed of the scan suites: the held-out benchmark's (training seeds are below it).
HELD_OUT_SEED = 10**6


@dataclass
class ScanCase:
    """One scan with its truth: ``scan`` ``(1, 3, H, W)`` encoded, ``maps`` thin-layer, the scanner, and the
    back-lit scan ``backlit`` of the same sample by the same scanner."""

    name: str
    scan: torch.Tensor
    maps: MaterialMaps
    scanner: Scanner
    licence: str
    backlit: torch.Tensor | None = None
    seed: int = 0
    #: the calibration these scans were unsharpened with, for the methods to take the albedo through
    #: (:func:`calibrated_case`); None: the scans as the scanner wrote them
    calibrated: ScannerCalibration | None = None
    _calibration: ScannerCalibration | None = field(default=None, repr=False, compare=False)
    _turned: dict = field(default_factory=dict, repr=False, compare=False)

    def turned(self, k: int) -> torch.Tensor:
        """The scan of the sample turned by ``k`` quarter turns on the glass (:func:`~.turns.turned_scan`), by the same
        scanner with its own noise; made once, then with the calibration's sharpening undone where the case has it."""
        from matforge.methods.flatbed.turns import turned_scan

        if k not in self._turned:
            self._turned[k] = turned_scan(_thin(self.maps), self.scanner, k,
                                          torch.Generator().manual_seed(self.seed + 1_299_709 * k))
        scan = self._turned[k]
        return scan if self.calibrated is None else unsharpen(scan, self.calibrated.sharpen)

    def calibration(self) -> ScannerCalibration:
        """The case's scanner calibrated from its scan of the grey scale (:data:`CALIBRATION_CHART`), saved
        losslessly as ``matforge calibrate-scanner`` asks, and from its back-lit scan of the empty bed (saved as its
        back-lit scans are), each with its own noise; made once."""
        if self._calibration is None:
            chart = grey_scale_maps(*CALIBRATION_CHART)
            target = directional_scan(chart, self.scanner.replace(jpeg_quality=0),
                                      torch.Generator().manual_seed(self.seed + 104_729))
            bed = empty_backlit_scan(self.scanner, torch.Generator().manual_seed(self.seed + 130_363))
            self._calibration = backlit_level(calibrate(target), bed)
        return self._calibration


def calibrated_case(case: ScanCase) -> ScanCase:
    """``case`` with its scans as its scanner's calibration leaves them: the sharpening it measured undone, and the
    calibration recorded for the methods' albedo (``raw+cal``, ``flatbed-lamp+cal``, ...)."""
    cal = case.calibration()
    return dataclasses.replace(case, scan=unsharpen(case.scan, cal.sharpen),
                               backlit=None if case.backlit is None else unsharpen(case.backlit, cal.sharpen),
                               calibrated=cal)


def _thin(maps: MaterialMaps) -> MaterialMaps:
    ones = torch.ones_like(maps.roughness)
    spec = maps.specular if maps.specular.shape[1] == 1 else luminance(maps.specular)
    return MaterialMaps(diffuse=maps.diffuse, specular=spec, roughness=maps.roughness, normal=maps.normal,
                        opacity=maps.opacity if maps.opacity is not None else ones,
                        transmittance=maps.transmittance if maps.transmittance is not None else 0.0 * ones,
                        extra=dict(maps.extra))


def _scan(name: str, maps: MaterialMaps, scanner: Scanner, seed: int, licence: str) -> ScanCase:
    maps = _thin(maps)
    scan = directional_scan(maps, scanner, torch.Generator().manual_seed(seed))
    # Its own generator, so that the front scans stay those of the records made before back-lit scans came in.
    backlit = backlit_scan(maps, scanner, torch.Generator().manual_seed(seed + 7_919))
    return ScanCase(f"{name} · {scanner.name}", scan, maps, scanner, licence, backlit, seed)


def scan_suite(name: str, size: int = 256, limit: int | None = None) -> list[ScanCase]:
    """The scan suite ``name`` (module docstring) at ``size`` px, its first ``limit`` cases."""
    scanners = list(SCANNERS.values())
    if name == "scans-procedural":
        licence = "generated by matforge (no third-party content)"
        cases = [_scan(f"{fam}_{i}", generate_material(fam, size, HELD_OUT_SEED + i), scanners[i % len(scanners)],
                       HELD_OUT_SEED + i, licence)
                 for i, fam in enumerate(ALL_FAMILIES * 2)]
    elif name in ("scans-supertuxkart", "scans-0ad"):
        from matforge.eval import suites

        photo_suite = suites.supertuxkart if name == "scans-supertuxkart" else suites.zero_ad
        cases = [_scan(c.name, c.maps, scanners[i % len(scanners)], HELD_OUT_SEED + i, c.licence)
                 for i, c in enumerate(photo_suite(size=size))]
    elif name == "scans-lace":
        licence = "generated by matforge (no third-party content)"
        cases = []
        for i in range(2):
            maps = generate_material("lace", size, HELD_OUT_SEED + 50 + i)
            for lid, base in (("white", "cis_office"), ("black", "ccd_document")):
                cases.append(_scan(f"lace_{i}_{lid}_lid", maps, SCANNERS[base], HELD_OUT_SEED + 50 + i, licence))
    else:
        raise UserError(f"unknown scan suite {name!r}; use one of {', '.join(SCAN_SUITES)}")
    return cases[:limit] if limit else cases


# ---------------------------------------------------------------------------------------------
# baselines
# ---------------------------------------------------------------------------------------------
def _constants(like: torch.Tensor, albedo: torch.Tensor, **values: float) -> MaterialMaps:
    ones = torch.ones_like(like[:, :1])
    flat = torch.cat([0.0 * ones, 0.0 * ones, ones], dim=1)
    return MaterialMaps(diffuse=albedo, specular=values.get("specular", 0.04) * ones,
                        roughness=values.get("roughness", 0.5) * ones, normal=flat,
                        opacity=values.get("opacity", 1.0) * ones, transmittance=values.get("transmittance", 0.0) * ones)


def raw_albedo(scan: torch.Tensor, calibration: ScannerCalibration | None = None) -> torch.Tensor:
    """The scan decoded with the reference scanner's γ: the "do nothing" albedo; with a ``calibration``, the scan
    (its sharpening undone) linearised by it."""
    if calibration is not None:
        return calibration.linearise(scan)
    return scan.clamp(0.0, 1.0) ** DIFFUSE_REFERENCE.gamma


def raw_maps(scan: torch.Tensor, calibration: ScannerCalibration | None = None) -> MaterialMaps:
    return _constants(scan, raw_albedo(scan, calibration))


def _lowpass(x: torch.Tensor, sigma: float) -> torch.Tensor:
    k = min(2 * math.ceil(3 * sigma) + 1, (min(x.shape[-2:]) - 1) | 1)
    return kornia.filters.gaussian_blur2d(x, (k, k), (sigma, sigma), border_type="reflect")


def classical_maps(scan: torch.Tensor, scanner: Scanner) -> MaterialMaps:
    """Low-frequency shading removal and the shading normal (module docstring)."""
    lin = raw_albedo(scan)
    lum = luminance(lin).clamp_min(1e-4)
    sigma = max(1.0, scan.shape[-1] / 32.0)
    shading = _lowpass(lum, sigma)
    albedo = lin / (shading / shading.mean()).clamp_min(1e-3)
    ratio = (lum / shading.clamp_min(1e-4) - 1.0).clamp(-0.9, 0.9)
    el, az = math.radians(scanner.elevation_deg), math.radians(scanner.azimuth_deg)
    tilt = ratio * math.tan(el)
    normal = normalize(torch.cat([tilt * math.cos(az), tilt * math.sin(az), torch.ones_like(tilt)], dim=1))
    maps = _constants(scan, albedo.clamp(0.0, 1.0))
    maps.normal = normal
    return maps


#: Factor on the relief prior's height for scans (``relief``): the best of 0.125–1 on the procedural scans, the
#: flatbed estimator's own source (``benchmarks/probe_scan_relief.py``); the prior's full depth, learned on flash
#: photos lit nearly head-on, overshoots under a scanner's oblique lamp.
SCAN_RELIEF_SCALE = 0.375


def relief_maps(scan: torch.Tensor, scanner: Scanner, scale: float = SCAN_RELIEF_SCALE) -> MaterialMaps:
    """The raw baseline with the normals of the photo capture's learned relief prior (:mod:`matforge.methods.relief`),
    given the scanner's lamp as the light at every pixel (an oracle, like ``classical``'s) and its height times
    ``scale``; the albedo deshaded by the lamp on those normals."""
    from matforge.methods.relief.infer import learned_height

    maps = raw_maps(scan)
    maps.normal = height_to_normal(scale * learned_height(maps.diffuse, scanner.settings()), scale=1.0)
    maps.diffuse = lamp_deshaded(maps.diffuse, maps.normal, scanner)
    return maps


def decode_scan(scan: torch.Tensor, scanner: Scanner) -> torch.Tensor:
    """A scan back to linear with the scanner's own tone curve."""
    x = scan.clamp(0.0, 1.0)
    return srgb_to_linear(x) if scanner.tone == "srgb" else x ** scanner.gamma


def classical_backlit_maps(scan: torch.Tensor, backlit: torch.Tensor, scanner: Scanner) -> MaterialMaps:
    """:func:`classical_maps` with O = 1 − b / b_empty from the back-lit scan (module docstring)."""
    maps = classical_maps(scan, scanner)
    e = scanner.settings().intensity * 2.0 ** scanner.exposure
    empty = luminance(decode_scan(finish(torch.full_like(backlit, e), scanner), scanner)).mean().clamp_min(1e-4)
    through = luminance(decode_scan(backlit, scanner)) / empty
    maps.opacity = (1.0 - through).clamp(0.0, 1.0)
    return maps


def turns_maps(case: ScanCase, ks: tuple[int, ...] = (1, 2, 3)) -> MaterialMaps:
    """The ``turns`` baseline (:data:`TURNED_METHODS`): the raw baseline of each turned scan (aligned, as simulated),
    combined by :func:`~matforge.methods.flatbed.turns.combine_turns`."""
    from matforge.methods.flatbed.infer import inverse_image
    from matforge.methods.flatbed.turns import combine_turns

    linear = [raw_albedo(case.scan, case.calibrated)]
    linear += [inverse_image(raw_albedo(case.turned(k), case.calibrated), k, False) for k in ks]
    valid = [torch.ones_like(linear[0][:, :1]) for _ in linear]
    azimuth = 90.0 if case.scanner.lamp_side == "above" else 270.0
    # the base assumes no specular: its constant maps' reflection is left in the albedo
    return combine_turns([_constants(x, x) for x in linear], linear, [0, *ks], valid, azimuth, remove_specular=False)[0]


CONSTANT_MAPS = ("specular", "roughness", "opacity", "transmittance")


def constant_maps(scan: torch.Tensor, truth: MaterialMaps | list[MaterialMaps]) -> MaterialMaps:
    """Each map's best single constant (the median of ``truth``: one material, or all of a suite), flat
    normals, the raw albedo (an oracle baseline)."""
    truths = [_thin(t) for t in (truth if isinstance(truth, list) else [truth])]
    values = {k: float(torch.cat([getattr(t, k).flatten() for t in truths]).median()) for k in CONSTANT_MAPS}
    return _constants(scan, raw_albedo(scan), **values)


# ---------------------------------------------------------------------------------------------
# measures
# ---------------------------------------------------------------------------------------------


def scan_errors(pred: MaterialMaps, truth: MaterialMaps) -> dict[str, float]:
    """The measures of the module docstring, plain floats."""
    p, t = _thin(pred), _thin(truth)
    if p.diffuse.shape[-2:] != t.diffuse.shape[-2:]:
        raise UserError(f"predicted maps are {tuple(p.diffuse.shape[-2:])}, the truth {tuple(t.diffuse.shape[-2:])}")
    opaque = t.opacity > 0.5
    out = {"albedo_rmse": gain_aligned_rmse(p.diffuse, t.diffuse, opaque),
           "normal_deg": float(angular_error_deg(p.normal, t.normal).mean())}
    for k in ("specular", "roughness", "opacity", "transmittance"):
        out[f"{k}_mae"] = float((getattr(p, k) - getattr(t, k)).abs().mean())
    # The supplementary's render errors (eval.flatbed): the maps under fixed front (BRDF) and back (BTDF) lamps,
    # the estimate's albedo at the gain the albedo measure uses.
    from matforge.eval.flatbed import bsdf_renders
    from matforge.eval.metrics import rmse

    gained = MaterialMaps(diffuse=(least_squares_gain(p.diffuse, t.diffuse, opaque) * p.diffuse).clamp(0.0, 1.0),
                          specular=p.specular, roughness=p.roughness, normal=p.normal, opacity=p.opacity,
                          transmittance=p.transmittance)
    rp, rt = bsdf_renders(gained), bsdf_renders(t)
    for kind in ("brdf", "btdf"):
        out[f"{kind}_rmse"] = float(rmse(rp[kind], rt[kind]).mean())
    holes, threads = t.opacity < 0.1, t.opacity > 0.9
    if holes.float().mean() > 0.02 and threads.float().mean() > 0.02:
        out["opacity_holes"] = float(p.opacity[holes].mean())
        out["opacity_threads"] = float(p.opacity[threads].mean())
    return out


def run_scan_methods(cases: list[ScanCase], methods: dict[str, Callable[[ScanCase], MaterialMaps]],
                     on_case: Callable[[ScanCase, dict[str, dict]], None] | None = None) -> list[dict]:
    """One record per (case, method): ``case``, ``method``, ``seconds`` and the :func:`scan_errors`."""
    import time

    records = []
    for case in cases:
        done = {}
        for name, fn in methods.items():
            start = time.perf_counter()
            maps = fn(case)
            seconds = time.perf_counter() - start
            errors = scan_errors(maps, case.maps)
            done[name] = {"maps": maps, **errors}
            records.append({"case": case.name, "method": name, "seconds": seconds, **errors})
        if on_case is not None:
            on_case(case, done)
    return records


def scan_methods(names: list[str], cases: list[ScanCase],
                 model_path=None) -> dict[str, Callable[[ScanCase], MaterialMaps]]:
    """The named methods of :data:`SCAN_METHODS` as functions of a case (``cases``: for the suite constant), and
    those of :data:`CALIBRATABLE` with the case's calibration (:data:`CALIBRATED` after the name)."""
    wrong_cal = [n for n in names if n.endswith(CALIBRATED) and n.removesuffix(CALIBRATED) not in CALIBRATABLE]
    if wrong_cal:
        raise UserError(f"{', '.join(wrong_cal)}: only {', '.join(CALIBRATABLE)} run with a scanner calibration "
                        f"({CALIBRATED})")
    unknown = [n for n in names if n.removesuffix(CALIBRATED) not in SCAN_METHODS]
    if unknown:
        raise UserError(f"{', '.join(unknown)} cannot score scans (photo methods need flash photos); on scan "
                        f"suites use {', '.join(SCAN_METHODS)}, and {', '.join(CALIBRATABLE)} with {CALIBRATED}")
    truths = [c.maps for c in cases]
    out: dict[str, Callable[[ScanCase], MaterialMaps]] = {}
    for name in names:
        if name.endswith(CALIBRATED):
            plain = scan_methods([name.removesuffix(CALIBRATED)], cases, model_path)[name.removesuffix(CALIBRATED)]
            out[name] = lambda c, f=plain: f(calibrated_case(c))
        elif name == "raw":
            out[name] = lambda c: raw_maps(c.scan, c.calibrated)
        elif name == "classical":
            out[name] = lambda c: classical_maps(c.scan, c.scanner)
        elif name == "classical-backlit":
            out[name] = lambda c: classical_backlit_maps(c.scan, c.backlit, c.scanner)
        elif name == "constant":
            out[name] = lambda c: constant_maps(c.scan, c.maps)
        elif name == "suite-constant":
            out[name] = lambda c: constant_maps(c.scan, truths)
        elif name == "relief":
            out[name] = lambda c: relief_maps(c.scan, c.scanner)
        elif name == "turns":
            out[name] = lambda c: turns_maps(c)
        elif name == "heuristic":
            from matforge.methods.registry import get

            photo_heuristic = get("heuristic", "photo").recover
            out[name] = lambda c, f=photo_heuristic: f(raw_albedo(c.scan), settings=c.scanner.settings())
        elif name == "fast":
            from matforge.methods.registry import get

            gan = get("gan", "photo").recover
            out[name] = lambda c, f=gan: _at_scan_size(f(raw_albedo(c.scan), settings=c.scanner.settings()), c.scan)
        else:
            # One load per bench, not per case: the model is the same for every scan.
            from matforge.methods.flatbed.infer import estimate
            from matforge.methods.flatbed.model_io import load_model

            backlit = name == "flatbed-backlit"
            model = load_model(None if name == "flatbed-ship" else model_path, backlit=backlit,
                               lamp=name == "flatbed-lamp" or name in TURNED_METHODS)
            if name in TURNED_METHODS:
                from matforge.methods.flatbed.turns import estimate_turned

                ks, register, with_backlit = TURNED_METHODS[name]
                backlit_model = load_model(None, backlit=True) if with_backlit else None
                out[name] = lambda c, m=model, ks=ks, r=register, bm=backlit_model: estimate_turned(
                    m, c.scan, [c.turned(k) for k in ks], lamp=c.scanner.lamp_side, calibration=c.calibrated,
                    turns=list(ks), register=r, backlit=None if bm is None else c.backlit, backlit_model=bm)[0]
            elif backlit:
                if not model.takes_backlit:
                    raise UserError("flatbed-backlit needs a model trained with back-lit scans (backlit_p > 0, the "
                                    "ship preset); pass one with --model, or leave --model out for the shipped one")
                out[name] = lambda c, m=model: estimate(m, c.scan, backlit=c.backlit, lamp=c.scanner.lamp_side,
                                                        calibration=c.calibrated)[0]
            else:
                # told the lamp's side, as the classical baselines are told the lamp (models that read both
                # sides alike ignore it)
                out[name] = lambda c, m=model: estimate(m, c.scan, lamp=c.scanner.lamp_side,
                                                        calibration=c.calibrated)[0]
    return out


def _at_scan_size(maps: MaterialMaps, scan: torch.Tensor) -> MaterialMaps:
    """Maps at an integer multiple of the scan's size, area-averaged to it (normals renormalised)."""
    from matforge.eval.bench import area_downsample_maps

    factor = maps.diffuse.shape[-1] // scan.shape[-1]
    return maps if factor == 1 else area_downsample_maps(maps, factor)


def baseline_methods() -> dict[str, Callable[[ScanCase], MaterialMaps]]:
    return {"raw": lambda c: raw_maps(c.scan), "classical": lambda c: classical_maps(c.scan, c.scanner),
            "constant": lambda c: constant_maps(c.scan, c.maps)}


def summarise(records: list[dict]) -> dict[str, dict[str, float]]:
    """Per method, the mean of each measure over the cases (NaNs skipped)."""
    out: dict[str, dict[str, float]] = {}
    for r in records:
        acc = out.setdefault(r["method"], {})
        for k, v in r.items():
            if isinstance(v, float) and not math.isnan(v) and k != "seconds":
                acc.setdefault(k, []).append(v)  # type: ignore[arg-type]
    return {m: {k: sum(v) / len(v) for k, v in acc.items()} for m, acc in out.items()}  # type: ignore[misc]


#: The measures of the report table, in order, with their headers.
TABLE = (("albedo_rmse", "albedo RMSE"), ("normal_deg", "normal °"), ("specular_mae", "specular MAE"),
         ("roughness_mae", "roughness MAE"), ("opacity_mae", "opacity MAE"), ("transmittance_mae", "transmittance MAE"),
         ("opacity_holes", "O in holes"), ("opacity_threads", "O on threads"), ("brdf_rmse", "BRDF render RMSE"),
         ("btdf_rmse", "BTDF render RMSE"))


def report_table(summary: dict[str, dict[str, float]]) -> str:
    """A markdown table: one row per method, one column per measure (suite means)."""
    cols = [(k, h) for k, h in TABLE if any(k in v for v in summary.values())]
    lines = ["| method | " + " | ".join(h for _, h in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for method, v in summary.items():
        lines.append(f"| {method} | " + " | ".join(f"{v[k]:.4f}" if k in v else "—" for k, _ in cols) + " |")
    return "\n".join(lines)


def _figure(path, case: ScanCase, done: dict[str, dict]) -> None:
    from matforge.io.figures import image_grid, write_png
    from matforge.materials.maps import linear_to_srgb

    def albedo(m: MaterialMaps) -> torch.Tensor:
        return linear_to_srgb(m.diffuse.clamp(0, 1))[0]

    rows = [[case.scan[0], albedo(case.maps), 0.5 * case.maps.normal[0] + 0.5, case.maps.roughness[0]]]
    rows += [[case.scan[0], albedo(r["maps"]), 0.5 * r["maps"].normal[0] + 0.5, r["maps"].roughness[0]]
             for r in done.values()]
    write_png(path, image_grid(rows))


def scan_bench_command(suite: str, methods: str, out_dir, size: int | None = None, limit: int | None = None,
                       force: bool = False, *, model=None, threads: int | None = None) -> Path:
    """``matforge bench`` on a scan suite: results.json (records, means, command), report.md (the table) and one
    figure per case (rows: the truth, then each method; columns: scan, albedo, normal, roughness)."""
    import sys

    from matforge.io import outdir
    from matforge.io.jsonfile import write_json
    from matforge.progress import progress_bar

    names = [m.strip() for m in methods.split(",") if m.strip()] if isinstance(methods, str) else list(methods)
    out = Path(out_dir)
    outdir.check_target(out, force)
    cases = scan_suite(suite, size or 256, limit)
    fns = scan_methods(names, cases, model)
    previous = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    stage = outdir.begin(out, force)
    try:
        (stage / "figures").mkdir(parents=True, exist_ok=True)
        with progress_bar("bench scans") as bar:
            task = bar.add_task(suite, total=len(cases))

            def on_case(case: ScanCase, done: dict[str, dict]) -> None:
                _figure(stage / "figures" / f"{case.name.replace(' · ', '__')}.png", case, done)
                bar.advance(task)

            records = run_scan_methods(cases, fns, on_case)
    finally:
        torch.set_num_threads(previous)
    summary = summarise(records)
    meta = {"command": " ".join(["matforge", "bench", *sys.argv[2:]]) if sys.argv[1:2] == ["bench"] else None,
            "suite": suite, "size": size or 256, "methods": names,
            "model": str(model) if model is not None else None,
            "cases": [{"name": c.name, "scanner": c.scanner.to_dict(), "licence": c.licence} for c in cases]}
    write_json(stage / "results.json", {**meta, "summary": summary, "records": records})
    per_case = ["| case | method | albedo RMSE | normal ° | roughness MAE | O in holes | O on threads |",
                "|---|---|---|---|---|---|---|"]
    for r in records:
        cells = [f"{r[k]:.4f}" if k in r else "—" for k in ("albedo_rmse", "normal_deg", "roughness_mae",
                                                            "opacity_holes", "opacity_threads")]
        per_case.append(f"| {r['case']} | {r['method']} | " + " | ".join(cells) + " |")
    (stage / "report.md").write_text(f"# {suite}: {len(cases)} scans\n\n## Suite means\n\n{report_table(summary)}\n\n"
                                     "## Per scan\n\n" + "\n".join(per_case) + "\n")
    return outdir.commit(stage, out)
