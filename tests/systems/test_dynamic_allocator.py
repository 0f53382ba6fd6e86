import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator

from coopdrake.systems.dynamic_allocator import (
    MIN_WRENCH_LIMIT,
    DynamicAllocator,
    allocation_cost,
    allocation_weights,
    allocator_flow,
    check_limits,
    lyapunov_hessian,
    lyapunov_value,
    max_stable_euler_step,
    null_space_projector,
    saturate,
)
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.static_allocation import allocate_wrench
from tests.strategies import grasps, shares, wrenches

BEAM_P_OGS_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
BEAM_H_O = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])
BEAM_LIMITS = np.tile([50.0, 50.0, 50.0, 10.0, 10.0, 10.0], 2)
# A 4-arm case on which the cost (17) rises along the flow (errata item 5b).
FOUR_ARM_P_OGS_O = np.array(
    [
        [0.19, -0.33, 0.33],
        [-0.17, -0.02, -0.47],
        [-0.35, 0.31, 0.18],
        [-0.5, 0.26, 0.13],
    ]
)
FOUR_ARM_F_O = np.array([16.4, -19.7, 12.1, -37.0, 9.0, 5.1])
FOUR_ARM_LIMITS = np.array(
    [9.0, 3.3, 8.2, 6.8, 4.6, 0.9, 7.8, 12.2, 9.9, 10.3, 2.0, 1.3]
    + [5.4, 4.4, 2.7, 6.8, 3.8, 0.7, 7.3, 7.4, 1.9, 7.2, 3.9, 0.7]
)


def make_beam_allocator(limits=BEAM_LIMITS, beta=(0.5, 0.5)):
    dut = DynamicAllocator(BEAM_P_OGS_O, beta, K=100.0, epsilon=0.05)
    context = dut.CreateDefaultContext()
    h = allocate_wrench(BEAM_H_O, BEAM_P_OGS_O, beta)
    dut.get_input_port_object_wrench().FixValue(context, BEAM_H_O)
    dut.get_input_port_wrench_limits().FixValue(context, limits)
    return dut, context, h


def test_saturation_clips_each_component():
    np.testing.assert_array_equal(
        saturate(np.array([3.0, -5.0, 0.5]), np.array([2.0, 2.0, 2.0])), [2, -2, 0.5]
    )


def test_weights_span_their_bounds():
    hbar = np.array([10.0, 10.0, 10.0])
    U = allocation_weights(np.array([0.0, 10.0, 30.0]), hbar, 0.05)
    np.testing.assert_allclose(U, [1 / 10.5, 1 / 0.5, 1 / 0.5])


def test_phi_is_the_integral_of_u_h():
    rng = np.random.default_rng(1)
    hbar = rng.uniform(1.0, 5.0, 12)
    h_tilde = rng.uniform(-8.0, 8.0, 12)
    step = 1e-6
    for k in range(12):
        dh = np.zeros(12)
        dh[k] = step
        derivative = (
            lyapunov_value(h_tilde + dh, hbar, 0.05)
            - lyapunov_value(h_tilde - dh, hbar, 0.05)
        ) / (2 * step)
        gradient = allocation_weights(h_tilde, hbar, 0.05)[k] * h_tilde[k]
        assert derivative == pytest.approx(gradient, rel=1e-6)
        second = (
            allocation_weights(h_tilde + dh, hbar, 0.05)[k] * (h_tilde[k] + step)
            - allocation_weights(h_tilde - dh, hbar, 0.05)[k] * (h_tilde[k] - step)
        ) / (2 * step)
        assert second == pytest.approx(
            lyapunov_hessian(h_tilde, hbar, 0.05)[k], rel=1e-5
        )
    assert lyapunov_value(np.zeros(12), hbar, 0.05) == 0.0


def test_state_size_is_6n_and_starts_at_zero():
    dut, context, _ = make_beam_allocator()
    assert context.num_continuous_states() == 12
    np.testing.assert_array_equal(
        context.get_continuous_state_vector().CopyToVector(), 0
    )


@given(st.data())
def test_derivatives_are_eq_20a_in_the_range_of_g_perp_transpose(data):
    p_OGs_O = data.draw(grasps(max_count=4))
    count = len(p_OGs_O)
    beta = data.draw(shares(count))
    F_O = data.draw(wrenches())
    h = allocate_wrench(F_O, p_OGs_O, beta)
    rng = np.random.default_rng(data.draw(st.integers(0, 1000)))
    hbar = rng.uniform(1.0, 30.0, 6 * count)
    w = rng.normal(scale=5.0, size=6 * count)
    dut = DynamicAllocator(p_OGs_O, beta, K=50.0, epsilon=0.1)
    context = dut.CreateDefaultContext()
    context.SetContinuousState(w)
    dut.get_input_port_object_wrench().FixValue(context, F_O)
    dut.get_input_port_wrench_limits().FixValue(context, hbar)
    np.testing.assert_array_equal(
        dut.get_output_port_reference_wrenches().Eval(context), h
    )
    w_dot = dut.EvalTimeDerivatives(context).CopyToVector()
    G_perp = null_space_projector(p_OGs_O, beta)
    np.testing.assert_allclose(
        w_dot, allocator_flow(w, h, hbar, G_perp, 50.0 * np.eye(6 * count), 0.1)
    )
    # In range(G_perp^T): w_dot = G_perp^T z for some z.
    z = np.linalg.lstsq(G_perp.T, w_dot, rcond=None)[0]
    np.testing.assert_allclose(G_perp.T @ z, w_dot, atol=1e-9 * np.abs(w_dot).max())
    G = grasp_matrix(p_OGs_O)
    # G h_tilde = G h = F_O for any state (eq. 16).
    h_tilde = dut.get_output_port_grasp_wrenches().Eval(context)
    np.testing.assert_allclose(G @ h_tilde, F_O, atol=1e-9 * max(1, np.abs(h).max()))


def test_outputs_match_the_functions():
    limits = BEAM_LIMITS.copy()
    limits[8] = 12.0
    dut, context, h = make_beam_allocator(limits)
    w = np.linspace(-3.0, 3.0, 12)
    context.SetContinuousState(w)
    h_tilde = h + dut.G_perp @ w
    np.testing.assert_allclose(
        dut.get_output_port_grasp_wrenches().Eval(context), h_tilde
    )
    assert dut.get_output_port_allocation_cost().Eval(context)[0] == pytest.approx(
        allocation_cost(h_tilde, limits, 0.05)
    )
    assert dut.get_output_port_lyapunov_value().Eval(context)[0] == pytest.approx(
        lyapunov_value(h_tilde, limits, 0.05)
    )
    np.testing.assert_allclose(
        dut.get_output_port_saturation().Eval(context), np.abs(h_tilde) / limits
    )


def test_grasp_wrenches_do_not_depend_on_the_limits():
    dut, _, _ = make_beam_allocator()
    limits = dut.get_input_port_wrench_limits().get_index()
    object_wrench = dut.get_input_port_object_wrench().get_index()
    grasp_wrenches = dut.get_output_port_grasp_wrenches().get_index()
    assert dut.get_input_port(object_wrench).get_name() == "object_wrench"
    assert dut.get_output_port(grasp_wrenches).get_name() == "grasp_wrenches"
    assert not dut.HasDirectFeedthrough(limits, grasp_wrenches)
    assert dut.HasDirectFeedthrough(object_wrench, grasp_wrenches)


def test_beam_flow_settles_at_the_errata_5b_point():
    limits = BEAM_LIMITS.copy()
    limits[8] = 12.0
    dut, context, _ = make_beam_allocator(limits)
    Simulator(dut, context).AdvanceTo(0.5)
    h_tilde = dut.get_output_port_grasp_wrenches().Eval(context).reshape(2, 6)
    np.testing.assert_allclose(h_tilde[:, 2], [26.01, 7.40], atol=0.005)
    np.testing.assert_allclose(h_tilde[:, 3], [3.72, 3.72], atol=0.005)


def simulate_cost_and_phi(dut, context, duration, period=1e-3):
    simulator = Simulator(dut, context)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    costs, phis = [], []
    for time in np.arange(0.0, duration, period):
        simulator.AdvanceTo(time)
        costs.append(dut.get_output_port_allocation_cost().Eval(context)[0])
        phis.append(dut.get_output_port_lyapunov_value().Eval(context)[0])
    return np.array(costs), np.array(phis)


def test_phi_never_rises_while_the_cost_17_can():
    dut = DynamicAllocator(FOUR_ARM_P_OGS_O, np.full(4, 0.25), K=100.0, epsilon=0.05)
    context = dut.CreateDefaultContext()
    dut.get_input_port_object_wrench().FixValue(context, FOUR_ARM_F_O)
    dut.get_input_port_wrench_limits().FixValue(context, FOUR_ARM_LIMITS)
    costs, phis = simulate_cost_and_phi(dut, context, 0.2, period=1e-4)
    assert np.diff(phis).max() <= 1e-9 * phis[0]
    assert phis[-1] < 0.6 * phis[0]
    assert np.diff(costs).max() > 1e-3  # V of eq. (17) is not a Lyapunov function


def test_a_zero_limit_drives_its_axis_to_zero_without_nan():
    limits = BEAM_LIMITS.copy()
    limits[6:12] = [50.0, 50.0, 0.0, 10.0, 10.0, 10.0]  # arm 2 cannot lift
    dut, context, _ = make_beam_allocator(limits)
    simulator = Simulator(dut, context)
    # The zero limit makes the flow stiff: the documented implicit integrator.
    ResetIntegratorFromFlags(simulator, "implicit_euler", 0.01)
    simulator.AdvanceTo(0.5)
    h_tilde = dut.get_output_port_grasp_wrenches().Eval(context)
    assert np.isfinite(h_tilde).all()
    assert abs(h_tilde[8]) < 1e-3
    assert h_tilde[2] == pytest.approx(BEAM_H_O[2], abs=1e-3)
    saturation = dut.get_output_port_saturation().Eval(context)
    assert saturation[8] == pytest.approx(abs(h_tilde[8]) / MIN_WRENCH_LIMIT)


@pytest.mark.parametrize(
    "bad_limits, message",
    [
        (np.r_[-1.0, np.ones(11)], "wrench_limits must be finite and >= 0"),
        (np.r_[np.nan, np.ones(11)], "wrench_limits must be finite and >= 0"),
        (np.r_[np.inf, np.ones(11)], "wrench_limits must be finite and >= 0"),
    ],
)
def test_bad_limits_raise_at_run_time(bad_limits, message):
    dut, context, _ = make_beam_allocator(bad_limits)
    with pytest.raises(ValueError, match=message):
        dut.EvalTimeDerivatives(context)


@pytest.mark.parametrize(
    "K, epsilon, message",
    [
        (100.0, 0.0, r"epsilon must lie in \(0, 1\)"),
        (100.0, 1.0, r"epsilon must lie in \(0, 1\)"),
        (-1.0, 0.05, "K must be > 0"),
        (np.ones((12, 12)), 0.05, "K must be positive definite"),
        (np.triu(np.ones((12, 12))), 0.05, "K must be symmetric"),
        (np.eye(6), 0.05, r"K must have shape \(12, 12\)"),
    ],
)
def test_bad_parameters_are_named(K, epsilon, message):
    with pytest.raises(ValueError, match=message):
        DynamicAllocator(BEAM_P_OGS_O, [0.5, 0.5], K, epsilon)


def test_a_full_matrix_gain_drives_the_flow_as_a_matrix():
    # A coupled SPD K: w_dot = -K G_perp^T U h_tilde, computed by hand.
    rng = np.random.default_rng(4)
    A = rng.normal(size=(12, 12))
    K = 20.0 * np.eye(12) + 5.0 * (A @ A.T) / 12
    dut = DynamicAllocator(BEAM_P_OGS_O, [0.7, 0.3], K, 0.05)
    np.testing.assert_array_equal(dut.K, K)
    context = dut.CreateDefaultContext()
    w = rng.normal(scale=2.0, size=12)
    context.SetContinuousState(w)
    F_O = [0.0, 0.0, 33.4, 0.0, 0.0, 0.0]
    h = allocate_wrench(F_O, BEAM_P_OGS_O, [0.7, 0.3])
    hbar = rng.uniform(20.0, 60.0, 12)
    dut.get_input_port_object_wrench().FixValue(context, F_O)
    dut.get_input_port_wrench_limits().FixValue(context, hbar)
    w_dot = dut.EvalTimeDerivatives(context).CopyToVector()
    G_perp = null_space_projector(BEAM_P_OGS_O, [0.7, 0.3])
    h_tilde = h + G_perp @ w
    U = 1.0 / (1.05 * hbar - np.minimum(np.abs(h_tilde), hbar))
    np.testing.assert_allclose(w_dot, -K @ (G_perp.T @ (U * h_tilde)), rtol=1e-9)
    # The diagonal of K alone would give another flow.
    diagonal = -np.diag(K) * (G_perp.T @ (U * h_tilde))
    assert np.abs(diagonal - w_dot).max() > 0.05 * np.abs(w_dot).max()


def test_euler_step_bound_shrinks_with_the_limits():
    G_perp = null_space_projector(BEAM_P_OGS_O, [0.5, 0.5])
    large = max_stable_euler_step(100.0, BEAM_LIMITS, 0.05, G_perp)
    small = max_stable_euler_step(100.0, BEAM_LIMITS / 10, 0.05, G_perp)
    assert large == pytest.approx(10 * small)
    assert large > 1e-3  # 1 ms Euler is stable for the Sec. V limits


def test_the_euler_step_bound_is_two_over_the_flow_s_spectral_radius():
    # The capacity drop's limits with arm 2's f_z at 0.3 N (a stiff flow).
    p_OGs_O = [[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]]
    hbar = np.array([50.0] * 3 + [10.0] * 3 + [50.0, 50.0, 0.3] + [10.0] * 3)
    K, epsilon = 100.0, 0.05
    G_perp = null_space_projector(p_OGs_O, [0.5, 0.5])
    bound = max_stable_euler_step(K, hbar, epsilon, G_perp)
    # The flow's Jacobian where every axis sits at its limit (the largest
    # curvature of phi, 1 / (eps hbar)): -K G_perp^T H G_perp.
    h_at_limits = hbar.copy()
    H = lyapunov_hessian(h_at_limits, hbar, epsilon)
    np.testing.assert_allclose(H, 1.0 / (epsilon * hbar), rtol=1e-12)
    jacobian = -K * G_perp.T @ (H[:, None] * G_perp)
    rho = np.abs(np.linalg.eigvals(jacobian)).max()
    assert bound == pytest.approx(2.0 / rho, rel=1e-12)
    # Explicit Euler on that linear flow: decays below the bound, grows above.
    values, vectors = np.linalg.eig(jacobian)
    w = vectors[:, np.argmax(np.abs(values))]
    for factor, grows in ((0.95, False), (1.05, True)):
        transition = np.eye(12) + factor * bound * jacobian
        norm = np.linalg.norm(np.linalg.matrix_power(transition, 400) @ w.real)
        assert (norm > np.linalg.norm(w.real)) == grows, factor


def test_the_cost_17_is_the_weighted_sum_written_out():
    # Heterogeneous limits; component 2 saturated (|h| > hbar), 7 negative.
    hbar = np.array([50.0, 40.0, 3.0, 10.0, 8.0, 6.0] * 2)
    h_tilde = np.array(
        [12.0, -7.5, 4.5, 1.2, -0.4, 0.9, 3.0, -6.0, 1.0, -2.5, 0.3, 0.0]
    )
    epsilon = 0.05
    expected = 0.0
    for h_k, hbar_k in zip(h_tilde, hbar, strict=True):
        expected += h_k * h_k / ((1.0 + epsilon) * hbar_k - min(abs(h_k), hbar_k))
    assert allocation_cost(h_tilde, hbar, epsilon) == pytest.approx(expected, rel=1e-14)
    assert allocation_cost(-h_tilde, hbar, epsilon) == pytest.approx(
        expected, rel=1e-14
    )


@pytest.mark.parametrize(
    "K, passes",
    [
        (1e-300, True),  # the smallest positive scalar gain
        (0.0, False),
        (-0.0, False),
        (np.inf, False),
        (np.diag(np.r_[1e-9, np.ones(11)]), True),  # SPD at the edge
        (np.diag(np.r_[0.0, np.ones(11)]), False),  # semidefinite
        (np.diag(np.r_[-1e-9, np.ones(11)]), False),
    ],
)
def test_the_gain_must_be_positive_at_its_edges(K, passes):
    if passes:
        dut = DynamicAllocator(BEAM_P_OGS_O, [0.5, 0.5], K, 0.05)
        expected = K * np.eye(12) if np.ndim(K) == 0 else K
        np.testing.assert_array_equal(dut.K, expected)
        assert dut.num_grasps == 2
    else:
        with pytest.raises(ValueError, match="K must be"):
            DynamicAllocator(BEAM_P_OGS_O, [0.5, 0.5], K, 0.05)


@pytest.mark.parametrize("relative, passes", [(1e-13, True), (1e-10, False)])
def test_the_gain_is_symmetric_to_1e_12_of_its_largest_entry(relative, passes):
    K = 300.0 * np.eye(12)
    K[0, 1], K[1, 0] = 1.0, 1.0 + relative * 300.0
    if passes:
        DynamicAllocator(BEAM_P_OGS_O, [0.5, 0.5], K, 0.05)
    else:
        with pytest.raises(ValueError, match="K must be symmetric"):
            DynamicAllocator(BEAM_P_OGS_O, [0.5, 0.5], K, 0.05)


@pytest.mark.parametrize(
    "epsilon, passes",
    [
        (np.nextafter(0.0, 1.0), True),
        (np.nextafter(1.0, 0.0), True),
        (0.0, False),
        (1.0, False),
        (-0.05, False),
        (1.5, False),
    ],
)
def test_epsilon_lies_strictly_between_0_and_1(epsilon, passes):
    if passes:
        dut = DynamicAllocator(BEAM_P_OGS_O, [0.5, 0.5], 10.0, epsilon)
        assert dut.epsilon == epsilon
    else:
        with pytest.raises(ValueError, match=r"epsilon must lie in \(0, 1\)"):
            DynamicAllocator(BEAM_P_OGS_O, [0.5, 0.5], 10.0, epsilon)


@pytest.mark.parametrize("size", [11, 13])
def test_limits_of_the_wrong_length_are_named(size):
    # (The system's port refuses them first; the function checks its own.)
    with pytest.raises(ValueError, match=rf"must have shape \(12,\), got \({size},\)"):
        check_limits(np.ones(size), 12)
    np.testing.assert_array_equal(
        check_limits(np.r_[0.0, np.ones(11)], 12), np.r_[MIN_WRENCH_LIMIT, np.ones(11)]
    )


def test_each_output_follows_the_input_it_reads():
    p_OGs_O = FOUR_ARM_P_OGS_O
    five = np.r_[p_OGs_O, [[0.3, 0.4, -0.2]]]
    assert DynamicAllocator(five, [0.3, 0.2, 0.2, 0.2, 0.1], 5.0, 0.1).num_grasps == 5
    dut = DynamicAllocator(p_OGs_O, [0.4, 0.3, 0.2, 0.1], 25.0, 0.05)
    assert dut.num_grasps == 4
    G_perp = dut.G_perp
    np.testing.assert_allclose(
        G_perp, null_space_projector(p_OGs_O, [0.4, 0.3, 0.2, 0.1])
    )
    assert dut.get_output_port_allocation_cost().size() == 1
    assert dut.get_output_port_lyapunov_value().size() == 1
    context = dut.CreateDefaultContext()
    context.SetContinuousState(np.linspace(-1.0, 1.0, 24))
    dut.get_input_port_object_wrench().FixValue(context, FOUR_ARM_F_O)
    dut.get_input_port_wrench_limits().FixValue(context, FOUR_ARM_LIMITS)
    ports = (
        dut.get_output_port_allocation_cost(),
        dut.get_output_port_lyapunov_value(),
        dut.get_output_port_saturation(),
    )
    before = [port.Eval(context).copy() for port in ports]
    wrenches = dut.get_output_port_grasp_wrenches().Eval(context).copy()
    dut.get_input_port_wrench_limits().FixValue(context, 2.0 * FOUR_ARM_LIMITS)
    for port, value in zip(ports, before, strict=True):
        assert not np.allclose(port.Eval(context), value), port.get_name()
    dut.get_input_port_object_wrench().FixValue(context, 0.5 * FOUR_ARM_F_O)
    assert not np.allclose(dut.get_output_port_grasp_wrenches().Eval(context), wrenches)
