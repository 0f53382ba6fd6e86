import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions

from coopdrake.systems.contact_forces import (
    HoldForceSolver,
    OptimalHoldForceProgram,
    contact_wrenches,
    eta_from_mu,
    friction_cone_margin,
    hold_force,
    hold_force_along_direction,
    hold_force_directions,
    moving_force_shares,
    optimal_hold_force,
)
from coopdrake.systems.grasp import point_contact_grasp_matrix

# Object A (errata item C1).
P_OCS_O = np.array([[-1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
NORMALS = np.array(
    [[np.sqrt(2) / 2, -np.sqrt(2) / 2, 0.0], [-np.sqrt(3) / 2, -0.5, 0.0]]
)
SQUEEZE = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
SEC_5_1_MOVING = np.array([[0.0, 2 / 3, 0.0], [0.0, 1 / 3, 0.0]])
SEC_5_2_MOVING = np.array([[0.0, 0.5, 0.0], [0.0, 0.5, 0.0]])


def test_eta_and_cone_margin():
    assert eta_from_mu(0.0) == 1.0
    np.testing.assert_allclose(eta_from_mu([np.sqrt(3)]), [0.5])
    n = np.array([0.0, 0.0, 1.0])
    assert friction_cone_margin([0.0, 0.0, 2.0], n, 0.5) == pytest.approx(1.0)
    # On the cone boundary: 60 degrees from the normal for eta = 0.5.
    edge = [np.sin(np.pi / 3), 0.0, np.cos(np.pi / 3)]
    assert friction_cone_margin(edge, n, 0.5) == pytest.approx(0.0, abs=1e-15)


def test_object_a_hold_direction_is_the_squeeze():
    directions = hold_force_directions(P_OCS_O, NORMALS)
    assert len(directions) == 1
    np.testing.assert_allclose(directions[0], SQUEEZE, atol=1e-15)
    W = point_contact_grasp_matrix(P_OCS_O)
    np.testing.assert_allclose(W @ directions[0].ravel(), 0.0, atol=1e-15)
    assert len(hold_force_directions(P_OCS_O)) == 1  # toward O works too


def test_object_a_section_5_1():
    result = hold_force_along_direction(NORMALS, 0.5, SEC_5_1_MOVING, SQUEEZE, P_OCS_O)
    (lo_1, hi_1), (lo_2, hi_2) = result.intervals
    # beta^2 - 8/3 beta + 4/9 = 0 and beta = 1/sqrt(3) (errata item C2).
    assert lo_1 == pytest.approx(4 / 3 + 2 * np.sqrt(3) / 3, abs=1e-12)
    assert lo_1 == pytest.approx(2.488, abs=5e-4)
    assert lo_2 == pytest.approx(0.577, abs=5e-4)
    assert hi_1 == hi_2 == np.inf
    assert result.feasible and result.scale == pytest.approx(2.488, abs=5e-4)
    np.testing.assert_allclose(
        result.forces, [[2.488, 0, 0], [-2.488, 0, 0]], atol=5e-4
    )
    np.testing.assert_allclose(
        result.wrenches, [[2.488, 0, 0, 0, 0, 0], [-2.488, 0, 0, 0, 0, 0]], atol=5e-4
    )
    margins = friction_cone_margin(SEC_5_1_MOVING + result.forces, NORMALS, 0.5)
    assert margins[0] == pytest.approx(0.0, abs=1e-12)  # contact 1 is on its cone
    assert margins[1] > 0.0


def test_object_a_section_5_2_and_equal_moving_shares():
    result = hold_force_along_direction(NORMALS, 0.5, SEC_5_2_MOVING, SQUEEZE, P_OCS_O)
    (lo_1, _), (lo_2, _) = result.intervals
    assert lo_1 == pytest.approx(1 + np.sqrt(3) / 2, abs=1e-12)  # 1.866
    assert lo_2 == pytest.approx(np.sqrt(3) / 2, abs=1e-12)  # 0.866, not 0.62
    assert result.scale == pytest.approx(1.866, abs=5e-4)
    F_t = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    alpha = moving_force_shares(F_t, result.wrenches, np.stack([np.eye(6)] * 2))
    np.testing.assert_allclose(alpha, [0.5, 0.5], atol=1e-12)


def test_socp_equals_the_paper_on_object_a():
    exact = optimal_hold_force(P_OCS_O, NORMALS, 0.5, SEC_5_1_MOVING)
    assert exact.feasible and exact.solver == "Clarabel"
    np.testing.assert_allclose(exact.forces, [[2.488, 0, 0], [-2.488, 0, 0]], atol=1e-3)


def test_a_program_solved_again_equals_a_fresh_one_bit_for_bit():
    # The cones of a built program are shifted in place for each moving force.
    program = OptimalHoldForceProgram(P_OCS_O, NORMALS, 0.5)
    first = program.solve(SEC_5_1_MOVING)
    second = program.solve(SEC_5_2_MOVING)
    np.testing.assert_array_equal(
        second.forces, optimal_hold_force(P_OCS_O, NORMALS, 0.5, SEC_5_2_MOVING).forces
    )
    assert not np.array_equal(first.forces, second.forces)
    for method in ("socp", "paper"):
        solver = HoldForceSolver(P_OCS_O, NORMALS, 0.5, method)
        solver.solve(SEC_5_1_MOVING)
        np.testing.assert_array_equal(
            solver.solve(SEC_5_2_MOVING).forces,
            hold_force(P_OCS_O, NORMALS, 0.5, SEC_5_2_MOVING, method).forces,
        )


def test_a_program_names_bad_normals():
    with pytest.raises(ValueError, match=r"normals must have shape \(N, 3\)"):
        OptimalHoldForceProgram(P_OCS_O, 5.0, 0.5)


def test_an_inadmissible_contact_is_infeasible_for_both_methods():
    # Contact 2's normal is perpendicular to the squeeze line: no squeeze can
    # bring its force into the cone, and the null space is that line alone.
    normals = np.array([NORMALS[0], [0.0, -1.0, 0.0]])
    paper = hold_force_along_direction(normals, 0.5, SEC_5_1_MOVING, SQUEEZE)
    assert not paper.feasible and "contact(s) [2]" in paper.reason
    assert np.isnan(paper.scale)
    exact = optimal_hold_force(P_OCS_O, normals, 0.5, SEC_5_1_MOVING)
    assert not exact.feasible
    assert "Infeasible" in exact.status


@st.composite
def round_grasps(draw):
    """2-4 contacts on a unit sphere around O, inner normals, a small load."""
    count = draw(st.integers(2, 4))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    directions = rng.normal(size=(count, 3))
    if count == 2:
        directions[1] = -directions[0] + 0.3 * rng.normal(size=3)
    p_OCs_O = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    eta = rng.uniform(0.3, 0.8, count)
    resultant = np.r_[rng.normal(scale=0.5, size=3), np.zeros(3)]
    W = point_contact_grasp_matrix(p_OCs_O)
    f_moving = (np.linalg.pinv(W) @ resultant).reshape(count, 3)
    if draw(st.booleans()):  # already inside every cone: pressing inward
        f_moving = f_moving - 3.0 * p_OCs_O
    return p_OCs_O, -p_OCs_O, eta, f_moving


@given(round_grasps())
def test_socp_holds_every_cone_and_never_loses_to_the_paper(grasp):
    p_OCs_O, normals, eta, f_moving = grasp
    paper = [
        hold_force_along_direction(normals, eta, f_moving, direction)
        for direction in hold_force_directions(p_OCs_O, normals)
    ]
    feasible = [result for result in paper if result.feasible]
    assume(feasible)
    exact = optimal_hold_force(p_OCs_O, normals, eta, f_moving)
    assert exact.feasible
    margins = friction_cone_margin(f_moving + exact.forces, normals, eta)
    assert margins.min() >= -1e-6
    W = point_contact_grasp_matrix(p_OCs_O)
    np.testing.assert_allclose(W @ exact.forces.ravel(), 0.0, atol=1e-6)
    assert exact.cost <= min(result.cost for result in feasible) + 1e-6
    if friction_cone_margin(f_moving, normals, eta).min() > 0.0:
        # Inside the cones already: no hold force, and never a pull.
        assert exact.cost <= 1e-9
        assert min(result.cost for result in feasible) == 0.0


def shares_by_qp(F_t, F_h, Q):
    count = len(F_h)
    prog = MathematicalProgram()
    alpha = prog.NewContinuousVariables(count, "alpha")
    H = np.diag([F_t @ Q_i @ F_t for Q_i in Q])
    g = np.array([F_t @ Q_i @ F_h_i for Q_i, F_h_i in zip(Q, F_h, strict=True)])
    prog.AddQuadraticCost(H, g, alpha, True)
    prog.AddLinearEqualityConstraint(np.ones((1, count)), [1.0], alpha)
    prog.AddBoundingBoxConstraint(0.0, 1.0, alpha)
    options = SolverOptions()
    for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
        options.SetOption(ClarabelSolver.id(), name, 1e-12)
    result = ClarabelSolver().Solve(prog, None, options)
    assert result.is_success()
    return result.GetSolution(alpha)


@given(st.integers(2, 6), st.integers(0, 2**32 - 1))
def test_moving_shares_equal_a_qp(count, seed):
    rng = np.random.default_rng(seed)
    F_t = rng.normal(size=6)
    F_h = rng.normal(scale=rng.uniform(0.1, 3.0), size=(count, 6))
    roots = rng.normal(size=(count, 6, 6))
    Q = roots @ roots.transpose(0, 2, 1) + 0.1 * np.eye(6)
    alpha = moving_force_shares(F_t, F_h, Q)
    assert alpha.sum() == pytest.approx(1.0, abs=1e-12)
    assert alpha.min() >= 0.0
    np.testing.assert_allclose(alpha, shares_by_qp(F_t, F_h, Q), atol=1e-8)


def test_moving_shares_of_a_zero_resultant_are_uniform():
    np.testing.assert_array_equal(
        moving_force_shares(np.zeros(6), np.ones((4, 6)), np.stack([np.eye(6)] * 4)),
        np.full(4, 0.25),
    )


def test_contact_wrenches_take_moments_about_o():
    wrenches = contact_wrenches([[1.0, 0, 0], [0, 1.0, 0]], [[0, 1.0, 0], [1.0, 0, 0]])
    np.testing.assert_allclose(wrenches[:, 3:], [[0, 0, 1.0], [0, 0, -1.0]])


@pytest.mark.parametrize(
    "normals, eta, f_moving, message",
    [
        (NORMALS * 1.01, 0.5, SEC_5_1_MOVING, "normals must be unit vectors"),
        (NORMALS, 0.0, SEC_5_1_MOVING, r"eta must lie in \(0, 1\]"),
        (NORMALS, 1.5, SEC_5_1_MOVING, r"eta must lie in \(0, 1\]"),
        (NORMALS, [0.5, 0.5, 0.5], SEC_5_1_MOVING, r"eta must be a scalar or have"),
        (NORMALS, 0.5, SEC_5_1_MOVING[:1], r"f_moving must have shape \(2, 3\)"),
        (NORMALS, 0.5, SEC_5_1_MOVING * np.nan, "f_moving must be finite"),
        (NORMALS[:, :2], 0.5, SEC_5_1_MOVING, r"normals must have shape \(N, 3\)"),
    ],
)
def test_bad_contact_input_is_named(normals, eta, f_moving, message):
    with pytest.raises(ValueError, match=message):
        hold_force_along_direction(normals, eta, f_moving, SQUEEZE)


def test_other_bad_input_is_named():
    with pytest.raises(ValueError, match="mu must be >= 0"):
        eta_from_mu(-0.1)
    with pytest.raises(ValueError, match=r"normals must have shape \(2, 3\)"):
        optimal_hold_force(
            P_OCS_O, np.vstack([NORMALS, NORMALS[:1]]), 0.5, np.zeros((3, 3))
        )
    with pytest.raises(ValueError, match="Q must be positive definite"):
        moving_force_shares(np.ones(6), np.ones((2, 6)), np.zeros((2, 6, 6)))
    with pytest.raises(ValueError, match="Q must be symmetric"):
        moving_force_shares(np.ones(6), np.ones((2, 6)), np.triu(np.ones((2, 6, 6))))
    with pytest.raises(ValueError, match=r"direction must have shape \(2, 3\)"):
        hold_force_along_direction(NORMALS, 0.5, SEC_5_1_MOVING, [1.0, 0, 0])


# Object A with moving forces already inside both cones: 5 N along each
# inner normal plus a little friction.
INSIDE = 5.0 * NORMALS + np.array([[0.0, 0.0, 0.5], [0.0, 0.0, -0.5]])


@pytest.mark.parametrize("method", ["socp", "paper"])
def test_a_moving_force_inside_the_cones_needs_no_hold_force(method):
    assert friction_cone_margin(INSIDE, NORMALS, 0.5).min() > 0.0
    result = hold_force(P_OCS_O, NORMALS, 0.5, INSIDE, method)
    assert result.feasible
    np.testing.assert_allclose(result.forces, 0.0, atol=1e-7)  # never a pull


def test_the_paper_method_admits_no_negative_beta():
    # Along the squeeze, beta < 0 (a pull) would still be inside the cones.
    result = hold_force_along_direction(NORMALS, 0.5, INSIDE, SQUEEZE)
    assert result.scale == 0.0
    assert all(lo >= 0.0 for lo, _ in result.intervals)


class _SuccessfulButWrong:
    """A solver that reports success with an answer outside the cones."""

    def __init__(self, program):
        self._program = program

    def Solve(self, prog):
        solution = self._program._Z.T @ np.r_[-SQUEEZE.ravel()]  # a pull
        result = ClarabelSolver().Solve(prog)
        assert result.is_success()

        class Result:
            def get_solution_result(self):
                return result.get_solution_result()

            def is_success(self):
                return True

            def GetSolution(self, variables):
                return 10.0 * solution

        return Result()

    def SolverName(self):
        return "wrong"


def test_an_answer_outside_a_cone_is_infeasible_whatever_the_solver_says():
    program = OptimalHoldForceProgram(P_OCS_O, NORMALS, 0.5)
    program._solver = _SuccessfulButWrong(program)
    result = program.solve(SEC_5_1_MOVING)
    assert not result.feasible


def test_a_direction_leaving_the_cone_bounds_beta_from_above():
    # n.u < 0: the part pulls out of contact 2; beta is bounded from above.
    n = np.array([0.0, 0.0, 1.0])
    u = np.array([0.0, 0.0, -1.0])
    lo, hi = hold_force_along_direction([n], 0.5, [[0.0, 0.0, 4.0]], [u]).intervals[0]
    assert (lo, hi) == (0.0, 4.0)  # pushing less, until it lets go


def test_a_degenerate_quadratic_is_a_linear_rule():
    # u along the normal with eta = 1 (no friction): a = 0, a linear rule.
    n = np.array([0.0, 0.0, 1.0])
    result = hold_force_along_direction([n], 1.0, [[0.0, 0.0, -2.0]], [n])
    assert result.intervals[0] == (pytest.approx(2.0), np.inf)
    # u tangential with eta = 1 and f on the normal: a = b = 0, c > 0.
    tangent = np.array([1.0, 0.0, 0.0])
    free = hold_force_along_direction([n], 1.0, [[0.0, 0.0, 2.0]], [tangent])
    assert free.intervals[0] == (0.0, 0.0)


def test_two_contacts_always_leave_a_squeeze():
    # W f = 0 with f_1 = -f_2 along p_1 - p_2: the null space never vanishes.
    rng = np.random.default_rng(5)
    for _ in range(20):
        points = rng.normal(size=(2, 3))
        W = point_contact_grasp_matrix(points)
        assert 6 - np.linalg.matrix_rank(W) == 1


def test_the_paper_method_with_no_feasible_direction_says_why():
    normals = np.array([NORMALS[0], [0.0, -1.0, 0.0]])
    result = hold_force(P_OCS_O, normals, 0.5, SEC_5_1_MOVING, "paper")
    assert not result.feasible and np.isnan(result.forces).all()
    assert result.reason == "no inward direction"
