"""PerceptionNet: output shapes per backbone and task subset, rotation equivariance, metadata."""

from __future__ import annotations

import json

import pytest
import torch
from omnideep.models.frontend import (
    PanoramaFrontEnd,
    circular_azimuth_padding_,
    pad_azimuth,
    upsample2x_azimuth,
)
from omnideep.models.heads import preference_pairs
from omnideep.models.mobilenet import mobilenet_v3_small_perception_net
from omnideep.models.perception import ALL_TASKS, PerceptionNet
from omnideep.models.resnet import resnet18_perception_net
from omnideep.models.small_cnn import small_perception_net

from omnideep.classes import FREESPACE, LAYOUT, PLACE, SEMANTIC
from omnideep.sim.omnicam import default_omni_camera

CAMERA = default_omni_camera(64)


def _small(**kw) -> PerceptionNet:
    torch.manual_seed(0)
    kw.setdefault("panorama_size", (16, 64))
    kw.setdefault("width", 8)
    return small_perception_net(camera=CAMERA, **kw).eval()


def _expected_shapes(batch: int, h: int, w: int, a: int) -> dict[str, tuple[int, ...]]:
    return {
        "freespace": (batch, 2, h, w),
        "semantic": (batch, 3, h, w),
        "layout": (batch, 3, h, w),
        "place": (batch, 4),
        "door": (batch, a),
        "door_state": (batch, 2, a),
        "freespace_pref": (batch, 2, h, w),
        "semantic_pref": (batch, 6, h, w),
    }


@pytest.mark.parametrize(
    "build, panorama",
    [
        (small_perception_net, (16, 64)),
        (mobilenet_v3_small_perception_net, (32, 64)),
        (resnet18_perception_net, (32, 64)),
    ],
    ids=["small", "mobilenet_v3_small", "resnet18"],
)
def test_every_output_has_the_contract_shape(build, panorama):
    net = build(camera=CAMERA, panorama_size=panorama, width=8).eval()
    with torch.no_grad():
        out = net(torch.rand(2, 3, 64, 64))
    expected = _expected_shapes(2, 64, 64, panorama[1])
    assert tuple(out) == net.output_names
    assert {k: tuple(v.shape) for k, v in out.items()} == expected
    assert all(v.dtype == torch.float32 and torch.isfinite(v).all() for v in out.values())
    # Reference-class parametrisation: the first class's logit is 0, the others vary.
    for key in ("freespace", "semantic", "layout"):
        assert torch.all(out[key][:, 0] == 0) and out[key][:, 1:].abs().max() > 0


def test_tasks_subset_and_no_fuzzy_give_only_those_keys():
    net = _small(tasks=["semantic", "door"], fuzzy=False)
    out = net(torch.rand(1, 3, 64, 64))
    assert tuple(out) == ("semantic", "door", "door_state") == net.output_names
    net = _small(tasks=["place"])
    assert tuple(net(torch.rand(1, 3, 64, 64))) == ("place",)
    net = _small(tasks=["freespace"], fuzzy=True)
    assert net.output_names == ("freespace", "freespace_pref")


def test_small_cnn_parameter_count_is_in_the_brief_range():
    net = small_perception_net(camera=default_omni_camera(256))
    n = sum(p.numel() for p in net.parameters())
    assert 50_000 <= n <= 200_000, n


def test_bad_input_and_config_give_clear_errors():
    net = _small()
    with pytest.raises(ValueError, match=r"\(B, 3, 64, 64\).*\(1, 3, 32, 32\)"):
        net(torch.rand(1, 3, 32, 32))
    with pytest.raises(ValueError, match=r"\(B, 3, 64, 64\).*\(1, 1, 64, 64\)"):
        net(torch.rand(1, 1, 64, 64))
    with pytest.raises(ValueError, match="tasks"):
        _small(tasks=["depth"])
    with pytest.raises(ValueError, match="multiple of the small encoder's stride 16"):
        _small(panorama_size=(20, 64))
    with pytest.raises(ValueError, match="backbone"):
        PerceptionNet(camera=CAMERA.to_dict(), backbone="vgg")


def _rot90(x: torch.Tensor) -> torch.Tensor:
    """Rotate omni images counter-clockwise on screen: azimuth +90 degrees."""
    return torch.rot90(x, 1, dims=(-2, -1))


def test_rotating_the_omni_image_rolls_the_panorama_by_a_quarter():
    front = PanoramaFrontEnd(CAMERA, height=16, width=64)
    x = torch.rand(2, 3, 64, 64)
    pano, pano_rot = front(x), front(_rot90(x))
    # Azimuth +90 deg is column - A/4 (column j looks at pi - 2 pi (j + 0.5) / A).
    assert torch.allclose(pano_rot, torch.roll(pano, -16, dims=-1), atol=1e-4)
    assert not torch.allclose(pano_rot, pano, atol=1e-2)


@pytest.mark.parametrize("backbone", ["small", "mobilenet_v3_small", "resnet18"])
def test_outputs_are_equivariant_to_the_robot_heading(backbone):
    torch.manual_seed(0)
    panorama = (16, 64) if backbone == "small" else (32, 128)
    net = PerceptionNet(
        camera=CAMERA.to_dict(),
        backbone=backbone,
        width=8,
        panorama_height=panorama[0],
        panorama_width=panorama[1],
    ).eval()
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        out, out_rot = net(x), net(_rot90(x))
    quarter = panorama[1] // 4
    torch.testing.assert_close(out_rot["place"], out["place"], atol=1e-4, rtol=0)
    torch.testing.assert_close(
        out_rot["door"], torch.roll(out["door"], -quarter, -1), atol=1e-4, rtol=0
    )
    torch.testing.assert_close(
        out_rot["door_state"], torch.roll(out["door_state"], -quarter, -1), atol=1e-4, rtol=0
    )
    for key in ("freespace", "semantic", "layout", "semantic_pref"):
        torch.testing.assert_close(out_rot[key], _rot90(out[key]), atol=1e-4, rtol=0)


def test_circular_padding_wraps_the_columns_only():
    x = torch.arange(12.0).view(1, 1, 3, 4)
    assert pad_azimuth(x, 1)[0, 0, 0].tolist() == [3.0, 0.0, 1.0, 2.0, 3.0, 0.0]
    conv = torch.nn.Conv2d(1, 1, 3, padding=1, bias=False)
    torch.nn.init.ones_(conv.weight)
    wrapped = circular_azimuth_padding_(torch.nn.Sequential(conv))
    y = wrapped(x)
    assert y.shape == x.shape
    # Top-left output: rows -1 (zeros), 0, 1 x columns 3, 0, 1.
    assert y[0, 0, 0, 0].item() == (3 + 0 + 1) + (7 + 4 + 5)


def test_upsampling_interpolates_across_the_seam():
    x = torch.tensor([[[[0.0, 0.0, 0.0, 4.0]]]])
    up = upsample2x_azimuth(x)
    assert up.shape == (1, 1, 2, 8)
    # Column 0 sits at input position -0.25: a quarter of the way from column 3 (value 4) to 0.
    assert up[0, 0, 0, 0].item() == pytest.approx(1.0)
    assert up[0, 0, 0, 7].item() == pytest.approx(3.0)


def test_metadata_is_json_and_rebuilds_the_net():
    net = _small()
    meta = json.loads(json.dumps(net.metadata()))
    assert meta["tasks"] == list(ALL_TASKS)
    assert meta["output_names"] == list(net.output_names)
    assert meta["outputs"]["freespace"] == list(FREESPACE)
    assert meta["outputs"]["semantic"] == list(SEMANTIC[:3])
    assert meta["outputs"]["layout"] == list(LAYOUT)
    assert meta["outputs"]["place"] == list(PLACE)
    assert meta["outputs"]["semantic_pref"][0] == "floor>vertical"
    assert len(meta["outputs"]["semantic_pref"]) == len(preference_pairs(3)) == 6
    assert meta["input"]["shape"] == ["B", 3, 64, 64]
    assert meta["camera"] == CAMERA.to_dict()
    rebuilt = PerceptionNet(**meta["config"]).eval()
    rebuilt.load_state_dict(net.state_dict())
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        a, b = net(x), rebuilt(x)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_gradients_reach_every_parameter():
    net = _small().train()
    out = net(torch.rand(2, 3, 64, 64))
    sum(v.square().mean() for v in out.values()).backward()
    missing = [
        n for n, p in net.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()
    ]
    assert not missing


def test_unmasked_back_warp_equals_the_masked_one():
    # PanoramaFrontEnd.omni skips the mask multiply: the grid already points outside the input
    # wherever the mask is false, so zero padding gives the same zeros.
    front = PanoramaFrontEnd(CAMERA, height=16, width=64, output_stride=2)
    maps = torch.rand(2, 5, 8, 32) + 1.0
    out = front.omni(maps)
    assert torch.equal(out, front.to_omni(maps))
    assert torch.all(out[:, :, ~front.to_omni.valid] == 0) and torch.all(
        out[:, :, front.to_omni.valid] > 0
    )


def test_azimuth_encoding_lets_pixel_heads_see_the_heading_and_keeps_place_invariant():
    torch.manual_seed(0)
    net = PerceptionNet(camera=CAMERA.to_dict(), width=8, panorama_height=16, panorama_width=64,
                        azimuth_encoding=True).eval()
    assert net.config["azimuth_encoding"] is True and net.azimuth_code.shape == (1, 2, 8, 32)
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        out, out_rot = net(x), net(_rot90(x))
    assert out["layout"].shape == (2, 3, 64, 64)
    torch.testing.assert_close(out_rot["place"], out["place"], atol=1e-4, rtol=0)
    torch.testing.assert_close(out_rot["door"], torch.roll(out["door"], -16, -1), atol=1e-4, rtol=0)
    # the pixel heads now depend on where the robot faces: no longer equivariant
    assert (out_rot["layout"] - _rot90(out["layout"])).abs().max() > 1e-3
    # the config rebuilds the same network (the code is a non-persistent buffer)
    again = PerceptionNet(**net.config).eval()
    again.load_state_dict(net.state_dict())
    assert "azimuth_code" not in net.state_dict()
    with torch.no_grad():
        torch.testing.assert_close(again(x)["layout"], out["layout"])
    plain = PerceptionNet(camera=CAMERA.to_dict(), width=8, panorama_height=16, panorama_width=64)
    assert "azimuth_encoding" not in plain.config and plain.azimuth_mixer is None
