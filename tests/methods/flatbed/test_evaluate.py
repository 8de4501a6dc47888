"""Render-aware evaluation: BRDF / BTDF / BSDF renders and errors, per-map errors, cross-scanner spread, the
benchmark script."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
from pathlib import Path

import pytest
import torch

from matforge.errors import UserError
from matforge.perceptual.weights import weight_path
from matforge.materials.maps import MaterialMaps, linear_to_srgb
from matforge.methods.flatbed import config as config_mod
from matforge.eval.flatbed import (EVAL_LIGHTS, KINDS, SCALAR_MAPS, EvalLights, bsdf_renders, map_errors,
                                               map_spread, render_metrics, scanner_spread)
from matforge.methods.flatbed.families import generate_material
from matforge.methods.flatbed.scanners import SCANNERS
from matforge.methods.flatbed.train import train_command

from .helpers import tiny_config

needs_lpips = pytest.mark.skipif(not weight_path("alex").is_file(), reason="LPIPS weights not fetched")
BENCH = Path(__file__).resolve().parents[3] / "benchmarks" / "bench_flatbed.py"


def _flat(albedo=1.0, specular=0.0, roughness=0.5, opacity=1.0, transmittance=0.0, normal=(0.0, 0.0, 1.0),
          batch=1, size=8) -> MaterialMaps:
    one = torch.ones(batch, 1, size, size)
    n = torch.tensor(normal, dtype=torch.float32)
    n = (n / n.norm()).view(1, 3, 1, 1).expand(batch, 3, size, size).contiguous()
    return MaterialMaps(diffuse=albedo * one.repeat(1, 3, 1, 1), specular=specular * one, roughness=roughness * one,
                        normal=n, opacity=opacity * one, transmittance=transmittance * one)


def _with(maps: MaterialMaps, **changes) -> MaterialMaps:
    kw = {name: t for name, t in maps.items()}
    kw.pop("height", None)
    kw.update(changes)
    return MaterialMaps(**kw)


def test_renders_of_known_layers():
    """A white Lambertian opaque layer renders as sin(elevation) under each front lamp and black when back-lit;
    a hole passes each back lamp whole (1) and is ½ in the BSDF render; renders are lamp-major, one per lamp and
    batch item; a layer without opacity/transmittance maps renders as the opaque, non-transmitting one."""
    opaque = _flat(batch=2)
    r = bsdf_renders(opaque)
    n_front, n_back = len(EVAL_LIGHTS.front), len(EVAL_LIGHTS.back)
    assert r["brdf"].shape == (2 * n_front, 3, 8, 8) and r["btdf"].shape == (2 * n_back, 3, 8, 8)
    assert r["bsdf"].shape == r["brdf"].shape
    for i, (elevation, _) in enumerate(EVAL_LIGHTS.front):
        expect = linear_to_srgb(torch.tensor(math.sin(math.radians(elevation))))
        assert torch.allclose(r["brdf"][2 * i: 2 * i + 2], expect.expand(2, 3, 8, 8), atol=1e-5)
    assert float(r["btdf"].abs().max()) == 0.0

    bare = MaterialMaps(diffuse=opaque.diffuse, specular=opaque.specular, roughness=opaque.roughness,
                        normal=opaque.normal)
    assert all(torch.equal(bsdf_renders(bare)[k], r[k]) for k in KINDS)

    hole = bsdf_renders(_flat(opacity=0.0))
    assert float(hole["brdf"].abs().max()) == 0.0
    assert torch.allclose(hole["btdf"], torch.ones_like(hole["btdf"]))
    assert torch.allclose(hole["bsdf"], linear_to_srgb(torch.tensor(0.5)).expand_as(hole["bsdf"]))


def test_identical_maps_have_zero_errors():
    """A material compared with itself: every render RMSE and per-map error is 0."""
    lace = generate_material("lace", 32, 3)
    out = render_metrics(lace, lace, lpips_net=None)
    assert set(out) == {f"{k}/rmse_srgb" for k in KINDS} | set(map_errors(lace, lace))
    assert all(v == pytest.approx(0.0, abs=1e-5) for v in out.values())


@needs_lpips
def test_identical_maps_have_zero_lpips():
    """LPIPS between identical renders is 0 for each kind, and positive between two different laces."""
    lace = generate_material("lace", 32, 3)
    out = render_metrics(lace, lace)
    assert all(out[f"{k}/lpips"] == pytest.approx(0.0, abs=1e-6) for k in KINDS) and "note" not in out
    other = render_metrics(generate_material("lace", 32, 4), lace)
    assert all(other[f"{k}/lpips"] > 1e-2 for k in KINDS)


def test_opacity_change_shows_in_the_btdf():
    """Halving a lace's opacity changes its back-lit renders (more light through) and its reflection; the opacity
    MAE is the mean of the removed half."""
    lace = generate_material("lace", 32, 3)
    pred = _with(lace, opacity=0.5 * lace.opacity)
    out = render_metrics(pred, lace, lpips_net=None)
    assert out["btdf/rmse_srgb"] > 0.01 and out["brdf/rmse_srgb"] > 0.01 and out["bsdf/rmse_srgb"] > 0.01
    assert out["opacity/mae"] == pytest.approx(float(0.5 * lace.opacity.mean()), rel=1e-5)
    assert out["roughness/mae"] == 0.0 and out["transmittance/mae"] == 0.0


def test_reflection_and_transmission_changes_stay_in_their_renders():
    """On an opaque, transmitting paper, a roughness change leaves the BTDF renders exactly unchanged but not the
    BRDF or BSDF ones; a transmittance change leaves the BRDF renders exactly unchanged but not the BTDF."""
    paper = generate_material("paper", 32, 5)
    assert float(paper.opacity.min()) == 1.0 and float(paper.transmittance.min()) > 0.3
    rough = render_metrics(_with(paper, roughness=0.2 * paper.roughness), paper, lpips_net=None)
    assert rough["btdf/rmse_srgb"] == 0.0
    assert rough["brdf/rmse_srgb"] > 1e-3 and rough["bsdf/rmse_srgb"] > 1e-3
    trans = render_metrics(_with(paper, transmittance=0.5 * paper.transmittance), paper, lpips_net=None)
    assert trans["brdf/rmse_srgb"] == 0.0
    assert trans["btdf/rmse_srgb"] > 0.01 and trans["bsdf/rmse_srgb"] > 0.01


def test_map_errors_of_known_offsets():
    """A constant roughness offset of 0.1 gives MAE = RMSE = 0.1; normals tilted by 20° give 20°; a grey
    1-channel specular equals its 3-channel copy; missing opacity/transmittance count as 1 and 0."""
    truth = _flat(roughness=0.5, specular=0.04, opacity=1.0, transmittance=0.0)
    t = math.radians(20.0)
    pred = _flat(roughness=0.6, specular=0.04, normal=(math.sin(t), 0.0, math.cos(t)))
    pred = _with(pred, specular=pred.specular.expand(-1, 3, -1, -1).contiguous())
    out = map_errors(MaterialMaps(diffuse=pred.diffuse, specular=pred.specular, roughness=pred.roughness,
                                  normal=pred.normal), truth)
    assert out["roughness/mae"] == pytest.approx(0.1, abs=1e-6)
    assert out["roughness/rmse"] == pytest.approx(0.1, abs=1e-6)
    assert out["normal/deg"] == pytest.approx(20.0, abs=1e-3)
    for name in ("diffuse", "specular", "opacity", "transmittance"):
        assert out[f"{name}/mae"] == 0.0 and out[f"{name}/rmse"] == 0.0, name


def test_missing_lpips_weights_give_nan_and_a_note(tmp_path, monkeypatch):
    """Without cached weights LPIPS is NaN with a note saying to run `matforge weights fetch`; RMSEs still count."""
    monkeypatch.setenv("MATFORGE_CACHE", str(tmp_path))
    maps = _flat(size=32)
    out = render_metrics(_with(maps, roughness=0.5 * maps.roughness), maps)
    assert "matforge weights fetch" in out["note"]
    assert all(math.isnan(out[f"{k}/lpips"]) for k in KINDS)
    assert out["brdf/rmse_srgb"] > 0


def test_bad_inputs_are_user_errors():
    """Maps of different sizes, a spread of fewer than two scanners or estimates, and lamps below the horizon."""
    with pytest.raises(UserError, match="same batch and size"):
        render_metrics(_flat(size=8), _flat(size=16))
    with pytest.raises(UserError, match="at least two scanners"):
        scanner_spread(lambda scan: _flat(), _flat(), [SCANNERS["cis_office"]])
    with pytest.raises(UserError, match="at least two estimates"):
        map_spread([_flat()])
    with pytest.raises(UserError, match="elevations"):
        EvalLights(front=((0.0, 0.0),), back=((90.0, 0.0),))


def test_spread_of_a_model_that_ignores_its_input_is_zero():
    """A model returning the same maps whatever the scan has no spread, though the scans differ; its error is the
    fixed maps' error."""
    truth = generate_material("lace", 32, 3)
    fixed = generate_material("lace", 32, 4)
    out = scanner_spread(lambda scan: fixed, truth, list(SCANNERS.values()))
    assert all(out["spread"][k] == pytest.approx(0.0, abs=1e-5) for k in ("normal", *SCALAR_MAPS))
    assert out["spread"]["scan"] > 0.01
    assert out["error"] == pytest.approx(map_errors(fixed, truth))


def test_spread_of_a_model_that_echoes_the_scan_is_positive():
    """A model whose maps are the scan's colours sees the scanners' differences in every map."""
    def echo(scan):
        n = torch.cat([scan[:, :2] - 0.5, torch.ones_like(scan[:, :1])], dim=1)
        return MaterialMaps(diffuse=scan, specular=scan[:, :1], roughness=scan[:, 1:2],
                            normal=n / n.norm(dim=1, keepdim=True), opacity=scan[:, 2:3], transmittance=scan.mean(dim=1, keepdim=True))

    out = scanner_spread(echo, generate_material("paper", 32, 5), list(SCANNERS.values()))
    assert all(out["spread"][k] > 1e-3 for k in ("normal", *SCALAR_MAPS, "scan"))


def test_spread_of_known_estimates():
    """Two estimates with roughness 0.2 and 0.6 spread by 0.2 (population std); normals tilted ±15° about z spread
    by 15°; the others not at all."""
    t = math.radians(15.0)
    answers = iter([_flat(roughness=0.2, normal=(math.sin(t), 0.0, math.cos(t))),
                    _flat(roughness=0.6, normal=(-math.sin(t), 0.0, math.cos(t)))])
    out = scanner_spread(lambda scan: next(answers), _flat(), [SCANNERS["cis_office"], SCANNERS["ccd_photo"]])
    assert out["spread"]["roughness"] == pytest.approx(0.2, abs=1e-6)
    assert out["spread"]["normal"] == pytest.approx(15.0, abs=1e-3)
    assert out["spread"]["diffuse"] == 0.0 and out["spread"]["opacity"] == 0.0
    assert out["error"]["roughness/mae"] == pytest.approx(0.2, abs=1e-6)


def test_benchmark_runs_end_to_end(tiny_data, tmp_path, monkeypatch, capsys):
    """benchmarks/bench_flatbed.py on a 2-step model: map, render and per-material errors for the model and the
    baseline, a 1 material x 2 scanner spread, printed as tables and written to --json with the checkpoint's hash
    and the arguments."""
    monkeypatch.setitem(config_mod.PRESETS, "tiny", tiny_config(steps=2))
    model_path = train_command(tmp_path / "run", tiny_data, preset_name="tiny", steps=2)
    capsys.readouterr()
    spec = importlib.util.spec_from_file_location("bench_flatbed", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "bench.json"
    result = bench.main(["--model", str(model_path), "--materials", "2", "--size", "32", "--no-tta",
                         "--spread-materials", "1", "--spread-scanners", "2", "--json", str(out)])
    printed = capsys.readouterr().out
    assert "render errors" in printed and "cross-scanner spread" in printed
    assert result["checkpoint"]["sha256"] == hashlib.sha256(model_path.read_bytes()).hexdigest()
    assert result["args"]["spread_scanners"] == 2
    written = json.loads(out.read_text())
    assert written.keys() == result.keys() and written["spread"]["mean"] == result["spread"]["mean"]
    families = [row["family"] for row in result["per_material"]]
    assert len(families) == 2 and families[0] != families[1]
    for who in ("model", "baseline"):
        row = result["render"][who]
        assert all(math.isfinite(row[f"{k}/rmse_srgb"]) for k in KINDS)
        assert result[who]["normal_deg"] == row["normal/deg"] and result[who]["opacity"] == row["opacity/mae"]
    assert result["baseline"]["normal_deg"] > 0
    spread = result["spread"]
    assert spread["scanners"] == ["cis_office", "ccd_photo"] and spread["materials"] == 1
    assert spread["mean"]["spread"]["scan"] > 0 and math.isfinite(spread["mean"]["spread"]["normal"])
