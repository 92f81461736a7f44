"""iSAM2 through update(new_factors, new_values, remove_factor_indices)."""

import pytest

import diptych
from conftest import assert_relative
from graphs import builtin_factor, incremental_order

M3500_OPTIMUM = 68.957439133


def replay(graph, isam):
    """Feeds `graph` pose by pose as the Rust replay does: the first pose
    held fixed (the batch smoother's gauge anchor), each next one started
    from the estimate of the previous pose and the odometry between them."""
    previous = None
    for key, value, factors in incremental_order(graph):
        if previous is None:
            isam.add_fixed(key, value)
        else:
            for d in factors:
                if d["keys"] == [previous, key]:
                    value = isam.estimate_of(previous) * d["measurement"]
            isam.update([builtin_factor(d) for d in factors], diptych.Values({key: value}))
        previous = key


def test_exact_isam2_reaches_the_batch_optimum():
    graph = diptych.datasets.load("pose2example")
    isam = diptych.Isam2(exact=True)
    replay(graph, isam)
    for _ in range(5):
        isam.update()
    assert isam.num_variables() == graph.num_variables()
    assert isam.num_factors() == graph.num_factors()
    assert_relative(graph.cost(isam.estimate()), 0.549486452, 1e-8, "exact iSAM2")


def test_m3500_replay_ends_near_the_optimum_and_relinearising_reaches_it(m3500):
    # crates/smoother/tests/isam2_replay.rs: GTSAM's defaults with the
    # model-error test at 0.1 end within 1e-3 of the optimum.
    isam = diptych.Isam2(model_error_threshold=0.1)
    replay(m3500, isam)
    cost = m3500.cost(isam.estimate())
    assert (cost - M3500_OPTIMUM) / M3500_OPTIMUM < 1e-3
    assert cost >= M3500_OPTIMUM * (1 - 1e-9)
    for _ in range(5):
        isam.relinearize_all()
    assert_relative(m3500.cost(isam.estimate()), M3500_OPTIMUM, 1e-6, "relinearised")


def test_removing_a_factor_undoes_it():
    graph = diptych.datasets.load("pose2example")
    isam = diptych.Isam2(exact=True)
    replay(graph, isam)
    before = graph.cost(isam.estimate())
    noise = diptych.Noise.sigmas([0.01, 0.01, 0.01])
    wrong = diptych.Factor.between("x0", "x5", diptych.Pose2(10.0, -4.0, 1.0), noise)
    result = isam.update([wrong])
    (index,) = result["new_factor_indices"]
    for _ in range(3):
        isam.update()
    assert graph.cost(isam.estimate()) > before * 100
    isam.update(remove_factor_indices=[index])
    for _ in range(5):
        isam.update()
    assert_relative(graph.cost(isam.estimate()), 0.549486452, 1e-8, "after removal")
    with pytest.raises(diptych.SolverError, match="not a current factor"):
        isam.update(remove_factor_indices=[index])


def test_isam2_marginal_of_a_two_link_chain_is_exact():
    isam = diptych.Isam2(exact=True)
    noise = diptych.Noise.sigmas([0.1, 0.1, 0.05])
    isam.update([diptych.Factor.prior("x0", diptych.Pose2(), noise)],
                diptych.Values({"x0": diptych.Pose2()}))
    isam.update([diptych.Factor.between("x0", "x1", diptych.Pose2(1.0, 0.0, 0.0), noise)],
                diptych.Values({"x1": diptych.Pose2(1.2, 0.1, 0.0)}))
    assert isam.estimate()["x1"].x == pytest.approx(1.0, abs=1e-9)
    # Relinearised at the estimate, the linear chain's marginal is exact.
    isam.update()
    assert isam.marginal("x1")[0, 0] == pytest.approx(0.02, abs=1e-9)
    assert isam.cost() == pytest.approx(0.0, abs=1e-12)
