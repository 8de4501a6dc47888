"""The simulated data set: MatSynth folders, shards on disk, streaming, sharding; and the thin-layer families."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors import safe_open

from matforge.errors import UserError
from matforge.io.images import write_png
from matforge.materials.maps import encode_normal, linear_to_srgb, normalize
from matforge.methods.flatbed.config import DataConfig
from matforge.methods.flatbed.data import (INDEX_NAME, ScanDataset, find_matsynth_materials, generate_dataset,
                                           load_matsynth_material, make_loader, read_index)
from matforge.methods.flatbed.families import ALL_FAMILIES, generate_material
from matforge.methods.flatbed.scanners import lamp_side

from .helpers import CROP, DATA_SIZE, tiny_config


def _write_matsynth(folder, size: int = 32, metallic: float = 1.0):
    folder.mkdir(parents=True)
    base = torch.zeros(3, size, size)
    base[0], base[1], base[2] = 0.8, 0.4, 0.2
    n = normalize(torch.tensor([0.3, 0.2, 1.0]).view(1, 3, 1, 1)).expand(1, 3, size, size)[0]
    write_png(folder / "Metal01_basecolor.png", linear_to_srgb(base), bits=16)
    write_png(folder / "Metal01_normal.png", encode_normal(n), bits=16)
    write_png(folder / "Metal01_roughness.png", torch.full((1, size, size), 0.25), bits=16)
    write_png(folder / "Metal01_metallic.png", torch.full((1, size, size), metallic), bits=16)
    write_png(folder / "Metal01_height.png", torch.rand(1, size, size), bits=16)
    return base, n


def test_matsynth_folder_metallic_workflow(tmp_path):
    """basecolor (sRGB) + metallic 1 gives A = 0, F0 = luminance(basecolor); the OpenGL normal is read as is;
    opacity defaults to 1 and transmittance to 0; maps are resized to the asked size."""
    base, n = _write_matsynth(tmp_path / "metal")
    maps = load_matsynth_material(tmp_path / "metal", 16)
    assert maps.shape == (1, 16, 16)
    assert float(maps.diffuse.abs().max()) < 1e-6
    expected_f0 = 0.2126 * 0.8 + 0.7152 * 0.4 + 0.0722 * 0.2
    assert maps.specular.mean().item() == pytest.approx(expected_f0, abs=2e-3)
    assert torch.allclose(maps.normal[0, :, 8, 8], n[:, 0, 0], atol=1e-3)
    assert maps.roughness.mean().item() == pytest.approx(0.25, abs=1e-3)
    assert torch.equal(maps.opacity, torch.ones_like(maps.opacity)) and float(maps.transmittance.max()) == 0.0


def test_matsynth_discovery_and_errors(tmp_path):
    """Folders with a basecolor and a normal map are found recursively; a folder without them is a UserError."""
    _write_matsynth(tmp_path / "root" / "a" / "m1")
    _write_matsynth(tmp_path / "root" / "b", metallic=0.0)
    (tmp_path / "root" / "empty").mkdir()
    found = find_matsynth_materials(tmp_path / "root")
    assert sorted(p.name for p in found) == ["b", "m1"]
    with pytest.raises(UserError, match="basecolor"):
        load_matsynth_material(tmp_path / "root" / "empty", 16)


def test_families_are_tileable_thin_layers():
    """Every family yields valid maps; lace has holes (opacity 0), paper transmits, plastic is smooth; maps tile
    (the left and right columns continue each other as much as neighbouring columns do)."""
    lace, paper, plastic = (generate_material(f, 64, 1) for f in ("lace", "paper", "plastic"))
    assert float(lace.opacity.min()) < 0.05 and float(paper.transmittance.mean()) > 0.4
    assert float(plastic.roughness.min()) < 0.45 and set(ALL_FAMILIES) >= {"bricks", "lace", "paper", "plastic"}
    for m in (lace.diffuse[0, 0], lace.opacity[0, 0], paper.height[0, 0]):
        wrap = (m[:, 0] - m[:, -1]).abs().mean()
        inner = (m[:, 1:] - m[:, :-1]).abs().mean()
        assert 0 < inner and wrap < 3 * inner
    with pytest.raises(UserError, match="family"):
        generate_material("glass", 16, 0)


def test_generated_shards_and_index(tiny_data):
    """generate_dataset writes float16 shards (K scans per material, one diffuse scan) and an index written last."""
    index = read_index(tiny_data)
    assert index["materials"] == 4 and index["scanners_per_material"] == 2 and index["size"] == DATA_SIZE
    assert [s["materials"] for s in index["shards"]] == [3, 1]
    with safe_open(str(tiny_data / index["shards"][0]["file"]), framework="pt") as f:
        assert f.get_slice("scan").get_shape() == [3, 2, 3, DATA_SIZE, DATA_SIZE]
        assert f.get_slice("diffuse_scan").get_shape() == [3, 3, DATA_SIZE, DATA_SIZE]
        assert f.get_tensor("normal").dtype == torch.float16
        meta = json.loads(f.metadata()["materials"])
    assert meta[0]["family"] == "lace" and len(meta[0]["scanners"]) == 2
    with pytest.raises(UserError, match="already holds"):
        generate_dataset(tiny_data, DataConfig(materials=1, size=16))


def test_dataset_items_and_augmentation(tiny_data):
    """Items are (material, scanner) pairs: 8 of them; raw items are the stored material, augmented ones are
    crops; the augmentation is fixed by (seed, epoch, index) and changes with the epoch."""
    raw = ScanDataset(tiny_data, None)
    assert len(raw) == 8
    a, b = raw.raw(0), raw.raw(1)
    assert torch.equal(a["normal"], b["normal"]) and not torch.equal(a["scan"], b["scan"])
    ds = ScanDataset(tiny_data, tiny_config().augment, seed=3)
    x = ds[5]
    assert x["scan"].shape == (3, CROP, CROP) and x["opacity"].shape == (1, CROP, CROP) and int(x["index"]) == 5
    assert torch.equal(ds[5]["scan"], x["scan"])
    ds.set_epoch(1)
    assert not torch.equal(ds[5]["scan"], x["scan"])


def test_loader_shards_batches_across_ranks(tiny_data):
    """The ranks' k-th batches are disjoint halves of the single process's k-th batch of twice the size."""
    ds = ScanDataset(tiny_data, None)
    single, s_single = make_loader(ds, 4, 0, 1, seed=7)
    halves = [make_loader(ds, 2, r, 2, seed=7) for r in range(2)]
    s_single.set_epoch(0)
    for _, s in halves:
        s.set_epoch(0)
    for big, *parts in zip(single, *(h[0] for h in halves)):
        idx = [set(p["index"].tolist()) for p in parts]
        assert idx[0].isdisjoint(idx[1]) and idx[0] | idx[1] == set(big["index"].tolist())
    with pytest.raises(UserError, match="too few"):
        make_loader(ds, 8, 0, 2, seed=0)


def test_missing_data_is_a_user_error(tmp_path):
    """A folder without an index says how to generate the data."""
    with pytest.raises(UserError, match="generate"):
        ScanDataset(tmp_path, None)
    assert not (tmp_path / INDEX_NAME).exists()


def test_texture_sets_join_the_data_as_opaque_layers(tmp_path):
    """Real texture sets (an image beside its ``_n`` normal map) are rendered as opaque layers (O = 1, T = 0)
    after the procedural materials; a pair whose "normal map" is no normal map is skipped, and a folder
    without any set is a user error."""
    sets = tmp_path / "sets"
    sets.mkdir()
    n = normalize(torch.tensor([0.2, -0.1, 1.0]).view(1, 3, 1, 1)).expand(1, 3, 24, 24)[0]
    write_png(sets / "rock.png", torch.rand(3, 24, 24) * 0.2)             # dark texture, not holes
    write_png(sets / "rock_n.png", encode_normal(n))
    write_png(sets / "decal.png", torch.rand(3, 24, 24))
    write_png(sets / "decal_n.png", torch.zeros(3, 24, 24))               # points into the surface
    index = read_index(generate_dataset(tmp_path / "data", DataConfig(materials=1, size=16, scanners_per_material=1),
                                        textures=sets).parent)
    assert index["materials"] == 2
    with safe_open(str(tmp_path / "data" / index["shards"][0]["file"]), framework="pt") as f:
        meta = json.loads(f.metadata()["materials"])
        opacity, transmittance = f.get_tensor("opacity")[1], f.get_tensor("transmittance")[1]
    assert [m["source"] for m in meta] == ["procedural", "texture-set"] and meta[1]["colour"].endswith("rock.png")
    assert bool((opacity == 1).all()) and bool((transmittance == 0).all())
    items = ScanDataset(tmp_path / "data", augment=None)
    assert [items.brdf_known(i) for i in range(len(items))] == [True, False]   # a texture set has no roughness
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="no texture set"):
        generate_dataset(tmp_path / "data2", DataConfig(materials=1, size=16), textures=tmp_path / "empty")


def test_lamp_above_turns_the_scans_lit_from_below(tiny_data):
    """With ``lamp_above`` an item whose scanner lights it from below is the same item turned by 180° (images
    and maps, the normals' N_x and N_y negated), and an item lit from above is left as it is."""
    plain, above = ScanDataset(tiny_data, None), ScanDataset(tiny_data, None, lamp_above=True)
    sides = [lamp_side(plain._material(i)["scanners"][i % plain.k]["azimuth_deg"]) for i in range(len(plain))]
    assert set(sides) == {"above", "below"}, "the tiny data should hold both lamp sides"
    for i, side in enumerate(sides):
        a, b = plain.raw(i), above.raw(i)
        if side == "above":
            assert all(torch.equal(a[k], b[k]) for k in a)
            continue
        assert torch.equal(b["scan"], a["scan"].flip(-1).flip(-2))
        assert torch.equal(b["opacity"], a["opacity"].flip(-1).flip(-2))
        n = a["normal"].flip(-1).flip(-2)
        assert torch.equal(b["normal"][:2], -n[:2]) and torch.equal(b["normal"][2], n[2])


def test_validation_turns_its_scans_lit_from_below_too():
    """The validation batch of a lamp-above run is the plain one with its lamp-below materials turned."""
    from matforge.methods.flatbed.scanners import SCANNERS
    from matforge.methods.flatbed.validation import validation_batch

    plain, above = validation_batch(32), validation_batch(32, lamp_above=True)
    for i, scanner in enumerate(list(SCANNERS.values())[:4]):
        turned = scanner.lamp_side == "below"
        want = plain["scan"][i].flip(-1).flip(-2) if turned else plain["scan"][i]
        assert torch.equal(above["scan"][i], want)
        assert torch.equal(above["normal"][i, 0], -plain["normal"][i, 0].flip(-1).flip(-2) if turned
                           else plain["normal"][i, 0])
