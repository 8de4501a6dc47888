"""Training the flatbed models: the delighting CycleGAN and the SVBSDF estimator (supplementary Sec. 2).

Each stage is a small class with its models, AdamW optimisers (betas (0.9, 0.99), weight decay 3e-6,
lr 8e-4 for generators and 4e-3 for discriminators), cosine schedules, gradient scalers (float16
autocast on CUDA), and a ``step(batch, step)`` that takes one discriminator and one generator step:

- :class:`EstimatorStage`: estimator G (input: directional scan + M_D's output, and the back-lit scan for a
  sample in ``backlit_p`` of them when the preset says so) and the U-Net
  discriminator D on (scan, maps). D step on [real; fake; CutMix(real, fake)] in one forward, then the
  G step with D frozen: λ-weighted map losses + λ_adv U-Net GAN loss (:mod:`~.losses`).
- :class:`DelightingStage`: M_D, M_R and two PatchGANs; LSGAN, cycle, identity, style and paired terms.

:func:`train` runs one stage, alone or as one rank of a data-parallel group (:mod:`~.ddp`): every rank
builds the same initial weights from the seed (DDP also broadcasts rank 0's), takes its shard of each
global batch, and DDP averages the gradients, so N ranks with batch B/N compute what one process with
batch B computes (with dropout off; the dropout masks differ per rank). Randomness is explicit: the
augmentations and CutMix boxes are seeded per sample, the CutMix coin per step, and the global RNG
(dropout) is reseeded at every step from (seed, step, rank), so a resumed run continues exactly.

Rank 0 writes, in the stage's folder, ``state.pt`` (everything to resume: weights, optimisers,
schedulers, scalers, step, history, config), ``weights.safetensors`` (the inference networks and
their config) and ``history.json`` (the logged losses and validation errors), all atomically;
:func:`train_command` runs both stages and packages ``model.safetensors`` for
:func:`matforge.pipeline.scan_command`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
import torch.nn as nn

from matforge.errors import UserError
from matforge.io.atomic import atomic_path
from matforge.io.figures import image_grid, write_curves, write_png
from matforge.io.jsonfile import write_json
from matforge.methods.flatbed import ddp
from matforge.methods.flatbed.augment import cutmix_coin, cutmix_masks, sample_generator
from matforge.methods.flatbed.config import STAGES, WEIGHTS_NAME, TrainConfig, preset
from matforge.methods.flatbed.data import ScanDataset, generate_dataset, make_loader, read_index
from matforge.methods.flatbed.discriminator import (build_discriminator, cutmix_loss, cutmix_probability, d_loss,
                                                    g_loss, mix)
from matforge.methods.flatbed.estimator import (DISCRIMINATOR_CHANNELS, build_estimator, discriminator_input,
                                                estimator_input)
from matforge.methods.flatbed.generators import build_cycle_gan, cycle_discriminator_loss, cycle_generator_loss
from matforge.methods.flatbed.losses import PREDICTED_MAPS, estimator_loss, load_style_network
from matforge.methods.flatbed.model_io import (MODEL_NAME, file_sha256, load_delighting, package_model, save_weights,
                                               write_delighting_stage)
from matforge.methods.flatbed.validation import validation_batch
from matforge.progress import progress_bar

STATE_NAME = "state.pt"
STATE_FORMAT = "matforge.flatbed.state/1"
#: Options that may change when a run is resumed (length and logging); all others must match.
RESUMABLE_CHANGES = ("steps", "log_every", "checkpoint_every", "workers", "validate_every")
#: Figures a run writes beside its checkpoints.
CURVES_FIGURE, VALIDATION_FIGURE = "curves.png", "validation.png"
#: The run's losses and validation errors as JSON, rewritten with every checkpoint.
HISTORY_NAME = "history.json"


def cosine_schedule(optimizer: torch.optim.Optimizer, steps: int, min_ratio: float) -> torch.optim.lr_scheduler.LambdaLR:
    """lr(t) = lr · (r + (1 − r) · ½ (1 + cos(π t / steps))), r = ``min_ratio``."""
    return torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda t: min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * min(t, steps) / steps)))


class _Stage:
    """Shared machinery: optimisers, schedules, scalers, the backward-step and the state."""

    cfg: TrainConfig
    ctx: ddp.DistContext
    g: nn.Module
    d: nn.Module

    def _setup_optim(self) -> None:
        cfg = self.cfg
        self.amp = cfg.amp and self.ctx.device.type == "cuda"
        self.opt = {"g": torch.optim.AdamW(self.g.parameters(), cfg.lr_g, cfg.betas, weight_decay=cfg.weight_decay),
                    "d": torch.optim.AdamW(self.d.parameters(), cfg.lr_d, cfg.betas, weight_decay=cfg.weight_decay)}
        self.sched = {k: cosine_schedule(o, cfg.steps, cfg.min_lr_ratio) for k, o in self.opt.items()}
        self.scaler = {k: torch.amp.GradScaler("cuda", enabled=self.amp) for k in self.opt}
        self.lpips = load_style_network(cfg.losses.style)
        if self.lpips is not None:
            self.lpips = self.lpips.to(self.ctx.device)

    def autocast(self):
        return torch.autocast(self.ctx.device.type, dtype=torch.float16, enabled=self.amp)

    def _update(self, name: str, loss: torch.Tensor) -> None:
        opt, scaler = self.opt[name], self.scaler[name]
        opt.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.step(opt)
        scaler.update()

    def _with_frozen_discriminator(self, fn):
        """Run ``fn(D)`` with the discriminator's parameters frozen and outside DDP (no gradient sync for D)."""
        d = ddp.unwrap(self.d)
        d.requires_grad_(False)
        try:
            with self.autocast():
                return fn(d)
        finally:
            d.requires_grad_(True)

    def end_step(self) -> None:
        for s in self.sched.values():
            s.step()

    def modules(self) -> dict[str, nn.Module]:
        return {"g": ddp.unwrap(self.g), "d": ddp.unwrap(self.d)}

    def state_dict(self) -> dict:
        return {"models": {k: m.state_dict() for k, m in self.modules().items()},
                "opt": {k: o.state_dict() for k, o in self.opt.items()},
                "sched": {k: s.state_dict() for k, s in self.sched.items()},
                "scaler": {k: s.state_dict() for k, s in self.scaler.items()}}

    def load_state_dict(self, state: dict) -> None:
        for k, m in self.modules().items():
            m.load_state_dict(state["models"][k])
        for group in ("opt", "sched", "scaler"):
            for k, obj in getattr(self, group).items():
                obj.load_state_dict(state[group][k])


class EstimatorStage(_Stage):
    """The SVBSDF estimator and its U-Net discriminator (module docstring).

    With ``cfg.albedo_input == "delit"`` the estimator's albedo image is the frozen delighting model's
    output on the scan (``delighting``), as at inference; with ``"simulated"``, the simulated diffuse scan.
    """

    def __init__(self, cfg: TrainConfig, ctx: ddp.DistContext, delighting: nn.Module | None = None) -> None:
        self.cfg, self.ctx = cfg, ctx
        if cfg.albedo_input == "delit" and delighting is None:
            raise UserError("the estimator trains on the delighting model's outputs: train the delighting stage "
                            "first (stage all does both) or give its weights")
        self.delighting = delighting if cfg.albedo_input == "delit" else None
        torch.manual_seed(cfg.seed)
        self.g = ddp.wrap(build_estimator(cfg.network, cfg.estimator_channels), ctx)
        self.d = ddp.wrap(build_discriminator(DISCRIMINATOR_CHANNELS, cfg.discriminator), ctx)
        self._setup_optim()

    def inference_modules(self) -> dict[str, nn.Module]:
        return {"estimator": ddp.unwrap(self.g)}

    @property
    def takes_backlit(self) -> bool:
        return self.cfg.backlit_p > 0

    def backlit_given(self, index: torch.Tensor, step: int) -> torch.Tensor:
        """Which samples of the batch get their back-lit scan at ``step``: a coin of probability
        ``cfg.backlit_p`` per sample, seeded by (seed, step, data-set index) so that any rank, and a
        resumed run, draws the same."""
        coins = [torch.rand(1, generator=sample_generator(self.cfg.seed + 7, step, int(i))).item() for i in index]
        return torch.tensor(coins) < self.cfg.backlit_p

    def albedo_image(self, scan: torch.Tensor, diffuse_scan: torch.Tensor) -> torch.Tensor:
        """The estimator's albedo input: M_D(scan) (no gradient) or the simulated diffuse scan."""
        if self.delighting is None:
            return diffuse_scan
        with torch.no_grad(), self.autocast():
            return self.delighting(scan).float().clamp(0.0, 1.0)

    @torch.no_grad()
    def validate(self, batch: dict[str, torch.Tensor]) -> tuple[dict[str, float], list[list[torch.Tensor]]]:
        """Errors on the validation batch (mean angle, map MAEs) and figure rows: scan, albedo input, then each
        predicted map beside the true one."""
        g = ddp.unwrap(self.g)
        g.eval()
        try:
            albedo = self.albedo_image(batch["scan"], batch["diffuse_scan"])
            with self.autocast():
                inp = estimator_input(batch["scan"], albedo, takes_backlit=self.takes_backlit)
                pred = {k: v.float() for k, v in g(inp).items()}
                if self.takes_backlit:
                    inp = estimator_input(batch["scan"], albedo, batch["backlit_scan"], takes_backlit=True)
                    pred_backlit = {k: v.float() for k, v in g(inp).items()}
        finally:
            g.train()
        cos = (pred["normal"] * batch["normal"]).sum(1).clamp(-1.0, 1.0)
        errors = {"val_angular_deg": float(torch.rad2deg(torch.acos(cos)).mean())}
        for k in ("roughness", "opacity", "transmittance"):
            errors[f"val_{k}_mae"] = float((pred[k] - batch[k]).abs().mean())
        if self.takes_backlit:
            for k in ("opacity", "transmittance"):
                errors[f"val_{k}_mae_backlit"] = float((pred_backlit[k] - batch[k]).abs().mean())
        rows = []
        for i in range(batch["scan"].shape[0]):
            row = [batch["scan"][i], albedo[i]]
            row += [0.5 * pred["normal"][i] + 0.5, 0.5 * batch["normal"][i] + 0.5]
            for k in ("roughness", "opacity"):
                row += [pred[k][i], batch[k][i]]
            rows.append(row)
        return errors, rows

    def step(self, batch: dict[str, torch.Tensor], step: int) -> dict[str, torch.Tensor]:
        cfg, w = self.cfg, self.cfg.losses
        scan = batch["scan"]
        target = {k: batch[k] for k in PREDICTED_MAPS}
        if "brdf_known" in batch:
            target["brdf_known"] = batch["brdf_known"]
        albedo = self.albedo_image(scan, batch["diffuse_scan"])
        if self.takes_backlit:
            given = self.backlit_given(batch["index"], step).to(scan.device)
            inp = estimator_input(scan, albedo, batch["backlit_scan"], takes_backlit=True, given=given)
        else:
            inp = estimator_input(scan, albedo)
        with self.autocast():
            pred = self.g(inp)
        pred = {k: v.float() for k, v in pred.items()}
        real, fake = discriminator_input(scan, target), discriminator_input(scan, pred)

        b = scan.shape[0]
        probability = cutmix_probability(step, cfg.augment.cutmix_p, cfg.augment.cutmix_warmup)
        use_mix = cutmix_coin(cfg.seed, step, probability)
        d_in = [real, fake.detach()]
        if use_mix:
            mask = cutmix_masks(batch["index"], scan.shape[-2], scan.shape[-1], cfg.seed, step).to(scan)
            d_in.append(mix(real, fake.detach(), mask))
        with self.autocast():
            enc, dec = self.d(torch.cat(d_in))
        loss_d = d_loss(enc[:b], dec[:b], enc[b:2 * b], dec[b:2 * b])
        logs = {"loss_d": loss_d.detach()}
        if use_mix:
            adv_mix, cons = cutmix_loss(enc[2 * b:], dec[2 * b:], dec[:b], dec[b:2 * b], mask)
            loss_d = loss_d + adv_mix + w.consistency * cons
            logs["consistency"] = cons.detach()
        self._update("d", loss_d)

        adv = self._with_frozen_discriminator(lambda d: g_loss(*d(fake)))
        loss_g, parts = estimator_loss(pred, target, w, adv, self.lpips)
        self._update("g", loss_g)
        self.end_step()
        return {"loss_g": loss_g.detach(), **{k: v.detach() for k, v in parts.items()}, **logs}


class DelightingStage(_Stage):
    """M_D and M_R as a CycleGAN between directional and diffuse scans (:mod:`~.generators`)."""

    def __init__(self, cfg: TrainConfig, ctx: ddp.DistContext, delighting: nn.Module | None = None) -> None:
        self.cfg, self.ctx = cfg, ctx
        torch.manual_seed(cfg.seed)
        gens, discs = build_cycle_gan(cfg.network, cfg.discriminator)
        self.g, self.d = ddp.wrap(gens, ctx), ddp.wrap(discs, ctx)
        self._setup_optim()

    def inference_modules(self) -> dict[str, nn.Module]:
        gens = ddp.unwrap(self.g)
        return {"delighting": gens.delight, "relighting": gens.relight}

    @torch.no_grad()
    def validate(self, batch: dict[str, torch.Tensor]) -> tuple[dict[str, float], list[list[torch.Tensor]]]:
        """Errors on the validation batch (delit and relit against their targets, and the raw scan's as the
        do-nothing reference) and figure rows: scan, M_D(scan), target, M_R(target)."""
        gens = ddp.unwrap(self.g)
        gens.eval()
        try:
            with self.autocast():
                delit = gens.delight(batch["scan"]).float().clamp(0.0, 1.0)
                relit = gens.relight(batch["diffuse_scan"]).float().clamp(0.0, 1.0)
        finally:
            gens.train()
        errors = {"val_delit_mae": float((delit - batch["diffuse_scan"]).abs().mean()),
                  "val_raw_scan_mae": float((batch["scan"] - batch["diffuse_scan"]).abs().mean()),
                  "val_relit_mae": float((relit - batch["scan"]).abs().mean())}
        rows = [[batch["scan"][i], delit[i], batch["diffuse_scan"][i], relit[i]] for i in range(delit.shape[0])]
        return errors, rows

    def step(self, batch: dict[str, torch.Tensor], step: int) -> dict[str, torch.Tensor]:
        w = self.cfg.losses
        x, y = batch["scan"], batch["diffuse_scan"]
        b = x.shape[0]
        with self.autocast():
            out = self.g(x, y, identity=w.identity > 0)
            logits_dir, logits_diff = self.d(torch.cat([x, out["fake_directional"].detach()]),
                                             torch.cat([y, out["fake_diffuse"].detach()]))
        loss_d = cycle_discriminator_loss((logits_dir[:b], logits_diff[:b]), (logits_dir[b:], logits_diff[b:]))
        self._update("d", loss_d)

        logits_fake = self._with_frozen_discriminator(lambda d: d(out["fake_directional"], out["fake_diffuse"]))
        out = {k: v.float() for k, v in out.items()}
        loss_g, parts = cycle_generator_loss(x, y, out, logits_fake, w, self.lpips)
        self._update("g", loss_g)
        self.end_step()
        return {"loss_g": loss_g.detach(), "loss_d": loss_d.detach(), **{k: v.detach() for k, v in parts.items()}}


STAGE_CLASSES = {"estimator": EstimatorStage, "delighting": DelightingStage}


@dataclass
class TrainResult:
    """What :func:`train` returns on every rank: the (unwrapped) trained models, the step reached and,
    on rank 0, the loss history and the validation errors."""

    models: dict[str, nn.Module]
    step: int
    history: list[dict] = field(default_factory=list)
    validation: list[dict] = field(default_factory=list)


def _step_seed(seed: int, step: int, rank: int) -> int:
    return ((seed * 1_000_003 + step) * 1_024 + rank) % 2**63


def _check_resume(saved: dict, cfg: TrainConfig) -> None:
    now = cfg.to_dict()
    differ = sorted(k for k in now if k not in RESUMABLE_CHANGES and json.dumps(now[k]) != json.dumps(saved.get(k)))
    if differ:
        raise UserError(f"cannot resume: the run was made with other {', '.join(differ)}; use the same options "
                        "or start a new run in another folder")


def _save(out: Path, stage, cfg: TrainConfig, step: int, history: list[dict], validation: list[dict],
          delighting_sha: str | None) -> None:
    state = {"format": STATE_FORMAT, "config": cfg.to_dict(), "step": step, "history": history,
             "validation": validation, "delighting_sha256": delighting_sha, "stage": stage.state_dict()}
    with atomic_path(out / STATE_NAME, overwrite=True) as tmp:
        torch.save(state, tmp)
    save_weights(out / WEIGHTS_NAME, stage.inference_modules(), cfg)
    # the losses and validation errors as data, for records and plots (the state holds them too, beside the weights)
    write_json(out / HISTORY_NAME, {"stage": cfg.stage, "step": step, "config": cfg.to_dict(), "history": history,
                                    "validation": validation, "delighting_sha256": delighting_sha})


def _validate(out: Path, stage, cfg: TrainConfig, step: int, batch: dict[str, torch.Tensor] | None,
              history: list[dict], validation: list[dict]) -> dict[str, float]:
    """Score the stage on the validation batch, append to ``validation`` and redraw both figures."""
    errors: dict[str, float] = {}
    if batch is not None:
        errors, rows = stage.validate(batch)
        validation.append({"step": step, **errors})
        write_png(out / VALIDATION_FIGURE, image_grid(rows))
    if history:
        keys = [k for k in history[-1] if k != "step"]
        write_curves(out / CURVES_FIGURE, history + validation, keys + [k for k in errors if k not in keys],
                     title=f"flatbed {cfg.stage}: losses and validation errors")
    return errors


def _log_line(cfg: TrainConfig, step: int, logs: dict[str, float], seconds: float) -> str:
    keys = [k for k in ("loss_g", "loss_d", "angular", "cycle", "paired", "adv") if k in logs]
    parts = " ".join(f"{k} {logs[k]:.4f}" for k in keys)
    return f"{cfg.stage} step {step}/{cfg.steps} {parts} ({seconds:.2f} s/step)"


def train(cfg: TrainConfig, data_dir: str | os.PathLike, out_dir: str | os.PathLike, *, resume: bool = False,
          ctx: ddp.DistContext | None = None, device: str = "auto", verbose: bool = False,
          delighting: str | os.PathLike | None = None) -> TrainResult:
    """Train one stage on the data in ``data_dir``, writing checkpoints to ``out_dir`` (module docstring).

    With ``ctx`` None the process joins the group its environment describes (torchrun,
    :func:`~.ddp.launch_local`) or runs alone, and leaves it at the end. ``delighting``: the delighting
    stage's weights (file or folder), needed by the estimator stage when ``cfg.albedo_input`` is ``"delit"``.
    ``verbose`` shows a progress bar with ETA and prints the losses every ``log_every`` steps. Rank 0
    writes ``curves.png`` and ``validation.png`` (:mod:`~.validation`) at every checkpoint, every
    ``validate_every`` steps and at the end.
    """
    own = ctx is None
    ctx = ddp.init_distributed(device) if own else ctx
    try:
        if cfg.batch % ctx.world_size:
            raise UserError(f"the global batch {cfg.batch} must be divisible by the {ctx.world_size} processes")
        per_rank = cfg.batch // ctx.world_size
        lamp_above = cfg.stage == "estimator" and cfg.lamp_above
        dataset = ScanDataset(data_dir, cfg.augment, cfg.seed, lamp_above=lamp_above)
        loader, sampler = make_loader(dataset, per_rank, ctx.rank, ctx.world_size, cfg.seed, cfg.workers)
        needs_delighting = cfg.stage == "estimator" and cfg.albedo_input == "delit"
        delight_net, delight_sha = None, None
        if needs_delighting:
            if delighting is None:
                raise UserError("the estimator trains on the delighting model's outputs: train the delighting "
                                "stage first (stage all does both) or give its weights")
            delight_net = load_delighting(delighting, ctx.device)
            delight_path = Path(delighting)
            delight_sha = file_sha256(delight_path / WEIGHTS_NAME if delight_path.is_dir() else delight_path)
        stage = STAGE_CLASSES[cfg.stage](cfg, ctx, delight_net)
        out = Path(out_dir)
        step, history, validation = 0, [], []
        if resume:
            if not (out / STATE_NAME).is_file():
                raise UserError(f"nothing to resume in {out} (no {STATE_NAME}); start without resume")
            state = torch.load(out / STATE_NAME, map_location=ctx.device, weights_only=True)
            if state.get("format") != STATE_FORMAT:
                raise UserError(f"{out / STATE_NAME} is not a flatbed training state; start a new run")
            _check_resume(state["config"], cfg)
            if state.get("delighting_sha256") != delight_sha:
                raise UserError("cannot resume: the estimator was trained on another delighting model's outputs; "
                                "resume with the same delighting weights or start a new run")
            stage.load_state_dict(state["stage"])
            step, history = int(state["step"]), list(state["history"])
            validation = list(state.get("validation", []))
        elif (out / STATE_NAME).exists():
            raise UserError(f"{out} already holds a training run; resume it or choose another folder")
        out.mkdir(parents=True, exist_ok=True)
        val_batch = None
        if ctx.is_main:
            size = dataset.index["size"] - dataset.index["size"] % cfg.network.multiple
            val_batch = {k: v.to(ctx.device) for k, v in validation_batch(size, lamp_above=lamp_above).items()}

        def checkpoint_figures() -> None:
            errors = _validate(out, stage, cfg, step, val_batch, history, validation)
            if verbose and errors:
                bar.console.print(f"{cfg.stage} step {step} validation: "
                                  + " ".join(f"{k} {v:.4f}" for k, v in errors.items()))

        per_epoch = len(sampler.base) // per_rank
        tick, last = time.perf_counter(), step
        with progress_bar(f"train {cfg.stage}", enabled=verbose and ctx.is_main, fields=("losses",)) as bar:
            task = bar.add_task("", total=cfg.steps, completed=step, losses="")
            while step < cfg.steps:
                epoch, done = divmod(step, per_epoch)
                dataset.set_epoch(epoch)
                sampler.set_epoch(epoch, done * per_rank)
                for batch in loader:
                    torch.manual_seed(_step_seed(cfg.seed, step, ctx.rank))
                    # Indices stay on the CPU: they only seed the CutMix boxes.
                    batch = {k: v if k == "index" else v.to(ctx.device, non_blocking=True) for k, v in batch.items()}
                    logs = stage.step(batch, step)
                    step += 1
                    bar.update(task, completed=step)
                    if step % cfg.log_every == 0 or step == cfg.steps:
                        logs = ddp.mean_over_ranks({k: float(v) for k, v in logs.items()}, ctx)
                        if ctx.is_main:
                            history.append({"step": step, **logs})
                            now = time.perf_counter()
                            line = _log_line(cfg, step, logs, (now - tick) / max(1, step - last))
                            bar.update(task, losses=line.split(" ", 3)[-1])
                            if verbose:
                                bar.console.print(line)
                            tick, last = now, step
                    at_checkpoint = cfg.checkpoint_every and step % cfg.checkpoint_every == 0 and step < cfg.steps
                    if ctx.is_main and (at_checkpoint or (cfg.validate_every and step % cfg.validate_every == 0)):
                        checkpoint_figures()
                    if at_checkpoint:
                        if ctx.is_main:
                            _save(out, stage, cfg, step, history, validation, delight_sha)
                        ddp.barrier(ctx)
                    if step >= cfg.steps:
                        break
            if ctx.is_main:
                if not validation or validation[-1]["step"] != step:
                    checkpoint_figures()
                _save(out, stage, cfg, step, history, validation, delight_sha)
        ddp.barrier(ctx)
        return TrainResult({k: m for k, m in stage.modules().items()}, step, history, validation)
    finally:
        if own:
            ddp.shutdown(ctx)


# ---------------------------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------------------------
def _stage_worker(cfg_dict: dict, data_dir: str, out_dir: str, resume: bool, device: str, delighting: str) -> None:
    """One rank of a :func:`~.ddp.launch_local` run (module level, so spawned processes can import it)."""
    train(TrainConfig.from_dict(cfg_dict), data_dir, out_dir, resume=resume, device=device, verbose=True,
          delighting=delighting)


def _generate(data_dir: Path, cfg: TrainConfig, matsynth: str | None, textures: str | None = None) -> None:
    def progress(done: int, total: int) -> None:
        if done == total or done % max(1, total // 10) == 0:
            print(f"data: {done}/{total} materials rendered", flush=True)

    print(f"data: rendering {cfg.data.materials} materials into {data_dir}"
          + (f", and the texture sets of {textures}" if textures else ""), flush=True)
    generate_dataset(data_dir, cfg.data, matsynth_root=matsynth, progress=progress, textures=textures)


def train_command(out_dir: str | os.PathLike, data_dir: str | os.PathLike | None = None, *, preset_name: str = "small",
                  stage: str = "all", steps: int | None = None, batch: int | None = None, materials: int | None = None,
                  matsynth: str | None = None, nproc: int = 1, resume: bool = False, device: str = "auto",
                  delighting_from: str | None = None, backlit_p: float | None = None,
                  textures: str | os.PathLike | None = None, lamp_above: bool | None = None,
                  seed: int | None = None) -> Path:
    """``matforge train-scan``: simulate a data set (once) and train the delighting and estimator models.

    Args:
        out_dir: run folder: ``delighting/`` and ``estimator/`` (checkpoints) and ``model.safetensors``.
        data_dir: the simulated data (default ``out_dir/data``); generated if it has no index yet.
        preset_name: ``small`` (CPU, about a minute per stage), ``ship`` (the shipped model) or ``paper``.
        stage: ``all``, ``delighting`` or ``estimator``.
        steps, batch: override the preset's steps and global batch.
        materials: override the number of procedural materials to generate.
        matsynth: a folder of MatSynth-layout materials to add to the data.
        nproc: data-parallel processes on this machine (under torchrun, leave 1: torchrun starts them).
        resume: continue the stages from their checkpoints.
        device: auto, cpu or cuda.
        delighting_from: ``"shipped"`` or a ``model.safetensors``: take its delighting stage (M_D, M_R)
            instead of training one, and train the estimator alone on M_D's outputs.
        backlit_p: override the preset's share of estimator samples given the back-lit scan (0: a model
            for scans alone; 1: a model for scans with a back-lit scan only).
        textures: a folder of real texture sets (colour image + normal map) to add to the data as opaque
            layers (:func:`~.data.texture_set_layer`).
        lamp_above: override the preset's :attr:`~.config.TrainConfig.lamp_above` (the estimator sees every
            scan lit from above).
        seed: override the preset's :attr:`~.config.TrainConfig.seed` (the weights, the data order and the
            augmentations; the data's own seed is the data set's): a second run of the same training.

    Returns the path of ``model.safetensors`` (written once both stages have weights).
    """
    stages = STAGES if stage == "all" else (stage,)
    if any(s not in STAGES for s in stages):
        raise UserError(f"stage must be all, {' or '.join(STAGES)}, got {stage!r}")
    if delighting_from is not None:
        if stage == "delighting":
            raise UserError("--delighting-from gives the delighting stage; train the estimator with it "
                            "(--stage estimator or all)")
        stages = ("estimator",)
    if nproc < 1:
        raise UserError(f"nproc must be at least 1, got {nproc}")
    textures = None if textures is None else str(textures)
    overrides = {k: v for k, v in (("steps", steps), ("batch", batch), ("backlit_p", backlit_p),
                                   ("lamp_above", lamp_above), ("seed", seed)) if v is not None}
    cfgs = {}
    for s in stages:
        cfg = preset(preset_name, s, **overrides)
        if materials is not None:
            cfg = cfg.replace(data=dataclasses.replace(cfg.data, materials=materials))
        cfgs[s] = cfg
    out = Path(out_dir)
    data = Path(data_dir) if data_dir is not None else out / "data"
    first = cfgs[stages[0]]
    if delighting_from is not None and not (out / "delighting" / WEIGHTS_NAME).is_file():
        write_delighting_stage(None if delighting_from == "shipped" else delighting_from, out)

    under_torchrun = int(os.environ.get("WORLD_SIZE", "1")) > 1
    if under_torchrun:
        if nproc != 1:
            raise UserError("under torchrun the processes are torchrun's; leave nproc at 1")
        ctx = ddp.init_distributed(device)
        try:
            if ctx.is_main and not (data / "index.json").is_file():
                _generate(data, first, matsynth, textures)
            ddp.barrier(ctx)
            for s in stages:
                train(cfgs[s], data, out / s, resume=resume, ctx=ctx, verbose=True, delighting=out / "delighting")
        finally:
            ddp.shutdown(ctx)
        if ctx.rank != 0:
            return out / MODEL_NAME
    else:
        if not (data / "index.json").is_file():
            _generate(data, first, matsynth, textures)
        read_index(data)
        for s in stages:
            if nproc > 1:
                ddp.launch_local(_stage_worker, nproc, cfgs[s].to_dict(), str(data), str(out / s), resume, device,
                                 str(out / "delighting"))
            else:
                train(cfgs[s], data, out / s, resume=resume, device=device, verbose=True, delighting=out / "delighting")
    path = package_model(out)
    if path is None:
        print(f"trained {', '.join(stages)}; train the other stage too to get {out / MODEL_NAME}", flush=True)
        return out / MODEL_NAME
    print(f"model written to {path}; estimate maps with `matforge scan SCAN -o OUT --model {path}`", flush=True)
    return path


def main(argv: list[str] | None = None) -> None:
    """``python -m matforge.methods.flatbed.train`` (for torchrun); prints user errors on one line."""
    p = argparse.ArgumentParser(description="Train the flatbed-scanner delighting and SVBSDF models.")
    p.add_argument("--out", required=True)
    p.add_argument("--data")
    p.add_argument("--preset", default="small")
    p.add_argument("--stage", default="all")
    p.add_argument("--steps", type=int)
    p.add_argument("--batch", type=int)
    p.add_argument("--materials", type=int)
    p.add_argument("--matsynth")
    p.add_argument("--nproc", type=int, default=1)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--device", default="auto")
    p.add_argument("--delighting-from")
    p.add_argument("--backlit-p", type=float)
    p.add_argument("--textures", help="a folder of texture sets (colour + normal map) to add")
    p.add_argument("--lamp-above", action="store_true", default=None)
    p.add_argument("--seed", type=int)
    a = p.parse_args(argv)
    try:
        train_command(a.out, a.data, preset_name=a.preset, stage=a.stage, steps=a.steps, batch=a.batch,
                      materials=a.materials, matsynth=a.matsynth, nproc=a.nproc, resume=a.resume, device=a.device,
                      delighting_from=a.delighting_from, backlit_p=a.backlit_p, textures=a.textures,
                      lamp_above=a.lamp_above, seed=a.seed)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
