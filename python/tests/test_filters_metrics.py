"""FastSLAM, EKF-SLAM and the comparison runner over a stream, and the
metrics: the README's demo table reproduced from Python."""

import numpy as np
import pytest

import diptych

# `cargo run --release` (README, "What the demo shows"): sim:loop, 4 runs,
# seed 1, every estimator; ATE mean over runs (median), map error, metres.
README_DEMO = {
    "batch": (0.157, 0.133, 0.177),
    "isam2": (0.157, 0.134, 0.177),
    "fastslam1": (0.756, 0.734, 0.824),
    "fastslam2": (0.364, 0.330, 0.362),
    "ekf": (0.448, 0.475, 0.813),
}


def test_compare_reproduces_the_readme_demo_table():
    result = diptych.compare("sim:loop", runs=4, seed=1)
    summaries = {s["estimator"]: s for s in result["metrics"]["summaries"]}
    assert set(summaries) == set(README_DEMO)
    for name, (ate_mean, ate_median, map_mean) in README_DEMO.items():
        s = summaries[name]
        assert s["runs"] == 4
        assert round(s["mean"]["ate_rmse_m"], 3) == ate_mean, name
        assert round(s["median"]["ate_rmse_m"], 3) == ate_median, name
        assert round(s["mean"]["map_rmse_m"], 3) == map_mean, name
    assert result["table"].startswith("sim:loop: 343 steps, 4 run(s), seed 1")
    assert result["csv"].startswith("estimator,run")


def test_compare_is_deterministic_for_a_seed_and_takes_config_overrides():
    def ates(**kw):
        r = diptych.compare("sim:loop", ["ekf", "fastslam2"], runs=2, seed=5, particles=20, **kw)
        return {(x["estimator"], x["run"]): x["metrics"]["ate"]["rmse"] for x in r["metrics"]["runs"]}

    assert ates() == ates()
    # Run r uses seed + r: run 1 of seed 5 is run 0 of seed 6.
    other = diptych.compare("sim:loop", ["ekf"], runs=1, seed=6)["metrics"]["runs"][0]
    assert other["metrics"]["ate"]["rmse"] == ates()[("ekf", 1)]
    def matched(**kw):
        r = diptych.compare("sim:loop", ["ekf"], runs=1, seed=5, **kw)["metrics"]
        return r["config"]["map_gate"], r["runs"][0]["metrics"]["map"]["matched"]

    assert matched()[0] == 3.0
    gate, few = matched(config={"map_gate": 0.05})
    assert gate == 0.05 and few < matched()[1]
    with pytest.raises(ValueError, match="no field"):
        ates(config={"no_such_field": 1})
    with pytest.raises(ValueError):
        diptych.compare("sim:loop", ["kalman"])


@pytest.mark.parametrize("kind,bound", [("fastslam2", 1.2), ("fastslam1", 1.0), ("ekf", 0.7), ("isam2", 0.4)])
def test_a_filter_step_by_step_tracks_the_truth(kind, bound):
    stream = diptych.datasets.simulate("loop", seed=1, clutter_rate=0.0)
    f = diptych.Filter(kind, stream, particles=50, seed=1)
    assert f.step() == 1 and f.step(9) == 10
    assert f.estimate()["trajectory"].shape == (11, 3)
    assert f.run() == len(stream)
    e = f.estimate()
    truth = np.array([p["translation"] for p in stream.truth()["poses"]])
    ate = diptych.metrics.ate(e["trajectory"][:, :2], truth)
    assert ate["rmse"] < bound, (kind, ate["rmse"])
    if kind.startswith("fastslam"):
        assert e["particle_poses"].shape == (50, 3)
        assert e["particle_weights"].sum() == pytest.approx(1.0)
    assert e["landmarks"].shape == (len(e["landmark_ids"]), 2)
    assert e["pose_covariance"].shape == (3, 3)


def test_a_filter_with_the_same_seed_repeats_itself():
    stream = diptych.datasets.simulate("loop", seed=2, clutter_rate=0.0)
    runs = []
    for _ in range(2):
        f = diptych.Filter("fastslam1", stream, particles=20, seed=9)
        f.run()
        runs.append(f.estimate()["trajectory"])
    assert np.array_equal(runs[0], runs[1])


def test_known_association_on_clutter_is_an_estimator_error():
    stream = diptych.datasets.simulate("loop", seed=1, clutter_rate=2.0)
    f = diptych.Filter("fastslam2", stream, particles=10)
    with pytest.raises(diptych.EstimatorError, match="landmark id"):
        f.run()
    ml = diptych.Filter("ekf", stream, association="ml")
    ml.run()


def test_ate_undoes_a_rigid_motion_and_reports_it():
    rng = np.random.default_rng(0)
    est = rng.normal(0, 5, (50, 2))
    theta = 0.7
    r = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    truth = est @ r.T + np.array([3.0, -1.0])
    ate = diptych.metrics.ate(est, truth)
    assert ate["rmse"] == pytest.approx(0.0, abs=1e-9)
    assert ate["rotation"] == pytest.approx(r)
    assert ate["translation"] == pytest.approx([3.0, -1.0])
    noisy = truth + rng.normal(0, 0.1, truth.shape)
    unaligned = diptych.metrics.ate(est, noisy, align="none")
    assert unaligned["rmse"] > 1.0
    # Rigid alignment of noisy points: the RMSE of the residuals, about
    # the noise's sqrt(2) * 0.1.
    assert 0.08 < diptych.metrics.ate(est, noisy)["rmse"] < 0.2
    with pytest.raises(diptych.EstimatorError, match="length"):
        diptych.metrics.ate(est[:10], truth)


def test_rpe_map_error_and_nees():
    poses = np.array([[i * 1.0, 0.0, 0.0] for i in range(20)])
    shifted = poses.copy()
    shifted[10:, 1] += 0.5
    rpe = diptych.metrics.rpe(shifted, poses, delta=1)
    # One pair of 19 crosses the 0.5 m step.
    assert rpe["translation_rmse"] == pytest.approx(np.sqrt(0.25 / 19))
    truth = {1: [0.0, 0.0], 2: [10.0, 0.0], 3: [0.0, 10.0]}
    estimated = {7: [0.3, 0.4], 8: [10.0, 0.0], 9: [50.0, 50.0]}
    score = diptych.metrics.map_error(estimated, truth, gate=3.0)
    assert (score["missed"], score["spurious"]) == (1, 1)
    assert score["rmse"] == pytest.approx(np.sqrt((0.25 + 0.0) / 2))
    assert {m["true_id"] for m in score["matches"]} == {1, 2}
    e = diptych.Pose2(1.0, 2.0, 0.3)
    t = e.retract([0.1, -0.2, 0.05])
    p = np.diag([0.01, 0.04, 0.0025])
    assert diptych.metrics.nees(e, p, t) == pytest.approx(1.0 + 1.0 + 1.0)
