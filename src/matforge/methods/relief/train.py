"""Training the relief prior: a resumable run on simulated flash photos of procedural materials.

A run folder holds ``state.pt`` (network, optimiser, step, history: everything to go on from a
checkpoint, written atomically every ``checkpoint_every`` steps and at the end), ``history.json``,
``curves.png`` and, when the run ends, ``relief.safetensors`` (:mod:`~.model_io`). The data are
rendered again from the config on every start (a few seconds), and each step's crops are drawn from
(seed, step) alone, so a resumed run continues bit for bit.

Loss: mean of 1 − cos(angle) between the normal of the predicted height and the true normal, plus the
L1 of their slopes (x, y components); the last row and column, where forward differences have no
neighbour, are left out. Validation: the mean angle on held-out materials (other seeds), beside the
flat normal's.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

import torch

from matforge.errors import UserError
from matforge.io.atomic import atomic_path
from matforge.io.figures import write_curves
from matforge.io.jsonfile import write_json
from matforge.methods.relief.config import ReliefConfig
from matforge.methods.relief.data import build_dataset, sample_batch
from matforge.methods.relief.model_io import save_model
from matforge.methods.relief.networks import ReliefNet, predicted_normal

STATE_NAME = "state.pt"
MODEL_NAME = "relief.safetensors"
#: Held-out materials: seeds far from training's and the evaluation suites'.
VALIDATION_SEED = 3_000_000
VALIDATION_MATERIALS = 24


def normal_loss(height: torch.Tensor, normal: torch.Tensor) -> torch.Tensor:
    """1 − cos + L1 of the slopes between ``predicted_normal(height)`` and ``normal``, inner pixels only."""
    n = predicted_normal(height)[..., :-1, :-1]
    t = normal[..., :-1, :-1]
    return (1.0 - (n * t).sum(1)).mean() + (n[:, :2] - t[:, :2]).abs().mean()


def angular_error_deg(height: torch.Tensor, normal: torch.Tensor) -> float:
    n = predicted_normal(height)[..., :-1, :-1]
    cos = (n * normal[..., :-1, :-1]).sum(1).clamp(-1.0, 1.0)
    return float(torch.rad2deg(torch.acos(cos)).mean())


def validation_set(cfg: ReliefConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """The held-out procedural materials as the families make them (no generic or flat ones), whatever the run's mix."""
    return build_dataset(dataclasses.replace(cfg, seed=VALIDATION_SEED, materials=VALIDATION_MATERIALS,
                                             generic_share=0.0, flat_share=0.0))


@torch.no_grad()
def validate(net: ReliefNet, features: torch.Tensor, normals: torch.Tensor) -> dict[str, float]:
    net.eval()
    try:
        errs = [angular_error_deg(net(features[i:i + 4]), normals[i:i + 4]) for i in range(0, features.shape[0], 4)]
    finally:
        net.train()
    flat = torch.rad2deg(torch.acos(normals[:, 2, :-1, :-1].clamp(-1.0, 1.0))).mean()
    return {"val_angle_deg": sum(errs) / len(errs), "val_flat_angle_deg": float(flat)}


def train(cfg: ReliefConfig, out_dir: str | os.PathLike, *, resume: bool = False, progress=None,
          log=print, textures: str | os.PathLike | Sequence[str | os.PathLike] | None = None) -> Path:
    """Train (or, ``resume``, go on with) the relief prior in ``out_dir``; returns the model file.

    ``textures``: a folder of texture sets (colour image + normal map pairs,
    :func:`~matforge.materials.texture_sets.texture_set_pairs`), or several, added to the procedural materials;
    a resumed run must be given the same folders.
    """
    given = [] if textures is None else [textures] if isinstance(textures, (str, os.PathLike)) else list(textures)
    folders = [str(Path(t).resolve()) for t in given]
    # one folder is recorded as a string, as runs before several folders were possible recorded it
    source = (folders[0] if len(folders) == 1 else folders) if folders else None
    out = Path(out_dir)
    state_path = out / STATE_NAME
    if state_path.exists() and not resume:
        raise UserError(f"{out} already holds a training run; resume it (--resume) or choose another folder")
    if resume and not state_path.exists():
        raise UserError(f"{out} holds no training run to resume; start one without --resume")
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    net = ReliefNet(cfg.widths)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=cfg.steps, pct_start=0.05)
    step, history, validation = 0, [], []
    if resume:
        state = torch.load(state_path, weights_only=False)
        if state["config"] != cfg.to_dict() or state.get("textures") != source:
            raise UserError(f"{out} was trained with other options or texture sets; resume with the same ones")
        net.load_state_dict(state["net"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        step, history, validation = state["step"], state["history"], state["validation"]
        log(f"resuming at step {step}/{cfg.steps}")
    features, normals = build_dataset(cfg, textures=source)
    if source is not None:
        log(f"{features.shape[0] - cfg.materials} texture-set photos from {source}")
    val = validation_set(cfg)

    def checkpoint() -> None:
        state = {"config": cfg.to_dict(), "net": net.state_dict(), "opt": opt.state_dict(),
                 "sched": sched.state_dict(), "step": step, "history": history, "validation": validation,
                 "textures": source}
        with atomic_path(state_path, overwrite=True) as tmp:
            torch.save(state, tmp)
        write_json(out / "history.json", {"config": cfg.to_dict(), "textures": source, "history": history,
                                          "validation": validation}, overwrite=True)
        if validation:
            write_curves(out / "curves.png", validation, keys=["val_angle_deg", "val_flat_angle_deg"])

    net.train()
    while step < cfg.steps:
        x, n = sample_batch(features, normals, cfg, step)
        loss = normal_loss(net(x), n)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        step += 1
        if step % 10 == 0:
            history.append({"step": step, "loss": float(loss.detach())})
        if step % cfg.checkpoint_every == 0 or step == cfg.steps:
            validation.append({"step": step, **validate(net, *val)})
            log(f"step {step}/{cfg.steps} loss {float(loss.detach()):.4f} val angle {validation[-1]['val_angle_deg']:.2f}° "
                f"(flat {validation[-1]['val_flat_angle_deg']:.2f}°)")
            checkpoint()
        if progress is not None:
            progress(step, cfg.steps)
    return save_model(net, cfg, out / MODEL_NAME, extra={"steps": step, "validation": validation[-1],
                                                         "textures": source})
