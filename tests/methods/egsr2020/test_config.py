import pytest

from matforge.errors import UserError
from matforge.methods.egsr2020.config import FAST, PAPER, PRESETS, TrainConfig, preset
from matforge.methods.egsr2020.networks import NetworkConfig
from matforge.render.flash import PAPER as PAPER_RENDERER


def test_paper_preset_is_as_published():
    """The paper preset has the published values: Adam(2e-5, β=(0, 0.9)), 20,000 iterations of 5:1:1
    steps, λ = 0.1, L_adv + L_d, seed 24, 256² candidate tiles seen through their 128² centre, x^2.2,
    the code's renderer and blur, and the full-width two-stream network with a frozen encoder."""
    p = PRESETS["paper"]
    assert p is PAPER
    assert (p.lr, p.betas, p.iterations) == (2e-5, (0.0, 0.9), 20000)
    assert (p.steps_nr, p.steps_ds, p.steps_d) == (5, 1, 1)
    assert (p.lambda_adv, p.loss, p.seed) == (0.1, "adv+diffuse", 24)
    assert (p.tile, p.input_size, p.min_photo_side) == (256, 128, 512)
    assert p.photo_curve == "gamma2.2"
    assert (p.guess_kernel, p.guess_sigma) == (101, 101.0)
    assert p.network == NetworkConfig(width=1.0, two_stream=True, train_encoder=False, pixel_aligned=False)
    assert (p.network.base, p.network.base_relief, p.clip_level) == ("none", 1.0, None)
    assert p.render_settings() == PAPER_RENDERER
    assert (p.autocast, p.channels_last, p.compile) == (None, False, False)


def test_fast_preset_is_smaller_than_paper():
    """The fast preset keeps the paper's schedule, loss and renderer, shrinks the cost, and adds the
    heuristic base, the guides and L_render at the photo's pixels; the paper has none of them."""
    assert FAST.network.width < PAPER.network.width
    assert FAST.tile < PAPER.tile and FAST.iterations < PAPER.iterations
    assert (FAST.steps_nr, FAST.steps_ds, FAST.steps_d, FAST.loss) == (5, 1, 1, "adv+diffuse")
    assert (FAST.guide, FAST.align, FAST.network.base) == ("heuristic", "area", "heuristic") and FAST.lambda_render > 0
    assert (PAPER.guide, PAPER.align, PAPER.lambda_guide, PAPER.lambda_render) == ("guessed", "tile", 0.0, 0.0)
    assert PAPER.network.base == "none"
    assert 0.0 < FAST.network.base_relief < 1.0 and FAST.clip_level is not None
    assert FAST.render_settings() == PAPER_RENDERER


def test_dict_round_trip():
    """from_dict(to_dict()) rebuilds an equal config, also for non-default nested options."""
    c = TrainConfig(network=NetworkConfig(width=0.5, two_stream=False, pixel_aligned=True), tile=64,
                    loss="adv+render", autocast="bf16", betas=(0.5, 0.99))
    assert TrainConfig.from_dict(c.to_dict()) == c
    assert TrainConfig.from_dict(PAPER.to_dict()) == PAPER


def test_pixel_aligned_generator_sees_the_candidate_tile():
    """With pixel-aligned output the generator input is the whole candidate tile."""
    c = TrainConfig(network=NetworkConfig(pixel_aligned=True), tile=128)
    assert c.input_size == 128


@pytest.mark.parametrize("changes", [dict(tile=100), dict(tile=8), dict(lr=0.0), dict(loss="l2"),
                                     dict(renderer="scanner"), dict(autocast="fp16"), dict(steps_nr=-1),
                                     dict(photo_curve="log"), dict(clip_level=0.0), dict(clip_level=1.5)])
def test_bad_options_are_user_errors(changes):
    """Invalid options raise UserError naming the option."""
    with pytest.raises(UserError, match=next(iter(changes))):
        TrainConfig(**changes)


def test_preset_overrides_and_unknown_names():
    """preset() replaces options of a named preset; unknown presets and options are UserErrors."""
    assert preset("paper", iterations=10).iterations == 10
    assert preset("paper", iterations=10).lr == PAPER.lr
    with pytest.raises(UserError, match="unknown preset"):
        preset("slow")
    with pytest.raises(UserError, match="unknown training options"):
        TrainConfig.from_dict({"learning_rate": 1.0})
