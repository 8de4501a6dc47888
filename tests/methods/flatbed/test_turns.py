"""Turned scans (:mod:`matforge.methods.flatbed.turns`): the photometric normals against the closed form, the
Lambertian consistency, the turns found in any order, a hand placement registered, and the shipped lamp model's maps
from four turned scans against its maps from one."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
import torch

from matforge.errors import UserError
from matforge.eval.scans import HELD_OUT_SEED, raw_albedo, scan_errors
from matforge.materials.maps import MaterialMaps, luminance
from matforge.methods.flatbed.augment import rotate_normals
from matforge.methods.flatbed.families import generate_material
from matforge.methods.flatbed.infer import estimate, inverse_image
from matforge.methods.flatbed.scanners import SCANNERS, Scanner
from matforge.methods.flatbed.turns import (
    Turn,
    assign_turns,
    combine_turns,
    estimate_turned,
    lambertian_consistency,
    photometric_normals,
    register_turn,
    turn_responses,
    turned_scan,
)

#: A scanner that adds nothing to the lamp's reflection: linear values, no glass, lid or processing.
IDEAL = Scanner("ideal", elevation_deg=50.0, azimuth_deg=90.0, gamma=1.0)


def angle_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.rad2deg(torch.acos((a * b).sum(dim=1).clamp(-1.0, 1.0)))


def with_lobe(maps: MaterialMaps, specular: float, roughness: float) -> MaterialMaps:
    ones = torch.ones_like(maps.roughness)
    return MaterialMaps(diffuse=maps.diffuse, specular=specular * ones, roughness=roughness * ones, normal=maps.normal,
                        opacity=ones, transmittance=0.0 * ones)


def readings(maps: MaterialMaps, scanner: Scanner, ks=(0, 1, 2, 3)) -> torch.Tensor:
    """Each turned scan's linear luminance turned back, ``(K, 1, H, W)``, in units of a flat white layer."""
    scale = math.sin(math.radians(scanner.elevation_deg))
    return torch.cat([luminance(inverse_image(turned_scan(maps, scanner, k), k, False)) / scale for k in ks])


@pytest.fixture(scope="module")
def bricks() -> MaterialMaps:
    torch.set_num_threads(1)
    return generate_material("bricks", 96, HELD_OUT_SEED + 3)


def test_photometric_normals_are_exact_on_a_lambertian_layer(bricks):
    """Four turns of a Lambertian layer under a directional lamp give back its normals (no attached shadows at these
    slopes)."""
    maps = with_lobe(bricks, 0.0, 0.5)
    r = readings(maps, IDEAL)
    n = photometric_normals(r, [90.0 - 90.0 * k for k in range(4)], IDEAL.elevation_deg)
    assert float(angle_deg(n, maps.normal).max()) < 0.05


def test_four_turns_of_a_glossy_sheet_give_its_albedo_without_its_specular():
    """A flat glossy sheet under four turns of a directional lamp: each linear reading is the albedo plus the same
    specular reflection; the combined albedo leaves that reflection out (:func:`~.scanners.specular_reading` of the
    maps' own specular and roughness) and is the sheet's albedo."""
    from matforge.methods.flatbed.scanners import specular_reading

    ones = torch.ones(1, 1, 24, 24)
    albedo = torch.tensor([0.45, 0.3, 0.15]).view(1, 3, 1, 1) * torch.ones(1, 3, 24, 24)
    sheet = MaterialMaps(diffuse=albedo, specular=0.05 * ones, roughness=0.3 * ones,
                         normal=torch.cat([0 * ones, 0 * ones, ones], dim=1), opacity=ones, transmittance=0 * ones)
    scale = math.sin(math.radians(IDEAL.elevation_deg))
    linear = [inverse_image(turned_scan(sheet, IDEAL, k), k, False) / scale for k in range(4)]
    combined, _ = combine_turns([sheet] * 4, linear, [0, 1, 2, 3], [ones] * 4, IDEAL.azimuth_deg, IDEAL.elevation_deg)
    reflected = specular_reading(sheet.specular, sheet.roughness, sheet.normal, IDEAL)
    assert float(reflected.min()) > 0.005
    assert float((linear[0] - albedo).abs().min()) > 0.005
    assert float((combined.diffuse - albedo).abs().max()) < 1e-3


def test_consistency_is_zero_for_lambertian_pixels_and_flags_specular_ones(bricks):
    """Opposite lamps' readings of a Lambertian pixel sum to the same 2 ρ n_z; a glossy coat breaks that."""
    assert float(lambertian_consistency(readings(with_lobe(bricks, 0.0, 0.5), IDEAL)).max()) < 1e-4
    assert float(lambertian_consistency(readings(with_lobe(bricks, 0.3, 0.25), IDEAL)).mean()) > 0.05


def test_turns_are_found_in_any_order(bricks):
    """Turned scans by a real scanner (lamp spread, glass, lid, sharpening, noise, JPEG) given in a shuffled order get
    their own turns; a scan of another sample is refused with a message that says what to do."""
    scanner = SCANNERS["cis_office"]
    first = turned_scan(bricks, scanner, 0, torch.Generator().manual_seed(0))
    order = [3, 1, 2]
    scans = [turned_scan(bricks, scanner, k, torch.Generator().manual_seed(k)) for k in order]
    assert assign_turns([turn_responses(first, s) for s in scans]) == order
    other = turned_scan(generate_material("fabric", 96, HELD_OUT_SEED + 40), scanner, 2)
    with pytest.raises(Exception, match="does not match the first scan"):
        assign_turns([turn_responses(first, other)])


def test_registration_recovers_a_hand_placement():
    """A turned scan of a relief-free sample put back 1.5° and a few pixels off is aligned onto the first (the shading
    cannot bias it here); the recovered rotation is the one applied, and normals follow the same rotation."""
    flat = generate_material("fabric", 128, HELD_OUT_SEED + 5)
    flat = MaterialMaps(diffuse=flat.diffuse, specular=flat.specular, roughness=flat.roughness,
                        normal=torch.cat([0 * flat.normal[:, :2], torch.ones_like(flat.normal[:, 2:])], dim=1),
                        opacity=flat.opacity, transmittance=flat.transmittance)
    scanner = SCANNERS["ccd_archive"]
    first = turned_scan(flat, scanner, 0, torch.Generator().manual_seed(0))
    turned = turned_scan(flat, scanner, 2, torch.Generator().manual_seed(1))
    # the sample 1.5° counter-clockwise and (6.3, -4.2) px off, once turned back
    placed = cv2.getRotationMatrix2D((64.0, 64.0), 1.5, 1.0)
    placed[:, 2] += (6.3, -4.2)
    back = inverse_image(turned, 2, False)[0].permute(1, 2, 0).numpy()
    moved = cv2.warpAffine(np.ascontiguousarray(back), placed, (128, 128), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)
    scan = torch.rot90(torch.from_numpy(moved).permute(2, 0, 1)[None], 2, dims=(-2, -1))
    k, (_, dx, dy) = 2, turn_responses(first, scan)[2]
    turn = register_turn(first, scan, k, (dx, dy))
    assert turn.angle_deg == pytest.approx(1.5, abs=0.02)
    assert np.abs(np.array(turn.matrix) - placed).max() < 0.05
    # resampled with it, the scan is the unmoved one up to the two interpolations' own loss
    aligned = turn.to_reference(scan, (128, 128))[..., 16:-16, 16:-16]
    unmoved = inverse_image(turned, 2, False)[..., 16:-16, 16:-16]
    round_trip = cv2.warpAffine(moved, placed, (128, 128), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    floor = np.abs(round_trip - back)[16:-16, 16:-16].mean()
    assert float((aligned - unmoved).abs().mean()) < 1.05 * floor
    # a normal field seen rotated by the placement comes back as it was
    n = rotate_normals(torch.tensor([0.3, 0.1, 1.0]).view(1, 3, 1, 1).expand(1, 3, 128, 128), 0.0)
    seen = rotate_normals(n, 1.5)
    fixed = Turn(0, tuple(tuple(float(v) for v in row) for row in placed)).normals_to_reference(seen, (128, 128))
    assert float(angle_deg(fixed, n)[0, 20:-20, 20:-20].max()) < 0.1   # float32 acos; the wrong way round is 3°


def test_four_turned_scans_beat_one_with_the_shipped_lamp_model(bricks):
    """The shipped lamp model on an unseen brick wall: from four aligned turns (told), the normals and the albedo are
    closer to the truth than from the first scan alone, and the normals closer than a flat normal by a third."""
    from matforge.methods.flatbed.model_io import load_model

    scanner = SCANNERS["ccd_archive"]
    model = load_model(None, lamp=True)
    scans = [turned_scan(bricks, scanner, k, torch.Generator().manual_seed(k)) for k in range(4)]
    one, _ = estimate(model, scans[0], tta=False, tile=0, lamp=scanner.lamp_side)
    four, extra, turns = estimate_turned(model, scans[0], scans[1:], lamp=scanner.lamp_side, turns=[1, 2, 3],
                                         register=False, tta=False, tile=0)
    e1, e4 = scan_errors(one, bricks), scan_errors(four, bricks)
    flat = scan_errors(MaterialMaps(diffuse=raw_albedo(scans[0]), specular=one.specular, roughness=one.roughness,
                                    normal=torch.cat([0 * one.normal[:, :2], torch.ones_like(one.normal[:, 2:])], 1),
                                    opacity=one.opacity, transmittance=one.transmittance), bricks)
    assert e4["normal_deg"] < e1["normal_deg"] and e4["albedo_rmse"] < e1["albedo_rmse"]
    assert e4["normal_deg"] < 2 / 3 * flat["normal_deg"]
    assert [t.quarter_turns for t in turns] == [1, 2, 3] and extra["turn_weight"].shape == (1, 1, 96, 96)


def test_the_registrations_bias_toward_the_lamps_is_taken_out():
    """Aligned turned scans of a brick wall whose mortar is both dark and low: registered on their pattern, each one
    comes out moved toward its own lamp (the shading moves the pattern), by more than half a pixel for the half turn;
    the common shift that makes the four readings most Lambertian takes that out (:func:`fit_lamp_shift`)."""
    from matforge.methods.flatbed.turns import fit_lamp_shift, lamp_bias_px

    maps = generate_material("bricks", 128, HELD_OUT_SEED)
    scanner = SCANNERS["ccd_archive"].replace(azimuth_deg=90.0)
    scans = [turned_scan(maps, scanner, k, torch.Generator().manual_seed(k)) for k in range(4)]
    turns = [register_turn(scans[0], s, k, turn_responses(scans[0], s)[k][1:]) for k, s in zip((1, 2, 3), scans[1:])]
    biased = max(math.hypot(*t.shift_px) for t in turns)
    lum = [luminance(s.clamp(0, 1) ** scanner.gamma) for s in scans]
    delta = fit_lamp_shift(lum[0], lum[1:], turns, 90.0)
    fixed = [t.shifted(*lamp_bias_px(t, delta, 90.0)) for t in turns]
    # the half turn's lamp is opposite the first's: twice δ along their axis (y, down in the image)
    assert lamp_bias_px(turns[1], 1.5, 90.0) == pytest.approx((0.0, -3.0))
    assert biased > 0.5
    assert max(math.hypot(*t.shift_px) for t in fixed) < 0.25 * biased


def test_the_half_turn_is_registered_through_a_quarter_turn():
    """A pattern whose lamp-dependent shading outweighs its albedo: each scan shows albedo + the relief's slope toward
    its lamp, so the half turn (lit from the other side) barely matches the first scan while the quarter turns match
    both. Registered directly the half turn locks on a wrong peak (4 px off); through the better quarter turn, placed on
    the first scan by its own registration, it is found to within 0.3 px."""
    from matforge.methods.flatbed.turns import _half_turn_through_a_quarter

    g = torch.Generator().manual_seed(5)
    albedo, relief = (cv2.GaussianBlur(torch.randn(160, 160, generator=g).numpy(), (0, 0), 1.5) for _ in range(2))
    gy, gx = np.gradient(cv2.GaussianBlur(relief, (0, 0), 1.0))
    albedo *= gy.std() / albedo.std()
    lit = {0: gy, 1: gx, 2: -gy, 3: -gx}   # the slope toward each turn's lamp, in the first scan's frame
    moves = {1: (0.7, -1.2), 2: (1.6, -2.2), 3: (-0.9, 0.4)}
    image = lambda k: np.float32((0.5 + 0.08 * (albedo + lit[k]) / albedo.std()).clip(0.05, 0.95))
    first = torch.from_numpy(image(0))[None, None]
    own, turns = [], []
    for k, (dx, dy) in moves.items():
        placed = cv2.warpAffine(image(k), np.float32([[1, 0, dx], [0, 1, dy]]), (160, 160), flags=cv2.INTER_CUBIC,
                                borderMode=cv2.BORDER_REFLECT)
        turned = torch.rot90(torch.from_numpy(placed)[None, None], k, dims=(-2, -1))
        response, sx, sy = turn_responses(first, turned)[k]
        own.append(turned)
        turns.append(dataclasses.replace(register_turn(first, turned, k, (sx, sy)), response=response))
    assert math.hypot(turns[1].shift_px[0] - 1.6, turns[1].shift_px[1] + 2.2) > 2.0
    chained = _half_turn_through_a_quarter(first, own, [1, 2, 3], turns, (160, 160))
    assert chained[0] is turns[0] and chained[2] is turns[2]
    # the quarter turn's own error (its shading is not the first scan's) carries over: a few tenths of a pixel
    assert math.hypot(chained[1].shift_px[0] - 1.6, chained[1].shift_px[1] + 2.2) < 0.3


def test_the_lamp_shift_is_judged_where_its_weight_is():
    """Half of the first scan replaced by another sample's (as a lid seen through holes is another surface): judged
    everywhere the lamp shift moves; weighted off there it is the clean scans' to within 0.005 px."""
    from matforge.methods.flatbed.turns import fit_lamp_shift

    maps = generate_material("bricks", 128, HELD_OUT_SEED)
    scanner = SCANNERS["ccd_archive"].replace(azimuth_deg=90.0)
    scans = [turned_scan(maps, scanner, k, torch.Generator().manual_seed(k)) for k in range(4)]
    turns = [register_turn(scans[0], s, k, turn_responses(scans[0], s)[k][1:]) for k, s in zip((1, 2, 3), scans[1:])]
    lum = [luminance(s.clamp(0, 1) ** scanner.gamma) for s in scans]
    clean = fit_lamp_shift(lum[0], lum[1:], turns, 90.0)
    other = turned_scan(generate_material("stone", 128, HELD_OUT_SEED + 4), scanner, 0)
    mixed = lum[0].clone()
    mixed[..., :64] = luminance(other.clamp(0, 1) ** scanner.gamma)[..., :64]
    weight = torch.ones_like(mixed)
    weight[..., :72] = 0.0
    assert abs(fit_lamp_shift(mixed, lum[1:], turns, 90.0) - clean) > 0.01
    assert abs(fit_lamp_shift(mixed, lum[1:], turns, 90.0, weight=weight) - clean) < 0.005


def test_a_half_turn_averages_the_albedo_and_keeps_the_models_normals(bricks):
    """With the 180° turn alone: the albedo is the two readings' mean (the first-order shading of a Lambertian relief
    cancels: closer to the truth than either), the normals the models' (no photometric weight)."""
    from matforge.methods.flatbed.turns import combine_turns

    maps = with_lobe(bricks, 0.0, 0.5)
    r = [inverse_image(turned_scan(maps, IDEAL, k), k, False) / math.sin(math.radians(IDEAL.elevation_deg))
         for k in (0, 2)]
    flat = torch.cat([0 * maps.normal[:, :2], torch.ones_like(maps.normal[:, 2:])], dim=1)
    guesses = [MaterialMaps(diffuse=x.clamp(0, 1), specular=maps.specular, roughness=maps.roughness, normal=flat,
                            opacity=maps.opacity, transmittance=maps.transmittance) for x in r]
    valid = [torch.ones_like(maps.roughness)] * 2
    out, extra = combine_turns(guesses, r, [0, 2], valid, IDEAL.azimuth_deg)
    error = [float((x - maps.diffuse).abs().mean()) for x in (*r, out.diffuse)]
    assert error[2] < 0.5 * min(error[:2])
    assert torch.equal(out.normal, flat) and float(extra["turn_weight"].abs().max()) == 0.0


def test_a_turn_cropped_to_a_window_resamples_that_window():
    """:meth:`Turn.cropped` (how :func:`fit_lamp_shift` judges a large scan on a window): resampling with the cropped
    turn gives the window of what the whole turn gives."""
    x = torch.rand(1, 1, 80, 96, generator=torch.Generator().manual_seed(0))
    turn = Turn(1, ((0.9994, 0.0349, 3.2), (-0.0349, 0.9994, -1.7)))
    whole = turn.to_reference(x, (96, 80))
    window = turn.cropped(20, 10).to_reference(x, (40, 50))
    assert torch.allclose(window, whole[..., 20:60, 10:60], atol=1e-5)


def test_with_a_backlit_scan_the_turns_register_on_the_lamp_models_albedos(monkeypatch):
    """With a back-lit scan the first scan's maps come from the back-lit model, but the turns are registered on the
    lamp model's estimate of it too (one model's view of the pattern; session 30 in the notes), with the specular
    reflection left in; aligned and told the turns, that extra model pass is skipped."""
    from matforge.methods.flatbed import infer
    from matforge.methods.flatbed.model_io import load_model
    from matforge.methods.flatbed.scanners import backlit_scan

    maps = generate_material("bricks", 64, HELD_OUT_SEED + 3)
    scanner = SCANNERS["cis_office"]
    scans = [turned_scan(maps, scanner, k, torch.Generator().manual_seed(k)) for k in range(4)]
    back = backlit_scan(maps, scanner, torch.Generator().manual_seed(7))
    lamp_model, backlit_model = load_model(None, lamp=True), load_model(None, backlit=True)
    calls = []
    real = infer.estimate

    def recording(model, scan, *args, **kwargs):
        calls.append((model is lamp_model, scan is scans[0], kwargs.get("albedo_with_specular", False)))
        return real(model, scan, *args, **kwargs)

    monkeypatch.setattr(infer, "estimate", recording)
    options = {"lamp": scanner.lamp_side, "turns": [1, 2, 3], "tta": False, "tile": 0, "backlit": back,
               "backlit_model": backlit_model}
    _, extra, _ = estimate_turned(lamp_model, scans[0], scans[1:], register=True, **options)
    assert (False, True, False) in calls and (True, True, True) in calls and len(calls) == 5
    assert "albedo_with_specular" not in extra
    calls.clear()
    estimate_turned(lamp_model, scans[0], scans[1:], register=False, **options)
    assert (True, True, True) not in calls and len(calls) == 4


def test_a_backlit_scan_gives_the_turns_their_opacity_over_a_white_lid():
    """Lace over a white lid (unseen seed): four front-lit turns alone read its holes as white material (opacity
    about 1) and trust their photometric normals there, where the lid seen through a hole breaks them; with the first
    placement's back-lit scan the holes' opacity is the back-lit model's (< 0.2, threads > 0.8) and the normals are
    closer to the truth."""
    from matforge.methods.flatbed.model_io import load_model
    from matforge.methods.flatbed.scanners import backlit_scan

    maps = generate_material("lace", 128, HELD_OUT_SEED + 50)
    scanner = SCANNERS["cis_office"]
    assert scanner.lid == "white"
    scans = [turned_scan(maps, scanner, k, torch.Generator().manual_seed(k)) for k in range(4)]
    back = backlit_scan(maps, scanner, torch.Generator().manual_seed(7))
    lamp_model, backlit_model = load_model(None, lamp=True), load_model(None, backlit=True)
    options = {"lamp": scanner.lamp_side, "turns": [1, 2, 3], "register": False, "tta": False, "tile": 0}
    alone = estimate_turned(lamp_model, scans[0], scans[1:], **options)[0]
    with_back = estimate_turned(lamp_model, scans[0], scans[1:], backlit=back, backlit_model=backlit_model,
                                **options)[0]
    e_alone, e_back = scan_errors(alone, maps), scan_errors(with_back, maps)
    assert e_alone["opacity_holes"] > 0.5
    assert e_back["opacity_holes"] < 0.2 and e_back["opacity_threads"] > 0.8
    assert e_back["normal_deg"] < e_alone["normal_deg"] - 0.5
    with pytest.raises(UserError, match="back-lit"):
        estimate_turned(lamp_model, scans[0], scans[1:], backlit=back, backlit_model=lamp_model, **options)


def test_a_glossy_leather_trusts_its_photometric_normals_less():
    """A glossy leather (unseen seed) under a 45° lamp: opposite lamps' specular light adds alike to much of it and
    passes the Lambertian check unseen, so the photometric normals are weighted by the share of the sample that passes
    (less than half a brick wall's weight here) and the four turns' normals beat one scan's."""
    from matforge.methods.flatbed.model_io import load_model

    maps = generate_material("leather", 96, HELD_OUT_SEED + 1)
    scanner = SCANNERS["cis_office"]
    model = load_model(None, lamp=True)
    options = {"lamp": scanner.lamp_side, "turns": [1, 2, 3], "register": False, "tta": False, "tile": 0}
    scans = [turned_scan(maps, scanner, k, torch.Generator().manual_seed(k)) for k in range(4)]
    one, _ = estimate(model, scans[0], tta=False, tile=0, lamp=scanner.lamp_side)
    four, extra, _ = estimate_turned(model, scans[0], scans[1:], **options)
    bricks = generate_material("bricks", 96, HELD_OUT_SEED + 3)
    brick_scans = [turned_scan(bricks, scanner, k, torch.Generator().manual_seed(k)) for k in range(4)]
    brick_weight = estimate_turned(model, brick_scans[0], brick_scans[1:], **options)[1]["turn_weight"]
    assert float(extra["turn_weight"].mean()) < 0.5 * float(brick_weight.mean())
    assert scan_errors(four, maps)["normal_deg"] < scan_errors(one, maps)["normal_deg"] - 0.3


def test_a_turn_resamples_bicubic():
    """A fine pattern (period 5 px) placed half a pixel off and put back by :meth:`Turn.to_reference`: within 2% of its
    amplitude (bicubic), where bilinear resampling, whose blur cost the hand-placed turns as much as the
    registration's own error (``benchmarks/results/notes/flatbed.md``, session 26), is off by 18%."""
    y, x = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
    period = 5.0

    def pattern(dx: float) -> torch.Tensor:
        return torch.sin(2 * math.pi * (x - dx) / period)[None, None]

    shift = 0.5
    turn = Turn(0, ((1.0, 0.0, shift), (0.0, 1.0, 0.0)))
    back = turn.to_reference(pattern(shift), (64, 64))
    error = float((back - pattern(0.0))[..., 8:-8, 8:-8].abs().max())
    bilinear = float((0.5 * (pattern(shift) + pattern(shift).roll(-1, -1)) - pattern(0.0))[..., 8:-8, 8:-8].abs().max())
    assert error < 0.03 and bilinear > 0.15
