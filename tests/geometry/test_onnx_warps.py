"""ONNX parity of every warp module: opset 17, bilinear GridSample, onnxruntime CPU vs torch.

Export uses the torch.export-based exporter (``dynamo=True``, torch's default since 2.9): it
gives a clean graph (one GridSample, no TorchScript tracer warnings from the shape checks),
and supports a dynamic batch axis. It builds at opset 18 and converts down to the requested 17.
Measured max abs difference on uniform-random images (batch 2 and 3): PolarPanoramaWarp and
BirdsEyeWarp 1.2e-7, BirdsEyeToOmniWarp 1.7e-6, PanoramaToOmniWarp 3.6e-6 (bound 1e-5);
``pytest tests/geometry/test_onnx_warps.py -s`` prints them.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from omnideep.geometry.birdseye import BirdsEyeToOmniWarp, BirdsEyeWarp
from omnideep.geometry.panorama import PanoramaToOmniWarp, PolarPanoramaWarp

PARITY = 1e-5
OPSET = 17
BAND = dict(elevation_min=math.radians(-50.0), elevation_max=math.radians(8.0))
FLOOR = dict(camera_height=1.0, size=(48, 40), resolution=0.05)


def export_onnx(module: torch.nn.Module, example: torch.Tensor) -> bytes:
    """The module as ONNX bytes (opset 17, dynamic batch axis), checked by ``onnx.checker``."""
    module.eval()
    with warnings.catch_warnings():
        # The exporter announces its opset-18 build and down-conversion; that is expected.
        warnings.simplefilter("ignore")
        program = torch.onnx.export(
            module,
            (example,),
            dynamo=True,
            opset_version=OPSET,
            dynamic_shapes={"image": {0: torch.export.Dim("batch", min=1, max=64)}},
            verbose=False,
        )
    model = program.model_proto
    onnx.checker.check_model(model)
    return model.SerializeToString()


WARPS = {
    "PolarPanoramaWarp": lambda cam: PolarPanoramaWarp(cam, height=24, width=96, **BAND),
    "PanoramaToOmniWarp": lambda cam: PanoramaToOmniWarp(cam, height=24, width=96, **BAND),
    "BirdsEyeWarp": lambda cam: BirdsEyeWarp(cam, **FLOOR),
    "BirdsEyeToOmniWarp": lambda cam: BirdsEyeToOmniWarp(cam, **FLOOR),
}


@pytest.mark.parametrize("name", sorted(WARPS))
def test_onnx_matches_torch(hyperbolic_camera, name):
    module = WARPS[name](hyperbolic_camera)
    g = torch.Generator().manual_seed(0)
    example = torch.rand(2, 3, *module.input_size, generator=g)
    model = onnx.load_from_string(export_onnx(module, example))
    assert {op.domain: op.version for op in model.opset_import}.get("", None) == OPSET
    ops = [node.op_type for node in model.graph.node]
    assert ops.count("GridSample") == 1
    grid_sample = next(n for n in model.graph.node if n.op_type == "GridSample")
    attrs = {a.name: onnx.helper.get_attribute_value(a) for a in grid_sample.attribute}
    assert attrs.get("mode", b"bilinear") in (b"bilinear", b"linear")
    assert attrs.get("align_corners", 0) == 0 and attrs.get("padding_mode", b"zeros") == b"zeros"

    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    for batch in (2, 3):  # the exported batch and another one (dynamic axis)
        image = torch.rand(batch, 3, *module.input_size, generator=g)
        (got,) = session.run(None, {session.get_inputs()[0].name: image.numpy()})
        want = module(image).detach().numpy()
        assert got.shape == want.shape == (batch, 3, *module.output_size)
        diff = float(np.abs(got - want).max())
        print(f"{name} batch {batch}: max abs diff {diff:.2e}")
        assert diff < PARITY, f"{name}: ONNX vs torch max abs diff {diff:.2e}"
