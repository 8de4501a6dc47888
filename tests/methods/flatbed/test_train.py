"""Training one stage: checkpoints, exact resume, the delighting CycleGAN, the schedule."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors import safe_open

from matforge.errors import UserError
from matforge.methods.flatbed import train as train_mod
from matforge.methods.flatbed.config import TrainConfig
from matforge.methods.flatbed.ddp import DistContext
from matforge.methods.flatbed.model_io import load_delighting
from matforge.methods.flatbed.train import STATE_NAME, WEIGHTS_NAME, EstimatorStage, cosine_schedule, train

from .helpers import tiny_config

CPU = DistContext()


def test_estimator_run_writes_state_and_weights(tiny_data, tmp_path):
    """A 3-step run logs every step, and rank 0 writes a resumable state and inference weights with the config."""
    result = train(tiny_config(steps=3), tiny_data, tmp_path, ctx=CPU)
    assert result.step == 3 and [h["step"] for h in result.history] == [1, 2, 3]
    assert all(torch.isfinite(torch.tensor(h["loss_g"])) for h in result.history)
    state = torch.load(tmp_path / STATE_NAME, weights_only=True)
    assert state["step"] == 3 and set(state["stage"]) == {"models", "opt", "sched", "scaler"}
    with safe_open(str(tmp_path / WEIGHTS_NAME), framework="pt") as f:
        assert json.loads(f.metadata()["config"])["stage"] == "estimator"
        assert all(k.startswith("estimator.") for k in f.keys())
    with pytest.raises(UserError, match="already holds"):
        train(tiny_config(steps=3), tiny_data, tmp_path, ctx=CPU)


class _Interrupted(Exception):
    pass


@pytest.mark.parametrize("backlit_p", [0.0, 0.5])
def test_resume_continues_exactly(tiny_data, tmp_path, monkeypatch, backlit_p):
    """A run stopped after its step-2 checkpoint and resumed ends with the same weights, bit for bit, as a run
    that was never stopped (4 steps, crossing an epoch: data order, augmentation and RNG all restored; with
    back-lit scans, which samples get theirs too)."""
    cfg = tiny_config(steps=4, checkpoint_every=2, backlit_p=backlit_p)
    straight = train(cfg, tiny_data, tmp_path / "a", ctx=CPU)

    class Stopping(EstimatorStage):
        def step(self, batch, step):
            if step == 2:
                raise _Interrupted
            return super().step(batch, step)

    monkeypatch.setitem(train_mod.STAGE_CLASSES, "estimator", Stopping)
    with pytest.raises(_Interrupted):
        train(cfg, tiny_data, tmp_path / "b", ctx=CPU)
    monkeypatch.setitem(train_mod.STAGE_CLASSES, "estimator", EstimatorStage)
    resumed = train(cfg, tiny_data, tmp_path / "b", ctx=CPU, resume=True)
    assert resumed.step == 4
    for name in ("g", "d"):
        a, b = straight.models[name].state_dict(), resumed.models[name].state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a), name
    assert [h["loss_g"] for h in resumed.history] == [h["loss_g"] for h in straight.history]


def test_resume_refuses_another_configuration(tiny_data, tmp_path):
    """Resuming with other result-changing options (here the learning rate) is a UserError; no state, too."""
    with pytest.raises(UserError, match="nothing to resume"):
        train(tiny_config(), tiny_data, tmp_path, ctx=CPU, resume=True)
    train(tiny_config(steps=1), tiny_data, tmp_path, ctx=CPU)
    with pytest.raises(UserError, match="lr_g"):
        train(tiny_config(steps=2, lr_g=1e-3), tiny_data, tmp_path, ctx=CPU, resume=True)


def test_delighting_stage_trains_both_generators(tiny_data, tmp_path):
    """The CycleGAN stage updates M_D, M_R and both PatchGANs and exports the two generators."""
    torch.manual_seed(0)
    before = {k: v.clone() for k, v in train_mod.DelightingStage(tiny_config("delighting"), CPU).g.state_dict().items()}
    result = train(tiny_config("delighting", steps=2), tiny_data, tmp_path, ctx=CPU)
    after = result.models["g"].state_dict()
    for prefix in ("delight.", "relight."):
        k = prefix + "encoder.stem.weight"
        assert not torch.equal(before[k], after[k])
    assert {"cycle", "identity", "paired", "adv"} <= set(result.history[-1])
    with safe_open(str(tmp_path / WEIGHTS_NAME), framework="pt") as f:
        assert {k.split(".")[0] for k in f.keys()} == {"delighting", "relighting"}


def test_backlit_scans_are_given_to_a_share_of_the_samples(tiny_data, tmp_path):
    """With backlit_p the estimator takes 10 channels and each sample gets its back-lit scan by a coin seeded
    by (seed, step, index): the same draw every time, about backlit_p of them; the run validates both ways."""
    cfg = tiny_config(steps=2, backlit_p=0.5)
    stage = EstimatorStage(cfg, CPU)
    assert stage.g.encoder.stem.in_channels == 10
    index = torch.arange(400)
    given = stage.backlit_given(index, 3)
    assert torch.equal(given, stage.backlit_given(index, 3)) and not torch.equal(given, stage.backlit_given(index, 4))
    assert 0.4 < float(given.float().mean()) < 0.6
    result = train(cfg, tiny_data, tmp_path, ctx=CPU)
    assert {"val_opacity_mae", "val_opacity_mae_backlit"} <= set(result.validation[-1])


def test_cosine_schedule():
    """The learning rate follows lr · (r + (1 − r) · ½(1 + cos(π t / T))): full at 0, half way at T/2, r·lr at T."""
    opt = torch.optim.AdamW([torch.nn.Parameter(torch.zeros(1))], lr=8e-4)
    sched = cosine_schedule(opt, 10, 0.1)
    lrs = []
    for _ in range(11):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert lrs[0] == pytest.approx(8e-4) and lrs[5] == pytest.approx(8e-4 * 0.55) and lrs[10] == pytest.approx(8e-5)


def test_estimator_trains_on_the_delighting_models_outputs(tiny_data, tmp_path):
    """With albedo_input "delit" the estimator's albedo image is the frozen M_D's output on the scan, as at
    inference; without delighting weights it refuses, and a resume with other delighting weights refuses."""
    train(tiny_config("delighting", steps=2), tiny_data, tmp_path / "delighting", ctx=CPU)
    cfg = tiny_config(steps=2, albedo_input="delit")
    with pytest.raises(UserError, match="delighting stage first"):
        train(cfg, tiny_data, tmp_path / "est0", ctx=CPU)
    net = load_delighting(tmp_path / "delighting")
    assert not any(p.requires_grad for p in net.parameters())
    stage = train_mod.EstimatorStage(cfg, CPU, net)
    scan, sim = torch.rand(1, 3, 32, 32), torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        expected = net(scan).clamp(0, 1)
    assert torch.allclose(stage.albedo_image(scan, sim), expected)
    result = train(cfg, tiny_data, tmp_path / "est", ctx=CPU, delighting=tmp_path / "delighting")
    assert result.step == 2
    train(tiny_config("delighting", steps=2, seed=1), tiny_data, tmp_path / "other", ctx=CPU)
    with pytest.raises(UserError, match="another delighting model"):
        train(cfg.replace(steps=3), tiny_data, tmp_path / "est", ctx=CPU, resume=True, delighting=tmp_path / "other")


def test_runs_write_curves_and_validation_figures(tiny_data, tmp_path):
    """Every checkpoint and the end redraw curves.png and validation.png, record held-out errors and write the
    history as JSON (what the state holds, without the weights)."""
    import json

    from PIL import Image

    result = train(tiny_config("delighting", steps=2, checkpoint_every=1), tiny_data, tmp_path, ctx=CPU)
    assert [v["step"] for v in result.validation] == [1, 2]
    assert {"val_delit_mae", "val_raw_scan_mae"} <= set(result.validation[-1])
    for name in (train_mod.CURVES_FIGURE, train_mod.VALIDATION_FIGURE):
        with Image.open(tmp_path / name) as im:
            assert im.size[0] > 100 and im.size[1] > 100
    record = json.loads((tmp_path / train_mod.HISTORY_NAME).read_text())
    state = torch.load(tmp_path / STATE_NAME, weights_only=True)
    assert record["stage"] == "delighting" and record["step"] == 2 == state["step"]
    assert record["history"] == state["history"] and record["validation"] == result.validation
    assert TrainConfig.from_dict(record["config"]) == TrainConfig.from_dict(state["config"])   # tuples as lists
    est = train(tiny_config(steps=1), tiny_data, tmp_path / "est", ctx=CPU)
    assert 0 <= est.validation[-1]["val_angular_deg"] <= 90


def test_both_stages_learn_in_a_few_cpu_steps(tiny_data, tmp_path):
    """The real pipeline on CPU: 30 steps of the delighting stage bring M_D's paired error down, and 30 steps of
    the estimator on its outputs bring the map losses down (means of the first and last five steps; seeded, so
    the figures are the same on every run)."""
    def falls(history, key):
        first = sum(h[key] for h in history[:5]) / 5
        last = sum(h[key] for h in history[-5:]) / 5
        return last < 0.8 * first, (first, last)

    d = train(tiny_config("delighting", steps=30, checkpoint_every=0), tiny_data, tmp_path / "delighting", ctx=CPU)
    ok, figures = falls(d.history, "paired")
    assert ok, figures
    e = train(tiny_config(steps=30, checkpoint_every=0, albedo_input="delit"), tiny_data, tmp_path / "estimator",
              ctx=CPU, delighting=tmp_path / "delighting")
    ok, figures = falls(e.history, "loss_g")
    assert ok, figures
