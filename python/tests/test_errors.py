"""Bad input raises typed exceptions with the command line's messages."""

import pytest

import diptych


def test_a_malformed_line_names_the_file_line_and_column():
    text = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 x 0 1 0 0 1 0 1\n"
    with pytest.raises(diptych.DatasetError) as info:
        diptych.datasets.read_graph_str(text, "g2o", name="bad.g2o")
    err = info.value
    assert str(err).startswith("bad.g2o:3:")
    assert "found x" in str(err)
    assert (err.file, err.line) == ("bad.g2o", 3)
    assert err.column > 0


def test_a_malformed_file_names_its_path(tmp_path):
    path = tmp_path / "bad.g2o"
    path.write_text("VERTEX_SE2 0 0 0\n")
    with pytest.raises(diptych.DatasetError) as info:
        diptych.datasets.read_graph(path)
    assert str(path) in str(info.value) and info.value.line == 1


def test_a_missing_file_or_name_is_a_dataset_error(tmp_path):
    with pytest.raises(diptych.DatasetError, match="neither a file"):
        diptych.datasets.load("no-such-dataset")
    missing = tmp_path / "missing.g2o"
    with pytest.raises(diptych.DatasetError) as info:
        diptych.datasets.read_graph(missing)
    assert str(missing) in str(info.value) and info.value.line is None
    with pytest.raises(diptych.DatasetError, match="unknown simulated world"):
        diptych.datasets.load_stream("sim:nowhere")
    with pytest.raises(diptych.DatasetError):
        diptych.datasets.load_stream("m3500")


def test_exceptions_form_a_hierarchy():
    for cls in (diptych.DatasetError, diptych.SolverError, diptych.EstimatorError):
        assert issubclass(cls, diptych.DiptychError)
    assert issubclass(diptych.DiptychError, Exception)


def test_bad_keys_noise_and_factors_are_value_errors():
    with pytest.raises(ValueError, match="key"):
        diptych.Values({"pose3": diptych.Pose2()})
    with pytest.raises(TypeError):
        diptych.Values({3: diptych.Pose2()})
    with pytest.raises(ValueError):
        diptych.Noise.sigmas([0.1, -1.0])
    with pytest.raises(ValueError):
        diptych.Noise.covariance([[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(ValueError, match="dimension"):
        diptych.Factor.between("x0", "x1", diptych.Pose2(), diptych.Noise.sigmas([1.0, 1.0]))
    with pytest.raises(ValueError, match="landmark key"):
        diptych.Factor.position("x0", "x1", [1.0, 2.0], diptych.Noise.sigmas([1.0, 1.0]))
    with pytest.raises(ValueError, match="unknown robust kernel"):
        diptych.Factor.prior("x0", diptych.Pose2(), diptych.Noise.sigmas([1.0] * 3), kernel="l7")
    with pytest.raises(ValueError, match="2 or 3"):
        diptych.Values({"l0": [1.0, 2.0, 3.0, 4.0]})


def test_a_factor_on_a_missing_variable_is_a_solver_error():
    graph = diptych.Graph()
    graph.insert("x0", diptych.Pose2())
    noise = diptych.Noise.sigmas([0.1, 0.1, 0.1])
    graph.add(diptych.Factor.between("x0", "x9", diptych.Pose2(), noise))
    with pytest.raises(diptych.SolverError, match="x9"):
        diptych.optimize(graph)


def test_a_non_finite_measurement_is_a_solver_error():
    graph = diptych.Graph()
    graph.insert("x0", diptych.Pose2())
    graph.insert("x1", diptych.Pose2())
    noise = diptych.Noise.sigmas([0.1, 0.1, 0.1])
    graph.add(diptych.Factor.between("x0", "x1", diptych.Pose2(float("nan"), 0, 0), noise))
    with pytest.raises(diptych.SolverError):
        diptych.optimize(graph)
