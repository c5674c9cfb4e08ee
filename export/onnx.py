"""ONNX export of a :class:`~omnideep.models.perception.PerceptionNet`, warps included.

The exported graph takes the raw omni image ``image (B, 3, H, W)`` float32 RGB in ``[0, 1]``
and returns the network's logits, one ONNX output per key of ``net.output_names`` (same names,
same order). The panorama warps are ``GridSample`` (bilinear, ``align_corners=0``, opset >= 16)
on constant grids. The model carries ``metadata_props``:

* ``omnideep.perception``: JSON of ``net.metadata()`` (tasks, class names per output, input
  size, camera model and parameters, panorama size and band, backbone, the constructor config);
* ``omnideep.version``: the omnideep version that exported it.

:func:`read_metadata` reads them back (the runtime checks the camera against them).
"""

from __future__ import annotations

import copy
import io
import json
import warnings
from pathlib import Path
from typing import Any

import torch
from omnideep.models.perception import PerceptionNet

from omnideep.io import atomic_write_bytes

__all__ = ["METADATA_KEY", "VERSION_KEY", "export_onnx", "read_metadata"]

#: ``metadata_props`` key holding the JSON of ``PerceptionNet.metadata()``.
METADATA_KEY = "omnideep.perception"
#: ``metadata_props`` key holding the omnideep version.
VERSION_KEY = "omnideep.version"


def _omnideep_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("omnideep")
    except PackageNotFoundError:
        return "unknown"


def export_onnx(
    net: PerceptionNet,
    path: str | Path,
    *,
    opset: int = 17,
    dynamo: bool = True,
    dynamic_batch: bool = True,
) -> Path:
    """Export ``net`` (in eval mode, on the CPU) to an ONNX file with its metadata.

    Steps: (1) a CPU eval copy of the net; (2) ``torch.onnx.export`` with ``dynamo`` as given and
    ``opset_version=opset``, input ``image`` (batch axis dynamic if ``dynamic_batch``), outputs
    named after ``net.output_names``; (3) ``metadata_props``; (4)
    ``onnx.checker.check_model(full_check=True)`` (shape inference included); (5) an atomic write.

    Args:
        net: the network.
        path: output ``.onnx`` file (its folder is created).
        opset: ONNX opset, >= 17.
        dynamo: use the ``torch.export``-based exporter (``True``, the supported path) or the
            TorchScript one (faster to run; batch 1 only, since the whole-map pools take their
            kernel size from the traced shape).
        dynamic_batch: export the batch axis as dynamic (dynamo only; else batch 1 only).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: opset below 17, or a net that is not a PerceptionNet.
    """
    import onnx

    if not isinstance(net, PerceptionNet):
        raise ValueError(f"export_onnx needs a PerceptionNet, got {type(net).__name__}")
    if opset < 17:
        raise ValueError(f"opset must be >= 17 (bilinear GridSample), got {opset}")
    path = Path(path)
    model = copy.deepcopy(net).cpu().eval()
    height, width = model.input_size
    dynamic_batch = dynamic_batch and dynamo
    example = (torch.rand(2 if dynamic_batch else 1, 3, height, width),)
    names = list(model.output_names)
    kwargs: dict[str, Any] = {}
    if dynamic_batch:
        kwargs["dynamic_shapes"] = {"image": {0: torch.export.Dim("batch", min=1, max=1024)}}
    buffer = None if dynamo else io.BytesIO()  # TorchScript writes a file: keep it in memory
    with torch.no_grad(), warnings.catch_warnings():
        # The tracer warns about shape arithmetic it records as constants (static shapes here).
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        program = torch.onnx.export(
            _Positional(model).eval(),
            example,
            buffer,
            input_names=["image"],
            output_names=names,
            opset_version=opset,
            dynamo=dynamo,
            external_data=False,
            **kwargs,
        )
    proto = program.model_proto if dynamo else onnx.load_from_string(buffer.getvalue())
    got = {o.domain: o.version for o in proto.opset_import}.get("", None)
    if got != opset:
        raise ValueError(
            f"export_onnx: the exported graph has opset {got}, not the requested {opset} (an op did "
            "not convert; export with opset=18 or replace the op)"
        )
    del proto.metadata_props[:]
    for key, value in (
        (METADATA_KEY, json.dumps(model.metadata(), sort_keys=True)),
        (VERSION_KEY, _omnideep_version()),
    ):
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto, full_check=True)
    atomic_write_bytes(path, proto.SerializeToString())
    return path


class _Positional(torch.nn.Module):
    """``net(image) -> tuple`` in ``output_names`` order (what the exporter flattens)."""

    def __init__(self, net: PerceptionNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = self.net(image)
        return tuple(out[name] for name in self.net.output_names)


def read_metadata(path_or_proto: Any) -> dict[str, Any]:
    """The ``net.metadata()`` dict stored in an exported model, plus ``omnideep_version``.

    Args:
        path_or_proto: an ``.onnx`` path, an ``onnx.ModelProto``, or an onnxruntime
            ``InferenceSession``.

    Raises:
        ValueError: naming the file when it holds no omnideep perception metadata.
    """
    if hasattr(path_or_proto, "get_modelmeta"):
        props = dict(path_or_proto.get_modelmeta().custom_metadata_map)
        source = "the ONNX session"
    else:
        import onnx

        proto = path_or_proto
        source = "the ONNX model"
        if isinstance(path_or_proto, (str, Path)):
            source = str(path_or_proto)
            proto = onnx.load(str(path_or_proto), load_external_data=False)
        props = {p.key: p.value for p in proto.metadata_props}
    if METADATA_KEY not in props:
        raise ValueError(f"{source}: no '{METADATA_KEY}' metadata; not exported by omnideep export")
    try:
        meta = json.loads(props[METADATA_KEY])
    except json.JSONDecodeError as e:
        raise ValueError(f"{source}: metadata '{METADATA_KEY}' is not valid JSON ({e})") from e
    meta["omnideep_version"] = props.get(VERSION_KEY, "unknown")
    return meta
