"""Batch optimisation of the embedded pose graphs: the optima the Rust
tests assert (crates/smoother/tests/optima.rs, GTSAM 4.3's LM from the
file's values, cost 0.5 sum r^T Omega r), every method, marginals."""

import numpy as np
import pytest

import diptych
from conftest import assert_relative

# (dataset, optimum, relative tolerance): the values of optima.rs.
OPTIMA = [
    ("pose2example", 0.549486452, 1e-8),
    ("m3500", 68.957439133, 1e-9),
    ("garage", 0.634192400, 1e-8),
    ("smallgrid3d", 517.925334677, 1e-9),
    ("sphere2500", 675.700963, 1e-8),
]


@pytest.mark.parametrize("name,optimum,tol", OPTIMA)
def test_lm_reaches_the_rust_tests_optimum(name, optimum, tol):
    result = diptych.optimize(diptych.datasets.load(name), "lm")
    assert result.converged
    assert result.termination == "converged"
    assert_relative(result.cost, optimum, tol, name)
    assert result.cost < result.initial_cost
    assert result.chi2 == pytest.approx(2 * result.cost)


@pytest.mark.parametrize("method", ["gn", "dogleg"])
def test_gauss_newton_and_dogleg_reach_the_m3500_optimum(m3500, method):
    result = diptych.optimize(m3500, method)
    assert result.converged
    assert result.method == method
    assert_relative(result.cost, 68.957439133, 1e-8, method)


def test_the_result_carries_iterations_and_the_command_lines_timings(m3500):
    result = diptych.optimize(m3500)
    timings = result.timings
    assert set(timings) == {"setup_s", "linearize_s", "linear_solve_s", "cost_s", "solve_s"}
    assert 0 < timings["linearize_s"] <= timings["solve_s"]
    records = result.records()
    assert len(records) == result.iterations
    assert records[-1]["cost"] == pytest.approx(result.cost)
    assert all(r["lambda"] is not None for r in records)
    d = result.to_dict()
    assert d["final_cost"] == result.cost and d["solve_s"] == timings["solve_s"]


def test_values_come_back_as_numpy_arrays_and_objects(m3500):
    result = diptych.optimize(m3500)
    ids, poses = result.values.array("pose2")
    assert ids.dtype == np.uint64 and poses.shape == (3500, 3)
    assert list(ids[:3]) == [0, 1, 2]
    x10 = result.values["x10"]
    assert isinstance(x10, diptych.Pose2)
    assert poses[10] == pytest.approx([x10.x, x10.y, x10.theta])
    # The anchored first pose keeps its file value.
    assert result.anchored == ["x0"]
    assert result.values["x0"] == m3500.values["x0"]


def test_lm_parameters_reach_the_solver(m3500):
    capped = diptych.optimize(m3500, max_iterations=1)
    assert capped.iterations == 1 and capped.termination == "maxiterations"
    assert capped.cost > 68.957439133 * (1 + 1e-6)
    # A heavy initial damping takes shorter steps than GTSAM's default.
    default = diptych.optimize(m3500, max_iterations=3)
    damped = diptych.optimize(m3500, lambda_initial=1e3, max_iterations=3)
    assert damped.records()[0]["lambda"] >= 1e3 - 1e-9
    assert default.records()[0]["lambda"] < 1e-3
    assert damped.cost > 10 * default.cost
    with pytest.raises(ValueError, match="parameters of another method"):
        diptych.optimize(m3500, "gn", lambda_initial=1.0)
    with pytest.raises(ValueError, match="expected lm, gn or dogleg"):
        diptych.optimize(m3500, "newton")


@pytest.mark.parametrize("linear_solver", ["ldlt", "qr"])
def test_other_linear_solvers_reach_the_same_optimum(linear_solver):
    graph = diptych.datasets.load("pose2example")
    result = diptych.optimize(graph, linear_solver=linear_solver)
    assert_relative(result.cost, 0.549486452, 1e-8, linear_solver)


def test_chordal_start_reaches_the_m3500_optimum(m3500):
    # crates/smoother/tests/init.rs: M3500 from the automatic start.
    result = diptych.optimize(m3500, init="auto")
    assert result.init in {"file", "chordal", "odometry", "incremental"}
    assert_relative(result.cost, 68.957439133, 1e-8, "auto")


def test_a_robust_kernel_lowers_the_cost_of_the_same_graph(m3500):
    plain = diptych.optimize(m3500)
    huber = diptych.optimize(m3500, kernel="huber:0.1")
    assert huber.cost < plain.cost
    with pytest.raises(ValueError, match="unknown robust kernel"):
        diptych.optimize(m3500, kernel="hubber")


def test_marginals_of_a_two_link_chain_are_exact():
    # The smoother's marginals doc test: two links of standard deviation
    # 0.1 in x give x1 a variance of 0.02.
    graph = diptych.Graph()
    noise = diptych.Noise.sigmas([0.1, 0.1, 0.05])
    graph.insert("x0", diptych.Pose2())
    graph.insert("x1", diptych.Pose2(0.9, 0.1, 0.0))
    graph.add(diptych.Factor.prior("x0", diptych.Pose2(), noise))
    graph.add(diptych.Factor.between("x0", "x1", diptych.Pose2(1.0, 0.0, 0.0), noise))
    result = diptych.optimize(graph)
    assert result.values["x1"].x == pytest.approx(1.0, abs=1e-12)
    marginals = result.marginals()
    assert set(marginals) == {"x0", "x1"}
    assert marginals["x1"].shape == (3, 3)
    assert marginals["x1"][0, 0] == pytest.approx(0.02, abs=1e-12)
    assert marginals["x0"][0, 0] == pytest.approx(0.01, abs=1e-12)


def test_marginals_skip_the_gauge_anchor_and_refuse_it_by_name():
    result = diptych.optimize(diptych.datasets.load("pose2example"))
    marginals = result.marginals()
    assert "x0" not in marginals and "x1" in marginals
    for cov in marginals.values():
        assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
    with pytest.raises(diptych.SolverError, match="x0"):
        result.marginals(["x0"])
