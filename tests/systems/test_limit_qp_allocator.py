import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
from scipy.optimize import minimize

from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.limit_qp_allocator import (
    LimitQPAllocator,
    LimitQPProgram,
    check_max_rate,
)
from coopdrake.systems.static_allocation import allocate_wrench

P_OGS_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
F_O = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])
LIMITS = np.array([50.0] * 3 + [10.0] * 3 + [50.0, 50.0, 12.0] + [10.0] * 3)


def test_the_qp_answer_is_the_least_move_inside_the_limits():
    h_ref = allocate_wrench(F_O, P_OGS_O, [0.5, 0.5])
    h, infeasible = LimitQPProgram(P_OGS_O).solve(h_ref, LIMITS, h_ref)
    G = grasp_matrix(P_OGS_O)
    assert not infeasible
    np.testing.assert_allclose(G @ h, F_O, atol=1e-9)
    assert np.all(np.abs(h) <= LIMITS * (1 + 1e-6))
    assert h[8] == pytest.approx(12.0, rel=1e-6)  # arm 2's f_z at its limit
    # Independently: SLSQP on min |h - h_ref|^2, G h = F_O, |h| <= hbar.
    result = minimize(
        lambda x: np.sum((x - h_ref) ** 2),
        h_ref,
        method="SLSQP",
        constraints=[
            {"type": "eq", "fun": lambda x: G @ x - F_O},
            {"type": "ineq", "fun": lambda x: LIMITS - np.abs(x)},
        ],
        options={"ftol": 1e-14, "maxiter": 500},
    )
    np.testing.assert_allclose(h, result.x, atol=1e-5)


def test_the_rate_is_the_hard_limit_and_the_magnitude_the_soft_one():
    h_ref = allocate_wrench(F_O, P_OGS_O, [0.5, 0.5])  # arm 2 f_z 16.70 N
    program = LimitQPProgram(P_OGS_O, np.full(12, 20.0), 1e-3)
    h, steps = h_ref, 0
    while True:
        h_next, infeasible = program.solve(h_ref, LIMITS, h)
        assert np.abs(h_next - h).max() <= 20.0 * 1e-3 * (1 + 1e-6)
        np.testing.assert_allclose(grasp_matrix(P_OGS_O) @ h_next, F_O, atol=1e-9)
        h, steps = h_next, steps + 1
        if not infeasible:
            break
    assert h[8] <= 12.0 * (1 + 1e-6)
    assert steps <= round((16.70 - 12.0) / (20.0 * 1e-3)) + 2


@pytest.mark.parametrize(
    "rate, message",
    [([1.0] * 5, "6 entries"), ([1.0] * 5 + [-1.0], "finite and > 0"),
     ([np.inf] * 6, "finite and > 0")],
)  # fmt: skip
def test_a_bad_max_rate_is_named(rate, message):
    with pytest.raises(ValueError, match=message):
        check_max_rate(rate, 2)


def test_max_rate_at_the_edges_of_its_rule():
    # 6 values are every arm's, in (f; t) order, arm after arm (not each
    # entry repeated per arm); 6N values are taken as they are.
    six = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    np.testing.assert_array_equal(check_max_rate(six, 3), six * 3)
    twelve = list(range(1, 13))
    np.testing.assert_array_equal(check_max_rate(twelve, 2), twelve)
    assert check_max_rate([], 2) is None and check_max_rate(None, 2) is None
    # > 0: the smallest positive float is a rate, zero is not.
    smallest = np.nextafter(0.0, 1.0)
    assert check_max_rate([smallest] * 6, 2).min() == smallest
    with pytest.raises(ValueError, match="finite and > 0"):
        check_max_rate([1.0] * 5 + [0.0], 2)
    with pytest.raises(ValueError, match="6 entries .every arm. or 12, got 18"):
        check_max_rate([1.0] * 18, 2)


def test_the_system_starts_at_the_reference_and_moves_inside_the_limits():
    builder = DiagramBuilder()
    dut = builder.AddSystem(LimitQPAllocator(P_OGS_O, [0.5, 0.5]))
    wrench = builder.AddSystem(ConstantVectorSource(F_O))
    limits = builder.AddSystem(ConstantVectorSource(LIMITS))
    builder.Connect(wrench.get_output_port(), dut.get_input_port_object_wrench())
    builder.Connect(limits.get_output_port(), dut.get_input_port_wrench_limits())
    log = LogVectorOutput(dut.get_output_port_grasp_wrenches(), builder, 1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    context = dut.GetMyContextFromRoot(simulator.get_context())
    h0 = dut.get_output_port_grasp_wrenches().Eval(context)
    np.testing.assert_allclose(h0, allocate_wrench(F_O, P_OGS_O, [0.5, 0.5]))
    simulator.AdvanceTo(0.01)
    data = log.FindLog(simulator.get_context()).data()
    assert np.all(np.abs(data[:, 1:]) <= LIMITS[:, None] * (1 + 1e-6))


def test_an_allocation_inside_the_limits_is_the_weighted_inverse_to_the_bit():
    # Three unequal grasps; h_ref inside every limit, at one edge exactly.
    p_OGs_O = np.array([[0.3, -0.4, 0.05], [-0.2, 0.35, 0.0], [0.1, 0.05, -0.1]])
    F = np.array([12.4, -7.2, 735.75, 3.0, -1.0, 0.5])
    h_ref = allocate_wrench(F, p_OGs_O, [0.2, 0.5, 0.3])
    hbar = np.abs(h_ref) * 1.5 + 1.0
    hbar[2] = abs(h_ref[2])  # the edge is inside (|h| <= hbar)
    h, infeasible = LimitQPProgram(p_OGs_O).solve(h_ref, hbar, h_ref)
    assert not infeasible
    assert np.array_equal(h, h_ref)
    assert h is not h_ref  # a copy: the caller's h_ref stays its own
