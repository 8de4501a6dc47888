"""Evaluation suites of :mod:`matforge.eval.suites`."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from matforge.errors import UserError
from matforge.eval import suites as S
from matforge.materials.maps import height_to_normal, luminance, opengl_to_directx, srgb_to_linear
from matforge.simulation.photo import auto_exposure
from matforge.materials.procedural import spectral_noise


def test_procedural_suite_is_a_reproducible_dozen():
    """Twelve named cases with ground truth; the same seed gives identical photos, another seed others;
    each case carries the exposed settings its photo was taken with."""
    cases = S.procedural(size=32, seed=0)
    assert len(cases) == 12 and len({c.name for c in cases}) == 12
    again = S.procedural(size=32, seed=0)
    assert all(np.array_equal(a.encoded, b.encoded) for a, b in zip(cases, again))
    other = S.procedural(n=2, size=32, seed=5)
    assert not np.array_equal(other[0].encoded, cases[0].encoded)
    c = cases[0]
    assert c.photo.shape == (1, 3, 32, 32) and c.maps.shape == (1, 32, 32)
    assert c.settings.exposure == pytest.approx(auto_exposure(c.maps).exposure)


def test_normal_convention_is_inferred_from_the_curl():
    """A normal map made from a height map reads as OpenGL; its green-flipped copy as DirectX."""
    h = spectral_noise(torch.Generator().manual_seed(0), 64, 64).view(1, 1, 64, 64)
    n = height_to_normal((h - h.min()) / (h.max() - h.min()), scale=8.0, mode="periodic")
    assert S.infer_normal_convention(n) == "opengl"
    assert S.infer_normal_convention(opengl_to_directx(n)) == "directx"


def test_stk_gloss_rule_known_values():
    """Blinn-Phong exponent n = 2^(10 g + 1) and α = sqrt(2 / (n + 2)), r = sqrt(α): g = 0 gives
    (1/2)^(1/4), g = 1 gives (2/2050)^(1/4); roughness falls as gloss rises."""
    g = torch.tensor([0.0, 0.5, 1.0])
    r = S.stk_gloss_to_roughness(g)
    assert r[0] == pytest.approx(0.5 ** 0.25) and r[2] == pytest.approx((2 / 2050) ** 0.25)
    assert bool((r[1:] < r[:-1]).all())


def test_stk_svbrdf_metallic_rule():
    """Metallic 0: diffuse = decoded albedo, specular 0.04. Metallic 1: no diffuse, specular = the
    albedo's luminance."""
    srgb = torch.rand(1, 3, 4, 4, generator=torch.Generator().manual_seed(0))
    normal = torch.zeros(1, 3, 4, 4)
    normal[:, 2] = 1
    gloss = torch.zeros(1, 3, 4, 4)
    m = S.stk_svbrdf(srgb, gloss, normal)
    assert torch.allclose(m.diffuse, srgb_to_linear(srgb)) and torch.allclose(m.specular, torch.full_like(m.specular, 0.04))
    gloss[:, 1] = 1.0
    m = S.stk_svbrdf(srgb, gloss, normal)
    assert float(m.diffuse.abs().max()) == 0.0
    assert torch.allclose(m.specular, luminance(srgb_to_linear(srgb)))


def test_dep5_last_matching_stanza_wins(tmp_path):
    """In a DEP-5 copyright file the last stanza whose Files globs match a path gives its licence."""
    f = tmp_path / "copyright"
    f.write_text("Format: x\n\nFiles: *\nCopyright: 2020 Team\n Someone\nLicense: GPL-3+\n\n"
                 "Files: data/textures/stk_*_Normal.png\n other.png\nCopyright: 2017 Artist\nLicense: CC-BY-SA-3.0\n")
    assert S.dep5_licence(f, "data/textures/stk_a_Normal.png") == "CC-BY-SA-3.0 (2017 Artist)"
    assert S.dep5_licence(f, "data/textures/stk_a.png") == "GPL-3+ (2020 Team et al.)"


def test_unknown_debian_package_is_unavailable(tmp_path):
    """A package apt does not know is reported as unavailable with the reason, not a crash."""
    with pytest.raises(S.SuiteUnavailable):
        S.fetch_debian_package("matforge-no-such-package", ["*"], tmp_path)


def test_cache_only_lookup_does_not_download(tmp_path):
    """download=False never runs apt: an empty cache is unavailable."""
    with pytest.raises(S.SuiteUnavailable, match="not in the cache"):
        S.glmark2(cache_dir=tmp_path, download=False)


@pytest.fixture(scope="module")
def glmark2_cases():
    try:
        return S.glmark2(size=64, seed=0)
    except S.SuiteUnavailable as exc:
        pytest.skip(f"glmark2-data unavailable: {exc}")


def test_glmark2_case(glmark2_cases):
    """The CI-sized real pair: one case with valid maps (unit OpenGL normals pointing out), constant
    roughness and specular, a GPL-3+ licence, and a reproducible photo."""
    (case,) = glmark2_cases
    assert case.maps.shape == (1, 64, 64) and case.photo.shape == (1, 3, 64, 64)
    assert torch.allclose(case.maps.normal.norm(dim=1), torch.ones(1, 64, 64), atol=1e-5)
    assert torch.allclose(case.maps.roughness, torch.full((1, 1, 64, 64), S.GLMARK2_ROUGHNESS))
    assert torch.allclose(case.maps.specular, torch.full((1, 1, 64, 64), S.GLMARK2_SPECULAR))
    assert "GPL-3+" in case.licence
    assert np.array_equal(S.glmark2(size=64, seed=0)[0].encoded, case.encoded)


def test_supertuxkart_sets_when_cached():
    """The photo-based SuperTuxKart sets (when their 628 MB package has been fetched): valid maps, the
    CC-BY-SA normal/gloss and GPL diffuse licences, roughness from gloss within the rule's range."""
    try:
        cases = S.supertuxkart(size=32, sets=S.STK_SETS[:3], download=False)
    except S.SuiteUnavailable as exc:
        pytest.skip(f"supertuxkart-data not cached (fetch with matforge.eval.suites.supertuxkart()): {exc}")
    assert [c.name for c in cases] == list(S.STK_SETS[:3])
    for c in cases:
        assert c.maps.shape == (1, 32, 32)
        assert "CC-BY-SA-3.0" in c.licence and "GPL-3+" in c.licence
        r = c.maps.roughness
        assert float(r.min()) >= float(S.stk_gloss_to_roughness(torch.tensor(1.0))) - 1e-6
        assert float(r.max()) <= float(S.stk_gloss_to_roughness(torch.tensor(0.0))) + 1e-6


def test_cube2_sets_when_cached():
    """The Cube 2 validation sets (when their 173 MB package has been fetched): one case per set, unit
    OpenGL normals with some relief, CC-BY-3.0, roughness within the documented spread."""
    try:
        cases = S.cube2(size=32, download=False)
    except S.SuiteUnavailable as exc:
        pytest.skip(f"cube2-data not cached (fetch with matforge.eval.suites.cube2()): {exc}")
    assert len(cases) == len(S.CUBE2_SETS) == len({c.name for c in cases})
    lo, hi = S.CUBE2_ROUGHNESS
    for c in cases:
        assert c.maps.shape == (1, 32, 32) and "CC-BY-3.0" in c.licence
        assert torch.allclose(c.maps.normal.norm(dim=1), torch.ones(1, 32, 32), atol=1e-5)
        assert 0.5 < float(c.maps.normal[:, 2].mean()) < 1.0
        assert lo <= float(c.maps.roughness.mean()) <= hi


def test_0ad_terrain_suite_from_its_archive(tmp_path, monkeypatch):
    """0 A.D.'s terrain sets, read from the package's archive as it lies in the cache (a small stand-in here): every
    5th pair in sorted order, unit OpenGL normals, the licence the package's copyright file gives, roughness within
    the documented spread; no download when cached. The scan suite scans the same materials."""
    import io
    import zipfile

    from PIL import Image

    from matforge.materials.texture_sets import ZERO_AD_TERRAIN

    root = tmp_path / S.ZERO_AD_PACKAGE
    copyright_path = f"usr/share/doc/{S.ZERO_AD_PACKAGE}/copyright"
    (root / S.ZERO_AD_ARCHIVE).parent.mkdir(parents=True)
    (root / copyright_path).parent.mkdir(parents=True)
    (root / copyright_path).write_text("Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/\n\n"
                                       "Files: binaries/data/mods/public/art/*\nCopyright: 2010 Wildfire Games\n"
                                       "License: CC-BY-SA-3.0\n")
    (root / ".complete").write_text(f"{S.ZERO_AD_ARCHIVE}\n{copyright_path}")
    rng = np.random.default_rng(0)

    def dds(rgb: np.ndarray, pixel_format: str) -> bytes:
        buf = io.BytesIO()
        Image.fromarray(rgb).save(buf, "DDS", pixel_format=pixel_format)
        return buf.getvalue()

    bump = np.zeros((64, 64, 3), np.uint8)
    bump[..., 0] = 128 + (40 * np.sin(np.arange(64) / 4.0)).astype(np.uint8)[None, :]
    bump[..., 1], bump[..., 2] = 128, 240
    with zipfile.ZipFile(root / S.ZERO_AD_ARCHIVE, "w") as z:
        for i in range(6):
            name = f"{ZERO_AD_TERRAIN}biome/ground_{i:02d}"
            z.writestr(f"{name}.png.cached.dds", dds(rng.integers(0, 255, (64, 64, 3), dtype=np.uint8), "DXT1"))
            z.writestr(f"{name}_norm.png.cached.dds", dds(bump, "DXT5"))
    cases = S.zero_ad(size=32, cache_dir=tmp_path, download=False)
    assert [c.name for c in cases] == ["biome_ground_00", "biome_ground_05"]
    lo, hi = S.ZERO_AD_ROUGHNESS
    for c in cases:
        assert c.maps.shape == (1, 32, 32) and c.photo.shape == (1, 3, 32, 32)
        assert "CC-BY-SA-3.0 (2010 Wildfire Games)" in c.licence
        assert torch.allclose(c.maps.normal.norm(dim=1), torch.ones(1, 32, 32), atol=1e-5)
        assert float(c.maps.normal[:, 0].abs().mean()) > 0.05                   # the relief came through
        assert lo <= float(c.maps.roughness.mean()) <= hi
    assert "0ad" in S.SUITES
    import functools

    from matforge.eval.scans import scan_suite

    monkeypatch.setattr(S, "zero_ad", functools.partial(S.zero_ad, cache_dir=tmp_path, download=False))
    scans = scan_suite("scans-0ad", size=32)
    assert [c.name.split(" · ")[0] for c in scans] == ["biome_ground_00", "biome_ground_05"]
    assert all(torch.equal(a.maps.normal, b.maps.normal) for a, b in zip(scans, cases))
    # an archive the cache holds cut short: one line that says what to do, not a traceback
    (root / S.ZERO_AD_ARCHIVE).write_bytes(b"PK\x03\x04 cut short")
    import shutil

    shutil.rmtree(tmp_path / "0ad-terrain")
    with pytest.raises(S.SuiteUnavailable, match="delete"):
        S.zero_ad(size=32, cache_dir=tmp_path, download=False)


def test_photo_suite():
    """scikit-image's brick, grass and gravel: grey linear photos without ground truth, CC0."""
    pytest.importorskip("skimage")
    cases = S.photos(size=48)
    assert [c.name for c in cases] == ["brick", "grass", "gravel"]
    for c in cases:
        assert c.maps is None and c.photo.shape == (1, 3, 48, 48) and "CC0" in c.licence
        assert torch.equal(c.photo[:, 0], c.photo[:, 1])


def test_unknown_suite_is_a_user_error():
    """load_suite names the suites it knows."""
    with pytest.raises(UserError, match="procedural"):
        S.load_suite("nope")
