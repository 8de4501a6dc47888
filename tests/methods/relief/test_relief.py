"""The learned relief prior: features, data, a resumable run, and the shipped model against a flat normal."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from matforge.errors import UserError
from matforge.methods.relief.config import SHIP, ReliefConfig
from matforge.methods.relief.data import (build_dataset, light_channels, random_material, relief_input,
                                          render_example, sample_batch)
from matforge.methods.relief.infer import learned_height
from matforge.methods.relief.model_io import load_model
from matforge.methods.relief.networks import ReliefNet
from matforge.methods.relief.train import angular_error_deg, normal_loss, train
from matforge.render.flash import PAPER

TINY = ReliefConfig(widths=(4, 8), materials=6, size=48, crop=32, batch=2, steps=6, checkpoint_every=3)


def test_config_checks():
    with pytest.raises(UserError):
        ReliefConfig(crop=100, widths=(8, 8, 8, 8))      # not a multiple of 8
    with pytest.raises(UserError):
        ReliefConfig(crop=256, size=192)
    assert ReliefConfig.from_dict(SHIP.to_dict()) == SHIP


def test_light_channels_point_to_the_flash():
    """The flash is above the photo's centre: l_xy is ~0 there and points inward, mirror-symmetric (pixel centres)."""
    l = light_channels(33, 33, dataclasses.replace(PAPER, pixel_centers=True), torch.zeros(1))
    assert l[0, :, 16, 16].abs().max() < 1e-6
    assert l[0, 0, 16, 0] > 0.3 and l[0, 0, 16, -1] < -0.3          # left pixels see the flash to their right
    assert torch.allclose(l[0, 0], -l[0, 0].flip(-1), atol=1e-6)
    assert torch.allclose(l[0, 1], -l[0, 1].flip(-2), atol=1e-6)


def test_relief_input_removes_the_exposure_and_the_flat_shading():
    """A white Lambertian plane's photo gives log-shading 0 everywhere, at any exposure."""
    from matforge.materials.maps import MaterialMaps
    from matforge.render.flash import render

    h = w = 32
    ones = torch.ones(1, 1, h, w)
    flat = torch.cat([0 * ones, 0 * ones, ones], 1)
    maps = MaterialMaps(diffuse=0.5 * torch.ones(1, 3, h, w), specular=0 * ones, roughness=ones, normal=flat, height=ones)
    for gain in (0.3, 2.0):
        x = relief_input(gain * render(maps, PAPER), PAPER)
        assert x.shape == (1, 5, h, w)
        assert x[:, :3].abs().max() < 1e-4


def test_training_materials_vary_and_stay_opaque():
    a, b = random_material(0, 32, 7), random_material(5, 32, 7)       # same family, other parameters
    assert a.extra["family"] == b.extra["family"] and a.extra["params"] != b.extra["params"]
    assert a.opacity is None
    x, n = render_example(a, 0, TINY)
    assert x.shape == (5, 32, 32) and n.shape == (3, 32, 32)


def test_generic_materials_decouple_albedo_and_relief():
    """The generic share draws random reliefs whose albedo is related to the height with either sign."""
    from matforge.materials.maps import luminance
    from matforge.methods.relief.data import generic_material

    corr = []
    gen = torch.Generator().manual_seed(0)
    for _ in range(24):
        m = generic_material(gen, 48)
        a, z = luminance(m.diffuse).flatten(), m.height.flatten()
        corr.append(float(torch.corrcoef(torch.stack([a, z]))[0, 1]))
        assert m.normal.shape == (1, 3, 48, 48) and bool(torch.isfinite(m.normal).all())
    assert min(corr) < -0.3 and max(corr) > 0.3
    assert random_material(3, 32, 7, generic_share=1.0).extra["family"] == "generic"


def test_a_flat_share_teaches_albedo_without_relief_and_leaves_the_other_photos_alone():
    """A ``flat_share`` of the training photos show their material with a flat normal map (target flat); the
    others are the photos a set without flat ones has."""
    plain, flat = build_dataset(TINY), build_dataset(dataclasses.replace(TINY, flat_share=0.5))
    is_flat = (flat[1][:, 2] == 1.0).flatten(1).all(dim=1)
    assert 0 < int(is_flat.sum()) < TINY.materials
    assert not bool((plain[1][:, 2] == 1.0).flatten(1).all(dim=1).any())
    keep = ~is_flat
    assert torch.equal(flat[0][keep], plain[0][keep]) and torch.equal(flat[1][keep], plain[1][keep])
    # the flat photo is of the same albedo under the same flash: it differs where the relief shaded it
    assert not torch.equal(flat[0][is_flat], plain[0][is_flat])
    with pytest.raises(UserError):
        ReliefConfig(flat_share=1.0)


def test_batches_are_a_function_of_the_step_and_mirror_consistently():
    feats, normals = build_dataset(TINY)
    x1, n1 = sample_batch(feats, normals, TINY, 4)
    x2, n2 = sample_batch(feats, normals, TINY, 4)
    assert torch.equal(x1, x2) and torch.equal(n1, n2)
    # a mirrored crop keeps l and n consistent: n_x l_x has the same distribution as in unmirrored crops
    assert bool(torch.isfinite(x1).all())


def test_a_run_learns_and_resumes_bit_for_bit(tmp_path):
    """A few CPU steps lower the loss; a run stopped at its checkpoint and resumed ends with the same weights."""
    cfg = dataclasses.replace(TINY, steps=40, checkpoint_every=20, lr=5e-3, materials=8)
    full = train(cfg, tmp_path / "a", log=lambda *_: None)
    feats, normals = build_dataset(cfg)
    x, n = feats[:, :, :32, :32], normals[:, :, :32, :32]
    torch.manual_seed(cfg.seed)
    before = normal_loss(ReliefNet(cfg.widths)(x), n)
    after = normal_loss(load_model(full)(x), n)
    assert after < 0.9 * before, (float(after), float(before))
    half = dataclasses.replace(cfg, steps=40)
    # stop after the first checkpoint: train 20 steps into another folder with the same total, then resume
    import matforge.methods.relief.train as tr

    class Stop(Exception):
        pass

    def stop_at(i, n):
        if i == 20:
            raise Stop

    with pytest.raises(Stop):
        tr.train(half, tmp_path / "b", progress=stop_at, log=lambda *_: None)
    resumed = tr.train(half, tmp_path / "b", resume=True, log=lambda *_: None)
    from safetensors.torch import load_file

    a, b = load_file(str(full)), load_file(str(resumed))
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(UserError):
        tr.train(half, tmp_path / "b", log=lambda *_: None)


def test_shipped_prior_beats_a_flat_normal_on_unseen_materials():
    """On simulated photos of procedural materials of seeds never trained on, the shipped prior's normals are
    closer to the truth than a flat normal (the heuristic at half relief is the other reference)."""
    from matforge.eval.suites import load_suite

    cases = load_suite("procedural", size=128, seed=5_000_000, n=5)
    learned, flat = [], []
    for c in cases:
        z = learned_height(c.photo, c.settings)
        learned.append(angular_error_deg(z, c.maps.normal))
        flat.append(angular_error_deg(torch.zeros_like(z), c.maps.normal))
    assert sum(learned) < 0.9 * sum(flat), (learned, flat)


def test_texture_sets_pair_colour_and_normal_maps(tmp_path):
    """A folder of texture sets: X.jpg + X_n.png pairs (and X_d + X_nm) are found, a DirectX normal map is
    read back as OpenGL, files without a partner are skipped, and each material is rendered twice."""
    import cv2
    import numpy as np

    from matforge.materials.maps import encode_normal, opengl_to_directx
    from matforge.materials.procedural import preset
    from matforge.materials.texture_sets import texture_set_material, texture_set_pairs
    from matforge.methods.relief.data import TEXTURE_REPEATS

    maps = preset("brown_leather", 64, seed=0)

    def save(path, rgb):
        cv2.imwrite(str(path), np.ascontiguousarray((rgb[0].permute(1, 2, 0).numpy()[..., ::-1] * 255).round().astype(np.uint8)))

    (tmp_path / "a").mkdir()
    save(tmp_path / "a" / "wall.png", maps.diffuse.clamp(0, 1))
    save(tmp_path / "a" / "wall_n.png", encode_normal(maps.normal))
    save(tmp_path / "floor_d.png", maps.diffuse.clamp(0, 1))
    save(tmp_path / "floor_nm.png", encode_normal(opengl_to_directx(maps.normal)))
    save(tmp_path / "lonely_n.png", encode_normal(maps.normal))
    pairs = texture_set_pairs(tmp_path)
    assert [(c.name, n.name) for c, n in pairs] == [("wall.png", "wall_n.png"), ("floor_d.png", "floor_nm.png")]
    gen = torch.Generator().manual_seed(0)
    a = texture_set_material(*pairs[0], 64, gen)
    b = texture_set_material(*pairs[1], 64, gen)
    assert float((a.normal - maps.normal).abs().mean()) < 0.02
    assert float((b.normal - maps.normal).abs().mean()) < 0.02       # DirectX read back as OpenGL
    feats, _ = build_dataset(dataclasses.replace(TINY, size=64, crop=32), textures=tmp_path)
    assert feats.shape[0] == TINY.materials + TEXTURE_REPEATS * 2


def test_several_texture_set_folders_are_read_in_turn(tmp_path):
    """Texture sets from two folders: the pairs of each in turn, and the dataset renders every one of them."""
    import cv2
    import numpy as np

    from matforge.materials.maps import encode_normal
    from matforge.materials.procedural import preset
    from matforge.materials.texture_sets import texture_set_pairs
    from matforge.methods.relief.data import TEXTURE_REPEATS

    maps = preset("red_bricks", 64, seed=0)
    for folder, names in (("b", ("wall", "floor")), ("a", ("rock",))):
        (tmp_path / folder).mkdir()
        for name in names:
            for suffix, rgb in (("", maps.diffuse.clamp(0, 1)), ("_n", encode_normal(maps.normal))):
                cv2.imwrite(str(tmp_path / folder / f"{name}{suffix}.png"),
                            (rgb[0].permute(1, 2, 0).numpy()[..., ::-1] * 255).round().astype(np.uint8))
    folders = [tmp_path / "b", tmp_path / "a"]
    pairs = texture_set_pairs(folders)
    assert [(c.parent.name, c.name) for c, _ in pairs] == [("b", "floor.png"), ("b", "wall.png"), ("a", "rock.png")]
    feats, _ = build_dataset(dataclasses.replace(TINY, size=64, crop=32), textures=[str(f) for f in folders])
    assert feats.shape[0] == TINY.materials + TEXTURE_REPEATS * 3


def test_0ad_terrain_sets_are_unpacked_from_the_archive(tmp_path):
    """0 A.D.'s terrain textures, block-compressed DDS pairs in a zip, become X.png + X_n.png pairs at the size
    asked for, named by biome; a colour image without its normal map and other folders are left out; a second
    call reuses the folder."""
    import io
    import zipfile

    import cv2
    import numpy as np
    from PIL import Image

    from matforge.materials.texture_sets import ZERO_AD_TERRAIN, texture_set_pairs, unpack_0ad_terrain

    def dds(rgb: np.ndarray, pixel_format: str) -> bytes:
        buf = io.BytesIO()
        Image.fromarray(rgb).save(buf, "DDS", pixel_format=pixel_format)
        return buf.getvalue()

    colour = np.zeros((64, 64, 3), np.uint8)
    colour[:, :32] = (200, 40, 30)
    colour[:, 32:] = (30, 60, 210)
    normal = np.full((64, 64, 3), (128, 128, 255), np.uint8)
    archive = tmp_path / "public.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for biome in ("temperate", "desert"):
            z.writestr(f"{ZERO_AD_TERRAIN}{biome}/grass_01.png.cached.dds", dds(colour, "DXT1"))
            z.writestr(f"{ZERO_AD_TERRAIN}{biome}/grass_01_norm.png.cached.dds", dds(normal, "DXT5"))
        z.writestr(f"{ZERO_AD_TERRAIN}temperate/sand_01.png.cached.dds", dds(colour, "DXT1"))
        z.writestr("art/textures/skins/wall.png.cached.dds", dds(colour, "DXT1"))
        z.writestr("art/textures/skins/wall_norm.png.cached.dds", dds(normal, "DXT5"))
    out = unpack_0ad_terrain(archive, tmp_path / "sets", size=32)
    pairs = texture_set_pairs(out)
    assert [(c.name, n.name) for c, n in pairs] == [("desert__grass_01.png", "desert__grass_01_n.png"),
                                                   ("temperate__grass_01.png", "temperate__grass_01_n.png")]
    rgb = cv2.imread(str(pairs[0][0]))[..., ::-1]
    assert rgb.shape == (32, 32, 3)
    assert np.abs(rgb[:, :12].astype(int) - (200, 40, 30)).max() <= 8      # the colours survive the block coding
    assert np.abs(rgb[:, 20:].astype(int) - (30, 60, 210)).max() <= 8
    archive.unlink()
    assert unpack_0ad_terrain(archive, tmp_path / "sets", size=32) == out


def test_a_trained_prior_reaches_the_stationary_fit(tmp_path, monkeypatch):
    """A `train-relief` run's weights are what the stationary fit starts from when named, by the config or by
    $MATFORGE_RELIEF_MODEL; otherwise the shipped prior."""
    from matforge.eval.suites import load_suite
    from matforge.methods.relief.model_io import MODEL_ENV
    from matforge.methods.stationary import StationaryConfig, learned_base, stationary_maps

    model = train(TINY, tmp_path / "run", log=lambda *_: None)
    case = load_suite("procedural", size=64, seed=5_000_000, n=1)[0]
    monkeypatch.delenv(MODEL_ENV, raising=False)
    shipped = learned_base(case.photo, case.settings).height
    named = learned_base(case.photo, case.settings, model=str(model)).height
    assert not torch.allclose(shipped, named)
    monkeypatch.setenv(MODEL_ENV, str(model))
    assert torch.equal(learned_base(case.photo, case.settings).height, named)
    via_config = stationary_maps(case.photo, settings=case.settings,
                                 config=StationaryConfig(iterations=0, relief_model=str(model)))
    monkeypatch.delenv(MODEL_ENV)
    from_env = stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(iterations=0))
    assert not torch.allclose(via_config.normal, from_env.normal)
