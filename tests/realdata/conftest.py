"""Shared fixtures of the real-image evaluation tests."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from omnideep.sim.omnicam import default_omni_camera

#: The small omni camera of the synthetic tests and of the tiny model.
CAMERA = default_omni_camera(size=64)


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory) -> Path:
    """An untrained small perception net for :data:`CAMERA`, exported to ONNX (TorchScript exporter: fast)."""
    from omnideep.export.onnx import export_onnx
    from omnideep.models.small_cnn import small_perception_net

    torch.manual_seed(0)
    net = small_perception_net(camera=CAMERA, width=4, panorama_size=(16, 64)).eval()
    return export_onnx(
        net, tmp_path_factory.mktemp("model") / "m.onnx", dynamo=False, dynamic_batch=False
    )
