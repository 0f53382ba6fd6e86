"""Sec. 4 steps 2-4 and Sec. 5.2 of the point-contact paper (errata item C6).

The oracle for the closed form is a numerical search over SO(3): least
squares on the balance from many starts decides whether an orientation
exists, and SLSQP on the turn's rotation vector finds the smallest turn.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RollPitchYaw, RotationMatrix
from scipy.linalg import null_space
from scipy.optimize import least_squares, minimize, root

from coopdrake.systems.contact_forces import hold_force
from coopdrake.systems.object_orientation import (
    balancing_orientation,
    balancing_targets,
    reorientation,
    share_point,
    smallest_turn,
    turned_grasp,
)
from tests.systems.test_contact_forces import NORMALS, P_OCS_O

#: Object A's resultant at rest: the weight (0, -1, 0) N carried, no moment.
F_T_HOLD = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
EQUAL_SHARES = np.array([0.5, 0.5])


def moment_about_o(p_OCs_W, forces_W) -> np.ndarray:
    """sum_i p_i x f_i, N·m, term by term."""
    return sum(np.cross(p, f) for p, f in zip(p_OCs_W, forces_W, strict=True))


def test_object_a_equal_shares_cannot_be_applied_unturned():
    moving = np.outer(EQUAL_SHARES, F_T_HOLD[:3])
    np.testing.assert_allclose(moment_about_o(P_OCS_O, moving), [0, 0, 0.5])
    answer = reorientation(share_point(P_OCS_O, EQUAL_SHARES), F_T_HOLD)
    assert answer.exists
    assert all(not np.allclose(R.matrix(), np.eye(3)) for R in answer.nearest)
    # The nearest turns: +-90 degrees about z, a tie, both returned.
    assert answer.turn_angle == pytest.approx(np.pi / 2, abs=1e-12)
    expected = [
        RotationMatrix.MakeZRotation(a).matrix() for a in (np.pi / 2, -np.pi / 2)
    ]
    assert len(answer.nearest) == 2
    for R_WO, R_expected in zip(answer.nearest, expected, strict=True):
        np.testing.assert_allclose(R_WO.matrix(), R_expected, atol=1e-12)
        p_OCs_W = P_OCS_O @ R_WO.matrix().T
        np.testing.assert_allclose(moment_about_o(p_OCs_W, moving), 0.0, atol=1e-12)


def test_object_a_turned_is_held_by_half_a_newton():
    """Turned by +-90 degrees, the contact line is along the lift: the
    squeeze beta must cancel the moving force (0, 0.5, 0) of the contact it
    pushes away from the other, so beta = 0.5, where that contact's force
    vanishes (its cone's apex); not the 1.866 N of R = I (errata item C3).
    """
    answer = reorientation(share_point(P_OCS_O, EQUAL_SHARES), F_T_HOLD)
    for R_WO in answer.nearest:
        grasp = turned_grasp(P_OCS_O, NORMALS, 0.5, EQUAL_SHARES, F_T_HOLD, R_WO)
        assert grasp.balance_residual <= 1e-12
        assert grasp.hold.feasible
        squeeze = np.linalg.norm(grasp.hold.forces, axis=1)
        np.testing.assert_allclose(squeeze, [0.5, 0.5], atol=1e-6)
        # The paper's own direction method in the turned configuration agrees.
        R = R_WO.matrix()
        paper = hold_force(P_OCS_O @ R.T, NORMALS @ R.T, 0.5, grasp.f_moving_W, "paper")
        np.testing.assert_allclose(paper.forces, grasp.hold.forces, atol=1e-6)
    unturned = turned_grasp(
        P_OCS_O, NORMALS, 0.5, EQUAL_SHARES, F_T_HOLD, RotationMatrix()
    )
    assert unturned.balance_residual == pytest.approx(0.5, abs=1e-15)
    assert np.linalg.norm(unturned.hold.forces[0]) == pytest.approx(1 + np.sqrt(3) / 2)


def test_a_turn_that_balances_may_leave_the_cones_infeasible():
    # Object A at +90 degrees with a friction so low (mu = 0.3, eta = 0.958)
    # that contact 1's normal, 45 degrees off the contact line, admits no
    # squeeze along it.
    answer = reorientation(share_point(P_OCS_O, EQUAL_SHARES), F_T_HOLD)
    grasp = turned_grasp(
        P_OCS_O, NORMALS, 1 / np.sqrt(1 + 0.3**2), EQUAL_SHARES, F_T_HOLD,
        answer.nearest[0],
    )  # fmt: skip
    assert grasp.balance_residual <= 1e-12
    assert not grasp.hold.feasible


def test_a_share_point_at_o_balances_in_every_orientation():
    # Three unequal contacts whose share point is O (the paper's object D
    # is not specified in our copy, errata item C1).
    shares = np.array([0.5, 0.3, 0.2])
    r_1, r_2 = np.array([-0.3, 0.1, 0.05]), np.array([0.4, -0.2, 0.1])
    r_3 = -(shares[0] * r_1 + shares[1] * r_2) / shares[2]
    p = share_point([r_1, r_2, r_3], shares)
    np.testing.assert_allclose(p, 0.0, atol=1e-15)
    R_now = RotationMatrix(RollPitchYaw(0.3, -0.7, 1.1))
    answer = reorientation(p, [0.2, -0.1, 1.0, 0, 0, 0], R_now)
    assert answer.exists and answer.targets_W is None and answer.turn_angle == 0.0
    assert np.array_equal(answer.nearest[0].matrix(), R_now.matrix())
    blocked = reorientation(p, [0.2, -0.1, 1.0, 0, 0, 0.01], R_now)
    assert not blocked.exists and "no moment" in blocked.reason


@pytest.mark.parametrize(
    ("F_t", "exists", "targets", "reason"),
    [
        ([0, 0, 0, 0, 0, 0], True, None, ""),
        ([0, 0, 0, 0.1, 0, 0], False, [], "no moment"),
        ([0, 0, 2, 0, 0, 1e-3], False, [], "along f_t"),
        # Past the balance tolerance (1e-9 N·m here) along f_t, and within it.
        ([0, 0, 2, 0, 1.0, 1e-8], False, [], "along f_t"),
        ([0, 0, 2, 0, 1.0, 1e-10], True, [[-0.5, 0, 0]], ""),
        # |tau| = |p| |f|: one target, v = f x tau / |f|^2.
        ([0, 0, 2, 0, 1.0, 0], True, [[-0.5, 0, 0]], ""),
        ([0, 0, 2, 0, 1.0 + 1e-6, 0], False, [], "exceeds |p|"),
    ],
)
def test_the_special_cases_and_the_edge_of_the_lever(F_t, exists, targets, reason):
    p = np.array([0.3, 0.0, 0.4])  # |p| = 0.5 m
    found, why, found_targets = balancing_targets(p, F_t)
    assert found == exists and reason in why
    if targets is None:
        assert found_targets is None
    else:
        np.testing.assert_allclose(
            np.reshape(found_targets, (-1, 3)), np.reshape(targets, (-1, 3))
        )
    if exists and targets:
        answer = reorientation(p, F_t)
        R_p = answer.nearest[0].multiply(p)
        np.testing.assert_allclose(np.cross(R_p, F_t[:3]), F_t[3:], atol=1e-9)


@pytest.mark.parametrize(
    "a",
    [
        [0.0, 0.6, 0.8],
        [0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [0.3, -0.5, 0.7],  # a x e_x is not a unit vector
        [0.6, -0.8, 0.1],  # the world axis least along a is z
        [0.1, 0.2, 0.3],  # a . -a rounds to -0.9999999999999999
    ],
)
def test_the_smallest_turn_of_opposite_directions_is_a_half_turn(a):
    a = np.array(a)
    R = smallest_turn(a, -a)
    np.testing.assert_allclose(R.multiply(a), -a, atol=1e-15)
    assert R.ToAngleAxis().angle() == pytest.approx(np.pi)
    assert np.array_equal(smallest_turn(a, 2 * a).matrix(), np.eye(3))
    x = np.array([1.0, 0.0, 0.0])  # a . b is exactly 1 here
    assert np.array_equal(smallest_turn(x, 3 * x).matrix(), np.eye(3))


def turn_angle(R_WO: RotationMatrix, R_WO_now: RotationMatrix) -> float:
    return R_WO.multiply(R_WO_now.inverse()).ToAngleAxis().angle()


def test_object_a_turned_about_the_lift_still_ties_at_90_degrees():
    R_now = RotationMatrix.MakeYRotation(0.7)
    answer = reorientation(share_point(P_OCS_O, EQUAL_SHARES), F_T_HOLD, R_now)
    assert answer.turn_angle == pytest.approx(np.pi / 2, abs=1e-12)
    assert len(answer.nearest) == 2


def test_a_tie_that_rounding_splits_still_returns_both():
    f = np.array([0.3, 0.3, 0.3])
    p = np.cross(f, [1.0, 2.0, 3.0])  # normal to f: +-90 degrees either way
    answer = reorientation(p, np.r_[f, 0.0, 0.0, 0.0])
    angles = [turn_angle(R_WO, RotationMatrix()) for R_WO in answer.nearest]
    assert len(angles) == 2 and angles[0] != angles[1]  # by 2e-16 rad
    np.testing.assert_allclose(angles, np.pi / 2, atol=1e-12)


def test_every_spin_of_the_family_balances_and_no_spin_turns_less():
    # Three unequal contacts with unequal shares.
    p_OCs_O = np.array([[0.3, -0.2, 0.1], [-0.1, 0.25, 0.0], [0.05, 0.0, 0.4]])
    shares = np.array([0.5, 0.3, 0.2])
    normals_O = -p_OCs_O / np.linalg.norm(p_OCs_O, axis=1, keepdims=True)
    p = share_point(p_OCs_O, shares)
    R_now = RotationMatrix(RollPitchYaw(0.4, 0.2, -0.9))
    f = np.array([0.3, -0.2, 1.0])
    tau = np.cross(RotationMatrix(RollPitchYaw(1.0, 2.0, 3.0)).multiply(p), f)
    F_t = np.r_[f, tau]
    answer = reorientation(p, F_t, R_now)
    assert len(answer.targets_W) == 2
    for v in answer.targets_W:
        for spin in np.linspace(-np.pi, np.pi, 9):
            R_WO = balancing_orientation(p, v, R_now, spin)
            np.testing.assert_allclose(R_WO.multiply(p), v, atol=1e-12)
            assert turn_angle(R_WO, R_now) >= answer.turn_angle - 1e-12
            grasp = turned_grasp(p_OCs_O, normals_O, 0.9, shares, F_t, R_WO)
            assert grasp.balance_residual <= 1e-12
            p_OCs_W = [R_WO.multiply(r) for r in p_OCs_O]
            np.testing.assert_allclose(
                moment_about_o(p_OCs_W, grasp.f_moving_W), tau, atol=1e-12
            )
    members = [balancing_orientation(p, v, R_now) for v in answer.targets_W]
    angles = [turn_angle(R_WO, R_now) for R_WO in members]
    assert min(angles) == pytest.approx(answer.turn_angle, abs=1e-12)
    nearest = answer.nearest[0].matrix()
    assert any(np.allclose(nearest, R_WO.matrix(), atol=1e-12) for R_WO in members)


def cross(a, b):
    """a x b, written out (np.cross costs more than the search's arithmetic)."""
    return np.array(
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    )


def rotate(w, x):
    """x turned by the rotation vector w (Rodrigues' formula)."""
    angle = np.sqrt(w @ w)
    if angle < 1e-12:
        return x + cross(w, x)
    k = w / angle
    return (
        x * np.cos(angle)
        + cross(k, x) * np.sin(angle)
        + k * (k @ x) * (1 - np.cos(angle))
    )


def search_so3(q_W, F_t, starts):
    """(exists, smallest turn angle) by numerical search over rotation
    vectors w of the turn applied to the object (q_W = R_WO_now p): least
    squares on the balance decides; SLSQP on |w|^2 under the balance, then
    Newton on its KKT conditions, measures the least angle."""
    f, tau = F_t[:3], F_t[3:]
    scale = max(1.0, np.linalg.norm(q_W) * np.linalg.norm(f), np.linalg.norm(tau))

    def residual(w):
        return cross(rotate(w, q_W), f) - tau

    fits = [
        least_squares(residual, w_0, method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12)
        for w_0 in starts
    ]
    if min(np.linalg.norm(fit.fun) for fit in fits) > 1e-9 * scale:
        return False, np.nan
    basis = null_space(f[None])  # the balance has two independent rows

    def balance(w):
        return basis.T @ residual(w)

    def jacobian(w, h=1e-6):
        return np.column_stack(
            [(balance(w + h * e) - balance(w - h * e)) / (2 * h) for e in np.eye(3)]
        )

    def kkt(x):
        return np.r_[2 * x[:3] - jacobian(x[:3]).T @ x[3:], balance(x[:3])]

    # One SLSQP start per balancing family: the fits grouped by where they
    # take q_W, the least turn of each group first.
    balanced = sorted(
        (_shortest(fit.x) for fit in fits if np.linalg.norm(fit.fun) <= 1e-9 * scale),
        key=np.linalg.norm,
    )
    images = []
    angles = []
    for w_0 in balanced:
        image = rotate(w_0, q_W)
        if any(np.linalg.norm(image - seen) <= 1e-6 * scale for seen in images):
            continue
        images.append(image)
        turn = minimize(
            lambda w: w @ w,
            w_0,
            jac=lambda w: 2 * w,
            method="SLSQP",
            constraints=[{"type": "eq", "fun": balance}],
            options={"ftol": 1e-6, "maxiter": 100},
        )
        multipliers = np.linalg.lstsq(jacobian(turn.x).T, 2 * turn.x, rcond=None)[0]
        w = root(kkt, np.r_[turn.x, multipliers], method="hybr", tol=1e-14).x[:3]
        if np.linalg.norm(residual(w)) <= 1e-10 * scale and w @ w <= np.pi**2 + 1e-9:
            angles.append(np.sqrt(w @ w))
    return True, min(angles)


def _shortest(w):
    """The rotation vector of angle <= pi of the rotation w."""
    angle = np.sqrt(w @ w) % (2 * np.pi)
    return w / np.linalg.norm(w) * (angle - 2 * np.pi * (angle > np.pi))


def random_case(rng, kind: str):
    p = rng.normal(size=3) * rng.uniform(0.05, 1.0)
    f = rng.normal(size=3) * rng.uniform(0.1, 5.0)
    R_now = RotationMatrix(AngleAxis(rng.uniform(0.1, 3.0), _unit(rng.normal(size=3))))
    if kind == "balanced":
        # Away from the edge |tau| = |p| |f| (tested on its own above), where
        # the two balancing families nearly meet and SLSQP may hop between
        # them.
        tau = np.cross(rotate(rng.normal(size=3), p), f)
        while np.linalg.norm(tau) > 0.95 * np.linalg.norm(p) * np.linalg.norm(f):
            tau = np.cross(rotate(rng.normal(size=3), p), f)
    elif kind == "along":
        tau = np.cross(rng.normal(size=3), f) * 0.1 + 0.2 * np.linalg.norm(p) * f
    else:  # too long a lever
        normal = _unit(np.cross(f, rng.normal(size=3)))
        tau = normal * 1.5 * np.linalg.norm(p) * np.linalg.norm(f)
    return p, np.r_[f, tau], R_now


def _unit(x):
    return x / np.linalg.norm(x)


def test_the_closed_form_agrees_with_a_search_over_so3_on_200_cases():
    rng = np.random.default_rng(20261225)
    kinds = ["balanced"] * 140 + ["along"] * 30 + ["lever"] * 30
    for kind in kinds:
        p, F_t, R_now = random_case(rng, kind)
        starts = [np.zeros(3), *rng.uniform(-np.pi, np.pi, size=(9, 3))]
        exists, angle = search_so3(R_now.multiply(p), F_t, starts)
        answer = reorientation(p, F_t, R_now)
        assert answer.exists == exists == (kind == "balanced"), kind
        if exists:
            assert answer.turn_angle == pytest.approx(angle, abs=1e-6)
            for R_WO in answer.nearest:
                np.testing.assert_allclose(
                    np.cross(R_WO.multiply(p), F_t[:3]), F_t[3:], atol=1e-9
                )


# |p| = 0.65 m and |f_t| = 20 N: the balance tolerance is 1e-9 * |p| |f_t|
# = 1.3e-8 N·m, and the lever's slack tolerance / |f_t| = 6.5e-10 m.
P_EDGE = np.array([0.39, 0.0, 0.52])
F_EDGE = np.array([0.0, 0.0, 20.0])


@pytest.mark.parametrize(
    ("along", "lever", "exists"),
    [
        (0.5e-8, 0.65, True),  # along f_t, within 1.3e-8 N·m
        (3e-8, 0.65, False),  # past it
        (0.0, 0.65 + 3e-10, True),  # a lever within the slack: one target
        (0.0, 0.65 + 3e-9, False),  # past it
    ],
)
def test_the_tolerances_scale_with_the_lever_and_the_force(along, lever, exists):
    tau = np.array([0.0, lever * 20.0, along])  # |tau_perp| / |f| = lever
    found, why, targets = balancing_targets(P_EDGE, np.r_[F_EDGE, tau])
    assert found == exists, why
    if exists:
        (v,) = targets  # one target, of length |p|, along f x tau
        np.testing.assert_allclose(v, [-0.65, 0.0, 0.0], atol=1e-9)
        assert np.linalg.norm(v) == pytest.approx(0.65, rel=1e-12)


def test_a_nearer_target_is_returned_alone():
    # Targets v = (0.2, +-0.458, 0) m from q = R_z(0.4) (0.5, 0, 0): turns of
    # 0.76 and 1.56 rad, less than a radian apart.
    R_now = RotationMatrix.MakeZRotation(0.4)
    answer = reorientation([0.5, 0.0, 0.0], [0, 1, 0, 0, 0, 0.2], R_now)
    angles = [
        np.arccos(np.clip(R_now.multiply([0.5, 0, 0]) @ v / 0.25, -1, 1))
        for v in answer.targets_W
    ]
    assert 0.0 < abs(angles[0] - angles[1]) < 1.0
    assert len(answer.nearest) == 1
    assert answer.turn_angle == pytest.approx(min(angles), abs=1e-12)


def test_the_answers_cannot_be_changed():
    answer = reorientation([0.5, 0.0, 0.0], F_T_HOLD)
    with pytest.raises(dataclasses.FrozenInstanceError):
        answer.exists = False
    grasp = turned_grasp(
        P_OCS_O, NORMALS, 0.5, EQUAL_SHARES, F_T_HOLD, answer.nearest[0]
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        grasp.balance_residual = 0.0


@pytest.mark.parametrize(
    ("p", "F_t", "exists"),
    [
        # Along f_t only (no lever): the tolerance is 1e-9 |p| |f_t| =
        # 1.3e-8 N·m at |p| |f_t| = 13 N·m ...
        (P_EDGE, [0, 0, 20, 0, 0, 0.5e-8], True),
        (P_EDGE, [0, 0, 20, 0, 0, 1.7e-8], False),
        # ... and 1e-9 N·m below 1 N·m.
        ([0.1, 0, 0], [0, 0, 2, 0, 0, 0.8e-9], True),
        ([0.1, 0, 0], [0, 0, 2, 0, 0, 1.5e-9], False),
    ],
)
def test_the_tolerance_along_f_t_is_relative_above_1_n_m_only(p, F_t, exists):
    found, why, _ = balancing_targets(p, F_t)
    assert found == exists, why


def test_at_the_edges_of_the_tolerance_the_documented_side_wins():
    # |p| |f_t| exactly the tolerance (1e-9 N·m): no moment, every orientation.
    assert balancing_targets([1e-9, 0, 0], [0, 0, 1, 0, 0, 0])[2] is None
    # |tau_t| exactly the tolerance with no moment: still balanced.
    assert balancing_targets([0, 0, 0], [0, 0, 1, 1e-9, 0, 0])[0]
    # tau_t along f_t by exactly the tolerance: not rejected.
    found, _, targets = balancing_targets([0.5, 0, 0], [0, 0, 2, 0, 0, 1e-9])
    assert found and len(targets) == 2
