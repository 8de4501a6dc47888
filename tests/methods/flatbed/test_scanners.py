"""Simulated scanners: directional, diffuse (hemisphere) and back-lit scans."""

from __future__ import annotations

import math

import pytest
import torch

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps, normalize
from matforge.methods.flatbed.scanners import (DIFFUSE_REFERENCE, LID_ALBEDO, SCANNERS, Scanner, backlit_scan,
                                               blackbody_tint, diffuse_scan, directional_scan, estimate_sharpening,
                                               finish, front_light, hemisphere_directions, lamp_deshaded,
                                               random_scanner, simulate_scans, specular_reading, told_scanner,
                                               unsharpen)


def _flat(albedo: float = 0.5, specular: float = 0.0, roughness: float = 0.5, opacity: float = 1.0,
          transmittance: float = 0.0, normal=(0.0, 0.0, 1.0), size: int = 8) -> MaterialMaps:
    one = torch.ones(1, 1, size, size)
    n = torch.tensor(normal, dtype=torch.float32)
    n = (n / n.norm()).view(1, 3, 1, 1).expand(1, 3, size, size).contiguous()
    return MaterialMaps(diffuse=albedo * one.repeat(1, 3, 1, 1), specular=specular * one, roughness=roughness * one,
                        normal=n, opacity=opacity * one, transmittance=transmittance * one)


def test_directional_scan_of_a_lambertian_layer():
    """A flat Lambertian layer of albedo A under a lamp at elevation e scans as (A sin e)^(1/γ) with a neutral
    tint; the lamp direction has that elevation and its azimuth along the scan axis."""
    s = Scanner("t", elevation_deg=50.0, azimuth_deg=90.0, gamma=2.0)
    img = directional_scan(_flat(0.5), s)
    assert img.shape == (1, 3, 8, 8)
    assert torch.allclose(img, torch.full_like(img, (0.5 * math.sin(math.radians(50))) ** 0.5), atol=1e-5)
    lx, ly, lz = s.light_direction
    assert abs(lx) < 1e-12 and ly > 0 and math.degrees(math.asin(lz)) == pytest.approx(50.0)


def test_lamp_direction_shades_tilted_facets():
    """A facet tilted toward the lamp is brighter than one tilted away (directional shading)."""
    s = SCANNERS["cis_office"]                       # lamp toward +y (up the image)
    toward = directional_scan(_flat(0.5, normal=(0.0, 0.3, 1.0)), s).mean()
    away = directional_scan(_flat(0.5, normal=(0.0, -0.3, 1.0)), s).mean()
    assert toward > away * 1.1


def test_hemisphere_diffuse_scan_is_exact_for_flat_lambertian():
    """The stratified hemisphere estimate of a flat Lambertian layer is its albedo times O (to float rounding), as
    the analytic mode gives; the directions are unit vectors above the horizon."""
    maps = _flat(0.4, opacity=0.5)
    for mode in ("hemisphere", "analytic"):
        linear = diffuse_scan(maps, DIFFUSE_REFERENCE, mode, samples=(3, 6)) ** 2.2
        assert torch.allclose(linear, torch.full_like(linear, 0.2), rtol=1e-4), mode
    dirs = hemisphere_directions(3, 6)
    assert len(dirs) == 18 and all(d[2] > 0 and abs(math.hypot(*d) - 1) < 1e-12 for d in dirs)


def test_hemisphere_diffuse_scan_sees_tilt_and_specular_haze():
    """Unlike O · A, the sampled diffuse scan darkens a tilted facet (it sees less of the sky: (1 + cos t) / 2 for
    a Lambertian one, to 1 % with 8 x 16 samples) and adds the specular lobe's haze."""
    t = math.radians(40)
    tilted = diffuse_scan(_flat(0.5, normal=(math.sin(t), 0, math.cos(t))), samples=(8, 16)) ** 2.2
    assert tilted.mean().item() == pytest.approx(0.5 * (1 + math.cos(t)) / 2, rel=0.01)
    shiny = diffuse_scan(_flat(0.5, specular=0.5, roughness=0.3), samples=(4, 8))
    assert (shiny > diffuse_scan(_flat(0.5), samples=(4, 8))).all()


def test_backlit_scan_holes_and_transmittance():
    """Back-lit: a hole (O = 0) passes the light (white), an opaque layer passes T · A · |n·l|, no transmittance
    is black."""
    s = Scanner("t", gamma=1.0)
    assert torch.allclose(backlit_scan(_flat(0.5, opacity=0.0), s), torch.ones(1, 3, 8, 8))
    assert torch.allclose(backlit_scan(_flat(0.5, transmittance=0.6), s), torch.full((1, 3, 8, 8), 0.3), atol=1e-6)
    assert backlit_scan(_flat(0.5), s).abs().max() == 0.0


def test_colour_temperature_and_blur():
    """Warm lamps tint red up and blue down, cool ones the reverse, 6504 K is neutral; blur spreads an edge."""
    r, g, b = blackbody_tint(4000.0)
    assert r > 1.0 == g > b
    r, _, b = blackbody_tint(9000.0)
    assert r < 1.0 < b
    assert blackbody_tint(6504.0) == pytest.approx((1.0, 1.0, 1.0))
    maps = _flat(0.5, size=16)
    maps.diffuse[..., :, 8:] = 0.1
    sharp = directional_scan(maps, Scanner("s"))
    soft = directional_scan(maps, Scanner("s", blur_sigma=1.5))
    assert soft[..., 7].mean() < sharp[..., 7].mean() and soft[..., 8].mean() > sharp[..., 8].mean()


def test_random_scanners_span_the_ranges():
    """Random scanners have lamps at 45°-65° within 10° of the scan axis, both ways, and varied responses;
    bad parameters are UserErrors."""
    gen = torch.Generator().manual_seed(0)
    scanners = [random_scanner(gen) for _ in range(100)]
    assert all(45 <= s.elevation_deg <= 65 for s in scanners)
    assert all(min(abs(s.azimuth_deg - 90), abs(s.azimuth_deg - 270)) <= 10 for s in scanners)
    assert {s.azimuth_deg < 180 for s in scanners} == {True, False}
    assert len({round(s.gamma, 3) for s in scanners}) > 50
    assert {s.lid for s in scanners} == {"white", "black", None}
    assert {s.tone for s in scanners} == {"gamma", "srgb"}
    assert 20 < sum(s.jpeg_quality > 0 for s in scanners) < 80
    assert all(0 <= s.lamp_spread_deg <= 70 and 0 <= s.glass_reflectance <= 0.1 for s in scanners)
    with pytest.raises(UserError):
        Scanner("bad", elevation_deg=0.0)


def test_simulate_scans_gives_all_three():
    """simulate_scans renders the directional and back-lit scans with the scanner and the diffuse one with the
    reference, all in [0, 1]."""
    out = simulate_scans(_flat(0.5, transmittance=0.3), SCANNERS["ccd_photo"], samples=(2, 4))
    assert set(out) == {"scan", "backlit_scan", "diffuse_scan"}
    assert all(v.shape == (1, 3, 8, 8) and 0 <= float(v.min()) and float(v.max()) <= 1 for v in out.values())


@pytest.mark.parametrize("lid", ["white", "black"])
def test_uniform_thin_sheet_matches_the_closed_form(lid):
    """A uniform, flat, matte thin sheet (opacity O, transmittance T, albedo A) on the glass under a linear lamp,
    lid L behind it: the sensor reads E · sin e · (O · A + L · τ²) · (1 + R · O · A), τ = (1 − O) + O · T · A —
    the lamp's reflection, the lid seen through the sheet, the glass's glare (module docstring)."""
    el, refl, o, t, a = 50.0, 0.08, 0.7, 0.4, 0.6
    s = Scanner("t", elevation_deg=el, lamp_spread_deg=40.0, gamma=1.0, glass_reflectance=refl, lid=lid,
                lid_gap_px=3.0)
    img = directional_scan(_flat(a, opacity=o, transmittance=t, size=32), s)
    tau = (1 - o) + o * t * a
    closed = math.sin(math.radians(el)) * (o * a + LID_ALBEDO[lid] * tau ** 2) * (1 + refl * o * a)
    assert torch.allclose(img, torch.full_like(img, closed), rtol=1e-4)


def test_lid_is_seen_through_holes_and_shadowed_by_the_gap():
    """Through a narrow slot in an opaque sheet the sensor sees the white lid lit (gap 0); with the lid a few
    pixels behind, the lamp's light through the slot lands beside it, in the sheet's shadow, so the slot looks
    dark — and a black lid, or none, keeps the slot dark either way."""
    maps = _flat(0.3, size=48)
    maps.opacity[..., 22:26, :] = 0.0                              # a 4-row slot across the scan axis
    lit = Scanner("t", elevation_deg=50.0, gamma=1.0, lid="white", lid_gap_px=0.0)
    slot = directional_scan(maps, lit)[..., 23:25, :].mean().item()
    assert slot == pytest.approx(LID_ALBEDO["white"] * math.sin(math.radians(50.0)), rel=1e-3)
    shadowed = directional_scan(maps, lit.replace(lid_gap_px=12.0))[..., 23:25, :].mean().item()
    assert shadowed < 0.05 * slot
    for lid in ("black", None):
        assert directional_scan(maps, lit.replace(lid=lid))[..., 23:25, :].mean().item() < 0.04


def test_linear_lamp_keeps_flat_irradiance_and_widens_highlights():
    """A linear lamp lights a flat Lambertian layer as its central direction does, but a shiny facet tilted along
    the lamp's axis (away from the mirror direction of a single lamp) catches its highlight."""
    s = Scanner("t", elevation_deg=55.0, gamma=1.0)
    wide = s.replace(lamp_spread_deg=60.0, lamp_samples=9)
    assert torch.allclose(directional_scan(_flat(0.5), wide), directional_scan(_flat(0.5), s), rtol=1e-5)
    t = math.radians(18)
    shiny = _flat(0.0, specular=0.5, roughness=0.12, normal=(math.sin(t), math.sin(math.radians(17)), 1.0))
    assert directional_scan(shiny, wide).mean() > 3 * directional_scan(shiny, s).mean()
    assert len(wide.lamp()) == 9 and all(abs(math.hypot(*d) - 1) < 1e-9 for d, _ in wide.lamp())


def test_processing_sharpens_adds_seeded_noise_and_jpeg():
    """Sharpening raises an edge's contrast; noise is reproducible with a seeded generator and differs between
    seeds; JPEG changes the scan a little (quantised to 8 bits) but keeps it close."""
    maps = _flat(0.5, size=32)
    maps.diffuse[..., :, 16:] = 0.1
    plain = directional_scan(maps, Scanner("s"))
    sharp = directional_scan(maps, Scanner("s", sharpen=1.0))
    assert sharp[..., 15].mean() > plain[..., 15].mean() and sharp[..., 16].mean() < plain[..., 16].mean()
    noisy = Scanner("s", noise=0.01)
    a = directional_scan(maps, noisy, torch.Generator().manual_seed(1))
    b = directional_scan(maps, noisy, torch.Generator().manual_seed(1))
    c = directional_scan(maps, noisy, torch.Generator().manual_seed(2))
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert 0.002 < (a - plain).abs().mean() < 0.02
    jpeg = directional_scan(maps, Scanner("s", jpeg_quality=70))
    assert torch.equal(jpeg, torch.round(jpeg * 255) / 255)
    assert 0 < (jpeg - plain).abs().mean() < 0.02


def test_unsharpen_undoes_the_scanners_sharpening():
    """The inverse of the unsharp mask gives back the unsharpened scan up to the 8-bit rounding after it (far
    closer than the sharpened scan is), also at the borders; amount 0 is the identity, a negative one an error."""
    maps = _flat(0.5, size=48)
    g = torch.Generator().manual_seed(3)
    maps.diffuse = (0.3 + 0.3 * torch.rand(1, 3, 48, 48, generator=g)).clamp(0.0, 1.0)
    plain = directional_scan(maps, Scanner("s"))
    sharp = directional_scan(maps, Scanner("s", sharpen=1.0))
    undone = unsharpen(sharp, 1.0)
    assert (undone - plain).abs().mean() < 0.1 * (sharp - plain).abs().mean()
    assert (undone - plain)[..., :3, :].abs().mean() < 0.1 * (sharp - plain)[..., :3, :].abs().mean()
    assert unsharpen(sharp, 0.0) is sharp
    with pytest.raises(UserError, match="non-negative"):
        unsharpen(sharp, -0.5)


def _power_law_texture(seed: int, size: int = 256, beta: float = 2.0) -> MaterialMaps:
    """A matte layer whose albedo is a random field of power spectrum 1/f^β: the texture
    :func:`estimate_sharpening`'s fit assumes (a power law, before the scanner's optics and processing)."""
    g = torch.Generator().manual_seed(seed)
    fy, fx = torch.fft.fftfreq(size).view(-1, 1), torch.fft.fftfreq(size).view(1, -1)
    f = (fy * fy + fx * fx).sqrt().clamp_min(1.0 / size)
    field = torch.fft.ifft2(torch.fft.fft2(torch.randn(1, 3, size, size, generator=g)) * f ** (-beta / 2)).real
    field = 0.8 * field[:, :1] + 0.2 * field                     # mostly grey, a little colour
    maps = _flat(size=size, roughness=0.6)
    maps.diffuse = (0.45 + 0.12 * (field - field.mean()) / field.std()).clamp(0.02, 0.95)
    return maps


def test_estimate_sharpening_reads_the_amount_of_a_power_law_texture():
    """On power-law textures scanned by the lossless profile (``ccd_archive``) with its sharpening set to 0, 0.6
    and 1: no mask reads below 0.1, the estimate rises with the amount, and its mean over three textures is
    within 0.35 of the truth (measured: 0.01, 0.42 and 0.73, one texture's own estimates 0.21-1.15 for 0.6-1.0:
    a blind estimate misreads a texture's slope as sharpening, ``benchmarks/results/notes/flatbed.md``)."""
    torch.set_num_threads(1)
    amounts = (0.0, 0.6, 1.0)
    scanner = SCANNERS["ccd_archive"]
    estimates = []
    for seed in (7, 8, 9):
        light = front_light(_power_law_texture(seed), scanner)
        scans = [finish(light, scanner.replace(sharpen=a), torch.Generator().manual_seed(seed)) for a in amounts]
        per_amount = [estimate_sharpening(scan) for scan in scans]
        assert per_amount[0] < 0.1 and per_amount[0] < per_amount[1] < per_amount[2], per_amount
        estimates.append(per_amount)
    means = torch.tensor(estimates).mean(0)
    assert (means - torch.tensor(amounts)).abs().max() < 0.35, means


def test_estimate_sharpening_leaves_unsharpened_noisy_jpeg_scans_alone():
    """Scans their scanner did not sharpen read (nearly) no mask, also with noise and JPEG: the office profile with
    its sharpening off (noise 0.006, JPEG 85; measured at most 0.21) and the portable one (blur 0.8 px, noise 0.01,
    JPEG 80; measured 0). Deterministic: the same scan gives the same amount."""
    torch.set_num_threads(1)
    for seed in (7, 8, 9):
        maps = _power_law_texture(seed)
        office = directional_scan(maps, SCANNERS["cis_office"].replace(sharpen=0.0))
        assert estimate_sharpening(office) < 0.25
        assert estimate_sharpening(directional_scan(maps, SCANNERS["cis_portable"])) < 0.05
    assert estimate_sharpening(office) == estimate_sharpening(office.clone())
    with pytest.raises(UserError, match="sides of at least 16"):
        estimate_sharpening(office[..., :8, :8])


def test_scanner_round_trips_through_a_dict():
    s = SCANNERS["cis_office"]
    assert Scanner.from_dict(s.to_dict()) == s
    with pytest.raises(UserError):
        Scanner("bad", lid="grey")
    with pytest.raises(UserError):
        Scanner("bad", jpeg_quality=120)


@pytest.mark.parametrize("scanner", [told_scanner("above"), told_scanner("below")], ids=lambda s: s.name)
def test_a_glossy_sheets_albedo_is_its_scan_less_the_specular_reading(scanner):
    """A glossy sheet on tilted facets under a single lamp: its render over a flat white sheet's, less
    :func:`specular_reading` of its own specular, roughness and normals, then divided by the lamp's cosine
    (:func:`lamp_deshaded`), is its albedo (the closed form of the thin layer's front reflection); without the
    subtraction the specular stays in it."""
    from matforge.render.thin_layer import thin_layer_reflection

    tilt = torch.linspace(-0.3, 0.3, 32).view(1, 1, 1, 32).expand(1, 1, 32, 32)
    normal = normalize(torch.cat([tilt, 0.5 * tilt.transpose(-1, -2), torch.ones_like(tilt)], dim=1))
    albedo = torch.tensor([0.5, 0.3, 0.2]).view(1, 3, 1, 1).expand(1, 3, 32, 32)
    ones = torch.ones(1, 1, 32, 32)
    sheet = MaterialMaps(diffuse=albedo, specular=0.05 * ones, roughness=0.35 * ones, normal=normal)
    white = MaterialMaps(diffuse=torch.ones_like(albedo), specular=0 * ones, roughness=0.35 * ones,
                         normal=torch.cat([0 * normal[:, :2], ones], dim=1))
    reading = thin_layer_reflection(sheet, scanner.settings()) / thin_layer_reflection(white, scanner.settings())
    reflected = specular_reading(sheet.specular, sheet.roughness, normal, scanner)
    assert float(reflected.min()) > 0.002
    assert torch.allclose(lamp_deshaded(reading - reflected, normal, scanner), albedo, atol=1e-4)
    assert float((lamp_deshaded(reading, normal, scanner) - albedo).abs().max()) > 0.005


@pytest.mark.parametrize("scanner", [SCANNERS["cis_office"], told_scanner("above"), told_scanner("below")],
                         ids=lambda s: s.name)
def test_lamp_deshading_undoes_the_lamps_cosine(scanner):
    """A Lambertian albedo of 0.4 on tilted facets scans as 0.4 · (n · l) / l_z relative to a flat sample;
    divided by the lamp's cosine on the same normals it is 0.4 again, and on flat normals it is left alone."""
    l_dir = normalize(torch.tensor(scanner.settings().light_direction).view(1, 3, 1, 1))
    tilt = torch.linspace(-0.3, 0.3, 32).view(1, 1, 1, 32).expand(1, 1, 32, 32)
    normal = normalize(torch.cat([tilt, 0.5 * tilt.transpose(-1, -2), torch.ones_like(tilt)], dim=1))
    scanned = 0.4 * ((normal * l_dir).sum(1, keepdim=True) / l_dir[:, 2:3]).expand(1, 3, 32, 32)
    assert float((scanned - 0.4).abs().max()) > 0.05
    assert torch.allclose(lamp_deshaded(scanned, normal, scanner), torch.full_like(scanned, 0.4), atol=1e-5)
    flat = torch.zeros_like(normal)
    flat[:, 2] = 1.0
    assert torch.allclose(lamp_deshaded(scanned, flat, scanner), scanned, atol=1e-6)


def test_a_told_lamp_is_at_the_middle_elevation_on_its_side():
    """``--lamp above`` is a lamp up the image (+y), ``below`` down it, both at 55° (the middle of 45°-65°);
    another side is a one-line error."""
    up, down = told_scanner("above").light_direction, told_scanner("below").light_direction
    assert up[1] > 0 > down[1] and abs(up[0]) < 1e-9 and abs(down[0]) < 1e-9
    assert math.degrees(math.asin(up[2])) == pytest.approx(55.0)
    assert told_scanner("below").lamp_side == "below"
    with pytest.raises(UserError, match="above or below"):
        told_scanner("left")
