"""Inference: the 8-fold test-time augmentation, tiles and their blending, precision, model files (the shipped
one included) and the scan command end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from matforge.pipeline import scan_command
import torch

import matforge
from matforge.errors import UserError
from matforge.io.images import write_png
from matforge.io.mapset import read_map_set
from matforge.materials.maps import height_to_normal
from matforge.methods.flatbed import config as config_mod
from matforge.methods.flatbed.config import SHIP
from matforge.methods.flatbed.data import ScanDataset
from matforge.methods.flatbed.calibration import ScannerCalibration
from matforge.methods.flatbed.estimator import albedo_from_delit, albedo_over_opacity, build_estimator
from matforge.methods.flatbed.families import generate_material
from matforge.methods.flatbed.generators import ImageGenerator
from matforge.methods.flatbed import model_io
from matforge.methods.flatbed.infer import (DIHEDRAL, blend_weights, estimate, inverse_image, inverse_normals,
                                            tile_windows, transform_image, transform_normals)
from matforge.methods.flatbed.model_io import (MODEL_NAME, SHIPPED_BACKLIT_MODEL, SHIPPED_LAMP_MODEL, SHIPPED_MODEL,
                                               FlatbedModel, load_model)
from matforge.methods.flatbed.scanners import (directional_scan, lamp_deshaded, random_scanner, specular_reading,
                                               told_scanner)
from matforge.methods.flatbed.train import train_command

from .helpers import tiny_config, tiny_network

#: The held-out benchmark's first seed (benchmarks/bench_flatbed.py): materials the shipped model never saw.
HELD_OUT_SEED = 10**6

# Tolerances, about 3-7x what the shipped model gives in the two tests' own computations:
# tiled vs untiled, 128 px tiles of a 256 px leather (lace alike): scalar maps' MAE <= 0.002 (opacity 0.004 on
# lace), normals 0.025° (lace 0.09°); the tiled-minus-untiled difference's largest column step is 6.5% (lace 10%)
# of what stitched quadrants leave. bf16 vs fp32 on a 96 px stone: MAE <= 0.0026 (albedo; roughness 0.0014),
# normals 0.027° — bfloat16's 8-bit mantissa, 2^-8 ≈ 0.004 relative, rounds every layer's output.
TILED_MAE, TILED_NORMAL_DEG, SEAM_FRACTION = 0.01, 0.5, 0.3
BF16_MAE, BF16_NORMAL_DEG = 0.01, 0.2


@pytest.fixture(scope="module")
def shipped():
    return load_model()


def held_out_scan(family: str, size: int, offset: int = 0) -> tuple[torch.Tensor, object]:
    """A directional scan ``(1, 3, size, size)`` of an unseen procedural material, and the material."""
    maps = generate_material(family, size, HELD_OUT_SEED + 100 + offset)
    scanner = random_scanner(torch.Generator().manual_seed(HELD_OUT_SEED + 100 + offset))
    return directional_scan(maps, scanner), maps


def random_model(network) -> FlatbedModel:
    """An untrained model (for what holds whatever the weights: shapes, tiles, exactness)."""
    torch.manual_seed(0)
    cfg = tiny_config().replace(network=network)
    return FlatbedModel(ImageGenerator(network).eval(), build_estimator(network).eval(), 2.2,
                        {"delighting": cfg.replace(stage="delighting"), "estimator": cfg}, Path("random"))


@pytest.mark.parametrize("k,flip", DIHEDRAL)
def test_dihedral_transforms_carry_the_normals(k, flip):
    """For each of the 8 flips/rotations, the normals of the transformed height map are exactly the transformed
    normal map (periodic central differences commute with them), and the inverses undo both."""
    h = torch.rand(1, 1, 12, 12, dtype=torch.float64)
    n = height_to_normal(h, scale=5.0, mode="periodic")
    direct = height_to_normal(transform_image(h, k, flip), scale=5.0, mode="periodic")
    assert torch.allclose(transform_normals(transform_image(n, k, flip), k, flip), direct, atol=1e-12)
    assert torch.equal(inverse_image(transform_image(h, k, flip), k, flip), h)
    assert torch.allclose(inverse_normals(transform_normals(n, k, flip), k, flip), n, atol=1e-15)


def test_missing_model_says_how_to_train(tmp_path, monkeypatch):
    """A missing path, a file that is not a model, or no model in an installation without the shipped one:
    UserErrors that name `matforge train-scan`."""
    with pytest.raises(UserError, match="matforge train-scan"):
        load_model(tmp_path / "nope.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a model")
    with pytest.raises(UserError, match="matforge train-scan"):
        scan_command(tmp_path / "scan.png", tmp_path / "out", bad)
    monkeypatch.setattr(model_io, "SHIPPED_MODEL", tmp_path / "absent.safetensors")
    with pytest.raises(UserError, match="no shipped model.*matforge train-scan"):
        load_model()


def test_shipped_model_is_the_ship_preset(shipped):
    """matforge ships a model (package data, at most 20 MB) that loads by default and was trained with the
    `ship` preset's networks."""
    assert shipped.path == SHIPPED_MODEL and SHIPPED_MODEL.stat().st_size <= 20 * 2**20
    assert shipped.configs["estimator"].network == SHIP.network
    assert shipped.configs["delighting"].stage == "delighting"


def test_the_model_shipped_for_backlit_scans_takes_them_on_the_shipped_delighting(shipped):
    """The second shipped model (for `scan --backlit`) takes the back-lit scan, is at most 20 MB, and its M_D
    is the shipped model's (its estimator was trained on that M_D's outputs)."""
    backlit = load_model(backlit=True)
    assert backlit.path == SHIPPED_BACKLIT_MODEL and SHIPPED_BACKLIT_MODEL.stat().st_size <= 20 * 2**20
    assert backlit.takes_backlit and backlit.configs["estimator"].network == SHIP.network
    x = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        assert torch.equal(shipped.delighting(x), backlit.delighting(x))


def test_the_model_shipped_for_a_told_lamp_reads_scans_lit_from_above_on_the_shipped_delighting(shipped):
    """The third shipped model (for `scan --lamp`) was trained on scans lit from above, is at most 20 MB, takes no
    back-lit scan, and its M_D is the shipped model's; `--lamp` without `--model` picks it."""
    lamp = load_model(lamp=True)
    assert lamp.path == SHIPPED_LAMP_MODEL and SHIPPED_LAMP_MODEL.stat().st_size <= 20 * 2**20
    assert lamp.lamp_above and not lamp.takes_backlit and lamp.configs["estimator"].network == SHIP.network
    assert not shipped.lamp_above and load_model(lamp=True, backlit=True).path == SHIPPED_BACKLIT_MODEL
    x = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        assert torch.equal(shipped.delighting(x), lamp.delighting(x))


@pytest.mark.parametrize("length,tile,overlap", [(457, 128, 64), (301, 128, 64), (1000, 512, 64), (100, 128, 64),
                                                 (700, 512, 128), (513, 512, 64)])
def test_tile_weights_are_a_partition_of_unity(length, tile, overlap):
    """The tiles cover [0, length), neighbours overlap by at least the overlap (less one pixel of rounding),
    the blending weights are in [0, 1] and sum to one at every pixel, and no pixel is shared by three tiles."""
    windows = tile_windows(length, tile, overlap)
    assert windows[0][0] == 0 and sum(windows[-1]) == length
    assert all(s + n - s2 >= overlap - 1 for (s, n), (s2, _) in zip(windows, windows[1:]))
    total = torch.zeros(length, dtype=torch.float64)
    sharing = torch.zeros(length)
    for (start, size), w in zip(windows, blend_weights(windows)):
        assert w.shape == (size,) and float(w.min()) >= 0 and float(w.max()) <= 1
        total[start:start + size] += w.double()
        sharing[start:start + size] += (w > 0).float()
    assert torch.allclose(total, torch.ones(length, dtype=torch.float64), atol=1e-6)
    assert float(sharing.max()) <= 2


class _Counter:
    """A stand-in for rich's Progress that records the tile count."""

    def __init__(self):
        self.total, self.done = None, 0

    def add_task(self, description, total):
        self.total = total
        return 0

    def advance(self, task):
        self.done += 1


def test_odd_sizes_tile_and_one_tile_is_untiled():
    """A 301 x 457 scan (no side a multiple of anything) is estimated in 128 px tiles: every map has the scan's
    size, the normals are unit vectors, the progress counts both passes' tiles; a scan that fits one tile
    gives exactly what the untiled estimate gives."""
    model = random_model(tiny_network(widths=(8,), heads=1, dim_head=4, vit_dim=8, vit_heads=1, mlp_hidden=8,
                                      groups=4))
    scan = torch.rand(1, 3, 301, 457, generator=torch.Generator().manual_seed(0))
    counter = _Counter()
    maps, extra = estimate(model, scan, tta=False, tile=128, progress=counter)
    assert maps.shape == (1, 301, 457) and extra["delit"].shape == (1, 3, 301, 457)
    assert counter.total == counter.done == 2 * len(tile_windows(301, 128, 64)) * len(tile_windows(457, 128, 64))
    assert torch.allclose(maps.normal.norm(dim=1), torch.ones(1, 301, 457), atol=1e-5)
    assert all(torch.isfinite(getattr(maps, k)).all() for k in maps.names())
    small = scan[..., :90, :120]
    one, _ = estimate(model, small, tta=False, tile=128)
    untiled, _ = estimate(model, small, tta=False, tile=0)
    assert all(torch.equal(getattr(one, k), getattr(untiled, k)) for k in one.names())
    with pytest.raises(UserError, match="tile"):
        estimate(model, small, tile=64)


def _column_jumps(x: torch.Tensor) -> torch.Tensor:
    """Mean over rows and channels of |x[..., j + 1] − x[..., j]|, per column boundary j, ``(W − 1,)``."""
    return (x[..., 1:] - x[..., :-1]).abs().mean(dim=(0, 1, 2))


def test_tiles_blend_without_seams(shipped):
    """On a 256 px scan of an unseen leather, 128 px tiles (3 x 3, 64 px overlaps) give maps close to the untiled
    estimate away from the borders, and the tiled-minus-untiled difference has no step anywhere: its largest
    column-to-column jump is a fraction of the one that stitching four separately estimated quadrants leaves."""
    scan, _ = held_out_scan("leather", 256)
    untiled, _ = estimate(shipped, scan, tta=False, tile=0)
    tiled, _ = estimate(shipped, scan, tta=False, tile=128)
    quadrants = torch.zeros(1, 1, 256, 256)
    for ys in (slice(0, 128), slice(128, 256)):
        for xs in (slice(0, 128), slice(128, 256)):
            quadrants[..., ys, xs] = estimate(shipped, scan[..., ys, xs], tta=False, tile=0)[0].roughness
    inner = (..., slice(16, -16), slice(16, -16))
    for name in ("roughness", "opacity", "specular", "transmittance"):
        diff = (getattr(tiled, name) - getattr(untiled, name))[inner].abs().mean()
        assert diff < TILED_MAE, (name, float(diff))
    angle = torch.rad2deg(torch.arccos((tiled.normal * untiled.normal).sum(dim=1).clamp(-1, 1)))[inner]
    assert angle.mean() < TILED_NORMAL_DEG, float(angle.mean())
    blended_step = _column_jumps(tiled.roughness - untiled.roughness).max()
    stitched_step = _column_jumps(quadrants - untiled.roughness).max()
    assert blended_step < SEAM_FRACTION * stitched_step, (float(blended_step), float(stitched_step))


def test_bf16_is_close_to_fp32(shipped):
    """bfloat16 autocast on the CPU changes the shipped model's maps of an unseen scan by little: scalar maps by
    less than BF16_MAE on average (bfloat16 keeps 8 significant bits, 2^-8 ≈ 0.004 relative) and normals by less
    than BF16_NORMAL_DEG."""
    scan, _ = held_out_scan("stone", 96, offset=1)
    full, _ = estimate(shipped, scan, tta=False, tile=0, precision="fp32")
    half, _ = estimate(shipped, scan, tta=False, tile=0, precision="bf16")
    for name in ("diffuse", "roughness", "opacity", "specular", "transmittance"):
        assert (getattr(half, name) - getattr(full, name)).abs().mean() < BF16_MAE, name
    angle = torch.rad2deg(torch.arccos((half.normal * full.normal).sum(dim=1).clamp(-1, 1)))
    assert angle.mean() < BF16_NORMAL_DEG, float(angle.mean())
    with pytest.raises(UserError, match="precision"):
        estimate(shipped, scan, precision="fp8")


def test_train_command_then_scan_command(tiny_data, tmp_path, monkeypatch, capsys):
    """`train-scan` trains both stages and packages model.safetensors; `scan` turns a scan into the six maps,
    the delit image and the uncertainties, with a manifest; TTA spreads are zero-or-positive and the maps valid."""
    monkeypatch.setitem(config_mod.PRESETS, "tiny", tiny_config(steps=2))
    model_path = train_command(tmp_path / "run", tiny_data, preset_name="tiny", steps=2)
    assert model_path == tmp_path / "run" / MODEL_NAME and model_path.is_file()
    assert "matforge scan" in capsys.readouterr().out

    scan = ScanDataset(tiny_data, None).raw(0)["scan"][:, :40, :36]
    write_png(tmp_path / "scan.png", scan, bits=16)
    out = scan_command(tmp_path / "scan.png", tmp_path / "maps", model_path)
    maps, manifest = read_map_set(out)
    assert maps.shape == (1, 40, 36)
    assert {"opacity", "transmittance"} <= set(maps.names())
    aux = {a["file"] for a in manifest["auxiliary"]}
    assert {"delit.png", "uncertainty_normal.png", "uncertainty_roughness.png"} <= aux
    assert all((out / f).is_file() for f in aux)
    with pytest.raises(UserError, match="--force"):
        scan_command(tmp_path / "scan.png", tmp_path / "maps", model_path)

    model = load_model(model_path)
    maps, extra = estimate(model, scan.unsqueeze(0))
    assert float(extra["uncertainty_normal"].min()) >= 0 and float(extra["uncertainty_specular"].min()) >= 0
    single, _ = estimate(model, scan.unsqueeze(0), tta=False)
    assert not torch.allclose(single.roughness, maps.roughness)
    config = json.loads((out / "manifest.json").read_text())["config"]
    assert config["tta"] is True and config["model"]["path"] == str(model_path) and not config["model"]["shipped"]


def test_an_estimator_trains_on_the_shipped_delighting_model(tiny_data, tmp_path, monkeypatch):
    """`train-scan --delighting-from shipped` writes the shipped M_D as the run's delighting stage (the same
    outputs) and trains the estimator alone on it; with back-lit scans, `scan --backlit` uses the back-lit
    scan, which must have the scan's size; a front-only model refuses one with a one-line error."""
    monkeypatch.setitem(config_mod.PRESETS, "tiny", tiny_config(steps=2, albedo_input="delit", backlit_p=0.5))
    model_path = train_command(tmp_path / "run", tiny_data, preset_name="tiny", delighting_from="shipped")
    assert not (tmp_path / "run" / "delighting" / "state.pt").exists()
    shipped, model = load_model(), load_model(model_path)
    x = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        assert torch.equal(shipped.delighting(x), model.delighting(x))
    assert model.takes_backlit and not shipped.takes_backlit

    raw = ScanDataset(tiny_data, None).raw(0)
    write_png(tmp_path / "scan.png", raw["scan"], bits=16)
    write_png(tmp_path / "back.png", raw["backlit_scan"], bits=16)
    write_png(tmp_path / "small.png", raw["backlit_scan"][:, :32, :32], bits=16)
    out = scan_command(tmp_path / "scan.png", tmp_path / "maps", model_path, backlit_path=tmp_path / "back.png",
                       tta=False)
    assert json.loads((out / "manifest.json").read_text())["config"]["backlit"] is True
    front, _ = estimate(model, raw["scan"].unsqueeze(0), tta=False)
    both, _ = estimate(model, raw["scan"].unsqueeze(0), tta=False, backlit=raw["backlit_scan"].unsqueeze(0))
    assert not torch.allclose(front.opacity, both.opacity)
    with pytest.raises(UserError, match="same resolution"):
        scan_command(tmp_path / "scan.png", tmp_path / "m2", model_path, backlit_path=tmp_path / "small.png")
    with pytest.raises(UserError, match="without back-lit scans"):
        scan_command(tmp_path / "scan.png", tmp_path / "m3", SHIPPED_MODEL, backlit_path=tmp_path / "back.png")
    with pytest.raises(UserError, match="without back-lit scans"):
        matforge.scan(tmp_path / "scan.png", SHIPPED_MODEL, backlit=tmp_path / "back.png")
    # no --model: a scan with a back-lit scan gets the model shipped for them, through the CLI and the API
    out = scan_command(tmp_path / "scan.png", tmp_path / "m4", None, backlit_path=tmp_path / "back.png", tta=False)
    record = json.loads((out / "manifest.json").read_text())["config"]["model"]
    assert record["path"] == str(SHIPPED_BACKLIT_MODEL) and record["shipped"]
    api_maps = matforge.scan(tmp_path / "scan.png", backlit=tmp_path / "back.png", tta=False)
    assert api_maps.opacity is not None and api_maps.opacity.shape[-2:] == raw["scan"].shape[-2:]
    with pytest.raises(UserError, match="--delighting-from"):
        train_command(tmp_path / "run2", tiny_data, preset_name="tiny", stage="delighting", delighting_from="shipped")
    with pytest.raises(UserError, match="backlit_p must be a probability"):
        train_command(tmp_path / "run3", tiny_data, preset_name="tiny", backlit_p=1.5)
    assert not (tmp_path / "run3").exists()


def test_a_lamp_above_model_is_told_the_lamp_and_turns_scans_lit_from_below(monkeypatch):
    """A model trained on scans lit from above stops with a one-line error when not told the lamp's side; told
    "below", its maps are those of the scan turned by 180°, turned back (normals included); its test-time
    averaging keeps to the 2 mirrors that leave the lamp where it is. A model of both sides ignores the lamp."""
    model = random_model(tiny_network())
    model.configs["estimator"] = model.configs["estimator"].replace(lamp_above=True)
    scan = torch.rand(1, 3, 32, 32)
    with pytest.raises(UserError, match="--lamp above or --lamp below"):
        estimate(model, scan, tile=0)
    with pytest.raises(UserError, match="lamp must be above or below"):
        estimate(model, scan, tile=0, lamp="left")
    below, extra = estimate(model, scan, tile=0, lamp="below")
    turned, turned_extra = estimate(model, transform_image(scan, 2, False), tile=0, lamp="above")
    assert torch.allclose(below.roughness, inverse_image(turned.roughness, 2, False))
    assert torch.allclose(below.normal, inverse_normals(inverse_image(turned.normal, 2, False), 2, False))
    assert torch.allclose(extra["delit"], inverse_image(turned_extra["delit"], 2, False))
    calls = []
    forward = model.estimator.forward
    monkeypatch.setattr(model.estimator, "forward", lambda x: calls.append(1) or forward(x))
    estimate(model, scan, tile=0, lamp="above")
    assert len(calls) == 2
    both_sides = random_model(tiny_network())
    a, _ = estimate(both_sides, scan, tile=0, lamp="below")
    b, _ = estimate(both_sides, scan, tile=0)
    assert torch.equal(a.normal, b.normal)


def test_the_albedo_is_the_scans_or_the_delit_scans_and_deshaded_by_a_told_lamp():
    """``albedo="delit"`` is M_D's output over the opacity, ``"scan"`` the scan's own; by default a model of both
    lamp sides gives the scan's and a lamp-above model the scan's with the told lamp's shading of its normals
    divided out (turned with the scan when the lamp is below); with a scanner calibration (the scan in albedo units)
    its estimated specular reflection is taken out first, and ``albedo_with_specular`` keeps what it was.
    ``deshaded`` without the lamp's side, or an unknown source, is a one-line error."""
    scan = torch.rand(1, 3, 32, 32)
    both_sides = random_model(tiny_network())
    maps, extra = estimate(both_sides, scan, tile=0, albedo="delit")
    assert torch.equal(maps.diffuse, albedo_from_delit(extra["delit"], maps.opacity, both_sides.gamma))
    scan_albedo = albedo_from_delit(scan, maps.opacity, both_sides.gamma)
    assert float((maps.diffuse - scan_albedo).abs().max()) > 1e-3
    assert torch.equal(estimate(both_sides, scan, tile=0)[0].diffuse, scan_albedo)
    assert torch.equal(estimate(both_sides, scan, tile=0, albedo="scan")[0].diffuse, scan_albedo)
    deshaded = estimate(both_sides, scan, tile=0, lamp="below", albedo="deshaded")[0].diffuse
    assert torch.allclose(deshaded, lamp_deshaded(scan_albedo, maps.normal, told_scanner("below")))
    with pytest.raises(UserError, match="--albedo deshaded .* --lamp above or --lamp below"):
        estimate(both_sides, scan, tile=0, albedo="deshaded")
    with pytest.raises(UserError, match="--albedo must be one of"):
        estimate(both_sides, scan, tile=0, albedo="relit")

    lamp_model = random_model(tiny_network())
    lamp_model.configs["estimator"] = lamp_model.configs["estimator"].replace(lamp_above=True)
    above = estimate(lamp_model, scan, tile=0, lamp="above")[0]
    expected = lamp_deshaded(albedo_from_delit(scan, above.opacity, lamp_model.gamma), above.normal,
                             told_scanner("above"))
    assert torch.allclose(above.diffuse, expected)
    below = estimate(lamp_model, scan, tile=0, lamp="below")[0]
    turned = estimate(lamp_model, transform_image(scan, 2, False), tile=0, lamp="above")[0]
    assert torch.allclose(below.diffuse, inverse_image(turned.diffuse, 2, False))
    cal = ScannerCalibration(encoded=((0.1, 0.3, 0.5, 0.9),) * 3, reflectance=(0.01, 0.1, 0.3, 0.9))
    glossy, extra = estimate(lamp_model, scan, tile=0, lamp="above", calibration=cal, albedo_with_specular=True)
    told = told_scanner("above")
    linear = albedo_over_opacity(cal.linearise(scan), glossy.opacity)
    reflected = specular_reading(glossy.specular, glossy.roughness, glossy.normal, told)
    assert float(reflected.min()) > 0.0
    assert torch.allclose(glossy.diffuse, lamp_deshaded((linear - reflected).clamp(0, 1), glossy.normal, told))
    assert torch.allclose(extra["albedo_with_specular"], lamp_deshaded(linear, glossy.normal, told))


def test_train_scan_lamp_above_makes_a_model_that_must_be_told_the_lamp(tiny_data, tmp_path, monkeypatch):
    """`train-scan --lamp-above` records the option in the model; `scan` with it and no --lamp stops with a
    one-line error before writing anything, and with --lamp below writes maps and records the lamp."""
    monkeypatch.setitem(config_mod.PRESETS, "tiny", tiny_config(steps=2, albedo_input="delit"))
    model_path = train_command(tmp_path / "run", tiny_data, preset_name="tiny", delighting_from="shipped",
                               lamp_above=True)
    assert load_model(model_path).lamp_above
    write_png(tmp_path / "scan.png", ScanDataset(tiny_data, None).raw(0)["scan"], bits=16)
    with pytest.raises(UserError, match="--lamp above or --lamp below"):
        scan_command(tmp_path / "scan.png", tmp_path / "maps", model_path, tta=False)
    assert not (tmp_path / "maps").exists()
    out = scan_command(tmp_path / "scan.png", tmp_path / "maps", model_path, tta=False, lamp="below")
    config = json.loads((out / "manifest.json").read_text())["config"]
    assert config["lamp"] == "below" and config["lamp_above_model"]


def test_train_scan_seed_makes_another_run_of_the_same_training(tiny_data, tmp_path, monkeypatch):
    """`train-scan --seed` gives other initial weights and data order (the same simulated data); a run is
    resumed only with the seed it was made with."""
    monkeypatch.setitem(config_mod.PRESETS, "tiny", tiny_config(steps=2, albedo_input="delit"))
    runs = {s: train_command(tmp_path / f"run{s}", tiny_data, preset_name="tiny", delighting_from="shipped", seed=s)
            for s in (0, 1)}
    a, b = (dict(load_model(runs[s]).estimator.named_parameters()) for s in (0, 1))
    assert any(not torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(UserError, match="cannot resume"):
        train_command(tmp_path / "run1", tiny_data, preset_name="tiny", delighting_from="shipped", steps=3,
                      resume=True)


def test_the_torchrun_entry_passes_the_training_options_on(monkeypatch):
    """`python -m matforge.methods.flatbed.train` (what torchrun starts) takes --seed and --lamp-above as
    `train-scan` does, and a bad option value is a one-line error with exit code 2."""
    from matforge.methods.flatbed import train as train_mod

    seen = {}
    monkeypatch.setattr(train_mod, "train_command", lambda *a, **k: seen.update(k))
    train_mod.main(["--out", "run", "--seed", "3", "--lamp-above"])
    assert seen["seed"] == 3 and seen["lamp_above"] is True

    def refuse(*a, **k):
        raise UserError("stage must be all, delighting or estimator")

    monkeypatch.setattr(train_mod, "train_command", refuse)
    with pytest.raises(SystemExit) as stop:
        train_mod.main(["--out", "run", "--stage", "both"])
    assert stop.value.code == 2
