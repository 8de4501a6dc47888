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
