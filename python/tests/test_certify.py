"""Certification after SE-Sync from Python: what `diptych certify` gives on
the embedded graphs (tests/cli.rs: tinygrid3d certified from every start,
pose2example certified and re-certified from its own optimum, landmarks and
disconnected graphs refused), under the names of its JSON."""

import numpy as np
import pytest

import diptych
from conftest import assert_relative, assert_runs_beside

# SE-Sync costs (no 1/2, isotropic weights) of the certified optima, as
# `diptych certify <name> --json` prints them.
TINYGRID3D_COST = 18.5193664213041
POSE2EXAMPLE_COST = 1.82991221465543

# The fields of `diptych certify --json` but its loading time.
CLI_FIELDS = {
    "dataset", "method", "init", "dimension", "poses", "measurements", "status", "cost",
    "relaxation_value", "lower_bound", "relative_suboptimality_bound",
    "lambda_min_lower_bound", "lambda_min_estimate", "rank", "iterations", "init_s",
    "optimisation_s", "verification_s",
}


@pytest.mark.parametrize("init", ["file", "odometry", "chordal", "random"])
def test_tinygrid3d_is_certified_from_every_start(init):
    r = diptych.certify(diptych.datasets.load("tinygrid3d"), init=init)
    assert r["certified"] is True and r["status"] == "certified"
    assert (r["method"], r["init"]) == ("staircase", init)
    assert (r["dimension"], r["poses"]) == (3, 9)
    assert r["lower_bound"] <= r["cost"] <= r["lower_bound"] * (1 + 1e-4)
    assert r["relative_suboptimality_bound"] <= 1e-4
    assert r["lambda_min_lower_bound"] < 0
    assert r["rank"] >= 3
    assert_relative(r["cost"], TINYGRID3D_COST, 1e-9, init)


def test_the_result_has_the_command_lines_fields_and_the_certified_values():
    graph = diptych.datasets.load("pose2example")
    r = diptych.certify(graph)
    assert set(r) == CLI_FIELDS | {"certified", "values"}
    assert r["dataset"] == "pose2example" and r["init"] == "chordal"
    assert (r["dimension"], r["poses"], r["measurements"], r["rank"]) == (2, 11, 12, 2)
    assert r["certified"]
    assert_relative(r["cost"], POSE2EXAMPLE_COST, 1e-9, "pose2example")
    assert min(r["init_s"], r["optimisation_s"], r["verification_s"]) >= 0
    ids, poses = r["values"].array("pose2")
    assert poses.shape == (11, 3)
    # Moved rigidly so that the first pose keeps the graph's value.
    first, start = r["values"][f"x{ids[0]}"], graph.values[f"x{ids[0]}"]
    np.testing.assert_allclose(first.to_array(), start.to_array(), atol=1e-12)


def test_recertifying_from_the_certified_values_starts_at_the_optimum():
    graph = diptych.datasets.load("pose2example")
    first = diptych.certify(graph)
    again = diptych.certify(graph, first["values"])
    assert again["init"] == "file" and again["certified"]
    assert_relative(again["cost"], first["cost"], 1e-6, "re-certified")


def test_bad_input_raises_the_command_lines_errors():
    with pytest.raises(diptych.SolverError, match="SE-Sync certifies pose graphs only"):
        diptych.certify(diptych.datasets.load("victoria-park"))
    text = (
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 2 2 0 0\nVERTEX_SE2 3 3 0 0\n"
        "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 2 3 1 0 0 1 0 0 1 0 1\n"
    )
    with pytest.raises(diptych.SolverError, match="2 connected components"):
        diptych.certify(diptych.datasets.read_graph_str(text, "g2o"))
    graph = diptych.datasets.load("pose2example")
    with pytest.raises(ValueError, match="feature `sdp`"):
        diptych.certify(graph, method="sdp")
    with pytest.raises(ValueError, match="staircase"):
        diptych.certify(graph, method="newton")
    with pytest.raises(ValueError, match="chordal"):
        diptych.certify(graph, init="best")
    noise = diptych.Noise.sigmas([0.1, 0.1, 0.05])
    z = diptych.Pose2(1.0, 0.0, 0.0)
    graph.add(diptych.CustomFactor(["x0", "x1"], lambda v: z.local(v[0].between(v[1])), noise))
    with pytest.raises(diptych.SolverError, match="pose graphs only"):
        diptych.certify(graph)


def test_another_thread_runs_while_a_graph_is_certified():
    graph = diptych.datasets.load("intel")
    results = []

    def certify():
        results.append(diptych.certify(graph))

    assert_runs_beside(certify)
    assert all(r["certified"] for r in results)
