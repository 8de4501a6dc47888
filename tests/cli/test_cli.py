"""The ``matforge`` command line: commands work end to end, and bad input gets one line and exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from matforge import __version__
from matforge.cli.main import app

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ex") / "example"
    r = invoke("example", "-o", out, "--size", "128", "--family", "stone")
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture(scope="module")
def heuristic_result(example, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cap") / "result"
    r = invoke("capture", example / "photo.png", "-o", out, "--method", "heuristic", "--scale", "1")
    assert r.exit_code == 0, r.output
    return out


def assert_one_line_error(result, *fragments: str) -> None:
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, result.output
    assert "Traceback" not in result.output
    for f in fragments:
        assert f in lines[0], lines[0]


def test_version():
    """--version prints the package version."""
    r = invoke("--version")
    assert r.exit_code == 0 and __version__ in r.output


@pytest.mark.parametrize("command", ["capture", "expand", "render", "export", "example", "view", "bench", "scan",
                                     "train-scan", "calibrate-camera"])
def test_help_everywhere(command):
    """Every command has --help."""
    r = invoke(command, "--help")
    assert r.exit_code == 0 and "Usage" in r.output


def test_example_writes_photo_and_truth(example):
    """`example` writes an 8-bit flash photo and a ground-truth map set with its manifest."""
    assert (example / "photo.png").is_file()
    manifest = json.loads((example / "truth" / "manifest.json").read_text())
    assert {f["map"] for f in manifest["files"]} >= {"diffuse", "specular", "roughness", "normal", "height"}


def test_heuristic_capture_writes_everything(heuristic_result):
    """A capture writes the map set, glTF, USD, preview, viewer, report and a manifest with the configuration."""
    for name in ("diffuse.png", "specular.png", "roughness.png", "normal_opengl.png", "height.png",
                 "gltf/material.gltf", "usd/material.usda", "preview.png", "viewer.html", "report.html"):
        assert (heuristic_result / name).is_file(), name
    manifest = json.loads((heuristic_result / "manifest.json").read_text())
    assert manifest["config"]["options"]["method"] == "heuristic"
    assert manifest["normal_convention"] == "opengl"
    assert not Path(str(heuristic_result) + ".partial").exists()


def test_existing_output_is_not_overwritten(heuristic_result, example):
    """A second capture into the same folder is refused without --force and leaves the result untouched."""
    before = (heuristic_result / "manifest.json").read_bytes()
    r = invoke("capture", example / "photo.png", "-o", heuristic_result, "--method", "heuristic", "--scale", "1")
    assert_one_line_error(r, "--force")
    assert (heuristic_result / "manifest.json").read_bytes() == before


def test_force_replaces(heuristic_result, example, tmp_path):
    """--force replaces a result completely (DirectX normals this time, labelled in the file name)."""
    out = tmp_path / "again"
    invoke("capture", example / "photo.png", "-o", out, "--method", "heuristic", "--scale", "1")
    r = invoke("capture", example / "photo.png", "-o", out, "--method", "heuristic", "--scale", "1",
               "--normal", "directx", "--force", "--formats", "png")
    assert r.exit_code == 0, r.output
    assert (out / "normal_directx.png").is_file() and not (out / "normal_opengl.png").exists()


def test_render_and_export_round_trip(heuristic_result, tmp_path):
    """`render` relights a result folder; `export` converts it to glTF and USD."""
    img = tmp_path / "relit.png"
    r = invoke("render", heuristic_result, "-o", img, "--light", "0.5,0.5,1.5")
    assert r.exit_code == 0, r.output
    assert np.asarray(Image.open(img)).shape[2] == 3
    r = invoke("export", heuristic_result, "-o", tmp_path / "exp", "--format", "gltf,usd")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "exp" / "gltf" / "material.gltf").is_file()


def _truncated_jpeg(path: Path) -> Path:
    rng = np.random.default_rng(0)
    Image.fromarray(rng.integers(0, 255, (256, 256, 3), dtype=np.uint8)).save(path, quality=90)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


@pytest.mark.parametrize("case", ["truncated_jpeg", "text_as_png", "tiny", "missing", "empty"])
def test_bad_photos_get_one_line(case, tmp_path):
    """Corrupt, fake, tiny, missing and empty photos: one line naming the problem, exit 2, no output folder."""
    if case == "truncated_jpeg":
        photo, hint = _truncated_jpeg(tmp_path / "cut.jpg"), "cut.jpg"
    elif case == "text_as_png":
        photo = tmp_path / "notes.png"
        photo.write_text("this is not an image\n")
        hint = "notes.png"
    elif case == "tiny":
        photo = tmp_path / "dot.png"
        Image.fromarray(np.zeros((1, 1, 3), np.uint8)).save(photo)
        hint = "1x1"
    elif case == "missing":
        photo, hint = tmp_path / "nope.jpg", "nope.jpg"
    else:
        photo = tmp_path / "empty.jpg"
        photo.write_bytes(b"")
        hint = "empty"
    out = tmp_path / "out"
    r = invoke("capture", photo, "-o", out, "--method", "heuristic", "--scale", "1")
    assert_one_line_error(r, hint)
    assert not out.exists() and not (tmp_path / "out.partial").exists()


@pytest.mark.parametrize("args,fragment", [
    (["--scale", "3"], "--scale"),
    (["--bits", "12"], "--bits"),
    (["--normal", "sideways"], "--normal"),
    (["--formats", "png,fbx"], "fbx"),
    (["--method", "magic"], "magic"),
    (["--preset", "turbo", "--method", "gan"], "turbo"),
    (["--preset-export", "unreal,cryengine"], "cryengine"),
    (["--name", "../escape"], "--name"),
    (["--displacement", "0.01", "--formats", "png,gltf"], "add usd"),
    (["--devices", "cuda:0"], "CUDA GPU"),
    (["--threads", "0"], "--threads"),
    (["--displacement", "3", "--formats", "png,usd"], "(0, 1]"),
    (["--chroma", "sharp"], "--chroma"),
    (["--fov", "wide"], "--fov"),
    (["--fov", "200"], "--fov"),
    (["--falloff", "quadratic"], "--falloff"),
    (["--falloff", "none", "--method", "gan"], "--falloff"),
])
def test_wrong_arguments(args, fragment, example, tmp_path):
    """Wrong option values are refused with one line that names the option."""
    r = invoke("capture", example / "photo.png", "-o", tmp_path / "o", *args)
    assert_one_line_error(r, fragment)


@pytest.mark.parametrize("args, fragment", [(["--falloff", "cone"], "--falloff"), (["--ambient", "-1"], "--ambient")])
def test_example_refuses_a_wrong_camera(args, fragment, tmp_path):
    """`matforge example`'s flash falloff and room light are checked before anything is written."""
    r = invoke("example", "-o", tmp_path / "ex", "--size", "64", *args)
    assert_one_line_error(r, fragment)
    assert not (tmp_path / "ex").exists()


def test_example_records_its_flashs_falloff(tmp_path):
    """The truth of ``example --falloff inverse_square`` records the camera that took its photo, falloff included."""
    assert invoke("example", "-o", tmp_path / "ex", "--size", "64", "--falloff", "inverse_square").exit_code == 0
    manifest = json.loads((tmp_path / "ex" / "truth" / "manifest.json").read_text())
    assert manifest["renderer"]["falloff"] == "inverse_square"
    assert manifest["config"]["falloff"] == "inverse_square"


def test_calibrate_camera_then_capture_through_it(example, tmp_path):
    """``example --shoulder --sharpen`` writes a phone-like photo and the same camera's grey scale;
    ``calibrate-camera`` writes the response and its plot, says its γ (steeper at the top: the shoulder) and reads
    the sharpening; ``capture --camera`` linearises
    through it (the manifest says so); with --curve as well, a missing response or a photo of no grey scale: one
    line."""
    phone = tmp_path / "phone"
    assert invoke("example", "-o", phone, "--size", "128", "--shoulder", "1", "--sharpen", "1").exit_code == 0
    r = invoke("calibrate-camera", phone / "grey_scale.png", "-o", tmp_path / "cam")
    assert r.exit_code == 0, r.output
    assert "in the mid-tones" in r.output
    assert 0.7 < json.loads((tmp_path / "cam" / "camera.json").read_text())["sharpen"] < 1.3
    assert (tmp_path / "cam" / "camera.json").is_file() and (tmp_path / "cam" / "curve.png").is_file()
    out = tmp_path / "out"
    r = invoke("capture", phone / "photo.png", "-o", out, "--method", "heuristic", "--scale", "1", "--formats",
               "png", "--camera", tmp_path / "cam")
    assert r.exit_code == 0, r.output
    photo = json.loads((out / "manifest.json").read_text())["config"]["photo"]
    assert photo["curve"] == "camera" and photo["camera_response"]["summary"]["gamma_top"] > 3.0
    r = invoke("capture", example / "photo.png", "-o", tmp_path / "o2", "--camera", tmp_path / "cam", "--curve",
               "srgb")
    assert_one_line_error(r, "give one")
    r = invoke("capture", example / "photo.png", "-o", tmp_path / "o3", "--camera", tmp_path / "nothing")
    assert_one_line_error(r, "calibrate-camera")
    r = invoke("calibrate-camera", example / "photo.png", "-o", tmp_path / "cam2")
    assert_one_line_error(r, "do not get darker")


def test_a_camera_photo_without_a_response_gets_a_hint(example, tmp_path):
    """A JPEG whose EXIF names its camera, decoded as sRGB, gets a note pointing at `calibrate-camera` (the
    manifest keeps the camera's name); the same pixels without the tags get none."""
    image = Image.open(example / "photo.png").convert("RGB")
    exif = Image.Exif()
    exif[0x010F], exif[0x0110] = "Phonemaker", "Model 7"
    image.save(tmp_path / "tagged.jpg", quality=95, exif=exif)
    image.save(tmp_path / "plain.jpg", quality=95)
    r = invoke("capture", tmp_path / "tagged.jpg", "-o", tmp_path / "a", "--method", "heuristic", "--scale", "1",
               "--formats", "png")
    assert r.exit_code == 0 and "(Phonemaker Model 7)" in r.output and "calibrate-camera" in r.output, r.output
    photo = json.loads((tmp_path / "a" / "manifest.json").read_text())["config"]["photo"]
    assert photo["exif_camera"] == "Phonemaker Model 7"
    r = invoke("capture", tmp_path / "plain.jpg", "-o", tmp_path / "b", "--method", "heuristic", "--scale", "1",
               "--formats", "png")
    assert r.exit_code == 0 and "calibrate-camera" not in r.output, r.output


def test_the_field_of_view_comes_from_the_exif_unless_given(example, tmp_path):
    """``--fov auto`` (the default) reads a phone JPEG's 35 mm equivalent focal length (26 mm on a square frame:
    60.9° across), says so, and renders the prepared photo with it (narrowed by the crop around the highlight);
    ``--fov`` overrides it; a photo without EXIF, and the GAN's paper preset, take the paper's 66°."""
    from matforge.pipeline import CaptureOptions

    image = Image.open(example / "photo.png").convert("RGB")
    exif = Image.Exif()
    exif.get_ifd(0x8769).update({0xA405: 26, 0xA002: 3000, 0xA003: 3000})
    image.save(tmp_path / "phone.jpg", quality=95, exif=exif)
    args = ("--method", "heuristic", "--scale", "1", "--formats", "png")
    r = invoke("capture", tmp_path / "phone.jpg", "-o", tmp_path / "a", *args)
    assert r.exit_code == 0 and "field of view 60.9°" in r.output, r.output
    config = json.loads((tmp_path / "a" / "manifest.json").read_text())["config"]
    assert config["photo"]["fov"]["deg"] == pytest.approx(60.9, abs=0.05) and "EXIF" in config["photo"]["fov"]["source"]
    assert config["prepare"]["fov_deg"] <= config["photo"]["fov"]["deg"]
    exif.get_ifd(0x8769).update({0xA002: 4000})   # shot at 4:3, cropped square since
    image.save(tmp_path / "cropped.jpg", quality=95, exif=exif)
    r = invoke("capture", tmp_path / "cropped.jpg", "-o", tmp_path / "d", *args)
    assert r.exit_code == 0 and "cropped since" in r.output and "field of view 66.0°" in r.output, r.output
    r = invoke("capture", tmp_path / "phone.jpg", "-o", tmp_path / "b", "--fov", "40", *args)
    assert r.exit_code == 0 and "field of view" not in r.output, r.output
    assert json.loads((tmp_path / "b" / "manifest.json").read_text())["config"]["photo"]["fov"] == {
        "deg": 40.0, "source": "--fov"}
    r = invoke("capture", example / "photo.png", "-o", tmp_path / "c", *args)
    assert json.loads((tmp_path / "c" / "manifest.json").read_text())["config"]["photo"]["fov"]["deg"] == 66.0
    assert CaptureOptions(method="gan", preset="paper").photo_fov(tmp_path / "phone.jpg", 128, 128)[0] == 66.0


def test_the_flashs_falloff_is_fitted_unless_given(example, tmp_path):
    """``--falloff auto`` (the default) fits the falloff to the photo (the example's light has none: a cone exponent
    near −2) and renders the result with it; ``--falloff inverse_square`` is taken as given."""
    from matforge.methods.heuristic import falloff_settings
    from matforge.render.flash import PAPER

    args = ("--method", "heuristic", "--scale", "1", "--formats", "png")
    assert invoke("capture", example / "photo.png", "-o", tmp_path / "a", *args).exit_code == 0
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    fitted = manifest["config"]["falloff"]
    assert fitted["source"] == "fitted" and -2.0 <= fitted["cone_exponent"] <= 0.0, fitted
    assert manifest["renderer"]["falloff"] == falloff_settings(PAPER, fitted["cone_exponent"]).falloff
    r = invoke("capture", example / "photo.png", "-o", tmp_path / "b", "--falloff", "inverse_square", *args)
    assert r.exit_code == 0, r.output
    manifest = json.loads((tmp_path / "b" / "manifest.json").read_text())
    assert manifest["config"]["falloff"] == {"falloff": "inverse_square", "source": "--falloff"}
    assert manifest["renderer"]["falloff"] == "inverse_square"


def test_batch_with_a_corrupt_photo(example, tmp_path):
    """A folder of three photos, one corrupt: two results, one failure line, exit 1; a re-run skips the two."""
    folder = tmp_path / "photos"
    folder.mkdir()
    for name in ("a.png", "b.png"):
        (folder / name).write_bytes((example / "photo.png").read_bytes())
    _truncated_jpeg(folder / "c.jpg")
    out = tmp_path / "batch"
    r = invoke("capture", folder, "-o", out, "--method", "heuristic", "--scale", "1", "--formats", "png")
    assert r.exit_code == 1, r.output
    assert (out / "a" / "manifest.json").is_file() and (out / "b" / "manifest.json").is_file()
    assert not (out / "c").exists()
    assert sum("failed: c.jpg" in ln for ln in r.output.splitlines()) == 1
    stamp = (out / "a" / "manifest.json").stat().st_mtime_ns
    r = invoke("capture", folder, "-o", out, "--method", "heuristic", "--scale", "1", "--formats", "png")
    assert r.exit_code == 1 and r.output.count("skipped") == 2
    assert (out / "a" / "manifest.json").stat().st_mtime_ns == stamp


def test_real_entry_point_has_no_traceback(tmp_path):
    """The installed `matforge` script itself exits 2 with one line for a missing photo."""
    exe = Path(sys.executable).with_name("matforge")
    r = subprocess.run([str(exe), "capture", str(tmp_path / "missing.jpg"), "-o", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_jobs_on_a_cpu_run_one_at_a_time(example, tmp_path):
    """--jobs 2 without two GPUs says so and still captures every photo (one at a time)."""
    folder = tmp_path / "photos"
    folder.mkdir()
    for name in ("a.png", "b.png"):
        (folder / name).write_bytes((example / "photo.png").read_bytes())
    out = tmp_path / "batch"
    r = invoke("capture", folder, "-o", out, "--method", "heuristic", "--scale", "1", "--formats", "png",
               "--jobs", "2")
    assert r.exit_code == 0, r.output
    assert "one at a time" in r.output
    assert (out / "a" / "manifest.json").is_file() and (out / "b" / "manifest.json").is_file()


def test_batch_is_sharded_across_launcher_processes(example, tmp_path, monkeypatch):
    """Under torchrun (RANK, WORLD_SIZE), each process captures every WORLD_SIZE-th photo from its RANK on."""
    folder = tmp_path / "photos"
    folder.mkdir()
    for name in ("a.png", "b.png", "c.png"):
        (folder / name).write_bytes((example / "photo.png").read_bytes())
    out = tmp_path / "batch"
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "1")
    r = invoke("capture", folder, "-o", out, "--method", "heuristic", "--formats", "png")
    assert r.exit_code == 0, r.output
    assert "process 2 of 2" in r.output
    assert sorted(p.name for p in out.iterdir()) == ["b"]
    monkeypatch.setenv("RANK", "0")
    r = invoke("capture", folder, "-o", out, "--method", "heuristic", "--formats", "png")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == ["a", "b", "c"]


def test_batch_devices_use_one_worker_per_gpu(monkeypatch):
    """With several CUDA GPUs, --jobs N gives one worker per device (at most N)."""
    import torch

    from matforge.cli.main import _batch_devices

    monkeypatch.setattr(torch.cuda, "device_count", lambda: 4)
    assert _batch_devices(2, "auto") == ["cuda:0", "cuda:1"]
    assert _batch_devices(8, "cuda") == ["cuda:0", "cuda:1", "cuda:2", "cuda:3"]
    assert _batch_devices(1, "auto") == [None]
    assert _batch_devices(4, "cpu") == [None]


@pytest.fixture(scope="module")
def gan_result(tmp_path_factory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("gan")
    r = invoke("example", "-o", base / "ex", "--size", "320", "--family", "leather")
    assert r.exit_code == 0, r.output
    out = base / "result"
    r = invoke("capture", base / "ex" / "photo.png", "-o", out, "--method", "gan", "--iterations", "2",
               "--formats", "png")
    assert r.exit_code == 0, r.output
    return base / "ex" / "photo.png", out


def test_gan_capture_writes_2x_maps_and_a_reusable_model(gan_result, tmp_path):
    """The GAN capture (fast preset) writes square maps at 2x the prepared photo's short side, the model, its
    training curves and the full training configuration; `expand` reuses the model at --scale 4."""
    photo, out = gan_result
    manifest = json.loads((out / "manifest.json").read_text())
    prepared = manifest["config"]["prepare"]["output_size"]
    side = 2 * min(prepared)
    assert np.asarray(Image.open(out / "roughness.png")).shape[:2] == (side, side)
    assert manifest["config"]["size"]["enlarge"] == "upscale"
    assert manifest["config"]["gan"]["iterations"] == 2 and manifest["config"]["gan"]["guide"] == "heuristic"
    for name in ("model/model.safetensors", "model/model.json", "model/training_curves.png", "report.html"):
        assert (out / name).is_file(), name
    r = invoke("expand", out, photo, "-o", tmp_path / "x4", "--scale", "4")
    assert r.exit_code == 0, r.output
    side = np.asarray(Image.open(tmp_path / "x4" / "diffuse.png")).shape[:2]
    assert side == (4 * 320, 4 * 320)
    assert (tmp_path / "x4" / "viewer.html").is_file() and (tmp_path / "x4" / "report.html").is_file()
    # a photo through a camera's measured tone curve (`expand --camera`, as `capture --camera`)
    assert invoke("example", "-o", tmp_path / "phone", "--size", "64", "--shoulder", "1").exit_code == 0
    assert invoke("calibrate-camera", tmp_path / "phone" / "grey_scale.png", "-o", tmp_path / "cam").exit_code == 0
    r = invoke("expand", out, photo, "-o", tmp_path / "x2", "--scale", "2", "--camera", tmp_path / "cam")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "x2" / "manifest.json").read_text())["config"]["photo"]["curve"] == "camera"


def test_gan_photo_too_small_for_the_tiles(example, tmp_path):
    """A photo smaller than twice the paper preset's candidate tile is refused with one line naming the minimum
    (the paper's tiles are part of the method); no output or staging folder is left behind."""
    out = tmp_path / "o"
    r = invoke("capture", example / "photo.png", "-o", out, "--method", "gan", "--preset", "paper", "--iterations", "1")
    assert_one_line_error(r, "need at least 512 px", "border 0.37")
    assert not out.exists() and not (tmp_path / "o.partial").exists()


def test_relief_option_sets_the_normal_strength(example, tmp_path):
    """--relief 0 gives flat normals with the heuristic method and is recorded; the paper preset (no base)
    and out-of-range values are one-line errors."""
    from matforge.io.images import read_image

    out = tmp_path / "flat"
    r = invoke("capture", example / "photo.png", "-o", out, "--method", "heuristic", "--scale", "1", "--relief", "0")
    assert r.exit_code == 0, r.output
    normal, _ = read_image(out / "normal_opengl.png")
    assert float(abs(normal[..., 0] - 0.5).max()) < 0.01 and float(abs(normal[..., 1] - 0.5).max()) < 0.01
    assert json.loads((out / "manifest.json").read_text())["config"]["options"]["relief"] == 0.0
    assert_one_line_error(invoke("capture", example / "photo.png", "-o", tmp_path / "p", "--method", "gan",
                                 "--preset", "paper", "--relief", "1"), "--relief", "paper")
    assert_one_line_error(invoke("capture", example / "photo.png", "-o", tmp_path / "n", "--relief", "-1"), "--relief")


def test_relief_option_reaches_the_fast_preset_base():
    from matforge.pipeline import CaptureOptions, gan_config

    assert gan_config(CaptureOptions(relief=1.0)).network.base_relief == 1.0
    assert gan_config(CaptureOptions()).network.base_relief == 0.5


# ---------------------------------------------------------------------------------------------
# the default capture (stationary), sizes and tiling
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def stationary_result(example, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stationary") / "r"
    r = invoke("capture", example / "photo.png", "-o", out, "--iterations", "5", "--formats", "png")
    assert r.exit_code == 0, r.output
    return out


def test_default_capture_is_stationary_square_and_scored(stationary_result):
    manifest = json.loads((stationary_result / "manifest.json").read_text())
    config = manifest["config"]
    assert config["options"]["method"] == "stationary"
    side = 2 * min(config["prepare"]["output_size"])
    assert np.asarray(Image.open(stationary_result / "roughness.png")).shape[:2] == (side, side)
    assert config["size"] == {"enlarge": "upscale", "scale": 2, "output_size": side, "tileable": False,
                              "meaning": "the photo's own layout with more pixels"}
    scores = config["scores"]["result"]
    assert {"imprint/diffuse/contrast", "imprint/height/mean", "seam/normal"} <= set(scores)
    assert "imprint/max" in config["scores"]["photo_size"]
    # the fitted weights of the specular's and the roughness's features are on record
    weights = config["stationary_result"]["brdf_detail"]
    assert all(len(weights[k]) == 2 and any(w != 0.0 for w in weights[k]) for k in ("specular", "roughness"))
    page = (stationary_result / "report.html").read_text()
    assert "Flash imprint and seams" in page and "imprint_profiles" in page


def test_tileable_output_of_the_asked_size(example, tmp_path):
    from matforge.eval.metrics import seam_scores
    from matforge.io.mapset import read_map_set

    out = tmp_path / "t"
    r = invoke("capture", example / "photo.png", "-o", out, "--iterations", "3", "--formats", "png", "--tileable",
               "--output-size", "128")
    assert r.exit_code == 0, r.output
    maps, _ = read_map_set(out)
    assert maps.shape == (1, 128, 128)
    assert max(seam_scores(maps).values()) <= 1.1


def test_every_method_works_with_the_defaults(example, tmp_path):
    r = invoke("capture", example / "photo.png", "-o", tmp_path / "h", "--method", "heuristic", "--formats", "png")
    assert r.exit_code == 0, r.output
    r = invoke("capture", example / "photo.png", "-o", tmp_path / "s", "--iterations", "2", "--formats", "png",
               "--enlarge", "synthesis")
    assert r.exit_code == 0, r.output
    config = json.loads((tmp_path / "s" / "manifest.json").read_text())["config"]
    side = config["size"]["output_size"]
    assert side & (side - 1) == 0 and config["size"]["enlarge"] == "synthesis"


@pytest.mark.parametrize("args, fragment", [
    (["--method", "gan", "--enlarge", "synthesis"], "--enlarge"),
    (["--enlarge", "stretch"], "--enlarge"),
    (["--output-size", "10"], "--output-size"),
    (["--iterations", "0"], "--iterations"),
])
def test_size_options_are_checked(args, fragment, example, tmp_path):
    assert_one_line_error(invoke("capture", example / "photo.png", "-o", tmp_path / "x", *args), fragment)


def test_without_usd_core_the_defaults_leave_usd_out_and_asking_for_it_is_one_line(example, tmp_path, monkeypatch):
    import matforge.export.usd as usd

    monkeypatch.setattr(usd, "usd_available", lambda: False)
    r = invoke("capture", example / "photo.png", "-o", tmp_path / "a", "--method", "heuristic")
    assert r.exit_code == 0, r.output
    assert not (tmp_path / "a" / "usd").exists() and (tmp_path / "a" / "gltf" / "material.gltf").is_file()
    assert_one_line_error(invoke("capture", example / "photo.png", "-o", tmp_path / "b", "--formats", "usd"),
                          "matforge[usd]")
    assert not (tmp_path / "b").exists()


def test_doctor_and_module_entry_point():
    r = invoke("doctor")
    assert r.exit_code == 0 and "torch" in r.output and "usd-core" in r.output and "devices: cpu" in r.output
    out = subprocess.run([sys.executable, "-m", "matforge", "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "capture" in out.stdout


def test_a_matte_photo_is_centred_and_the_capture_says_so(tmp_path):
    r = invoke("example", "-o", tmp_path / "ex", "--size", "128", "--family", "fabric", "--seed", "7")
    assert r.exit_code == 0, r.output
    r = invoke("capture", tmp_path / "ex" / "photo.png", "-o", tmp_path / "o", "--method", "heuristic",
               "--formats", "png")
    assert r.exit_code == 0, r.output
    assert "no flash highlight stands out" in r.output
    prepare = json.loads((tmp_path / "o" / "manifest.json").read_text())["config"]["prepare"]
    assert prepare["highlight_stands_out"] is False and prepare["highlight"] == {"row": 63, "col": 63}


def test_an_interrupted_stationary_capture_leaves_nothing(example, tmp_path, monkeypatch):
    import matforge.methods.stationary as stationary

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(stationary, "stationary_maps", interrupted)
    out = tmp_path / "o"
    r = invoke("capture", example / "photo.png", "-o", out)
    assert r.exit_code == 130 and "interrupted" in r.output and "Traceback" not in r.output
    assert not out.exists() and not (tmp_path / "o.partial").exists()


def test_output_size_names_and_presets_reach_every_format(example, tmp_path):
    """--output-size 2048 gives 2048x2048 maps in the map set (PNG, TIFF, JPEG, EXR), the glTF, the GLB, the USD and
    the presets (two here: every preset's layout is checked in tests/export/test_presets.py); --name prefixes them all."""
    import pygltflib

    from matforge.io.images import read_image

    out = tmp_path / "big"
    r = invoke("capture", example / "photo.png", "-o", out, "--method", "heuristic", "--output-size", "2048",
               "--name", "stone_01", "--formats", "png,exr,tiff,jpeg,gltf,glb,usd",
               "--preset-export", "unreal,unity-hdrp")
    assert r.exit_code == 0, r.output
    manifest = json.loads((out / "manifest.json").read_text())
    images = [e for e in manifest["files"] if e["format"] in ("png", "exr", "tiff", "jpeg") and e["map"] != "preview"]
    assert len(images) > 35
    for e in images:
        assert Path(e["file"]).name.startswith("stone_01_"), e["file"]
        assert read_image(out / e["file"])[0].shape[:2] == (2048, 2048), e["file"]
    glb = pygltflib.GLTF2().load(str(out / "stone_01.glb"))
    assert len(glb.images) == 4 and glb.binary_blob() is not None
    assert {p.name for p in (out / "usd").iterdir()} >= {"stone_01.usda", "stone_01_diffuse.png"}


def test_export_command_squares_and_presets_an_existing_result(heuristic_result, tmp_path):
    """matforge export --output-size crops the largest centred square, resamples it and says so in the manifest."""
    from matforge.io.images import read_image

    out = tmp_path / "engine"
    r = invoke("export", heuristic_result, "-o", out, "--format", "png", "--output-size", "256",
               "--preset-export", "unreal", "--name", "rock")
    assert r.exit_code == 0, r.output
    assert read_image(out / "unreal" / "rock_ORM.png")[0].shape[:2] == (256, 256)
    config = json.loads((out / "manifest.json").read_text())["config"]
    assert config["output_size"]["size"] == 256 and "square" in config["output_size"]["how"]


def test_every_command_result_opens_in_the_viewer(heuristic_result, example, tmp_path):
    """capture, export, scan (and expand, in the GAN test) all leave a manifest, viewer.html and report.html, so
    `matforge view` opens any result folder; the viewer's server accepts each."""
    from matforge.viewer.server import make_server

    scan_png = tmp_path / "scan.png"
    Image.fromarray((np.random.default_rng(0).random((96, 96, 3)) * 255).astype("uint8")).save(scan_png)
    r = invoke("scan", scan_png, "-o", tmp_path / "scanned", "--no-tta")
    assert r.exit_code == 0, r.output
    r = invoke("export", heuristic_result, "-o", tmp_path / "exported", "--format", "png")
    assert r.exit_code == 0, r.output
    for folder in (heuristic_result, tmp_path / "exported", tmp_path / "scanned"):
        assert all((folder / f).is_file() for f in ("manifest.json", "viewer.html", "report.html")), folder
        server = make_server(folder)
        server.server_close()


def test_train_relief_takes_several_texture_sets(tmp_path):
    """`train-relief --texture-set A --texture-set B` trains on both folders' sets, and says so in its history."""
    import cv2

    from matforge.materials.maps import encode_normal
    from matforge.materials.procedural import preset

    maps = preset("brown_leather", 64, seed=0)
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        for suffix, rgb in (("", maps.diffuse.clamp(0, 1)), ("_n", encode_normal(maps.normal))):
            cv2.imwrite(str(tmp_path / folder / f"{folder}{suffix}.png"),
                        (rgb[0].permute(1, 2, 0).numpy()[..., ::-1] * 255).round().astype(np.uint8))
    run = tmp_path / "run"
    r = invoke("train-relief", "-o", run, "--texture-set", tmp_path / "a", "--texture-set", tmp_path / "b",
               "--steps", "1", "--materials", "2", "--widths", "4,8", "--batch", "2", "--threads", "1")
    assert r.exit_code == 0, r.output
    history = json.loads((run / "history.json").read_text())
    assert history["textures"] == [str((tmp_path / "a").resolve()), str((tmp_path / "b").resolve())]


def test_relief_options_refuse_bad_values(example, tmp_path):
    """An unknown --relief-prior, a --texture-set that is no folder, and a --relief-model that is missing, not a
    relief model or unused get one line and exit 2, and nothing is written."""
    out = tmp_path / "cap"
    r = invoke("capture", example / "photo.png", "-o", out, "--relief-prior", "magic", "--iterations", "1")
    assert_one_line_error(r, "relief prior")
    assert not out.exists()
    run = tmp_path / "run"
    r = invoke("train-relief", "-o", run, "--texture-set", tmp_path / "missing", "--steps", "1")
    assert_one_line_error(r, "no such folder")
    assert not run.exists()
    for widths, message in (("16,x", "channel counts"), ("0,8", "widths must be positive")):
        r = invoke("train-relief", "-o", run, "--widths", widths, "--steps", "1")
        assert_one_line_error(r, message)
        assert not run.exists()
    for extra, message in ((("--relief-model", tmp_path / "none.safetensors"), "no such file"),
                           (("--relief-model", example / "photo.png", "--method", "heuristic"), "--method stationary"),
                           (("--relief-model", example / "photo.png", "--relief-prior", "heuristic"), "does not use"),
                           (("--relief-model", example / "photo.png"), "relief model")):
        r = invoke("capture", example / "photo.png", "-o", out, "--iterations", "1", *extra)
        assert_one_line_error(r, message)
        assert not out.exists()


def test_the_paper_preset_reads_a_jpeg_as_the_papers_code_does():
    """``--chroma auto`` restores a JPEG's subsampled chroma (guided), except for the GAN's paper preset, which is
    kept exact: the decoder's interpolation, as the paper's code reads photos."""
    from matforge.pipeline import CaptureOptions

    assert CaptureOptions().photo_chroma() == "guided"
    assert CaptureOptions(method="gan", preset="fast").photo_chroma() == "guided"
    assert CaptureOptions(method="gan", preset="paper").photo_chroma() == "decoded"
    assert CaptureOptions(method="gan", preset="paper", chroma="guided").photo_chroma() == "guided"
