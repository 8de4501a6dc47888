"""Probe: turned scans placed by hand, registered (``matforge scan --turned``) against the same scans aligned.

The bench's turned scans (``ScanCase.turned``) lie exactly on the first once turned back, so its registered row
measures only the registration's bias. Here each turned sample is also put back as a hand would: turned by its
quarter turn plus a random angle (uniform ±``--angle`` degrees) and moved by a random shift (±``--shift`` px each
way) before it is scanned (its maps resampled, bicubic, the normals' (N_x, N_y) rotated with them; with
``--whole-pixels`` no angle and whole-pixel shifts, so that the sample is not resampled), and the
lamp model with the case's scanner calibration combines the four with the registration, told the turns (``--turns``;
the "turns found" column says whether they are found from the scans alone). Scored in the first scan's
frame, inside a margin of ``--shift`` + 8 px (what every turn covers), beside the aligned estimate and the first
scan alone on the same pixels; also each turn's recovered angle against the one applied.

    .venv/bin/python benchmarks/probe_turn_registration.py --suite scans-supertuxkart
    .venv/bin/python benchmarks/probe_turn_registration.py --suite scans-procedural --angle 3 --shift 12
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from matforge.eval.scans import _thin, calibrated_case, scan_errors, scan_suite
from matforge.materials.maps import MaterialMaps
from matforge.methods.flatbed.augment import rotate_normals
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import load_model
from matforge.methods.flatbed.scanners import unsharpen
from matforge.errors import UserError
from matforge.methods.flatbed.turns import assign_turns, estimate_turned, turn_responses, turned_scan

from _suite_args import print_case_row, print_mean_row, scan_suite_parser  # noqa: E402  (beside this script)

FIELDS = ("diffuse", "specular", "roughness", "opacity", "transmittance")


def placed(maps: MaterialMaps, angle_deg: float, shift: tuple[float, float]) -> MaterialMaps:
    """The sample rotated by ``angle_deg`` counter-clockwise about its centre and moved by ``shift`` px (x right,
    y down), as it lies on the glass; borders reflected."""
    h, w = maps.diffuse.shape[-2:]
    m = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), angle_deg, 1.0)
    m[:, 2] += shift

    def warp(x: torch.Tensor) -> torch.Tensor:
        img = np.ascontiguousarray(x[0].permute(1, 2, 0).double().numpy())
        out = cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
        return torch.from_numpy(out.reshape(h, w, -1)).permute(2, 0, 1)[None].to(x.dtype)

    out = {f: warp(getattr(maps, f)).clamp(0.0, 1.0) for f in FIELDS}
    return MaterialMaps(**out, normal=rotate_normals(warp(maps.normal), angle_deg))


def interior(maps: MaterialMaps, margin: int) -> MaterialMaps:
    h, w = maps.diffuse.shape[-2:]
    return maps.crop(margin, margin, h - 2 * margin, w - 2 * margin)


def main() -> None:
    ap = scan_suite_parser(__doc__)
    ap.add_argument("--angle", type=float, default=2.0, help="largest placement angle, degrees")
    ap.add_argument("--shift", type=float, default=8.0, help="largest placement shift, pixels")
    ap.add_argument("--whole-pixels", action="store_true",
                    help="no rotation and whole-pixel shifts: the placed sample is not resampled, so what is lost is "
                         "the registration's alone")
    a = ap.parse_args()
    torch.set_num_threads(1)
    model = load_model(None, lamp=True)
    rng = np.random.default_rng(0)
    margin = int(a.shift) + 8
    rows = []
    for c in scan_suite(a.suite, size=a.size):
        k = calibrated_case(c)
        cal, lamp, truth = k.calibrated, c.scanner.lamp_side, interior(_thin(c.maps), margin)
        angles = rng.uniform(-a.angle, a.angle, 3)
        shifts = rng.uniform(-a.shift, a.shift, (3, 2))
        if a.whole_pixels:
            angles, shifts = 0.0 * angles, np.round(shifts)
        by_hand = [unsharpen(turned_scan(placed(_thin(c.maps), float(t), tuple(s)), c.scanner, q,
                                         torch.Generator().manual_seed(c.seed + 1_299_709 * q)), cal.sharpen)
                   for q, t, s in zip((1, 2, 3), angles, shifts)]
        one = estimate(model, k.scan, lamp=lamp, calibration=cal)[0]
        aligned = estimate_turned(model, k.scan, [k.turned(q) for q in (1, 2, 3)], lamp=lamp, calibration=cal,
                                  turns=[1, 2, 3], register=False)[0]
        # told the turns (--turns), so that a scan whose turn is not found is still registered; "turns found" says
        # whether they would have been found from the scans alone
        registered, _, turns = estimate_turned(model, k.scan, by_hand, lamp=lamp, calibration=cal, turns=[1, 2, 3])
        try:
            first = estimate(model, k.scan, lamp=lamp, calibration=cal)[0]
            own = [estimate(model, t, lamp=lamp, calibration=cal)[0] for t in by_hand]
            found = assign_turns([turn_responses(first.diffuse, m.diffuse) for m in own]) == [1, 2, 3]
        except UserError:
            found = False
        row = {}
        for name, maps in (("one scan", one), ("aligned", aligned), ("by hand", registered)):
            e = scan_errors(interior(maps, margin), truth)
            row[f"{name} albedo"], row[f"{name} °"] = e["albedo_rmse"], e["normal_deg"]
        row["turns found"] = float(found)
        # the turned-back scan shows the sample rotated by the placement, so the registration reads that angle
        row["angle error °"] = max(abs(t.angle_deg - float(g)) for t, g in zip(turns, angles))
        rows.append(row)
        print_case_row(c.name, row)
    print_mean_row(rows, reference="one scan albedo", compared=("one scan albedo", "aligned albedo", "by hand albedo"))


if __name__ == "__main__":
    main()
