"""Pixel <-> grid_sample coordinates and :func:`remap`: identity first, then the conventions."""

from __future__ import annotations

import pytest
import torch
from kornia.geometry.transform import remap as kornia_remap

from omnideep.geometry.camera import pixel_grid
from omnideep.geometry.sampling import GridWarp, normalized_to_pixels, pixels_to_normalized, remap


@pytest.mark.parametrize("height, width", [(5, 7), (1, 9), (32, 31), (64, 128)])
def test_identity_map_reproduces_the_image(height, width):
    """The identity pixel grid must give the image back to 1e-6 (kornia's default remap does not)."""
    image = torch.rand(2, 3, height, width, generator=torch.Generator().manual_seed(0))
    out = remap(image, pixel_grid(height, width))
    assert (out - image).abs().max() < 1e-6


def test_identity_in_float64_is_exact():
    image = torch.rand(
        1, 2, 17, 23, dtype=torch.float64, generator=torch.Generator().manual_seed(1)
    )
    out = remap(image, pixel_grid(17, 23, dtype=torch.float64))
    assert out.dtype == torch.float64
    assert (out - image).abs().max() < 1e-12


def test_normalisation_follows_the_conventions():
    """``x_n = (2 u + 1) / W - 1``: the image's outer edges are -1 and +1, pixel centres inside."""
    pix = torch.tensor([[-0.5, -0.5], [0.0, 0.0], [9.5, 4.5], [4.5, 2.0]])
    norm = pixels_to_normalized(pix, height=5, width=10)
    torch.testing.assert_close(
        norm, torch.tensor([[-1.0, -1.0], [-0.9, -0.8], [1.0, 1.0], [0.0, 0.0]])
    )
    torch.testing.assert_close(normalized_to_pixels(norm, height=5, width=10), pix)


def test_half_pixel_shift_averages_neighbours():
    image = torch.arange(12.0).reshape(1, 1, 3, 4)
    out = remap(image, torch.tensor([[[0.5, 0.0], [1.0, 0.5], [2.5, 1.5]]]))  # (1, 3, 2)
    torch.testing.assert_close(out[0, 0, 0], torch.tensor([0.5, 3.0, 8.5]))


def test_zero_padding_outside_the_image():
    """Half a pixel beyond the border blends with 0; a whole pixel beyond is 0."""
    image = torch.ones(1, 1, 4, 4)
    out = remap(image, torch.tensor([[[-0.5, 1.0], [-1.0, 1.0], [3.5, 1.0], [1.0, 5.0]]]))
    torch.testing.assert_close(out[0, 0, 0], torch.tensor([0.5, 0.0, 0.5, 0.0]))


def test_matches_kornia_remap_with_align_corners_true():
    """Bilinear sampling is the same function of pixel position under both conventions."""
    g = torch.Generator().manual_seed(2)
    image = torch.rand(2, 3, 20, 30, generator=g)
    map_uv = torch.rand(1, 11, 13, 2, generator=g) * torch.tensor([31.0, 21.0]) - 0.5
    ours = remap(image, map_uv)
    theirs = kornia_remap(image, map_uv[..., 0], map_uv[..., 1], align_corners=True)
    assert (ours - theirs).abs().max() < 1e-5


def test_valid_mask_zeroes_output():
    image = torch.ones(2, 1, 4, 4)
    valid = torch.tensor([[True, False], [False, True]])
    out = remap(image, pixel_grid(2, 2), valid)
    assert out.shape == (2, 1, 2, 2)
    torch.testing.assert_close(out[:, 0], valid.float().expand(2, 2, 2))


def test_per_batch_maps():
    image = torch.arange(2 * 3 * 4.0).reshape(2, 1, 3, 4)
    maps = torch.tensor([[[[0.0, 0.0]]], [[[3.0, 2.0]]]])  # (2, 1, 1, 2): each image its own map
    torch.testing.assert_close(remap(image, maps)[:, 0, 0, 0], torch.tensor([0.0, 23.0]))


def test_wrap_columns_blends_last_and_first_column():
    image = torch.tensor([[[[1.0, 2.0, 3.0, 10.0]]]])
    pos = torch.tensor([[[-0.5, 0.0], [3.5, 0.0], [-0.25, 0.0], [1.0, 0.0]]])
    out = remap(image, pos, wrap_columns=True)[0, 0, 0]
    torch.testing.assert_close(out, torch.tensor([5.5, 5.5, 0.75 * 1.0 + 0.25 * 10.0, 2.0]))
    plain = remap(image, pos)[0, 0, 0]
    torch.testing.assert_close(plain[:2], torch.tensor([0.5, 5.0]))  # zero padding without wrap


def test_gradients_reach_image_and_map():
    g = torch.Generator().manual_seed(3)
    image = torch.rand(1, 2, 8, 8, generator=g, dtype=torch.float64, requires_grad=True)
    map_uv = (torch.rand(5, 6, 2, generator=g, dtype=torch.float64) * 6 + 0.5).requires_grad_()
    assert torch.autograd.gradcheck(lambda im, m: remap(im, m), (image, map_uv))


@pytest.mark.parametrize(
    "image, map_uv, valid, match",
    [
        (
            torch.zeros(3, 4, 4),
            torch.zeros(2, 2, 2),
            None,
            r"image must have shape \(B, C, H, W\), got \(3, 4, 4\)",
        ),
        (
            torch.zeros(1, 1, 4, 4),
            torch.zeros(2, 2, 3),
            None,
            r"map_uv must have shape \(1, Ho, Wo, 2\) or \(Ho, Wo, 2\), got \(2, 2, 3\)",
        ),
        (
            torch.zeros(2, 1, 4, 4),
            torch.zeros(3, 2, 2, 2),
            None,
            r"map_uv must have shape \(2, Ho, Wo, 2\), \(1, Ho, Wo, 2\) or \(Ho, Wo, 2\), got \(3, 2, 2, 2\)",
        ),
        (
            torch.zeros(1, 1, 4, 4),
            torch.zeros(2, 2, 2),
            torch.ones(3, 2),
            r"valid must have shape \(1, 2, 2\) or \(2, 2\) to match map_uv, got \(3, 2\)",
        ),
        (
            torch.zeros(1, 1, 4, 4),
            torch.zeros(2, 2, 2),
            torch.ones(2, 2, 2, 2),
            r"valid must have shape \(1, Ho, Wo\) or \(Ho, Wo\), got \(2, 2, 2, 2\)",
        ),
    ],
)
def test_bad_shapes_name_the_argument(image, map_uv, valid, match):
    with pytest.raises(ValueError, match=match):
        remap(image, map_uv, valid)


def test_integer_images_are_rejected():
    with pytest.raises(TypeError, match="image must be a floating tensor, got dtype torch.uint8"):
        remap(torch.zeros(1, 1, 2, 2, dtype=torch.uint8), pixel_grid(2, 2))


def test_grid_warp_holds_persistent_buffers_and_checks_its_input():
    map_uv = pixel_grid(3, 5) + 0.25
    valid = torch.ones(3, 5, dtype=torch.bool)
    valid[0, 0] = False
    map_uv[1, 1] = float("nan")  # a non-finite entry becomes invalid, and the buffer stays finite
    warp = GridWarp(map_uv, valid, input_size=(3, 5))
    assert set(warp.state_dict()) == {"grid", "valid"}
    assert warp.output_size == (3, 5)
    assert torch.isfinite(warp.map_uv).all()
    assert not warp.valid[0, 0] and not warp.valid[1, 1] and warp.valid.sum() == 13
    out = warp(torch.rand(2, 3, 3, 5))
    assert (
        out.shape == (2, 3, 3, 5)
        and out[:, :, 0, 0].abs().max() == 0
        and out[:, :, 1, 1].abs().max() == 0
    )
    with pytest.raises(
        ValueError, match=r"GridWarp input must have shape \(B, C, 3, 5\), got \(2, 3, 5, 3\)"
    ):
        warp(torch.rand(2, 3, 5, 3))
    with pytest.raises(
        ValueError, match=r"valid must have shape \(3, 5\) to match map_uv, got \(5, 3\)"
    ):
        GridWarp(map_uv, valid.T, input_size=(3, 5))
    with pytest.raises(ValueError, match=r"map_uv must have shape \(Ho, Wo, 2\), got \(15, 2\)"):
        GridWarp(map_uv.reshape(-1, 2), valid, input_size=(3, 5))


def test_grid_warp_state_dict_round_trip():
    map_uv = pixel_grid(4, 4).flip(-1)  # a transpose
    warp = GridWarp(map_uv, torch.ones(4, 4, dtype=torch.bool), input_size=(4, 4))
    other = GridWarp(torch.zeros(4, 4, 2), torch.zeros(4, 4, dtype=torch.bool), input_size=(4, 4))
    other.load_state_dict(warp.state_dict())
    image = torch.rand(1, 1, 4, 4)
    torch.testing.assert_close(other(image), image.transpose(-1, -2))
