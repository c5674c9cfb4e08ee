"""nav2 / map_server exports: map.yaml loads with yaml.safe_load, map.pgm with cv2."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from omnideep.mapping.nav2 import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    read_nav2_map,
    trinary_image,
    write_nav2_map,
)
from omnideep.mapping.occupancy import GridSpec


def test_write_and_load_the_nav2_map(tmp_path):
    spec = GridSpec(3, 4, 0.05, (1.5, -2.0))
    occ = np.array([[0.05, 0.05, 0.9, 0.5], [0.1, 0.3, 0.9, 0.5], [0.99, 0.05, 0.05, 0.05]])
    observed = np.ones(spec.shape, bool)
    observed[2, 3] = False
    pgm, yml = write_nav2_map(tmp_path / "out", occ, spec, observed)
    assert pgm.name == "map.pgm" and yml.name == "map.yaml"
    meta = yaml.safe_load(yml.read_text())
    assert meta == {
        "image": "map.pgm",
        "mode": "trinary",
        "resolution": 0.05,
        "origin": [1.5, -2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    img = cv2.imread(str(pgm), cv2.IMREAD_UNCHANGED)
    assert pgm.read_bytes().startswith(b"P5") and img.dtype == np.uint8 and img.shape == (3, 4)
    # Row 0 of the image is the top of the map (the grid's last row).
    assert img[0].tolist() == [OCCUPIED, FREE, FREE, UNKNOWN]
    assert img[2].tolist() == [FREE, FREE, OCCUPIED, UNKNOWN]
    assert img[1].tolist() == [FREE, UNKNOWN, OCCUPIED, UNKNOWN]  # 0.3: neither free nor occupied
    loaded = read_nav2_map(yml)
    assert loaded.resolution == 0.05 and loaded.origin == (1.5, -2.0, 0.0)
    expected = np.where(occ > 0.65, 100, np.where(occ < 0.196, 0, -1))
    expected[2, 3] = -1
    expected[:, 3] = -1
    assert np.array_equal(loaded.occupancy, expected)


def test_pixel_values_read_back_as_map_server_classifies_them():
    # map_server (negate 0): p = (255 - v) / 255; occupied above occupied_thresh, free below free_thresh.
    p = lambda v: (255 - v) / 255  # noqa: E731
    assert p(OCCUPIED) > 0.65 and p(FREE) < 0.196 and 0.196 < p(UNKNOWN) < 0.65


def test_trinary_image_and_errors(tmp_path):
    img = trinary_image(np.array([[0.0, 1.0]]))
    assert img.tolist() == [[FREE, OCCUPIED]]
    spec = GridSpec(2, 2, 0.1)
    with pytest.raises(ValueError, match="shape"):
        write_nav2_map(tmp_path, np.zeros((3, 2)), spec)
    with pytest.raises(ValueError, match="free_thresh"):
        write_nav2_map(tmp_path, np.zeros((2, 2)), spec, free_thresh=0.7)
    (tmp_path / "bad.yaml").write_text("image: missing.pgm\nresolution: 0.1\n")
    with pytest.raises(ValueError, match="missing field"):
        read_nav2_map(tmp_path / "bad.yaml")
