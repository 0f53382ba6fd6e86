"""Point-contact grasps: optimal hold force under friction cones, moving-force shares.

Implements Secs. 2-4 of Chen & Papavassilopoulos, "Optimal hold and moving
force/torque for dual-arm and multi-arm manipulators holding rigid object",
with errata items C1-C5 (``docs/errata.md``), and the exact problem
(7) as a second-order-cone program.

Notation:
    O        object frame at the center of mass; W world (the paper's base
             frame). Points, normals and forces are expressed in W; with
             R_WO = I (the paper's Sec. 5) W and O coincide.
    p_OCs_O  contact points r_i from O, expressed in O, shape (N, 3), m.
    normals  inner unit normals N_i of the object surface at the contacts, (N, 3).
    eta      1 / sqrt(1 + mu^2) per contact, in (0, 1]; mu the static friction
             coefficient. A force f is inside its friction cone when
             N_i . f >= eta_i |f| (eq. 4).
    f_moving per-contact moving forces f_i^m, (N, 3), N.
    W        point-contact grasp matrix (6, 3N) (eq. 1); hold forces lie in ker W.
    Wrenches are (force; torque) about O, N and N·m.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from coopdrake.systems.argument_checks import as_float_array, as_points, require_finite
from coopdrake.systems.grasp import grasp_null_space, point_contact_grasp_matrix

#: Tolerance on |N_i| = 1.
UNIT_NORMAL_TOLERANCE = 1e-9
#: SOCP optima count as feasible up to this cone and equality violation (N).
SOCP_FEASIBILITY_TOLERANCE = 1e-6


def eta_from_mu(mu) -> np.ndarray:
    """eta = 1 / sqrt(1 + mu^2) (below eq. 4), for mu >= 0 (scalar or array)."""
    mu = as_float_array(mu, "mu")
    require_finite(mu, "mu")
    if (mu < 0.0).any():
        raise ValueError(f"mu must be >= 0, got {mu.tolist()}")
    return 1.0 / np.sqrt(1.0 + mu**2)


def friction_cone_margin(f, n, eta) -> np.ndarray:
    """n . f - eta |f| (N), >= 0 inside the friction cone (eq. 4); row-wise."""
    f = as_float_array(f, "f")
    n = as_float_array(n, "n")
    if f.shape != n.shape or f.shape[-1:] != (3,):
        raise ValueError(
            f"f and n must have the same shape (3,) or (N, 3), got {f.shape} and"
            f" {n.shape}"
        )
    return np.sum(n * f, axis=-1) - np.asarray(eta) * np.linalg.norm(f, axis=-1)


def _per_contact(value, count: int, name: str, what: str = "one per normal"):
    """``value`` as a finite (count, 3) array, or raises naming ``name``."""
    array = as_float_array(value, name)
    if array.shape != (count, 3):
        raise ValueError(
            f"{name} must have shape ({count}, 3), {what}, got {array.shape}"
        )
    require_finite(array, name)
    return array


def check_contacts(normals, eta, f_moving):
    """Checks normals (N, 3) unit, eta (N,) in (0, 1], f_moving (N, 3)."""
    normals = as_float_array(normals, "normals")
    if normals.ndim != 2 or normals.shape[1] != 3:
        raise ValueError(f"normals must have shape (N, 3), got {normals.shape}")
    require_finite(normals, "normals")
    count = normals.shape[0]
    lengths = np.linalg.norm(normals, axis=1)
    if np.abs(lengths - 1.0).max() > UNIT_NORMAL_TOLERANCE:
        raise ValueError(
            f"normals must be unit vectors (|N_i| = 1 within 1e-9), got lengths"
            f" {lengths.tolist()}"
        )
    eta = as_float_array(eta, "eta")
    if eta.ndim == 0:
        eta = np.full(count, float(eta))
    if eta.shape != (count,):
        raise ValueError(
            f"eta must be a scalar or have shape ({count},), one per normal, got"
            f" {eta.shape}"
        )
    require_finite(eta, "eta")
    if not (eta.min() > 0.0 and eta.max() <= 1.0):
        raise ValueError(f"eta must lie in (0, 1], got {eta.tolist()}")
    return normals, eta, _per_contact(f_moving, count, "f_moving")


def _cone_interval(n, eta, f, u) -> tuple[float, float]:
    """{beta >= 0 : f + beta u in the cone of (n, eta)} as (lo, hi) (eq. 9).

    The cone is convex, so the set is an interval. Squaring
    n.(f + beta u) >= eta |f + beta u| gives the quadratic
    a beta^2 + b beta + c >= 0 (both nappes); the linear condition
    n.(f + beta u) >= 0 keeps the upper one. Empty: (inf, -inf).
    """
    nf, nu = n @ f, n @ u
    a = nu * nu - eta * eta * (u @ u)
    b = 2.0 * (nf * nu - eta * eta * (f @ u))
    c = nf * nf - eta * eta * (f @ f)
    pieces = _quadratic_nonnegative(a, b, c)
    # Linear condition nf + beta nu >= 0.
    if nu > 0.0:
        linear = (-nf / nu, math.inf)
    elif nu < 0.0:
        linear = (-math.inf, -nf / nu)
    else:
        linear = (-math.inf, math.inf) if nf >= 0.0 else (math.inf, -math.inf)
    lo, hi = math.inf, -math.inf
    for piece in pieces:
        start = max(piece[0], linear[0], 0.0)
        end = min(piece[1], linear[1])
        if start <= end:
            lo, hi = min(lo, start), max(hi, end)
    return lo, hi


def _quadratic_nonnegative(a: float, b: float, c: float) -> list:
    """Intervals of x where a x^2 + b x + c >= 0, by the closed-form roots."""
    scale = max(abs(a), abs(b), abs(c), 1e-300)
    a, b, c = a / scale, b / scale, c / scale
    if abs(a) < 1e-14:
        if abs(b) < 1e-14:
            return [(-math.inf, math.inf)] if c >= 0.0 else []
        root = -c / b
        return [(root, math.inf)] if b > 0.0 else [(-math.inf, root)]
    discriminant = b * b - 4.0 * a * c
    if discriminant < 0.0:
        return [(-math.inf, math.inf)] if a > 0.0 else []
    # Numerically stable roots (no cancellation).
    q = -0.5 * (b + math.copysign(math.sqrt(discriminant), b))
    roots = sorted((q / a, c / q) if q != 0.0 else (0.0, 0.0))
    if a > 0.0:
        return [(-math.inf, roots[0]), (roots[1], math.inf)]
    return [(roots[0], roots[1])]


@dataclass
class HoldForceResult:
    """The paper's hold force along one null-space direction (eqs. 9-12).

    intervals: per contact (lo, hi) of admissible beta_i (hi may be inf).
    scale: beta_min of eq. (10) (nan when infeasible).
    forces: hold forces f_i^oh = beta_min u_ki, (N, 3), N (eq. 11).
    wrenches: (f_i^oh; r_i x f_i^oh), (N, 6) (eq. 12), or None without points.
    feasible: False when the intervals do not intersect; ``reason`` says why.
    """

    intervals: list
    scale: float
    forces: np.ndarray
    wrenches: np.ndarray | None
    feasible: bool
    reason: str = ""

    @property
    def cost(self) -> float:
        """|f^h|^2 (N^2), the objective of problem (7)."""
        return float(np.sum(self.forces**2))


def hold_force_directions(p_OCs_O, normals=None) -> list:
    """Null-space directions of W whose contact parts push into the object.

    Step 1 of the Sec. 3 algorithm. Candidates are the pairwise squeezes
    (contacts i and j pushed toward each other along the line joining them:
    per-contact parts of unit length, zero elsewhere; every one lies in ker
    W) and, for three or more contacts, their sum over the admissible pairs,
    in which every contact squeezes. A part points into the object when it
    has a positive component along the inner normal N_i or, without normals,
    toward O.

    Returns:
        A list of (N, 3) arrays (direction parts u_ki), pairwise ones first.
    """
    p_OCs_O = as_points(p_OCs_O, "p_OCs_O")
    count = p_OCs_O.shape[0]
    inward = -p_OCs_O if normals is None else as_float_array(normals, "normals")
    if inward.shape != p_OCs_O.shape:
        raise ValueError(
            f"normals must have shape {p_OCs_O.shape}, one per point, got"
            f" {inward.shape}"
        )
    directions = []
    for i in range(count):
        for j in range(i + 1, count):
            line = p_OCs_O[j] - p_OCs_O[i]
            length = np.linalg.norm(line)
            if length == 0.0:
                continue
            direction = np.zeros((count, 3))
            direction[i] = line / length
            direction[j] = -line / length
            if direction[i] @ inward[i] > 0.0 and direction[j] @ inward[j] > 0.0:
                directions.append(direction)
    if count >= 3 and len(directions) > 1:
        combined = np.sum(directions, axis=0)
        if all(combined[i] @ inward[i] > 0.0 for i in range(count)):
            directions.append(combined)
    return directions


def hold_force_along_direction(
    normals, eta, f_moving, direction, p_OCs_O=None, R_WO=None
) -> HoldForceResult:
    """The paper's method (Sec. 3): the least hold force along ``direction``.

    Solves eq. (9) per contact in closed form (a quadratic in beta_i),
    intersects the intervals (eq. 10) and scales the direction (eqs. 11-12).

    Args:
        normals: inner unit normals (N, 3).
        eta: scalar or (N,), each in (0, 1].
        f_moving: moving forces f_i^m (N, 3), N.
        direction: the parts u_ki (N, 3) of one null-space vector of W.
        p_OCs_O: contact points (N, 3), m, for the wrenches of eq. (12).
        R_WO: object orientation for those wrenches (None: identity).
    """
    normals, eta, f_moving = check_contacts(normals, eta, f_moving)
    direction = _per_contact(
        direction, len(normals), "direction", "one part per normal"
    )
    intervals = [
        tuple(float(bound) for bound in _cone_interval(n, e, f, u))
        for n, e, f, u in zip(normals, eta, f_moving, direction, strict=True)
    ]
    lo = max(interval[0] for interval in intervals)
    hi = min(interval[1] for interval in intervals)
    feasible = lo <= hi
    reason = ""
    if not feasible:
        empty = [i + 1 for i, (a, b) in enumerate(intervals) if a > b]
        reason = (
            f"contact(s) {empty} admit no beta >= 0 along this direction"
            if empty
            else f"the beta intervals do not intersect (max lo {lo:.4g} >"
            f" min hi {hi:.4g})"
        )
    scale = float(lo) if feasible else math.nan
    forces = scale * direction if feasible else np.full(direction.shape, np.nan)
    wrenches = None
    if p_OCs_O is not None:
        wrenches = contact_wrenches(p_OCs_O, forces, R_WO)
    return HoldForceResult(intervals, scale, forces, wrenches, feasible, reason)


def contact_wrenches(p_OCs_O, forces, R_WO=None) -> np.ndarray:
    """F_i = (f_i; (R_WO r_i) x f_i), (N, 6), the per-contact wrenches (eq. 2)."""
    p_OCs_O = as_points(p_OCs_O, "p_OCs_O")
    forces = as_float_array(forces, "forces")
    if forces.shape != p_OCs_O.shape:
        raise ValueError(
            f"forces must have shape {p_OCs_O.shape}, one per point, got {forces.shape}"
        )
    lever = p_OCs_O if R_WO is None else p_OCs_O @ np.asarray(R_WO, float).T
    return np.hstack((forces, np.cross(lever, forces)))


@dataclass
class OptimalHoldForce:
    """Exact solution of problem (7) by SOCP.

    forces: hold forces f_i^h (N, 3), N, in ker W; cost: |f^h|^2, N^2;
    feasible: every contact force f_i^m + f_i^h inside its cone;
    status: the solver's result; solver: its name.
    """

    forces: np.ndarray
    cost: float
    feasible: bool
    status: str
    solver: str


class OptimalHoldForceProgram:
    """Problem (7) for fixed contacts, built once and solved per moving force.

    min |f_h|^2 s.t. W f_h = 0 and every force in its cone. Each cone
    N_i.x >= eta_i |x| is the Lorentz cone (N_i.x / eta_i, x) >= 0; the
    program is a second-order-cone program (errata item C5), solved with
    Clarabel through Drake's MathematicalProgram. The paper's direction method
    restricts f_h to one null-space direction, so its cost can only be
    higher or equal.

    With f_h = Z y, Z an orthonormal basis of ker W (|f_h| = |y|), the cost
    and each cone's matrix depend on the contacts alone; a moving force only
    shifts the cones, so ``solve`` updates their offsets in place.

    Args:
        p_OCs_O: contact points (N, 3), m; normals: inner unit normals (N, 3);
        eta: scalar or (N,), in (0, 1]; R_WO: object orientation (None: I).
    """

    def __init__(self, p_OCs_O, normals, eta, R_WO=None):
        p_OCs_O = as_points(p_OCs_O, "p_OCs_O")
        count = p_OCs_O.shape[0]
        # No moving force yet: check_contacts gets a placeholder of its shape.
        normals, eta, _ = check_contacts(normals, eta, np.zeros(np.shape(normals)))
        if normals.shape != p_OCs_O.shape:
            raise ValueError(
                f"normals must have shape {p_OCs_O.shape}, one per point, got"
                f" {normals.shape}"
            )
        self._normals, self._eta = normals, eta
        self._Z = grasp_null_space(point_contact_grasp_matrix(p_OCs_O, R_WO))
        self._solver = ClarabelSolver()
        # Two or more points always leave a null space: the squeezes along
        # the lines joining them (W f = 0 with f_i = -f_j along p_i - p_j).
        self._cones = []
        dimension = self._Z.shape[1]
        self._program = MathematicalProgram()
        self._y = self._program.NewContinuousVariables(dimension, "y")
        self._program.AddQuadraticCost(
            2.0 * np.eye(dimension), np.zeros(dimension), self._y, True
        )
        for i in range(count):
            rows = self._Z[3 * i : 3 * i + 3]
            A = np.vstack((normals[i] @ rows / eta[i], rows))
            cone = self._program.AddLorentzConeConstraint(A, np.zeros(4), self._y)
            self._cones.append((cone.evaluator(), A))

    def solve(self, f_moving) -> OptimalHoldForce:
        """The optimal hold force for moving forces ``f_moving`` (N, 3), N."""
        normals, eta = self._normals, self._eta
        count = normals.shape[0]
        f_moving = _per_contact(f_moving, count, "f_moving")
        for i, (cone, A) in enumerate(self._cones):
            b = np.concatenate(((normals[i] @ f_moving[i] / eta[i],), f_moving[i]))
            cone.UpdateCoefficients(A, b)
        result = self._solver.Solve(self._program)
        status = result.get_solution_result().name
        if not result.is_success():
            nan = np.full((count, 3), np.nan)
            return OptimalHoldForce(
                nan, math.nan, False, status, self._solver.SolverName()
            )
        forces = (self._Z @ result.GetSolution(self._y)).reshape(count, 3)
        margin = friction_cone_margin(f_moving + forces, normals, eta)
        feasible = bool(margin.min() >= -SOCP_FEASIBILITY_TOLERANCE)
        return OptimalHoldForce(
            forces,
            float(np.sum(forces**2)),
            feasible,
            status,
            self._solver.SolverName(),
        )


def optimal_hold_force(p_OCs_O, normals, eta, f_moving, R_WO=None) -> OptimalHoldForce:
    """Solves problem (7) exactly once (``OptimalHoldForceProgram``)."""
    return OptimalHoldForceProgram(p_OCs_O, normals, eta, R_WO).solve(f_moving)


def moving_force_shares(F_t, F_h, Q) -> np.ndarray:
    """Optimal shares alpha (N,) of the resultant F_t (Sec. 4, eqs. 18-28).

    Minimizes C(alpha) = 1/2 sum_i (alpha_i F_t + F_i^h)^T Q_i (alpha_i F_t +
    F_i^h) over the simplex by the sorted closed form: with c_i = F_t^T Q_i
    F_t and d_i = F_t^T Q_i F_i^h (errata item C4), the contacts sorted
    by -d_i (25) take alpha_i = (-d_i - lambda_n) / c_i (26), lambda_n of (27)
    with n the largest j whose alpha_j stays positive; the rest take 0.

    Args:
        F_t: resultant (force; torque) the contacts must produce, (6,).
        F_h: hold wrenches F_i^h, (N, 6).
        Q: weights Q_i, (N, 6, 6), each symmetric positive definite.

    Returns:
        alpha (N,), each in [0, 1], sum 1. With F_t = 0 every split costs the
        same; then alpha is uniform.
    """
    F_t = as_float_array(F_t, "F_t")
    if F_t.shape != (6,):
        raise ValueError(f"F_t must have shape (6,), got {F_t.shape}")
    require_finite(F_t, "F_t")
    F_h = as_float_array(F_h, "F_h")
    if F_h.ndim != 2 or F_h.shape[1] != 6:
        raise ValueError(f"F_h must have shape (N, 6), got {F_h.shape}")
    require_finite(F_h, "F_h")
    count = F_h.shape[0]
    Q = as_float_array(Q, "Q")
    if Q.shape != (count, 6, 6):
        raise ValueError(
            f"Q must have shape ({count}, 6, 6), one per hold wrench, got {Q.shape}"
        )
    require_finite(Q, "Q")
    if not np.allclose(Q, Q.transpose(0, 2, 1), atol=1e-12 * max(1, np.abs(Q).max())):
        raise ValueError("Q must be symmetric (each Q_i)")
    if np.linalg.eigvalsh(Q).min() <= 0.0:
        raise ValueError("Q must be positive definite (each Q_i)")
    if not np.any(F_t):
        return np.full(count, 1.0 / count)
    c = np.einsum("j,ijk,k->i", F_t, Q, F_t)
    d = np.einsum("j,ijk,ik->i", F_t, Q, F_h)
    order = np.argsort(d, kind="stable")  # -d_1 >= -d_2 >= ... (eq. 25)
    inverse_c = 1.0 / c[order]
    ratios = -d[order] * inverse_c
    # lambda_j of eq. (27) for every prefix j.
    lam = (np.cumsum(ratios) - 1.0) / np.cumsum(inverse_c)
    active = int(np.nonzero(-d[order] > lam)[0].max()) + 1
    alpha = np.zeros(count)
    alpha[order[:active]] = (-d[order[:active]] - lam[active - 1]) * inverse_c[:active]
    return alpha


#: The ways to compute the hold force: the exact SOCP of problem (7), or the
#: paper's method (the best of its null-space directions, Sec. 3).
HOLD_FORCE_METHODS = ("socp", "paper")


@dataclass
class HoldForce:
    """The hold force by one method: forces (N, 3), N; feasible; reason."""

    forces: np.ndarray
    feasible: bool
    reason: str = ""


class HoldForceSolver:
    """The least hold force by ``method`` for fixed contacts, prepared once.

    "socp": ``OptimalHoldForceProgram``. "paper": every candidate direction of
    ``hold_force_directions`` by ``hold_force_along_direction``, the feasible
    one of least cost (no candidate feasible: infeasible, with the reasons).
    What depends on the contacts alone (the program, the directions) is built
    here; ``solve`` takes each moving force.
    """

    def __init__(self, p_OCs_O, normals, eta, method: str = "socp"):
        if method not in HOLD_FORCE_METHODS:
            raise ValueError(
                f"method must be one of {', '.join(HOLD_FORCE_METHODS)}, got {method!r}"
            )
        self._method = method
        if method == "socp":
            self._program = OptimalHoldForceProgram(p_OCs_O, normals, eta)
        else:
            self._normals, self._eta = normals, eta
            self._directions = hold_force_directions(p_OCs_O, normals)

    def solve(self, f_moving) -> HoldForce:
        """The hold force for moving forces ``f_moving`` (N, 3), N."""
        if self._method == "socp":
            result = self._program.solve(f_moving)
            reason = "" if result.feasible else f"the SOCP found none ({result.status})"
            return HoldForce(result.forces, result.feasible, reason)
        candidates = [
            hold_force_along_direction(self._normals, self._eta, f_moving, direction)
            for direction in self._directions
        ]
        feasible = [candidate for candidate in candidates if candidate.feasible]
        if not feasible:
            reasons = "; ".join(c.reason for c in candidates) or "no inward direction"
            count = np.shape(f_moving)[0]
            return HoldForce(np.full((count, 3), np.nan), False, reasons)
        best = min(feasible, key=lambda candidate: candidate.cost)
        return HoldForce(best.forces, True)


def hold_force(p_OCs_O, normals, eta, f_moving, method: str = "socp") -> HoldForce:
    """The least hold force for moving forces ``f_moving`` by ``method``, once
    (``HoldForceSolver``)."""
    return HoldForceSolver(p_OCs_O, normals, eta, method).solve(f_moving)


#: The moving forces: the minimum-norm ones through W (any resultant the
#: contacts can apply), or the paper's shares of the resultant force
#: (eqs. 15-28), whose moment depends on the object's orientation (errata
#: item C6).
MOVING_FORCE_MODES = ("minimum_norm", "paper_shares")


def paper_shares(F_t, p_OCs_O, hold: HoldForceSolver) -> np.ndarray:
    """The shares alpha (N,) of eqs. (18)-(28) with Q_i = I, as Sec. 5.2 takes
    them: for the hold wrenches F_i^h of the least hold force (``hold``) of
    equal shares, in one pass (hold wrenches normal to F_t, as for a lift
    across the contact line, keep the shares equal; no hold force: equal)."""
    p_OCs_O = as_points(p_OCs_O, "p_OCs_O")
    count = p_OCs_O.shape[0]
    equal = np.full(count, 1.0 / count)
    F_t = np.asarray(F_t, dtype=float)
    held = hold.solve(np.outer(equal, F_t[:3]))
    if not held.feasible:
        return equal
    F_h = contact_wrenches(p_OCs_O, held.forces)
    return moving_force_shares(F_t, F_h, np.broadcast_to(np.eye(6), (count, 6, 6)))


def allocate_moving_forces(mode: str, F_t, p_OCs_O, W_pinv, hold: HoldForceSolver):
    """The moving forces f_i^m (N, 3), N, for the resultant F_t by ``mode``
    (``MOVING_FORCE_MODES``): W^+ F_t (``W_pinv``, the pseudo-inverse of the
    point-contact grasp matrix), or alpha_i f_t (``paper_shares``)."""
    if mode == "minimum_norm":
        return (W_pinv @ F_t).reshape(-1, 3)
    if mode == "paper_shares":
        return np.outer(paper_shares(F_t, p_OCs_O, hold), np.asarray(F_t)[:3])
    raise ValueError(
        f"moving forces must be one of {', '.join(MOVING_FORCE_MODES)}, got {mode!r}"
    )
