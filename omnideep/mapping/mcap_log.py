"""An MCAP log of a run, readable by Foxglove without ROS.

Messages are JSON with JSON-Schema schemas named after Foxglove's standard schemas
(``foxglove.CompressedImage``, ``foxglove.PoseInFrame``, ``foxglove.FrameTransform``,
``foxglove.Grid``, ``foxglove.Log``; field names as Foxglove defines them, ``bytes`` fields
base64-encoded as its JSON encoding requires) and one project schema,
``omnideep.Command`` (the behaviors' velocity command). Default topics and frames:

======================  ==========================  ===========================
topic                   schema                      frame
======================  ==========================  ===========================
``/camera/omni``        foxglove.CompressedImage    ``omni_camera``
``/pose``               foxglove.PoseInFrame        ``map`` (estimate)
``/ground_truth/pose``  foxglove.PoseInFrame        ``map``
``/odom``               foxglove.PoseInFrame        ``odom``
``/tf``                 foxglove.FrameTransform     ``map -> base_link`` etc.
``/map``                foxglove.Grid               ``map`` (occupancy, percent)
``/cmd``                omnideep.Command            ``base_link``
``/log``                foxglove.Log                -
======================  ==========================  ===========================

The file is written to a temporary name beside ``path`` and renamed on :meth:`McapLog.close`,
so an interrupted run leaves no half file under ``path``.
"""

from __future__ import annotations

import base64
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from omnideep.mapping.occupancy import GridSpec

__all__ = ["SCHEMAS", "McapLog", "read_mcap"]

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in ("x", "y", "z")}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}

#: JSON schemas by name.
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.CompressedImage": {
        "title": "foxglove.CompressedImage",
        "description": "A compressed image",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string"},
        },
    },
    "foxglove.PoseInFrame": {
        "title": "foxglove.PoseInFrame",
        "description": "A timestamped pose for an object or reference frame in 3D space",
        "type": "object",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE},
    },
    "foxglove.FrameTransform": {
        "title": "foxglove.FrameTransform",
        "description": "A transform between two reference frames in 3D space",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": _VEC3,
            "rotation": _QUAT,
        },
    },
    "foxglove.Grid": {
        "title": "foxglove.Grid",
        "description": "A 2D grid of data",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "pose": _POSE,
            "column_count": {"type": "integer", "minimum": 0},
            "cell_size": {
                "type": "object",
                "properties": {"x": {"type": "number"}, "y": {"type": "number"}},
            },
            "row_stride": {"type": "integer", "minimum": 0},
            "cell_stride": {"type": "integer", "minimum": 0},
            "fields": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "name": {"type": "string"},
                        "offset": {"type": "integer", "minimum": 0},
                        "type": {
                            "type": "integer",
                            "description": "foxglove.NumericType: 1 UINT8 ... 8 FLOAT64",
                        },
                    },
                },
            },
            "data": {"type": "string", "contentEncoding": "base64"},
        },
    },
    "foxglove.Log": {
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "level": {
                "type": "integer",
                "description": "1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL",
            },
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
        },
    },
    "omnideep.Command": {
        "title": "omnideep.Command",
        "description": "The velocity command of the active behavior (robot frame)",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "linear": {"type": "number", "description": "forward speed, m/s"},
            "angular": {"type": "number", "description": "turn rate, rad/s, counter-clockwise"},
            "behavior": {"type": "string"},
        },
    },
}

#: foxglove.Log levels.
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}

_UINT8 = 1


def _stamp(t: float) -> dict[str, int]:
    if not (np.isfinite(t) and t >= 0):
        raise ValueError(f"timestamps must be finite seconds >= 0, got {t}")
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose3(pose: np.ndarray) -> dict[str, Any]:
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (3,):
        raise ValueError(f"pose must be (3,) as (x, y, yaw), got {pose.shape}")
    half = 0.5 * float(pose[2])
    return {
        "position": {"x": float(pose[0]), "y": float(pose[1]), "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": float(np.sin(half)), "w": float(np.cos(half))},
    }


class McapLog:
    """Write a run's messages to an MCAP file (use as a context manager or call :meth:`close`).

    Args:
        path: the ``.mcap`` file to write.
        compression: chunk compression (``zstd`` default, ``lz4`` or ``none``).
    """

    def __init__(self, path: Path, compression: str = "zstd") -> None:
        kinds = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }
        if compression not in kinds:
            raise ValueError(f"compression must be one of {sorted(kinds)}, got {compression!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent
        )
        self._tmp = Path(tmp)
        self._file = os.fdopen(fd, "wb")
        self._writer = Writer(self._file, compression=kinds[compression])
        self._writer.start(profile="", library="omnideep")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self._closed = False

    # ------------------------------------------------------------------ plumbing

    def _channel(self, topic: str, schema: str) -> int:
        if topic in self._channels:
            return self._channels[topic]
        if schema not in self._schemas:
            self._schemas[schema] = self._writer.register_schema(
                name=schema, encoding="jsonschema", data=json.dumps(SCHEMAS[schema]).encode()
            )
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="json", schema_id=self._schemas[schema]
        )
        return self._channels[topic]

    def write(self, topic: str, schema: str, t: float, message: dict[str, Any]) -> None:
        """Write one JSON message at ``t`` seconds on ``topic`` (``schema`` a key of :data:`SCHEMAS`)."""
        if self._closed:
            raise RuntimeError(f"{self.path}: the log is closed")
        if schema not in SCHEMAS:
            raise ValueError(f"unknown schema {schema!r} (known: {sorted(SCHEMAS)})")
        channel = self._channel(topic, schema)
        ns = int(round(t * 1e9))
        self._writer.add_message(
            channel_id=channel,
            log_time=ns,
            publish_time=ns,
            sequence=self._sequence,
            data=json.dumps(message, separators=(",", ":")).encode(),
        )
        self._sequence += 1

    # ------------------------------------------------------------------ messages

    def image(
        self,
        t: float,
        rgb: np.ndarray,
        topic: str = "/camera/omni",
        frame_id: str = "omni_camera",
        quality: int = 85,
    ) -> None:
        """An ``(H, W, 3)`` uint8 RGB image, JPEG-compressed."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"image must be (H, W, 3) uint8 RGB, got {rgb.shape} {rgb.dtype}")
        ok, buf = cv2.imencode(
            ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
        )
        if not ok:
            raise RuntimeError("cv2 could not encode the JPEG")
        self.write(
            topic,
            "foxglove.CompressedImage",
            t,
            {
                "timestamp": _stamp(t),
                "frame_id": frame_id,
                "data": base64.b64encode(buf.tobytes()).decode(),
                "format": "jpeg",
            },
        )

    def pose(self, t: float, pose: np.ndarray, topic: str = "/pose", frame_id: str = "map") -> None:
        """A ``(3,)`` pose ``(x, y, yaw)`` in ``frame_id``."""
        self.write(
            topic,
            "foxglove.PoseInFrame",
            t,
            {"timestamp": _stamp(t), "frame_id": frame_id, "pose": _pose3(pose)},
        )

    def odometry(self, t: float, pose: np.ndarray, topic: str = "/odom") -> None:
        """The ``(3,)`` odometry reading in the ``odom`` frame."""
        self.pose(t, pose, topic=topic, frame_id="odom")

    def transform(
        self, t: float, parent: str, child: str, pose: np.ndarray, topic: str = "/tf"
    ) -> None:
        """The ``(3,)`` pose of frame ``child`` in frame ``parent``."""
        p = _pose3(pose)
        self.write(
            topic,
            "foxglove.FrameTransform",
            t,
            {
                "timestamp": _stamp(t),
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": p["position"],
                "rotation": p["orientation"],
            },
        )

    def grid(
        self,
        t: float,
        occupancy: np.ndarray,
        spec: GridSpec,
        topic: str = "/map",
        frame_id: str = "map",
    ) -> None:
        """An occupancy grid (probabilities on ``spec``) as percent in a uint8 ``occupancy`` field.

        Row 0 of the data is the grid's bottom row (``y0``), as ``foxglove.Grid`` lays rows
        along the pose's ``+y``.
        """
        occupancy = np.asarray(occupancy, dtype=np.float64)
        if occupancy.shape != spec.shape:
            raise ValueError(
                f"occupancy must have the grid's shape {spec.shape}, got {occupancy.shape}"
            )
        data = np.rint(100.0 * np.clip(occupancy, 0.0, 1.0)).astype(np.uint8)
        self.write(
            topic,
            "foxglove.Grid",
            t,
            {
                "timestamp": _stamp(t),
                "frame_id": frame_id,
                "pose": _pose3(np.array([spec.origin[0], spec.origin[1], 0.0])),
                "column_count": spec.cols,
                "cell_size": {"x": spec.resolution, "y": spec.resolution},
                "row_stride": spec.cols,
                "cell_stride": 1,
                "fields": [{"name": "occupancy", "offset": 0, "type": _UINT8}],
                "data": base64.b64encode(np.ascontiguousarray(data).tobytes()).decode(),
            },
        )

    def command(
        self, t: float, linear: float, angular: float, behavior: str = "", topic: str = "/cmd"
    ) -> None:
        """A velocity command (m/s, rad/s) and the behavior that issued it."""
        self.write(
            topic,
            "omnideep.Command",
            t,
            {
                "timestamp": _stamp(t),
                "frame_id": "base_link",
                "linear": float(linear),
                "angular": float(angular),
                "behavior": behavior,
            },
        )

    def log(
        self,
        t: float,
        message: str,
        level: str = "info",
        name: str = "omnideep",
        topic: str = "/log",
    ) -> None:
        """A status message (``level`` one of :data:`LOG_LEVELS`)."""
        if level not in LOG_LEVELS:
            raise ValueError(f"level must be one of {list(LOG_LEVELS)}, got {level!r}")
        self.write(
            topic,
            "foxglove.Log",
            t,
            {
                "timestamp": _stamp(t),
                "level": LOG_LEVELS[level],
                "message": message,
                "name": name,
                "file": "",
                "line": 0,
            },
        )

    # ------------------------------------------------------------------ lifetime

    def close(self) -> None:
        """Finish the file and move it to ``path``."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            os.replace(self._tmp, self.path)
        except BaseException:
            self._file.close()
            self._tmp.unlink(missing_ok=True)
            raise

    def abort(self) -> None:
        """Drop the file without writing ``path``."""
        if not self._closed:
            self._closed = True
            self._file.close()
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def read_mcap(path: Path) -> dict[str, list[tuple[int, str, dict[str, Any]]]]:
    """Every message of a JSON MCAP file: ``topic -> [(log_time_ns, schema name, message)]``."""
    out: dict[str, list[tuple[int, str, dict[str, Any]]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding != "json":
                raise ValueError(
                    f"{path}: channel {channel.topic} is {channel.message_encoding}, not json"
                )
            out.setdefault(channel.topic, []).append(
                (message.log_time, schema.name if schema else "", json.loads(message.data))
            )
    return out
