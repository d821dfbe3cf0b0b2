"""Rotation conversions on hand-computed rotations, every branch of the quaternion extraction, and the rules'
boundaries (the sign convention, the tiny-angle guards, Euler order checks, the side-approach cone)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from steer_common.rotations import (
    approach_side,
    axis_angle_to_matrix,
    euler_to_matrix,
    matrix_to_axis_angle,
    matrix_to_quat,
    quat_multiply,
    quat_to_axis_angle,
    quat_to_matrix,
    quat_wxyz_to_xyzw,
    quat_xyzw_to_wxyz,
    rot6d_to_matrix,
)

S = math.sqrt(0.5)
RX90 = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
RY90 = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
RZ90 = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])


def _random_quats(n: int, seed: int, dominant: int) -> np.ndarray:
    """Unit xyzw quaternions with ``w >= 0`` whose component ``dominant`` (0-3 = x, y, z, w) is the largest,
    so :func:`matrix_to_quat` takes that component's branch, and whose other components are all non-zero."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.1, 0.4, (n, 4)) * rng.choice([-1.0, 1.0], (n, 4))
    q[:, dominant] = rng.uniform(0.8, 1.0, n)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q * np.where(q[:, 3:4] < 0, -1.0, 1.0)


def test_quaternion_reordering_both_ways():
    q = np.array([[1.0, 2, 3, 4], [5, 6, 7, 8]])
    np.testing.assert_array_equal(quat_xyzw_to_wxyz(q), [[4, 1, 2, 3], [8, 5, 6, 7]])
    np.testing.assert_array_equal(quat_wxyz_to_xyzw(q), [[2, 3, 4, 1], [6, 7, 8, 5]])
    np.testing.assert_array_equal(quat_wxyz_to_xyzw([4.0, 1, 2, 3]), [1, 2, 3, 4])
    np.testing.assert_array_equal(quat_xyzw_to_wxyz([1.0, 2, 3, 4]), [4, 1, 2, 3])
    q3 = np.arange(24.0).reshape(2, 3, 4)  # leading dimensions kept
    np.testing.assert_array_equal(quat_wxyz_to_xyzw(quat_xyzw_to_wxyz(q3)), q3)
    assert quat_xyzw_to_wxyz(q3).shape == (2, 3, 4) and quat_xyzw_to_wxyz(q3)[1, 2, 0] == 23


# float32 input (as the simulator and datasets hand it over) is converted in float64
_F32_CASES = [
    (quat_to_matrix, _random_quats(4, 21, 3)),
    (matrix_to_quat, quat_to_matrix(_random_quats(4, 22, 0))),
    (axis_angle_to_matrix, np.array([[0.3, -1.1, 0.7], [2.0, 0.5, 0.1]])),
    (quat_to_axis_angle, _random_quats(4, 23, 1)),
    (euler_to_matrix, np.array([[0.3, -1.1, 0.7], [2.0, 0.5, 0.1]])),
    (rot6d_to_matrix, np.array([[0.3, -1.1, 0.7, 2.0, 0.5, 0.1]])),
]


@pytest.mark.parametrize("fn,x", _F32_CASES, ids=[f.__name__ for f, _ in _F32_CASES])
def test_float32_input_is_converted_in_float64(fn, x):
    x32 = x.astype(np.float32)
    out = fn(x32)
    assert out.dtype == np.float64
    np.testing.assert_allclose(out, fn(x32.astype(np.float64)), rtol=0, atol=1e-14)


def test_float32_products_are_float64():
    a, b = _random_quats(3, 31, 3).astype(np.float32), _random_quats(3, 32, 2).astype(np.float32)
    out = quat_multiply(a, b)
    assert out.dtype == np.float64
    np.testing.assert_allclose(out, quat_multiply(a.astype(np.float64), b.astype(np.float64)), atol=1e-14)


@pytest.mark.parametrize(
    "q,m",
    [
        ([S, 0, 0, S], RX90),
        ([0, S, 0, S], RY90),
        ([0, 0, S, S], RZ90),
        ([0, 0, 0, 1], np.eye(3)),
        ([1, 0, 0, 0], np.diag([1.0, -1, -1])),
    ],
)
def test_quat_to_matrix_of_known_rotations(q, m):
    np.testing.assert_allclose(quat_to_matrix(q), m, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(3.0 * np.asarray(q)), m, atol=1e-12)  # normalized first


def test_quat_to_matrix_every_entry_on_a_general_rotation():
    # 120 degrees about (1, 1, 1)/sqrt(3): the axes cycle x -> y -> z -> x
    q = [0.5, 0.5, 0.5, 0.5]
    np.testing.assert_allclose(quat_to_matrix(q), [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-12)
    q = _random_quats(6, 0, 3)
    m = quat_to_matrix(q.reshape(2, 3, 4))
    assert m.shape == (2, 3, 3, 3)
    np.testing.assert_allclose(m.reshape(6, 3, 3), axis_angle_to_matrix(quat_to_axis_angle(q)), atol=1e-12)


@pytest.mark.parametrize("dominant", [3, 0, 1, 2])  # Shepperd's four branches: w, x, y, z largest
def test_matrix_to_quat_round_trips_through_every_branch(dominant):
    q = _random_quats(20, dominant, dominant)
    back = matrix_to_quat(quat_to_matrix(q))
    np.testing.assert_allclose(back, q, atol=1e-12)


@pytest.mark.parametrize(
    "m,q",
    [
        (np.eye(3), [0, 0, 0, 1]),
        (np.diag([1.0, -1, -1]), [1, 0, 0, 0]),  # w = 0 exactly: left as is, not flipped
        (np.diag([-1.0, 1, -1]), [0, 1, 0, 0]),
        (np.diag([-1.0, -1, 1]), [0, 0, 1, 0]),
        (RZ90, [0, 0, S, S]),
    ],
)
def test_matrix_to_quat_of_known_rotations(m, q):
    np.testing.assert_allclose(matrix_to_quat(m), q, atol=1e-12)


def test_matrix_to_quat_keeps_w_non_negative_and_the_batch_shape():
    q = _random_quats(6, 7, 0)
    m = quat_to_matrix(-q).reshape(3, 2, 3, 3)  # -q is the same rotation
    out = matrix_to_quat(m)
    assert out.shape == (3, 2, 4)
    np.testing.assert_allclose(out.reshape(6, 4), q, atol=1e-12)
    assert (out[..., 3] >= 0).all()


def test_axis_angle_to_matrix_known_and_tiny():
    np.testing.assert_allclose(axis_angle_to_matrix([0, 0, np.pi / 2]), RZ90, atol=1e-12)
    np.testing.assert_allclose(axis_angle_to_matrix([np.pi / 2, 0, 0]), RX90, atol=1e-12)
    np.testing.assert_allclose(axis_angle_to_matrix([0, -np.pi / 2, 0]), RY90.T, atol=1e-12)
    np.testing.assert_allclose(axis_angle_to_matrix([0.0, 0, 0]), np.eye(3), atol=0)
    batch = axis_angle_to_matrix(np.zeros((2, 5, 3)))
    assert batch.shape == (2, 5, 3, 3) and np.isfinite(batch).all()
    # a 1e-7 rad turn is kept (above the 1e-12 guard)
    np.testing.assert_allclose(axis_angle_to_matrix([0, 0, 1e-7])[1, 0], 1e-7, rtol=1e-6)


def test_axis_angle_conversions_round_trip_with_angles_up_to_pi():
    rng = np.random.default_rng(3)
    axis = rng.standard_normal((50, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0.01, np.pi - 0.01, (50, 1))
    v = axis * angle
    np.testing.assert_allclose(matrix_to_axis_angle(axis_angle_to_matrix(v)), v, atol=1e-9)


def test_quat_to_axis_angle_sign_and_edge_cases():
    np.testing.assert_allclose(quat_to_axis_angle([0, 0, S, S]), [0, 0, np.pi / 2], atol=1e-12)
    np.testing.assert_allclose(quat_to_axis_angle([0, 0, -S, -S]), [0, 0, np.pi / 2], atol=1e-12)  # -q
    np.testing.assert_allclose(quat_to_axis_angle([0, 0, 2 * S, 2 * S]), [0, 0, np.pi / 2], atol=1e-12)
    np.testing.assert_allclose(quat_to_axis_angle([1.0, 0, 0, 0]), [np.pi, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(quat_to_axis_angle([0.0, 0, 0, 1]), [0, 0, 0])
    np.testing.assert_array_equal(quat_to_axis_angle([0.0, 0, 0, -1]), [0, 0, 0])
    tiny = quat_to_axis_angle([0, 5e-8, 0, 1])  # half-angle sine above the 1e-12 guard
    np.testing.assert_allclose(tiny, [0, 1e-7, 0], rtol=1e-6)


def test_euler_extrinsic_and_intrinsic_orders():
    a, b, c = 0.3, -0.7, 1.1
    rx, ry, rz = (axis_angle_to_matrix(np.eye(3)[i] * t) for i, t in enumerate((a, b, c)))
    np.testing.assert_allclose(euler_to_matrix([a, b, c], "xyz"), rz @ ry @ rx, atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix([a, b, c], "XYZ"), rx @ ry @ rz, atol=1e-12)
    rz_a, rx_c = axis_angle_to_matrix([0, 0, a]), axis_angle_to_matrix([c, 0, 0])
    np.testing.assert_allclose(euler_to_matrix([a, b, c], "zyx"), rx_c @ ry @ rz_a, atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix([[a, b, c]] * 4, "xyz")[3], rz @ ry @ rx, atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix([a, b, c]), rz @ ry @ rx, atol=1e-12)  # default: extrinsic xyz
    np.testing.assert_allclose(euler_to_matrix([np.pi / 2, 0, 0]), RX90, atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix([0, np.pi / 2, 0]), RY90, atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix([0, 0, np.pi / 2]), RZ90, atol=1e-12)


@pytest.mark.parametrize("order", ["xy", "xyzx", "xyw", "xYz", "XYz", "abc"])
def test_euler_rejects_bad_orders(order):
    with pytest.raises(ValueError, match="Euler order must be three of x/y/z, all lower or all upper case"):
        euler_to_matrix([0.1, 0.2, 0.3], order)


def test_euler_accepts_repeated_axes():
    np.testing.assert_allclose(
        euler_to_matrix([0.2, 0.5, 0.3], "zxz"),
        axis_angle_to_matrix([0, 0, 0.3])
        @ axis_angle_to_matrix([0.5, 0, 0])
        @ axis_angle_to_matrix([0, 0, 0.2]),
        atol=1e-12,
    )


def test_rot6d_gram_schmidt():
    # unnormalized, non-orthogonal columns: b1 along a1, b2 the rest of a2, b3 = b1 x b2
    np.testing.assert_allclose(rot6d_to_matrix([2.0, 0, 0, 1, 3, 0]), np.eye(3), atol=1e-12)
    # b1 = y, b2 = -z (a2 less its y part), b3 = y x -z = -x
    np.testing.assert_allclose(
        rot6d_to_matrix([0, 0.5, 0, 0, 2, -4]), [[0, 0, -1], [1, 0, 0], [0, -1, 0]], atol=1e-12
    )
    m = axis_angle_to_matrix(np.array([[0.3, -0.4, 1.2], [2.0, 0.1, -0.5]]))
    r6 = np.concatenate([m[..., :, 0] * 3.0, m[..., :, 1] + 0.5 * m[..., :, 0]], axis=-1)
    np.testing.assert_allclose(rot6d_to_matrix(r6), m, atol=1e-12)


def test_quat_multiply_composes_rotations_b_first():
    a, b = _random_quats(30, 11, 3), _random_quats(30, 12, 0)
    np.testing.assert_allclose(
        quat_to_matrix(quat_multiply(a, b)), quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-12
    )
    # z90 after x90 (hand-computed): (0.5, 0.5, 0.5, 0.5)
    np.testing.assert_allclose(quat_multiply([0, 0, S, S], [S, 0, 0, S]), [0.5, 0.5, 0.5, 0.5], atol=1e-12)
    np.testing.assert_allclose(quat_multiply([0, 0, 0, 1.0], [1.0, 2, 3, 4]), [1, 2, 3, 4])


# ---------------------------------------------------------------------- approach_side's cone and guards
@pytest.mark.parametrize(
    "approach,left_axis,min_cos,side",
    [
        ((0, -1, 0), (0, 1, 0), 0.5, "left"),  # against the left axis: from the left
        ((0, 1, 0), (0, 1, 0), 0.5, "right"),
        ((1, 0, 0), (0, 1, 0), 0.5, None),  # straight ahead
        ((4, -3, 0), (0, 1, 0), 0.6, "left"),  # cos exactly -0.6: on the cone's edge counts
        ((4, 3, 0), (0, 1, 0), 0.6, "right"),  # cos exactly 0.6
        ((4, -3.01, 0), (0, 1, 0), 0.6, "left"),
        ((4, -2.99, 0), (0, 1, 0), 0.6, None),  # just outside
        ((4, 2.99, 0), (0, 1, 0), 0.6, None),
        ((4, -3, 0), (0, 1, 0), None, "left"),  # default cone (cos 0.5): -0.6 is inside it
        ((0.9165, -0.4, 0), (0, 1, 0), None, None),  # cos -0.4: outside the default cone
        ((0.9165, 0.4, 0), (0, 1, 0), None, None),
        ((0, -1, -5), (0, 1, 0), 0.5, "left"),  # tilted down: only the horizontal part counts
        ((0, -1, 0), (0, 2, 7), 0.5, "left"),  # a non-unit left axis out of the plane
        ((-1, 0, 0), (1, 0, 0), 0.5, "left"),
        ((-3, -4, 0), (-1, 0, 0), 0.6, "right"),  # both coordinates enter the cosine
        ((-3, -4, 0), (0, -1, 0), 0.8, "right"),
        ((0, -2e-6, -1), (0, 1, 0), 0.5, "left"),  # horizontal part 2e-6: still judged
        ((0, -5e-7, -1), (0, 1, 0), 0.5, None),  # top-down
        ((0, -1e-6, -1), (0, 1, 0), 0.5, "left"),  # exactly at the 1e-6 guard: still judged
        ((0, -1, 0), (0, 1e-9, 1), 0.5, "left"),  # exactly at the 1e-9 guard
        ((0, -1, 0), (0, 2e-9, 1), 0.5, "left"),
        ((0, -1, 0), (0, 5e-10, 1), 0.5, None),  # the left axis has no horizontal part
        ((0, 0, -1), (0, 0, 1), 0.5, None),
    ],
)
def test_approach_side_boundaries(approach, left_axis, min_cos, side):
    if min_cos is None:
        assert approach_side(approach, left_axis) == side
    else:
        assert approach_side(approach, left_axis, min_cos) == side


def test_approach_side_default_left_axis_is_y():
    assert approach_side((0.1, -1, 0)) == "left" and approach_side((0.1, 1, 0)) == "right"
    assert approach_side((1, 0.1, 0)) is None
