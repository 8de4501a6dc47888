"""The benchmark runner of :mod:`matforge.eval.bench` and its report (:mod:`matforge.eval.report`)."""

from __future__ import annotations

import json
import math

import pytest
import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.eval import bench, report
from matforge.eval.metrics import map_errors
from matforge.eval.suites import Case
from matforge.materials.maps import MaterialMaps
from matforge.simulation.photo import auto_exposure, flash_photo, to_linear
from matforge.materials.procedural import preset


def _boom(case):
    raise RuntimeError("this method always fails")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """Two 64 px procedural materials: flat, heuristic, a failing method and the fast GAN at two budgets."""
    mp = pytest.MonkeyPatch()
    mp.setitem(bench.METHODS, "boom", bench.Method("boom", "raises", recover=_boom))
    out = tmp_path_factory.mktemp("bench") / "run"
    try:
        bench.bench_command("procedural", "flat,heuristic,boom,fast", "1,2", out, size=64, limit=2,
                            threads=1, progress=False)
    finally:
        mp.undo()
    return out, json.loads((out / "results.json").read_text())


def test_run_writes_results_report_and_figures(tiny_run):
    """results.json holds a record per (case, method, budget); report.md and one figure per material
    and the quality-vs-time curves (two budgets) are written."""
    out, results = tiny_run
    recs = results["records"]
    assert len(recs) == 2 * 5  # flat, heuristic, boom, fast @ 1 s, fast @ 2 s
    assert {r["case"] for r in recs} == {"red_bricks", "white_tiles"}
    text = (out / "report.md").read_text()
    for label in ("| flat |", "| heuristic |", "| boom |", "| fast @ 1 s |", "| fast @ 2 s |", "### red_bricks"):
        assert label in text
    for name in ("red_bricks", "white_tiles", "quality_vs_time"):
        assert (out / "figures" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert results["meta"]["machine"]["nproc"] >= 1 and results["meta"]["budgets"] == [1.0, 2.0]


def test_failed_method_is_recorded_and_others_complete(tiny_run):
    """The method that raises is recorded as failed with its error; every other record is ok and scored."""
    out, results = tiny_run
    for r in results["records"]:
        if r["method"] == "boom":
            assert r["status"] == "failed" and "this method always fails" in r["error"]
        else:
            assert r["status"] == "ok"
            assert math.isfinite(r["metrics"]["mean/rmse_srgb"]) and math.isfinite(r["metrics"]["seam"])
    assert "## Failures" in (out / "report.md").read_text()


def test_gan_records_are_2x_with_iterations(tiny_run):
    """The GAN's maps are 2x the photo, scored on the photo's size; the longer budget reached at least as
    many iterations, and the heuristic's diffuse lines up with the truth (NCC near 1), the flat one's not."""
    _, results = tiny_run
    for case in ("red_bricks", "white_tiles"):
        rec = {(r["method"], r["budget"]): r for r in results["records"] if r["case"] == case}
        short, long = rec[("fast", 1.0)], rec[("fast", 2.0)]
        assert short["size"] == [128, 128] and short["info"]["tile"] == 32
        assert 1 <= short["info"]["iterations"] <= long["info"]["iterations"]
        assert rec[("heuristic", None)]["metrics"]["diffuse_ncc"] > 0.9
        assert rec[("flat", None)]["metrics"]["diffuse_ncc"] == 0.0
        # Every method gets both consistencies; 1x methods synthesise nothing, flat maps have no dependence.
        assert "synthesis_consistency" in short["metrics"] and "truth_consistency" in short["metrics"]
        assert rec[("heuristic", None)]["metrics"]["synthesis_consistency"] is None
        assert rec[("flat", None)]["metrics"]["truth_consistency"] is None


def test_unknown_names_are_user_errors(tmp_path):
    """Unknown suites, methods and bad budgets are refused before anything is written."""
    with pytest.raises(UserError, match="unknown suite"):
        bench.bench_command("nope", "flat", None, tmp_path / "a")
    with pytest.raises(UserError, match="unknown method"):
        bench.bench_command("procedural", "flat,nope", None, tmp_path / "b")
    for bad in ("abc", "120,60", "-5"):
        with pytest.raises(UserError, match="budget"):
            bench.parse_budgets(bad)
    assert not any(tmp_path.iterdir())


def test_existing_results_need_force(tmp_path):
    """A folder that already holds results is not overwritten without force."""
    (tmp_path / "results.json").write_text("{}")
    with pytest.raises(UserError, match="--force"):
        bench.bench_command("procedural", "flat", None, tmp_path, size=64, limit=1)


@pytest.fixture(scope="module")
def oak_case():
    """A 64 px flash photo of varnished oak (its albedos stay below 1 on the photo's exposure scale)."""
    maps = preset("varnished_oak", 64, seed=0)
    encoded, _ = flash_photo(maps, seed=0)
    return Case("oak", to_linear(encoded), maps, auto_exposure(maps), "test")


@pytest.mark.parametrize("layout", ["centre-crop", "area-downsample"])
def test_gan_result_registers_2x_maps_to_the_photo(oak_case, layout):
    """A 2x result holding the truth, on the photo's exposure scale, either at its centre (a converged
    generator) or enlarged 2x (an early one), is read the right way from the photo alone and then
    scores zero error: the exposure factor is divided out."""
    truth, k = oak_case.maps, 2.0 ** oak_case.settings.exposure
    names = ("diffuse", "specular", "roughness", "normal")
    if layout == "centre-crop":
        big = {n: F.pad(getattr(truth, n), (32, 32, 32, 32), mode="replicate") for n in names}
    else:
        big = {n: F.interpolate(getattr(truth, n), scale_factor=2, mode="nearest") for n in names}
    big["diffuse"], big["specular"] = big["diffuse"] * k, big["specular"] * k
    result = bench.gan_result(MaterialMaps(**big), 1.0, 0.5, 10, oak_case, bench.FAST)
    assert result.info["aligned_by"] == layout
    assert result.aligned.shape == (1, 64, 64) and result.maps.shape == (1, 128, 128)
    errors = map_errors(result.aligned, truth)
    assert errors["diffuse_rmse_srgb"] < 1e-4 and errors["specular_rmse"] < 1e-5 and errors["normal_mean_deg"] < 0.1
    assert result.seconds == 1.5 and result.info["stopped_by"] == "budget"
    # The reading is the synthesis' source; a centre crop is left out of the synthesis consistency.
    assert result.source is result.aligned
    if layout == "centre-crop":
        assert result.source_mask.shape == (128, 128) and not result.source_mask[32:96, 32:96].any()
        assert int(result.source_mask.sum()) == 128 * 128 - 64 * 64
    else:
        assert result.source_mask is None


def test_synthesis_consistency_tells_joint_from_separate_quilting(oak_case, monkeypatch):
    """brute-force and joint-quilt enlarge the same heuristic maps (their source); scored against that
    source, the joint one keeps the maps' dependence (near 1), the separate one does not (near 0)."""
    monkeypatch.setattr(bench, "weights_available", lambda net: False)  # no VGG features: faster
    scorer = bench.Scorer(oak_case)
    scores = {}
    for name in ("brute-force", "joint-quilt"):
        result = bench.run_baseline(bench.METHODS[name], oak_case)
        assert result.maps.shape == (1, 128, 128) and result.source.shape == (1, 64, 64)
        assert result.aligned is None
        scores[name] = scorer(result)["synthesis_consistency"]
    assert scores["joint-quilt"] > 0.5 and abs(scores["brute-force"]) < 0.3, scores


def test_fitted_config_shrinks_the_tile_to_the_photo():
    """Photos under 2 tiles train on the largest tile that fits (multiple of 8); larger ones keep the preset's."""
    assert bench.fitted_config(bench.FAST, torch.zeros(1, 3, 64, 80)).tile == 32
    assert bench.fitted_config(bench.FAST, torch.zeros(1, 3, 300, 300)) is bench.FAST


def test_mean_table_averages_successful_cases():
    """The mean row of a method averages its successful records only and counts the failures."""
    def rec(case, value, status="ok"):
        r = {"case": case, "method": "m", "budget": None, "status": status, "seconds": 2.0, "info": {}}
        r.update(metrics={"mean/rmse_srgb": value, "seam": 1.0} if status == "ok" else {}, error="x")
        return r

    table = report.mean_table([rec("a", 0.1), rec("b", 0.3), rec("c", None, "failed")])
    assert "| m | 2 | 1 | – | 0.2000 | 1.000 | 2.0 |" in table


def test_seed_draws_other_procedural_materials():
    """--seed gives other materials of the same generators; the photos suite has no seed; negative seeds
    are refused."""
    a = bench.load_cases("procedural", 32, 2)
    b = bench.load_cases("procedural", 32, 2, seed=1)
    assert [c.name for c in a] == [c.name for c in b]
    assert not torch.allclose(a[0].maps.diffuse, b[0].maps.diffuse)
    assert torch.equal(bench.load_cases("procedural", 32, 2, seed=0)[0].photo, a[0].photo)
    with pytest.raises(UserError, match="photos suite"):
        bench.load_cases("photos", 32, 1, seed=1)
    with pytest.raises(UserError, match="seed"):
        bench.load_cases("procedural", 32, 1, seed=-1)
    assert "--seed 3" in bench._command_line("procedural", ["heuristic"], None, "out", 32, 1, None, 3)
