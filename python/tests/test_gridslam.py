"""Grid FastSLAM on a simulated laser world: trajectory, map and the
relations metric against the world's exact truth relations."""

import numpy as np
import pytest

import diptych


@pytest.fixture(scope="module")
def room():
    return diptych.gridslam("sim:room", particles=10, seed=1)


def test_gridslam_maps_and_scores_a_simulated_room(room):
    n = room["times"].shape[0]
    assert room["trajectory"].shape == (n, 3)
    assert room["processed_scans"] > 10
    assert room["relations"]["abs_translation_m"]["mean"] < 0.1
    grid = room["map"]
    assert grid["resolution"] == pytest.approx(0.05)
    assert grid["log_odds"].ndim == 2 and grid["log_odds"].dtype == np.float32
    assert (grid["log_odds"] > 0).sum() > 100 and (grid["log_odds"] < 0).sum() > 1000
    assert len(grid["origin"]) == 2


def test_the_same_seed_repeats_the_run(room):
    again = diptych.gridslam("sim:room", particles=10, seed=1)
    np.testing.assert_array_equal(again["trajectory"], room["trajectory"])


def test_bad_settings_and_sources_are_exceptions():
    with pytest.raises(ValueError, match="unknown proposal"):
        diptych.gridslam("sim:room", proposal="best")
    with pytest.raises(diptych.DatasetError, match="unknown simulated laser world"):
        diptych.gridslam("sim:nowhere")
    with pytest.raises(diptych.EstimatorError, match="particles"):
        diptych.gridslam("sim:room", particles=0)
