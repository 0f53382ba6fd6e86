import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from coopdrake.experiments.runner import simulate_case
from coopdrake.systems.grasp import grasp_matrix, grasp_null_space
from coopdrake.systems.minimum_effort_allocator import (
    MinimumEffortAllocator,
    effort,
    minimum_effort_wrenches,
)
from coopdrake.systems.static_allocation import allocate_wrench
from tests.cases import planned
from tests.strategies import grasps, wrenches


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
