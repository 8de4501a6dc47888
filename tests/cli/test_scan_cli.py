"""``matforge scan`` with the shipped model: maps, uncertainty and manifest from a simulated scan with holes, and
bad input answered with one line and exit code 2."""

from __future__ import annotations

import json

import pytest
import torch
from typer.testing import CliRunner

from matforge.cli.main import app
from matforge.io.images import read_image, write_png
from matforge.methods.flatbed.families import generate_material
from matforge.methods.flatbed.model_io import SHIPPED_LAMP_MODEL, SHIPPED_MODEL
from matforge.methods.flatbed.infer import read_scan
from matforge.methods.flatbed.scanners import directional_scan, estimate_sharpening, random_scanner

runner = CliRunner()

#: benchmarks/bench_flatbed.py draws held-out materials from this seed on; the shipped model never saw them.
HELD_OUT_SEED = 10**6


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def assert_one_line_error(result, *fragments: str) -> None:
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in result.output, result.output
    assert all(f in lines[0] for f in fragments), lines[0]


@pytest.fixture(scope="module")
def lace(tmp_path_factory):
    """A simulated 128 px scan of an unseen lace (holes where its opacity is 0), and its true opacity."""
    torch.set_num_threads(1)
    maps = generate_material("lace", 128, HELD_OUT_SEED + 7)
    scan = directional_scan(maps, random_scanner(torch.Generator().manual_seed(HELD_OUT_SEED + 7)))
    path = tmp_path_factory.mktemp("scan") / "lace.png"
    write_png(path, scan[0], bits=16)
    return path, maps.opacity[0, 0]


@pytest.fixture(scope="module")
def result(lace, tmp_path_factory):
    out = tmp_path_factory.mktemp("res") / "lace"
    r = invoke("scan", lace[0], "-o", out, "--formats", "png,gltf")
    assert r.exit_code == 0, r.output
    return out


def test_scan_writes_maps_uncertainty_and_manifest(result):
    """Without --model the shipped model runs: the six maps, the delit image, the five uncertainty maps, a glTF and
    a manifest that names the shipped model by path and SHA-256."""
    manifest = json.loads((result / "manifest.json").read_text())
    files = {f["map"] for f in manifest["files"]}
    assert {"diffuse", "normal", "specular", "roughness", "opacity", "transmittance"} <= files
    aux = {a["file"] for a in manifest["auxiliary"]}
    assert aux == {"delit.png"} | {f"uncertainty_{m}.png" for m in
                                    ("normal", "specular", "roughness", "opacity", "transmittance")}
    assert all((result / f).is_file() for f in aux) and list(result.rglob("*.gltf"))
    model = manifest["config"]["model"]
    assert model["shipped"] and model["path"] == str(SHIPPED_MODEL) and len(model["sha256"]) == 64


def test_holes_are_less_opaque_than_threads(result, lace):
    """Where the lace has holes (true opacity < 0.1) the estimated opacity is lower than on its threads (> 0.8)."""
    truth = lace[1]
    files = json.loads((result / "manifest.json").read_text())["files"]
    name = next(f["file"] for f in files if f["map"] == "opacity" and f["format"] == "png" and "/" not in f["file"])
    opacity, _ = read_image(result / name)
    estimated = torch.from_numpy(opacity[..., 0])
    holes, threads = estimated[truth < 0.1].mean(), estimated[truth > 0.8].mean()
    assert (truth < 0.1).sum() > 100 and (truth > 0.8).sum() > 100
    assert holes < threads - 0.2, (float(holes), float(threads))


def test_unsharpen_is_applied_and_recorded(tmp_path, lace):
    """``--unsharpen`` changes what the model sees (the scanner's unsharp mask undone) and the manifest says so."""
    outs = {}
    for amount in ("0", "0.6"):
        outs[amount] = tmp_path / f"u{amount}"
        r = invoke("scan", lace[0], "-o", outs[amount], "--no-tta", "--unsharpen", amount)
        assert r.exit_code == 0, r.output
    manifest = json.loads((outs["0.6"] / "manifest.json").read_text())
    assert manifest["config"]["unsharpen"] == 0.6 and manifest["config"]["unsharpen_amount"] == 0.6
    delit = {k: torch.from_numpy(read_image(o / "delit.png")[0]) for k, o in outs.items()}
    assert (delit["0.6"] - delit["0"]).abs().mean() > 1e-3


def test_unsharpen_auto_records_the_estimated_amount(tmp_path, lace):
    """``--unsharpen auto`` undoes the amount :func:`estimate_sharpening` reads from the scan as the command reads it,
    and the manifest records both "auto" and that amount."""
    out = tmp_path / "auto"
    r = invoke("scan", lace[0], "-o", out, "--no-tta", "--unsharpen", "auto")
    assert r.exit_code == 0, r.output
    config = json.loads((out / "manifest.json").read_text())["config"]
    assert config["unsharpen"] == "auto"
    assert config["unsharpen_amount"] == pytest.approx(estimate_sharpening(read_scan(lace[0], 2.2)[0]))


def test_lamp_picks_the_model_shipped_for_a_told_lamp(tmp_path, lace):
    """``--lamp below`` without ``--model`` runs the shipped model for a told lamp, and the manifest says so."""
    out = tmp_path / "lamp"
    r = invoke("scan", lace[0], "-o", out, "--lamp", "below")
    assert r.exit_code == 0, r.output
    config = json.loads((out / "manifest.json").read_text())["config"]
    assert config["lamp"] == "below" and config["lamp_above_model"]
    assert config["model"]["shipped"] and config["model"]["path"] == str(SHIPPED_LAMP_MODEL)
    assert config["albedo"] == "auto" and config["albedo_source"] == "deshaded"


def test_albedo_delit_gives_the_delighting_networks_albedo(tmp_path, lace):
    """``--albedo delit`` (the supplementary's albedo) is recorded as asked and used; without ``--lamp`` the
    default is the scan's own albedo."""
    out = tmp_path / "delit"
    r = invoke("scan", lace[0], "-o", out, "--no-tta", "--albedo", "delit")
    assert r.exit_code == 0, r.output
    config = json.loads((out / "manifest.json").read_text())["config"]
    assert config["albedo"] == "delit" and config["albedo_source"] == "delit"
    r = invoke("scan", lace[0], "-o", tmp_path / "auto", "--no-tta")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "auto" / "manifest.json").read_text())["config"]["albedo_source"] == "scan"


def test_bad_input_is_one_line(tmp_path, lace, result):
    """A missing scan, a corrupt file, a bad --precision, --tile or --unsharpen (negative, NaN, a word other than auto),
    an existing result without --force: one line, exit code 2."""
    assert_one_line_error(invoke("scan", tmp_path / "nope.png", "-o", tmp_path / "a"), "not found")
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    assert_one_line_error(invoke("scan", corrupt, "-o", tmp_path / "b"), "corrupt.png")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "c", "--precision", "fp8"), "--precision")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "d", "--tile", "32"), "--tile")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "e", "--unsharpen", "-1"), "--unsharpen")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "f", "--lamp", "left"), "--lamp", "above or below")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "f", "--albedo", "relit"), "--albedo")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "f", "--albedo", "deshaded"), "--albedo", "--lamp")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "f", "--unsharpen", "nan"), "--unsharpen")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "g", "--unsharpen", "sharp"), "--unsharpen", "auto")
    assert_one_line_error(invoke("scan", lace[0], "-o", result), "--force")


def test_train_scan_and_its_hidden_old_name():
    """Training is `matforge train-scan` (listed in --help, with the ship preset); the old name `train-flatbed`
    still runs the same command but is not listed."""
    listing = invoke("--help").output
    assert "train-scan" in listing and "train-flatbed" not in listing
    for name in ("train-scan", "train-flatbed"):
        r = invoke(name, "--help")
        assert r.exit_code == 0 and "ship" in r.output


@pytest.fixture(scope="module")
def grey_scale(tmp_path_factory):
    """A lossless scan of the grey scale by the scanner that scanned ``lace``."""
    from matforge.methods.flatbed.calibration import grey_scale_maps

    scanner = random_scanner(torch.Generator().manual_seed(HELD_OUT_SEED + 7)).replace(jpeg_quality=0)
    scan = directional_scan(grey_scale_maps(48, 640), scanner, gen=torch.Generator().manual_seed(1))
    path = tmp_path_factory.mktemp("grey") / "grey.png"
    write_png(path, scan[0], bits=16)
    return path, scanner


def test_calibrate_scanner_then_scan_with_it(tmp_path, lace, grey_scale):
    """``calibrate-scanner`` writes the calibration and its curves' plot and prints its summary; ``scan
    --calibration`` (its folder) undoes the sharpening it measured and records it in the manifest; the albedo
    differs from the uncalibrated scan's."""
    cal_dir = tmp_path / "scanner"
    r = invoke("calibrate-scanner", grey_scale[0], "-o", cal_dir)
    assert r.exit_code == 0, r.output
    assert "tone curve" in r.output and "sharpening" in r.output
    assert (cal_dir / "calibration.json").is_file() and (cal_dir / "curves.png").is_file()
    out = tmp_path / "calibrated"
    r = invoke("scan", lace[0], "-o", out, "--no-tta", "--calibration", cal_dir)
    assert r.exit_code == 0, r.output
    config = json.loads((out / "manifest.json").read_text())["config"]
    saved = json.loads((cal_dir / "calibration.json").read_text())
    assert config["calibration"]["encoded"] == saved["encoded"]
    assert config["unsharpen_amount"] == saved["sharpen"]
    plain = tmp_path / "plain"
    assert invoke("scan", lace[0], "-o", plain, "--no-tta").exit_code == 0
    a, _ = read_image(out / "diffuse.png")
    b, _ = read_image(plain / "diffuse.png")
    assert abs(a - b).mean() > 1e-3


def test_calibration_bad_input_is_one_line(tmp_path, lace, grey_scale):
    """A JPEG grey scale, a material scan given as a grey scale, bad --densities, an existing calibration without
    --force, a missing or foreign calibration, and --calibration with --unsharpen: one line, exit code 2."""
    import cv2

    jpeg = tmp_path / "grey.jpg"
    image, _ = read_image(grey_scale[0])
    cv2.imwrite(str(jpeg), (image[..., ::-1] * 255).astype("uint8"))
    assert_one_line_error(invoke("calibrate-scanner", jpeg, "-o", tmp_path / "a"), "JPEG", "PNG or TIFF")
    assert_one_line_error(invoke("calibrate-scanner", lace[0], "-o", tmp_path / "b"), "crop")
    assert_one_line_error(invoke("calibrate-scanner", grey_scale[0], "-o", tmp_path / "c", "--densities", "0.1,x"),
                          "--densities")
    done = tmp_path / "done"
    assert invoke("calibrate-scanner", grey_scale[0], "-o", done).exit_code == 0
    assert_one_line_error(invoke("calibrate-scanner", grey_scale[0], "-o", done), "--force")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "d", "--calibration", tmp_path / "none.json"),
                          "not found")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "e", "--calibration", lace[0]),
                          "not a scanner calibration")
    assert_one_line_error(invoke("scan", lace[0], "-o", tmp_path / "f", "--calibration", done, "--unsharpen", "0.5"),
                          "--unsharpen")


def test_example_scan_then_calibrate_and_scan(tmp_path):
    """``example-scan`` writes a scan, its back-lit scan, the scanner's grey scale and the truth, and the commands it
    prints run on them: ``calibrate-scanner`` reads the scanner's sharpening (cis_office: 0.6) within 0.2, and
    ``scan --lamp --calibration`` writes the maps. An unknown scanner or family: one line, exit code 2."""
    ex = tmp_path / "ex"
    r = invoke("example-scan", "-o", ex, "--size", "128")
    assert r.exit_code == 0, r.output
    assert {"scan.png", "backlit.png", "grey_scale.png", "info.json"} <= {p.name for p in ex.iterdir()}
    assert (ex / "truth" / "opacity.png").is_file()
    lamp = json.loads((ex / "info.json").read_text())["lamp"]
    assert invoke("calibrate-scanner", ex / "grey_scale.png", "-o", ex / "scanner").exit_code == 0
    sharpen = json.loads((ex / "scanner" / "calibration.json").read_text())["sharpen"]
    assert sharpen == pytest.approx(0.6, abs=0.2)
    r = invoke("scan", ex / "scan.png", "--lamp", lamp, "--calibration", ex / "scanner", "-o", ex / "maps", "--no-tta")
    assert r.exit_code == 0, r.output
    assert (ex / "maps" / "diffuse.png").is_file()
    assert_one_line_error(invoke("example-scan", "-o", tmp_path / "b", "--scanner", "flatbed9000"), "unknown scanner")
    assert_one_line_error(invoke("example-scan", "-o", tmp_path / "c", "--family", "velvet"), "unknown family")


def test_scan_with_turned_scans(tmp_path):
    """``example-scan``'s turned scans, given to ``scan --turned`` in a shuffled order: each turn is found and
    recorded in the manifest with ``turn_weight.png``; with the back-lit scan and a calibration that knows the empty
    bed's back light, its model is recorded and the opaque wall's opacity is 1; a turned scan of another sample, a
    wrong count, ``--turns`` without ``--turned`` and ``--turned`` without ``--lamp``: one line each, exit code 2,
    nothing written."""
    ex = tmp_path / "ex"
    made = invoke("example-scan", "-o", ex, "--size", "128", "--family", "bricks", "--scanner", "ccd_archive")
    assert made.exit_code == 0, made.output
    lamp = json.loads((ex / "info.json").read_text())["lamp"]
    turned = ["--turned", ex / "turned_270.png", "--turned", ex / "turned_90.png", "--turned", ex / "turned_180.png"]
    r = invoke("scan", ex / "scan.png", "--lamp", lamp, "-o", ex / "maps", "--no-tta", *turned)
    assert r.exit_code == 0, r.output
    recorded = json.loads((ex / "maps" / "manifest.json").read_text())["config"]["turned"]
    assert [t["degrees"] for t in recorded] == [270, 90, 180]
    assert (ex / "maps" / "turn_weight.png").is_file()
    r = invoke("calibrate-scanner", ex / "grey_scale.png", "--backlit-empty", ex / "backlit_empty.png", "-o",
               ex / "scanner")
    assert r.exit_code == 0 and "back light reads" in r.output, r.output
    r = invoke("scan", ex / "scan.png", "--lamp", lamp, "-o", ex / "maps_backlit", "--no-tta", *turned,
               "--backlit", ex / "backlit.png", "--calibration", ex / "scanner", "--turns", "270,90,180")
    assert r.exit_code == 0, r.output
    config = json.loads((ex / "maps_backlit" / "manifest.json").read_text())["config"]
    assert config["backlit"] and config["model"]["backlit_model"]["shipped"] and len(config["turned"]) == 3
    assert 0.8 < config["calibration"]["backlit_white"] <= 1.0
    opacity, _ = read_image(ex / "maps_backlit" / "opacity.png")
    assert opacity.mean() > 0.99   # a brick wall: no light comes through
    other = tmp_path / "other"
    assert invoke("example-scan", "-o", other, "--size", "128", "--family", "fabric", "--seed", "3").exit_code == 0
    assert_one_line_error(invoke("scan", ex / "scan.png", "--lamp", lamp, "-o", tmp_path / "a", "--no-tta",
                                 "--turned", other / "turned_180.png"), "does not match the first scan")
    assert_one_line_error(invoke("scan", ex / "scan.png", "--lamp", lamp, "-o", tmp_path / "b", "--no-tta",
                                 *turned[:4]), "one turned scan", "got 2")
    assert_one_line_error(invoke("scan", ex / "scan.png", "--lamp", lamp, "-o", tmp_path / "c", "--turns", "180"),
                          "give them with --turned")
    assert_one_line_error(invoke("scan", ex / "scan.png", "-o", tmp_path / "d", *turned), "--lamp above")
    assert not any((tmp_path / d).exists() for d in "abcd")
