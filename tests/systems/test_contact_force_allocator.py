import numpy as np
import pytest

from coopdrake.systems.contact_force_allocator import ContactForceAllocator
from coopdrake.systems.contact_forces import friction_cone_margin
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
