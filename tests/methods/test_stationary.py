"""The stationary inverse rendering: its maps do not carry the flash, and it improves on its own base."""

import dataclasses
import pytest
import torch

from matforge.errors import UserError
from matforge.eval.metrics import chroma_imprint, imprint_scores
from matforge.simulation.photo import flash_photo, to_linear
from matforge.materials.procedural import preset
from matforge.methods.heuristic import heuristic_maps
from matforge.methods.stationary import (BASE_RELIEF, StationaryConfig, _gauss, calibrated_stationarity,
                                         learned_base, placebo_rings, ring_spread, ring_weights, shading_leak,
                                         shading_leak_under, stationary_maps)
from matforge.render.flash import PAPER, render


@pytest.fixture(scope="module")
def leather():
    """A glossy, bumpy leather at 128 px: the heuristic's maps carry its flash."""
    maps = preset("brown_leather", 128, seed=0)
    encoded, _ = flash_photo(maps, PAPER, seed=0)
    return maps, to_linear(encoded)


def test_fourier_blur_matches_a_direct_gaussian():
    import kornia.filters

    x = torch.rand(1, 2, 60, 50, generator=torch.Generator().manual_seed(0))
    direct = kornia.filters.gaussian_blur2d(x, (19, 19), (3.0, 3.0), border_type="reflect")
    assert float((_gauss(x, 3.0) - direct).abs().max()) < 2e-3


def test_rings_cover_the_photo_and_spread_sees_radial_trends():
    rings = ring_weights(64, 64, None)
    assert torch.allclose(rings.sum(dim=(-2, -1)), torch.ones(rings.shape[0]))
    yy, xx = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
    radial = torch.sqrt((yy - 31.5) ** 2 + (xx - 31.5) ** 2).view(1, 1, 64, 64)
    flat = torch.ones(1, 1, 64, 64)
    assert float(ring_spread(flat, rings)) < 1e-10
    assert float(ring_spread(radial + 1.0, rings)) > 0.3
    # a trend across the photo (not around the flash) is not penalised as much as a radial one
    ramp = (xx + 1.0).view(1, 1, 64, 64)
    assert float(ring_spread(ramp, rings)) < 0.01 * float(ring_spread(radial, rings))


def test_maps_lose_the_flash_imprint(leather):
    truth, photo = leather
    base = heuristic_maps(photo, settings=PAPER, relief=BASE_RELIEF)
    result = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=60), base=base)
    before, after = imprint_scores(base), imprint_scores(result)
    assert before["imprint/max"] > 0.3
    assert after["imprint/max"] < 0.5 * before["imprint/max"]
    assert result.shape == base.shape and result.height is not None
    # the fit still re-renders the photo
    err = (render(result, PAPER).clamp(0, 1) - photo.clamp(0, 1)).abs().mean()
    assert float(err) < 0.03


def test_snapshots_history_and_progress(leather):
    _, photo = leather
    snaps = {0: None, 5: None, 10: None, 99: None}
    history, ticks = [], []
    out = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=10), snapshots=snaps,
                          history=history, progress=lambda i, n: ticks.append((i, n)))
    assert snaps[0] is not None and snaps[5] is not None and snaps[99] is None
    assert torch.equal(snaps[10].diffuse, out.diffuse)
    assert ticks[-1] == (10, 10) and history[0][0] == 0 and "render" in history[0][1]


def test_zero_iterations_is_the_base(leather):
    """Without the result's chroma smoothing (its own test), 0 steps give the base's maps."""
    _, photo = leather
    base = heuristic_maps(photo, settings=PAPER, relief=BASE_RELIEF)
    out = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=0, equalise_base=False,
                                                                         chroma_sigma=0.0), base=base)
    assert float((out.diffuse - base.diffuse).abs().max()) < 2e-3
    assert float((out.normal - base.normal).abs().max()) < 1e-4
    # the equalised base keeps the diffuse and changes only the height's contrast
    eq = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=0, chroma_sigma=0.0), base=base)
    assert float((eq.diffuse - base.diffuse).abs().max()) < 2e-3
    assert imprint_scores(eq)["imprint/height/contrast"] < imprint_scores(base)["imprint/height/contrast"]


@pytest.mark.parametrize("kwargs", [{"iterations": -1}, {"lr": 0}, {"relief": 5.0}, {"lambda_base": -1.0},
                                    {"diffuse_floor": 1.0}, {"chroma_sigma": -1.0}, {"chroma_range": 0.0}])
def test_bad_config(kwargs):
    with pytest.raises(UserError):
        StationaryConfig(**kwargs)


def test_bad_photo_shape():
    with pytest.raises(UserError, match="one photo"):
        stationary_maps(torch.rand(2, 3, 64, 64))


def test_demo_photo_scores_are_pinned():
    """The bundled example photo, prepared as `matforge capture` prepares it (at a 256 px working size to
    keep the suite fast): the heuristic's maps carry the flash, the default capture's do not (every map's
    mean and local-contrast imprint within ±0.15)."""
    from pathlib import Path

    from matforge.io.images import read_photo_tensor
    from matforge.io.prepare import prepare_photo

    photo = Path(__file__).resolve().parents[2] / "examples" / "leather_flash.png"
    linear, _ = read_photo_tensor(photo, curve="srgb", min_side=64)
    prepared, _ = prepare_photo(linear, working_size=256, allow_upscale=False, edge_highlight="centre")
    heuristic = imprint_scores(heuristic_maps(prepared, settings=PAPER))
    maps = stationary_maps(prepared, settings=PAPER)
    result = imprint_scores(maps)
    assert heuristic["imprint/max"] > 0.4
    assert result["imprint/max"] <= 0.15, result
    # nor does its diffuse keep the flash's colour (the paler disc of white light under the highlight)
    assert chroma_imprint(maps.diffuse) <= 0.15


def test_a_photo_without_any_highlight():
    """A Lambertian sample: the base's fit finds no specular (s = 0); the fit still runs and stays finite."""
    maps = preset("denim", 96, seed=0)
    maps.specular = torch.zeros_like(maps.specular)
    encoded, _ = flash_photo(maps, PAPER, seed=0)
    out = stationary_maps(to_linear(encoded), settings=PAPER, config=StationaryConfig(iterations=5))
    assert bool(torch.isfinite(out.diffuse).all()) and float(out.specular.max()) < 0.05


def test_equalise_contrast_flattens_a_radial_contrast_and_keeps_the_pattern():
    from matforge.methods.stationary import equalise_contrast

    gen = torch.Generator().manual_seed(0)
    noise = torch.rand(1, 1, 128, 128, generator=gen) - 0.5
    yy, xx = torch.meshgrid(torch.arange(128.0), torch.arange(128.0), indexing="ij")
    r = torch.sqrt((yy - 63.5) ** 2 + (xx - 63.5) ** 2) / 128
    loud = 0.5 + noise * (0.1 + 0.3 * torch.exp(-(r / 0.12) ** 2)).view(1, 1, 128, 128)
    before = imprint_scores_of(loud)
    out = equalise_contrast(loud, ring_weights(128, 128, None), 2.0)
    assert before > 0.8 and abs(imprint_scores_of(out)) < 0.3 * before   # soft rings: not a perfect flattening
    assert float(torch.corrcoef(torch.stack([out.flatten(), loud.flatten()]))[0, 1]) > 0.8


def imprint_scores_of(x):
    from matforge.eval.metrics import flash_imprint

    return float(flash_imprint(x)[1])


def test_joint_term_sees_a_change_of_shape_at_equal_contrast():
    from matforge.methods.stationary import joint_stationarity_loss

    gen = torch.Generator().manual_seed(1)
    z = torch.rand(1, 1, 96, 96, generator=gen)
    yy, xx = torch.meshgrid(torch.arange(96.0), torch.arange(96.0), indexing="ij")
    inside = (((yy - 47.5) ** 2 + (xx - 47.5) ** 2).sqrt() < 20).view(1, 1, 96, 96)
    rings = ring_weights(96, 96, None)
    same = 0.5 + 0.2 * z
    flipped = torch.where(inside, 0.5 - 0.2 * z, 0.5 + 0.2 * z)   # same contrast, opposite relation to z
    assert float(joint_stationarity_loss(flipped, z, rings, 1.5)) > 10 * float(joint_stationarity_loss(same, z, rings, 1.5))


def test_large_photos_go_coarse_to_fine(leather):
    """Above ``coarse_side`` most steps run on a smaller copy; the variables carry over (the gain and the
    global values found on the copy are where the full-size steps start) and the progress counts all steps."""
    _, photo = leather
    ticks, state = [], {}
    cfg = StationaryConfig(iterations=12, coarse_side=64, coarse_share=0.75)
    out = stationary_maps(photo, settings=PAPER, config=cfg, progress=lambda i, n: ticks.append((i, n)),
                          state=state)
    assert out.shape == (1, 128, 128)
    assert [i for i, _ in ticks] == list(range(1, 13)) and {n for _, n in ticks} == {12}
    assert state["dz"].shape[-2:] == (128, 128) and float(state["dz"].abs().max()) > 0.0
    assert float(state["log_gain"]) != 0.0   # the default fits the relief's gain, carried from the copy
    fine_only = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=3, coarse_side=None))
    assert not torch.equal(out.diffuse, fine_only.diffuse)


def test_relief_priors_start_from_their_bases(leather):
    """Iteration 0 of the learned prior, its contrast not equalised, is its base (the relief prior's height); "both" adds half the
    heuristic's equalised height to it, so its normals differ from both single priors; an unknown prior is refused."""
    from matforge.methods.stationary import learned_base

    _, photo = leather
    base = learned_base(photo, PAPER)
    learned = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=0, relief_prior="learned",
                                                                             equalise_base=False))
    assert float((learned.normal - base.normal).abs().max()) < 1e-4
    both = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=0))
    heur = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=0, relief_prior="heuristic"))
    assert float((both.normal - learned.normal).abs().max()) > 1e-3
    assert float((both.normal - heur.normal).abs().max()) > 1e-3
    with pytest.raises(UserError, match="relief prior"):
        StationaryConfig(relief_prior="magic")


def test_deshaded_diffuse_follows_the_relief(leather):
    """With ``deshade`` the diffuse is the flat-lit diffuse over the current relief's shading: fitting the
    relief's gain alone changes the diffuse with it, and the input view's diffuse shading (diffuse times
    cosine) stays where it was; without it the diffuse stays the base's."""
    from matforge.render.flash import light_and_view, surface_points

    _, photo = leather
    snaps = {0: None}
    # the deshaded diffuse alone: the one from the photo follows the lobe's change with the relief too
    cfg = StationaryConfig(iterations=30, fitted=("relief_gain",), lr=0.05, from_photo=False)
    result = stationary_maps(photo, settings=PAPER, config=cfg, snapshots=snaps)
    start = snaps[0]
    assert not torch.equal(result.normal, start.normal) and not torch.equal(result.diffuse, start.diffuse)
    l = light_and_view(surface_points(128, 128, pixel_centers=PAPER.pixel_centers), PAPER)[0]

    def lit(m):
        return m.diffuse * (m.normal * l).sum(dim=1, keepdim=True)

    inside = ((start.diffuse > 0.01) & (start.diffuse < 0.99) & (result.diffuse > 0.01) & (result.diffuse < 0.99)).all(1)
    assert float((lit(result) - lit(start)).abs().amax(1)[inside].mean()) < 1e-3
    frozen = stationary_maps(photo, settings=PAPER, config=dataclasses.replace(cfg, deshade=False))
    assert float((frozen.diffuse - stationary_maps(photo, settings=PAPER, config=dataclasses.replace(
        cfg, deshade=False, iterations=0)).diffuse).abs().max()) < 1e-6


def test_groups_left_out_of_the_fit_keep_their_base_values(leather):
    """``fitted`` names what the fit optimises: without the specular and roughness groups the result keeps the
    base's fitted lobe, without the relief groups its normals are iteration 0's; unknown or no groups are refused."""
    _, photo = leather
    snaps = {0: None}
    cfg = StationaryConfig(iterations=20, fitted=("diffuse",))
    result = stationary_maps(photo, settings=PAPER, config=cfg, snapshots=snaps)
    start = snaps[0]
    assert torch.equal(result.specular, start.specular) and torch.equal(result.roughness, start.roughness)
    assert torch.equal(result.normal, start.normal)
    assert not torch.equal(result.diffuse, start.diffuse)
    full = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=20))
    assert not torch.equal(full.normal, start.normal)
    for bad in ((), ("diffuse", "albedo")):
        with pytest.raises(UserError, match="fitted must name"):
            StationaryConfig(fitted=bad)


def test_learned_start_has_its_contrast_equalised(leather):
    """``equalise_base`` (the default) evens the learned height's local contrast over the rings before the
    fit: its ring spread is smaller than that of the prior's height as it comes."""
    _, photo = leather
    rings = ring_weights(128, 128, None)

    def spread(m):
        z = m.height
        return float(ring_spread((z - _gauss(z, 2.0)).abs(), rings))

    cfg = StationaryConfig(iterations=0, relief_prior="learned")
    assert spread(stationary_maps(photo, settings=PAPER, config=cfg)) < spread(
        stationary_maps(photo, settings=PAPER, config=dataclasses.replace(cfg, equalise_base=False)))


def test_the_tilt_group_leans_the_normals_and_only_when_fitted(leather):
    """The default capture fits no tilt (``extra["tilt"]`` is 0); with the ``"tilt"`` group the fitted slope is
    what the normal map leans by (its mean slope, beside the height's own), and the height does not carry it."""
    _, photo = leather
    plain = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=20))
    assert plain.extra["tilt"] == [0.0, 0.0]
    cfg = StationaryConfig(iterations=20, fitted=("diffuse", "relief_detail", "specular", "roughness", "tilt"))
    tilted = stationary_maps(photo, settings=PAPER, config=cfg)
    t = torch.tensor(tilted.extra["tilt"])
    assert float(t.abs().max()) > 1e-4
    slope = (tilted.normal[:, :2] / tilted.normal[:, 2:3]).mean((0, 2, 3))
    own = (plain.normal[:, :2] / plain.normal[:, 2:3]).mean((0, 2, 3))
    assert torch.allclose(slope - own, t.to(slope.dtype), atol=0.02)
    strong = stationary_maps(photo, settings=PAPER, config=dataclasses.replace(cfg, lambda_tilt=1e4))
    assert float(torch.tensor(strong.extra["tilt"]).abs().max()) < float(t.abs().max())


def test_the_chroma_term_keeps_the_flash_colour_out_of_the_diffuse(leather):
    """White light the fit leaves in the diffuse under the highlight desaturates it there; the chromaticity's
    stationarity term (``lambda_chroma``) removes that imprint, which the channels' own terms leave."""
    _, photo = leather

    def imprint_with(lam: float) -> float:
        cfg = StationaryConfig(iterations=30, lambda_chroma=lam, chroma_sigma=0.0)   # the fit's own diffuse
        return chroma_imprint(stationary_maps(photo, settings=PAPER, config=cfg).diffuse)

    assert imprint_with(0.0) > 0.3
    assert imprint_with(3.0) < 0.15


def _corr(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.flatten() - a.mean(), b.flatten() - b.mean()
    return float((a * b).sum() / (a.norm() * b.norm() + 1e-12))


def test_specular_and_roughness_follow_the_material_and_stay_stationary(leather):
    """The leather's grooves are rougher and less specular than its grain: the fitted specular and roughness
    maps (global functions of the relief and the diffuse, fitted in the highlight) follow the truth's, and
    keep no flash imprint; without their detail groups they are one value each."""
    truth, photo = leather
    maps = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=30))
    assert _corr(maps.roughness, truth.roughness) > 0.4
    assert _corr(maps.specular, truth.specular.mean(1, keepdim=True)) > 0.4
    assert imprint_scores(maps)["imprint/max"] <= 0.15
    flat = stationary_maps(photo, settings=PAPER, config=StationaryConfig(
        iterations=30, fitted=("diffuse", "relief_detail", "specular", "roughness")))
    for m in (flat.roughness, flat.specular):
        assert float(m.amax()) == float(m.amin())


def test_the_diffuse_floor_lifts_a_clipped_channel_under_the_highlight_only(leather):
    """A channel of the starting diffuse clipped to 0 (the heuristic's guess under the highlight) starts from a
    fraction of its mean where the highlight is, and stays where the base's fit sees no highlight."""
    _, photo = leather
    base = learned_base(photo, PAPER)
    flat = base.extra["flat_diffuse"].clone()
    flat[:, 2, 48:80, 48:80] = 0.0
    flat[:, 2, :8, :8] = 0.0
    base = dataclasses.replace(base, extra={**base.extra, "flat_diffuse": flat})

    def blue(floor: float) -> tuple[float, float]:
        # the deshaded start alone (with the diffuse from the photo it is the part under the highlight)
        cfg = StationaryConfig(iterations=0, diffuse_floor=floor, from_photo=False, chroma_sigma=0.0)
        m = stationary_maps(photo, settings=PAPER, base=base, config=cfg)
        b = m.diffuse[0, 2]
        return float(b[56:72, 56:72].mean()), float(b[:8, :8].mean())

    centre, corner = blue(0.3)
    assert centre > 5 * blue(0.0)[0] and centre > 5 * corner


def test_from_photo_renders_the_photo_away_from_the_highlight(leather):
    """``from_photo`` (the default): away from the highlight the diffuse is the one that renders the input
    view exactly under the current relief and lobe (the deshaded diffuse does not, where the lobe or the
    relief's glints show), and a relief changed by its fitted gain keeps it so."""
    _, photo = leather
    far = torch.zeros(128, 128, dtype=torch.bool)
    far[:20, :20] = far[-20:, -20:] = True
    # the fit's own diffuse (the result's chroma smoothing, which keeps the intensity, has its own test)
    for cfg in (StationaryConfig(iterations=0, from_photo=True, chroma_sigma=0.0),
                StationaryConfig(iterations=20, from_photo=True, fitted=("relief_gain",), lr=0.05, chroma_sigma=0.0)):
        m = stationary_maps(photo, settings=PAPER, config=cfg)
        off = (render(m, PAPER) - photo).abs().amax(1)[0]
        usable = ((m.diffuse > 0.002) & (m.diffuse < 0.998)).all(1)[0] & far
        assert float(off[usable].mean()) < 2e-3
    held = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=0, from_photo=False))
    assert float((render(held, PAPER) - photo).abs().amax(1)[0][far].mean()) > 2e-3


def test_the_gain_prior_holds_the_reliefs_gains(leather):
    """``lambda_gain`` pulls the fitted relief gains toward their starting values: with a strong prior they move
    less than without one, and it is refused when negative."""
    _, photo = leather
    cfg = StationaryConfig(iterations=40, fitted=("relief_gain", "heuristic_gain"), lr=0.05, lambda_gain=0.0)
    free = stationary_maps(photo, settings=PAPER, config=cfg).extra["relief_gain"]
    held_cfg = dataclasses.replace(cfg, lambda_gain=10.0)
    held = stationary_maps(photo, settings=PAPER, config=held_cfg).extra["relief_gain"]
    start = cfg.relief
    assert abs(free - start) > 0.05
    assert abs(held - start) < 0.5 * abs(free - start)
    with pytest.raises(UserError, match="non-negative"):
        StationaryConfig(lambda_gain=-1.0)


def test_the_correction_reach_keeps_the_diffuse_where_the_photo_shows_it(leather):
    """With ``correction_reach`` the diffuse's fitted correction acts where a lobe of that roughness stands out:
    far from the highlight the fitted diffuse stays the one from the photo; near it the fit still changes it."""
    _, photo = leather
    snaps = {0: None}
    cfg = StationaryConfig(iterations=30, fitted=("diffuse",), correction_reach=None)
    free = stationary_maps(photo, settings=PAPER, config=cfg, snapshots=snaps)
    start = snaps[0].diffuse
    reached = stationary_maps(photo, settings=PAPER, config=dataclasses.replace(cfg, correction_reach=0.3))
    corner, centre = (..., slice(0, 24), slice(0, 24)), (..., slice(52, 76), slice(52, 76))
    moved = {k: float((m.diffuse - start)[corner].abs().mean()) for k, m in (("free", free), ("reached", reached))}
    assert moved["reached"] < 0.2 * moved["free"]
    assert float((reached.diffuse - start)[centre].abs().mean()) > 0.5 * float((free.diffuse - start)[centre].abs().mean())
    with pytest.raises(UserError, match="correction_reach"):
        StationaryConfig(correction_reach=0.0)


def test_placebo_rings_penalise_a_feature_at_the_highlight_not_one_elsewhere():
    """Around the placebo centres a texture's own features show as they do around the highlight: a bright spot
    on the highlight is penalised, the same spot a placebo's distance away (a feature of the material) is not."""
    rings = placebo_rings(96, 96, None, 0.25)
    assert rings.shape[0] == 5 and torch.allclose(rings[0], ring_weights(96, 96, None))
    yy, xx = torch.meshgrid(torch.arange(96.0), torch.arange(96.0), indexing="ij")

    def spot(cy: float) -> torch.Tensor:
        return (1.0 + torch.exp(-((yy - cy) ** 2 + (xx - 47.5) ** 2) / 50.0)).view(1, 1, 96, 96)

    on_flash, elsewhere = ring_spread(spot(47.5), rings), ring_spread(spot(47.5 - 24.0), rings)
    assert on_flash.shape == (5,)
    assert float(calibrated_stationarity(on_flash)) > 0.5 * float(on_flash[0]) > 0
    assert float(calibrated_stationarity(elsewhere)) == 0.0


def test_the_placebo_fit_still_removes_the_flash_from_a_stationary_material(leather):
    _, photo = leather
    base = heuristic_maps(photo, settings=PAPER, relief=BASE_RELIEF)
    result = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=60, placebo=0.25), base=base)
    assert imprint_scores(result)["imprint/max"] < 0.2 * imprint_scores(base)["imprint/max"]
    with pytest.raises(UserError, match="placebo"):
        StationaryConfig(placebo=0.9)


def test_the_default_capture_confines_the_diffuses_correction(leather):
    """The default's correction reaches only where the highlight is (``CORRECTION_REACH``): far from it the fitted
    diffuse stays nearer the photo's than with the reach off."""
    _, photo = leather
    snaps = {0: None}
    default = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=30, fitted=("diffuse",)),
                              snapshots=snaps)
    everywhere = stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=30, fitted=("diffuse",),
                                                                               correction_reach=None))
    corner = (..., slice(0, 24), slice(0, 24))
    moved = {k: float((m.diffuse - snaps[0].diffuse)[corner].abs().mean()) for k, m in (("default", default),
                                                                                      ("everywhere", everywhere))}
    assert moved["default"] < 0.5 * moved["everywhere"]
    assert StationaryConfig().lambda_gain > 0


def test_shading_leak_is_nil_for_true_maps_and_sees_shading_left_in_the_diffuse():
    """A diffuse that keeps its relief's shading under the flash correlates with which way the normals lean
    toward it; the true diffuse does not, and a lean flipped across the highlight is not a pattern of the albedo."""
    from matforge.render.flash import light_and_view, surface_points

    maps = preset("brown_leather", 128, seed=0)
    l_dir = light_and_view(surface_points(128, 128, pixel_centers=PAPER.pixel_centers), PAPER)[0]
    true = float(shading_leak(maps.diffuse, maps.normal, l_dir, 2.0))
    shaded = maps.diffuse * (maps.normal * l_dir).sum(dim=1, keepdim=True).clamp_min(0.0)
    leaked = float(shading_leak(shaded, maps.normal, l_dir, 2.0))
    assert abs(true) < 0.05 and leaked > 0.15   # 0.003 and 0.21: the albedo's own detail dominates the leather
    # the probes' form: the flash of the settings and the imprint score's blur (S/64 = 2 px here)
    assert shading_leak_under(shaded, maps.normal, PAPER) == pytest.approx(leaked, abs=1e-6)


def test_the_start_under_the_highlight_takes_the_level_the_photo_gives(leather):
    """``level_start`` (the default): where the lobe dominates, the fit starts from the base's flat-lit diffuse
    scaled to the level of the diffuse solved from the photo where it does not. A base whose flat-lit diffuse is
    three times too bright (what its lobe leaves unexplained of a glossy dark material's highlight) then starts
    the fit where the unbiased one does; without it the disc under the highlight keeps the bias."""
    _, photo = leather
    n = photo.shape[-1]
    c = (n - 1) / 2
    r = torch.sqrt((torch.arange(n) - c).view(-1, 1) ** 2 + (torch.arange(n) - c).view(1, -1) ** 2) / n
    inner = r < 0.1
    base = learned_base(photo, PAPER)
    biased = dataclasses.replace(base, extra={**base.extra, "flat_diffuse": 3.0 * base.extra["flat_diffuse"]})

    def disc(b, level):
        m = stationary_maps(photo, settings=PAPER, base=b, config=StationaryConfig(iterations=0, level_start=level))
        return float(m.diffuse.mean(1)[0][inner].mean())

    assert StationaryConfig().level_start
    assert disc(biased, True) == pytest.approx(disc(base, True), rel=0.02)   # 0.1294 and 0.1302
    assert disc(biased, False) > 2.0 * disc(base, False)                     # 0.3137 and 0.1301


def test_the_roughness_floor_passes_its_gradient():
    """The fitted roughness is held at ``ROUGHNESS_FLOOR`` but keeps the gradient of the value under it: a pixel the
    roughness's detail sends below the floor can come back (a plain clamp gives it none)."""
    from matforge.methods.stationary import ROUGHNESS_FLOOR, floor_passing_gradient

    x = torch.tensor([0.01, 0.3], requires_grad=True)
    y = floor_passing_gradient(x, ROUGHNESS_FLOOR)
    assert y.tolist() == pytest.approx([ROUGHNESS_FLOOR, 0.3])
    y.sum().backward()
    assert x.grad.tolist() == [1.0, 1.0]
    clamped = torch.tensor([0.01], requires_grad=True)
    clamped.clamp_min(ROUGHNESS_FLOOR).sum().backward()
    assert clamped.grad.tolist() == [0.0]


def test_the_lobe_detail_is_held_after_its_steps(leather):
    """``detail_steps``: the specular's and roughness's detail weights are fitted in the first steps only, the global
    lobe and the other maps go on; with None the weights keep moving. Across the coarse and the fine stage the steps
    count as one budget."""
    _, photo = leather
    held = {3: None, 6: None}
    stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=6, detail_steps=3), snapshots=held)
    assert held[3].extra["brdf_detail"] == held[6].extra["brdf_detail"]
    assert not torch.equal(held[3].extra["fit"], held[6].extra["fit"])   # the global lobe goes on
    assert not torch.equal(held[3].diffuse, held[6].diffuse)
    free = {3: None, 6: None}
    stationary_maps(photo, settings=PAPER, config=StationaryConfig(iterations=6, detail_steps=None), snapshots=free)
    assert free[3].extra["brdf_detail"] == held[3].extra["brdf_detail"]   # the same run until the weights are held
    assert free[3].extra["brdf_detail"] != free[6].extra["brdf_detail"]
    # coarse (4 steps on a 64 px copy) then fine: weights held after 3 steps do not move in the fine stage
    state: dict = {}
    stationary_maps(photo, settings=PAPER, state=state,
                    config=StationaryConfig(iterations=8, detail_steps=3, coarse_side=64, coarse_share=0.5))
    small = {4: None}
    stationary_maps(torch.nn.functional.interpolate(photo, size=(64, 64), mode="area"), settings=PAPER,
                    snapshots=small, config=StationaryConfig(iterations=4, detail_steps=3, coarse_side=None))
    assert state["spec_w"].tolist() == pytest.approx(small[4].extra["brdf_detail"]["specular"], abs=1e-6)
    assert state["rough_w"].tolist() == pytest.approx(small[4].extra["brdf_detail"]["roughness"], abs=1e-6)
    with pytest.raises(UserError, match="detail_steps"):
        StationaryConfig(detail_steps=-1)


def test_the_results_diffuse_has_its_colour_noise_smoothed(leather):
    """The photo's sensor noise and unrendered glints give a brown leather's diffuse colour noise the true map does
    not have: the result keeps each pixel's r + g + b and takes the chromaticity smoothed (``chroma_sigma``), closer
    to the truth's spread; with ``chroma_sigma=0`` it is the fit's own."""
    maps, photo = leather
    config = StationaryConfig(iterations=10)
    raw = stationary_maps(photo, settings=PAPER, config=dataclasses.replace(config, chroma_sigma=0.0))
    out = stationary_maps(photo, settings=PAPER, config=config)
    spread = lambda d: float((d / d.sum(dim=1, keepdim=True)).std(dim=(-2, -1)).mean())  # noqa: E731
    assert torch.allclose(out.diffuse.sum(dim=1), raw.diffuse.sum(dim=1), atol=1e-4)
    assert spread(maps.diffuse) < spread(out.diffuse) < 0.75 * spread(raw.diffuse)
