"""Tests for matforge.io.images: faithful round trips, EXIF orientation, and one-line errors for bad files."""

import struct
import zlib

import numpy as np
import OpenEXR
import pytest
import tifffile
import torch
from PIL import Image, ImageFile, ImageOps

from matforge.errors import UserError
from matforge.io.images import read_image, read_photo_tensor, write_exr, write_png
from matforge.materials.maps import gamma_to_linear, srgb_to_linear


def _rand(h=12, w=20, c=3, seed=0):
    return np.random.default_rng(seed).random((h, w, c), dtype=np.float32)


# ----------------------------------------------------------------------------------------------
# round trips
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("channels", [1, 3])
def test_png_round_trip_within_quantisation(tmp_path, bits, channels):
    """write_png then read_image reproduces values to half a quantisation step; gray comes back as RGB."""
    a = _rand(c=channels)
    write_png(tmp_path / "a.png", a, bits)
    b, info = read_image(tmp_path / "a.png")
    assert b.shape == (12, 20, 3) and b.dtype == np.float32
    assert np.abs(b - np.repeat(a, 3 // channels, axis=2)).max() <= 0.5 / (2**bits - 1) + 1e-7
    assert info["bit_depth"] == bits and info["color_space"] == "srgb" and info["grayscale"] == (channels == 1)


@pytest.mark.parametrize("bits", [8, 16])
def test_png_channel_order_is_rgb(tmp_path, bits):
    """A red tensor written (channel-first, batched) is red for Pillow too (no BGR swap leaks out)."""
    red = torch.zeros(1, 3, 4, 4)
    red[:, 0] = 1.0
    write_png(tmp_path / "r.png", red, bits)
    assert Image.open(tmp_path / "r.png").convert("RGB").getpixel((1, 1)) == (255, 0, 0)
    back, _ = read_image(tmp_path / "r.png")
    assert np.allclose(back[1, 1], [1, 0, 0])


@pytest.mark.parametrize("bits", [8, 16])
def test_alpha_is_dropped_and_noted(tmp_path, bits):
    """RGBA files give their RGB, exactly, with had_alpha set."""
    a = _rand(c=4)
    write_png(tmp_path / "a.png", a, bits)
    b, info = read_image(tmp_path / "a.png")
    assert info["had_alpha"] and b.shape[2] == 3
    assert np.abs(b - a[..., :3]).max() <= 0.5 / (2**bits - 1) + 1e-7


def test_palette_png_reads_as_its_colours(tmp_path):
    """A palette PNG decodes to the palette's RGB values."""
    img = Image.fromarray((_rand() * 255).astype(np.uint8)).convert("P")
    img.save(tmp_path / "p.png")
    b, _ = read_image(tmp_path / "p.png")
    assert np.array_equal(np.round(b * 255).astype(np.uint8), np.asarray(img.convert("RGB")))


def test_exr_float32_exact_and_half_within_precision(tmp_path):
    """EXR float32 round-trips exactly (values above 1 kept); half within float16 rounding; both linear."""
    a = _rand() * 4.0
    write_exr(tmp_path / "f.exr", a)
    b, info = read_image(tmp_path / "f.exr")
    assert np.array_equal(a, b) and info["color_space"] == "linear" and info["bit_depth"] == 32
    write_exr(tmp_path / "h.exr", a, half=True)
    b, info = read_image(tmp_path / "h.exr")
    assert np.allclose(a, b, rtol=2**-11, atol=0) and info["bit_depth"] == 16


def test_exr_grayscale_and_channel_names(tmp_path):
    """A single Y channel reads as gray RGB; unknown channel names are refused with the names listed."""
    a = _rand(c=1)
    write_exr(tmp_path / "y.exr", a)
    b, info = read_image(tmp_path / "y.exr")
    assert info["grayscale"] and np.array_equal(b[..., 2], a[..., 0])
    write_exr(tmp_path / "z.exr", a, ["Z"])
    with pytest.raises(UserError, match=r"channels \['Z'\]"):
        read_image(tmp_path / "z.exr")


@pytest.mark.parametrize("planar", [False, True])
def test_tiff_uint16_and_float(tmp_path, planar):
    """16-bit TIFF scales by 65535 (sRGB guess); float TIFF is returned as stored (linear guess)."""
    a = (_rand() * 65535).astype(np.uint16)
    data = np.moveaxis(a, -1, 0) if planar else a
    tifffile.imwrite(tmp_path / "a.tif", data, photometric="rgb", planarconfig="separate" if planar else "contig")
    b, info = read_image(tmp_path / "a.tif")
    assert np.allclose(b, a / 65535.0, atol=1e-7) and info["bit_depth"] == 16 and info["color_space"] == "srgb"
    f = _rand() * 2.0
    tifffile.imwrite(tmp_path / "f.tiff", f, photometric="rgb")
    b, info = read_image(tmp_path / "f.tiff")
    assert np.array_equal(b, f) and info["color_space"] == "linear"


def test_lzw_tiff_without_imagecodecs_says_what_to_install(tmp_path):
    """An LZW TIFF without the imagecodecs package gives a UserError naming that package."""
    try:
        import imagecodecs  # noqa: F401
        pytest.skip("imagecodecs is installed, so LZW TIFFs decode")
    except ImportError:
        pass
    Image.fromarray((_rand() * 255).astype(np.uint8)).save(tmp_path / "l.tif", compression="tiff_lzw")
    with pytest.raises(UserError, match="imagecodecs"):
        read_image(tmp_path / "l.tif")


# ----------------------------------------------------------------------------------------------
# orientation
# ----------------------------------------------------------------------------------------------
def test_jpeg_orientation_6_is_rotated_clockwise(tmp_path):
    """A JPEG stored landscape with orientation 6 reads portrait, the stored left edge at the top."""
    stored = np.zeros((16, 32, 3), dtype=np.uint8)
    stored[:, :16, 0] = 255  # left half red
    stored[:, 16:, 2] = 255  # right half blue
    img = Image.fromarray(stored)
    exif = img.getexif()
    exif[0x0112] = 6
    img.save(tmp_path / "o.jpg", exif=exif, quality=95)
    b, info = read_image(tmp_path / "o.jpg")
    assert b.shape == (32, 16, 3)
    assert info["orientation"] == 6 and info["orientation_applied"]
    top, bottom = b[:14].mean(axis=(0, 1)), b[18:].mean(axis=(0, 1))
    assert top[0] > 0.9 and top[2] < 0.1 and bottom[2] > 0.9 and bottom[0] < 0.1


@pytest.mark.parametrize("orientation", range(1, 9))
def test_orientation_matches_pillow_exif_transpose(tmp_path, orientation):
    """For every EXIF orientation the returned array equals Pillow's ImageOps.exif_transpose."""
    img = Image.fromarray((_rand(5, 7) * 255).astype(np.uint8))
    exif = img.getexif()
    exif[0x0112] = orientation
    img.save(tmp_path / "o.png", exif=exif)
    expected = np.asarray(ImageOps.exif_transpose(Image.open(tmp_path / "o.png")).convert("RGB"))
    b, _ = read_image(tmp_path / "o.png")
    assert np.array_equal(np.round(b * 255).astype(np.uint8), expected)


# ----------------------------------------------------------------------------------------------
# bad inputs
# ----------------------------------------------------------------------------------------------
def _png_chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _png_header_only(width, height):
    """A PNG whose header claims ``width`` x ``height`` but whose pixel data is a few bytes."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 16)
    return b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", idat) + _png_chunk(b"IEND", b"")


def test_missing_directory_empty_and_unsupported(tmp_path):
    """Missing path, a folder, an empty file and an unknown extension each give a specific UserError."""
    with pytest.raises(UserError, match="not found"):
        read_image(tmp_path / "nope.jpg")
    with pytest.raises(UserError, match="is a folder"):
        read_image(tmp_path)
    (tmp_path / "e.png").write_bytes(b"")
    with pytest.raises(UserError, match=r"empty \(0 bytes\)"):
        read_image(tmp_path / "e.png")
    (tmp_path / "a.bmp").write_bytes(b"BM....")
    with pytest.raises(UserError, match="unsupported type '.bmp'"):
        read_image(tmp_path / "a.bmp")


def test_text_renamed_png_is_refused(tmp_path):
    """A text file named .png is reported as text, not as a decoder traceback."""
    (tmp_path / "t.png").write_text("hello, I am not an image\n")
    with pytest.raises(UserError, match=r"not a PNG image \(its content is text\)"):
        read_image(tmp_path / "t.png")


def test_truncated_jpeg_png_and_exr_are_detected(tmp_path):
    """Files cut in half raise 'corrupt or truncated' instead of decoding a partial image."""
    big = (np.random.default_rng(1).random((96, 128, 3)) * 255).astype(np.uint8)
    Image.fromarray(big).save(tmp_path / "a.jpg", quality=90)
    write_png(tmp_path / "a.png", big / 255.0, 16)
    write_exr(tmp_path / "a.exr", big / 255.0)
    for name in ("a.jpg", "a.png", "a.exr"):
        data = (tmp_path / name).read_bytes()
        cut = tmp_path / f"cut_{name}"
        cut.write_bytes(data[: len(data) // 2])
        with pytest.raises(UserError, match="corrupt or truncated"):
            read_image(cut)


def test_truncation_detected_even_if_pillow_is_told_to_allow_it(tmp_path, monkeypatch):
    """A global ImageFile.LOAD_TRUNCATED_IMAGES = True (set by some other library) does not let a cut JPEG pass, and is restored."""
    Image.fromarray((_rand(64, 64) * 255).astype(np.uint8)).save(tmp_path / "a.jpg")
    data = (tmp_path / "a.jpg").read_bytes()
    (tmp_path / "cut.jpg").write_bytes(data[: len(data) // 2])
    monkeypatch.setattr(ImageFile, "LOAD_TRUNCATED_IMAGES", True)
    with pytest.raises(UserError, match="corrupt or truncated"):
        read_image(tmp_path / "cut.jpg")
    assert ImageFile.LOAD_TRUNCATED_IMAGES is True


def test_size_limits(tmp_path):
    """min_side refuses a 1x1 image; a header claiming 50000x50000 px is refused before decoding, suggesting a resize."""
    write_png(tmp_path / "one.png", np.ones((1, 1, 3)), 8)
    read_image(tmp_path / "one.png")
    with pytest.raises(UserError, match="only 1x1 px; at least 64 px"):
        read_image(tmp_path / "one.png", min_side=64)
    (tmp_path / "huge.png").write_bytes(_png_header_only(50_000, 50_000))
    with pytest.raises(UserError, match="50000x50000 px.*resize it first"):
        read_image(tmp_path / "huge.png")


def test_non_finite_exr_is_refused(tmp_path):
    """NaN pixels in a float file raise UserError."""
    a = _rand()
    a[0, 0, 0] = np.nan
    planes = {n: np.ascontiguousarray(a[..., i]) for i, n in enumerate("RGB")}
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, planes).write(str(tmp_path / "n.exr"))
    with pytest.raises(UserError, match="NaN"):
        read_image(tmp_path / "n.exr")


def test_content_decides_decoder_when_extension_lies(tmp_path):
    """A JPEG saved as .png is decoded as JPEG and the mismatch noted."""
    Image.fromarray((_rand(16, 16) * 255).astype(np.uint8)).save(tmp_path / "x.png", format="JPEG")
    _, info = read_image(tmp_path / "x.png")
    assert info["format"] == "jpeg" and info["extension_mismatch"]


def test_writers_refuse_to_overwrite_and_bad_input(tmp_path):
    """Writers raise UserError for an existing target, a bad bit depth, 2 channels or NaN values."""
    write_png(tmp_path / "a.png", _rand(), 8)
    with pytest.raises(UserError, match="already exists"):
        write_png(tmp_path / "a.png", _rand(), 8)
    with pytest.raises(UserError, match="8 or 16"):
        write_png(tmp_path / "b.png", _rand(), 12)
    with pytest.raises(UserError, match="1, 3 or 4 channels"):
        write_png(tmp_path / "c.png", _rand(c=2), 8)
    bad = _rand()
    bad[0, 0] = np.inf
    with pytest.raises(UserError, match="NaN or infinite"):
        write_exr(tmp_path / "d.exr", bad)


# ----------------------------------------------------------------------------------------------
# photo tensor
# ----------------------------------------------------------------------------------------------
def test_read_photo_tensor_curves(tmp_path):
    """auto linearises 8-bit files with sRGB and keeps EXR linear; gamma2.2 applies x^2.2; bad names fail."""
    a = _rand()
    write_png(tmp_path / "a.png", a, 16)
    encoded = torch.from_numpy(read_image(tmp_path / "a.png")[0]).permute(2, 0, 1)[None]
    photo, info = read_photo_tensor(tmp_path / "a.png")
    assert photo.shape == (1, 3, 12, 20) and photo.dtype == torch.float32 and info["curve"] == "srgb"
    assert torch.allclose(photo, srgb_to_linear(encoded))
    photo, _ = read_photo_tensor(tmp_path / "a.png", curve="gamma2.2")
    assert torch.allclose(photo, gamma_to_linear(encoded))
    write_exr(tmp_path / "a.exr", a)
    photo, info = read_photo_tensor(tmp_path / "a.exr")
    assert info["curve"] == "linear" and torch.equal(photo[0].permute(1, 2, 0), torch.from_numpy(a))
    with pytest.raises(UserError, match="unknown colour curve"):
        read_photo_tensor(tmp_path / "a.png", curve="rec709")


def test_a_jpegs_subsampled_chroma_is_restored_guided_by_the_luma(tmp_path):
    """A 4:2:0 JPEG is read with its chroma brought back to full resolution (``info["chroma"]`` says so), unless
    ``chroma="decoded"``; a 4:4:4 JPEG or a PNG is left as decoded; a wrong mode is one line."""
    yy, xx = np.meshgrid(np.arange(48), np.arange(48), indexing="ij")
    weave = ((yy + xx) % 3 == 0)[..., None]
    rgb = np.where(weave, np.array([40, 60, 170]), np.array([235, 235, 230])).astype(np.uint8)
    Image.fromarray(rgb).save(tmp_path / "a.jpg", quality=100, subsampling=2)
    Image.fromarray(rgb).save(tmp_path / "full.jpg", quality=100, subsampling=0)
    Image.fromarray(rgb).save(tmp_path / "a.png")
    restored, info = read_photo_tensor(tmp_path / "a.jpg")
    assert info["chroma"] == {"stored": "4:2:0", "restored": True}
    decoded, info = read_photo_tensor(tmp_path / "a.jpg", chroma="decoded")
    assert info["chroma"] == {"stored": "4:2:0", "restored": False}
    truth, info = read_photo_tensor(tmp_path / "a.png")
    assert info["chroma"] == {"stored": None, "restored": False}
    assert float((restored - truth).abs().mean()) < 0.8 * float((decoded - truth).abs().mean())
    assert read_photo_tensor(tmp_path / "full.jpg")[1]["chroma"] == {"stored": "4:4:4", "restored": False}
    with pytest.raises(UserError, match="--chroma"):
        read_photo_tensor(tmp_path / "a.jpg", chroma="sharp")


def _tagged_jpeg(path, size, **tags):
    """A JPEG of ``size`` (w, h) whose EXIF sub-IFD holds ``tags`` ({tag id: value})."""
    from PIL.TiffImagePlugin import IFDRational

    exif = Image.Exif()
    ifd = exif.get_ifd(0x8769)
    for tag, value in tags.items():
        ifd[int(tag, 16)] = IFDRational(value) if isinstance(value, float) else value
    Image.new("RGB", size, (120, 60, 30)).save(path, exif=exif)
    return path


def test_the_field_of_view_is_read_from_the_exif(tmp_path):
    """A phone's 35 mm equivalent (26 mm on a 4:3 frame: 67.3° across the long side, the short side's in portrait);
    a camera's focal length on its sensor (35 mm on a 23.5 x 15.6 mm APS-C sensor: 37.1°, halved in tangent by a 2x
    digital zoom); a photo cropped to another aspect, or without the tags, gives none."""
    from matforge.io.images import exif_field_of_view

    phone = _tagged_jpeg(tmp_path / "phone.jpg", (400, 300), **{"0xA405": 26, "0xA002": 4000, "0xA003": 3000})
    fov, source, _ = exif_field_of_view(phone, 400, 300)
    assert fov == pytest.approx(67.30, abs=0.01) and "26 mm" in source
    assert exif_field_of_view(phone, 300, 400)[0] == pytest.approx(53.06, abs=0.01)   # shown in portrait
    cropped = exif_field_of_view(phone, 400, 400)
    assert cropped.deg is None and cropped.stale and "cropped" in cropped.source
    assert not exif_field_of_view(phone, 400, 300).stale
    per_inch = {"0xA20E": 6000 / (23.5 / 25.4), "0xA20F": 4000 / (15.6 / 25.4), "0xA210": 2}
    camera = _tagged_jpeg(tmp_path / "camera.jpg", (600, 400), **{"0x920A": 35.0, "0xA002": 6000, "0xA003": 4000},
                          **per_inch)
    assert exif_field_of_view(camera, 600, 400)[0] == pytest.approx(37.1, abs=0.1)
    zoomed = _tagged_jpeg(tmp_path / "zoomed.jpg", (600, 400), **{"0x920A": 35.0, "0xA002": 6000, "0xA003": 4000,
                                                                   "0xA404": 2.0}, **per_inch)
    fov = exif_field_of_view(zoomed, 600, 400)[0]
    assert np.tan(np.radians(fov) / 2) == pytest.approx(np.tan(np.radians(37.1) / 2) / 2, rel=0.01)
    Image.new("RGB", (64, 48)).save(tmp_path / "plain.jpg")
    assert exif_field_of_view(tmp_path / "plain.jpg", 64, 48)[0] is None
    write_png(tmp_path / "p.png", _rand(), 8)
    assert exif_field_of_view(tmp_path / "p.png", 20, 12)[0] is None
