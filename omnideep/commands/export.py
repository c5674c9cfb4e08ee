"""``omnideep export --ckpt CKPT --out model.onnx``: a trained perception network to ONNX.

Rebuilds the :class:`~omnideep.models.perception.PerceptionNet` of a training checkpoint
(:func:`omnideep.models.perception_module.net_from_checkpoint`, ``torch.load(weights_only=True)``)
and writes it with :func:`omnideep.export.onnx.export_onnx` (opset 17, the ``torch.export``
exporter unless ``--no-dynamo``, full ``onnx.checker``, metadata). ``--check`` also runs the
exported model with onnxruntime on a random image and reports the largest difference from torch.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--ckpt", type=Path, required=True, help="a PerceptionModule checkpoint (.ckpt)"
    )
    parser.add_argument("--out", type=Path, required=True, help="the .onnx file to write")
    parser.add_argument("--opset", type=int, default=17, help="ONNX opset (default 17)")
    parser.add_argument(
        "--no-dynamo",
        action="store_true",
        help="use the TorchScript exporter (dynamo=False; batch 1 only)",
    )
    parser.add_argument(
        "--check", action="store_true", help="compare onnxruntime with torch on a random image"
    )
    parser.add_argument(
        "--camera", type=Path, default=None,
        help="export for another omni camera: a camera JSON (omnideep calibrate) or a dataset folder (its manifest's rig)",
    )


def parity(net, path: Path, *, batch: int = 1, seed: int = 0) -> dict[str, float]:
    """Max abs difference per output between torch and onnxruntime on uniform-random images."""
    import numpy as np
    import torch

    from omnideep.export.runtime import PerceptionRuntime

    h, w = net.input_size
    x = torch.from_numpy(np.random.default_rng(seed).random((batch, 3, h, w), dtype=np.float32))
    with torch.no_grad():
        ref = net.eval()(x)
    rt = PerceptionRuntime(path)
    got = rt.logits(x.numpy())
    return {k: float(np.abs(got[k] - ref[k].numpy()).max()) for k in ref}


def _camera_dict(path: Path) -> dict:
    """The camera dict of a camera JSON file or of a dataset folder's rig."""
    import json

    if path.is_dir():
        from omnideep.data.manifest import read_manifest
        from omnideep.sim.simulator import RigConfig

        return RigConfig.from_dict(read_manifest(path)["config"]["rig"]).camera.to_dict()
    from omnideep.geometry.camera import camera_from_dict

    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such camera file or dataset folder")
    data = json.loads(path.read_text())
    return camera_from_dict(data.get("camera", data)).to_dict()


def run(args: argparse.Namespace) -> int:
    from omnideep.export.onnx import export_onnx
    from omnideep.models.perception_module import net_from_checkpoint

    try:
        net = net_from_checkpoint(args.ckpt, camera=None if args.camera is None else _camera_dict(args.camera))
        path = export_onnx(net, args.out, opset=args.opset, dynamo=not args.no_dynamo)
    except (FileNotFoundError, ValueError) as e:
        print(f"export: {e}", file=sys.stderr)
        return 2
    size = path.stat().st_size
    params = sum(p.numel() for p in net.parameters())
    print(
        f"export: {path} ({size / 1e6:.2f} MB, {params} parameters, backbone {net.config['backbone']}, "
        f"outputs {', '.join(net.output_names)})"
    )
    if args.check:
        diffs = parity(net, path)
        worst = max(diffs.values())
        print(
            f"parity: max abs difference torch vs onnxruntime {worst:.2e} ({'ok' if worst <= 1e-4 else 'TOO LARGE'})"
        )
        if worst > 1e-4:
            return 1
    return 0
