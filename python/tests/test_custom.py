"""Custom factors in Python beside the built-in ones: a Python between
factor gives the built-in optimum (batch and iSAM2), given Jacobians are
used, kernels apply, and exceptions propagate."""

import numpy as np
import pytest

import diptych
from conftest import assert_relative
from graphs import builtin_factor, custom_between, incremental_order

POSE2EXAMPLE_OPTIMUM = 0.549486452


def python_graph(source, every=1):
    """`source` with every `every`-th between factor written in Python."""
    graph = diptych.Graph()
    graph.values = source.values
    for i, d in enumerate(source.factors()):
        graph.add(custom_between(d) if i % every == 0 else builtin_factor(d))
    return graph


@pytest.mark.parametrize("every", [1, 2])
def test_a_python_between_factor_gives_the_builtin_optimum(every):
    source = diptych.datasets.load("pose2example")
    builtin = diptych.optimize(source)
    graph = python_graph(source, every)
    assert graph.cost() == pytest.approx(source.cost(), rel=1e-12)
    result = diptych.optimize(graph)
    assert result.converged
    assert_relative(result.cost, POSE2EXAMPLE_OPTIMUM, 1e-8, "python between")
    _, mine = result.values.array("pose2")
    _, theirs = builtin.values.array("pose2")
    assert np.abs(mine - theirs).max() < 1e-7
    # The marginals linearise the Python factors too.
    m = result.marginals(["x5"])["x5"]
    assert m == pytest.approx(builtin.marginals(["x5"])["x5"], rel=1e-5)


def test_a_python_between3_factor_gives_the_builtin_optimum_in_3d():
    graph, python = diptych.Graph(), diptych.Graph()
    noise = diptych.Noise.sigmas([0.05, 0.05, 0.05, 0.1, 0.1, 0.1])
    step = diptych.Pose3.from_rpy(1.0, 0.0, 0.1, 0.05, -0.02, 0.5)
    truth = [diptych.Pose3()]
    for _ in range(7):
        truth.append(truth[-1] * step)
    rng = np.random.default_rng(3)
    for i, pose in enumerate(truth):
        start = pose.retract(rng.normal(0, 0.1, 6)) if i else pose
        graph.insert(f"x{i}", start)
        python.insert(f"x{i}", start)
    edges = [(i, i + 1) for i in range(7)] + [(0, 7), (2, 6)]
    for a, b in edges:
        z = truth[a].between(truth[b]).retract(rng.normal(0, 0.02, 6))
        graph.add(diptych.Factor.between(f"x{a}", f"x{b}", z, noise))
        python.add(custom_between({"keys": [f"x{a}", f"x{b}"], "measurement": z,
                                   "information": noise.information_matrix()}))
    builtin = diptych.optimize(graph)
    mine = diptych.optimize(python)
    assert builtin.cost > 0
    assert_relative(mine.cost, builtin.cost, 1e-8, "python between3")
    for key in graph.values.keys():
        assert mine.values[key].local(builtin.values[key]) == pytest.approx(
            np.zeros(6), abs=1e-7
        )


def landmark_graphs():
    """A planar pose chain observing landmarks, once with built-in position
    factors and once with Python ones with analytic Jacobians."""
    rng = np.random.default_rng(7)
    builtin, python = diptych.Graph(), diptych.Graph()
    poses = [diptych.Pose2(i * 1.0, 0.3 * np.sin(i), 0.2 * i) for i in range(6)]
    landmarks = {j: np.array([j * 2.0, 3.0 * (-1) ** j]) for j in range(4)}
    odo = diptych.Noise.sigmas([0.1, 0.1, 0.05])
    obs = diptych.Noise.sigmas([0.2, 0.2])
    calls = {"jacobian": 0}

    def position(z):
        def residual(values):
            pose, point = values
            return pose.transform_to(point) - z

        def jacobian(values):
            calls["jacobian"] += 1
            pose, point = values
            q = pose.transform_to(point)
            # Right perturbation [dx, dy, dtheta] of the pose, + of the point.
            r_t = pose.matrix()[:2, :2].T
            return [np.array([[-1.0, 0.0, q[1]], [0.0, -1.0, -q[0]]]), r_t]

        return residual, jacobian

    for g in (builtin, python):
        g.add(diptych.Factor.prior("x0", poses[0], odo))
    for i, p in enumerate(poses):
        start = p.retract(rng.normal(0, 0.05, 3))
        builtin.insert(f"x{i}", start)
        python.insert(f"x{i}", start)
        if i:
            z = poses[i - 1].between(p).retract(rng.normal(0, 0.02, 3))
            for g in (builtin, python):
                g.add(diptych.Factor.between(f"x{i-1}", f"x{i}", z, odo))
        for j, l in landmarks.items():
            z = p.transform_to(l) + rng.normal(0, 0.05, 2)
            builtin.add(diptych.Factor.position(f"x{i}", f"l{j}", z, obs))
            residual, jac = position(z)
            python.add(diptych.CustomFactor([f"x{i}", f"l{j}"], residual, obs, jacobian=jac))
    for j, l in landmarks.items():
        start = l + rng.normal(0, 0.3, 2)
        builtin.insert(f"l{j}", start)
        python.insert(f"l{j}", start)
    return builtin, python, calls


def test_given_jacobians_are_used_and_give_the_builtin_optimum():
    builtin, python, calls = landmark_graphs()
    a = diptych.optimize(builtin)
    b = diptych.optimize(python)
    assert calls["jacobian"] > 0
    assert a.cost > 0
    assert_relative(b.cost, a.cost, 1e-9, "python position")
    assert b.iterations == a.iterations
    _, pa = a.values.array("point2")
    _, pb = b.values.array("point2")
    assert np.abs(pa - pb).max() < 1e-9


def test_a_wrong_jacobian_changes_the_solve():
    # A check that the given Jacobian is the one used: with its sign
    # flipped the first step goes the wrong way.
    builtin, _, _ = landmark_graphs()
    graph = diptych.Graph()
    graph.values = builtin.values
    for d in builtin.factors():
        if d["kind"] == "position2":
            z = d["measurement"]
            graph.add(diptych.CustomFactor(
                d["keys"],
                lambda v, z=z: v[0].transform_to(v[1]) - z,
                diptych.Noise.information(d["information"]),
                jacobian=lambda v: [np.zeros((2, 3)), -v[0].matrix()[:2, :2].T],
            ))
        elif d["kind"] == "prior2":
            graph.add(diptych.Factor.prior(d["keys"][0], d["measurement"],
                                           diptych.Noise.information(d["information"])))
        else:
            graph.add(builtin_factor(d))
    right = diptych.optimize(builtin, "gn", max_iterations=1)
    wrong = diptych.optimize(graph, "gn", max_iterations=1)
    assert wrong.cost > right.cost * 10


def test_a_kernel_on_a_python_factor_matches_the_same_kernel_on_the_builtin():
    source = diptych.datasets.load("pose2example")
    builtin, python = diptych.Graph(), diptych.Graph()
    builtin.values = source.values
    python.values = source.values
    for d in source.factors():
        builtin.add(builtin_factor(d, kernel="cauchy:0.5"))
        python.add(custom_between(d, kernel="cauchy:0.5"))
    a = diptych.optimize(builtin)
    b = diptych.optimize(python)
    assert builtin.factors()[0]["kernel"] == "cauchy:0.5"
    assert_relative(b.cost, a.cost, 1e-8, "cauchy")
    # The kernel changes the problem: its optimum is not the plain one.
    assert abs(a.cost - POSE2EXAMPLE_OPTIMUM) > 1e-3


def test_isam2_takes_python_factors_beside_builtin_ones():
    source = diptych.datasets.load("pose2example")
    isam = diptych.Isam2(exact=True)
    for i, (key, value, factors) in enumerate(incremental_order(source)):
        new = [custom_between(d) if j % 2 == 0 else builtin_factor(d)
               for j, d in enumerate(factors)]
        if i == 0:
            new.append(diptych.Factor.prior(key, value, diptych.Noise.sigmas([1e-3] * 3)))
        isam.update(new, diptych.Values({key: value}))
    for _ in range(5):
        isam.update()
    estimate = isam.estimate()
    # The prior on x0 adds (almost) nothing at the optimum.
    assert_relative(source.cost(estimate), POSE2EXAMPLE_OPTIMUM, 1e-6, "isam2 + python")


def test_an_exception_in_a_residual_reaches_the_caller():
    graph = diptych.Graph()
    graph.insert("x0", diptych.Pose2())
    noise = diptych.Noise.sigmas([1.0])

    def broken(values):
        raise ZeroDivisionError("from the residual")

    graph.add(diptych.CustomFactor(["x0"], broken, noise))
    with pytest.raises(ZeroDivisionError, match="from the residual"):
        diptych.optimize(graph)
    isam = diptych.Isam2()
    with pytest.raises(ZeroDivisionError):
        isam.update([diptych.CustomFactor(["x0"], broken, noise)],
                    diptych.Values({"x0": diptych.Pose2()}))
    # A failed update leaves the estimator as it was.
    assert isam.num_factors() == 0


def test_a_residual_of_the_wrong_size_is_a_value_error():
    graph = diptych.Graph()
    graph.insert("x0", diptych.Pose2())
    graph.add(diptych.CustomFactor(["x0"], lambda v: [1.0, 2.0], diptych.Noise.sigmas([1.0])))
    with pytest.raises(ValueError, match="vector of 1 numbers"):
        diptych.optimize(graph)


def test_a_custom_factor_on_a_missing_variable_is_a_solver_error():
    graph = diptych.Graph()
    graph.insert("x0", diptych.Pose2())
    graph.add(diptych.CustomFactor(["x0", "x1"], lambda v: [0.0], diptych.Noise.sigmas([1.0])))
    with pytest.raises(diptych.SolverError, match="x1"):
        diptych.optimize(graph)
