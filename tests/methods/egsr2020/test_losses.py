import torch

from matforge.methods.egsr2020.losses import generator_loss, render_loss


def test_render_loss_is_eq_11_without_a_clip_level():
    photo, render = torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8)
    assert torch.allclose(render_loss(render, photo), (render - photo).abs().mean())


def test_clipped_pixels_only_bound_the_render_from_below():
    """Where the photo's brightest channel reaches the clip level, a brighter render costs nothing and a
    darker one costs the shortfall; elsewhere the term is the plain L1."""
    photo = torch.full((1, 3, 2, 2), 0.5)
    photo[..., 0, 0] = 1.0                      # one clipped pixel (all channels)
    render = torch.full((1, 3, 2, 2), 0.5)
    render[..., 0, 0] = 1.7                     # over-bright where clipped: free
    assert float(render_loss(render, photo, 0.98)) == 0.0
    assert float(render_loss(render, photo)) > 0.0
    render[..., 0, 0] = 0.6                     # too dark where clipped: the shortfall
    assert torch.isclose(render_loss(render, photo, 0.98), torch.tensor(0.4 * 3 / 12))
    render[..., 1, 1] = 0.2                     # an unclipped pixel still costs |x - y| both ways
    assert torch.isclose(render_loss(render, photo, 0.98), torch.tensor((0.4 * 3 + 0.3 * 3) / 12))


def test_generator_loss_passes_the_clip_level_to_l_render():
    photo = torch.ones(1, 3, 4, 4)
    render = 2.0 * torch.ones(1, 3, 4, 4)
    logits = torch.zeros(1, 1, 2, 2)
    kw = dict(diffuse=torch.zeros(1, 3, 4, 4), guessed=torch.zeros(1, 3, 4, 4), render=render, photo=photo)
    _, _, second = generator_loss("adv+render", 0.1, logits, clip_level=0.98, **kw)
    assert float(second) == 0.0
    _, _, second = generator_loss("adv+render", 0.1, logits, **kw)
    assert float(second) == 1.0
