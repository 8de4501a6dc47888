"""The VGG16 / AlexNet extractors and LPIPS of :mod:`matforge.perceptual.features`."""

from __future__ import annotations

import pytest
import torch
import torch.nn as nn

from matforge.errors import UserError
from matforge.perceptual.features import LPIPS, AlexNetFeatures, VGG16Features, get_lpips, scale_input
from matforge.materials.maps import linear_to_srgb
from matforge.materials.procedural import preset


def _convs(model: nn.Module) -> list[nn.Conv2d]:
    return [m for m in model.features if isinstance(m, nn.Conv2d)]


def test_vgg16_architecture():
    """VGG16 (configuration D): 13 3x3 convolutions 64,64,128,128,256x3,512x3,512x3, and the taps
    relu1_2 ... relu5_3 at strides 1, 2, 4, 8, 16."""
    model = VGG16Features()
    convs = _convs(model)
    assert [c.out_channels for c in convs] == [64, 64, 128, 128, 256, 256, 256, 512, 512, 512, 512, 512, 512]
    assert all(c.kernel_size == (3, 3) and c.padding == (1, 1) for c in convs)
    with torch.no_grad():
        feats = model(torch.zeros(1, 3, 32, 32))
    assert [tuple(f.shape[1:]) for f in feats] == [(64, 32, 32), (128, 16, 16), (256, 8, 8), (512, 4, 4), (512, 2, 2)]


def test_alexnet_architecture():
    """AlexNet (torchvision): convolutions 64, 192, 384, 256, 256 with kernels 11, 5, 3, 3, 3, the first
    at stride 4."""
    model = AlexNetFeatures()
    convs = _convs(model)
    assert [c.out_channels for c in convs] == [64, 192, 384, 256, 256]
    assert [c.kernel_size[0] for c in convs] == [11, 5, 3, 3, 3]
    assert convs[0].stride == (4, 4)
    with torch.no_grad():
        feats = model(torch.zeros(1, 3, 64, 64))
    assert [f.shape[1] for f in feats] == [64, 192, 384, 256, 256]
    assert tuple(feats[0].shape[-2:]) == (15, 15)


def test_scaling_layer_maps_lpips_shift_to_zero():
    """LPIPS's shift value (the ImageNet mean in [-1, 1] units) maps to 0 and shift + scale to 1."""
    shift = torch.tensor([-0.030, -0.088, -0.188]).view(1, 3, 1, 1)
    scale = torch.tensor([0.458, 0.448, 0.450]).view(1, 3, 1, 1)
    assert torch.allclose(scale_input(shift), torch.zeros(1, 3, 1, 1), atol=1e-7)
    assert torch.allclose(scale_input(shift + scale), torch.ones(1, 3, 1, 1), atol=1e-6)


def test_missing_weights_raise_user_error(tmp_path):
    """Without fetched weights, LPIPS and the pretrained extractors say to run `matforge weights fetch`."""
    with pytest.raises(UserError, match="matforge weights fetch"):
        LPIPS("alex", cache_dir=tmp_path)
    with pytest.raises(UserError, match="matforge weights fetch"):
        VGG16Features.pretrained(tmp_path)


@pytest.fixture(scope="module")
def texture() -> torch.Tensor:
    """A 64x64 sRGB brick texture in [0, 1]."""
    return linear_to_srgb(preset("red_bricks", 64, seed=0).diffuse).float()


@pytest.mark.parametrize("net", ["alex", "vgg"])
def test_lpips_of_identical_images_is_zero(lpips_weights, texture, net):
    """LPIPS(x, x) = 0."""
    assert float(get_lpips(net)(texture, texture, normalize=True).abs().max()) == 0.0


@pytest.mark.parametrize("net", ["alex", "vgg"])
def test_lpips_grows_with_noise(lpips_weights, texture, net):
    """LPIPS between an image and its noisy copy grows strictly with the noise level."""
    noise = torch.randn(texture.shape, generator=torch.Generator().manual_seed(0))
    model = get_lpips(net)
    with torch.no_grad():
        d = [float(model(texture, (texture + s * noise).clamp(0, 1), normalize=True)) for s in (0.02, 0.05, 0.1, 0.2, 0.4)]
    assert all(a < b for a, b in zip(d, d[1:])), d
    assert d[0] > 0.0


def test_lpips_is_differentiable_in_its_inputs(lpips_weights, texture):
    """Gradients reach the input (for use as a loss) while the network stays frozen."""
    x = texture.clone().requires_grad_(True)
    model = get_lpips("alex")
    model(x, texture.flip(-1), normalize=True).sum().backward()
    assert x.grad is not None and float(x.grad.abs().sum()) > 0.0
    assert not any(p.requires_grad for p in model.parameters())


def test_pretrained_features_prefer_structure(lpips_weights, texture):
    """Pretrained LPIPS (VGG) finds a copy shifted by two pixels much closer than a scramble of the same
    pixels (same colours, no structure): the loaded weights respond to image structure."""
    gen = torch.Generator().manual_seed(1)
    scrambled = texture.flatten(2)[..., torch.randperm(64 * 64, generator=gen)].view_as(texture)
    shifted = torch.roll(texture, 2, dims=-1)
    model = get_lpips("vgg")
    with torch.no_grad():
        assert float(model(texture, shifted, normalize=True)) < 0.5 * float(model(texture, scrambled, normalize=True))
