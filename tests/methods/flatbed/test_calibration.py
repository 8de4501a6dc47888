"""Scanner calibration from a scanned grey scale: tone curves, white balance and sharpening recovered from the
simulated scanners, and bad targets or files answered with one line."""

from __future__ import annotations

import json

import pytest
import torch

from matforge.errors import UserError
from matforge.methods.flatbed.calibration import (GREY_SCALE_DENSITIES, ScannerCalibration, calibrate,
                                                  grey_scale_maps, load_calibration, save_calibration,
                                                  step_reflectances)
from matforge.methods.flatbed.scanners import SCANNERS, Scanner, blackbody_tint, directional_scan, unsharpen

CHART = (64, 640)   # 20 steps of 32 px


def _scan(scanner: Scanner, seed: int = 0, maps=None) -> torch.Tensor:
    return directional_scan(grey_scale_maps(*CHART) if maps is None else maps, scanner,
                            gen=torch.Generator().manual_seed(seed))


def _step_cores(image: torch.Tensor) -> torch.Tensor:
    """Each step's mean over its central half, (20, 3)."""
    w = image.shape[-1] // 20
    return torch.stack([image[0, :, :, k * w + w // 4:(k + 1) * w - w // 4].mean((-2, -1)) for k in range(20)])


@pytest.mark.parametrize("name", ["ccd_document", "cis_office", "ccd_photo"])
def test_a_calibration_linearises_its_scanner_to_the_steps_reflectance(name):
    """Calibrated from one scan of the grey scale (another noise draw than the scan it is applied to), the curves
    take the scanner's own tone curve, exposure and white-balance cast back to each step's reflectance 10^−D
    within 4% in every channel (on the steps the scan did not clip), where the reference γ is 10% or more off on
    two of these scanners; the fitted sharpening is within 0.2 of the scanner's."""
    scanner = SCANNERS[name].replace(jpeg_quality=0)
    cal = calibrate(_scan(scanner, seed=1))
    other = _scan(scanner, seed=2)
    truth = step_reflectances(GREY_SCALE_DENSITIES).float().view(20, 1)
    got = _step_cores(cal.linearise(unsharpen(other, cal.sharpen)))
    # the darkest steps sink into the scan's noise floor, and a scanner exposed up clips the lightest one
    bright = (truth[:, 0] > 0.02) & (_step_cores(other).amax(1) < 0.99)
    assert ((got - truth).abs() / truth)[bright].max() < 0.04
    assert abs(cal.sharpen - scanner.sharpen) < 0.2
    reference = _step_cores(other.clamp(0, 1) ** 2.2)
    gain = (reference[bright] * truth[bright]).sum() / (reference[bright] ** 2).sum()   # the best single gain
    off = ((gain * reference - truth).abs() / truth)[bright].max()
    assert off > (0.1 if name != "ccd_photo" else 0.0)


def test_the_white_balance_undoes_the_lamps_cast():
    """A warm cast (5600 K) scans a grey step redder and less blue; the calibrated summary reads the same ratios
    as the scanner's tint (relative to green) within 2%."""
    cal = calibrate(_scan(Scanner("warm", kelvin=5600.0, noise=0.004)))
    tint = blackbody_tint(5600.0)
    s = cal.summary()
    assert s["white_balance_r"] == pytest.approx(tint[1] / tint[0], rel=0.02)
    assert s["white_balance_b"] == pytest.approx(tint[1] / tint[2], rel=0.02)
    assert s["gamma_g"] == pytest.approx(2.2, abs=0.05)


def test_sharpening_is_read_and_no_sharpening_reads_none():
    """An unsharp mask of 0, 0.5 or 1.0 on a noisy scan is read within 0.15."""
    for amount in (0.0, 0.5, 1.0):
        cal = calibrate(_scan(Scanner("s", sharpen=amount, noise=0.005), seed=3))
        assert cal.sharpen == pytest.approx(amount, abs=0.15), amount


def test_a_strip_scanned_the_other_way_round_gives_the_same_curves():
    """The darkest step first (and the densities listed darkest first): the strip is turned round, and the curves
    are those of the strip read the right way (to the noise's last digits: the same pixels)."""
    scan = _scan(SCANNERS["ccd_archive"])
    a, b = calibrate(scan), calibrate(scan.flip(-1), list(reversed(GREY_SCALE_DENSITIES)))
    assert a.reflectance == b.reflectance
    for ca, cb in zip(a.encoded, b.encoded):
        assert torch.allclose(torch.tensor(ca), torch.tensor(cb), rtol=1e-5)


def test_a_saved_calibration_loads_back_and_foreign_files_are_refused(tmp_path):
    cal = calibrate(_scan(SCANNERS["cis_office"].replace(jpeg_quality=0)))
    path = save_calibration(cal, tmp_path / "c.json")
    assert load_calibration(path) == cal
    assert not (tmp_path / "c.json.partial").exists()
    with pytest.raises(UserError, match="not found"):
        load_calibration(tmp_path / "none.json")
    (tmp_path / "x.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(UserError, match="not a scanner calibration"):
        load_calibration(tmp_path / "x.json")
    (tmp_path / "y.json").write_text("{not json")
    with pytest.raises(UserError, match="not a scanner calibration"):
        load_calibration(tmp_path / "y.json")


def test_what_is_not_a_grey_scale_is_refused():
    """A scan whose steps do not darken one after another (a material scan), one too narrow for its steps, and a
    calibration whose curve does not rise: one-line errors."""
    texture = torch.rand(1, 3, 64, 640, generator=torch.Generator().manual_seed(0))
    with pytest.raises(UserError, match="do not get darker"):
        calibrate(texture)
    with pytest.raises(UserError, match="crop it to the steps"):
        calibrate(torch.rand(1, 3, 16, 40))
    with pytest.raises(UserError, match="rising"):
        ScannerCalibration(encoded=((0.1, 0.3, 0.2, 0.5),) * 3, reflectance=(0.01, 0.1, 0.3, 0.9))


def test_the_empty_beds_back_light_bounds_the_opacity(tmp_path):
    """With the empty bed's back-lit level (:func:`backlit_level`), a back-lit scan bounds the opacity from below:
    about 1 on an opaque sample, about 0 in lace's holes; the level is saved and loaded with the rest, and a scan too
    dark for an empty bed is refused."""
    from matforge.methods.flatbed.calibration import backlit_level
    from matforge.methods.flatbed.families import generate_material
    from matforge.methods.flatbed.scanners import backlit_scan, empty_backlit_scan

    scanner = SCANNERS["cis_portable"]
    plain = calibrate(_scan(scanner.replace(jpeg_quality=0)))
    assert plain.opacity_floor(torch.zeros(1, 3, 4, 4)) is None
    cal = backlit_level(plain, empty_backlit_scan(scanner, torch.Generator().manual_seed(3)))
    assert 0.8 < cal.backlit_white <= 1.0
    assert load_calibration(save_calibration(cal, tmp_path / "c.json")) == cal
    lace = generate_material("lace", 96, 10**6 + 50)
    floor = cal.opacity_floor(unsharpen(backlit_scan(lace, scanner, torch.Generator().manual_seed(4)), cal.sharpen))
    assert float(floor[lace.opacity < 0.1].mean()) < 0.05
    stone = generate_material("stone", 96, 10**6 + 4)
    opaque = cal.opacity_floor(unsharpen(backlit_scan(stone, scanner, torch.Generator().manual_seed(5)), cal.sharpen))
    assert float(opaque.mean()) > 0.97
    with pytest.raises(UserError, match="empty bed"):
        backlit_level(plain, torch.full((1, 3, 8, 8), 0.05))
