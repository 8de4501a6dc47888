"""The flatbed training data: simulated scans of SVBSDFs, generated once to disk and streamed.

Materials come from the procedural families (:mod:`~.families`) and, optionally, from folders in the
MatSynth layout (:func:`load_matsynth_material`) and from real texture sets (colour image + normal map,
:func:`~matforge.materials.texture_sets.texture_set_pairs`; read as opaque layers, :func:`texture_set_layer`).
Each material is scanned by ``scanners_per_material`` random scanners (:func:`~.scanners.random_scanner`:
a directional and a back-lit scan each) and once by the diffuse reference scanner, then stored with its maps.

On disk (``generate_dataset``)::

    data/
        shard_00000.safetensors   scan (N, K, 3, S, S), backlit_scan (N, K, 3, S, S), diffuse_scan (N, 3, S, S),
                                  diffuse (N, 3, S, S) linear albedo, normal (N, 3, S, S) OpenGL,
                                  specular, roughness, opacity, transmittance (N, 1, S, S); float16;
                                  metadata "materials": JSON list of {source, family | folder | colour,
                                  seed, scanners}
        ...
        index.json                written last: an interrupted generation leaves no index

:class:`ScanDataset` reads one (material, scanner) pair per item from the shards (safetensors slices,
no full load) and augments it (:func:`~.augment.augment_sample`) with a generator seeded by the run
seed, the epoch and the item's index; :func:`make_loader` shards the items over ranks with a
:class:`~torch.utils.data.distributed.DistributedSampler`.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Callable, Iterator

import torch
import torch.nn.functional as F
from safetensors import safe_open
from safetensors.torch import save_file
from torch.utils.data import DataLoader, Dataset, Sampler
from torch.utils.data.distributed import DistributedSampler

from matforge.errors import UserError
from matforge.io.atomic import atomic_path, atomic_write_text
from matforge.io.images import read_image
from matforge.materials.maps import MaterialMaps, decode_normal, luminance, normalize, srgb_to_linear
from matforge.materials.texture_sets import texture_set_material, texture_set_pairs
from matforge.methods.flatbed.augment import augment_sample, half_turn, sample_generator
from matforge.methods.flatbed.config import AugmentConfig, DataConfig
from matforge.methods.flatbed.families import ALL_FAMILIES, generate_material
from matforge.methods.flatbed.scanners import backlit_scan, diffuse_scan, directional_scan, lamp_side, random_scanner

FORMAT = "matforge.flatbed.data/1"
INDEX_NAME = "index.json"
MAP_NAMES = ("diffuse", "normal", "specular", "roughness", "opacity", "transmittance")
GENERATE_HINT = "generate it with `matforge train-scan` (it writes the data first) or data.generate_dataset"

# ---------------------------------------------------------------------------------------------
# MatSynth folders
# ---------------------------------------------------------------------------------------------
#: File-name words of each MatSynth map (matched against the words of a file's stem, case-insensitive).
MATSYNTH_WORDS = {
    "basecolor": ("basecolor", "albedo"),
    "normal": ("normal",),
    "roughness": ("roughness",),
    "specular": ("specular",),
    "metallic": ("metallic", "metalness"),
    "opacity": ("opacity", "alpha"),
    "height": ("height", "displacement"),
    "transmittance": ("transmittance", "translucency"),
}
_IMAGE_EXTS = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr"}
#: F0 of dielectrics in the metallic workflow.
DIELECTRIC_F0 = 0.04


def _matsynth_files(folder: Path) -> dict[str, Path]:
    found: dict[str, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() not in _IMAGE_EXTS or not p.is_file():
            continue
        words = set(re.split(r"[_\-\s.]+", p.stem.lower()))
        for name, keys in MATSYNTH_WORDS.items():
            if name not in found and words & set(keys):
                found[name] = p
    return found


def find_matsynth_materials(root: str | os.PathLike) -> list[Path]:
    """Folders under ``root`` (recursively, ``root`` included) that hold a basecolor and a normal map."""
    root = Path(root)
    if not root.is_dir():
        raise UserError(f"{root} is not a folder; give the folder of MatSynth materials")
    folders = [root, *sorted(p for p in root.rglob("*") if p.is_dir())]
    return [f for f in folders if {"basecolor", "normal"} <= set(_matsynth_files(f))]


def _read(path: Path) -> torch.Tensor:
    array, _ = read_image(path)
    return torch.from_numpy(array).permute(2, 0, 1).unsqueeze(0).float()


def _square(t: torch.Tensor, size: int) -> torch.Tensor:
    """Centre square crop, then an antialiased bilinear resize to ``size``."""
    h, w = t.shape[-2:]
    s = min(h, w)
    t = t[..., (h - s) // 2:(h - s) // 2 + s, (w - s) // 2:(w - s) // 2 + s]
    return t if s == size else F.interpolate(t, size=(size, size), mode="bilinear", antialias=True, align_corners=False)


def load_matsynth_material(folder: str | os.PathLike, size: int) -> MaterialMaps:
    """One material folder in the MatSynth layout as linear thin-layer maps at ``size`` x ``size``.

    - basecolor: sRGB; normal: OpenGL (MatSynth's convention), (n + 1) / 2; roughness, metallic,
      opacity, height: linear, first channel; specular: sRGB colour, reduced to its luminance (the
      estimator predicts one channel).
    - Without a specular map, the metallic workflow gives F0 = mix(0.04, basecolor, m) and
      A = basecolor (1 − m); without either, F0 = 0.04. Opacity defaults to 1; transmittance, which
      MatSynth does not have, to 0 unless a ``transmittance``/``translucency`` file exists.
    """
    folder = Path(folder)
    files = _matsynth_files(folder) if folder.is_dir() else {}
    missing = [m for m in ("basecolor", "normal") if m not in files]
    if missing:
        raise UserError(f"{folder} lacks a {' and a '.join(missing)} map; a MatSynth material folder needs "
                        "files named like basecolor.png and normal.png")
    base = srgb_to_linear(_square(_read(files["basecolor"]), size))
    normal = normalize(decode_normal(_square(_read(files["normal"]), size)))
    ones = torch.ones_like(base[:, :1])

    def channel(name: str, default: float) -> torch.Tensor:
        return _square(_read(files[name]), size)[:, :1].clamp(0.0, 1.0) if name in files else default * ones

    metallic = channel("metallic", 0.0)
    if "specular" in files:
        specular = luminance(srgb_to_linear(_square(_read(files["specular"]), size)))
    else:
        specular = luminance(DIELECTRIC_F0 * (1.0 - metallic) + base * metallic)
    height = channel("height", 0.5) if "height" in files else None
    return MaterialMaps(diffuse=(base * (1.0 - metallic)).clamp(0.0, 1.0), specular=specular.clamp(0.0, 1.0),
                        roughness=channel("roughness", 0.5), normal=normal, height=height,
                        opacity=channel("opacity", 1.0), transmittance=channel("transmittance", 0.0),
                        extra={"source": "matsynth", "folder": str(folder)})


# ---------------------------------------------------------------------------------------------
# generation
# ---------------------------------------------------------------------------------------------
def texture_set_layer(colour: str | os.PathLike, normal: str | os.PathLike, size: int,
                      seed: int) -> MaterialMaps | None:
    """A real texture set as an opaque thin layer: its colour as albedo, its normal map, a random uniform
    specular and roughness (:func:`~matforge.materials.texture_sets.texture_set_material`), opacity 1 and
    no transmittance; None when the files cannot be read or the map is no normal map. Real opaque textures
    are what teach the estimator that dark texture is not a hole."""
    maps = texture_set_material(Path(colour), Path(normal), size, torch.Generator().manual_seed(seed))
    if maps is None:
        return None
    ones = torch.ones_like(maps.roughness)
    return MaterialMaps(diffuse=maps.diffuse, specular=maps.specular, roughness=maps.roughness, normal=maps.normal,
                        opacity=ones, transmittance=torch.zeros_like(ones), extra=maps.extra)


def _material(source: dict, size: int) -> MaterialMaps | None:
    if source["source"] == "matsynth":
        return load_matsynth_material(source["folder"], size)
    if source["source"] == "texture-set":
        return texture_set_layer(source["colour"], source["normal"], size, source["seed"])
    return generate_material(source["family"], size, source["seed"])


def _render(maps: MaterialMaps, index: int, cfg: DataConfig) -> tuple[dict[str, torch.Tensor], list[dict]]:
    gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + index)
    scanners = [random_scanner(gen, f"random_{index}_{k}") for k in range(cfg.scanners_per_material)]
    out = {
        "scan": torch.cat([directional_scan(maps, s, gen) for s in scanners]),
        "backlit_scan": torch.cat([backlit_scan(maps, s, gen) for s in scanners]),
        "diffuse_scan": diffuse_scan(maps, mode=cfg.diffuse_mode, samples=cfg.hemisphere_samples)[0],
    }
    for name in MAP_NAMES:
        t = getattr(maps, name)
        out[name] = (t if t is not None else torch.zeros_like(maps.roughness))[0]
    return out, [s.to_dict() for s in scanners]


def generate_dataset(out_dir: str | os.PathLike, cfg: DataConfig, matsynth_root: str | os.PathLike | None = None,
                     families: tuple[str, ...] = ALL_FAMILIES, overwrite: bool = False,
                     progress: Callable[[int, int], None] | None = None,
                     textures: str | os.PathLike | None = None) -> Path:
    """Render ``cfg.materials`` procedural materials (families in turn, seeds from ``cfg.seed``), every
    MatSynth folder under ``matsynth_root`` and every texture set under ``textures`` (pairs that are no
    readable colour + normal map are skipped) into shards; returns the path of ``index.json``.

    ``progress(done, total)`` is called after each material.
    """
    out = Path(out_dir)
    if (out / INDEX_NAME).exists() and not overwrite:
        raise UserError(f"{out} already holds a data set; use it, choose another folder or allow overwriting")
    unknown = [f for f in families if f not in ALL_FAMILIES]
    if unknown or not families:
        raise UserError(f"unknown material families {unknown}; use some of {', '.join(ALL_FAMILIES)}")
    sources = [{"source": "procedural", "family": families[i % len(families)], "seed": cfg.seed * 100_003 + i}
               for i in range(cfg.materials)]
    if matsynth_root is not None:
        sources += [{"source": "matsynth", "folder": str(f)} for f in find_matsynth_materials(matsynth_root)]
    if textures is not None:
        pairs = texture_set_pairs(textures)
        if not pairs:
            raise UserError(f"{textures} holds no texture set (an image X beside a normal map X_n or X_nm)")
        sources += [{"source": "texture-set", "colour": str(c), "normal": str(n), "seed": cfg.seed * 100_003 + k}
                    for k, (c, n) in enumerate(pairs)]
    if not sources:
        raise UserError("the data set would be empty; ask for some procedural materials or give MatSynth folders")
    out.mkdir(parents=True, exist_ok=True)
    shards = []
    for start in range(0, len(sources), cfg.shard_size):
        chunk = sources[start:start + cfg.shard_size]
        rendered, meta = [], []
        for i, source in enumerate(chunk, start):
            maps = _material(source, cfg.size)
            if maps is not None:
                sample, scanners = _render(maps, i, cfg)
                rendered.append(sample)
                meta.append({**source, "scanners": scanners})
            if progress is not None:
                progress(i + 1, len(sources))
        if not rendered:
            continue
        tensors = {k: torch.stack([r[k] for r in rendered]).to(torch.float16).contiguous() for k in rendered[0]}
        name = f"shard_{len(shards):05d}.safetensors"
        with atomic_path(out / name, overwrite=True) as tmp:
            save_file(tensors, str(tmp), metadata={"format": FORMAT, "materials": json.dumps(meta)})
        shards.append({"file": name, "materials": len(rendered)})
    index = {"format": FORMAT, "size": cfg.size, "native_ppi": cfg.native_ppi,
             "scanners_per_material": cfg.scanners_per_material, "materials": sum(s["materials"] for s in shards),
             "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}, "shards": shards}
    return atomic_write_text(out / INDEX_NAME, json.dumps(index, indent=2) + "\n", overwrite=True)


def read_index(root: str | os.PathLike) -> dict:
    """The ``index.json`` of a data folder; :class:`UserError` if there is none or it is not ours."""
    path = Path(root) / INDEX_NAME
    if not path.is_file():
        raise UserError(f"no flatbed data set at {root} (no {INDEX_NAME}); {GENERATE_HINT}")
    try:
        index = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise UserError(f"{path} is not valid JSON ({e}); generate the data again") from None
    if index.get("format") != FORMAT:
        raise UserError(f"{path} is not a {FORMAT} index; generate the data again")
    return index


# ---------------------------------------------------------------------------------------------
# streaming
# ---------------------------------------------------------------------------------------------
class ScanDataset(Dataset):
    """One item per (material, scanner): a dict of ``(C, H, W)`` float32 tensors (scans, maps) and
    ``index`` (the item's index, which seeds its augmentation and its CutMix boxes).

    Args:
        root: a folder written by :func:`generate_dataset`.
        augment: the augmentation, or None for the full, unaugmented material.
        seed: the run seed.
        lamp_above: turn the items whose scanner's lamp lies below the scan line by 180° (with their maps),
            so that every scan is lit from above (:attr:`~.config.TrainConfig.lamp_above`).
    """

    def __init__(self, root: str | os.PathLike, augment: AugmentConfig | None, seed: int = 0,
                 lamp_above: bool = False) -> None:
        self.root = Path(root)
        self.lamp_above = lamp_above
        self.index = read_index(root)
        self.augment = augment
        self.seed = seed
        self.epoch = 0
        self.k = int(self.index["scanners_per_material"])
        self.native_ppi = float(self.index["native_ppi"])
        self.locations = [(s["file"], j) for s in self.index["shards"] for j in range(s["materials"])]
        if augment is not None and augment.crop > self.index["size"]:
            raise UserError(f"crop {augment.crop} is larger than the data's {self.index['size']} px materials; "
                            "lower the crop or generate larger materials")
        self._handles: dict[str, object] = {}
        self._materials: dict[str, list[dict]] = {}

    def __getstate__(self) -> dict:
        # File handles do not cross into DataLoader worker processes; each worker opens its own.
        return {**self.__dict__, "_handles": {}, "_materials": {}}

    def set_epoch(self, epoch: int) -> None:
        """Set before iterating a new epoch so each epoch draws new augmentations."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.locations) * self.k

    def _file(self, name: str):
        if name not in self._handles:
            self._handles[name] = safe_open(str(self.root / name), framework="pt")
        return self._handles[name]

    def raw(self, i: int) -> dict[str, torch.Tensor]:
        """Item ``i`` unaugmented, float32."""
        if not 0 <= i < len(self):
            raise IndexError(f"item {i} out of range for {len(self)} items")
        name, j = self.locations[i // self.k]
        k = i % self.k
        f = self._file(name)
        sample = {}
        for key in ("scan", "backlit_scan"):
            sample[key] = f.get_slice(key)[j:j + 1, k:k + 1][0, 0].float()
        for key in ("diffuse_scan", "normal", "specular", "roughness", "opacity", "transmittance"):
            sample[key] = f.get_slice(key)[j:j + 1][0].float()
        sample["normal"] = normalize(sample["normal"], dim=0)
        if self.lamp_above and lamp_side(self._material(i)["scanners"][k]["azimuth_deg"]) == "below":
            sample = half_turn(sample)
        return sample

    def _material(self, i: int) -> dict:
        """The shard metadata of item ``i``'s material (its source and scanners)."""
        name, j = self.locations[i // self.k]
        if name not in self._materials:
            self._materials[name] = json.loads(self._file(name).metadata()["materials"])
        return self._materials[name][j]

    def brdf_known(self, i: int) -> bool:
        """Whether item ``i``'s specular and roughness are the material's own: a texture set has neither
        (:func:`texture_set_layer` gives it random constants its scan cannot tell)."""
        return self._material(i).get("source") != "texture-set"

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        sample = self.raw(i)
        if self.augment is not None:
            sample = augment_sample(sample, self.augment, sample_generator(self.seed, self.epoch, i), self.native_ppi)
        sample["index"] = torch.tensor(i)
        sample["brdf_known"] = torch.tensor(float(self.brdf_known(i)))
        return sample


class _SkipSampler(Sampler):
    """A sampler that drops the first ``skip`` indices of its base (to resume mid-epoch)."""

    def __init__(self, base: DistributedSampler) -> None:
        self.base = base
        self.skip = 0

    def __iter__(self) -> Iterator[int]:
        it = iter(self.base)
        for _ in range(self.skip):
            next(it, None)
        yield from it

    def __len__(self) -> int:
        return len(self.base) - self.skip

    def set_epoch(self, epoch: int, skip: int = 0) -> None:
        self.base.set_epoch(epoch)
        self.skip = skip


def make_loader(dataset: ScanDataset, batch_per_rank: int, rank: int, world_size: int, seed: int,
                workers: int = 0) -> tuple[DataLoader, _SkipSampler]:
    """A loader over this rank's shard of ``dataset`` (shuffled per epoch with ``seed``, incomplete batches dropped).

    Every rank permutes the items the same way and takes every ``world_size``-th, so the union of the
    ranks' k-th batches is the k-th batch of one process with ``world_size`` x the batch.
    Call ``sampler.set_epoch(epoch, skip)`` (and ``dataset.set_epoch``) before each epoch.
    """
    per_rank = len(dataset) // world_size
    if per_rank < batch_per_rank:
        raise UserError(f"the data set has {len(dataset)} items, too few for a batch of {batch_per_rank} on each "
                        f"of {world_size} rank(s); generate more materials or lower the batch")
    base = DistributedSampler(dataset, num_replicas=world_size, rank=rank, shuffle=True, seed=seed, drop_last=True)
    sampler = _SkipSampler(base)
    loader = DataLoader(dataset, batch_size=batch_per_rank, sampler=sampler, num_workers=workers, drop_last=True,
                        persistent_workers=False, pin_memory=torch.cuda.is_available())
    return loader, sampler
