"""The MCAP log: every channel reads back with mcap's reader, with its Foxglove schema."""

from __future__ import annotations

import base64
import json

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from omnideep.mapping.mcap_log import SCHEMAS, McapLog, read_mcap
from omnideep.mapping.occupancy import GridSpec


def test_every_channel_reads_back(tmp_path):
    path = tmp_path / "run.mcap"
    spec = GridSpec(3, 4, 0.05, (1.0, 2.0))
    occ = np.linspace(0, 1, 12).reshape(3, 4)
    rgb = np.zeros((16, 16, 3), np.uint8)
    rgb[:, :8] = (255, 0, 0)
    with McapLog(path) as log:
        for k in range(3):
            t = 0.2 * k
            log.image(t, rgb)
            log.pose(t, np.array([1.0, 2.0, np.pi / 2]))
            log.pose(t, np.array([1.1, 2.0, np.pi / 2]), topic="/ground_truth/pose")
            log.odometry(t, np.array([0.1 * k, 0.0, 0.0]))
            log.transform(t, "map", "base_link", np.array([1.0, 2.0, 0.3]))
            log.command(t, 0.4, -0.1, behavior="follow_corridor")
        log.grid(0.5, occ, spec)
        log.log(0.5, "door closed mid-mission: stopping", level="warning")
    assert not list(tmp_path.glob(".*.tmp"))
    # mcap's own reader: summary, schemas and channels.
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {s.id: s for s in summary.schemas.values()}
    channels = {c.topic: c for c in summary.channels.values()}
    assert all(s.encoding == "jsonschema" for s in schemas.values())
    assert all(c.message_encoding == "json" for c in channels.values())
    named = {topic: schemas[c.schema_id].name for topic, c in channels.items()}
    assert named == {
        "/camera/omni": "foxglove.CompressedImage",
        "/pose": "foxglove.PoseInFrame",
        "/ground_truth/pose": "foxglove.PoseInFrame",
        "/odom": "foxglove.PoseInFrame",
        "/tf": "foxglove.FrameTransform",
        "/cmd": "omnideep.Command",
        "/map": "foxglove.Grid",
        "/log": "foxglove.Log",
    }
    for s in schemas.values():
        assert json.loads(s.data) == SCHEMAS[s.name]
    msgs = read_mcap(path)
    assert {t: len(v) for t, v in msgs.items()} == {
        "/camera/omni": 3,
        "/pose": 3,
        "/ground_truth/pose": 3,
        "/odom": 3,
        "/tf": 3,
        "/cmd": 3,
        "/map": 1,
        "/log": 1,
    }
    # Contents.
    t_ns, _, pose = msgs["/pose"][1]
    assert t_ns == 200_000_000 and pose["timestamp"] == {"sec": 0, "nsec": 200_000_000}
    q = pose["pose"]["orientation"]
    assert (
        pose["frame_id"] == "map"
        and q["z"] == pytest.approx(np.sin(np.pi / 4))
        and q["w"] == pytest.approx(np.cos(np.pi / 4))
    )
    assert msgs["/odom"][2][2]["frame_id"] == "odom" and msgs["/odom"][2][2]["pose"]["position"][
        "x"
    ] == pytest.approx(0.2)
    image = msgs["/camera/omni"][0][2]
    decoded = cv2.imdecode(
        np.frombuffer(base64.b64decode(image["data"]), np.uint8), cv2.IMREAD_COLOR
    )
    assert image["format"] == "jpeg" and decoded.shape == (16, 16, 3)
    assert decoded[8, 2, 2] > 200 and decoded[8, 12, 2] < 50  # red (BGR) on the left half
    grid = msgs["/map"][0][2]
    data = np.frombuffer(base64.b64decode(grid["data"]), np.uint8).reshape(3, 4)
    assert np.array_equal(data, np.rint(100 * occ).astype(np.uint8))
    assert grid["column_count"] == 4 and grid["cell_size"] == {"x": 0.05, "y": 0.05}
    assert grid["pose"]["position"] == {"x": 1.0, "y": 2.0, "z": 0.0}
    cmd = msgs["/cmd"][0][2]
    assert cmd["linear"] == 0.4 and cmd["angular"] == -0.1 and cmd["behavior"] == "follow_corridor"
    assert msgs["/log"][0][2]["level"] == 3
    tf = msgs["/tf"][0][2]
    assert tf["parent_frame_id"] == "map" and tf["child_frame_id"] == "base_link"


def test_an_interrupted_log_leaves_no_file(tmp_path):
    path = tmp_path / "run.mcap"
    with pytest.raises(RuntimeError, match="boom"):
        with McapLog(path) as log:
            log.pose(0.0, np.zeros(3))
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_bad_messages_are_rejected(tmp_path):
    with McapLog(tmp_path / "x.mcap", compression="none") as log:
        with pytest.raises(ValueError, match="pose"):
            log.pose(0.0, np.zeros(2))
        with pytest.raises(ValueError, match="timestamps"):
            log.pose(-1.0, np.zeros(3))
        with pytest.raises(ValueError, match="unknown schema"):
            log.write("/x", "foxglove.Nothing", 0.0, {})
        with pytest.raises(ValueError, match="level"):
            log.log(0.0, "x", level="loud")
    with pytest.raises(ValueError, match="compression"):
        McapLog(tmp_path / "y.mcap", compression="gzip")
