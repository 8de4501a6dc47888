"""Scoring flatbed scans: suites, baselines, measures and `matforge bench` on a scan suite."""

from __future__ import annotations

import json
import math

import pytest
import torch
from typer.testing import CliRunner

from matforge.cli.main import app
from matforge.errors import UserError
from matforge.eval.scans import (classical_backlit_maps, classical_maps, constant_maps, decode_scan,
                                 gain_aligned_rmse, raw_maps, relief_maps, scan_errors, scan_methods, scan_suite,
                                 summarise)
from matforge.materials.maps import MaterialMaps, normalize
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import SHIPPED_MODEL, load_model
from matforge.methods.flatbed.scanners import SCANNERS, Scanner, directional_scan, finish


def _maps(size: int = 32, albedo: float = 0.4, roughness: float = 0.5, opacity: float = 1.0) -> MaterialMaps:
    one = torch.ones(1, 1, size, size)
    flat = torch.cat([0 * one, 0 * one, one], dim=1)
    return MaterialMaps(diffuse=albedo * one.repeat(1, 3, 1, 1), specular=0.04 * one, roughness=roughness * one,
                        normal=flat, opacity=opacity * one, transmittance=0 * one)


def test_gain_aligned_rmse_ignores_exposure_and_masks():
    """A scaled copy has zero error; pixels outside the mask do not count."""
    t = torch.rand(1, 3, 8, 8) + 0.1
    mask = torch.ones(1, 1, 8, 8, dtype=torch.bool)
    assert gain_aligned_rmse(3.0 * t, t, mask) == pytest.approx(0.0, abs=1e-6)
    p = t.clone()
    p[..., :4] = 5.0
    mask[..., :4] = False
    assert gain_aligned_rmse(p, t, mask) == pytest.approx(0.0, abs=1e-6)


def test_scan_errors_of_the_truth_and_of_a_flat_normal():
    truth = _maps()
    t = math.radians(10)
    truth.normal = normalize(torch.tensor([math.sin(t), 0, math.cos(t)]).view(1, 3, 1, 1).expand(1, 3, 32, 32).clone())
    e = scan_errors(truth, truth)
    assert e["albedo_rmse"] < 1e-6 and e["normal_deg"] < 0.05 and e["roughness_mae"] == 0
    assert scan_errors(_maps(), truth)["normal_deg"] == pytest.approx(10.0, abs=0.05)


def test_opacity_in_holes_and_on_threads():
    """Where the truth has holes and threads, the estimate's mean opacity in each is reported."""
    truth = _maps()
    truth.opacity[..., :16] = 0.0
    pred = _maps(opacity=0.5)
    e = scan_errors(pred, truth)
    assert e["opacity_holes"] == pytest.approx(0.5) and e["opacity_threads"] == pytest.approx(0.5)
    assert "opacity_holes" not in scan_errors(pred, _maps())


def test_baselines():
    """raw decodes the scan with γ 2.2; constant takes each map's median (one material or a whole suite); the
    classical normal tilts toward the lamp where the scan is brighter than its surroundings."""
    scan = torch.full((1, 3, 32, 32), 0.5)
    assert torch.allclose(raw_maps(scan).diffuse, torch.full_like(scan, 0.5 ** 2.2))
    a, b = _maps(roughness=0.2), _maps(roughness=0.8)
    b.roughness[..., :20] = 0.3
    assert float(constant_maps(scan, a).roughness.mean()) == pytest.approx(0.2)
    assert float(constant_maps(scan, [a, b, b]).roughness.mean()) == pytest.approx(0.3)
    lamp = Scanner("t", elevation_deg=50, azimuth_deg=90)
    bright = scan.clone()
    bright[..., 14:18, :] = 0.6
    n = classical_maps(bright, lamp).normal
    assert float(n[0, 1, 15, 16]) > 0.01 and abs(float(n[0, 0, 15, 16])) < 1e-6


def test_the_relief_baseline_reads_bricks_told_the_lamp():
    """The photo capture's relief prior, given the scanner's lamp, reads a brick scan's mortar joints: closer to
    the true normals than a flat normal, and closer than with the lamp on the other side."""
    case = scan_suite("scans-procedural", size=128, limit=1)[0]
    mirrored = case.scanner.replace(azimuth_deg=(case.scanner.azimuth_deg + 180.0) % 360.0)
    flat = scan_errors(raw_maps(case.scan), case.maps)["normal_deg"]
    told = scan_errors(relief_maps(case.scan, case.scanner), case.maps)["normal_deg"]
    wrong = scan_errors(relief_maps(case.scan, mirrored), case.maps)["normal_deg"]
    assert told < 0.9 * flat and told < wrong


def test_scan_suites_and_methods():
    """The lace suite has a white- and a black-lid scan of each lace; photo methods are refused on scans."""
    cases = scan_suite("scans-lace", size=64)
    assert [c.scanner.lid for c in cases] == ["white", "black", "white", "black"]
    assert all(c.scan.shape == (1, 3, 64, 64) for c in cases)
    assert torch.allclose(cases[0].scan, directional_scan(cases[0].maps, cases[0].scanner,
                                                          torch.Generator().manual_seed(10**6 + 50)))
    with pytest.raises(UserError, match="unknown scan suite"):
        scan_suite("scans-nope")
    with pytest.raises(UserError, match="photo methods"):
        scan_methods(["stationary"], cases)
    fns = scan_methods(["raw", "suite-constant"], cases)
    records = [{"case": c.name, "method": n, **scan_errors(f(c), c.maps)} for c in cases for n, f in fns.items()]
    means = summarise(records)
    assert set(means) == {"raw", "suite-constant"} and means["raw"]["opacity_holes"] == pytest.approx(1.0)


def test_the_backlit_scan_shows_the_holes_on_either_lid():
    """Each case holds a back-lit scan; read off it (O = 1 − b / b_empty) the lace holes are open and the
    threads, which pass some light, are not, on the white lid (where the front scan shows no hole) as on the
    black; flatbed-backlit needs a model trained with back-lit scans (without --model, the one shipped for
    them), and the shipped model given the back-lit scan finds the holes on both lids."""
    cases = scan_suite("scans-lace", size=64)
    for c in cases:
        assert c.backlit is not None and c.backlit.shape == c.scan.shape
        e = scan_errors(classical_backlit_maps(c.scan, c.backlit, c.scanner), c.maps)
        assert e["opacity_holes"] < 0.1 and e["opacity_threads"] > 0.4, c.name
    with pytest.raises(UserError, match="back-lit"):
        scan_methods(["flatbed-backlit"], cases, SHIPPED_MODEL)
    shipped = scan_methods(["flatbed-backlit"], cases)["flatbed-backlit"]
    for c in cases:
        e = scan_errors(shipped(c), c.maps)
        assert e["opacity_holes"] < 0.3 and e["opacity_threads"] > 0.7, c.name


def test_the_model_for_a_told_lamp_reads_the_shading_the_right_way_round():
    """flatbed-lamp is told each scan's lamp side; told the wrong one, the shipped model for a told lamp reads the
    relief inside out. On the suite's first two scans (bricks lit from above, leather from below; 128 px) its
    normals are 6.1° / 5.9° told the right side and 9.7° / 8.0° told the wrong one."""
    cases = scan_suite("scans-procedural", size=128, limit=2)
    assert [c.scanner.lamp_side for c in cases] == ["above", "below"]
    told = scan_methods(["flatbed-lamp"], cases)["flatbed-lamp"]
    model = load_model(lamp=True)
    for c in cases:
        right = scan_errors(told(c), c.maps)["normal_deg"]
        wrong_side = "above" if c.scanner.lamp_side == "below" else "below"
        wrong = scan_errors(estimate(model, c.scan, lamp=wrong_side)[0], c.maps)["normal_deg"]
        assert right < wrong - 1.0, (c.name, right, wrong)


def test_bench_command_on_a_scan_suite(tmp_path):
    """`matforge bench --suite scans-lace` writes results.json, report.md and figures; a photo method exits 2."""
    runner = CliRunner()
    out = tmp_path / "b"
    r = runner.invoke(app, ["bench", "--suite", "scans-lace", "--methods", "raw,constant,heuristic,flatbed-ship", "--size", "64",
                            "--limit", "2", "-o", str(out)])
    assert r.exit_code == 0, r.output
    data = json.loads((out / "results.json").read_text())
    assert {r["method"] for r in data["records"]} == {"raw", "constant", "heuristic", "flatbed-ship"}
    assert "| flatbed-ship |" in (out / "report.md").read_text()
    assert len(list((out / "figures").glob("*.png"))) == 2
    r = runner.invoke(app, ["bench", "--suite", "scans-lace", "--methods", "stationary", "-o", str(tmp_path / "c")])
    assert r.exit_code == 2 and "photo methods" in r.output


def test_the_gan_trains_under_the_scanners_lamp_and_is_scored_at_the_scans_size():
    """The EGSR 2020 GAN given a scanner's directional lamp trains its render-and-discriminate loop under that
    lamp (not a flash) and its 2x maps are area-averaged to the scan's size for scoring."""
    from matforge.eval.scans import _at_scan_size, raw_albedo
    from matforge.methods.egsr2020.config import FAST
    from matforge.methods.egsr2020.networks import NetworkConfig
    from matforge.methods.registry import get

    case = scan_suite("scans-procedural", size=64, limit=1)[0]
    settings = case.scanner.settings()
    assert settings.light == "directional"
    cfg = FAST.replace(tile=32, iterations=2, network=NetworkConfig(width=0.125, base="heuristic", base_relief=0.5))
    maps = get("gan", "photo").recover(raw_albedo(case.scan), settings=settings, config=cfg)
    assert maps.diffuse.shape[-1] == 128
    scored = _at_scan_size(maps, case.scan)
    assert scored.diffuse.shape[-2:] == (64, 64) and math.isfinite(scan_errors(scored, case.maps)["albedo_rmse"])


@pytest.mark.parametrize("name", ["cis_office", "ccd_document", "cis_portable"])
def test_decode_scan_undoes_the_scanners_own_tone_curve(name):
    """sRGB and γ 1.8 / 2.4 scanners: the decoded scan is the linear light again (no processing, a neutral
    cast); the reference γ 2.2 of the raw baseline is not, which is part of the raw scan's albedo error."""
    scanner = SCANNERS[name].replace(kelvin=6504.0, sharpen=0.0, noise=0.0, jpeg_quality=0, blur_sigma=0.0)
    linear = torch.linspace(0.02, 0.9, 64).view(1, 1, 8, 8).repeat(1, 3, 1, 1)
    encoded = finish(linear, scanner)
    assert torch.allclose(decode_scan(encoded, scanner), linear, atol=2e-3)
    assert (encoded ** 2.2 - linear).abs().max() > 0.005


def test_methods_with_the_scanners_calibration():
    """``raw+cal`` and ``flatbed-lamp+cal`` take each case's calibration (its scanner's grey scale, fitted once
    per case): on the lace suite, whose two scanners sharpen (0.6 and 1.0) and leave a cast, both albedos are
    closer to the truth than without it; ``+cal`` on a method that has no albedo from the scan is refused."""
    cases = scan_suite("scans-lace", size=64)
    fns = scan_methods(["raw", "raw+cal", "flatbed-lamp", "flatbed-lamp+cal"], cases)
    err = {n: sum(scan_errors(f(c), c.maps)["albedo_rmse"] for c in cases) / len(cases) for n, f in fns.items()}
    assert err["raw+cal"] < 0.9 * err["raw"] and err["flatbed-lamp+cal"] < 0.9 * err["flatbed-lamp"]
    assert cases[1].calibration() is cases[1].calibration()
    assert cases[1].calibration().sharpen == pytest.approx(cases[1].scanner.sharpen, abs=0.2)
    with pytest.raises(UserError, match=r"\+cal"):
        scan_methods(["classical+cal"], cases)
