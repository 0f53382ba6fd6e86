import numpy as np
import pytest
from scipy.optimize import minimize

from coopdrake.systems.contact_force_allocator import ContactForceAllocator
from coopdrake.systems.contact_forces import (
    HoldForceSolver,
    contact_wrenches,
    friction_cone_margin,
    hold_force,
    paper_shares,
)
from coopdrake.systems.grasp import point_contact_grasp_matrix

P_OCS_O = np.array([[-1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
NORMALS = np.array(
    [[np.sqrt(2) / 2, -np.sqrt(2) / 2, 0.0], [-np.sqrt(3) / 2, -0.5, 0.0]]
)


def evaluate(dut, F_O):
    context = dut.CreateDefaultContext()
    dut.get_input_port_object_wrench().FixValue(context, F_O)
    forces = dut.get_output_port_contact_forces().Eval(context)
    return forces.reshape(-1, 3), dut.get_output_port_feasible().Eval(context)[0]


def test_object_a_contact_forces_are_moving_plus_hold():
    dut = ContactForceAllocator(P_OCS_O, NORMALS, 0.5)
    forces, feasible = evaluate(dut, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    assert feasible == 1.0
    np.testing.assert_allclose(
        forces, [[2.488, 2 / 3, 0], [-2.488, 1 / 3, 0]], atol=1e-3
    )
    W = point_contact_grasp_matrix(P_OCS_O)
    np.testing.assert_allclose(W @ forces.ravel(), [0, 1.0, 0, 0, 0, 0], atol=1e-6)
    assert friction_cone_margin(forces, NORMALS, 0.5).min() >= -1e-6


def test_an_unrealisable_wrench_is_reported():
    dut = ContactForceAllocator(P_OCS_O, NORMALS, 0.5)
    # Two point contacts cannot produce a torque about the line joining them.
    _, feasible = evaluate(dut, [0.0, 1.0, 0.0, 1.0, 0.0, 0.0])
    assert feasible == 0.0


def test_a_slipping_grasp_is_reported():
    normals = np.array([NORMALS[0], [0.0, -1.0, 0.0]])
    dut = ContactForceAllocator(P_OCS_O, normals, 0.5)
    forces, feasible = evaluate(dut, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    assert feasible == 0.0
    np.testing.assert_allclose(forces, [[0, 2 / 3, 0], [0, 1 / 3, 0]], atol=1e-12)


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="normals must be unit vectors"):
        ContactForceAllocator(P_OCS_O, 2 * NORMALS, 0.5)
    with pytest.raises(ValueError, match=r"normals must have shape \(2, 3\)"):
        ContactForceAllocator(P_OCS_O, np.vstack([NORMALS, NORMALS[:1]]), 0.5)


def test_methods_and_margin_on_the_box():
    # Two opposite contacts, mu = 0.6: the least squeeze is m g / (2 mu) each.
    from coopdrake.systems.contact_forces import eta_from_mu

    points = np.array([[0.0, -0.15, 0.03], [0.0, 0.15, 0.03]])
    normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    weight = 1.5 * 9.81
    for method in ("socp", "paper"):
        dut = ContactForceAllocator(
            points, normals, eta_from_mu(0.6), method=method, hold_margin=1.5
        )
        context = dut.CreateDefaultContext()
        dut.get_input_port_object_wrench().FixValue(
            context, [0.0, 0.0, weight, 0.0, 0.0, 0.0]
        )
        hold = dut.get_output_port_hold_forces().Eval(context).reshape(2, 3)
        forces = dut.get_output_port_contact_forces().Eval(context).reshape(2, 3)
        np.testing.assert_allclose(
            np.einsum("ij,ij->i", hold, normals), 1.5 * weight / (2 * 0.6), rtol=1e-6
        )
        np.testing.assert_allclose(forces[:, 2], weight / 2, rtol=1e-9)
        assert dut.get_output_port_feasible().Eval(context)[0] == 1.0


def test_a_margin_below_one_is_commanded_but_still_feasible():
    from coopdrake.systems.contact_forces import eta_from_mu

    points = np.array([[0.0, -0.15, 0.03], [0.0, 0.15, 0.03]])
    normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    dut = ContactForceAllocator(points, normals, eta_from_mu(0.6), hold_margin=0.5)
    context = dut.CreateDefaultContext()
    dut.get_input_port_object_wrench().FixValue(context, [0, 0, 14.7, 0, 0, 0])
    hold = dut.get_output_port_hold_forces().Eval(context).reshape(2, 3)
    assert hold[0, 1] == pytest.approx(0.5 * 14.7 / 1.2, rel=1e-6)
    assert dut.get_output_port_feasible().Eval(context)[0] == 1.0
    with pytest.raises(ValueError, match="method must be one of socp, paper"):
        ContactForceAllocator(points, normals, 0.8, method="guess")
    with pytest.raises(ValueError, match="hold_margin must be finite and >= 0"):
        ContactForceAllocator(points, normals, 0.8, hold_margin=-1.0)


def test_a_new_wrench_is_solved_anew_and_an_equal_one_is_not():
    from coopdrake.systems.contact_forces import eta_from_mu

    points = np.array([[0.0, -0.15, 0.03], [0.0, 0.15, 0.03]])
    normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    dut = ContactForceAllocator(points, normals, eta_from_mu(0.6))
    context = dut.CreateDefaultContext()
    port = dut.get_input_port_object_wrench()
    forces = dut.get_output_port_contact_forces()
    port.FixValue(context, [0.0, 0.0, 14.7, 0.0, 0.0, 0.0])
    first = forces.Eval(context).copy()
    port.FixValue(context, [0.0, 0.0, 14.7, 0.0, 0.0, 0.0])  # equal: kept
    np.testing.assert_array_equal(forces.Eval(context), first)
    port.FixValue(context, [0.0, 0.0, 20.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(forces.Eval(context)[[2, 5]], 10.0, rtol=1e-9)
    assert dut.get_output_port_feasible().Eval(context)[0] == 1.0


def test_paper_shares_cannot_apply_object_a_s_lift_unturned():
    dut = ContactForceAllocator(P_OCS_O, NORMALS, 0.5, moving_forces="paper_shares")
    forces, feasible = evaluate(dut, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    # Equal shares leave (0, 0, 0.5) N·m unbalanced (errata item C6).
    assert feasible == 0.0
    np.testing.assert_allclose(forces, [[0, 0.5, 0], [0, 0.5, 0]], atol=1e-15)


def test_paper_shares_apply_object_a_s_lift_turned_by_90_degrees():
    # R_WO = R_z(90 deg): the lift (0, 1, 0) in W is (1, 0, 0) in O, along
    # the contact line. The equal shares' squeeze (beta = 0.5 N) has hold
    # wrenches along F_t, +-0.5, so eqs. (25)-(27) give alpha = (0, 1): the
    # whole lift on contact 2, which the squeeze beta = 1 N must cancel (its
    # cone admits it only as zero); contact 1 carries (1, 0, 0).
    F_O = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    shares = paper_shares(F_O, P_OCS_O, HoldForceSolver(P_OCS_O, NORMALS, 0.5))
    np.testing.assert_allclose(shares, [0.0, 1.0], atol=1e-6)
    dut = ContactForceAllocator(P_OCS_O, NORMALS, 0.5, moving_forces="paper_shares")
    forces, feasible = evaluate(dut, F_O)
    assert feasible == 1.0
    np.testing.assert_allclose(forces, [[1.0, 0, 0], [0, 0, 0]], atol=1e-6)


def test_paper_shares_minimize_the_cost_of_eq_18_for_the_equal_shares_hold():
    # A resultant not normal to the squeeze: d_i = f . f_i^h = +-0.3 beta, so
    # the shares differ. Oracle: eq. (18) with Q_i = I minimized by SLSQP
    # over the simplex, for the hold wrenches of equal shares.
    F_t = np.array([0.3, 1.0, 0.0, 0.0, 0.0, 0.0])
    solver = HoldForceSolver(P_OCS_O, NORMALS, 0.5)
    equal_hold = hold_force(P_OCS_O, NORMALS, 0.5, np.outer([0.5, 0.5], F_t[:3]))
    F_h = contact_wrenches(P_OCS_O, equal_hold.forces)

    def cost(alpha):
        return 0.5 * sum(
            np.sum((a * F_t + F) ** 2) for a, F in zip(alpha, F_h, strict=True)
        )

    oracle = minimize(
        cost,
        [0.5, 0.5],
        method="SLSQP",
        bounds=[(0, 1)] * 2,
        constraints=[{"type": "eq", "fun": lambda alpha: alpha.sum() - 1}],
        options={"ftol": 1e-14},
    ).x
    shares = paper_shares(F_t, P_OCS_O, solver)
    assert abs(shares[0] - shares[1]) > 0.1
    np.testing.assert_allclose(shares, oracle, atol=1e-6)


def test_a_moving_force_mode_is_named():
    with pytest.raises(ValueError, match="moving_forces must be one of minimum_norm"):
        ContactForceAllocator(P_OCS_O, NORMALS, 0.5, moving_forces="even")


def test_a_zero_margin_commands_the_moving_forces_alone():
    dut = ContactForceAllocator(P_OCS_O, NORMALS, 0.5, hold_margin=0.0)
    forces, feasible = evaluate(dut, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    assert feasible == 1.0
    np.testing.assert_allclose(forces, [[0, 2 / 3, 0], [0, 1 / 3, 0]], atol=1e-12)


def test_a_zero_wrench_first_is_solved_and_held_feasible():
    dut = ContactForceAllocator(P_OCS_O, NORMALS, 0.5)
    forces, feasible = evaluate(dut, np.zeros(6))
    assert feasible == 1.0 and dut.get_output_port_feasible().size() == 1
    # No squeeze is needed; the SOCP's interior point leaves 4e-5 N at the
    # cones' apex.
    np.testing.assert_allclose(forces, 0.0, atol=1e-4)


@pytest.mark.parametrize(
    ("force", "moment", "feasible"),
    [(3.0, 2.5e-6, 1.0), (3.0, 3.5e-6, 0.0), (0.5, 0.8e-6, 1.0), (0.5, 1.5e-6, 0.0)],
)
def test_the_residual_tolerance_scales_with_the_wrench(force, moment, feasible):
    # A moment about the contact line, which no point force applies; the
    # tolerance is 1e-6 times the largest component, and 1e-6 below 1.
    dut = ContactForceAllocator(P_OCS_O, NORMALS, 0.5)
    _, found = evaluate(dut, [0.0, force, 0.0, moment, 0.0, 0.0])
    assert found == feasible


def test_normals_of_another_shape_are_named():
    with pytest.raises(ValueError, match=r"normals must have shape \(2, 3\), one per"):
        ContactForceAllocator(P_OCS_O, NORMALS[:1], 0.5)


def test_an_equal_wrench_is_not_solved_again(monkeypatch):
    calls = []
    solve = HoldForceSolver.solve
    monkeypatch.setattr(
        HoldForceSolver, "solve", lambda self, f: calls.append(1) or solve(self, f)
    )
    dut = ContactForceAllocator(P_OCS_O, NORMALS, 0.5)
    context = dut.CreateDefaultContext()
    port = dut.get_input_port_object_wrench()
    for F_O, solves in (([0, 1.0, 0, 0, 0, 0], 1), ([0, 1.0, 0, 0, 0, 0], 1),
                        ([0, 2.0, 0, 0, 0, 0], 2)):  # fmt: skip
        port.FixValue(context, F_O)
        dut.get_output_port_contact_forces().Eval(context)
        assert len(calls) == solves
