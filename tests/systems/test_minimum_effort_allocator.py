from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.math import RigidTransform

import coopdrake.models
from coopdrake.experiments.runner import simulate_case
from coopdrake.systems.grasp import grasp_matrix, grasp_null_space
from coopdrake.systems.minimum_effort_allocator import (
    MinimumEffortAllocator,
    effort,
    minimum_effort_wrenches,
)
from coopdrake.systems.static_allocation import allocate_wrench
from tests.cases import planned
from tests.oracles import arm_alone, inverse_dynamics_torques, skew_rotation
from tests.strategies import grasps, wrenches

MODELS = Path(coopdrake.models.__file__).parent


def by_null_space(G, B_blocks, tau_g, tau_max, h_o):
    """The same minimum, independently: h = h_p + Z y, least squares in y."""
    h_p = np.linalg.lstsq(G, h_o, rcond=None)[0]
    Z = grasp_null_space(G)
    D = np.concatenate([1.0 / limit for limit in tau_max])
    B = np.zeros((len(D), G.shape[1]))
    row = 0
    for i, block in enumerate(B_blocks):
        B[row : row + len(block), 6 * i : 6 * i + 6] = block
        row += len(block)
    residual = D * (B @ h_p - np.concatenate(tau_g))
    y = np.linalg.lstsq(D[:, None] * (B @ Z), -residual, rcond=None)[0]
    return h_p + Z @ y


@given(grasps(max_count=4), wrenches(), st.integers(0, 2**32 - 1))
def test_the_closed_form_is_the_constrained_least_squares_minimum(p, h_o, seed):
    rng = np.random.default_rng(seed)
    count = len(p)
    B_blocks = [rng.normal(size=(7, 6)) for _ in range(count)]
    tau_g = [rng.normal(scale=5.0, size=7) for _ in range(count)]
    tau_max = [rng.uniform(10.0, 100.0, size=7) for _ in range(count)]
    G = grasp_matrix(p)
    h = minimum_effort_wrenches(G, B_blocks, tau_g, tau_max, h_o)
    np.testing.assert_allclose(G @ h, h_o, atol=1e-9 * max(1.0, np.abs(h_o).max()))
    expected = by_null_space(G, B_blocks, tau_g, tau_max, h_o)
    assert effort(B_blocks, tau_g, tau_max, h) == pytest.approx(
        effort(B_blocks, tau_g, tau_max, expected), rel=1e-9, abs=1e-12
    )


def test_a_singular_arm_still_meets_the_object_wrench():
    p = [[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]]
    G = grasp_matrix(p)
    rng = np.random.default_rng(1)
    singular = rng.normal(size=(7, 6))
    singular[:, 2] = 0.0  # f_z of arm 1 costs no torque (a singular direction)
    B_blocks = [singular, rng.normal(size=(7, 6))]
    h_o = np.array([0.0, 0.0, 33.4, 0.0, 0.0, 0.0])
    h = minimum_effort_wrenches(G, B_blocks, [np.zeros(7)] * 2, [np.ones(7)] * 2, h_o)
    np.testing.assert_allclose(G @ h, h_o, atol=1e-9)
    assert np.isfinite(h).all()


def test_on_the_sec_v_beam_it_spends_less_effort_than_the_static_shares():
    scenario = planned(every={"duration": 0.01, "log_period": 0.001})
    stack, _ = simulate_case(scenario, name="rest")
    arms = stack.cooperative.arms
    dut = MinimumEffortAllocator(
        stack.cooperative.p_OGs_O,
        [(arm.controller_plant, arm.controller_tool_frame) for arm in arms],
        [X_OG.rotation().matrix() for X_OG in stack.cooperative.X_OGs],
    )
    context = dut.CreateDefaultContext()
    states = np.concatenate([np.r_[arm.q0, np.zeros(7)] for arm in arms])
    dut.get_input_port_arm_states().FixValue(context, states)
    h_o = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])
    dut.get_input_port_object_wrench().FixValue(context, h_o)
    h = dut.get_output_port_grasp_wrenches().Eval(context)
    np.testing.assert_allclose(
        grasp_matrix(stack.cooperative.p_OGs_O) @ h, h_o, atol=1e-9
    )
    B, tau_g, tau_max = zip(*dut.arm_terms(context), strict=True)
    least = effort(B, tau_g, tau_max, h)
    for beta in ([0.5, 0.5], [0.7, 0.3], [0.3, 0.7]):
        shares = allocate_wrench(h_o, stack.cooperative.p_OGs_O, beta)
        assert least <= effort(B, tau_g, tau_max, shares) * (1 + 1e-6)


# Graded by terms it does not compute: each arm's torque from Drake's inverse
# dynamics with the grasp wrench pushing back on its tool, the object's
# orientation from RigidTransform algebra, two different arms in different
# configurations, tool frames turned against O about skew axes.


def test_its_minimum_is_the_minimum_of_the_arms_inverse_dynamics_torques():
    X_WA1 = RigidTransform(skew_rotation(0.3, [0, 0, 1]), [0.1, -0.6, 0.0])
    X_WA2 = RigidTransform(skew_rotation(-2.2, [0.1, 0.2, 1]), [-0.05, 0.7, 0.02])
    X_WA3 = RigidTransform(skew_rotation(2.9, [-1, 0.3, 0.8]), [0.7, 0.1, -0.03])
    arms = [
        arm_alone("arm7.sdf", X_WA1),
        arm_alone("arm7_light.sdf", X_WA2),
        arm_alone("arm7_derated.sdf", X_WA3),
    ]  # three arms: ends[1] is not ends[-1]
    R_OTs = [
        skew_rotation(0.7, [1, 2, 3]),
        skew_rotation(-1.1, [-2, 0.5, 1]),
        skew_rotation(0.4, [0.3, -1, 0.2]),
    ]
    qs = [
        np.array([0.4, 0.7, -0.3, -1.4, 0.2, 0.9, -0.5]),
        np.array([-0.6, 0.5, 0.8, -1.0, -0.7, 1.2, 0.3]),
        np.array([0.2, -0.4, 0.6, -1.7, 0.9, 0.5, 1.1]),
    ]
    p_OGs_O = np.array([[0.05, -0.4, 0.02], [-0.03, 0.45, -0.01], [0.42, 0.02, 0.0]])
    h_o = np.array([1.3, -2.1, 33.4, 0.4, -0.6, 0.25])
    dut = MinimumEffortAllocator(p_OGs_O, arms, [R_OT.matrix() for R_OT in R_OTs])
    context = dut.CreateDefaultContext()
    velocities = [np.full(7, 0.3), np.linspace(-0.5, 0.5, 7), np.full(7, -0.2)]
    states = np.concatenate([np.r_[q, v] for q, v in zip(qs, velocities, strict=True)])
    dut.get_input_port_arm_states().FixValue(context, states)
    dut.get_input_port_object_wrench().FixValue(context, h_o)
    h = dut.get_output_port_grasp_wrenches().Eval(context)

    # The oracle's torque maps tau_i = A_i h_i + b_i, probed with unit wrenches.
    A, b = [], []
    for (plant, tool), q, R_OT in zip(arms, qs, R_OTs, strict=True):
        b_i = inverse_dynamics_torques(plant, tool, q, R_OT, np.zeros(6))
        columns = [
            inverse_dynamics_torques(plant, tool, q, R_OT, unit) - b_i
            for unit in np.eye(6)
        ]
        A.append(np.column_stack(columns))
        b.append(b_i)
    tau_max = [plant.GetEffortUpperLimits() for plant, _ in arms]
    assert not np.allclose(tau_max[0], tau_max[1])  # two different arms
    G = grasp_matrix(p_OGs_O)
    expected = by_null_space(G, A, [-b_i for b_i in b], tau_max, h_o)
    np.testing.assert_allclose(G @ h, h_o, atol=1e-9 * np.abs(h_o).max())
    np.testing.assert_allclose(h, expected, rtol=1e-7, atol=1e-7 * np.abs(h_o).max())
    # Per arm: the torques its wrench costs, as the plant computes them.
    for (plant, tool), q, R_OT, h_i, (B_i, g_i, _) in zip(
        arms, qs, R_OTs, h.reshape(-1, 6), dut.arm_terms(context), strict=True
    ):
        np.testing.assert_allclose(
            B_i @ h_i - g_i, inverse_dynamics_torques(plant, tool, q, R_OT, h_i),
            atol=1e-9,
        )  # fmt: skip


def test_effort_is_the_sum_of_squared_torque_ratios_by_hand():
    B = np.zeros((2, 6))
    B[0, 0], B[1, 1] = 1.0, 2.0
    h = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    # tau = B h - tau_g = (1 - 0.5, 2 + 1) = (0.5, 3); over (2, 4): 0.25, 0.75.
    assert effort([B], [np.array([0.5, -1.0])], [np.array([2.0, 4.0])], h) == 0.625
    with pytest.raises(ValueError, match="zip"):  # two arms' wrenches for one arm
        effort([B], [np.array([0.5, -1.0])], [np.array([2.0, 4.0])], np.r_[h, h])


def test_a_squeeze_no_arm_feels_takes_the_least_squares_branch():
    # Neither arm's joints feel f_y, and the grasps lie on the y axis: the
    # squeeze along y costs nothing and G does not see it, so the KKT matrix
    # is exactly singular and np.linalg.solve refuses it.
    p = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
    G = grasp_matrix(p)
    rng = np.random.default_rng(3)
    B_blocks = [rng.normal(size=(7, 6)), rng.normal(size=(7, 6))]
    for B in B_blocks:
        B[:, 1] = 0.0
    tau_g, tau_max = [np.zeros(7)] * 2, [np.ones(7)] * 2
    h_o = np.array([0.5, 0.0, 33.4, 0.1, 0.0, -0.2])
    Q = np.zeros((12, 12))
    for i, B in enumerate(B_blocks):
        Q[6 * i : 6 * i + 6, 6 * i : 6 * i + 6] = B.T @ B
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.solve(
            np.block([[Q, G.T], [G, np.zeros((6, 6))]]), np.r_[np.zeros(12), h_o]
        )
    h = minimum_effort_wrenches(G, B_blocks, tau_g, tau_max, h_o)
    np.testing.assert_allclose(G @ h, h_o, atol=1e-9)
    # The least-norm answer carries no squeeze: f_y of the two arms agree.
    assert h[1] == pytest.approx(h[7], abs=1e-9)
