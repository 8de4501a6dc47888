"""A camera's tone curve from its photo of a grey scale: it undoes a phone-like shoulder, whatever the grey
scale's exposure, gives the highlight fit back its lobe, and bad files or requests get one line."""

from __future__ import annotations

import json

import cv2
import numpy as np
import OpenEXR
import pytest
import torch

from matforge.errors import UserError
from matforge.io.camera import RESPONSE_FILE, CameraResponse, fit_response, load_response, save_response
from matforge.io.images import read_photo_tensor
from matforge.materials.maps import MaterialMaps, linear_to_srgb, srgb_to_linear
from matforge.methods.heuristic import fit_highlight
from matforge.render.flash import PAPER
from matforge.simulation.photo import auto_exposure, flash_photo, grey_scale_light, shoulder_curve


def _file(linear: torch.Tensor, k: float, jpeg: int = 0, noise: float = 0.0, seed: int = 0) -> torch.Tensor:
    """``linear`` (1, 3, H, W) through noise, the shoulder, sRGB, 8 bits and JPEG: the file's values in [0, 1]."""
    x = (linear + noise * torch.randn(linear.shape, generator=torch.Generator().manual_seed(seed))).clamp(0, 1)
    rgb = (linear_to_srgb(shoulder_curve(x, k)) * 255).round().clamp(0, 255).byte()[0].permute(1, 2, 0).numpy()
    if jpeg:
        rgb = cv2.imdecode(cv2.imencode(".jpg", np.ascontiguousarray(rgb), [cv2.IMWRITE_JPEG_QUALITY, jpeg])[1],
                           cv2.IMREAD_COLOR)
    return torch.from_numpy(rgb.astype(np.float32) / 255).permute(2, 0, 1).unsqueeze(0)


def _grey_scale(white: float) -> torch.Tensor:
    """A Kodak Q-13 in even light, 20 steps of 24 px, its white step at ``white`` of the sensor's white."""
    return grey_scale_light(white=white, height=32, step_px=24)


def _ramp(k: float) -> tuple[torch.Tensor, torch.Tensor]:
    x = torch.linspace(0.03, 0.85, 120)
    return x, _file(x.view(1, 1, 1, -1).expand(1, 3, 1, -1), k)


@pytest.mark.parametrize("k", [1.0, 3.0])
def test_a_response_undoes_the_cameras_shoulder(k):
    """Fitted from a noisy JPEG of the grey scale, the response takes an 8-bit ramp through the same curve back to the
    light the curve's exact inverse gives its values, up to one gain (the exposure is unknown anyway): their ratio
    varies by less than 3% above 5% of white, where decoding the ramp as sRGB varies it by 25% or more."""
    response = fit_response(_file(_grey_scale(0.9), k, jpeg=90, noise=0.01))
    x, encoded = _ramp(k)
    y = srgb_to_linear(encoded[0, 1, 0])
    exact = y / (1.0 + k - k * y)
    lit = x >= 0.05

    def spread(ratio: torch.Tensor) -> float:
        return float(ratio[lit].max() / ratio[lit].min())

    assert spread(response.linearise(encoded)[0, 1, 0] / exact) < 1.03
    assert spread(y / exact) > 1.25


def test_the_grey_scales_exposure_does_not_matter():
    """A fixed curve of the sensor's value reads the same whatever the exposure: the grey scale photographed at half
    the light gives the same linear light, up to one gain, on the range both measured."""
    x, encoded = _ramp(1.0)
    bright = fit_response(_file(_grey_scale(0.9), 1.0, noise=0.005)).linearise(encoded)[0, 1, 0]
    dim = fit_response(_file(_grey_scale(0.45), 1.0, noise=0.005, seed=1)).linearise(encoded)[0, 1, 0]
    both = x < 0.4
    ratio = dim[both] / bright[both]
    assert float(ratio.max() / ratio.min()) < 1.04


def test_encode_inverts_linearise():
    response = fit_response(_file(_grey_scale(0.9), 1.0))
    v = torch.linspace(0.05, 1.0, 50).view(1, 1, 1, -1).expand(1, 3, 1, -1)
    assert torch.allclose(response.encode(response.linearise(v)), v, atol=1e-4)


def test_the_highlight_fit_gets_its_lobe_back():
    """A flash photo of a uniform glossy material through a strong shoulder (k = 3), decoded as sRGB, reads a lobe at
    a third of the linear photo's specular or less; linearised by the camera's response, within 25% of it."""
    ones = torch.ones(1, 1, 96, 96)
    maps = MaterialMaps(diffuse=torch.tensor([0.4, 0.3, 0.2]).view(1, 3, 1, 1) * ones, specular=0.04 * ones,
                        roughness=0.4 * ones, height=0.5 * ones)
    settings = auto_exposure(maps, PAPER)
    _, clean = flash_photo(maps, settings, noise_std=0.0)
    _, s_linear, _ = fit_highlight(clean, settings)
    encoded = _file(clean, 3.0, noise=0.005)
    _, s_srgb, _ = fit_highlight(srgb_to_linear(encoded), settings)
    response = fit_response(_file(_grey_scale(0.9), 3.0, noise=0.005, seed=1))
    _, s_camera, _ = fit_highlight(response.linearise(encoded), settings)
    assert s_srgb < s_linear / 3
    assert abs(s_camera - s_linear) < 0.25 * s_linear


def test_save_and_load(tmp_path):
    response = fit_response(_file(_grey_scale(0.9), 1.0))
    save_response(response, tmp_path / RESPONSE_FILE)
    assert load_response(tmp_path) == response == load_response(tmp_path / RESPONSE_FILE)
    assert json.loads((tmp_path / RESPONSE_FILE).read_text())["summary"]["gamma_top"] > 3.0


def test_bad_responses_get_one_line(tmp_path):
    with pytest.raises(UserError, match="calibrate-camera"):
        load_response(tmp_path / "missing.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "matforge-scanner-calibration/1"}))
    with pytest.raises(UserError, match="not a camera response"):
        load_response(tmp_path / "other.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(UserError, match="not a camera response"):
        load_response(tmp_path / "broken.json")
    with pytest.raises(UserError, match="rising"):
        CameraResponse(encoded=(0.1, 0.3, 0.2, 0.5), reflectance=(0.01, 0.1, 0.3, 0.9))
    with pytest.raises(UserError, match="do not get darker"):
        fit_response(torch.rand(1, 3, 32, 480, generator=torch.Generator().manual_seed(0)))


def test_read_photo_tensor_through_a_response(tmp_path):
    """A PNG goes through the response (``info["curve"]`` says so); with a colour curve too, or for a float file, a
    one-line error."""
    response = fit_response(_file(_grey_scale(0.9), 1.0))
    x, encoded = _ramp(1.0)
    rgb = (encoded[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), np.ascontiguousarray(np.repeat(rgb, 4, axis=0)[..., ::-1]))
    photo, info = read_photo_tensor(tmp_path / "a.png", response=response)
    assert info["curve"] == "camera" and info["camera_response"]["format"] == "matforge-camera-response/1"
    assert torch.allclose(photo[0, :, 0], response.linearise(encoded)[0, :, 0], atol=1e-5)
    with pytest.raises(UserError, match="give one of them"):
        read_photo_tensor(tmp_path / "a.png", curve="srgb", response=response)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {"RGB": np.full((8, 8, 3), 0.5, np.float32)}).write(str(tmp_path / "a.exr"))
    with pytest.raises(UserError, match="drop --camera"):
        read_photo_tensor(tmp_path / "a.exr", response=response)


def test_a_response_reads_the_cameras_sharpening_and_decode_undoes_it():
    """A camera that sharpens (an unsharp mask of amount 1, radius 1 px, on the encoded image, after its curve):
    the grey scale's edges give the amount within 0.15, an unsharpened camera's within 0.05 of 0; a photo of the
    same camera decodes, halos undone, to within a third of the error its curve alone leaves."""
    from kornia.filters import gaussian_blur2d

    def sharpened(linear: torch.Tensor, amount: float, seed: int) -> torch.Tensor:
        x = (linear + 0.005 * torch.randn(linear.shape, generator=torch.Generator().manual_seed(seed))).clamp(0, 1)
        encoded = linear_to_srgb(shoulder_curve(x, 1.0))
        encoded = encoded + amount * (encoded - gaussian_blur2d(encoded, (7, 7), (1.0, 1.0), border_type="reflect"))
        return (encoded.clamp(0, 1) * 255).round() / 255

    assert fit_response(sharpened(_grey_scale(0.9), 0.0, 0)).sharpen < 0.05
    response = fit_response(sharpened(_grey_scale(0.9), 1.0, 0))
    assert abs(response.sharpen - 1.0) < 0.15
    yy, xx = torch.meshgrid(torch.arange(64), torch.arange(64), indexing="ij")
    texture = (0.2 + 0.5 * ((yy // 3 + xx // 5) % 2)).float().view(1, 1, 64, 64).expand(1, 3, 64, 64)
    photo = sharpened(texture, 1.0, 1)
    curve_only = float((response.linearise(photo) - texture).abs().mean())
    assert float((response.decode(photo) - texture).abs().mean()) < curve_only / 3
