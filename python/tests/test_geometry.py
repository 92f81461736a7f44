"""Poses: group operations against their matrices."""

import numpy as np
import pytest

import diptych


def test_pose2_compose_inverse_log_exp_agree_with_matrices():
    a = diptych.Pose2(1.0, -2.0, 0.4)
    b = diptych.Pose2(-0.5, 3.0, -2.9)
    assert (a * b).matrix() == pytest.approx(a.matrix() @ b.matrix())
    assert a.inverse().matrix() == pytest.approx(np.linalg.inv(a.matrix()))
    assert a.between(b).matrix() == pytest.approx(np.linalg.inv(a.matrix()) @ b.matrix())
    xi = np.array([0.3, -0.2, 1.1])
    assert diptych.Pose2.exp(xi).log() == pytest.approx(xi)
    assert a.retract(xi) == a * diptych.Pose2.exp(xi)
    assert a.local(a.retract(xi)) == pytest.approx(xi)
    assert diptych.Pose2.from_matrix(a.matrix()).to_array() == pytest.approx(a.to_array())
    p = np.array([0.7, -1.3])
    assert a.transform_to(a.transform_from(p)) == pytest.approx(p)
    assert a.transform_from(p) == pytest.approx((a.matrix() @ np.append(p, 1.0))[:2])


def test_pose3_compose_inverse_log_exp_agree_with_matrices():
    a = diptych.Pose3.from_rpy(1.0, 2.0, -0.5, 0.1, -0.4, 2.0)
    b = diptych.Pose3([0.3, -1.0, 4.0], [0.1, 0.2, -0.3, 0.9])
    assert (a * b).matrix() == pytest.approx(a.matrix() @ b.matrix())
    assert a.inverse().matrix() == pytest.approx(np.linalg.inv(a.matrix()))
    xi = np.array([0.2, -0.1, 0.4, 1.0, 2.0, -0.5])
    assert diptych.Pose3.exp(xi).log() == pytest.approx(xi)
    assert a.local(a.retract(xi)) == pytest.approx(xi)
    assert np.linalg.norm(b.quaternion) == pytest.approx(1.0)
    assert diptych.Pose3.from_matrix(a.matrix()).matrix() == pytest.approx(a.matrix())
    r = a.rotation_matrix()
    assert r @ r.T == pytest.approx(np.eye(3))
    assert a.to_array()[:3] == pytest.approx(a.translation)


def test_bad_pose_input_is_a_value_error():
    with pytest.raises(ValueError, match="quaternion"):
        diptych.Pose3([0, 0, 0], [0, 0, 0, 0])
    with pytest.raises(ValueError, match="3 numbers"):
        diptych.Pose2.exp([1.0, 2.0])
