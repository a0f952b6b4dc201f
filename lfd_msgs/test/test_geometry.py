"""Pose and quaternion helpers against known answers."""
import numpy as np

from lfd_data import geometry as g


def test_compose_inverse_and_relative():
    rng = np.random.default_rng(1)
    a = np.r_[rng.normal(size=3), g.quat_normalize(rng.normal(size=4))]
    b = np.r_[rng.normal(size=3), g.quat_normalize(rng.normal(size=4))]
    ab = g.pose_compose(a, b)
    assert np.allclose(g.pose_to_matrix(ab), g.pose_to_matrix(a) @ g.pose_to_matrix(b))
    assert np.allclose(g.pose_to_matrix(g.pose_compose(a, g.pose_inverse(a))), np.eye(4))
    assert np.allclose(g.pose_compose(a, g.pose_relative(a, b)), b)
    assert np.allclose(g.matrix_to_pose(g.pose_to_matrix(a))[:3], a[:3])
    assert np.isclose(g.quat_angle(g.matrix_to_pose(g.pose_to_matrix(a))[3:], a[3:]), 0, atol=1e-6)


def test_known_rotation():
    q = np.array([0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])  # 90 deg about z
    assert np.allclose(g.quat_rotate(q, [1, 0, 0]), [0, 1, 0])
    assert np.isclose(np.degrees(g.quat_angle(q, g.IDENTITY_QUAT)), 90)
    assert np.isclose(g.quat_angle(q, -q), 0, atol=1e-7)
    assert np.allclose(g.quat_exp(g.quat_log(q)), q)
    assert np.allclose(g.point_in_frame(np.r_[1, 0, 0, q], [1, 1, 0]), [1, 0, 0])


def test_sign_continuity():
    q = g.quat_normalize(np.array([[0, 0, 0.1, 1], [0, 0, -0.1, -1], [0, 0, 0.2, 1]], float))
    c = g.quat_make_continuous(q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=1) > 0)
