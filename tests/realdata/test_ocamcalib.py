"""``omnideep eval-real ocamcalib``: resampling between omni cameras, the output-folder guard,
and (realdata-marked) the sheets and checkerboard check on the real mirror images."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from omnideep.cli import main
from omnideep.geometry.camera import pixel_grid
from omnideep.realdata.ocamcalib import ocamcalib_report, resample_to_camera
from omnideep.sim.omnicam import default_omni_camera

SMALL = default_omni_camera(size=48)


def test_resampling_to_the_same_camera_is_the_identity_in_the_annulus():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (48, 48, 3), dtype=np.uint8)
    out = resample_to_camera(image, SMALL, SMALL)
    valid = SMALL.valid_pixels(pixel_grid(48, 48, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(out[valid].astype(int), image[valid].astype(int), atol=1)
    assert np.all(out[~valid] == 0)


def test_resampling_to_a_larger_camera_keeps_the_azimuth():
    big = default_omni_camera(size=96)
    u = np.arange(48)[None, :].repeat(48, 0)
    image = np.stack([u * 5, u * 0, u * 0], -1).astype(np.uint8)  # red grows to the right
    out = resample_to_camera(image, SMALL, big)
    # The right half of the big image comes from the right half of the small one.
    valid = big.valid_pixels(pixel_grid(96, 96, dtype=torch.float64)).numpy()
    right, left = valid.copy(), valid.copy()
    right[:, :60] = False
    left[:, 36:] = False
    assert out[right][:, 0].mean() > 150 > 90 > out[left][:, 0].mean()


def test_resampling_checks_the_image_size():
    with pytest.raises(ValueError, match="source camera 48x48"):
        resample_to_camera(np.zeros((10, 10, 3), np.uint8), SMALL, SMALL)


def test_report_refuses_to_write_into_the_repository(tmp_path):
    import omnideep

    repo = Path(omnideep.__file__).resolve().parents[1]
    if not (repo / ".git").exists():
        pytest.skip("not a repository checkout")
    with pytest.raises(ValueError, match="must not be written into the repository"):
        ocamcalib_report(tmp_path, repo / "out-realdata")
    assert not (repo / "out-realdata").exists()


def test_absent_folder_exits_non_zero(tmp_path, capsys):
    assert (
        main(
            [
                "eval-real",
                "ocamcalib",
                "--data",
                str(tmp_path / "nope"),
                "--out",
                str(tmp_path / "o"),
            ]
        )
        != 0
    )
    assert "no such OCamCalib folder" in capsys.readouterr().err


@pytest.mark.realdata
def test_real_mirror_images_give_sheets_and_straight_checkerboards(realdata, tiny_model, tmp_path):
    folder = realdata / "ocamcalib-omni"
    if not (folder / "corners").is_dir():
        pytest.skip(f"{folder} is absent")
    out = tmp_path / "out"
    report = ocamcalib_report(folder, out, [tiny_model], max_views=2)
    saved = json.loads((out / "checkerboard.json").read_text())
    assert saved["summary"] == report["summary"]
    for name in ("VMR", "Mei"):
        cam = report["cameras"][name]
        assert (out / f"checkerboard_{name}.png").is_file()
        assert (out / f"sheet_{name}_m.png").is_file()
        measured = [v for v in cam["views"].values() if "line_rms_mm" in v]
        assert measured
        # Bird's-eye of the board: straight rows and columns, true square size (within 1 %).
        assert cam["line_rms_mm_median"] < 0.6
        assert abs(cam["square_mm_mean"] - cam["true_square_mm"]) < 0.01 * cam["true_square_mm"]
