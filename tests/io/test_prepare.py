"""Tests for matforge.io.prepare: the flash highlight ends up centred, and every choice is recorded."""

import json

import pytest
import torch

from matforge.errors import UserError
from matforge.io.prepare import find_highlight, prepare_photo


def _flash_photo(h, w, row, col, sigma_frac=0.08, seed=0):
    """Noisy texture plus a broad Gaussian highlight centred on pixel (row, col)."""
    g = torch.Generator().manual_seed(seed)
    yy = torch.arange(h, dtype=torch.float32)[:, None]
    xx = torch.arange(w, dtype=torch.float32)[None, :]
    lobe = torch.exp(-((yy - row) ** 2 + (xx - col) ** 2) / (2 * (sigma_frac * max(h, w)) ** 2))
    texture = 0.15 + 0.15 * torch.rand(3, h, w, generator=g)
    return (texture + 0.7 * lobe).unsqueeze(0)


@pytest.mark.parametrize("row,col", [(150, 200), (90, 310), (220, 120)])
def test_highlight_found_within_a_pixel(row, col):
    """find_highlight recovers the lobe's centre to within one pixel despite texture noise."""
    r, c = find_highlight(_flash_photo(306, 408, row, col))
    assert abs(r - row) <= 1 and abs(c - col) <= 1


@pytest.mark.parametrize("row,col", [(120, 250), (180, 150)])
def test_prepared_photo_has_highlight_at_centre(row, col):
    """After prepare_photo the highlight of the output is at its centre, and the crop is centred on the highlight."""
    prepared, rec = prepare_photo(_flash_photo(306, 408, row, col), working_size=128)
    h, w = prepared.shape[-2:]
    r, c = find_highlight(prepared)
    assert abs(r - (h - 1) / 2) <= 1.5 and abs(c - (w - 1) / 2) <= 1.5
    box = rec["crop_box"]
    assert box["top"] + (box["height"] - 1) / 2 == rec["highlight"]["row"]
    assert box["left"] + (box["width"] - 1) / 2 == rec["highlight"]["col"]
    assert max(h, w) == 128


def test_paper_sizes_and_record():
    """The paper's 3264x2448 photo with discard_border=0.37 keeps 2056x1542 and resizes to 1632x1224; the record is JSON."""
    photo = _flash_photo(2448, 3264, 1224, 1632)
    prepared, rec = prepare_photo(photo, discard_border=0.37, working_size=1632, center_highlight=False)
    assert rec["kept_box"] == {"top": 453, "left": 604, "height": 1542, "width": 2056}
    assert rec["crop_box"] == rec["kept_box"]
    assert prepared.shape == (1, 3, 1224, 1632) and rec["output_size"] == [1224, 1632]
    assert rec["scale"] == pytest.approx([1224 / 1542, 1632 / 2056])
    assert json.loads(json.dumps(rec)) == rec


def test_tuple_working_size_sets_aspect_and_crop_stays_inside():
    """(h, w) gives exactly that size; the crop has that aspect ratio, lies within the kept region and contains the highlight."""
    prepared, rec = prepare_photo(_flash_photo(306, 408, 140, 230), discard_border=0.2, working_size=(64, 64))
    assert prepared.shape == (1, 3, 64, 64)
    box, kept = rec["crop_box"], rec["kept_box"]
    assert abs(box["height"] - box["width"]) <= 1
    assert kept["top"] <= box["top"] and box["top"] + box["height"] <= kept["top"] + kept["height"]
    assert kept["left"] <= box["left"] and box["left"] + box["width"] <= kept["left"] + kept["width"]


def test_no_resize_keeps_pixels():
    """Without a working size the output is exactly the crop of the input."""
    photo = _flash_photo(101, 131, 50, 70)
    prepared, rec = prepare_photo(photo)
    b = rec["crop_box"]
    assert torch.equal(prepared, photo[..., b["top"] : b["top"] + b["height"], b["left"] : b["left"] + b["width"]])
    assert rec["resize"] == "none"


def test_highlight_at_edge_and_bad_arguments_raise():
    """A highlight at the border (crop would be tiny) and invalid arguments give UserErrors."""
    with pytest.raises(UserError, match="near the edge"):
        prepare_photo(_flash_photo(120, 160, 2, 3))
    photo = _flash_photo(64, 64, 32, 32)
    with pytest.raises(UserError, match="discard_border"):
        prepare_photo(photo, discard_border=1.0)
    with pytest.raises(UserError, match="working_size"):
        prepare_photo(photo, working_size=(0, 10))
    with pytest.raises(UserError, match=r"\(1, 3, H, W\)"):
        prepare_photo(photo[:, :1])


def test_edge_highlight_can_fall_back_to_the_centre():
    """With edge_highlight='centre' a highlight at the border gives a full centred crop, recorded as a fallback."""
    prepared, rec = prepare_photo(_flash_photo(120, 160, 2, 3), edge_highlight="centre")
    assert tuple(prepared.shape[-2:]) == (120, 160)
    assert rec["center_highlight"] is False and "too near the edge" in rec["highlight_fallback"]


def test_weak_highlight_on_bricks_is_found_near_the_centre():
    """Under the paper's flash (cosine only, no falloff) a brick wall's highlight is weak and its light
    bricks are the brightest blurred spots: the flash model fitted over the whole photo still finds the
    centre, where the brightest-spot rule went to a corner (361 px off at 512 px)."""
    from matforge.simulation.photo import flash_photo, to_linear
    from matforge.materials.procedural import generate
    from matforge.render.flash import PAPER

    for seed in (0, 3):
        photo = to_linear(flash_photo(generate("bricks", 256, seed), PAPER, seed=seed)[0])
        r, c = find_highlight(photo)
        assert abs(r - 128) <= 26 and abs(c - 128) <= 26, (seed, r, c)


def test_uniform_photo_keeps_the_centre():
    r, c = find_highlight(torch.full((1, 3, 90, 120), 0.4))
    assert (r, c) == (44, 59) or (abs(r - 44.5) <= 2 and abs(c - 59.5) <= 2)


def test_the_kept_region_field_of_view_reaches_the_highlight_search(monkeypatch):
    """Discarding a border narrows the field of view the flash model is fitted with."""
    import math

    from matforge.io import prepare

    seen = {}
    real = prepare.locate_highlight

    def spy(photo, **kw):
        seen.update(kw)
        return real(photo, **kw)

    monkeypatch.setattr(prepare, "locate_highlight", spy)
    prepare.prepare_photo(_flash_photo(306, 408, 153, 204), discard_border=0.37, fov_deg=66.0)
    kept_fraction = round(408 * 0.63) / 408  # the kept region's width in whole pixels
    expected = math.degrees(2 * math.atan(kept_fraction * math.tan(math.radians(33.0))))
    assert seen["fov_deg"] == pytest.approx(expected)


def test_highlight_search_keeps_off_centre_highlights_and_stays_centred_on_matte_materials():
    """A glossy photo cropped so that its highlight is off the centre is found there; a rough stone, whose
    bright albedo fits a lobe almost as well anywhere, and a matte cloth give the centre (the flash is held
    over the sample), and the cloth is reported as showing no highlight."""
    from matforge.io.prepare import locate_highlight
    from matforge.simulation.photo import flash_photo, to_linear
    from matforge.materials.procedural import generate
    from matforge.render.flash import PAPER

    encoded, _ = flash_photo(generate("leather", 512, seed=1), PAPER, seed=1)
    off = to_linear(encoded)[..., 0:384, 0:384]           # the highlight at (256, 256) of 384 x 384
    row, col, strength = locate_highlight(off)
    assert abs(row - 256) <= 8 and abs(col - 256) <= 8 and strength > 0.5
    encoded, _ = flash_photo(generate("stone", 512, seed=7), PAPER, seed=7)
    row, col, _ = locate_highlight(to_linear(encoded))
    assert abs(row - 255.5) <= 12 and abs(col - 255.5) <= 12
    encoded, _ = flash_photo(generate("fabric", 256, seed=7), PAPER, seed=7)
    row, col, strength = locate_highlight(to_linear(encoded))
    assert (row, col) == (127, 127) and strength < 0.02


def test_the_prepared_photo_carries_its_own_field_of_view():
    """A known geometry: a flash photo of a uniform glossy plane at 66°, its centre half kept. The record's field of
    view is 2·atan(0.5·tan 33°), and rendering the kept maps at that field of view reproduces the prepared photo,
    while the whole photo's 66° does not (the highlight's width is set by the view and light angles)."""
    import math

    from matforge.materials.maps import MaterialMaps
    from matforge.render.flash import PAPER, render

    h = w = 256
    maps = MaterialMaps(diffuse=torch.full((1, 3, h, w), 0.2), specular=torch.full((1, 1, h, w), 0.5),
                        roughness=torch.full((1, 1, h, w), 0.25), normal=torch.tensor([0.0, 0, 1]).view(1, 3, 1, 1)
                        .expand(1, 3, h, w).contiguous())
    photo = render(maps, PAPER.replace(pixel_centers=True))
    prepared, record = prepare_photo(photo, discard_border=0.5, center_highlight=False)
    expected = math.degrees(2 * math.atan(0.5 * math.tan(math.radians(33))))
    assert record["fov_deg"] == pytest.approx(expected)
    kept = maps.crop(64, 64, 128, 128)
    at_crop = render(kept, PAPER.replace(pixel_centers=True, fov_deg=record["fov_deg"]))
    at_whole = render(kept, PAPER.replace(pixel_centers=True, fov_deg=66.0))
    assert (at_crop - prepared).abs().max() < 1e-4
    assert (at_whole - prepared).abs().max() > 0.05


def test_paper_preset_prepares_photos_as_the_paper():
    """--preset paper defaults to the paper's preparation (border 0.37, 1632 px long side); options given win; the
    other methods keep the whole photo at up to 1024 px."""
    from matforge.pipeline import CaptureOptions

    assert CaptureOptions(method="gan", preset="paper").photo_preparation() == (0.37, 1632)
    assert CaptureOptions(method="gan", preset="paper", discard_border=0.0, working_size=800).photo_preparation() \
        == (0.0, 800)
    assert CaptureOptions().photo_preparation() == (0.0, 1024)
    assert CaptureOptions(method="gan").photo_preparation() == (0.0, 1024)


def test_a_highlight_within_the_searchs_scatter_of_the_centre_keeps_the_whole_photo():
    """A highlight 2 px off the centre of a 256 px photo (within CENTRE_TOLERANCE) is taken to be at the centre: the
    photo is kept whole (no 252 px crop, which made the demo's maps 1010 px); 12 px off, the crop is centred on it."""
    photo = _flash_photo(256, 256, 129, 125)
    prepared, rec = prepare_photo(photo)
    assert rec["highlight_near_centre"] and rec["crop_box"] == rec["kept_box"] and prepared.shape[-2:] == (256, 256)
    prepared, rec = prepare_photo(_flash_photo(256, 256, 127, 140))
    assert not rec["highlight_near_centre"] and rec["crop_box"]["width"] < 256


def test_a_faint_lobe_off_the_centre_does_not_move_the_crop():
    """A matte sample under the flash with a broad bright patch of albedo off the centre (20% brighter): the flash
    model placed on the patch fits much better than at the centre, but only through a lobe of a few percent of the
    lit level, which is the albedo's layout, not a highlight: the centre is kept (the patch drew it 18 px off)."""
    from matforge.render.flash import PAPER, light_and_view, surface_points

    h = w = 256
    cos = light_and_view(surface_points(h, w, pixel_centers=PAPER.pixel_centers), PAPER)[0][:, 2:3]
    yy, xx = torch.arange(h, dtype=torch.float32)[:, None], torch.arange(w, dtype=torch.float32)[None, :]
    patch = 0.2 * torch.exp(-((yy - 180) ** 2 + (xx - 180) ** 2) / (2 * (0.15 * 256) ** 2))
    grain = 1 + 0.05 * torch.rand(3, h, w, generator=torch.Generator().manual_seed(0))
    row, col = find_highlight((0.3 * (1 + patch) * grain * cos[0]).unsqueeze(0))
    assert abs(row - 127.5) <= 4 and abs(col - 127.5) <= 4

