"""Metrics of :mod:`matforge.eval.metrics`, each on cases with a known answer."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from matforge.errors import UserError
from matforge.eval import metrics as M
from matforge.materials.maps import MaterialMaps, srgb_to_linear
from matforge.simulation.photo import NOVEL_CONDITIONS
from matforge.materials.procedural import preset, spectral_noise


def flat_maps(h: int, w: int, diffuse_srgb: float = 0.5, specular: float = 0.04, roughness: float = 0.5,
              normal: torch.Tensor | None = None) -> MaterialMaps:
    d = srgb_to_linear(torch.full((1, 3, h, w), diffuse_srgb, dtype=torch.float64))
    n = torch.zeros(1, 3, h, w, dtype=torch.float64)
    n[:, 2] = 1.0
    return MaterialMaps(diffuse=d, specular=torch.full((1, 1, h, w), specular, dtype=torch.float64),
                        roughness=torch.full((1, 1, h, w), roughness, dtype=torch.float64),
                        normal=n if normal is None else normal)


def roll_maps(maps: MaterialMaps, offsets: list[tuple[int, int]]) -> MaterialMaps:
    """Each of diffuse, specular, roughness, normal rolled by its own (dy, dx)."""
    names = ("diffuse", "specular", "roughness", "normal")
    return MaterialMaps(**{n: torch.roll(getattr(maps, n), o, dims=(-2, -1)) for n, o in zip(names, offsets)})


# --- pixel-aligned ---------------------------------------------------------------------------
def test_rmse_known_value():
    """RMSE of a constant difference 0.5 is 0.5, per batch item."""
    a = torch.zeros(2, 3, 4, 4)
    b = torch.cat([torch.full((1, 3, 4, 4), 0.5), torch.zeros(1, 3, 4, 4)])
    assert torch.allclose(M.rmse(a, b), torch.tensor([0.5, 0.0]))


def test_angular_error_known_angles():
    """The angle between +z and a normal tilted by θ is θ, down to 0.01°, where acos would lose it."""
    theta = torch.tensor([0.01, 1.0, 30.0, 89.0], dtype=torch.float64)
    t = torch.deg2rad(theta).view(1, 1, 1, 4)
    tilted = torch.cat([torch.sin(t), torch.zeros_like(t), torch.cos(t)], dim=1)
    up = torch.zeros_like(tilted)
    up[:, 2] = 1.0
    assert torch.allclose(M.angular_error_deg(tilted, up).flatten(), theta, atol=1e-9)


def test_map_errors_known_values():
    """Diffuse 0.5 vs 0.6 in sRGB gives RMSE 0.1 whatever the linear values; specular 0.04 vs 0.07 gives
    0.03; roughness 0.5 vs 0.8 gives 0.3; normals off by 30° on 10 % of the pixels give a mean of 3°
    and a 95th percentile of 30°."""
    h, w = 10, 10
    true = flat_maps(h, w)
    t = math.radians(30.0)
    n = true.normal.clone()
    n[:, 0, 0, :] = math.sin(t)
    n[:, 2, 0, :] = math.cos(t)
    pred = flat_maps(h, w, diffuse_srgb=0.6, specular=0.07, roughness=0.8, normal=n)
    err = M.map_errors(pred, true)
    assert err["diffuse_rmse_srgb"] == pytest.approx(0.1, abs=1e-6)
    assert err["specular_rmse"] == pytest.approx(0.03, abs=1e-9)
    assert err["roughness_rmse"] == pytest.approx(0.3, abs=1e-9)
    assert err["normal_mean_deg"] == pytest.approx(3.0, abs=1e-6)
    assert err["normal_p95_deg"] == pytest.approx(30.0, abs=1e-6)
    assert all(v == pytest.approx(0.0, abs=1e-9) for v in M.map_errors(true, true).values())


def test_map_errors_need_aligned_maps():
    """Maps of different sizes are refused with a hint to use the synthesis metrics."""
    with pytest.raises(UserError, match="synthesis metrics"):
        M.map_errors(flat_maps(8, 8), flat_maps(16, 16))


def test_render_errors_zero_for_identical_and_positive_otherwise(lpips_weights):
    """Renders of identical maps agree exactly under every novel condition (RMSE 0, SSIM 1, LPIPS 0);
    a rougher prediction gives positive errors, and every condition is reported."""
    true = preset("red_bricks", 32, seed=0)
    same = M.render_errors(true, true)
    assert {k.split("/")[0] for k in same} == {c.name for c in NOVEL_CONDITIONS} | {"mean"}
    assert same["mean/rmse_srgb"] == 0.0 and same["mean/lpips"] == 0.0
    assert same["mean/ssim"] == pytest.approx(1.0, abs=1e-6)
    rough = MaterialMaps(diffuse=true.diffuse, specular=true.specular, roughness=(true.roughness + 0.3).clamp(0, 1),
                         normal=true.normal)
    err = M.render_errors(rough, true)
    assert err["mean/rmse_srgb"] > 0.005 and err["mean/ssim"] < 1.0 and err["mean/lpips"] > 0.0


# --- distribution distances ------------------------------------------------------------------
def test_sliced_wasserstein_of_a_translation():
    """Translating a point set by t moves every projection by θ·t, so SW₂² = mean over θ of (θ·t)²;
    in one dimension SW₂ = |t|."""
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(500, 1, generator=gen, dtype=torch.float64)
    assert float(M.sliced_wasserstein(a, a + 0.3)) == pytest.approx(0.3, abs=1e-12)
    a = torch.randn(400, 3, generator=gen, dtype=torch.float64)
    t = torch.tensor([0.2, -0.5, 1.0], dtype=torch.float64)
    dirs = torch.randn(3, 16, generator=gen, dtype=torch.float64)
    dirs = dirs / dirs.norm(dim=0)
    expected = math.sqrt(float(((t @ dirs) ** 2).mean()))
    assert float(M.sliced_wasserstein(a, a + t, directions=dirs)) == pytest.approx(expected, abs=1e-12)


def test_sliced_wasserstein_compares_sets_of_different_size():
    """Evenly spaced samples of U(0, 1) at N and 3N points are close (quantile matching); a shifted set is
    as far as its shift."""
    a = ((torch.arange(100, dtype=torch.float64) + 0.5) / 100).view(-1, 1)
    b = ((torch.arange(300, dtype=torch.float64) + 0.5) / 300).view(-1, 1)
    assert float(M.sliced_wasserstein(a, b)) < 2e-3
    assert float(M.sliced_wasserstein(a, b + 0.25)) == pytest.approx(0.25, abs=2e-3)


def test_gram_matrix_known_value():
    """For features [[1, 2], [3, 4]] (channel 0) and [[0, 1], [0, 1]] (channel 1), G = F Fᵀ / 4."""
    f = torch.tensor([[[1.0, 2.0], [3.0, 4.0]], [[0.0, 1.0], [0.0, 1.0]]]).unsqueeze(0)
    expected = torch.tensor([[30.0, 6.0], [6.0, 2.0]]) / 4.0
    assert torch.allclose(M.gram_matrix(f)[0], expected)


def test_vgg_statistics_see_texture_not_position(lpips_weights):
    """SWD and Gram distances of VGG features are 0 for an image and itself, and small against a rolled
    copy (same texture, other positions) or a 2x2 tiling (a result twice the size at the same pixel
    scale) compared with another texture."""
    bricks = M.synthesis_renders(preset("red_bricks", 48, seed=0))
    ref = M.vgg_features(bricks)
    rolled = M.vgg_features(torch.roll(bricks, (17, 23), (-2, -1)))
    tiled = M.vgg_features(bricks.repeat(1, 1, 2, 2))
    wood = M.vgg_features(M.synthesis_renders(preset("varnished_oak", 48, seed=0)))
    assert float(M.swd_features(ref, ref)) == 0.0 and float(M.gram_features(ref, ref)) == 0.0
    for dist in (M.swd_features, M.gram_features):
        far = float(dist(wood, ref))
        assert float(dist(rolled, ref)) < 0.5 * far, dist.__name__
        assert float(dist(tiled, ref)) < 0.5 * far, dist.__name__


# --- cross-map consistency -------------------------------------------------------------------
def test_consistency_separates_joint_from_independent_synthesis():
    """Maps rolled jointly (a consistent re-synthesis) score near 1; the same maps each rolled by its own
    offset (synthesised separately) score far lower, near 0 (periodic bricks shifted against each other
    keep some structured dependence, so not exactly 0)."""
    ref = preset("red_bricks", 96, seed=1)
    joint = roll_maps(ref, [(13, 29)] * 4)
    separate = roll_maps(ref, [(13, 29), (40, 7), (21, 50), (5, 33)])
    c_joint = M.cross_map_consistency(joint, ref)
    c_sep = M.cross_map_consistency(separate, ref)
    assert c_joint > 0.8 and abs(c_sep) < 0.35 and c_joint - c_sep > 0.7, (c_joint, c_sep)


def test_consistency_of_a_result_equal_to_its_reference_is_one():
    """A result equal to its reference samples the same patches: distance 0, score exactly 1, also when
    the maps have more patch positions than are sampled."""
    ref = preset("granite", 80, seed=0)
    assert M.cross_map_consistency(ref, ref, n_points=1000) == 1.0
    assert M.sliced_copula_distance(ref, ref, n_points=1000)["distance"] == 0.0


def test_consistency_ignores_increasing_remappings_of_a_map():
    """The maps' values are replaced by their ranks first, so increasing remappings of single maps
    (roughness², a gamma on diffuse, an affine specular) change nothing, with any patch size. (In
    float64, so that the remappings keep distinct values distinct.)"""
    ref = preset("brown_leather", 48, seed=2).map(lambda t: t.double())
    other = roll_maps(ref, [(0, 0), (5, 9), (0, 0), (11, 3)])

    def remapped(m: MaterialMaps) -> MaterialMaps:
        return MaterialMaps(diffuse=m.diffuse ** 0.5, specular=0.5 * m.specular + 0.1, roughness=m.roughness ** 2,
                            normal=m.normal)

    assert M.cross_map_consistency(remapped(ref), ref) == 1.0
    assert M.cross_map_consistency(remapped(other), ref) == M.cross_map_consistency(other, ref)
    assert M.cross_map_consistency(other, remapped(ref)) == M.cross_map_consistency(other, ref)


def test_consistency_leaves_constant_maps_out():
    """A map constant in either set (within one 8-bit step) is left out: making the result's specular
    constant scores as making both constant; with fewer than two varying maps the score is NaN."""
    ref = preset("white_tiles", 48, seed=0)
    other = roll_maps(ref, [(0, 0), (0, 0), (7, 7), (0, 0)])

    def flat_specular(m: MaterialMaps) -> MaterialMaps:
        return MaterialMaps(diffuse=m.diffuse, specular=torch.full_like(m.specular, 0.04) + 1e-3 * m.specular,
                            roughness=m.roughness, normal=m.normal)

    assert M.sliced_copula_distance(flat_specular(other), ref)["maps"] == 3
    assert M.cross_map_consistency(flat_specular(other), ref) == \
        M.cross_map_consistency(flat_specular(other), flat_specular(ref))
    assert math.isnan(M.cross_map_consistency(flat_maps(16, 16), ref))
    assert math.isnan(M.cross_map_consistency(ref, flat_maps(48, 48)))


def test_consistency_mask_scores_only_the_synthesised_part():
    """A result whose left half is its source and whose right half holds separately shifted maps scores
    near 1 on its left half and near 0 on its right half (the ``mask``)."""
    ref = preset("red_bricks", 64, seed=3)
    separate = roll_maps(ref, [(0, 0), (23, 40), (9, 17), (31, 5)])
    both = MaterialMaps(**{n: torch.cat([getattr(ref, n), getattr(separate, n)], dim=-1)
                           for n in ("diffuse", "specular", "roughness", "normal")})
    right = torch.zeros(64, 128, dtype=torch.bool)
    right[:, 64:] = True
    assert M.cross_map_consistency(both, ref, mask=~right) > 0.8
    assert abs(M.cross_map_consistency(both, ref, mask=right)) < 0.25
    with pytest.raises(UserError, match="mask"):
        M.cross_map_consistency(both, ref, mask=right[:, :64])


# --- tileability -----------------------------------------------------------------------------
def test_seam_score_ramp_and_constant():
    """A ramp scores about its width (a wrap jump of 1 against steps of 1/W); a constant image scores 1."""
    _, x = torch.meshgrid(torch.arange(32.0), torch.arange(48.0), indexing="ij")
    assert float(M.seam_score((x / 48).view(1, 1, 32, 48))) > 20.0
    assert float(M.seam_score(torch.ones(1, 3, 8, 8))) == pytest.approx(1.0)


def test_seam_score_periodic_noise_and_its_crop():
    """Random periodic noise (integer frequencies only) scores ≈ 1; an off-period crop of it, ≫ 1."""
    for seed in range(4):
        noise = spectral_noise(torch.Generator().manual_seed(seed), 128, 128).view(1, 1, 128, 128)
        assert 0.85 < float(M.seam_score(noise)) < 1.15
        assert float(M.seam_score(noise[..., :100, :100])) > 1.6


def test_seam_scores_of_a_tileable_material():
    """Every map of a procedural (periodic) leather scores ≈ 1."""
    scores = M.seam_scores(preset("brown_leather", 64, seed=0))
    assert all(0.8 < v < 1.2 for v in scores.values()), scores


def test_synthesis_metrics_of_reference_itself(lpips_weights):
    """A result equal to the reference has zero feature distances and full consistency with the truth and
    with its source; without a source the synthesis consistency is NaN."""
    ref = preset("red_bricks", 48, seed=0)
    out = M.synthesis_metrics(ref, ref, source=ref)
    assert out["swd_vgg"] == 0.0 and out["gram_vgg"] == 0.0
    assert out["truth_consistency"] == 1.0 and out["synthesis_consistency"] == 1.0
    assert set(out) >= {"seam/diffuse", "seam/normal"}
    assert math.isnan(M.synthesis_metrics(ref, ref)["synthesis_consistency"])


# ---------------------------------------------------------------------------------------------
# flash imprint
# ---------------------------------------------------------------------------------------------
def test_flash_imprint_is_zero_for_constant_and_stationary_maps():
    from matforge.eval.metrics import flash_imprint

    mean, contrast = flash_imprint(torch.full((1, 1, 64, 64), 0.4))
    assert abs(float(mean)) < 1e-6 and abs(float(contrast)) < 1e-6
    noise = torch.rand(1, 1, 256, 256, generator=torch.Generator().manual_seed(0))
    mean, contrast = flash_imprint(noise)
    assert abs(float(mean)) < 0.02 and abs(float(contrast)) < 0.05


def test_flash_imprint_sees_a_blob_and_a_contrast_change_at_the_highlight():
    from matforge.eval.metrics import flash_imprint

    yy, xx = torch.meshgrid(torch.arange(128.0), torch.arange(128.0), indexing="ij")
    r = torch.sqrt((yy - 63.5) ** 2 + (xx - 63.5) ** 2) / 128
    blob = (0.3 + 0.4 * torch.exp(-(r / 0.08) ** 2)).view(1, 1, 128, 128)
    mean, _ = flash_imprint(blob)
    assert float(mean) > 0.3
    noise = torch.rand(1, 1, 128, 128, generator=torch.Generator().manual_seed(1)) - 0.5
    loud = 0.5 + noise * torch.where(r < 0.15, 0.4, 0.1).view(1, 1, 128, 128)
    _, contrast = flash_imprint(loud)
    assert float(contrast) > 1.5
    # off-centre highlight: scored around the given centre
    mean_here, _ = flash_imprint(torch.roll(blob, 20, dims=-1), centre=(63.5, 83.5))
    assert abs(float(mean_here) - float(mean)) < 0.05


def test_imprint_scores_cover_four_maps():
    from matforge.eval.metrics import imprint_scores
    from matforge.materials.procedural import preset

    scores = imprint_scores(preset("denim", 64, seed=0))
    assert {"imprint/diffuse/mean", "imprint/height/contrast", "imprint/max"} <= set(scores)
    assert scores["imprint/max"] < 0.15
    with pytest.raises(UserError):
        from matforge.eval.metrics import flash_imprint
        flash_imprint(torch.zeros(1, 3, 64, 64))


def test_imprint_vs_truth_is_zero_for_the_truth_and_sees_an_added_imprint():
    """A map with its own bright centre scores an imprint; against itself it differs by nothing, and a capture
    that adds the flash to it differs by what was added."""
    from matforge.eval.metrics import imprint_scores, imprint_vs_truth
    from matforge.materials.procedural import preset

    truth = preset("denim", 96, seed=0)
    yy, xx = torch.meshgrid(torch.arange(96.0), torch.arange(96.0), indexing="ij")
    spot = 1.0 + 0.6 * torch.exp(-((yy - 47.5) ** 2 + (xx - 47.5) ** 2) / 120.0)
    bright = dataclasses.replace(truth, diffuse=(truth.diffuse * spot).clamp(0, 1))
    assert imprint_scores(bright)["imprint/max"] > 0.15
    assert imprint_vs_truth(imprint_scores(bright), imprint_scores(bright)) == 0.0
    added = imprint_vs_truth(imprint_scores(bright), imprint_scores(truth))
    assert abs(added - imprint_scores(bright)["imprint/diffuse/mean"]) < 0.1 and added > 0.15


def test_novel_light_rmse_and_the_cross_position_statistic():
    """novel_light_rmse with one settings object is render_errors' mean RMSE; the cross-position statistic of a
    uniform plane's own maps against its photo is zero, and positive for maps of another material."""
    from matforge.eval.metrics import cross_position_statistic, novel_light_rmse, render_errors
    from matforge.materials import procedural
    from matforge.render.flash import PAPER, render

    true = procedural.preset("denim", 96)
    pred = procedural.preset("linen", 96)
    assert novel_light_rmse(pred, PAPER, true, PAPER) == pytest.approx(
        render_errors(pred, true, PAPER, lpips_net=None)["mean/rmse_srgb"], rel=1e-6)
    flat = MaterialMaps(diffuse=torch.full((1, 3, 96, 96), 0.4), specular=torch.full((1, 1, 96, 96), 0.04),
                        roughness=torch.full((1, 1, 96, 96), 0.5), normal=torch.tensor([0.0, 0, 1]).view(1, 3, 1, 1)
                        .expand(1, 3, 96, 96).contiguous())
    photo = render(flat, PAPER)
    assert cross_position_statistic(flat, photo, tile=32, pairs=20) < 1e-6
    assert cross_position_statistic(pred, photo, tile=32, pairs=20) > 0.01


def test_the_novel_light_rmse_after_a_gain_ignores_the_exposure_only():
    """Maps whose albedos are all halved render at half the light everywhere: after one gain they score as the truth
    (0); another material does not."""
    from matforge.eval.metrics import novel_light_rmse, novel_light_rmse_after_gain
    from matforge.materials import procedural
    from matforge.render.flash import PAPER

    true = procedural.preset("denim", 64)
    dim = dataclasses.replace(true, diffuse=0.5 * true.diffuse, specular=0.5 * true.specular)
    assert novel_light_rmse(dim, PAPER, true, PAPER) > 0.05
    assert novel_light_rmse_after_gain(dim, true, PAPER) < 1e-3   # Schlick's Fresnel is not quite linear in F0
    other = procedural.preset("linen", 64)
    assert novel_light_rmse_after_gain(other, true, PAPER) > 0.02
