"""Turned scans: the same sample scanned again after turning it on the glass (``matforge scan --turned``).

A flatbed's lamp lights every scan from the same side, so one scan shows a relief's slope along the lamp's axis
only, and mixed with the albedo. Turning the sample by a quarter turn between scans moves the lamp around it:
four scans (the sample turned 0°, 90°, 180°, 270°) are four lamps at the same elevation, 90° apart in azimuth,
which is classical photometric stereo (Woodham 1980) with the scanner's own lamp, and how material scanners
are used in practice (Substance Designer's "Multi-Angle to Normal" and "Multi-Angle to Albedo" take such scans).
Two scans (0° and 180°) are two opposite lamps.

Conventions: images ``(B, C, H, W)``; a *quarter turn* k is k × 90° counter-clockwise in the image
(:func:`~.infer.transform_image`); normals OpenGL (x right, y up). A turned scan is the file the scanner
writes with the sample turned: its own lamp lights it from the same side of the file, so in the first scan's
frame (the *reference*) the lamp of a scan turned by k stands at azimuth φ − 90° k, φ the lamp's azimuth in
the first scan.

What the turns give (:func:`combine_turns`):

- **Albedo.** Under lamps of azimuths φ and φ + 180° a Lambertian pixel reads ρ (n_z l_z ± n_h l_h), n_h the
  normal's component along the lamps' axis: the mean of opposite scans cancels the first-order shading, which is
  most of what is left in a scan's albedo once the scanner is calibrated. The albedo is the turns' mean reading
  (with a calibration less the specular reflection the maps' specular and roughness give under the turns' lamps,
  :func:`~.scanners.specular_reading`) over the estimated opacity (:func:`~.estimator.albedo_over_opacity`), not
  deshaded by an estimated relief: what the turns cancel needs no relief, and an estimated one would bring its own
  errors back.
- **The other maps.** Each turned scan goes through the model as a scan of its own (its lamp on the side the model
  is told); its maps are turned back and averaged.
- **Normals.** With the four turns, the least-squares Lambertian normal of the four readings
  (:func:`photometric_normals`): I_k = ρ (n · l_k) / l_z in the scanner's linear units (a flat white layer
  reads 1), at the told elevation (:data:`~.scanners.TOLD_LAMP_ELEVATION_DEG`). Specular light breaks the
  Lambertian model (on procedural glossy leather under a 55° lamp, as much as the diffuse), and so do holes over a
  lid (the lid's light through a hole moves with the lamp). Both show in the one reading four Lambertian lamps leave over: opposite
  pairs sum to the same 2 ρ n_z, so c = |I₀ + I₂ − I₁ − I₃| / Ī is 0 for a Lambertian pixel
  (:func:`lambertian_consistency`). The normal is the photometric one weighted by exp(−(c / σ)²), σ =
  :data:`CONSISTENCY_SIGMA`, by the estimated opacity and by the sample's Lambertian share (the mean of that weight
  over the opaque pixels), and the models' mean normal elsewhere: specular light that adds alike to opposite lamps
  passes the check unseen, and it is the more likely the more of the sample fails it (a glossy leather passes on a
  third of its pixels, and there its photometric normals were still worse than one scan's; session 27). With two
  opposite turns the normals are the models' mean: their slope along the lamps' axis, tan e · (I₀ − I₂) / (I₀ + I₂),
  has no reading left over to check it against, and taken unchecked it made procedural materials and lace worse
  than one scan (``benchmarks/results/notes/flatbed.md``, session 26).
- **With a back-lit scan** of the first placement (flatbed 2025's second scan, lit through the sample from the
  lid): the first scan goes through a model that takes it (the one shipped for back-lit scans) with its back-lit
  scan, the turned ones through the model for a told lamp. A front-lit scan over a white lid cannot tell a hole
  from white material (the model reads opacity about 1 in lace's holes), and there the lid seen through a hole
  breaks the photometric normals while the opacity still trusts them; so the opacity and the transmittance are
  the back-lit estimate's alone, and the other maps the mean of the four estimates as before
  (``benchmarks/results/notes/flatbed.md``, session 27).

Registration: a turned scan is turned back by the quarter turn that matches the first scan best
(:func:`turn_responses`, :func:`assign_turns`: phase correlation of their high-passed log luminance, OpenCV's
``phaseCorrelate``), then aligned to it by a rotation and a translation (:func:`register_turn`: OpenCV's
``findTransformECC``, Evangelidis and Psarakis 2008), since a sample put back by hand is never exactly a quarter
turn off; both on one model's albedos (the model for a told lamp's, the first scan's too when the back-lit model
gives its maps), and resampled bicubic. With four turns the half turn is registered through a quarter turn where
that matches it better (:func:`_half_turn_through_a_quarter`: lamps half a turn apart light a relief from opposite
sides). Under its own lamp a relief that follows the pattern moves each scan's pattern toward that lamp (dark low
mortar, leather's creases), by the same δ in every turn; with four turns :func:`fit_lamp_shift` takes out the δ that
leaves the aligned readings most Lambertian (on the sample's pixels, by the back-lit opacity, where there is one).
Where a turned scan does not cover the first one, the others' maps are used.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps, luminance, normalize, smoothstep
from matforge.methods.flatbed.augment import rotate_normals
from matforge.methods.flatbed.estimator import albedo_over_opacity
from matforge.methods.flatbed.infer import inverse_image, inverse_normals, transform_image, transform_normals
from matforge.methods.flatbed.scanners import TOLD_LAMP_ELEVATION_DEG, Scanner, directional_scan, specular_reading

#: σ of the Lambertian consistency c in the normals' weight exp(−(c / σ)²). Set a priori from the scanners'
#: noise, not fitted: c sums four readings whose relative noise is about 0.01-0.03 each after 8-bit
#: quantisation and JPEG, so a Lambertian pixel's c stays below about 0.05 and 0.1 keeps most of them.
CONSISTENCY_SIGMA = 0.1
#: The sets of quarter turns :func:`combine_turns` takes (besides the first scan's 0).
TURN_SETS = ((0, 2), (0, 1, 2, 3))
#: The largest side of the window :func:`fit_lamp_shift` judges the readings on (pixels).
FIT_WINDOW = 1024
#: Below this phase-correlation peak a turned scan is taken not to show the first scan's sample (scans of other
#: samples peak below 0.08, a turned scan of the same one at 0.4-0.5 on the example leather).
MIN_RESPONSE = 0.15

_MAP_FIELDS = ("diffuse", "specular", "roughness", "normal", "opacity", "transmittance")


# ---------------------------------------------------------------------------------------------
# simulation
# ---------------------------------------------------------------------------------------------
def turn_maps(maps: MaterialMaps, k: int) -> MaterialMaps:
    """The sample turned by ``k`` quarter turns counter-clockwise: every map turned, the normals' (N_x, N_y) too."""
    out = {f: transform_image(getattr(maps, f), k, False) for f in _MAP_FIELDS if getattr(maps, f) is not None}
    out["normal"] = transform_normals(out["normal"], k, False)
    return MaterialMaps(**out, extra=dict(maps.extra))


def turned_scan(maps: MaterialMaps, scanner: Scanner, k: int, gen: torch.Generator | None = None) -> torch.Tensor:
    """The file ``scanner`` writes of the sample turned by ``k`` quarter turns, ``(B, 3, H, W)`` encoded (H and W
    swapped for odd ``k``)."""
    return directional_scan(turn_maps(maps, k), scanner, gen)


# ---------------------------------------------------------------------------------------------
# photometric stereo
# ---------------------------------------------------------------------------------------------
def lamp_directions(azimuths_deg: list[float], elevation_deg: float) -> torch.Tensor:
    """Unit directions toward lamps at ``elevation_deg`` and the given azimuths, ``(K, 3)``, in the convention of
    :attr:`~.scanners.Scanner.light_direction`."""
    return torch.tensor([Scanner("lamp", elevation_deg=elevation_deg, azimuth_deg=a).light_direction
                         for a in azimuths_deg], dtype=torch.float64)


def photometric_normals(readings: torch.Tensor, azimuths_deg: list[float],
                        elevation_deg: float = TOLD_LAMP_ELEVATION_DEG, min_z: float = 0.1) -> torch.Tensor:
    """Least-squares Lambertian normals (Woodham 1980) of ``readings`` ``(K, 1, H, W)`` (linear luminance under K ≥ 3
    lamps, each reading ρ (n · l_k) / l_z) -> ``(1, 3, H, W)``, N_z at least ``min_z``."""
    if readings.shape[0] < 3:
        raise UserError(f"photometric normals need at least 3 lamps, got {readings.shape[0]}")
    k, _, h, w = readings.shape
    lamps = lamp_directions(azimuths_deg, elevation_deg) / math.sin(math.radians(elevation_deg))
    b = torch.linalg.lstsq(lamps, readings.reshape(k, -1).double()).solution          # ρ n, (3, H W)
    n = b / b.norm(dim=0, keepdim=True).clamp_min(1e-12)
    n = torch.cat([n[:2], n[2:].clamp_min(min_z)])
    return normalize(n.reshape(1, 3, h, w), dim=1).to(readings.dtype)


def lambertian_consistency(readings: torch.Tensor) -> torch.Tensor:
    """c = |I₀ + I₂ − I₁ − I₃| / Ī of four readings ``(4, 1, H, W)`` under lamps 90° apart -> ``(1, 1, H, W)``: 0 where
    the pixel is Lambertian (opposite lamps' readings sum to 2 ρ n_z whatever the normal)."""
    if readings.shape[0] != 4:
        raise UserError(f"the Lambertian consistency needs 4 readings 90° apart, got {readings.shape[0]}")
    r = readings
    return ((r[0] + r[2] - r[1] - r[3]).abs() / r.mean(dim=0).clamp_min(1e-4))[None]


def combine_turns(maps: list[MaterialMaps], linear: list[torch.Tensor], turns: list[int], valid: list[torch.Tensor],
                  lamp_azimuth_deg: float, elevation_deg: float = TOLD_LAMP_ELEVATION_DEG,
                  sigma: float = CONSISTENCY_SIGMA, remove_specular: bool = True
                  ) -> tuple[MaterialMaps, dict[str, torch.Tensor]]:
    """The maps of a sample from its turned scans (module docstring), all in the reference frame.

    Args:
        maps: each turned scan's maps, turned back and aligned (``(1, C, H, W)``).
        linear: each turned scan linearised (a flat white layer reads 1), turned back and aligned, ``(1, 3, H, W)``.
        turns: each scan's quarter turn (the first 0), one of :data:`TURN_SETS` in some order.
        valid: where each aligned scan covers the first, ``(1, 1, H, W)`` in {0, 1}.
        lamp_azimuth_deg: the lamp's azimuth in the first scan (90: from above, 270: from below).
        remove_specular: take the specular reflection of the maps' specular and roughness out of the albedo; for
            ``linear`` from a calibrated scan (albedo units), as :func:`~.infer.estimate` does.

    Returns ``(maps, extra)``; ``extra`` holds ``turn_weight``, the photometric normals' weight.
    """
    if sorted(turns) not in [list(s) for s in TURN_SETS]:
        raise UserError(f"turned scans must be the sample turned by 180°, or by 90°, 180° and 270°; got turns of "
                        f"{', '.join(f'{90 * k}°' for k in sorted(turns))}")
    order = sorted(range(len(turns)), key=lambda i: turns[i])
    maps, linear, valid = [maps[i] for i in order], [linear[i] for i in order], [valid[i] for i in order]
    turns = sorted(turns)
    cover = torch.stack(valid).sum(dim=0).clamp_min(1.0)
    mean = {f: sum(getattr(m, f) * v for m, v in zip(maps, valid)) / cover
            for f in _MAP_FIELDS if f not in ("normal", "diffuse")}
    mean_linear = sum(x * v for x, v in zip(linear, valid)) / cover
    model_normal = normalize(sum(m.normal * v for m, v in zip(maps, valid)))
    all_valid = torch.stack(valid).prod(dim=0)
    readings = torch.stack([luminance(x)[0] for x in linear])
    trust = smoothstep(0.5, 0.9, mean["opacity"]) * all_valid
    if len(turns) == 4:
        azimuths = [lamp_azimuth_deg - 90.0 * k for k in turns]
        lambertian = torch.exp(-(lambertian_consistency(readings) / sigma) ** 2)
        # The check sees only the specular light that differs between opposite lamps; what adds alike to both passes
        # it. The sample's share of pixels that pass says how likely that is, so each pixel's weight is scaled by it.
        share = (trust * lambertian).sum() / trust.sum().clamp_min(1e-6)
        weight = trust * lambertian * share
        photometric = photometric_normals(readings, azimuths, elevation_deg)
        normal = normalize(weight * photometric + (1 - weight) * model_normal)
    else:
        # two opposite readings leave nothing over to check a photometric slope with: the models' normals stand
        weight = torch.zeros_like(trust)
        normal = model_normal
    # the sample's own specular reflection is not albedo: the mean of its readings under the turns' lamps
    # (:func:`~.scanners.specular_reading` on the models' mean specular and roughness and the combined normals)
    specular, roughness = mean["specular"].clamp(0.0, 1.0), mean["roughness"].clamp(0.0, 1.0)
    if remove_specular:
        mean_linear = (mean_linear - sum(
            specular_reading(specular, roughness, normal, Scanner("turn", elevation_deg=elevation_deg,
                                                                  azimuth_deg=lamp_azimuth_deg - 90.0 * k))
            for k in turns) / len(turns)).clamp_min(0.0)
    out = MaterialMaps(diffuse=albedo_over_opacity(mean_linear, mean["opacity"]),
                       specular=specular, roughness=roughness, normal=normal,
                       opacity=mean["opacity"].clamp(0.0, 1.0), transmittance=mean["transmittance"].clamp(0.0, 1.0))
    return out, {"turn_weight": weight}


# ---------------------------------------------------------------------------------------------
# registration
# ---------------------------------------------------------------------------------------------
def _features(image: torch.Tensor) -> np.ndarray:
    """High-passed log luminance of ``(1, C, H, W)`` as float32 (H, W): what the registration compares (the albedo's
    pattern; the low frequencies carry the lamp's fall-off and the glass's glare, which differ between turns)."""
    import cv2

    x = image.detach().float().clamp(0.0, 1.0)
    lum = np.log((luminance(x) if x.shape[1] == 3 else x)[0, 0].numpy() + 0.01).astype(np.float32)
    return lum - cv2.GaussianBlur(lum, (0, 0), 8.0)


def _fit_to(x: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``x`` cropped or zero-padded at its bottom and right to ``shape``."""
    out = np.zeros(shape, dtype=x.dtype)
    h, w = min(shape[0], x.shape[0]), min(shape[1], x.shape[1])
    out[:h, :w] = x[:h, :w]
    return out


@dataclass(frozen=True)
class Turn:
    """Where a turned scan lies on the first: turned back by ``quarter_turns`` (its k), then ``matrix``, OpenCV's
    2x3 warp from the first scan's pixels to the turned-back scan's (x right, y down)."""

    quarter_turns: int
    matrix: tuple[tuple[float, ...], ...]
    response: float = 1.0
    #: the bias toward the lamps taken out of the registration (:func:`fit_lamp_shift`), pixels
    lamp_shift_px: float = 0.0

    @property
    def angle_deg(self) -> float:
        """The residual rotation of the turned-back scan against the first, counter-clockwise in the image."""
        return math.degrees(math.atan2(self.matrix[0][1], self.matrix[0][0]))

    @property
    def shift_px(self) -> tuple[float, float]:
        return (self.matrix[0][2], self.matrix[1][2])

    def to_reference(self, image: torch.Tensor, shape: tuple[int, int]) -> torch.Tensor:
        """``image`` ``(1, C, h, w)`` in the turned scan's frame, resampled into the first scan's (``shape``)."""
        import cv2

        back = inverse_image(image.detach().float(), self.quarter_turns, False)[0].permute(1, 2, 0).numpy()
        warped = cv2.warpAffine(np.ascontiguousarray(back), np.array(self.matrix, dtype=np.float32),
                                (shape[1], shape[0]), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_REPLICATE)
        warped = warped.reshape(shape[0], shape[1], -1)
        return torch.from_numpy(warped).permute(2, 0, 1)[None].to(image.dtype)

    def valid(self, turned_shape: tuple[int, int], shape: tuple[int, int], margin: int = 2) -> torch.Tensor:
        """1 where the turned scan covers the first scan's pixel (``margin`` px in from its edges), ``(1, 1, H, W)``."""
        import cv2

        h, w = turned_shape
        ones = np.zeros((h, w) if self.quarter_turns % 2 == 0 else (w, h), dtype=np.float32)
        ones[margin:ones.shape[0] - margin, margin:ones.shape[1] - margin] = 1.0
        warped = cv2.warpAffine(ones, np.array(self.matrix, dtype=np.float32), (shape[1], shape[0]),
                                flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderValue=0.0)
        return torch.from_numpy(warped)[None, None]

    def normals_to_reference(self, normal: torch.Tensor, shape: tuple[int, int]) -> torch.Tensor:
        """Normals of the turned scan's frame as the first scan's: resampled, then (N_x, N_y) turned back."""
        n = self.to_reference(normal, shape)
        n = inverse_normals(n, self.quarter_turns, False)
        # the turned-back scan shows the sample rotated by angle_deg, so its normals are too
        return rotate_normals(n, -self.angle_deg)

    def maps_to_reference(self, maps: MaterialMaps, shape: tuple[int, int]) -> MaterialMaps:
        out = {f: self.to_reference(getattr(maps, f), shape).clamp(0.0, 1.0)
               for f in _MAP_FIELDS if f != "normal" and getattr(maps, f) is not None}
        return MaterialMaps(**out, normal=self.normals_to_reference(maps.normal, shape))

    def cropped(self, top: int, left: int) -> Turn:
        """This turn for a window of the first scan whose corner is at (``top``, ``left``)."""
        (a, b, tx), (c, d, ty) = self.matrix
        return dataclasses.replace(self, matrix=((a, b, tx + a * left + b * top), (c, d, ty + c * left + d * top)))

    def shifted(self, dx: float, dy: float) -> Turn:
        """This turn with (dx, dy) px added to its translation."""
        (a, b, tx), (c, d, ty) = self.matrix
        return dataclasses.replace(self, matrix=((a, b, tx + dx), (c, d, ty + dy)))

    def to_dict(self) -> dict:
        return {"quarter_turns": self.quarter_turns, "degrees": 90 * self.quarter_turns,
                "residual_rotation_deg": round(self.angle_deg, 3),
                "shift_px": [round(s, 2) for s in self.shift_px], "response": round(self.response, 4),
                "lamp_shift_px": round(self.lamp_shift_px, 3)}


IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


def turn_responses(reference: torch.Tensor, turned: torch.Tensor) -> list[tuple[float, float, float]]:
    """For each quarter turn k = 0..3, the phase-correlation peak of ``turned`` turned back by k against
    ``reference`` and its shift (dx, dy) in pixels (x right, y down): ``[(response, dx, dy), ...]``."""
    import cv2

    ref = _features(reference).astype(np.float64)
    window = cv2.createHanningWindow((ref.shape[1], ref.shape[0]), cv2.CV_64F)
    out = []
    for k in range(4):
        back = _fit_to(_features(inverse_image(turned, k, False)), ref.shape).astype(np.float64)
        (dx, dy), response = cv2.phaseCorrelate(ref, back, window)
        out.append((float(response), float(dx), float(dy)))
    return out


def assign_turns(responses: list[list[tuple[float, float, float]]]) -> list[int]:
    """The quarter turns of the turned scans: the set of :data:`TURN_SETS` (less the first scan's 0) and the order
    whose phase-correlation peaks sum highest, so that one scan whose pattern says little (snow, a plain metal)
    takes the turn the others leave. Raises :class:`~matforge.errors.UserError` where a scan matches no turn."""
    import itertools

    sets = [s[1:] for s in TURN_SETS if len(s) == len(responses) + 1]
    if not sets:
        raise UserError(f"give one turned scan (the sample turned by 180°) or three (90°, 180°, 270°), got "
                        f"{len(responses)}")
    best = max((sum(r[k][0] for r, k in zip(responses, order)), order)
               for ks in sets for order in itertools.permutations(ks))[1]
    for i, (r, k) in enumerate(zip(responses, best)):
        if r[k][0] < MIN_RESPONSE:
            raise UserError(_no_match(i, r[k][0]))
    return list(best)


def _no_match(index: int, peak: float) -> str:
    return (f"turned scan {index + 1} does not match the first scan (phase-correlation peak {peak:.3f}, below "
            f"{MIN_RESPONSE}): scan the same sample, only turned on the glass; if it is, say each scan's turn "
            "(--turns): a deep relief lit from the other side can look unlike itself")


def register_turn(reference: torch.Tensor, turned: torch.Tensor, k: int, shift: tuple[float, float] = (0.0, 0.0),
                  refine: bool = True) -> Turn:
    """Where ``turned`` (the sample turned by ``k`` quarter turns, ``(1, C, h, w)``) lies on ``reference``: the
    translation ``shift`` (from :func:`turn_responses`) refined by ECC into a rotation and translation (module
    docstring); ``refine`` False: the translation alone."""
    import cv2

    matrix = np.array([[1.0, 0.0, shift[0]], [0.0, 1.0, shift[1]]], dtype=np.float32)
    if refine:
        ref = _features(reference)
        back = _fit_to(_features(inverse_image(turned, k, False)), ref.shape)
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-6)
        try:
            _, matrix = cv2.findTransformECC(ref, back, matrix, cv2.MOTION_EUCLIDEAN, criteria, None, 3)
        except cv2.error:
            pass   # ECC did not converge: the phase correlation's translation stands
    return Turn(k, tuple(tuple(float(v) for v in row) for row in matrix), 1.0)


def lamp_axis_px(azimuth_deg: float) -> tuple[float, float]:
    """A lamp azimuth's horizontal direction in pixel coordinates (x right, y down)."""
    return (math.cos(math.radians(azimuth_deg)), -math.sin(math.radians(azimuth_deg)))


def lamp_bias_px(turn: Turn, delta: float, lamp_azimuth_deg: float) -> tuple[float, float]:
    """The shift (dx, dy) px that takes a common bias ``delta`` toward each scan's lamp out of ``turn``'s
    registration: −δ (a_k − a_0) (:func:`fit_lamp_shift`)."""
    ak, a0 = lamp_axis_px(lamp_azimuth_deg - 90.0 * turn.quarter_turns), lamp_axis_px(lamp_azimuth_deg)
    return (-delta * (ak[0] - a0[0]), -delta * (ak[1] - a0[1]))


def fit_lamp_shift(first: torch.Tensor, turned: list[torch.Tensor], registrations: list[Turn], lamp_azimuth_deg: float,
                   reach_px: float | None = None, weight: torch.Tensor | None = None) -> float:
    """The registrations' common bias δ (pixels) toward each scan's lamp, from four readings (module docstring).

    Under its own lamp a relief that follows the pattern moves a scan's pattern by the same δ along that lamp's axis
    in every turn, so the registrations found m_k = t_k + δ (a_k − a_0) for placements t_k, a_k the lamp's direction
    in the first scan's frame. The δ taken out is the one whose aligned readings are most Lambertian: the least
    mean |c| (:func:`lambertian_consistency`) over whole pixels within ±``reach_px`` (default max(4, S / 64)), then
    quarter pixels around the best, refined by a parabola through the best three; judged on a central window of at
    most :data:`FIT_WINDOW` px.

    Args:
        first: the first scan's reading ``(1, 1, H, W)``; turned: each turned scan's, in its own frame; registrations:
            theirs (the turns 90°, 180° and 270° in some order); weight: how much each of the first scan's pixels
            counts ``(1, 1, H, W)`` (the back-lit opacity: a hole shows the lid, which does not turn with the sample).
    """
    h, w = first.shape[-2:]
    reach = max(4.0, min(h, w) / 64.0) if reach_px is None else reach_px
    margin = max(8, math.ceil(reach) + 2)
    # judged on a central window of at most FIT_WINDOW px a side, at full resolution, so that a large scan costs
    # what a small one does
    ch, cw = min(h, FIT_WINDOW + 2 * margin), min(w, FIT_WINDOW + 2 * margin)
    top, left = (h - ch) // 2, (w - cw) // 2
    window = first[..., top:top + ch, left:left + cw]
    moved = [r.cropped(top, left) for r in registrations]
    inner = None if weight is None else weight[..., top + margin:top + ch - margin, left + margin:left + cw - margin]

    def cost(delta: float) -> float:
        aligned = {0: window}
        for r, x in zip(moved, turned):
            aligned[r.quarter_turns] = r.shifted(*lamp_bias_px(r, delta, lamp_azimuth_deg)).to_reference(x, (ch, cw))
        c = lambertian_consistency(torch.cat([aligned[k] for k in range(4)]))[..., margin:-margin, margin:-margin]
        if inner is None:
            return float(c.mean())
        return float((c * inner).sum() / inner.sum().clamp_min(1e-6))

    def best(grid: list[float]) -> tuple[int, list[float]]:
        costs = [cost(d) for d in grid]
        return min(range(len(grid)), key=costs.__getitem__), costs

    # whole pixels over the reach, then quarter pixels around the best
    coarse = [float(i) for i in range(-math.ceil(reach), math.ceil(reach) + 1)]
    centre = coarse[best(coarse)[0]]
    grid = [centre + i / 4.0 for i in range(-4, 5)]
    i, costs = best(grid)
    if 0 < i < len(grid) - 1:
        lo, mid, hi = costs[i - 1], costs[i], costs[i + 1]
        curvature = lo - 2.0 * mid + hi
        if curvature > 0:
            return grid[i] + 0.25 * 0.5 * (lo - hi) / curvature
    return grid[i]


# ---------------------------------------------------------------------------------------------
# inference
# ---------------------------------------------------------------------------------------------
NEEDS_LAMP = ("turned scans need the lamp's side (--lamp above or --lamp below): it says which way each turn's "
              "lamp lights the sample")


def _half_turn_through_a_quarter(reference: torch.Tensor, own: list[torch.Tensor], ks: list[int],
                                 registrations: list[Turn], shape: tuple[int, int]) -> list[Turn]:
    """The half turn registered on a quarter turn's albedo (the better matching one, placed on the first scan by its
    own registration) where that matches it better than the first scan's does; ``own``: each turned scan's albedo in
    its own frame, ``reference`` the first's. Lamps half a turn apart light a relief
    from opposite sides, so where its shading outweighs the albedo in the pattern the half turn barely matches the
    first scan (peaks of 0.02-0.08 on lace, against 0.4-0.8 for the quarter turns; ``benchmarks/results/notes/
    flatbed.md``, session 30), and lamps a quarter turn apart share half of it. The placement keeps each scan's bias
    toward its lamp (the quarter turn is placed by its registration before :func:`fit_lamp_shift`), so the half turn's
    reads as if registered on the first scan."""
    half = ks.index(2)
    quarter = max((i for i, k in enumerate(ks) if k != 2), key=lambda i: registrations[i].response)
    turn = registrations[quarter]
    cover = turn.valid(tuple(own[quarter].shape[-2:]), shape) > 0
    placed = torch.where(cover, turn.to_reference(own[quarter], shape).clamp(0.0, 1.0), reference)
    response, dx, dy = turn_responses(placed, own[half])[2]
    if response <= registrations[half].response:
        return registrations
    out = list(registrations)
    out[half] = dataclasses.replace(register_turn(placed, own[half], 2, (dx, dy)),
                                    response=registrations[half].response)
    return out


def estimate_turned(model, scan: torch.Tensor, turned: list[torch.Tensor], *, lamp: str | None,
                    calibration=None, elevation_deg: float = TOLD_LAMP_ELEVATION_DEG,
                    turns: list[int] | None = None, register: bool = True, backlit: torch.Tensor | None = None,
                    backlit_model=None, **estimate_options) -> tuple[MaterialMaps, dict[str, torch.Tensor], list[Turn]]:
    """Maps of a sample from its scan and its turned scans (module docstring), in the first scan's frame.

    Args:
        model: a :class:`~.model_io.FlatbedModel`; each scan goes through it (:func:`~.infer.estimate`).
        scan: the first scan ``(1, 3, H, W)``, encoded, its sharpening undone if it had any.
        turned: the same sample's scans after turning it on the glass by 180°, or by 90°, 180° and 270° (in any
            order and either direction: each one's turn is found), processed as ``scan``.
        lamp: the side the lamp lights every scan from, ``"above"`` or ``"below"``.
        calibration: the scanner's calibration (its linearisation gives the readings), else the model's γ.
        elevation_deg: the lamp's elevation, for the photometric normals.
        turns: each turned scan's quarter turn (1, 2 or 3: 90°, 180°, 270° counter-clockwise in the image); None:
            found by :func:`assign_turns`.
        register: align the turned scans to the first (module docstring); False: each is only turned back, for
            scans aligned on the bed (a jig, the scanner's corner guide).
        backlit: the back-lit scan of the first placement ``(1, 3, H, W)``, processed as ``scan``; the first scan then
            goes through ``backlit_model`` with it and gives the opacity and transmittance (module docstring).
        backlit_model: a model that takes back-lit scans (:attr:`~.model_io.FlatbedModel.takes_backlit`), for
            ``backlit``.
        estimate_options: passed to :func:`~.infer.estimate` (``tta``, ``tile``, ``precision``, ``progress``).

    Returns ``(maps, extra, turns)``: ``extra`` is the first scan's (``delit``, uncertainties) with ``turn_weight``;
    ``turns`` each turned scan's :class:`Turn`, in the order given.
    """
    from matforge.methods.flatbed.infer import estimate
    from matforge.methods.flatbed.scanners import LAMP_SIDES

    if lamp not in LAMP_SIDES:
        raise UserError(NEEDS_LAMP)
    if len(turned) + 1 not in {len(s) for s in TURN_SETS}:
        raise UserError(f"give one turned scan (the sample turned by 180°) or three (90°, 180°, 270°), got "
                        f"{len(turned)}")
    shape = tuple(scan.shape[-2:])
    if backlit is not None and (backlit_model is None or not backlit_model.takes_backlit):
        raise UserError("a back-lit scan with turned scans needs a model trained with back-lit scans for the first one")

    def linearise(x: torch.Tensor) -> torch.Tensor:
        return calibration.linearise(x) if calibration is not None else x.clamp(0.0, 1.0) ** model.gamma

    lamp_azimuth = 90.0 if lamp == "above" else 270.0
    if turns is None:
        # before the models run: a scan of another sample matches no turn of the first even in the raw scans
        for i, t in enumerate(turned):
            peak = max(r[0] for r in turn_responses(scan, t))
            if peak < MIN_RESPONSE:
                raise UserError(_no_match(i, peak))
    if backlit is None:
        first, extra = estimate(model, scan, lamp=lamp, calibration=calibration, albedo_with_specular=True,
                                **estimate_options)
    else:
        first, extra = estimate(backlit_model, scan, backlit=backlit, lamp=lamp, calibration=calibration,
                                **estimate_options)
    estimates = [estimate(model, t, lamp=lamp, calibration=calibration, albedo_with_specular=True, **estimate_options)
                 for t in turned]
    own = [m for m, _ in estimates]
    linear0, linears = linearise(scan), [linearise(t) for t in turned]
    # Registered on the models' albedos rather than the scans: each scan's shading moves its pattern toward its lamp
    # wherever the relief follows the albedo (half a pixel to several on bricks, rock and leather), the albedos carry
    # less of it, and with four turns what remains is taken out by fit_lamp_shift.
    # ... and on one model's albedos: the back-lit model's would be another model's view of the pattern, with its own
    # lean toward the lamp, which no turn would share
    # ... with the specular reflection left in where the albedo has it taken out: the estimated reflection follows
    # the estimated normals, whose errors lean toward each scan's lamp (SuperTuxKart's registered turns 3.14° against
    # 3.25° registered without it; notes/flatbed.md, session 30)
    if backlit is None:
        reference = (first, extra)
    elif register or turns is None:
        reference = estimate(model, scan, lamp=lamp, calibration=calibration, albedo_with_specular=True,
                             **estimate_options)
    else:
        # aligned and told the turns: the albedos only give the turns' peaks, not worth another model pass
        reference = (first, {"albedo_with_specular": first.diffuse})
    albedo0, *albedos = [e.pop("albedo_with_specular") for _, e in [reference, *estimates]]
    responses = [turn_responses(albedo0, a) for a in albedos]
    if turns is None:
        ks = [0] + assign_turns(responses)
    else:
        if len(turns) != len(turned) or sorted([0, *turns]) not in [list(s) for s in TURN_SETS]:
            raise UserError(f"--turns must give each turned scan's turn, 180 for one, or 90, 180 and 270 in some order "
                            f"for three; got {', '.join(str(90 * k) for k in turns)} for {len(turned)} scans")
        ks = [0, *turns]
    registrations = [dataclasses.replace(register_turn(albedo0, a, k, r[k][1:]), response=r[k][0])
                     if register else Turn(k, IDENTITY, r[k][0]) for a, k, r in zip(albedos, ks[1:], responses)]
    if register and len(ks) == 4:
        registrations = _half_turn_through_a_quarter(albedo0, albedos, ks[1:], registrations, shape)
        delta = fit_lamp_shift(luminance(linear0), [luminance(x) for x in linears], registrations, lamp_azimuth,
                               weight=None if backlit is None else first.opacity)
        registrations = [dataclasses.replace(r.shifted(*lamp_bias_px(r, delta, lamp_azimuth)), lamp_shift_px=delta)
                         for r in registrations]
    maps = [first] + [r.maps_to_reference(m, shape) for r, m in zip(registrations, own)]
    linear = [linear0] + [r.to_reference(x, shape).clamp(0.0, 1.0) for r, x in zip(registrations, linears)]
    valid = [torch.ones(1, 1, *shape)] + [r.valid(tuple(t.shape[-2:]), shape) for r, t in zip(registrations, turned)]
    if backlit is not None:
        # only the back-lit scan sees through the sample
        maps = [dataclasses.replace(m, opacity=first.opacity, transmittance=first.transmittance) for m in maps]
    combined, more = combine_turns(maps, linear, ks, valid, lamp_azimuth, elevation_deg,
                                   remove_specular=calibration is not None)
    return combined, {**extra, **more}, registrations
