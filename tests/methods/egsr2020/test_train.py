import math
import signal

import cv2
import numpy as np
import pytest
import torch

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps
from matforge.methods.egsr2020.checkpoint import CHECKPOINT_NAME
from matforge.methods.egsr2020.config import TrainConfig
from matforge.methods.egsr2020.model_io import load_generator
from matforge.methods.egsr2020.networks import NetworkConfig
from matforge.methods.egsr2020.train import Trainer, loss_names, train
from matforge.render.flash import PAPER, render

TINY = TrainConfig(network=NetworkConfig(width=0.125), tile=32, iterations=4, log_every=1, preview_every=2,
                   checkpoint_every=0)
CPU = torch.device("cpu")


@pytest.fixture(autouse=True)
def one_thread():
    """These networks are tiny: one thread is faster than two on a shared machine, and just as exact."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _photo(size: int = 96) -> torch.Tensor:
    """A flash photo (paper renderer) of a procedural material: tiles of varying albedo, bumps, gloss."""
    yy, xx = torch.meshgrid(torch.arange(size, dtype=torch.float32), torch.arange(size, dtype=torch.float32),
                            indexing="ij")
    cells = (torch.floor(xx / 12) + 3 * torch.floor(yy / 12)) % 5 / 4
    diffuse = torch.stack([0.2 + 0.5 * cells, 0.3 + 0.2 * torch.sin(xx / 5) ** 2, 0.25 + 0.0 * xx])[None]
    height = (0.5 + 0.02 * torch.sin(xx / 3) * torch.cos(yy / 4))[None, None]
    maps = MaterialMaps(diffuse=diffuse, specular=torch.full_like(height, 0.04), height=height,
                        roughness=(0.3 + 0.4 * cells)[None, None])
    return render(maps, PAPER).clamp(0, 1)


def _count_steps(trainer: Trainer) -> dict[str, int]:
    counts = {name: 0 for name in trainer.state.optimizers}
    for name, opt in trainer.state.optimizers.items():
        def step(*a, _name=name, _orig=opt.step, **k):
            counts[_name] += 1
            return _orig(*a, **k)
        opt.step = step
    return counts


@pytest.mark.parametrize("net, expected", [
    (NetworkConfig(width=0.125), {"nr": 5, "ds": 1, "d": 1}),
    (NetworkConfig(width=0.125, two_stream=False), {"g": 6, "d": 1}),
    (NetworkConfig(width=0.125, train_encoder=True), {"nr": 5, "ds": 1, "encoder": 6, "d": 1}),
])
def test_step_schedule_per_iteration(net, expected):
    """Each iteration takes 5 Adam steps on De_{n,α}, 1 on De_{ρd,ρs} and 1 on D (one-stream: 6 on the
    single decoder; a trained encoder steps with every generator step)."""
    trainer = Trainer(_photo(), TINY.replace(network=net), CPU)
    counts = _count_steps(trainer)
    for _ in range(2):
        trainer.iteration()
    assert counts == {k: 2 * v for k, v in expected.items()}


@pytest.mark.parametrize("crops, expected", [
    # One tile: the frozen encoder once, De_{ρd,ρs} once without gradients + once for its step, De_{n,α}
    # 5 times + once without gradients, D 5 + 1 times in generator steps and once (real and the reused
    # fake in one batch) in its own step.
    ("per_iteration", {"encoder": 1, "decoder_nr": 6, "decoder_ds": 2, "d": 7, "tiles": 1}),
    # A tile per step (the authors' code): each of the 7 steps encodes its own tile and runs the other
    # decoder on it; the discriminator's step renders a fresh fake (both decoders) for its own tile.
    ("per_step", {"encoder": 7, "decoder_nr": 7, "decoder_ds": 7, "d": 7, "tiles": 7}),
])
def test_each_network_runs_only_as_often_as_needed(crops, expected):
    """Per iteration, each network runs only as often as its tiles need."""
    trainer = Trainer(_photo(), TINY.replace(crops=crops), CPU)
    g = trainer.generator
    calls = {"encoder": 0, "decoder_nr": 0, "decoder_ds": 0, "d": 0, "tiles": 0}
    for name, m in (("encoder", g.encoder), ("decoder_nr", g.decoder_nr), ("decoder_ds", g.decoder_ds),
                    ("d", trainer.discriminator)):
        m.register_forward_hook(lambda *a, _n=name: calls.__setitem__(_n, calls[_n] + 1))
    sample = trainer.sample_tile
    trainer.sample_tile = lambda: (calls.__setitem__("tiles", calls["tiles"] + 1), sample())[1]
    trainer.iteration()
    assert calls == expected


def test_paper_crops_are_seven_distinct_tiles_per_iteration_the_discriminator_its_own():
    """The paper preset draws a new candidate tile for each of its 7 steps; the discriminator's real input is the
    last of them, and its fake is rendered for that tile (not reused from a generator step)."""
    from matforge.methods.egsr2020.config import PAPER

    assert PAPER.crops == "per_step"
    trainer = Trainer(_photo(128), TINY.replace(tile=32), CPU)
    corners, reals = [], []
    sample = trainer.sample_tile

    def record():
        out = sample()
        corners.append(trainer.corner)
        return out

    trainer.sample_tile = record
    logits = trainer._logits
    trainer._logits = lambda image: (reals.append(image.detach().clone()) if image.shape[0] == 2 else None,
                                     logits(image))[1]
    trainer.iteration()
    assert len(corners) == 7 and len(set(corners)) == 7
    top, left = corners[-1]
    assert torch.equal(reals[0][:1], trainer.photo[..., top:top + 32, left:left + 32])


def test_steps_touch_only_their_network():
    """At every Adam step only the stepped network has gradients and changes; the frozen encoder never
    has gradients and never changes."""
    trainer = Trainer(_photo(), TINY, CPU)
    g, d = trainer.generator, trainer.discriminator
    modules = {"nr": g.decoder_nr, "ds": g.decoder_ds, "d": d, "encoder": g.encoder}
    encoder_before = [p.clone() for p in g.encoder.parameters()]
    seen = []
    for name, opt in trainer.state.optimizers.items():
        def step(*a, _name=name, _orig=opt.step, **k):
            before = {n: [p.clone() for p in m.parameters()] for n, m in modules.items()}
            for other, m in modules.items():
                if other != _name:
                    assert all(p.grad is None for p in m.parameters()), (_name, other)
            out = _orig(*a, **k)
            for n, m in modules.items():
                same = all(torch.equal(p, q) for p, q in zip(m.parameters(), before[n]))
                assert same == (n != _name), (_name, n)
            seen.append(_name)
            return out
        opt.step = step
    trainer.iteration()
    assert seen == ["nr"] * 5 + ["ds", "d"]
    assert not any(p.requires_grad for p in g.encoder.parameters())
    assert all(torch.equal(p, q) for p, q in zip(g.encoder.parameters(), encoder_before))


def _first_grads(loss: str) -> dict[str, list[torch.Tensor]]:
    """Gradients of the first step of each optimiser in one iteration with ``loss``."""
    trainer = Trainer(_photo(), TINY.replace(loss=loss), CPU)
    grads = {}
    modules = {"nr": trainer.generator.decoder_nr, "ds": trainer.generator.decoder_ds}
    for name in modules:
        opt = trainer.state.optimizers[name]
        def step(*a, _name=name, _orig=opt.step, **k):
            grads.setdefault(_name, [p.grad.clone() for p in modules[_name].parameters()])
            return _orig(*a, **k)
        opt.step = step
    trainer.iteration()
    return grads


def test_loss_variants_reach_the_decoders_they_should():
    """L_d reaches only De_{ρd,ρs}: De_{n,α}'s gradient is exactly the adversarial-only one, De_{ρd,ρs}'s
    differs. L_render reaches both decoders."""
    adv, diffuse, rendered = _first_grads("adv"), _first_grads("adv+diffuse"), _first_grads("adv+render")
    assert all(torch.equal(a, b) for a, b in zip(adv["nr"], diffuse["nr"]))
    assert not all(torch.allclose(a, b) for a, b in zip(adv["ds"], diffuse["ds"]))
    assert not all(torch.allclose(a, b) for a, b in zip(adv["nr"], rendered["nr"]))
    assert not all(torch.allclose(a, b) for a, b in zip(diffuse["ds"], rendered["ds"]))


@pytest.mark.parametrize("loss", ["adv+diffuse", "adv+render", "adv"])
def test_history_names_the_loss_terms(loss):
    """The history holds the D loss, the generator losses and exactly the variant's terms."""
    names = loss_names(TINY.replace(loss=loss))
    assert names[:3] == ["loss_d", "loss_g_nr", "loss_g_ds"]
    assert names[3:] == {"adv+diffuse": ["adv", "l_d"], "adv+render": ["adv", "l_render"], "adv": ["adv"]}[loss]


def test_tiny_training_is_finite_and_deterministic():
    """Two runs with the same seed give identical losses and weights; every loss is finite."""
    a = train(_photo(), TINY, progress=False)
    b = train(_photo(), TINY, progress=False)
    assert a.status == "completed" and a.iteration == TINY.iterations
    assert a.history == b.history
    assert all(len(v) == TINY.iterations and all(math.isfinite(x) for x in v) for v in a.history.values())
    for p, q in zip(a.generator.state_dict().values(), b.generator.state_dict().values()):
        assert torch.equal(p, q)
    c = train(_photo(), TINY.replace(seed=25), progress=False)
    assert c.history != a.history


def test_interrupted_and_resumed_equals_straight(tmp_path):
    """K iterations straight equal K/2, a SIGINT (checkpoint saved, status 'interrupted'), then resume
    for the rest: identical weights, Adam states and history. Resuming with other options or another
    photo is refused."""
    photo = _photo()
    handler = signal.getsignal(signal.SIGINT)  # ignored when the tests run in a background job
    straight = train(photo, TINY, out_dir=tmp_path / "a", progress=False)
    for name in ("model.safetensors", "model.json", "preview.png", "training_curves.png", CHECKPOINT_NAME):
        assert (tmp_path / "a" / name).is_file(), name

    def interrupt(iteration, trainer):
        if iteration == TINY.iterations // 2:
            signal.raise_signal(signal.SIGINT)

    half = train(photo, TINY, out_dir=tmp_path / "b", progress=False, callback=interrupt)
    assert half.status == "interrupted" and half.iteration == TINY.iterations // 2
    assert (tmp_path / "b" / CHECKPOINT_NAME).is_file() and not (tmp_path / "b" / "model.safetensors").exists()
    assert signal.getsignal(signal.SIGINT) is handler  # the run's own handler is gone again

    with pytest.raises(UserError, match="other training options"):
        train(photo, TINY.replace(lr=1e-3), out_dir=tmp_path / "b", progress=False, resume=True)
    with pytest.raises(UserError, match="another photo"):
        train(photo * 0.9, TINY, out_dir=tmp_path / "b", progress=False, resume=True)
    with pytest.raises(UserError, match="no checkpoint"):
        train(photo, TINY, out_dir=tmp_path / "c", progress=False, resume=True)

    resumed = train(photo, TINY, out_dir=tmp_path / "b", progress=False, resume=True)
    assert resumed.status == "completed" and resumed.history == straight.history
    for mod in ("generator", "discriminator"):
        sa, sb = getattr(straight, mod).state_dict(), getattr(resumed, mod).state_dict()
        assert all(torch.equal(sa[k], sb[k]) for k in sa), mod
    loaded, _ = load_generator(tmp_path / "b")
    for p, q in zip(loaded.state_dict().values(), straight.generator.state_dict().values()):
        assert torch.equal(p, q)
    preview = cv2.imread(str(tmp_path / "b" / "preview.png"))
    assert preview.shape == (2 * TINY.tile, 3 * TINY.tile, 3)


@pytest.mark.parametrize("changes", [
    dict(network=NetworkConfig(width=0.125, two_stream=False)),
    dict(network=NetworkConfig(width=0.125, train_encoder=True)),
    dict(network=NetworkConfig(width=0.125, pixel_aligned=True)),
    dict(loss="adv+render"),
    dict(loss="adv"),
])
def test_variants_train(changes):
    """Each ablation trains with finite losses; a trained encoder changes, pixel-aligned maps match the
    candidate tile (which is the generator input)."""
    cfg = TINY.replace(iterations=2, **changes)
    trainer = Trainer(_photo(), cfg, CPU)
    encoder_before = [p.clone() for p in trainer.generator.encoder.parameters()]
    losses = torch.stack([trainer.iteration() for _ in range(2)])
    assert losses.shape == (2, len(loss_names(cfg))) and bool(torch.isfinite(losses).all())
    x, _, _ = trainer.sample_tile()
    hr, ds = trainer.generator(x[..., : cfg.input_size, : cfg.input_size])
    assert hr.shape[-1] == ds.shape[-1] == cfg.tile
    changed = any(not torch.equal(p, q) for p, q in zip(trainer.generator.encoder.parameters(), encoder_before))
    assert changed == cfg.network.train_encoder


@pytest.mark.parametrize("changes, tol", [(dict(channels_last=True), 1e-4), (dict(autocast="bf16"), 3e-2)])
def test_speed_options_agree_with_float32(changes, tol):
    """channels_last and bf16 autocast give the float32 losses within tolerance over two iterations."""
    ref = train(_photo(), TINY.replace(iterations=2), progress=False).history
    got = train(_photo(), TINY.replace(iterations=2, **changes), progress=False).history
    for k in ref:
        assert got[k] == pytest.approx(ref[k], abs=tol, rel=tol), k


@pytest.mark.slow
def test_compile_agrees_with_eager():
    """torch.compile gives the eager losses within 1e-4 (slow: compiling takes about a minute on a CPU)."""
    ref = train(_photo(), TINY.replace(iterations=2), progress=False).history
    got = train(_photo(), TINY.replace(iterations=2, compile=True), progress=False).history
    for k in ref:
        assert got[k] == pytest.approx(ref[k], abs=1e-4), k


def test_photos_it_cannot_train_on_are_user_errors():
    """A photo smaller than 2x the candidate tile says the minimum; a uniform (even if coloured) photo is
    refused; a photo that is not (1, 3, H, W) is refused."""
    with pytest.raises(UserError, match=r"at least 64x64"):
        train(_photo(48), TINY, progress=False)
    with pytest.raises(UserError, match="at least 512x512"):
        train(_photo(96), TrainConfig(), progress=False)
    with pytest.raises(UserError, match="almost uniform"):
        train(torch.tensor([0.5, 0.1, 0.1]).view(1, 3, 1, 1).expand(1, 3, 96, 96), TINY, progress=False)
    with pytest.raises(UserError, match=r"\(1, 3, H, W\)"):
        train(_photo()[0], TINY, progress=False)


def _weights_after(cfg: TrainConfig, iterations: int = 2) -> torch.Tensor:
    trainer = Trainer(_photo(), cfg.replace(iterations=iterations), CPU)
    for _ in range(iterations):
        trainer.iteration()
    return torch.cat([p.detach().flatten() for p in trainer.generator.parameters() if p.requires_grad])


@pytest.mark.parametrize("changes", [
    {"guide": "heuristic"},
    {"guide": "heuristic", "lambda_guide": 1.0},
    {"lambda_render": 1.0},
    {"align": "upsample"},
])
def test_fast_preset_options_change_the_training(changes):
    """The fast preset's options (heuristic guide, guide term, added L_render, upsample alignment) each
    change what the generator learns from the same photo and seed, while the paper's config is untouched."""
    base = _weights_after(TINY)
    changed = _weights_after(TINY.replace(**changes))
    assert torch.isfinite(changed).all()
    assert not torch.equal(base, changed)


def test_upsample_alignment_targets_the_input_region():
    """With align='upsample' the generator steps get the generator input's region enlarged 2x as the render
    target (and its surface points and guide at twice the density); with 'area' that region itself and
    the surface points of its 2x output; with 'tile' they get the candidate tile."""
    import torch.nn.functional as F

    from matforge.methods.egsr2020.train import centre_crop

    seen = {}
    for align in ("tile", "upsample", "area"):
        cfg = TINY.replace(align=align, iterations=1, tile=64 if align == "area" else TINY.tile)
        trainer = Trainer(_photo(128), cfg, CPU)
        trainer.state.tile_rng.manual_seed(5)
        x, points, _ = trainer.sample_tile()
        trainer.state.tile_rng.manual_seed(5)
        tile = trainer.draw_tile()  # the first step's tile
        seen[align] = (tile.target, tile.points)
        if align == "tile":
            assert torch.equal(seen[align][0], x) and torch.equal(seen[align][1], points)
        elif align == "area":
            # The photo's own pixels of the input region; the points of its 2x output, whose 2x2
            # blocks sit on the photo's pixels.
            torch.testing.assert_close(seen[align][0], centre_crop(x, cfg.input_size))
            assert seen[align][1].shape[-2:] == (2 * cfg.input_size,) * 2
            torch.testing.assert_close(seen[align][1][..., ::2, ::2], centre_crop(points, cfg.input_size))
        else:
            def enlarge(t):
                return F.interpolate(centre_crop(t, TINY.input_size), scale_factor=2, mode="bilinear")

            torch.testing.assert_close(seen[align][0], enlarge(x))
            torch.testing.assert_close(seen[align][1], enlarge(points))
            assert seen[align][0].shape == x.shape


def test_guide_options_are_validated():
    """A guide term without the heuristic guide, an unknown alignment or a negative weight is refused."""
    with pytest.raises(UserError, match="lambda_guide"):
        TINY.replace(lambda_guide=1.0)
    with pytest.raises(UserError, match="align"):
        TINY.replace(align="sideways")
    with pytest.raises(UserError, match="non-negative"):
        TINY.replace(lambda_render=-1.0)


def test_training_prints_its_projected_time_and_checkpoints_by_the_clock(tmp_path, capsys, monkeypatch):
    """After a warm-up iteration and three timed ones, training prints the projected time of the rest; a checkpoint is
    also written whenever CHECKPOINT_S seconds have passed, whatever checkpoint_every says."""
    from matforge.methods.egsr2020 import train as training

    monkeypatch.setattr(training, "CHECKPOINT_S", 0.0)
    saved = []
    real = training.save_checkpoint
    monkeypatch.setattr(training, "save_checkpoint", lambda *a, **k: (saved.append(1), real(*a, **k))[1])
    train(_photo(), TINY.replace(iterations=6, checkpoint_every=0), out_dir=tmp_path, progress=True)
    out = capsys.readouterr().out
    assert "projected:" in out and "the remaining 2 iterations" in out and "--resume" in out
    assert len(saved) >= 6  # one per iteration (the clock always says it is time) and the final one


def test_presets_select_their_pieces():
    """The paper preset runs the bare loop (a tile per step, the candidate-tile layout, the maps themselves, no extra
    terms); the fast preset's additions are its named pieces (one tile per iteration, area alignment, the residual
    base, L_render and the guide term)."""
    from matforge.methods.egsr2020.config import FAST, PAPER
    from matforge.methods.egsr2020.train import (AreaAverage, CandidateTile, GuideTerm, RenderTerm, paper_maps,
                                                 tile_per_iteration, tile_per_step)

    paper = Trainer(_photo(), PAPER.replace(tile=32, network=NetworkConfig(width=0.125)), CPU)
    assert paper.crops is tile_per_step and type(paper.layout) is CandidateTile
    assert paper.to_maps is paper_maps and paper.residual is None and paper.extra_terms == []
    assert paper.schedule == [("nr", 5), ("ds", 1)]
    fast = Trainer(_photo(128), FAST.replace(tile=64), CPU)
    assert fast.crops is tile_per_iteration and isinstance(fast.layout, AreaAverage) and fast.residual is not None
    assert fast.extra_terms == [RenderTerm(FAST.lambda_render, FAST.clip_level), GuideTerm(FAST.lambda_guide)]


def test_an_extra_term_adds_to_the_paper_loss_and_changes_nothing_else():
    """A term in ``extra_terms`` is added to every generator step's loss: a constant raises the logged generator
    losses by exactly that constant and leaves the weights and the other losses as they were."""
    plain, extra = Trainer(_photo(), TINY, CPU), Trainer(_photo(), TINY, CPU)
    extra.extra_terms = [lambda c: torch.tensor(5.0)]
    a, b = plain.iteration(), extra.iteration()
    assert torch.equal(b[1:3], a[1:3] + 5.0)
    assert torch.equal(b[[0, 3, 4]], a[[0, 3, 4]])
    for p, q in zip(plain.generator.parameters(), extra.generator.parameters()):
        assert torch.equal(p, q)


def test_a_bf16_run_writes_its_preview(tmp_path):
    """Under bfloat16 autocast the preview decodes the features as training does, so a run with an output folder
    (which writes previews) works and the mosaic is an 8-bit image."""
    trainer = Trainer(_photo(), TINY.replace(autocast="bf16"), CPU)
    trainer.iteration()
    mosaic = trainer.preview()
    assert mosaic.dtype == np.uint8 and mosaic.ndim == 3 and mosaic.shape[2] == 3
