import pytest
import torch
import torch.nn.functional as F
from rich.console import Console
from rich.progress import Progress

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps
from matforge.methods.egsr2020.infer import expand, pad_to_multiple, render_rows, synthesize
from matforge.methods.egsr2020.networks import Generator, NetworkConfig
from matforge.render.flash import PAPER, PHYSICAL, render


@pytest.fixture(scope="module")
def generator() -> Generator:
    torch.manual_seed(0)  # PyTorch's default init: outputs vary more than with the paper's N(0, 0.02)
    return Generator(NetworkConfig(width=0.25))


def _photo(h: int, w: int, seed: int = 1) -> torch.Tensor:
    return torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(seed))


def _assert_maps_close(a: MaterialMaps, b: MaterialMaps, atol: float = 1e-4) -> None:
    assert a.names() == b.names()
    for name, t in a.items():
        torch.testing.assert_close(t, getattr(b, name), rtol=0.0, atol=atol, msg=name)


def test_pad_to_multiple_reflects_at_bottom_and_right():
    """Sides go up to the next multiple of 4 by mirroring the last rows/columns; the original stays top-left."""
    x = _photo(5, 6)
    p = pad_to_multiple(x)
    assert p.shape[-2:] == (8, 8)
    torch.testing.assert_close(p[..., :5, :6], x)
    torch.testing.assert_close(p[..., 5, :6], x[..., 3, :])  # reflection excludes the edge row itself
    assert pad_to_multiple(_photo(8, 12)).shape[-2:] == (8, 12)


def test_synthesize_is_the_generator_on_the_padded_photo_cropped_to_2x(generator):
    """A 30x42 photo gives 60x84 maps: the network's outputs on the reflection-padded photo, cropped."""
    x = _photo(30, 42)
    maps = synthesize(generator, x)
    assert maps.shape == (1, 60, 84)
    with torch.inference_mode():
        hr, ds = generator(F.pad(x, (0, 2, 0, 2), mode="reflect"))
    ref = MaterialMaps.from_generator_outputs(hr[..., :60, :84], ds[..., :60, :84])
    _assert_maps_close(maps, ref, atol=1e-6)


def test_synthesized_maps_are_ordinary_cpu_tensors(generator):
    """Maps come back on the CPU, outside inference mode, so later autograd or in-place edits work."""
    maps = synthesize(generator, _photo(16, 16), tile=8)
    for _, t in maps.items():
        assert t.device.type == "cpu" and not t.is_inference()
    maps.diffuse.mul_(0.5)


@pytest.mark.parametrize("size, tile", [((70, 90), 48), ((64, 64), 32)], ids=["unaligned", "square"])
def test_tiled_synthesis_equals_untiled(generator, size, tile):
    """synthesize(tile=...) gives the whole-photo maps (normals included, derived after stitching)."""
    x = _photo(*size)
    _assert_maps_close(synthesize(generator, x, tile=tile), synthesize(generator, x))


def test_synthesize_rejects_photos_that_are_not_rgb_images(generator):
    """A photo must be a floating-point (B, 3, H, W) tensor at least 4 pixels on a side."""
    for bad in (torch.rand(3, 16, 16), torch.rand(1, 1, 16, 16), torch.zeros(1, 3, 16, 16, dtype=torch.uint8),
                torch.rand(1, 3, 2, 16)):
        with pytest.raises(UserError):
            synthesize(generator, bad)


@pytest.mark.parametrize("settings", [PAPER, PHYSICAL], ids=["paper", "physical"])
def test_render_rows_equals_one_render(generator, settings):
    """Rendering in strips of rows gives the same image as one render of the whole maps."""
    maps = synthesize(generator, _photo(20, 28))
    torch.testing.assert_close(render_rows(maps, settings, rows=7), render(maps, settings), rtol=0.0, atol=1e-6)


def test_expand_feeds_the_flash_render_of_each_pass_into_the_next(generator):
    """expand(x4) = synthesize(clip(render(synthesize(x)), 0, 1)) with the paper's flash at the 2x size."""
    x = _photo(20, 24)
    maps = expand(generator, x, 4)
    assert maps.shape == (1, 80, 96)
    first = synthesize(generator, x)
    ref = synthesize(generator, render(first, PAPER).clamp(0.0, 1.0))
    _assert_maps_close(maps, ref, atol=1e-5)


def test_expand_tiles_the_passes_above_the_threshold_exactly(generator):
    """With a threshold below the second pass's size that pass is tiled, and the result does not change."""
    x = _photo(24, 20)
    progress = Progress(console=Console(quiet=True))
    tiled = expand(generator, x, 4, tile=24, untiled_pixels=24 * 20, progress=progress)
    _assert_maps_close(tiled, expand(generator, x, 4))
    descriptions = [task.description for task in progress.tasks]
    assert len(descriptions) == 2 and descriptions[1].startswith("tiled")  # only pass 2 was tiled
    assert all(task.finished for task in progress.tasks)


def test_expand_rejects_other_scales_and_pixel_aligned_generators(generator):
    """Scales are 2, 4, 8 or 16; a pixel-aligned (1x) generator cannot expand."""
    for scale in (1, 3, 32):
        with pytest.raises(UserError, match="scale"):
            expand(generator, _photo(16, 16), scale)
    with pytest.raises(UserError, match="pixel-aligned"):
        expand(Generator(NetworkConfig(width=0.25, pixel_aligned=True)), _photo(16, 16), 2)
