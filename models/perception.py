"""The learned perception network: omni image in, logits of every perception task out.

:class:`PerceptionNet` runs, for a ``(B, 3, H, W)`` RGB omni image in ``[0, 1]``:

1. the panorama front end (:class:`~omnideep.models.frontend.PanoramaFrontEnd`): a fixed
   bilinear warp to the polar panorama ``(B, 3, H_p, W_p)``, then a fixed normalisation;
2. an encoder (``backbone``: the small CNN of :mod:`omnideep.models.small_cnn`, or
   MobileNetV3-small / ResNet-18 from torchvision without weights) giving feature maps at
   strides 2, 4, ..., all padding the columns (azimuth) circularly;
3. the light decoder of :mod:`omnideep.models.small_cnn` back to stride 2;
4. heads (:mod:`omnideep.models.heads`): pixel logits (free space, semantic, layout and, with
   ``fuzzy``, the pairwise preference logits of free space and semantic) at stride 2, warped
   back to the omni image in one bilinear ``grid_sample`` (which is also the upsampling); place logits from a
   rotation-invariant pooling of the deepest features; per-azimuth door logits.

Outputs (all logits; only those of the requested ``tasks``, in :attr:`PerceptionNet.output_names`
order):

========================  ==================  =============================================
key                        shape               classes
========================  ==================  =============================================
``freespace``              ``(B, 2, H, W)``    :data:`omnideep.classes.FREESPACE`
``semantic``               ``(B, 3, H, W)``    ``SEMANTIC[:3]`` (floor, vertical, clutter)
``layout``                 ``(B, 3, H, W)``    :data:`omnideep.classes.LAYOUT`
``place``                  ``(B, 4)``          :data:`omnideep.classes.PLACE`
``door``                   ``(B, A)``          door presence at panorama column ``a``
``door_state``             ``(B, 2, A)``       (closed, open); open = ajar or open
``freespace_pref``         ``(B, 2, H, W)``    ``r_ij``, pairs of :func:`~omnideep.models.heads.preference_pairs`
``semantic_pref``          ``(B, 6, H, W)``    ``r_ij`` of the 3 semantic classes
========================  ==================  =============================================

Pixel class logits have the first class's logit fixed at 0 (reference-class parametrisation of
the softmax: nothing is lost, one full-size warp per task is saved).

``A = panorama_width``; column ``a`` looks at azimuth ``pi - 2 pi (a + 0.5) / A``
(:func:`omnideep.geometry.panorama.panorama_angles`). Omni pixels outside the annulus hold
whatever the warp gives (0); losses and metrics mask them with the valid mask.

The constructor takes plain typed values (the camera as its JSON dict) so that jsonargparse /
LightningCLI build it from YAML and :meth:`PerceptionNet.metadata` can rebuild it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal, get_args

import torch
from omnideep.models.frontend import PanoramaFrontEnd
from omnideep.models.heads import DoorHead, PixelHeads, PlaceHead, preference_pairs
from torch import nn

from omnideep.classes import FREESPACE, LAYOUT, PLACE, SEMANTIC
from omnideep.geometry.camera import CameraModel, camera_from_dict
from omnideep.geometry.sampling import check_image

__all__ = ["ALL_TASKS", "Backbone", "PIXEL_CLASSES", "PerceptionNet", "output_classes"]

#: Every task a network can be built with, in output order.
ALL_TASKS: tuple[str, ...] = ("freespace", "semantic", "layout", "place", "door")

Backbone = Literal["small", "mobilenet_v3_small", "resnet18"]

#: Class names of the pixel tasks (the semantic head predicts the thesis's three classes).
PIXEL_CLASSES: dict[str, tuple[str, ...]] = {
    "freespace": FREESPACE,
    "semantic": SEMANTIC[:3],
    "layout": LAYOUT,
}

#: Pixel tasks that get a fuzzy pairwise preference head when ``fuzzy=True``.
FUZZY_TASKS: tuple[str, ...] = ("freespace", "semantic")

#: Door state classes of the ``door_state`` output (ajar counts as open).
DOOR_STATES: tuple[str, ...] = ("closed", "open")

#: Fixed input normalisation (ImageNet statistics), applied to the panorama.
_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


def output_classes(name: str) -> list[str]:
    """Names of the channels of output ``name`` (class names, or ``"i>j"`` preference pairs)."""
    if name in PIXEL_CLASSES:
        return list(PIXEL_CLASSES[name])
    if name.endswith("_pref") and name[: -len("_pref")] in FUZZY_TASKS:
        classes = PIXEL_CLASSES[name[: -len("_pref")]]
        return [f"{classes[i]}>{classes[j]}" for i, j in preference_pairs(len(classes))]
    if name == "place":
        return list(PLACE)
    if name == "door":
        return ["door"]
    if name == "door_state":
        return list(DOOR_STATES)
    raise KeyError(f"unknown output {name!r}")


def _encoder(backbone: str, width: int) -> tuple[nn.Module, int]:
    """The encoder module of ``backbone`` and the decoder width it gets."""
    if backbone == "small":
        from omnideep.models.small_cnn import SmallEncoder

        return SmallEncoder(width=width), 2 * width
    if backbone == "mobilenet_v3_small":
        from omnideep.models.mobilenet import MobileNetV3SmallEncoder

        return MobileNetV3SmallEncoder(), width
    if backbone == "resnet18":
        from omnideep.models.resnet import ResNet18Encoder

        return ResNet18Encoder(), width
    raise ValueError(f"backbone must be one of {list(get_args(Backbone))}, got {backbone!r}")


class PerceptionNet(nn.Module):
    """Multi-task perception on raw omni images (see the module docstring for the outputs).

    Args:
        camera: the omni camera as its JSON dict (``camera.to_dict()``); inputs must be
            ``(B, 3, camera.height, camera.width)``.
        backbone: ``"small"`` (the purpose-built CNN), ``"mobilenet_v3_small"`` or ``"resnet18"``.
        width: the small CNN's stem channels (its decoder has ``2 width``); the decoder's
            channels for the torchvision backbones.
        panorama_height, panorama_width: panorama size ``(H_p, W_p)``; both must be multiples
            of the encoder's stride (16 for ``small``, 32 otherwise). ``W_p`` is the number of
            door azimuth bins ``A``.
        tasks: subset of :data:`ALL_TASKS` (default all).
        fuzzy: add the pairwise preference heads of free space and semantic (when those tasks
            are requested).
        dropout: dropout before every classifier (MC-dropout keeps it active at test time).
        azimuth_encoding: give the pixel heads each column's azimuth: ``(cos a, sin a)`` is
            appended to the decoded map and mixed in by one more depthwise-separable block.
            Circular padding makes the network equivariant to azimuth turns, so without it a
            wall looks the same at every azimuth and the heads cannot tell a robot-frame
            plane-x wall from a plane-y one (surface layout); the encoding breaks that symmetry
            where the task needs it.
    """

    def __init__(
        self,
        *,
        camera: dict[str, Any],
        backbone: Backbone = "small",
        width: int = 16,
        panorama_height: int = 64,
        panorama_width: int = 256,
        tasks: list[str] | None = None,
        fuzzy: bool = True,
        dropout: float = 0.1,
        azimuth_encoding: bool = False,
    ) -> None:
        super().__init__()
        tasks = list(ALL_TASKS) if tasks is None else list(tasks)
        unknown = [t for t in tasks if t not in ALL_TASKS]
        if unknown or not tasks or len(set(tasks)) != len(tasks):
            raise ValueError(f"tasks must be distinct names from {list(ALL_TASKS)}, got {tasks}")
        if not isinstance(camera, dict):
            raise TypeError(
                f"camera must be the camera's JSON dict (camera.to_dict()), got {type(camera).__name__}"
            )
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must lie in [0, 1), got {dropout}")
        self.camera: CameraModel = camera_from_dict(camera, source="PerceptionNet camera")
        self.tasks = tuple(t for t in ALL_TASKS if t in tasks)
        self.config: dict[str, Any] = {
            "camera": self.camera.to_dict(),
            "backbone": backbone,
            "width": int(width),
            "panorama_height": int(panorama_height),
            "panorama_width": int(panorama_width),
            "tasks": list(self.tasks),
            "fuzzy": bool(fuzzy),
            "dropout": float(dropout),
        }
        if azimuth_encoding:  # only when on, so that older checkpoints' configs stay valid
            self.config["azimuth_encoding"] = True

        self.encoder, decoder_channels = _encoder(backbone, int(width))
        stride = 2 ** len(self.encoder.channels)
        if panorama_height % stride or panorama_width % stride:
            raise ValueError(
                f"panorama size must be a multiple of the {backbone} encoder's stride {stride}, got "
                f"(panorama_height, panorama_width) = ({panorama_height}, {panorama_width})"
            )
        self.frontend = PanoramaFrontEnd(
            self.camera, height=panorama_height, width=panorama_width, output_stride=2
        )
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)

        from omnideep.models.small_cnn import LightDecoder

        self.decoder = LightDecoder(self.encoder.channels, decoder_channels)
        # Class logits use the reference-class parametrisation: the first class's logit is 0 and
        # the head predicts the other m - 1 (a softmax is unchanged by a shift shared by all
        # classes, so nothing is lost), which saves warping one full-size channel per task.
        pixel_outputs = {t: len(PIXEL_CLASSES[t]) - 1 for t in self.tasks if t in PIXEL_CLASSES}
        if fuzzy:
            for t in FUZZY_TASKS:
                if t in pixel_outputs:
                    m = len(PIXEL_CLASSES[t])
                    pixel_outputs[f"{t}_pref"] = m * (m - 1)
        self.pixel_heads = (
            PixelHeads(decoder_channels, pixel_outputs, dropout=dropout) if pixel_outputs else None
        )
        self.azimuth_mixer = None
        if azimuth_encoding and pixel_outputs:
            from omnideep.models.frontend import circular_azimuth_padding_
            from omnideep.models.small_cnn import DSConv

            h, w = panorama_height // 2, panorama_width // 2  # the decoded map (stride 2)
            azimuth = math.pi - 2.0 * math.pi * (torch.arange(w, dtype=torch.float32) + 0.5) / w
            code = torch.stack([torch.cos(azimuth), torch.sin(azimuth)]).view(1, 2, 1, w).expand(1, 2, h, w)
            self.register_buffer("azimuth_code", code.contiguous(), persistent=False)
            self.azimuth_mixer = circular_azimuth_padding_(DSConv(decoder_channels + 2, decoder_channels))
        self.place_head = (
            PlaceHead(self.encoder.channels[-1], len(PLACE), dropout=dropout)
            if "place" in self.tasks
            else None
        )
        self.door_head = (
            DoorHead(decoder_channels, dropout=dropout) if "door" in self.tasks else None
        )

        names = [t for t in self.tasks if t in PIXEL_CLASSES]
        names += ["place"] if "place" in self.tasks else []
        names += ["door", "door_state"] if "door" in self.tasks else []
        names += [n for n in pixel_outputs if n.endswith("_pref")]
        self.output_names: tuple[str, ...] = tuple(names)

    @property
    def input_size(self) -> tuple[int, int]:
        """``(H, W)`` of the omni images the network takes."""
        return self.frontend.omni_size

    @property
    def panorama_size(self) -> tuple[int, int]:
        return self.frontend.panorama_size

    def panorama(self, image: torch.Tensor) -> torch.Tensor:
        """The normalised panorama ``(B, 3, H_p, W_p)`` the encoder sees."""
        height, width = self.input_size
        if isinstance(image, torch.Tensor) and (
            image.ndim != 4 or tuple(image.shape[1:]) != (3, height, width)
        ):
            raise ValueError(
                f"PerceptionNet input must have shape (B, 3, {height}, {width}), got {tuple(image.shape)}"
            )
        check_image(image, "PerceptionNet input", size=self.input_size)
        return (self.frontend(image) - self.mean) / self.std

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        """Logits of every output for ``image (B, 3, H, W)`` float RGB in ``[0, 1]``."""
        features = self.encoder(self.panorama(image))
        decoded = self.decoder(features)
        out: dict[str, torch.Tensor] = {}
        if self.pixel_heads is not None:
            # Stride-2 logits straight to the omni image: the warp's bilinear sampling upsamples.
            # All outputs in one warp: its cost is mostly per output pixel, not per channel.
            pixel_in = decoded
            if self.azimuth_mixer is not None:
                code = self.azimuth_code.expand(decoded.shape[0], -1, -1, -1)
                pixel_in = self.azimuth_mixer(torch.cat([decoded, code], dim=1))
            heads = self.pixel_heads(pixel_in)
            omni = self.frontend.omni(torch.cat(list(heads.values()), dim=1))
            start = 0
            for name, logits in heads.items():
                n = logits.shape[1]
                part = omni[:, start : start + n]
                start += n
                if name in PIXEL_CLASSES:  # prepend the reference class's zero logit
                    part = torch.cat([torch.zeros_like(part[:, :1]), part], dim=1)
                out[name] = part
        if self.place_head is not None:
            out["place"] = self.place_head(features[-1])
        if self.door_head is not None:
            out["door"], out["door_state"] = self.door_head(decoded)
        return {name: out[name] for name in self.output_names}

    def metadata(self) -> dict[str, Any]:
        """JSON-able description for ONNX metadata: ``PerceptionNet(**metadata()["config"])`` rebuilds it."""
        e_min, e_max = self.frontend.elevation_band
        return {
            "tasks": list(self.tasks),
            "outputs": {name: output_classes(name) for name in self.output_names},
            "output_names": list(self.output_names),
            "input": {
                "name": "image",
                "shape": ["B", 3, self.input_size[0], self.input_size[1]],
                "dtype": "float32",
                "range": [0.0, 1.0],
                "layout": "RGB",
            },
            "camera": self.camera.to_dict(),
            "panorama": {
                "height": self.panorama_size[0],
                "width": self.panorama_size[1],
                "elevation_min": e_min,
                "elevation_max": e_max,
            },
            "backbone": self.config["backbone"],
            "fuzzy": self.config["fuzzy"],
            "num_parameters": sum(p.numel() for p in self.parameters()),
            "config": dict(self.config),
        }


def build_perception_net(
    backbone: Backbone,
    *,
    camera: CameraModel,
    tasks: Sequence[str] | None,
    width: int,
    panorama_size: tuple[int, int],
    fuzzy: bool,
    dropout: float,
) -> PerceptionNet:
    """The body of the keyword-only builders (``small_perception_net`` & co.): a
    :class:`PerceptionNet` with ``backbone`` for ``camera``."""
    return PerceptionNet(
        camera=camera.to_dict(),
        backbone=backbone,
        width=width,
        panorama_height=panorama_size[0],
        panorama_width=panorama_size[1],
        tasks=None if tasks is None else list(tasks),
        fuzzy=fuzzy,
        dropout=dropout,
    )
