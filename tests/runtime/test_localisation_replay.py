"""The localisation phase replayed on a recorded run's map and route (``omnideep bench localise``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from runtime_helpers import tiny_run_config

from omnideep.runtime.localisation_replay import read_recorded_run, replay_localisation, replay_runs


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A tiny job (ground-truth perception) written as a benchmark's second building."""
    from omnideep.runtime.job import run_job

    out = tmp_path_factory.mktemp("bench") / "building-001"
    config = tiny_run_config(max_steps=60, localisation_steps=30)
    metrics = run_job(config, out)
    return out, config, metrics


def test_the_recorded_map_and_route_are_the_missions(recorded):
    import cv2
    import yaml

    from omnideep.mapping.mcap_log import read_mcap

    out, _, metrics = recorded
    run = read_recorded_run(out)
    assert run.seed == metrics["building_seed"] and run.index == 1
    # The nav2 map of the same run: occupied (0) where the recorded map is above
    # occupied_thresh, free (254) below free_thresh, both flipped upside down (row 0 = top).
    meta = yaml.safe_load((out / "map.yaml").read_text())
    pgm = cv2.imread(str(out / "map.pgm"), cv2.IMREAD_UNCHANGED)[::-1]
    assert pgm.shape == run.occupancy.shape
    assert np.all(pgm[run.occupancy > meta["occupied_thresh"] + 0.01] == 0)
    assert np.all(pgm[run.occupancy < meta["free_thresh"] - 0.01] == 254)
    poses = read_mcap(out / "run.mcap")["/pose"]
    assert run.trajectory.shape == (len(poses), 3) and metrics["steps"] == len(poses)


def test_replay_localises_on_the_recorded_map_with_a_kidnap_in_odd_buildings(recorded):
    out, config, _ = recorded
    result = replay_localisation(out, config)
    assert len(result["loc_errors_m"]) == 30 and len(result["loc_yaw_errors_rad"]) == 30
    assert result["loc_kidnapped"] is not None and result["loc_kidnapped"]["step"] == 15  # building-001
    # The same replay twice gives the same run (its own seeded draws).
    again = replay_localisation(out, config)
    assert again["loc_errors_m"] == result["loc_errors_m"]
    summary = replay_runs([out], dataclasses.replace(config, localisation_steps=10))
    assert summary["buildings"] == 1 and summary["runs"][0]["loc_kidnapped"] is None  # under 20 frames: none
    assert set(summary["figures"]) >= {"loc_converged_within_5m_fraction", "loc_rmse_m", "mcl_update_ms"}


def test_a_directory_that_is_not_a_recorded_run_is_named(tmp_path, recorded):
    out, config, _ = recorded
    with pytest.raises(ValueError, match="building-NNN"):
        read_recorded_run(tmp_path)
    empty = tmp_path / "building-000"
    empty.mkdir()
    with pytest.raises(ValueError, match="no metrics.json"):
        read_recorded_run(empty)
    with pytest.raises(ValueError, match=r"map is \(.*the building's grid is \(3, 3\)"):
        read_recorded_run(out, shape=(3, 3))
    with pytest.raises(ValueError, match="no run directories"):
        replay_runs([], config)
