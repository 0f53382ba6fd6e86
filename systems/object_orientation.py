"""Can the paper's moving forces be applied, and how must the object turn?

Steps 2-4 of the algorithm at the end of Sec. 4 of Chen & Papavassilopoulos
(errata item C6). The moving forces f_i = alpha_i f_t all point along the
resultant force (eq. 15). At the contact points R_WO r_i their moment about O
is (R_WO p) x f_t, with p = sum_i alpha_i r_i the share point. So they produce
the resultant F_t = (f_t; tau_t) exactly when the object is turned so that
v = R_WO p solves

    v x f_t = tau_t,    |v| = |p|.

For f_t != 0 that needs tau_t . f_t = 0 and |tau_t| <= |p| |f_t|; then
v = (f_t x tau_t) / |f_t|^2 + s f_t / |f_t|, s = +-sqrt(|p|^2 - |tau_t|^2 /
|f_t|^2): one or two targets. With p = 0 or f_t = 0 the moment is zero in
every orientation, so every orientation works when tau_t = 0 and none
otherwise. Step 3 then holds the object in the turned configuration, whose
contact normals and cones have turned with it (``turned_grasp``).

Notation: W world, O object frame at its center of mass; R_WO the object's
orientation; p_OCs_O contact points r_i (N, 3), m, in O; P the share point
(p_OP_O = p, m, in O); F_t = (f_t; tau_t) about O, expressed in W, N and N·m.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix

from coopdrake.systems.argument_checks import as_float_array, as_points, as_vector
from coopdrake.systems.contact_forces import HoldForce, hold_force

#: Relative tolerance on the balance (v x f_t = tau_t), scaled by
#: max(1, |p| |f_t|, |tau_t|) N·m.
BALANCE_TOLERANCE = 1e-9
#: Turn angles within this of the smallest tie (rad).
TIE_TOLERANCE = 1e-12


@dataclass(frozen=True)
class Reorientation:
    """Step 2's answer for one resultant F_t.

    exists: some R_WO makes (R_WO p) x f_t = tau_t; ``reason`` says why not.
    p_OP_O: the share point p, m, in O.
    targets_W: the vectors v = R_WO p that balance, m, in W: one or two;
        empty when none exists; None when every orientation balances.
    nearest: the balancing orientations R_WO of smallest turn from R_WO_now
        (two on a tie, such as +-90 degrees); empty when none exists.
    turn_angle: the angle of R_WO R_WO_now^-1 of ``nearest``, rad (nan: none).
    """

    exists: bool
    reason: str
    p_OP_O: np.ndarray
    targets_W: list | None
    nearest: list
    turn_angle: float


def share_point(p_OCs_O, shares) -> np.ndarray:
    """p = sum_i alpha_i r_i, m, in O, for shares alpha (N,)."""
    p_OCs_O = as_points(p_OCs_O, "p_OCs_O")
    shares = as_vector(shares, p_OCs_O.shape[0], "shares")
    return shares @ p_OCs_O


def balancing_targets(p_OP_O, F_t_W) -> tuple[bool, str, list | None]:
    """The vectors v (m, in W) with v x f_t = tau_t and |v| = |p|.

    Returns (exists, reason, targets): targets None when every orientation
    balances (p = 0 or f_t = 0, with tau_t = 0).
    """
    p = as_vector(p_OP_O, 3, "p_OP_O")
    F_t_W = as_vector(F_t_W, 6, "F_t_W")
    f, tau = F_t_W[:3], F_t_W[3:]
    p_norm, f_norm, tau_norm = (float(np.linalg.norm(x)) for x in (p, f, tau))
    tolerance = BALANCE_TOLERANCE * max(1.0, p_norm * f_norm, tau_norm)
    if p_norm * f_norm <= tolerance:
        if tau_norm <= tolerance:
            return True, "", None
        return (
            False,
            f"the moving forces have no moment (|p| = {p_norm:.4g} m, |f_t| ="
            f" {f_norm:.4g} N), but |tau_t| = {tau_norm:.4g} N·m",
            [],
        )
    f_hat = f / f_norm
    along = float(tau @ f_hat)
    if abs(along) > tolerance:
        return (
            False,
            f"tau_t has {along:.4g} N·m along f_t; forces along f_t have no"
            " moment about it",
            [],
        )
    lever = float(np.linalg.norm(tau - along * f_hat)) / f_norm
    if lever > p_norm + tolerance / f_norm:
        return (
            False,
            f"|tau_t| / |f_t| = {lever:.4g} m exceeds |p| = {p_norm:.4g} m",
            [],
        )
    v_0 = np.cross(f, tau) / f_norm**2
    s = math.sqrt(max(p_norm**2 - lever**2, 0.0))
    if s * f_norm <= tolerance:
        return True, "", [v_0 * (p_norm / lever)]
    return True, "", [v_0 + s * f_hat, v_0 - s * f_hat]


def smallest_turn(a, b) -> RotationMatrix:
    """The rotation of smallest angle taking direction a to direction b (in W).

    About a x b by the angle between them. For opposite directions every
    half-turn about an axis normal to a is as small: the one about a x e,
    e the world axis least along a, is returned.
    """
    a = as_vector(a, 3, "a")
    b = as_vector(b, 3, "b")
    a_hat, b_hat = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a_hat, b_hat)
    sine, cosine = float(np.linalg.norm(axis)), float(a_hat @ b_hat)
    if sine <= 1e-15 and cosine > 0.0:
        return RotationMatrix()
    if sine <= 1e-15:
        axis = np.cross(a_hat, np.eye(3)[np.argmin(np.abs(a_hat))])
        return RotationMatrix(AngleAxis(math.pi, axis / np.linalg.norm(axis)))
    return RotationMatrix(AngleAxis(math.atan2(sine, cosine), axis / sine))


def balancing_orientation(p_OP_O, v_W, R_WO_now, spin: float = 0.0):
    """One member of the family of orientations with R_WO p = v.

    R_WO = R(v, spin) R_min R_WO_now, R_min the smallest turn taking
    R_WO_now p to v, R(v, spin) a further turn about v by ``spin`` (rad);
    every spin gives a member, and spin = 0 the one nearest R_WO_now.
    """
    q_W = R_WO_now.multiply(as_vector(p_OP_O, 3, "p_OP_O"))
    v_W = as_vector(v_W, 3, "v_W")
    spin_about_v = RotationMatrix(AngleAxis(spin, v_W / np.linalg.norm(v_W)))
    return spin_about_v.multiply(smallest_turn(q_W, v_W)).multiply(R_WO_now)


def reorientation(p_OP_O, F_t_W, R_WO_now=None) -> Reorientation:
    """Step 2: whether, and how, to turn the object from ``R_WO_now``
    (None: identity) so that the moving forces produce F_t (about O, in W)."""
    R_WO_now = R_WO_now or RotationMatrix()
    p = as_vector(p_OP_O, 3, "p_OP_O")
    exists, reason, targets = balancing_targets(p, F_t_W)
    if not exists:
        return Reorientation(False, reason, p, [], [], math.nan)
    if targets is None:
        return Reorientation(True, "", p, None, [R_WO_now], 0.0)
    q_W = R_WO_now.multiply(p)
    turns = [smallest_turn(q_W, v) for v in targets]
    angles = [_angle(turn) for turn in turns]
    least = min(angles)
    nearest = [
        turn.multiply(R_WO_now)
        for turn, angle in zip(turns, angles, strict=True)
        if angle <= least + TIE_TOLERANCE
    ]
    return Reorientation(True, "", p, targets, nearest, least)


@dataclass(frozen=True)
class TurnedGrasp:
    """Step 3 in one orientation R_WO.

    f_moving_W: the moving forces alpha_i f_t (N, 3), N, in W.
    balance_residual: max |W f^m - F_t| over the six components, N and N·m.
    hold: the least hold force there (forces (N, 3), N, in W), with the
        turned cones; ``feasible`` False when no squeeze holds the object.
    """

    R_WO: RotationMatrix
    f_moving_W: np.ndarray
    balance_residual: float
    hold: HoldForce


def turned_grasp(
    p_OCs_O, normals_O, eta, shares, F_t_W, R_WO, method: str = "socp"
) -> TurnedGrasp:
    """Step 3: the moving and least hold forces with the object at R_WO.

    The contact points and inner normals (in O) turn with the object; the
    hold force is that of ``hold_force`` (``method`` "socp" or "paper") for
    the contacts expressed in W.
    """
    p_OCs_O = as_points(p_OCs_O, "p_OCs_O")
    normals_O = as_float_array(normals_O, "normals_O")
    F_t_W = as_vector(F_t_W, 6, "F_t_W")
    R = R_WO.matrix()
    p_OCs_W, normals_W = p_OCs_O @ R.T, normals_O @ R.T
    f_moving_W = np.outer(as_vector(shares, len(p_OCs_O), "shares"), F_t_W[:3])
    produced = np.r_[f_moving_W.sum(axis=0), np.cross(p_OCs_W, f_moving_W).sum(0)]
    hold = hold_force(p_OCs_W, normals_W, eta, f_moving_W, method)
    residual = float(np.abs(produced - F_t_W).max())
    return TurnedGrasp(R_WO, f_moving_W, residual, hold)


def _angle(R: RotationMatrix) -> float:
    """The rotation angle of R, rad, in [0, pi]."""
    return float(R.ToAngleAxis().angle())
