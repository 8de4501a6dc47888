"""Evaluation suites: seeded, reproducible sets of flash photos, most with ground-truth maps.

- :func:`procedural`: a dozen materials of :func:`matforge.materials.procedural.suite`, rendered as
  flash photos by :func:`matforge.simulation.photo.flash_photo` (8-bit sRGB, sensor noise).
- :func:`supertuxkart`: photo-based texture sets of the Debian package ``supertuxkart-data``
  (diffuse + normal + gloss maps, see :data:`STK_SETS`) turned into SVBRDFs by :func:`stk_svbrdf` and
  rendered as flash photos. The package is large (628 MB download, checked with ``apt-cache show``
  before fetching); only the needed files are unpacked and the package file is then deleted.
- :func:`glmark2`: the small ``glmark2-data`` grass pair (diffuse + normal, 512 px), for CI.
- :func:`cube2`: 18 tiling colour + normal pairs of ``cube2-data`` (Cube 2: Sauerbraten's textures), a
  validation set that no training or tuning of the default capture used.
- :func:`zero_ad`: 17 of the 81 terrain texture sets of ``0ad-data`` (0 A.D.'s cliffs, dirt, grass, paving,
  sand, made from photographs; 1.4 GB download, one archive unpacked once), a source no training and no choice
  of the default used.
- :func:`photos`: real photos without ground truth, scikit-image's ``brick``, ``grass`` and
  ``gravel`` (grayscale, not flash-lit; for the synthesis metrics and visual checks).

Debian data is fetched with ``apt-get download`` and unpacked with ``dpkg-deb --fsys-tarfile`` into
``$MATFORGE_CACHE/data`` (default ``~/.cache/matforge/data``), never into the source tree. When
apt or the network is missing, :class:`SuiteUnavailable` says why.

Licences (recorded per case in :attr:`Case.licence`, read from the package's DEP-5
``/usr/share/doc/<package>/copyright``):

- supertuxkart-data 1.4: the diffuse maps fall under ``Files: *``, GPL-3+ (SuperTuxKart team); the
  normal and gloss maps are CC-BY-SA-3.0, 2017 Jean-Manuel Clémençon.
- glmark2-data 2023.01: GPL-3+ (glmark2 developers).
- cube2-data 1.3: CC-BY-3.0 (Mozilla Foundation; Gregor Koch, John 'geartrooper' Siar, the Apricot project).
- 0ad-data 0.0.26: the art is CC-BY-SA-3.0 (Wildfire Games).
- scikit-image data: CC0 (brick: CC0Textures Bricks25; grass: linolafett "Grass-01"; gravel:
  CC0Textures Gravel04).
- procedural: generated, no third-party content.

Normal maps of third-party sets come in both conventions (in supertuxkart-data 1.4 some sets are
OpenGL, others DirectX); :func:`infer_normal_convention` decides per map from the curl of the slope
field, and every map is converted to OpenGL.
"""

from __future__ import annotations

import fnmatch
import re
import shutil
import subprocess
import tarfile
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

from matforge.errors import UserError
from matforge.perceptual.weights import cache_root
from matforge.materials.maps import (MaterialMaps, convert_normal_convention, decode_normal, infer_normal_convention,
                                     luminance, normalize, srgb_to_linear)
from matforge.render.flash import PAPER, RenderSettings


class SuiteUnavailable(UserError):
    """A suite's data cannot be fetched here (no apt, no network, not enough disk); the message says why."""


@dataclass
class Case:
    """One evaluation case.

    Attributes:
        name: a label, unique within its suite.
        photo: the photo, linear ``(1, 3, H, W)`` (decoded from ``encoded`` where there is one).
        maps: the ground-truth maps, or ``None`` for real photos.
        settings: the render settings the photo was taken with, exposure included
            (:func:`matforge.simulation.photo.auto_exposure`); render evaluation conditions with these.
        licence: provenance and licence of the data.
        encoded: the photo as saved, ``H x W x 3`` uint8 sRGB, when simulated.
    """

    name: str
    photo: torch.Tensor
    maps: MaterialMaps | None
    settings: RenderSettings
    licence: str
    encoded: np.ndarray | None = field(default=None, repr=False)


def data_dir(cache_dir: str | Path | None = None) -> Path:
    """Where suite data is cached: ``cache_dir`` or ``cache_root() / "data"``."""
    return Path(cache_dir).expanduser() if cache_dir is not None else cache_root() / "data"


def _resize(x: torch.Tensor, size: int) -> torch.Tensor:
    """Centre-crop ``(B, C, H, W)`` to a square and resample it to ``size`` (antialiased bilinear)."""
    h, w = x.shape[-2:]
    s = min(h, w)
    x = x[..., (h - s) // 2:(h - s) // 2 + s, (w - s) // 2:(w - s) // 2 + s]
    if s == size:
        return x
    return F.interpolate(x, size=(size, size), mode="bilinear", antialias=True, align_corners=False)


def _simulate(name: str, maps: MaterialMaps, settings: RenderSettings, seed: int, noise_std: float,
              licence: str) -> Case:
    from matforge.simulation.photo import auto_exposure, flash_photo, to_linear

    encoded, _ = flash_photo(maps, settings, noise_std=noise_std, seed=seed, bits=8, curve="srgb")
    return Case(name, to_linear(encoded, "srgb"), maps, auto_exposure(maps, settings), licence, encoded)


# ---------------------------------------------------------------------------------------------
# procedural
# ---------------------------------------------------------------------------------------------
def procedural(n: int = 12, size: int = 256, seed: int = 0, *, settings: RenderSettings = PAPER,
               noise_std: float = 0.01) -> list[Case]:
    """``n`` procedural materials (seeds ``seed + i``) as simulated flash photos (noise seed ``seed + i``)."""
    from matforge.materials.procedural import suite

    licence = "generated by matforge.materials.procedural (no third-party content)"
    return [_simulate(name, maps, settings, seed + i, noise_std, licence)
            for i, (name, maps) in enumerate(suite(n, size, seed))]


# ---------------------------------------------------------------------------------------------
# conventions of third-party maps
# ---------------------------------------------------------------------------------------------
def _read_rgb(path: Path) -> torch.Tensor:
    """An 8-bit image file as ``(1, 3, H, W)`` values in [0, 1] (alpha dropped, grey expanded)."""
    with Image.open(path) as im:
        a = np.asarray(im.convert("RGB"), dtype=np.float32) / 255.0
    return torch.from_numpy(a).permute(2, 0, 1).unsqueeze(0).contiguous()


def _read_normal(path: Path, size: int) -> torch.Tensor:
    n = decode_normal(_read_rgb(path))
    n = convert_normal_convention(n, infer_normal_convention(n), "opengl")
    n = normalize(_resize(n, size))
    # A few texels of hand-made maps point into the surface; the container refuses z < 0.
    return normalize(torch.cat([n[:, :2], n[:, 2:].clamp_min(1e-3)], dim=1))


# ---------------------------------------------------------------------------------------------
# Debian packages
# ---------------------------------------------------------------------------------------------
def debian_package_size(package: str) -> int:
    """Download size in bytes of ``package`` (``apt-cache show``); raises :class:`SuiteUnavailable`."""
    if shutil.which("apt-cache") is None:
        raise SuiteUnavailable(f"apt-cache is not available, so {package} cannot be fetched (Debian/Ubuntu only)")
    proc = subprocess.run(["apt-cache", "show", "--no-all-versions", package], capture_output=True, text=True)
    m = re.search(r"^Size:\s*(\d+)", proc.stdout, re.M)
    if proc.returncode != 0 or m is None:
        raise SuiteUnavailable(f"apt does not know {package}; run `apt-get update` or enable Debian main")
    return int(m.group(1))


def _member_name(name: str) -> str:
    return name[2:] if name.startswith("./") else name


def fetch_debian_package(package: str, patterns: list[str], cache_dir: str | Path | None = None, *,
                         download: bool = True) -> Path:
    """Unpack the files of ``package`` matching the glob ``patterns`` into the cache; returns the root.

    Idempotent: a completed unpack is reused. ``download=False`` only looks in the cache. The
    ``.deb`` goes to a temporary folder beside the cache and is deleted after unpacking.
    """
    root = data_dir(cache_dir) / package
    marker = root / ".complete"
    if marker.is_file() and marker.read_text().split("\n") == patterns:
        return root
    if not download:
        raise SuiteUnavailable(f"{package} is not in the cache ({root}); fetch it first (download=True)")
    for tool in ("apt-get", "dpkg-deb"):
        if shutil.which(tool) is None:
            raise SuiteUnavailable(f"{tool} is not available, so {package} cannot be fetched (Debian/Ubuntu only)")
    size = debian_package_size(package)
    root.parent.mkdir(parents=True, exist_ok=True)
    free = shutil.disk_usage(root.parent).free
    if free < 2 * size:
        raise SuiteUnavailable(f"{package} needs {2 * size / 1e6:.0f} MB free in {root.parent}, "
                               f"only {free / 1e6:.0f} MB are")
    with tempfile.TemporaryDirectory(prefix=f".{package}-", dir=root.parent) as tmp:
        proc = subprocess.run(["apt-get", "download", package], cwd=tmp, capture_output=True, text=True)
        debs = sorted(Path(tmp).glob(f"{package}_*.deb"))
        if proc.returncode != 0 or not debs:
            last = (proc.stderr.strip().splitlines() or ["no .deb written"])[-1]
            raise SuiteUnavailable(f"apt-get download {package} failed ({last})")
        unpack = Path(tmp) / "root"
        dpkg = subprocess.Popen(["dpkg-deb", "--fsys-tarfile", str(debs[0])], stdout=subprocess.PIPE)
        found = 0
        with tarfile.open(fileobj=dpkg.stdout, mode="r|") as tar:
            for member in tar:
                if member.isfile() and any(fnmatch.fnmatchcase(_member_name(member.name), p) for p in patterns):
                    tar.extract(member, unpack, filter="data")
                    found += 1
        if dpkg.wait() != 0 or found == 0:
            raise SuiteUnavailable(f"dpkg-deb could not unpack {debs[0].name} (or it has none of {patterns})")
        if root.exists():
            shutil.rmtree(root)
        (unpack / ".complete").write_text("\n".join(patterns))
        unpack.rename(root)
    return root


def dep5_licence(copyright_file: Path, path: str) -> str:
    """``"License (Copyright)"`` of ``path`` in a DEP-5 ``copyright`` file (last matching stanza wins)."""
    best = None
    for para in re.split(r"\n\s*\n", copyright_file.read_text(encoding="utf-8", errors="replace")):
        fields: dict[str, str] = {}
        key = None
        for line in para.splitlines():
            if line[:1] in (" ", "\t") and key is not None:
                fields[key] += "\n" + line.strip()
            elif ":" in line:
                key, value = line.split(":", 1)
                fields[key] = value.strip()
        if "Files" in fields and any(fnmatch.fnmatchcase(path, g) for g in fields["Files"].split()):
            best = fields
    if best is None:
        return "unknown licence"
    owners = [c for c in best.get("Copyright", "").splitlines() if c.strip()]
    owner = " ".join(owners[0].split()) + (" et al." if len(owners) > 1 else "") if owners else "unknown"
    return f"{best.get('License', 'unknown').splitlines()[0]} ({owner})"


# ---------------------------------------------------------------------------------------------
# supertuxkart-data
# ---------------------------------------------------------------------------------------------
STK_PACKAGE = "supertuxkart-data"
STK_TEXTURES = "usr/share/games/supertuxkart/data/textures"
#: Photo-based texture sets with diffuse, ``_Normal`` and gloss maps (painted, emissive and logo
#: textures of the package are left out).
STK_SETS: tuple[str, ...] = (
    "stk_generic_brickA", "stk_generic_ice_a", "stk_generic_rock_a", "stk_generic_snow_a", "stk_greyMetal_a",
    "stktex_frozenWaterFall_a", "stktex_generic_WoodB", "stktex_generic_roadSnow_a", "stktex_generic_rockA",
    "stktex_snowRock_a",
)
#: F0 of dielectrics in SuperTuxKart's shader (``combine_diffuse_color.frag``: mix(0.04, albedo, metallic)).
STK_DIELECTRIC_F0 = 0.04


def stk_gloss_to_roughness(gloss: torch.Tensor) -> torch.Tensor:
    """Perceptual roughness from SuperTuxKart's gloss value g (red channel of ``*_gloss.png``).

    STK shades with a normalised Blinn-Phong lobe of exponent n = 2^(10 g + 1)
    (``utils/SpecularBRDF.frag``). Walter et al. 2007 match Blinn-Phong to a microfacet lobe by
    n = 2 / α² − 2, so α = sqrt(2 / (n + 2)); with α = r² (GGX ≈ Beckmann at these α),
    r = (2 / (n + 2))^(1/4). g = 0 gives r ≈ 0.84, g = 0.5 gives 0.42, g = 1 gives 0.18.
    """
    n = torch.exp2(10.0 * gloss + 1.0)
    return (2.0 / (n + 2.0)) ** 0.25


def stk_svbrdf(diffuse_srgb: torch.Tensor, gloss_map: torch.Tensor, normal: torch.Tensor) -> MaterialMaps:
    """SVBRDF maps from a SuperTuxKart texture set; all ``(1, ·, H, W)``.

    ``gloss_map`` holds STK's layer 2: R = gloss, G = metallic, B = emission (ignored). The rule,
    following STK's own shading: roughness = :func:`stk_gloss_to_roughness` (R); specular (one
    channel) = 0.04 (1 − m) + m · luminance(albedo); diffuse = albedo (1 − m), the albedo being the
    sRGB-decoded diffuse map. ``normal`` is unit, OpenGL.
    """
    albedo = srgb_to_linear(diffuse_srgb)
    metallic = gloss_map[:, 1:2]
    specular = STK_DIELECTRIC_F0 * (1.0 - metallic) + metallic * luminance(albedo)
    return MaterialMaps(diffuse=albedo * (1.0 - metallic), specular=specular.clamp(0.0, 1.0),
                        roughness=stk_gloss_to_roughness(gloss_map[:, 0:1]), normal=normal)


def _stk_files(textures: Path, name: str) -> tuple[Path, Path, Path]:
    def one(pattern: str) -> Path:
        hits = sorted(p for p in textures.glob(pattern) if p.suffix in (".png", ".jpg"))
        if not hits:
            raise SuiteUnavailable(f"{STK_PACKAGE} lacks {pattern} in {textures}")
        return hits[0]

    return one(f"{name}.*"), one(f"{name}_Normal.*"), one(f"{name}_gloss*")


def supertuxkart(size: int = 256, seed: int = 0, *, settings: RenderSettings = PAPER, noise_std: float = 0.01,
                 sets: tuple[str, ...] = STK_SETS, cache_dir: str | Path | None = None,
                 download: bool = True) -> list[Case]:
    """The :data:`STK_SETS` as simulated flash photos at ``size`` (noise seed ``seed + i``)."""
    patterns = [f"{STK_TEXTURES}/{s}*" for s in STK_SETS] + [f"usr/share/doc/{STK_PACKAGE}/copyright"]
    root = fetch_debian_package(STK_PACKAGE, patterns, cache_dir, download=download)
    textures = root / STK_TEXTURES
    copyright_file = root / "usr/share/doc" / STK_PACKAGE / "copyright"
    cases = []
    for i, name in enumerate(sets):
        if name not in STK_SETS:
            raise UserError(f"unknown SuperTuxKart set {name!r}; use one of {', '.join(STK_SETS)}")
        diff, nrm, gloss = _stk_files(textures, name)
        maps = stk_svbrdf(_resize(_read_rgb(diff), size), _resize(_read_rgb(gloss), size), _read_normal(nrm, size))
        maps.extra.update(source=f"{STK_PACKAGE} {diff.name}")
        licence = "; ".join(f"{p.name}: {dep5_licence(copyright_file, f'data/textures/{p.name}')}"
                            for p in (diff, nrm, gloss)) + f" [{copyright_file}]"
        cases.append(_simulate(name, maps, settings, seed + i, noise_std, licence))
    return cases


# ---------------------------------------------------------------------------------------------
# glmark2-data
# ---------------------------------------------------------------------------------------------
GLMARK2_PACKAGE = "glmark2-data"
GLMARK2_TEXTURES = "usr/share/glmark2/textures"
GLMARK2_PAIR = ("terrain-grasslight-512.jpg", "terrain-grasslight-512-nm.jpg")
#: The pair has no gloss map: a rough dielectric (documented constants, not data).
GLMARK2_ROUGHNESS = 0.7
GLMARK2_SPECULAR = 0.04


def glmark2(size: int = 128, seed: int = 0, *, settings: RenderSettings = PAPER, noise_std: float = 0.01,
            cache_dir: str | Path | None = None, download: bool = True) -> list[Case]:
    """glmark2's grass diffuse + normal pair (6.6 MB package) as one simulated flash photo.

    Roughness :data:`GLMARK2_ROUGHNESS` and specular :data:`GLMARK2_SPECULAR` are constant.
    """
    patterns = [f"{GLMARK2_TEXTURES}/{f}" for f in GLMARK2_PAIR] + [f"usr/share/doc/{GLMARK2_PACKAGE}/copyright"]
    root = fetch_debian_package(GLMARK2_PACKAGE, patterns, cache_dir, download=download)
    textures = root / GLMARK2_TEXTURES
    diffuse = srgb_to_linear(_resize(_read_rgb(textures / GLMARK2_PAIR[0]), size))
    ones = torch.ones_like(diffuse[:, :1])
    maps = MaterialMaps(diffuse=diffuse, specular=GLMARK2_SPECULAR * ones, roughness=GLMARK2_ROUGHNESS * ones,
                        normal=_read_normal(textures / GLMARK2_PAIR[1], size),
                        extra={"source": f"{GLMARK2_PACKAGE} {GLMARK2_PAIR[0]}"})
    copyright_file = root / "usr/share/doc" / GLMARK2_PACKAGE / "copyright"
    licence = f"{dep5_licence(copyright_file, 'data/textures/' + GLMARK2_PAIR[0])} [{copyright_file}]"
    return [_simulate("grasslight", maps, settings, seed, noise_std, licence)]


# ---------------------------------------------------------------------------------------------
# cube2-data (Cube 2: Sauerbraten)
# ---------------------------------------------------------------------------------------------
CUBE2_PACKAGE = "cube2-data"
CUBE2_TEXTURES = "usr/share/games/cube2/packages"
#: Tiling colour + normal pairs of ``cube2-data`` (relative to :data:`CUBE2_TEXTURES`), one per material:
#: walls, rock, ground, wood, bark, plates and panels from four authors' folders; UV atlases of models,
#: lava and water are left out. A set none of the relief prior's training data or tuning suites holds.
CUBE2_SETS: tuple[tuple[str, str], ...] = (
    ("gk/dds/gk_ground_m_01_cc_512.jpg", "gk/dds/gk_ground_m_01_nm_512.jpg"),
    ("gk/dds/gk_ground_m_02_cc_512.jpg", "gk/dds/gk_ground_m_02_nm_512.jpg"),
    ("gk/fantasy/castell_plaster_gk_v01/castell_plaster_gk_v01_cc.jpg",
     "gk/fantasy/castell_plaster_gk_v01/castell_plaster_gk_v01_nm.jpg"),
    ("gk/fantasy/castell_wall_gk_v01/castell_wall_gk_v01_cc.jpg", "gk/fantasy/castell_wall_gk_v01/castell_wall_gk_v01_nm.jpg"),
    ("gk/fantasy/iron_plates_gk_v01/iron_plates_gk_v01_cc.jpg", "gk/fantasy/iron_plates_gk_v01/iron_plates_gk_v01_nm.jpg"),
    ("gk/fantasy/rock_formation_gk_v01/rock_formation_gk_v01_cc.jpg",
     "gk/fantasy/rock_formation_gk_v01/rock_formation_gk_v01_nm.png"),
    ("gk/fantasy/stone_ground_gk_v01/stone_ground_gk_v01_cc.jpg", "gk/fantasy/stone_ground_gk_v01/stone_ground_gk_v01_nm.png"),
    ("gk/fantasy/stone_ground_tiles_gk_v01/stone_ground_tiles_gk_v01_cc.jpg",
     "gk/fantasy/stone_ground_tiles_gk_v01/stone_ground_tiles_gk_v01_nm.jpg"),
    ("gk/fantasy/wooden_planks_gk_v01/wooden_planks_gk_v01_cc.png", "gk/fantasy/wooden_planks_gk_v01/wooden_planks_gk_v01_nm.png"),
    ("gk/fantasy/wooden_roof_tiles_gk_v01/wooden_roof_tiles_gk_v01_cc.jpg",
     "gk/fantasy/wooden_roof_tiles_gk_v01/wooden_roof_tiles_gk_v01_nm.jpg"),
    ("gk/future/diamond_plate_gk/diamond_plate_gk_cc.png", "gk/future/diamond_plate_gk/diamond_plate_gk_nm.png"),
    ("gk/future/panel_gk_003/panel_gk_003_cc.png", "gk/future/panel_gk_003/panel_gk_003_nm.png"),
    ("gk/future/wall_plate_05_gk/wall_plate_05_gk_cc.png", "gk/future/wall_plate_05_gk/wall_plate_05_gk_nm.png"),
    ("gor/cr_env_tex_002_cc.jpg", "gor/cr_env_tex_002_nm.jpg"),
    ("gor/cr_env_tex_005_cc.jpg", "gor/cr_env_tex_005_nm.jpg"),
    ("yo_frankie/generic_redrock_col.jpg", "yo_frankie/generic_redrock_nor.jpg"),
    ("yo_frankie/stone_cliff_tile_001_col.jpg", "yo_frankie/stone_cliff_tile_001_nor.jpg"),
    ("yo_frankie/trees_bark_001_col.jpg", "yo_frankie/trees_bark_001_nor.jpg"),
)
#: The sets have no specular or roughness in physical units (their ``_sc`` maps are shader masks): a
#: dielectric F0 and a roughness that varies between materials (documented constants, not data).
CUBE2_SPECULAR = 0.04
CUBE2_ROUGHNESS = (0.35, 0.8)


def cube2(size: int = 256, seed: int = 0, *, settings: RenderSettings = PAPER, noise_std: float = 0.01,
          cache_dir: str | Path | None = None, download: bool = True) -> list[Case]:
    """The :data:`CUBE2_SETS` of Debian's ``cube2-data`` (173 MB download; CC-BY-3.0) as simulated flash
    photos at ``size`` (noise seed ``seed + i``); roughness spread over :data:`CUBE2_ROUGHNESS` by the
    golden-ratio sequence, so that neighbouring sets differ."""
    patterns = [f"{CUBE2_TEXTURES}/{f}" for pair in CUBE2_SETS for f in pair] + [f"usr/share/doc/{CUBE2_PACKAGE}/copyright"]
    root = fetch_debian_package(CUBE2_PACKAGE, patterns, cache_dir, download=download)
    textures = root / CUBE2_TEXTURES
    copyright_file = root / "usr/share/doc" / CUBE2_PACKAGE / "copyright"
    lo, hi = CUBE2_ROUGHNESS
    cases = []
    for i, (colour, normal) in enumerate(CUBE2_SETS):
        diffuse = srgb_to_linear(_resize(_read_rgb(textures / colour), size))
        ones = torch.ones_like(diffuse[:, :1])
        r = lo + (hi - lo) * ((0.5 + i * 0.6180339887) % 1.0)
        maps = MaterialMaps(diffuse=diffuse, specular=CUBE2_SPECULAR * ones, roughness=r * ones,
                            normal=_read_normal(textures / normal, size),
                            extra={"source": f"{CUBE2_PACKAGE} {colour}"})
        name = Path(colour).stem.removesuffix("_512").removesuffix("_cc").removesuffix("_col")
        licence = f"{dep5_licence(copyright_file, 'packages/' + colour)} [{copyright_file}]"
        cases.append(_simulate(name, maps, settings, seed + i, noise_std, licence))
    return cases


# ---------------------------------------------------------------------------------------------
# 0ad-data (0 A.D.)
# ---------------------------------------------------------------------------------------------
ZERO_AD_PACKAGE = "0ad-data"
#: The game's art is packed in one archive (3.3 GB unpacked from the 1.4 GB package).
ZERO_AD_ARCHIVE = "usr/share/games/0ad/mods/public/public.zip"
#: Every 5th of 0 A.D.'s 81 terrain texture sets in sorted order (17): textures made from photographs of cliffs,
#: dirt, grass, paving, sand and forest floor. A source none of the trained models or tuning suites holds.
ZERO_AD_STRIDE = 5
#: The terrain's specular maps are shader masks without physical units: a dielectric F0 and a roughness that
#: varies between materials, as for Cube 2 (documented constants, not data).
ZERO_AD_SPECULAR = 0.04
ZERO_AD_ROUGHNESS = (0.35, 0.8)


def zero_ad_terrain(cache_dir: str | Path | None = None, *, download: bool = True) -> tuple[Path, Path]:
    """The folder of 0 A.D.'s terrain texture sets (:func:`~matforge.materials.texture_sets.unpack_0ad_terrain`,
    unpacked once beside the package's cache) and the package's copyright file."""
    from matforge.materials.texture_sets import unpack_0ad_terrain

    copyright_path = f"usr/share/doc/{ZERO_AD_PACKAGE}/copyright"
    root = fetch_debian_package(ZERO_AD_PACKAGE, [ZERO_AD_ARCHIVE, copyright_path], cache_dir, download=download)
    try:
        folder = unpack_0ad_terrain(root / ZERO_AD_ARCHIVE, data_dir(cache_dir) / "0ad-terrain")
    except (zipfile.BadZipFile, OSError) as exc:
        raise SuiteUnavailable(f"{root / ZERO_AD_ARCHIVE} cannot be read ({exc}); delete {root} and the suite fetches "
                               "it again") from None
    return folder, root / copyright_path


def zero_ad(size: int = 256, seed: int = 0, *, settings: RenderSettings = PAPER, noise_std: float = 0.01,
            cache_dir: str | Path | None = None, download: bool = True) -> list[Case]:
    """Every :data:`ZERO_AD_STRIDE`-th terrain texture set of Debian's ``0ad-data`` (CC-BY-SA) as simulated flash
    photos at ``size`` (noise seed ``seed + i``); roughness spread over :data:`ZERO_AD_ROUGHNESS` by the
    golden-ratio sequence, as for :func:`cube2`."""
    from matforge.materials.texture_sets import texture_set_pairs

    folder, copyright_file = zero_ad_terrain(cache_dir, download=download)
    lo, hi = ZERO_AD_ROUGHNESS
    licence = f"{dep5_licence(copyright_file, 'binaries/data/mods/public/art/textures/terrain/*')} [{copyright_file}]"
    cases = []
    for i, (colour, normal) in enumerate(texture_set_pairs(folder)[::ZERO_AD_STRIDE]):
        diffuse = srgb_to_linear(_resize(_read_rgb(colour), size))
        ones = torch.ones_like(diffuse[:, :1])
        r = lo + (hi - lo) * ((0.5 + i * 0.6180339887) % 1.0)
        maps = MaterialMaps(diffuse=diffuse, specular=ZERO_AD_SPECULAR * ones, roughness=r * ones,
                            normal=_read_normal(normal, size), extra={"source": f"{ZERO_AD_PACKAGE} {colour.stem}"})
        cases.append(_simulate(colour.stem.replace("__", "_"), maps, settings, seed + i, noise_std, licence))
    return cases


# ---------------------------------------------------------------------------------------------
# real photos without ground truth
# ---------------------------------------------------------------------------------------------
PHOTO_LICENCES = {
    "brick": "CC0 (scikit-image data; CC0Textures Bricks25)",
    "grass": "CC0 (scikit-image data; linolafett, Grass-01)",
    "gravel": "CC0 (scikit-image data; CC0Textures Gravel04)",
}


def photos(size: int = 256) -> list[Case]:
    """scikit-image's grayscale ``brick``, ``grass`` and ``gravel`` (512 px), linearised (sRGB) and
    resampled to ``size``; no ground truth, ``settings`` is :data:`~matforge.render.flash.PAPER`."""
    try:
        import skimage.data
    except ImportError as exc:
        raise SuiteUnavailable("the photo suite needs scikit-image: pip install scikit-image") from exc
    cases = []
    for name, licence in PHOTO_LICENCES.items():
        grey = torch.from_numpy(getattr(skimage.data, name)().astype(np.float32) / 255.0)
        photo = srgb_to_linear(_resize(grey.view(1, 1, *grey.shape).expand(1, 3, -1, -1), size))
        cases.append(Case(name, photo.contiguous(), None, PAPER, licence))
    return cases


SUITES = {"procedural": procedural, "supertuxkart": supertuxkart, "glmark2": glmark2, "cube2": cube2, "0ad": zero_ad,
          "photos": photos}


def load_suite(name: str, **kwargs) -> list[Case]:
    """The suite ``name`` of :data:`SUITES` with its keyword arguments."""
    if name not in SUITES:
        raise UserError(f"unknown suite {name!r}; use one of {', '.join(SUITES)}")
    return SUITES[name](**kwargs)
