"""Reading photos and writing maps: JPEG, PNG (8/16-bit), TIFF and OpenEXR.

Convention
----------
- :func:`read_image` returns a float32 array of shape ``(H, W, 3)``, row 0 = the top of the image
  *as displayed*: the EXIF orientation is applied. Integer files are scaled to [0, 1] by their
  type's maximum (255, 65535) and stay in their stored encoding (usually sRGB); float files (EXR,
  float TIFF) are returned as stored (linear, possibly above 1). Grayscale is repeated to RGB; an
  alpha channel is dropped and noted in the info dict.
- :func:`read_photo_tensor` linearises that array with :func:`matforge.materials.maps.decode_photo`
  and returns a ``(1, 3, H, W)`` tensor.
- Writers take numpy arrays channel-last, ``(H, W)`` or ``(H, W, C)``, or torch tensors
  channel-first, ``(C, H, W)`` or ``(1, C, H, W)``; they write values as given (no colour
  conversion) and always atomically (:mod:`matforge.io.atomic`).

Pillow verifies JPEG and 8-bit PNG data completely (a truncated file raises instead of decoding a
grey lower half, as OpenCV would); 16-bit PNGs are verified by Pillow and then decoded by OpenCV,
because Pillow reduces 16-bit RGB to 8 bits.
"""

from __future__ import annotations

import contextlib
import math
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, NamedTuple

import cv2
import numpy as np
import OpenEXR
import tifffile
import torch
from PIL import Image, ImageFile

from matforge.errors import UserError
from matforge.io.atomic import atomic_path, atomic_write_bytes
from matforge.materials.maps import decode_photo

if TYPE_CHECKING:
    from matforge.io.camera import CameraResponse

#: Formats read, by file extension.
EXTENSIONS: dict[str, str] = {".jpg": "jpeg", ".jpeg": "jpeg", ".png": "png", ".tif": "tiff", ".tiff": "tiff",
                              ".exr": "exr"}

#: Largest accepted side, in pixels.
MAX_SIDE = 40_000

#: Largest accepted image, in pixels (400 MP; as float32 RGB that is already 4.8 GB).
MAX_PIXELS = 400_000_000

_EXIF_ORIENTATION = 0x0112


def _sniff(head: bytes) -> str | None:
    """The format a file's first bytes announce, whatever its extension says."""
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if head.startswith(b"\xff\xd8\xff"):
        return "jpeg"
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return "tiff"
    if head.startswith(b"\x76\x2f\x31\x01"):
        return "exr"
    return None


def _looks_like_text(head: bytes) -> bool:
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return all(c.isprintable() or c in "\r\n\t" for c in text)


def _check_size(path: Path, width: int, height: int, min_side: int, max_side: int, max_pixels: int) -> None:
    if max(width, height) > max_side or width * height > max_pixels:
        raise UserError(
            f"{path} is {width}x{height} px ({width * height / 1e6:.0f} MP), larger than matforge reads "
            f"({max_side} px a side, {max_pixels / 1e6:.0f} MP); resize it first, e.g. to 4096 px on the long side")
    if min(width, height) < min_side:
        raise UserError(f"{path} is only {width}x{height} px; at least {min_side} px a side is needed")


@contextlib.contextmanager
def _strict_pillow() -> Iterator[None]:
    # Pillow's decompression-bomb limit (~179 MP) is below ours, and a global LOAD_TRUNCATED_IMAGES = True
    # set by any other library would let truncated files pass: both are set for the duration of a read.
    saved = Image.MAX_IMAGE_PIXELS, ImageFile.LOAD_TRUNCATED_IMAGES
    Image.MAX_IMAGE_PIXELS, ImageFile.LOAD_TRUNCATED_IMAGES = None, False
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            yield
    finally:
        Image.MAX_IMAGE_PIXELS, ImageFile.LOAD_TRUNCATED_IMAGES = saved


def apply_orientation(image: np.ndarray, orientation: int) -> np.ndarray:
    """Turn a stored ``(H, W, C)`` array into its displayed orientation (EXIF/TIFF tag 274, values 1-8).

    Same result as Pillow's ``ImageOps.exif_transpose``; 6 means "rotate 90° clockwise to display".
    """
    ops = {
        1: lambda a: a,
        2: lambda a: a[:, ::-1],
        3: lambda a: a[::-1, ::-1],
        4: lambda a: a[::-1],
        5: lambda a: a.transpose(1, 0, 2),
        6: lambda a: np.rot90(a, k=-1),
        7: lambda a: a[::-1, ::-1].transpose(1, 0, 2),
        8: lambda a: np.rot90(a, k=1),
    }
    return np.ascontiguousarray(ops.get(orientation, ops[1])(image))


def _read_pillow(path: Path, fmt: str, limits: tuple[int, int, int]) -> tuple[np.ndarray, int, int]:
    """Decode a JPEG or PNG; returns the stored (not yet oriented) array, its bit depth and the orientation."""
    bits = 8
    if fmt == "png":
        with open(path, "rb") as f:
            ihdr = f.read(26)
        bits = ihdr[24] if len(ihdr) > 24 else 8  # a stub this short fails in Pillow below
    with _strict_pillow():
        try:
            with Image.open(path) as img:
                _check_size(path, *img.size, *limits)
                orientation = int(img.getexif().get(_EXIF_ORIENTATION, 1))
                img.load()
                if bits == 16:
                    array = None
                elif img.mode in ("L", "LA", "RGB", "RGBA"):
                    array = np.asarray(img)
                elif img.mode == "P":
                    array = np.asarray(img.convert("RGBA" if "transparency" in img.info else "RGB"))
                else:  # 1-bit, CMYK and YCbCr JPEGs
                    array = np.asarray(img.convert("L" if img.mode == "1" else "RGB"))
        except UserError:
            raise
        except Image.UnidentifiedImageError:
            raise UserError(f"{path} is not a readable {fmt.upper()} image; it may be corrupt") from None
        except (OSError, SyntaxError, ValueError) as e:
            raise UserError(f"{path} is corrupt or truncated ({e}); copy or export it again") from None
    if array is None:
        # Pillow has verified the whole data stream above; OpenCV keeps all 16 bits of RGB.
        array = cv2.imdecode(np.fromfile(path, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
        if array is None or array.dtype != np.uint16:
            raise UserError(f"{path} could not be decoded as a 16-bit PNG; export it again")
        if array.ndim == 3:
            array = cv2.cvtColor(array, cv2.COLOR_BGRA2RGBA if array.shape[2] == 4 else cv2.COLOR_BGR2RGB)
    return array, int(bits), orientation


def _read_tiff(path: Path, limits: tuple[int, int, int]) -> tuple[np.ndarray, int, int]:
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            axes = page.axes
            shape = dict(zip(axes, page.shape))
            _check_size(path, shape.get("X", 0), shape.get("Y", 0), *limits)
            if page.photometric not in (tifffile.PHOTOMETRIC.MINISBLACK, tifffile.PHOTOMETRIC.RGB):
                raise UserError(f"{path} uses the TIFF photometric interpretation {page.photometric.name}; "
                                "save it as RGB or as grayscale with black = 0 (MINISBLACK)")
            tag = page.tags.get("Orientation")
            orientation = int(tag.value) if tag is not None else 1
            array = page.asarray()
    except UserError:
        raise
    except KeyError as e:
        if "imagecodecs" in str(e):
            raise UserError(f"{path} uses a TIFF compression that needs the imagecodecs package: "
                            "pip install imagecodecs, or save the TIFF uncompressed or with ZIP") from None
        raise UserError(f"{path} is not a readable TIFF ({e})") from None
    except Exception as e:  # tifffile raises many types for damaged files
        raise UserError(f"{path} is corrupt or truncated ({type(e).__name__}: {e}); copy or export it again") from None
    if axes.startswith("S"):
        array = np.moveaxis(array, 0, -1)
    if array.ndim == 2:
        array = array[..., None]
    if array.ndim != 3:
        raise UserError(f"{path} has an unsupported TIFF layout (axes {axes}); save a single RGB or grayscale image")
    if array.dtype.kind == "f":
        bits = 8 * array.dtype.itemsize
    elif array.dtype in (np.uint8, np.uint16):
        bits = 8 * array.dtype.itemsize
    else:
        raise UserError(f"{path} stores {array.dtype} samples; save it as 8/16-bit unsigned or float TIFF")
    return array, bits, orientation


def _read_exr(path: Path, limits: tuple[int, int, int]) -> tuple[np.ndarray, int, int]:
    try:
        header = OpenEXR.File(str(path), header_only=True).header()
        lo, hi = header["dataWindow"]
        _check_size(path, int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1), *limits)
        channels = OpenEXR.File(str(path), separate_channels=True).channels()
    except UserError:
        raise
    except Exception as e:
        raise UserError(f"{path} is corrupt or truncated ({e}); copy or export it again") from None
    for names in (("R", "G", "B", "A"), ("R", "G", "B"), ("Y", "A"), ("Y",)):
        if all(n in channels for n in names):
            break
    else:
        raise UserError(f"{path} has EXR channels {sorted(channels)}; matforge reads R,G,B or Y")
    planes = [np.asarray(channels[n].pixels, dtype=np.float32) for n in names]
    bits = 16 if all(channels[n].pixels.dtype == np.float16 for n in names) else 32
    return np.stack(planes, axis=-1), bits, 1


def read_image(path: str | os.PathLike, *, min_side: int = 1, max_side: int = MAX_SIDE,
               max_pixels: int = MAX_PIXELS) -> tuple[np.ndarray, dict]:
    """Read an image file into a float32 ``(H, W, 3)`` array in its stored encoding (see the module docstring).

    Args:
        path: a JPEG, PNG (8/16-bit), TIFF (8/16-bit or float) or OpenEXR file. The content decides
            the decoder; an extension that disagrees is noted in the info dict.
        min_side, max_side, max_pixels: size limits; images outside them raise :class:`UserError`.

    Returns:
        ``(image, info)``; ``info`` holds ``path``, ``format``, ``width``, ``height`` (as displayed),
        ``bit_depth``, ``dtype``, ``color_space`` (a guess: ``"srgb"`` for integer files, ``"linear"``
        for float ones), ``orientation`` (the tag, 1 = none) and ``orientation_applied``, ``grayscale``,
        ``had_alpha`` and ``extension_mismatch``.
    """
    path = Path(path)
    if not path.exists():
        raise UserError(f"image not found: {path}; check the path")
    if path.is_dir():
        raise UserError(f"{path} is a folder, not an image; give an image file")
    ext = path.suffix.lower()
    if ext not in EXTENSIONS:
        raise UserError(f"{path} has unsupported type {ext or '(no extension)'!r}; use JPEG, PNG, TIFF or EXR")
    if path.stat().st_size == 0:
        raise UserError(f"{path} is empty (0 bytes); copy or export it again")
    with open(path, "rb") as f:
        head = f.read(64)
    fmt = _sniff(head)
    expected = EXTENSIONS[ext]
    if fmt is None:
        what = "its content is text" if _looks_like_text(head) else "its content is not a known image format"
        raise UserError(f"{path} is not a {expected.upper()} image ({what}); check that it is the right file")

    limits = (min_side, max_side, max_pixels)
    if fmt in ("jpeg", "png"):
        array, bits, orientation = _read_pillow(path, fmt, limits)
    elif fmt == "tiff":
        array, bits, orientation = _read_tiff(path, limits)
    else:
        array, bits, orientation = _read_exr(path, limits)

    if array.ndim == 2:
        array = array[..., None]
    dtype = str(array.dtype)
    if array.dtype.kind in "ui":
        image = array.astype(np.float32) / np.float32(np.iinfo(array.dtype).max)
        color_space = "srgb"
    else:
        image = array.astype(np.float32)
        if not np.isfinite(image).all():
            raise UserError(f"{path} contains NaN or infinite values; fix or re-export it")
        color_space = "linear"
    channels = image.shape[2]
    had_alpha = channels in (2, 4)
    if had_alpha:
        image = image[..., :-1]
    grayscale = image.shape[2] == 1
    if grayscale:
        image = np.repeat(image, 3, axis=2)
    image = apply_orientation(image, orientation)
    height, width = image.shape[:2]
    info = {
        "path": str(path),
        "format": fmt,
        "width": width,
        "height": height,
        "bit_depth": int(bits),
        "dtype": dtype,
        "color_space": color_space,
        "orientation": orientation,
        "orientation_applied": orientation in range(2, 9),
        "grayscale": grayscale,
        "had_alpha": had_alpha,
        "extension_mismatch": fmt != expected,
    }
    return image, info


#: EXIF tags of the camera's maker and model.
_EXIF_MAKE, _EXIF_MODEL = 0x010F, 0x0110


def _header(path: str | os.PathLike, read):
    """``read(img)`` of the file opened by Pillow, or None where Pillow cannot open it or ``read`` fails: the file was
    read as an image already, and what its header says (EXIF, JPEG sampling) is only a hint, never a failed
    capture."""
    try:
        with Image.open(path) as img:
            return read(img)
    except Exception:  # noqa: BLE001  any decoder failure means no hint
        return None


def exif_camera(path: str | os.PathLike) -> str | None:
    """The camera a JPEG, PNG or TIFF names in its EXIF (maker and model), or None: a file without the tags, or one
    Pillow cannot read them from."""
    exif = _header(path, lambda img: img.getexif())
    if exif is None:
        return None
    name = " ".join(str(exif.get(t, "")).strip().strip("\x00") for t in (_EXIF_MAKE, _EXIF_MODEL)).strip()
    return name or None


#: The EXIF sub-IFD and its tags that give the field of view: the 35 mm equivalent focal length; the physical focal
#: length with the focal plane's resolution (pixels per unit, unit 2 = inch, 3 = cm, 4 = mm) and the image's size
#: when shot; the digital zoom.
_EXIF_IFD = 0x8769
_FOCAL_35MM, _FOCAL_LENGTH, _DIGITAL_ZOOM = 0xA405, 0x920A, 0xA404
_PIXEL_X, _PIXEL_Y = 0xA002, 0xA003
_PLANE_X, _PLANE_Y, _PLANE_UNIT = 0xA20E, 0xA20F, 0xA210
_PLANE_UNIT_MM = {2: 25.4, 3: 10.0, 4: 1.0}
#: The diagonal of a 36 x 24 mm frame, which a 35 mm equivalent focal length refers to (CIPA DC-008).
FULL_FRAME_DIAGONAL_MM = math.hypot(36.0, 24.0)


class ExifFieldOfView(NamedTuple):
    """What a photo's EXIF says of its field of view (:func:`exif_field_of_view`)."""

    #: Horizontal field of view across the image, degrees; None when the EXIF does not give one that holds.
    deg: float | None
    #: Where it came from, or why there is none (for a user to read).
    source: str
    #: The EXIF named how the photo was shot, but the image was cropped since (so ``deg`` is None).
    stale: bool = False


def exif_field_of_view(path: str | os.PathLike, width: int, height: int) -> ExifFieldOfView:
    """The horizontal field of view, in degrees across ``width``, of a photo whose EXIF says how it was taken, and
    where it came from; no field of view (and why not) when its EXIF does not say, or no longer holds for the image.

    ``width`` and ``height`` are the image's as displayed (after its orientation), so a portrait photo's field of
    view is its short side's. Read from the 35 mm equivalent focal length (phones write it): the lens sees the
    diagonal of a 36 x 24 mm frame at that focal length, and the image's diagonal is that frame's. Else from the
    physical focal length and the sensor's size (the focal plane's resolution over the image as shot, as cameras
    write it), narrowed by the digital zoom. An image whose aspect is not the one it was shot at (the EXIF's pixel
    size) was cropped afterwards: its field of view is unknown.
    """
    exif = _header(path, lambda img: img.getexif().get_ifd(_EXIF_IFD))
    if not exif:
        return ExifFieldOfView(None, "no EXIF")

    def number(tag: int) -> float | None:
        try:
            v = float(exif[tag])
        except (KeyError, TypeError, ValueError, ZeroDivisionError):
            return None
        return v if math.isfinite(v) and v > 0 else None

    shot_x, shot_y = number(_PIXEL_X), number(_PIXEL_Y)
    if shot_x and shot_y:
        aspect, shot = max(width, height) / min(width, height), max(shot_x, shot_y) / min(shot_x, shot_y)
        if abs(aspect / shot - 1.0) > 0.01:
            return ExifFieldOfView(None, f"the photo is {width}x{height} px, but its EXIF says it was shot at "
                                   f"{shot_x:.0f}x{shot_y:.0f} px: cropped since, so its EXIF focal length no longer "
                                   "gives its field of view", stale=True)
    across = width / math.hypot(width, height)   # the width's share of the diagonal
    f35 = number(_FOCAL_35MM)
    if f35:
        fov = math.degrees(2.0 * math.atan(FULL_FRAME_DIAGONAL_MM * across / (2.0 * f35)))
        return ExifFieldOfView(fov, f"EXIF: {f35:g} mm (35 mm equivalent)")
    focal, plane_x, plane_y = number(_FOCAL_LENGTH), number(_PLANE_X), number(_PLANE_Y)
    unit = _PLANE_UNIT_MM.get(int(number(_PLANE_UNIT) or 2))
    if focal and plane_x and plane_y and shot_x and shot_y and unit:
        diagonal = math.hypot(shot_x / plane_x, shot_y / plane_y) * unit   # the sensor's, mm
        zoom = max(number(_DIGITAL_ZOOM) or 1.0, 1.0)
        fov = math.degrees(2.0 * math.atan(diagonal * across / (2.0 * focal * zoom)))
        zoomed = f", zoom {zoom:g}" if zoom > 1 else ""
        return ExifFieldOfView(fov, f"EXIF: {focal:g} mm on a {diagonal:.1f} mm sensor diagonal{zoomed}")
    return ExifFieldOfView(None, "no focal length in its EXIF")


#: Pillow's JPEG sampling codes (``JpegImagePlugin.get_sampling``) as chroma subsampling schemes.
_JPEG_SAMPLING = {0: "4:4:4", 1: "4:2:2", 2: "4:2:0"}
#: How :func:`read_photo_tensor` brings a JPEG's subsampled chroma to full resolution.
CHROMA_MODES = ("guided", "decoded")


def jpeg_chroma_subsampling(path: str | os.PathLike) -> str | None:
    """A colour JPEG's chroma subsampling as stored (``"4:2:0"``, ``"4:2:2"``, ``"4:4:4"``), or None (not a colour
    JPEG, or another scheme)."""
    from PIL import JpegImagePlugin

    def scheme(img) -> str | None:
        if img.format != "JPEG" or img.mode != "RGB":
            return None
        return _JPEG_SAMPLING.get(JpegImagePlugin.get_sampling(img))

    return _header(path, scheme)


#: Colour curves :func:`read_photo_tensor` accepts.
PHOTO_CURVES = ("srgb", "gamma2.2", "linear", "auto")


def check_photo_reading(curve: str, chroma: str, camera: bool) -> None:
    """One-line errors for :func:`read_photo_tensor`'s arguments (``camera``: a response is given), before a photo
    is read."""
    if curve not in PHOTO_CURVES:
        raise UserError(f"unknown colour curve {curve!r}; use one of {', '.join(PHOTO_CURVES)}")
    if chroma not in CHROMA_MODES:
        raise UserError(f"--chroma must be one of {', '.join(CHROMA_MODES)}, got {chroma!r}")
    if camera and curve != "auto":
        raise UserError(f"--curve {curve} and --camera both say how to linearise the photo: give one of them")


def read_photo_tensor(path: str | os.PathLike, curve: str = "auto", *, min_side: int = 1,
                      response: CameraResponse | None = None, chroma: str = "guided") -> tuple[torch.Tensor, dict]:
    """Read a photo as a linear ``(1, 3, H, W)`` float32 tensor.

    Args:
        curve: how the stored values are linearised: ``"srgb"`` (exact sRGB curve), ``"gamma2.2"``
            (the paper's code), ``"linear"`` (as stored) or ``"auto"`` (``"srgb"`` for integer files,
            ``"linear"`` for float files).
        response: instead of a colour curve, the camera's measured tone curve (``matforge calibrate-camera``,
            :mod:`matforge.io.camera`), for integer files; ``curve`` must then be ``"auto"``.
        chroma: a JPEG saved with subsampled colour (4:2:0, as phones save): ``"guided"`` brings it to full
            resolution guided by the luma (:func:`~matforge.imaging.guided_chroma_upsampling`), ``"decoded"`` keeps
            the decoder's interpolation.

    Returns:
        ``(photo, info)``; ``info`` is :func:`read_image`'s plus ``curve``, the curve applied (``"camera"`` for a
        ``response``), and ``chroma``: the stored scheme and what was done with it.
    """
    check_photo_reading(curve, chroma, response is not None)
    image, info = read_image(path, min_side=min_side)
    encoded = torch.from_numpy(image).permute(2, 0, 1).unsqueeze(0).contiguous()
    scheme = jpeg_chroma_subsampling(path) if info["format"] == "jpeg" and not info["grayscale"] else None
    info["chroma"] = {"stored": scheme, "restored": False}
    if scheme in ("4:2:0", "4:2:2") and chroma == "guided":
        from matforge.imaging import guided_chroma_upsampling

        if scheme == "4:2:2" and info["orientation"] in (5, 6, 7, 8):
            scheme = "4:4:0"  # the orientation transposed the image: its halved columns are rows now
        encoded = guided_chroma_upsampling(encoded, scheme)
        info["chroma"]["restored"] = True
    if response is not None:
        if info["color_space"] != "srgb":
            raise UserError(f"{path} holds floating-point (linear) values: a camera response is for the 8- or "
                            "16-bit files a camera encodes; drop --camera")
        info["curve"], info["camera_response"] = "camera", response.to_dict()
        return response.decode(encoded), info
    if curve == "auto":
        curve = "srgb" if info["color_space"] == "srgb" else "linear"
    info["curve"] = curve
    return decode_photo(encoded, curve), info


def _to_hwc(image: np.ndarray | torch.Tensor) -> np.ndarray:
    """Channel-last float32 numpy array from a writer's input (see the module docstring)."""
    if isinstance(image, torch.Tensor):
        t = image.detach().to("cpu", torch.float32)
        if t.dim() == 4:
            if t.shape[0] != 1:
                raise UserError(f"can write one image at a time, got a batch of {t.shape[0]}")
            t = t[0]
        if t.dim() == 2:
            t = t.unsqueeze(0)
        if t.dim() != 3:
            raise UserError(f"image tensor must be (C, H, W) or (1, C, H, W), got {tuple(image.shape)}")
        array = t.permute(1, 2, 0).numpy()
    else:
        array = np.asarray(image, dtype=np.float32)
        if array.ndim == 2:
            array = array[..., None]
        if array.ndim != 3:
            raise UserError(f"image array must be (H, W) or (H, W, C), got {array.shape}")
    if array.shape[2] not in (1, 3, 4):
        raise UserError(f"can write 1, 3 or 4 channels, got {array.shape[2]}")
    if not np.isfinite(array).all():
        raise UserError("image to write has NaN or infinite values")
    return array


#: Bit depths of integer image files.
BIT_DEPTHS = (8, 16)


def check_bits(bits: int, what: str = "bit depth") -> None:
    """:class:`UserError` unless ``bits`` is one of :data:`BIT_DEPTHS`."""
    if bits not in BIT_DEPTHS:
        raise UserError(f"{what} must be 8 or 16, got {bits!r}")


def _quantise(image: np.ndarray | torch.Tensor, bits: int, fmt: str) -> np.ndarray:
    check_bits(bits, f"{fmt} bit depth")
    dtype = np.uint8 if bits == 8 else np.uint16
    return np.round(np.clip(_to_hwc(image), 0.0, 1.0) * np.iinfo(dtype).max).astype(dtype)


def _opencv_order(quantised: np.ndarray) -> np.ndarray:
    if quantised.shape[2] == 3:
        return cv2.cvtColor(quantised, cv2.COLOR_RGB2BGR)
    if quantised.shape[2] == 4:
        return cv2.cvtColor(quantised, cv2.COLOR_RGBA2BGRA)
    return quantised


def encode_png(image: np.ndarray | torch.Tensor, bits: int = 16) -> bytes:
    """PNG file bytes of values in [0, 1] (clipped), 8 or 16 bits, 1, 3 or 4 channels."""
    ok, encoded = cv2.imencode(".png", _opencv_order(_quantise(image, bits, "PNG")))
    if not ok:
        raise OSError("OpenCV could not encode a PNG")
    return encoded.tobytes()


def write_png(path: str | os.PathLike, image: np.ndarray | torch.Tensor, bits: int = 16, *,
              overwrite: bool = False) -> Path:
    """Write values in [0, 1] (clipped) as an 8- or 16-bit PNG with 1, 3 or 4 channels, atomically.

    Values are stored as given: encode colour maps (e.g. sRGB) before calling. Returns ``path``.
    """
    return atomic_write_bytes(path, encode_png(image, bits), overwrite)


def write_tiff(path: str | os.PathLike, image: np.ndarray | torch.Tensor, bits: int = 16, *,
               overwrite: bool = False) -> Path:
    """Write values in [0, 1] (clipped) as an 8- or 16-bit, deflate-compressed TIFF, atomically."""
    quantised = _quantise(image, bits, "TIFF")
    photometric = "minisblack" if quantised.shape[2] == 1 else "rgb"
    extra = ("unassoc",) if quantised.shape[2] == 4 else None
    with atomic_path(path, overwrite) as tmp:
        tifffile.imwrite(tmp, quantised[..., 0] if quantised.shape[2] == 1 else quantised,
                         photometric=photometric, extrasamples=extra, compression="zlib")
    return Path(path)


#: JPEG quality of map files (4:4:4, no chroma subsampling: maps are data, not photos).
JPEG_QUALITY = 95


def write_jpeg(path: str | os.PathLike, image: np.ndarray | torch.Tensor, *, overwrite: bool = False) -> Path:
    """Write values in [0, 1] (clipped) as an 8-bit JPEG (1 or 3 channels), atomically."""
    quantised = _quantise(image, 8, "JPEG")
    if quantised.shape[2] == 4:
        raise UserError("JPEG has no alpha channel; write this map as PNG or TIFF")
    params = [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY, cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
              cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]
    ok, encoded = cv2.imencode(".jpg", _opencv_order(quantised), params)
    if not ok:
        raise OSError(f"OpenCV could not encode {path} as JPEG")
    return atomic_write_bytes(path, encoded.tobytes(), overwrite)


def write_all(jobs) -> list:
    """Run image writers (zero-argument callables) side by side and return their results in order.

    Encoders (OpenCV's PNG/JPEG, zlib, OpenEXR) release the GIL, so a result folder's dozens of maps
    are written by threads at once; the first error is raised after every writer has finished.
    """
    from concurrent.futures import ThreadPoolExecutor

    jobs = list(jobs)
    if len(jobs) < 2:
        return [job() for job in jobs]
    with ThreadPoolExecutor(max_workers=min(len(jobs), max(1, os.cpu_count() or 1))) as pool:
        futures = [pool.submit(job) for job in jobs]
    return [f.result() for f in futures]


def write_exr(path: str | os.PathLike, image: np.ndarray | torch.Tensor, channel_names: list[str] | None = None,
              *, half: bool = False, overwrite: bool = False) -> Path:
    """Write float values (not clipped) as a ZIP-compressed OpenEXR file, atomically.

    Args:
        channel_names: one name per channel; default ``Y`` / ``R, G, B`` / ``R, G, B, A``.
        half: store float16 instead of float32.
    """
    array = _to_hwc(image)
    n = array.shape[2]
    if channel_names is None:
        channel_names = {1: ["Y"], 3: ["R", "G", "B"], 4: ["R", "G", "B", "A"]}[n]
    if len(channel_names) != n or len(set(channel_names)) != n:
        raise UserError(f"need {n} distinct channel names for EXR, got {channel_names}")
    dtype = np.float16 if half else np.float32
    planes = {name: np.ascontiguousarray(array[..., i].astype(dtype)) for i, name in enumerate(channel_names)}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path, overwrite) as tmp:
        OpenEXR.File(header, planes).write(str(tmp))
    return Path(path)
