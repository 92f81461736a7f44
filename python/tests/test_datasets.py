"""Datasets: embedded names, files in every format, writing, streams."""

import numpy as np
import pytest

import diptych


def test_embedded_names_list_graphs_and_streams():
    names = {d["name"]: d["kind"] for d in diptych.datasets.names()}
    assert names["m3500"] == "graph" and names["sphere2500"] == "graph"
    assert "stream" in names.values()
    laser = [d["name"] for d in diptych.datasets.names() if d["kind"] == "laser log"]
    assert laser == ["intel"]


def test_m3500_has_its_variables_factors_and_arrays(m3500):
    assert m3500.num_variables() == 3500 and m3500.num_factors() == 5453
    edges = m3500.factor_arrays("between2")
    assert edges["keys"].shape == (5453, 2) and edges["keys"].dtype == np.uint64
    assert edges["measurement"].shape == (5453, 3)
    assert edges["information"].shape == (5453, 3, 3)
    first = m3500.factors()[0]
    assert first["kind"] == "between2" and first["keys"] == ["x0", "x1"]
    assert first["line"] is not None
    assert edges["measurement"][0] == pytest.approx(first["measurement"].to_array())
    assert edges["information"][0] == pytest.approx(first["information"])


def test_a_3d_graph_reads_as_pose3_rows():
    garage = diptych.datasets.load("garage")
    ids, rows = garage.values.array("pose3")
    assert rows.shape[1] == 7 and len(ids) == garage.num_variables()
    assert np.linalg.norm(rows[:, 3:], axis=1) == pytest.approx(np.ones(len(ids)))


@pytest.mark.parametrize("fmt,suffix", [("g2o", ".g2o"), ("toro", ".graph")])
def test_write_then_read_gives_the_same_optimum(tmp_path, fmt, suffix):
    graph = diptych.datasets.load("pose2example")
    path = tmp_path / f"copy{suffix}"
    diptych.datasets.write_graph(graph, path)
    again = diptych.datasets.read_graph(path)
    assert again.num_factors() == graph.num_factors()
    assert diptych.optimize(again).cost == pytest.approx(diptych.optimize(graph).cost, rel=1e-6)
    g2o = diptych.datasets.read_g2o(path) if fmt == "g2o" else None
    if g2o is not None:
        assert g2o.num_variables() == graph.num_variables()


def test_a_graph_built_in_python_round_trips_through_g2o(tmp_path):
    graph = diptych.Graph()
    noise = diptych.Noise.sigmas([0.1, 0.1, 0.05])
    graph.insert("x0", diptych.Pose2())
    graph.insert("x1", diptych.Pose2(1.0, 0.0, 0.1))
    graph.add(diptych.Factor.between("x0", "x1", diptych.Pose2(1.0, 0.1, 0.0), noise))
    path = tmp_path / "two.g2o"
    diptych.datasets.write_g2o(graph, path)
    text = path.read_text()
    assert text.count("VERTEX_SE2") == 2 and text.count("EDGE_SE2") == 1
    again = diptych.datasets.read_graph_str(text, "g2o")
    assert again.factors()[0]["information"] == pytest.approx(noise.information_matrix())


def test_a_graph_with_python_factors_is_not_written(tmp_path):
    graph = diptych.Graph()
    graph.insert("x0", diptych.Pose2())
    graph.add(diptych.CustomFactor(["x0"], lambda v: [0.0], diptych.Noise.sigmas([1.0])))
    path = tmp_path / "no.g2o"
    with pytest.raises(diptych.DatasetError, match="no place"):
        diptych.datasets.write_graph(graph, path)
    assert not path.exists()


def test_streams_simulate_with_their_seed_and_load_by_name():
    a = diptych.datasets.simulate("loop", seed=4)
    b = diptych.datasets.load_stream("sim:loop", seed=4)
    assert a.to_json() == b.to_json()
    assert len(a) == 343
    c = diptych.datasets.simulate("loop", seed=5)
    assert c.to_json() != a.to_json()
    step = a.step(0)
    assert set(step) >= {"time", "controls", "observations", "looked"}
    truth = a.truth()
    assert len(truth["poses"]) == len(a) + 1
    again = diptych.Stream.from_json(a.to_json())
    assert again.to_json() == a.to_json()
    graph = a.to_graph()
    assert graph.num_variables() > len(a)


def test_a_stream_file_round_trips(tmp_path):
    stream = diptych.datasets.simulate("figure8", seed=2)
    path = tmp_path / "s.json"
    stream.write(path)
    again = diptych.datasets.load_stream(str(path))
    assert again.to_json() == stream.to_json()
    assert diptych.datasets.load_stream(str(path), steps=10).__len__() == 10
