"""Before a point-contact carry: can the fingertips apply, and hold, every
resultant it commands? And, for the paper's shares, how must the object turn?

Sec. 4 steps 2-4 of Chen & Papavassilopoulos (errata item C6) over a carry.
The object's resultant F_O(t) = m R_OW (s''(t) d - g) (the carry is a
translation by d along a minimum-jerk s(t); no moment about O), sampled at
rest and along the carry. A resultant the moving forces miss, or that no
squeeze can hold, is an error naming its time, raised before anything is
simulated.

Notation: W world, O object frame at its center of mass; forces in N and
moments in N·m, about O, expressed in O unless said otherwise.
"""

import dataclasses
import math

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix

from coopdrake.diagrams.cooperative_plant import CooperativePlant
from coopdrake.diagrams.scenario import Scenario
from coopdrake.systems.contact_force_allocator import WRENCH_RESIDUAL_TOLERANCE
from coopdrake.systems.contact_forces import (
    HoldForceSolver,
    allocate_moving_forces,
    eta_from_mu,
    paper_shares,
)
from coopdrake.systems.grasp import point_contact_grasp_matrix
from coopdrake.systems.object_orientation import (
    reorientation,
    share_point,
    turned_grasp,
)
from coopdrake.systems.object_trajectory_source import minimum_jerk

#: Carry samples checked (with the rest before it).
CARRY_SAMPLES = 41


def carry_resultants(scenario: Scenario, mass: float, gravity_W) -> list:
    """(t, F_O) at rest (t = 0) and at CARRY_SAMPLES times of the carry, for
    an object of ``mass`` (kg) under gravity ``gravity_W`` (m/s^2, in W)."""
    R_OW = scenario.X_WO.GetDeterministicValue().rotation().inverse().matrix()
    gravity_W = np.asarray(gravity_W, dtype=float)
    samples = [(0.0, 0.0)]
    carry = scenario.carry
    if carry is not None:
        end = carry.start + carry.duration
        samples += [
            (float(t), minimum_jerk(t, carry.start, carry.duration)[2])
            for t in np.linspace(carry.start, end, CARRY_SAMPLES)
        ]
    displacement = np.zeros(3) if carry is None else np.asarray(carry.displacement)
    return [
        (t, np.r_[mass * R_OW @ (a * displacement - gravity_W), np.zeros(3)])
        for t, a in samples
    ]


def check_holdable(scenario: Scenario, cooperative: CooperativePlant) -> dict:
    """Raises ValueError, naming the first time, when the moving forces miss a
    resultant of the carry (``contact.moving_forces``) or no squeeze can hold
    it with the allocator's friction coefficient; returns the squeeze (N,
    the hold force's normal parts summed) of both methods at rest."""
    contact = scenario.contact
    p_OCs_O, normals_O = cooperative.p_OCs_O, cooperative.normals_O
    eta = eta_from_mu(contact.believed_mu)
    solvers = {
        method: HoldForceSolver(p_OCs_O, normals_O, eta, method)
        for method in ("socp", "paper")
    }
    W = point_contact_grasp_matrix(p_OCs_O)
    W_pinv = np.linalg.pinv(W)
    squeeze = {}
    resultants = carry_resultants(
        scenario, cooperative.object_mass, cooperative.gravity_W
    )
    for t, F_O in resultants:
        f_moving = allocate_moving_forces(
            contact.moving_forces, F_O, p_OCs_O, W_pinv, solvers[contact.method]
        )
        missed = float(np.abs(W @ f_moving.ravel() - F_O).max())
        if missed > WRENCH_RESIDUAL_TOLERANCE * max(1.0, np.abs(F_O).max()):
            raise ValueError(_missed_message(scenario, cooperative, t, F_O, missed))
        held = solvers[contact.method].solve(f_moving)
        if not held.feasible:
            raise ValueError(
                f"no squeeze can hold {object_name(scenario)} with allocator mu"
                f" {contact.believed_mu:g} at t = {t:.4g} s (method"
                f" {contact.method}): {held.reason}"
            )
        if t == 0.0 and not squeeze:
            for method, solver in solvers.items():
                result = solver.solve(f_moving)
                squeeze[method] = (
                    float(np.sum(result.forces * normals_O))
                    if result.feasible
                    else None
                )
    return squeeze


def _missed_message(scenario, cooperative, t, F_O, missed) -> str:
    """Why the moving forces miss F_O at time t, and, for the paper's
    shares, the turn that would let them apply it."""
    name = object_name(scenario)
    if scenario.contact.moving_forces == "minimum_norm":
        return (
            f"at t = {t:.4g} s no contact forces on {name} can apply the object"
            f" wrench: the least-squares ones miss it by {missed:.3g} N·m (point"
            " contacts apply no moment about a line through two of them: are the"
            " contacts, the center of mass and the lift in one plane?)"
        )
    answer, shares = _paper_reorientation(scenario, cooperative, F_O)
    shares_text = ", ".join(f"{share:.3g}" for share in shares)
    head = (
        f"at t = {t:.4g} s the paper's moving forces (shares"
        f" {shares_text}) leave {missed:.3g} N·m"
        f" of the object wrench unbalanced with {name} as it is turned"
    )
    if not answer.exists:
        return f"{head}, and no orientation balances them: {answer.reason}"
    R_WO_now = scenario.X_WO.GetDeterministicValue().rotation()
    turns = " or ".join(_turn_text(R_WO, R_WO_now) for R_WO in answer.nearest)
    return f"{head}; turning it {turns} balances them (--reorient)"


def object_name(scenario: Scenario) -> str:
    """The object model's file name without .sdf: "box"."""
    return scenario.object_model.rsplit("/", 1)[-1].removesuffix(".sdf")


def _paper_solver(scenario, cooperative) -> HoldForceSolver:
    return HoldForceSolver(
        cooperative.p_OCs_O,
        cooperative.normals_O,
        eta_from_mu(scenario.contact.believed_mu),
        scenario.contact.method,
    )


def _paper_reorientation(scenario, cooperative, F_O):
    """Step 2 for F_O (in O) with the paper's shares, in W: (the answer,
    the shares)."""
    R_WO = scenario.X_WO.GetDeterministicValue().rotation()
    shares = paper_shares(
        F_O, cooperative.p_OCs_O, _paper_solver(scenario, cooperative)
    )
    R = R_WO.matrix()
    F_t_W = np.r_[R @ F_O[:3], R @ F_O[3:]]
    p_OP_O = share_point(cooperative.p_OCs_O, shares)
    return reorientation(p_OP_O, F_t_W, R_WO), shares


def _turn_text(R_WO: RotationMatrix, R_WO_now: RotationMatrix) -> str:
    """ "by 90 degrees about (1, 0, 0) in W"."""
    turn = R_WO.multiply(R_WO_now.inverse()).ToAngleAxis()
    axis = ", ".join(f"{x:.3g}" for x in np.asarray(turn.axis()) + 0.0)
    return f"by {math.degrees(turn.angle()):.4g} degrees about ({axis}) in W"


def reorientations(scenario: Scenario, cooperative: CooperativePlant) -> list:
    """``scenario`` with the object's initial pose turned by each nearest
    rotation with which the paper's shares apply the resultant at rest (two
    on a tie), those whose turned grasp can hold every resultant of the
    carry; ValueError naming why when there are none."""
    name = object_name(scenario)
    mass, gravity_W = cooperative.object_mass, cooperative.gravity_W
    _, F_O = carry_resultants(scenario, mass, gravity_W)[0]
    answer, _ = _paper_reorientation(scenario, cooperative, F_O)
    if not answer.exists:
        raise ValueError(
            f"--reorient: no orientation lets the paper's moving forces hold {name}"
            f" at rest: {answer.reason}"
        )
    X_WO = scenario.X_WO.GetDeterministicValue()
    turned, reasons = [], []
    for R_WO in answer.nearest:
        candidate = dataclasses.replace(
            scenario, X_WO=Transform(RigidTransform(R_WO, X_WO.translation()))
        )
        what = f"turned {_turn_text(R_WO, X_WO.rotation())}, {name}"
        reason = _turned_grasp_fails(candidate, cooperative, what)
        if reason:
            reasons.append(reason)
        else:
            turned.append(candidate)
    if not turned:
        raise ValueError(f"--reorient: {'; '.join(reasons)}")
    return turned


def _turned_grasp_fails(turned: Scenario, cooperative, what: str) -> str:
    """Why the paper's shares in the turned grasp miss a resultant of the
    carry, or its turned cones cannot hold one ("": neither)."""
    contact = turned.contact
    R_WO = turned.X_WO.GetDeterministicValue().rotation()
    R = R_WO.matrix()
    solver = _paper_solver(turned, cooperative)
    for t, F_O in carry_resultants(
        turned, cooperative.object_mass, cooperative.gravity_W
    ):
        shares = paper_shares(F_O, cooperative.p_OCs_O, solver)
        F_t_W = np.r_[R @ F_O[:3], R @ F_O[3:]]
        grasp = turned_grasp(
            cooperative.p_OCs_O,
            cooperative.normals_O,
            eta_from_mu(contact.believed_mu),
            shares,
            F_t_W,
            R_WO,
            contact.method,
        )
        if grasp.balance_residual > WRENCH_RESIDUAL_TOLERANCE * max(
            1.0, np.abs(F_O).max()
        ):
            return (
                f"{what} leaves {grasp.balance_residual:.3g} N·m unbalanced at"
                f" t = {t:.4g} s"
            )
        if not grasp.hold.feasible:
            return (
                f"{what} cannot be held at t = {t:.4g} s with allocator mu"
                f" {contact.believed_mu:g}: {grasp.hold.reason}"
            )
    return ""
