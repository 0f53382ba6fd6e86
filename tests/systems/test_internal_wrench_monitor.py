"""InternalWrenchMonitor and its functions against hand-made wrenches."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.internal_wrench_monitor import (
    InternalWrenchMonitor,
    force_torque_norms,
    grasp_line_directions,
    grasp_pairs,
    internal_projector,
    internal_wrench,
    tension_matrix,
)
from coopdrake.systems.static_allocation import allocate_wrench

BEAM = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
TRIANGLE = np.array(
    [[0.4, 0.0, 0.0], [-0.2, 0.3464101615, 0.0], [-0.2, -0.3464101615, 0.0]]
)


def squeeze(p_OGs_O, magnitude: float) -> np.ndarray:
    """Each arm pushes toward the centroid with ``magnitude`` N: no resultant."""
    centroid = p_OGs_O.mean(axis=0)
    h = np.zeros(6 * len(p_OGs_O))
    for i, p in enumerate(p_OGs_O):
        direction = (centroid - p) / np.linalg.norm(centroid - p)
        h[6 * i : 6 * i + 3] = magnitude * direction
    return h


def test_pairs_are_in_the_documented_order():
    assert grasp_pairs(3) == [(0, 1), (0, 2), (1, 2)]


def test_pulling_apart_is_a_positive_tension_and_squeezing_negative():
    pull = np.r_[0, -2.0, 0, 0, 0, 0, 0, 2.0, 0, 0, 0, 0]  # 2 N outward each
    assert tension_matrix(BEAM) @ pull == pytest.approx([2.0])
    assert tension_matrix(BEAM) @ -pull == pytest.approx([-2.0])


def test_the_weight_shared_any_way_has_no_tension():
    F_O = [0.0, 0.0, 33.4, 0.0, 0.0, 0.0]
    for beta in ([0.5, 0.5], [0.7, 0.3]):
        h = allocate_wrench(F_O, BEAM, beta)
        assert tension_matrix(BEAM) @ h == pytest.approx([0.0], abs=1e-12)


def test_zero_offset_allocations_have_no_internal_wrench_and_offsets_do():
    F_O = np.array([0.0, 0.0, 33.4, 0.0, 0.0, 0.0])
    h_even = allocate_wrench(F_O, BEAM, [0.5, 0.5])
    np.testing.assert_allclose(internal_wrench(h_even, BEAM), 0.0, atol=1e-12)
    h_offset = allocate_wrench(F_O, BEAM, [0.7, 0.3])
    force, torque = force_torque_norms(internal_wrench(h_offset, BEAM))
    # f_z moves by 22.591 - 16.702 N between the arms: sqrt(2) * 5.889 N.
    assert force == pytest.approx(np.sqrt(2) * (22.5906 - 16.7015), rel=1e-4)
    assert torque > 1.0


@given(st.lists(st.floats(-50, 50), min_size=18, max_size=18))
def test_projectors_remove_only_what_the_object_does_not_feel(values):
    h = np.asarray(values)
    G = grasp_matrix(TRIANGLE)
    for A in (None, np.linalg.pinv(G)):
        P = internal_projector(TRIANGLE, A)
        np.testing.assert_allclose(G @ (P @ h), 0.0, atol=1e-9)
        np.testing.assert_allclose(P @ P, P, atol=1e-9)  # a projection


def test_a_pure_squeeze_is_all_internal_for_both_references():
    h = squeeze(TRIANGLE, 5.0)
    np.testing.assert_allclose(internal_wrench(h, TRIANGLE), h, atol=1e-9)
    pinv = np.linalg.pinv(grasp_matrix(TRIANGLE))
    np.testing.assert_allclose(internal_wrench(h, TRIANGLE, pinv), h, atol=1e-9)
    assert tension_matrix(TRIANGLE) @ h == pytest.approx([-5 * np.cos(np.pi / 6)] * 3)


def test_the_two_references_agree_on_the_beam_and_not_off_center():
    F_O = [0.0, 0.0, 33.4, 0.0, 0.0, 0.0]
    h = allocate_wrench(F_O, BEAM, [0.7, 0.3])
    pinv = np.linalg.pinv(grasp_matrix(BEAM))  # = A* when O is the midpoint
    np.testing.assert_allclose(
        internal_wrench(h, BEAM), internal_wrench(h, BEAM, pinv), atol=1e-12
    )
    # O at a quarter of the grasp line: A* carries 3/4 of the weight on
    # grasp 1 with no internal wrench; the Moore-Penrose split does not.
    off_center = np.array([[0.0, -0.2, 0.0], [0.0, 0.6, 0.0]])
    h = allocate_wrench(F_O, off_center, [0.75, 0.25])
    np.testing.assert_allclose(internal_wrench(h, off_center), 0.0, atol=1e-12)
    pinv = np.linalg.pinv(grasp_matrix(off_center))
    assert force_torque_norms(internal_wrench(h, off_center, pinv))[0] > 1.0


def test_no_zero_offset_shares_is_named():
    with pytest.raises(ValueError, match="convex hull"):
        internal_projector([[0.0, 0.1, 0.0], [0.0, 0.5, 0.0]])


def test_the_system_outputs_the_functions():
    dut = InternalWrenchMonitor(TRIANGLE)
    context = dut.CreateDefaultContext()
    h = squeeze(TRIANGLE, 3.0) + np.arange(18) * 0.1
    dut.get_input_port_arm_wrenches().FixValue(context, h)
    np.testing.assert_allclose(
        dut.get_output_port_grasp_line_tensions().Eval(context),
        tension_matrix(TRIANGLE) @ h,
    )
    h_int = internal_wrench(h, TRIANGLE)
    np.testing.assert_allclose(
        dut.get_output_port_internal_wrench().Eval(context), h_int
    )
    np.testing.assert_allclose(
        dut.get_output_port_internal_wrench_pinv().Eval(context),
        internal_wrench(h, TRIANGLE, np.linalg.pinv(grasp_matrix(TRIANGLE))),
    )
    np.testing.assert_allclose(
        dut.get_output_port_internal_wrench_norms().Eval(context),
        force_torque_norms(h_int),
    )


def test_the_system_s_decompositions_against_plain_formulas_off_center():
    # Three grasps around an off-center O (z = 0 plane), a wrench with every
    # component: each output against a formula written out here.
    p = np.array([[0.5, 0.1, 0.0], [-0.2, 0.35, 0.0], [-0.15, -0.3, 0.0]])
    h = np.array(
        [1.0, -2.0, 12.0, 0.3, -0.4, 0.1, -0.5, 1.5, 9.0, 0.2, 0.6, -0.3,
         2.5, 0.7, 8.0, -0.1, 0.05, 0.4]
    )  # fmt: skip
    G = np.zeros((6, 18))
    for i, p_i in enumerate(p):
        G[:3, 6 * i : 6 * i + 3] = np.eye(3)
        G[3:, 6 * i : 6 * i + 3] = np.cross(p_i, np.eye(3)).T  # t += p_i x f_i
        G[3:, 6 * i + 3 : 6 * i + 6] = np.eye(3)
    h_o = G @ h
    # Moore-Penrose: the orthogonal projection onto G's null space.
    expected_pinv = h - G.T @ np.linalg.solve(G @ G.T, h_o)
    # Zero offset: the shares with sum beta_i p_i = 0 (barycentric here),
    # and eq. (6)'s weighted inverse G^+(beta) = W G^T (G W G^T)^-1, W the
    # block diagonal of beta_i I_6.
    beta = np.linalg.solve(np.vstack([p[:, :2].T, np.ones(3)]), [0.0, 0.0, 1.0])
    assert (beta > 0).all() and not np.allclose(beta, 1 / 3)
    W = np.kron(np.diag(beta), np.eye(6))
    expected = h - W @ G.T @ np.linalg.solve(G @ W @ G.T, h_o)

    monitor = InternalWrenchMonitor(p)
    context = monitor.CreateDefaultContext()
    monitor.get_input_port_arm_wrenches().FixValue(context, h)
    internal = monitor.get_output_port_internal_wrench().Eval(context)
    internal_pinv = monitor.get_output_port_internal_wrench_pinv().Eval(context)
    np.testing.assert_allclose(internal, expected, atol=1e-12)
    np.testing.assert_allclose(internal_pinv, expected_pinv, atol=1e-12)
    assert np.abs(internal - internal_pinv).max() > 0.1  # they differ here
    forces = np.linalg.norm(expected.reshape(3, 2, 3)[:, 0].ravel())
    torques = np.linalg.norm(expected.reshape(3, 2, 3)[:, 1].ravel())
    np.testing.assert_allclose(
        monitor.get_output_port_internal_wrench_norms().Eval(context),
        [forces, torques], rtol=1e-12,
    )  # fmt: skip


def test_four_grasps_make_a_24_wide_monitor_with_the_moore_penrose_split():
    # N = 4: no count of grasps that equals the 3 coordinates of a point.
    p = np.array(
        [[0.5, 0.1, -0.1], [-0.2, 0.35, -0.1], [-0.15, -0.3, -0.1], [0.05, -0.1, 0.3]]
    )  # fmt: skip (a tetrahedron about O)
    h = np.linspace(-2.0, 3.0, 24)
    monitor = InternalWrenchMonitor(p)
    assert monitor.get_input_port_arm_wrenches().size() == 24
    context = monitor.CreateDefaultContext()
    monitor.get_input_port_arm_wrenches().FixValue(context, h)
    G = grasp_matrix(p)
    expected = h - G.T @ np.linalg.solve(G @ G.T, G @ h)
    np.testing.assert_allclose(
        monitor.get_output_port_internal_wrench_pinv().Eval(context), expected,
        atol=1e-12,
    )  # fmt: skip
    assert monitor.get_output_port_grasp_line_tensions().size() == 6  # 4 choose 2


@pytest.mark.parametrize("apart", [0.0, 1e-6])
def test_coincident_grasp_points_have_no_grasp_line(apart):
    p = [[0.3, 0.0, 0.0], [0.3 + apart, 0.0, 0.0], [-0.3, 0.1, 0.0], [-0.3, -0.1, 0.0]]
    if apart == 0.0:
        with pytest.raises(ValueError, match="two grasp points coincide"):
            grasp_line_directions(p)
    else:  # 1 um apart: a line, along +x
        np.testing.assert_allclose(grasp_line_directions(p)[0], [1.0, 0.0, 0.0])
