"""The Python API (matforge.api): its doctested example runs, and capture/scan give what the commands give."""

import doctest

import torch

import matforge
from matforge import api
from matforge.materials import procedural


def test_api_docstring_examples_run():
    """The module docstring's example (simulate, capture, render, export with a preset) runs as written."""
    result = doctest.testmod(api, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 8 and result.failed == 0


def test_capture_writes_a_folder_when_asked_and_scan_returns_thin_layer_maps(tmp_path):
    photo = matforge.simulate_photo(procedural.preset("red_bricks", 96), tmp_path / "photo.png")
    maps = matforge.capture(photo, tmp_path / "out", method="heuristic", formats=("png",))
    assert (tmp_path / "out" / "manifest.json").is_file() and maps.shape[1] == maps.shape[2]
    scanned = matforge.scan(torch.full((1, 3, 64, 64), 0.5), tta=False)
    assert scanned.opacity is not None and scanned.transmittance is not None
    assert isinstance(scanned, matforge.MaterialMaps)


def test_scan_takes_turned_scans():
    """``matforge.scan(turned=...)``: scans of the sample turned on the glass, as tensors, give maps of the first
    scan's size, with a back-lit scan too its opacity; without the lamp's side it says what is missing."""
    import pytest

    from matforge.errors import UserError
    from matforge.methods.flatbed.families import generate_material
    from matforge.methods.flatbed.scanners import SCANNERS, backlit_scan
    from matforge.methods.flatbed.turns import turned_scan

    maps = generate_material("bricks", 64, 10**6)
    scans = [turned_scan(maps, SCANNERS["ccd_archive"], k) for k in range(4)]
    out = matforge.scan(scans[0], lamp="above", turned=scans[1:], turns=[1, 2, 3], register=False, tta=False)
    assert out.normal.shape == (1, 3, 64, 64)
    back = backlit_scan(maps, SCANNERS["ccd_archive"])
    with_back = matforge.scan(scans[0], lamp="above", turned=scans[1:], turns=[1, 2, 3], register=False, tta=False,
                              backlit=back)
    assert with_back.opacity.shape == (1, 1, 64, 64) and not torch.equal(with_back.opacity, out.opacity)
    with pytest.raises(UserError, match="--lamp"):
        matforge.scan(scans[0], turned=scans[2:3], tta=False)
