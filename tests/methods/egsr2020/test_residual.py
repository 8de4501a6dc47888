"""The generator's outputs as corrections of a base (matforge.methods.egsr2020.residual)."""

import pytest
import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.materials.maps import PAPER_HEIGHT_SCALE, height_to_normal
from matforge.simulation.photo import flash_photo, to_linear
from matforge.materials.procedural import preset
from matforge.methods.egsr2020.config import FAST, TrainConfig
from matforge.methods.egsr2020.infer import expand, synthesize
from matforge.methods.egsr2020.networks import Generator, NetworkConfig, init_weights
from matforge.methods.egsr2020.residual import (base_from_maps, combine, combine_rows, enlarge, enlarge_rows,
                                                heuristic_base)
from matforge.methods.egsr2020.train import Trainer
from matforge.methods.heuristic import HEIGHT_RELIEF, heuristic_maps
from matforge.render.flash import PAPER


def _reference_enlarge(base: torch.Tensor) -> torch.Tensor:
    up = F.interpolate(base, scale_factor=2, mode="bilinear", align_corners=False)
    up = up + F.interpolate(base - F.avg_pool2d(up, 2), scale_factor=2, mode="nearest")
    bad = ((up[:, :5] < 1e-3) | (up[:, :5] > 1 - 1e-3)).float()
    bad = F.interpolate(F.max_pool2d(bad, 2), scale_factor=2, mode="nearest") > 0
    up[:, :5] = torch.where(bad, F.interpolate(base[:, :5], scale_factor=2, mode="nearest"), up[:, :5])
    return torch.cat([torch.logit(up[:, :5].clamp(1e-3, 1 - 1e-3)), 2.0 * up[:, 5:]], dim=1)


def _logits(base: torch.Tensor) -> torch.Tensor:
    """A base at its own size in combine's form."""
    return torch.cat([torch.logit(base[:, :5].clamp(1e-3, 1 - 1e-3)), base[:, 5:]], dim=1)


def _random_base(*shape: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    b, _, h, w = shape
    return torch.cat([0.2 + 0.6 * torch.rand(b, 5, h, w, generator=g), torch.randn(b, 1, h, w, generator=g)], dim=1)


def test_enlarge_rows_equal_the_whole_enlargement():
    """Any strip of rows of the enlarged base equals those rows of enlarging it whole."""
    base = _random_base(2, 6, 13, 17, seed=0)
    whole = _reference_enlarge(base)
    assert torch.allclose(enlarge(base), whole, atol=1e-6)
    for r0, r1 in [(0, 1), (0, 5), (3, 9), (7, 26), (25, 26), (1, 2), (4, 6)]:
        assert torch.allclose(enlarge_rows(base, r0, r1), whole[..., r0:r1, :], atol=1e-6), (r0, r1)


def test_enlarging_keeps_the_2x2_means():
    """Averaged back over 2x2 blocks, the enlarged base is the base (values; the height halves back), also
    where sharp contrasts near 0 and 1 would push an interpolation out of range."""
    base = _random_base(1, 6, 9, 12, seed=4)
    base[:, :5, ::2] = 0.002  # dark stripes next to bright ones
    base[:, :5, 1::2] = 0.998
    up = enlarge(base)
    assert torch.allclose(F.avg_pool2d(torch.sigmoid(up[:, :5]), 2), base[:, :5], atol=1e-5)
    assert torch.allclose(F.avg_pool2d(up[:, 5:], 2), 2.0 * base[:, 5:], atol=1e-5)


def test_zero_outputs_give_the_base():
    """t = 0 reproduces the base: its diffuse, specular, roughness, height and the height's normal."""
    base = _logits(_random_base(1, 6, 8, 8, seed=1))
    d, s, r, h, n = combine(torch.zeros(1, 2, 8, 8), torch.zeros(1, 4, 8, 8), base)
    assert torch.allclose(d, torch.sigmoid(base[:, :3]))
    assert torch.allclose(s, torch.sigmoid(base[:, 3:4]))
    assert torch.allclose(r, torch.sigmoid(base[:, 4:5]))
    assert torch.equal(h, base[:, 5:6])
    assert torch.allclose(n, height_to_normal(base[:, 5:6], PAPER_HEIGHT_SCALE))


def test_outputs_move_the_maps_monotonically_and_stay_in_range():
    """A larger tanh output gives a larger map value; extreme outputs stay strictly inside (0, 1)."""
    base = torch.zeros(1, 6, 4, 4)
    lo = combine(torch.full((1, 2, 4, 4), -1.0), torch.full((1, 4, 4, 4), -1.0), base)
    hi = combine(torch.ones(1, 2, 4, 4), torch.ones(1, 4, 4, 4), base)
    for a, b in zip(lo[:3], hi[:3]):
        assert bool((a < b).all()) and float(a.min()) > 0.0 and float(b.max()) < 1.0


def test_combine_rows_matches_combine_and_records_the_height_scale():
    """Strip-wise combination equals the whole one; the stored height (in [0, 1]) with the recorded
    scale gives the normal."""
    g = torch.Generator().manual_seed(2)
    base = _random_base(2, 6, 13, 17, seed=2)
    hr, ds = torch.rand(2, 2, 26, 34, generator=g) * 2 - 1, torch.rand(2, 4, 26, 34, generator=g) * 2 - 1
    d, s, r, h, n = combine(hr, ds, _reference_enlarge(base))
    maps = combine_rows(hr.clone(), ds.clone(), base, rows=5)
    assert torch.allclose(maps.diffuse, d, atol=1e-6) and torch.allclose(maps.roughness, r, atol=1e-6)
    assert torch.allclose(maps.specular, s, atol=1e-6) and torch.allclose(maps.normal, n, atol=1e-6)
    assert float(maps.height.min()) == 0.0 and float(maps.height.max()) == pytest.approx(1.0)
    for i in range(2):
        renormal = height_to_normal(maps.height[i:i + 1], maps.extra["height_scale"][i])
        assert torch.allclose(renormal, n[i:i + 1], atol=1e-4)


def test_heuristic_base_reproduces_the_heuristic():
    """The heuristic base read back with zero outputs at 1x is the heuristic's maps, normal included."""
    true = preset("red_bricks", 64, seed=0)
    photo = to_linear(flash_photo(true, PAPER, curve="srgb", bits=8, seed=0)[0], "srgb")
    maps = heuristic_maps(photo, settings=PAPER)
    base = heuristic_base(photo, PAPER)
    d, s, r, h, n = combine(torch.zeros(1, 2, 64, 64), torch.zeros(1, 4, 64, 64), _logits(base))
    assert torch.allclose(d, maps.diffuse.clamp(1e-3, 1 - 1e-3), atol=1e-5)
    assert torch.allclose(r, maps.roughness, atol=1e-5)
    assert torch.allclose(n, maps.normal, atol=1e-5)
    assert torch.allclose(base_from_maps(maps, HEIGHT_RELIEF * 64), base)


def test_heuristic_base_with_a_relief_scales_its_height():
    """A base of relief 0.5 is the heuristic's maps of that relief: half the height in paper units, the
    relief's normals read back, and a negative relief is refused by the config."""
    true = preset("red_bricks", 64, seed=0)
    photo = to_linear(flash_photo(true, PAPER, curve="srgb", bits=8, seed=0)[0], "srgb")
    full, half = heuristic_base(photo, PAPER), heuristic_base(photo, PAPER, relief=0.5)
    assert torch.allclose(half[:, 5:], 0.5 * full[:, 5:], atol=1e-6)
    maps = heuristic_maps(photo, settings=PAPER, relief=0.5)
    *_, n = combine(torch.zeros(1, 2, 64, 64), torch.zeros(1, 4, 64, 64), _logits(half))
    assert torch.allclose(n, maps.normal, atol=1e-5)
    with pytest.raises(UserError, match="base_relief"):
        NetworkConfig(base="heuristic", base_relief=-1.0)


def _zero_generator(config: NetworkConfig) -> Generator:
    """A generator whose last convolutions are zero: tanh(0) = 0, so its maps are its base."""
    g = Generator(config)
    init_weights(g, torch.Generator().manual_seed(0))
    g.zero_output_layers()
    return g.eval()


@pytest.mark.parametrize("relief", [1.0, 0.5])
def test_synthesis_with_a_base_starts_from_the_heuristic_and_tiles_exactly(relief):
    """A zero-output generator with a base returns the heuristic's maps (of the config's relief) enlarged
    2x (their 2x2 means are the heuristic's), and tiled synthesis equals untiled."""
    true = preset("white_tiles", 64, seed=0)
    photo = to_linear(flash_photo(true, PAPER, curve="srgb", bits=8, seed=0)[0], "srgb")
    g = _zero_generator(NetworkConfig(width=0.125, base="heuristic", base_relief=relief))
    maps = synthesize(g, photo, settings=PAPER)
    assert maps.shape == (1, 128, 128)
    heur = heuristic_maps(photo, settings=PAPER, relief=relief)
    assert torch.allclose(F.avg_pool2d(maps.roughness, 2), heur.roughness, atol=1e-4)
    assert torch.allclose(F.avg_pool2d(maps.diffuse, 2), heur.diffuse.clamp(1e-3, 1 - 1e-3), atol=1e-4)
    random = Generator(NetworkConfig(width=0.125, base="heuristic"))
    init_weights(random, torch.Generator().manual_seed(3))
    whole = synthesize(random.eval(), photo, settings=PAPER)
    tiled = synthesize(random, photo, settings=PAPER, tile=32)
    for name in ("diffuse", "specular", "roughness", "normal", "height"):
        assert torch.allclose(getattr(whole, name), getattr(tiled, name), atol=1e-4), name


def test_expansion_with_a_base_keeps_the_first_pass():
    """With zero outputs every pass returns its base: 4x maps are the 2x maps enlarged again."""
    true = preset("white_tiles", 32, seed=0)
    photo = to_linear(flash_photo(true, PAPER, curve="srgb", bits=8, seed=0)[0], "srgb")
    g = _zero_generator(NetworkConfig(width=0.125, base="heuristic"))
    two = synthesize(g, photo, settings=PAPER)
    four = expand(g, photo, 4, PAPER)
    assert four.shape == (1, 128, 128)
    assert torch.allclose(F.avg_pool2d(four.roughness, 2), two.roughness, atol=1e-4)


def test_trainer_with_a_base_renders_the_heuristic_at_first():
    """Before any step, a zero-output generator's render of a tile equals the render of the base's crop,
    and the base crop lies under the generator input (its 2x2 means match the heuristic there)."""
    true = preset("red_bricks", 64, seed=0)
    photo = to_linear(flash_photo(true, PAPER, curve="srgb", bits=8, seed=0)[0], "srgb")
    cfg = FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), tile=32, iterations=1)
    trainer = Trainer(photo, cfg, torch.device("cpu"))
    heur = heuristic_maps(photo, settings=trainer.settings)
    crop = trainer.base_crop(10, 20)
    assert crop.shape[-2:] == (32, 32)
    r = F.avg_pool2d(torch.sigmoid(crop[:, 4:5]), 2)
    assert torch.allclose(r, heur.roughness[..., 18:34, 28:44], atol=1e-4)
    trainer.iteration()  # runs end to end


def test_a_base_needs_the_upsample_alignment_and_the_2x_network():
    """Configs that cannot follow the photo's layout at 2x are refused."""
    with pytest.raises(UserError, match="upsample"):
        TrainConfig(network=NetworkConfig(base="heuristic"), align="tile")
    with pytest.raises(UserError, match="pixel-aligned"):
        NetworkConfig(base="heuristic", pixel_aligned=True)
    with pytest.raises(UserError, match="base must be"):
        NetworkConfig(base="guessed")


def test_training_returns_its_base_and_expansion_reuses_it():
    """train() returns the base it trained on (the heuristic's of the photo, at the photo's size), and
    expanding with it gives the maps that recomputing it gives."""
    from matforge.methods.egsr2020.train import train

    true = preset("red_bricks", 64, seed=0)
    photo = to_linear(flash_photo(true, PAPER, curve="srgb", bits=8, seed=0)[0], "srgb")
    cfg = FAST.replace(tile=32, iterations=2, preview_every=0, checkpoint_every=0)
    run = train(photo, cfg, progress=False, device="cpu")
    assert run.base.shape == (1, 6, 64, 64)
    assert torch.allclose(run.base, heuristic_base(photo, cfg.render_settings(), relief=cfg.network.base_relief))
    again = expand(run.generator, photo, 2, cfg.render_settings())
    reused = expand(run.generator, photo, 2, cfg.render_settings(), base=run.base)
    for name in ("diffuse", "specular", "roughness", "normal", "height"):
        assert torch.allclose(getattr(again, name), getattr(reused, name), atol=1e-6), name


@pytest.mark.parametrize("tile, at_1x", [(64, True), (32, False)])
def test_discriminator_judges_renders_at_the_photos_texel_density(tile, at_1x):
    """With area alignment the discriminator sees the 2x render averaged to the photo's pixels beside the
    generator's input region (both tile/2 px), not the 2x render beside the 1x candidate tile; inputs too
    small for its four stride-2 layers keep the 2x comparison."""
    true = preset("red_bricks", 128, seed=0)
    photo = to_linear(flash_photo(true, PAPER, curve="srgb", bits=8, seed=0)[0], "srgb")
    cfg = FAST.replace(network=NetworkConfig(width=0.125, base="heuristic"), tile=tile, iterations=1)
    trainer = Trainer(photo, cfg, torch.device("cpu"))
    seen = []
    real_logits = trainer._logits
    trainer._logits = lambda image: (seen.append(tuple(image.shape[-2:])), real_logits(image))[1]
    trainer.iteration()
    side = tile // 2 if at_1x else tile
    assert trainer.judge_at_1x is at_1x
    assert set(seen) == {(side, side)}
