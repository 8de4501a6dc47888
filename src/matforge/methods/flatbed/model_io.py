"""Model files of the flatbed method (flatbed 2025): a stage's weights and the packaged model.

- A training stage writes ``weights.safetensors`` (:func:`save_weights`): its inference networks as
  ``<name>.<param>`` tensors, with the stage and its :class:`~.config.TrainConfig` in the metadata.
  :func:`load_delighting` rebuilds M_D from one (the estimator stage trains on its outputs);
  :func:`write_delighting_stage` takes one out of a packaged model.
- :func:`package_model` joins the two stages' weights into ``model.safetensors``, which
  :func:`load_model` reads into a :class:`FlatbedModel` (the delighting model, the estimator, the
  reference scanner's γ). matforge ships three: :data:`SHIPPED_MODEL` for a scan alone,
  :data:`SHIPPED_LAMP_MODEL` for a scan whose lamp's side is told, and :data:`SHIPPED_BACKLIT_MODEL` for a scan
  with its back-lit scan.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from matforge.errors import UserError
from matforge.io.weights import read_weights, state_tensors, sub_state, write_weights
from matforge.methods.flatbed.config import WEIGHTS_NAME, TrainConfig
from matforge.methods.flatbed.estimator import SVBSDFEstimator
from matforge.methods.flatbed.generators import ImageGenerator
from matforge.methods.flatbed.scanners import DIFFUSE_REFERENCE

WEIGHTS_FORMAT = "matforge.flatbed.weights/1"

MODEL_NAME = "model.safetensors"
MODEL_FORMAT = "matforge.flatbed.model/1"
#: The model shipped with matforge (package data), trained by an earlier `ship` preset (see `config.PRESETS`).
SHIPPED_MODEL = Path(__file__).parent / "weights" / "ship.safetensors"
#: The model shipped for scans given with a back-lit scan (``matforge scan --backlit``): the shipped model's
#: M_D with an estimator of the current `ship` preset trained on it (``train-scan --delighting-from shipped
#: --texture-set redeclipse``, 2000 steps resumed to 4000), which takes the back-lit scan. From a scan alone
#: it is better on albedo and normals but worse on real sets' roughness, so a scan alone keeps
#: :data:`SHIPPED_MODEL` (``benchmarks/results/notes/flatbed.md``).
SHIPPED_BACKLIT_MODEL = Path(__file__).parent / "weights" / "ship_backlit.safetensors"
#: The model shipped for a scan whose lamp's side is told (``matforge scan --lamp above|below``): the shipped
#: model's M_D with an estimator of the current `ship` preset trained on scans all lit from above
#: (``train-scan --delighting-from shipped --texture-set redeclipse --backlit-p 0 --lamp-above --steps
#: 4000``).
SHIPPED_LAMP_MODEL = Path(__file__).parent / "weights" / "ship_lamp.safetensors"
TRAIN_HINT = ("train one with `matforge train-scan --out runs/flatbed` (--preset small trains on a CPU in a few "
              "minutes), then pass --model runs/flatbed/model.safetensors")



# ---------------------------------------------------------------------------------------------
# model files
# ---------------------------------------------------------------------------------------------
def package_model(run_dir: str | os.PathLike) -> Path | None:
    """Combine ``run_dir/{delighting,estimator}/weights.safetensors`` into ``run_dir/model.safetensors``.

    Returns its path, or None while a stage has no weights yet.
    """

    run = Path(run_dir)
    parts = {s: run / s / WEIGHTS_NAME for s in ("delighting", "estimator")}
    if not all(p.is_file() for p in parts.values()):
        return None
    tensors, meta = {}, {"format": MODEL_FORMAT, "reference_gamma": str(DIFFUSE_REFERENCE.gamma)}
    for stage, path in parts.items():
        stage_tensors, stage_meta = read_weights(path, what=f"{stage} stage's weights", fmt=WEIGHTS_FORMAT,
                                                 hint=f"train the {stage} stage again")
        tensors.update(stage_tensors)
        meta[f"{stage}_config"] = stage_meta["config"]
    return write_weights(run / MODEL_NAME, tensors, meta)


@dataclass
class FlatbedModel:
    """The trained networks (eval mode), the reference scanner's γ and the file they came from."""

    delighting: ImageGenerator
    estimator: SVBSDFEstimator
    gamma: float
    configs: dict[str, TrainConfig]
    path: Path

    @property
    def takes_backlit(self) -> bool:
        """Whether the estimator was trained to take a back-lit scan beside the front one."""
        return self.configs["estimator"].backlit_p > 0

    @property
    def lamp_above(self) -> bool:
        """Whether the estimator was trained on scans all lit from above (it must be told the lamp's side)."""
        return self.configs["estimator"].lamp_above

    @property
    def multiple(self) -> int:
        """Tile sides are multiples of this (both networks pad their inputs to a multiple of it)."""
        return math.lcm(*(c.network.multiple for c in self.configs.values()))


def resolve_model_path(path: str | os.PathLike | None, *, backlit: bool = False, lamp: bool = False) -> Path:
    """``path`` (a model file or the run folder holding one), or, when None, the shipped model for a scan
    alone, (``lamp``) for a scan whose lamp's side is told, or (``backlit``, which comes first) for a scan with
    its back-lit scan."""
    if path is None:
        shipped = SHIPPED_BACKLIT_MODEL if backlit else SHIPPED_LAMP_MODEL if lamp else SHIPPED_MODEL
        if not shipped.is_file():
            raise UserError(f"no flatbed model given and this installation has no shipped model"
                            f"{' for back-lit scans' if backlit else ''}; {TRAIN_HINT}")
        return shipped
    path = Path(path)
    return path / MODEL_NAME if path.is_dir() else path


def load_model(path: str | os.PathLike | None = None, device: torch.device | str = "cpu", *,
               backlit: bool = False, lamp: bool = False) -> FlatbedModel:
    """Load a ``model.safetensors`` (when ``path`` is None: the shipped model, the one for back-lit scans
    with ``backlit``, the one for a told lamp with ``lamp``); :class:`UserError` (saying how to train one) if
    absent or invalid. Tensors stored in half precision are loaded as float32."""
    path = resolve_model_path(path, backlit=backlit, lamp=lamp)
    tensors, meta = read_weights(path, what="trained flatbed model", fmt=MODEL_FORMAT, hint=TRAIN_HINT, as_float=True)
    configs = {s: TrainConfig.from_dict(json.loads(meta[f"{s}_config"])) for s in ("delighting", "estimator")}
    delighting = ImageGenerator(configs["delighting"].network)
    estimator = SVBSDFEstimator(configs["estimator"].network, configs["estimator"].estimator_channels)
    delighting.load_state_dict(sub_state(tensors, "delighting"))
    estimator.load_state_dict(sub_state(tensors, "estimator"))
    return FlatbedModel(delighting.to(device).eval(), estimator.to(device).eval(), float(meta["reference_gamma"]),
                        configs, path)


def save_weights(path: Path, modules: dict[str, nn.Module], cfg: TrainConfig) -> None:
    """The inference networks as safetensors (``<name>.<param>``) with the config in the metadata."""
    write_weights(path, state_tensors(modules), {"format": WEIGHTS_FORMAT, "stage": cfg.stage,
                                                 "config": json.dumps(cfg.to_dict())})


def load_delighting(path: str | os.PathLike, device: torch.device | str = "cpu") -> ImageGenerator:
    """M_D from a delighting stage's ``weights.safetensors`` (or the folder holding one), eval mode, frozen."""
    path = Path(path)
    path = path / WEIGHTS_NAME if path.is_dir() else path
    tensors, meta = read_weights(path, what="delighting weights", fmt=WEIGHTS_FORMAT, as_float=True,
                                 hint="train the delighting stage first (`matforge train-scan --stage "
                                      "delighting`) or give its folder")
    if meta.get("stage") != "delighting":
        raise UserError(f"{path} holds no delighting weights ({meta.get('stage', 'no stage')}); give the "
                        "delighting stage's weights")
    net = ImageGenerator(TrainConfig.from_dict(json.loads(meta["config"])).network)
    net.load_state_dict(sub_state(tensors, "delighting"))
    net.requires_grad_(False)
    return net.to(device).eval()


def write_delighting_stage(model_path: str | os.PathLike | None, run_dir: str | os.PathLike) -> Path:
    """Write the delighting stage of a packaged model (the shipped one when ``model_path`` is None) as
    ``run_dir/delighting/weights.safetensors``, so that an estimator can be trained on the outputs of an
    M_D that is already trained (``matforge train-scan --stage estimator --delighting-from``)."""
    path = resolve_model_path(model_path)
    tensors, meta = read_weights(path, what="trained flatbed model", fmt=MODEL_FORMAT, hint=TRAIN_HINT)
    stage = {k: v for k, v in tensors.items() if k.split(".", 1)[0] in ("delighting", "relighting")}
    config = TrainConfig.from_dict(json.loads(meta["delighting_config"]))
    target = Path(run_dir) / "delighting"
    target.mkdir(parents=True, exist_ok=True)
    return write_weights(target / WEIGHTS_NAME, stage, {"format": WEIGHTS_FORMAT, "stage": "delighting",
                                                       "config": json.dumps(config.to_dict()),
                                                       "from_model_sha256": file_sha256(path)})


def file_sha256(path: Path) -> str:
    """SHA-256 of a file, read in 1 MiB blocks (recorded with results made by a model file)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
