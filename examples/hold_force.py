"""Chen & Papavassilopoulos object A: optimal hold force and moving-force shares.

Object A (errata item C1): contacts r_1 = (-1, 0, 0), r_2 = (2, 0, 0),
inner normals N_1 = (sqrt2/2, -sqrt2/2, 0), N_2 = (-sqrt3/2, -1/2, 0),
eta_1 = eta_2 = 0.5, resultant (0, 1, 0) N. Sec. 5.1 uses the minimum-norm
moving forces (0, 2/3, 0) and (0, 1/3, 0) N, Sec. 5.2 the equal shares of
the moving-force algorithm (Q = I). Beside the paper's direction method it
solves the exact problem (7) as an SOCP, and it compares both on a 3-contact
grasp where the SOCP can use the whole null space.

Run: python examples/hold_force.py
"""

import time

import numpy as np

from coopdrake.systems.contact_forces import (
    contact_wrenches,
    hold_force_along_direction,
    hold_force_directions,
    moving_force_shares,
    optimal_hold_force,
)

P_OCS_O = np.array([[-1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
NORMALS = np.array(
    [[np.sqrt(2) / 2, -np.sqrt(2) / 2, 0.0], [-np.sqrt(3) / 2, -0.5, 0.0]]
)
ETA = 0.5
F_T = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])  # resultant (force; torque), N


def describe_interval(contact: int, lo: float, hi: float) -> str:
    if lo > hi:
        return f"no beta_{contact}"
    upper = "" if hi == np.inf else f" and <= {hi:.3f}"
    return f"beta_{contact} >= {lo:.3f}{upper}"


def compare(title, p_OCs_O, normals, eta, f_moving, published=None):
    print(f"== {title}")
    best = None
    for direction in hold_force_directions(p_OCs_O, normals):
        result = hold_force_along_direction(normals, eta, f_moving, direction, p_OCs_O)
        bounds = ", ".join(
            describe_interval(i + 1, lo, hi)
            for i, (lo, hi) in enumerate(result.intervals)
        )
        print(f"direction {direction.round(3).tolist()}: {bounds}")
        if result.feasible:
            print(f"  beta_min = {result.scale:.3f}, cost |f_h|^2 = {result.cost:.4f}")
            if best is None or result.cost < best.cost:
                best = result
        else:
            print(f"  infeasible: {result.reason}")
    start = time.perf_counter()
    exact = optimal_hold_force(p_OCs_O, normals, eta, f_moving)
    elapsed = time.perf_counter() - start
    print("contact  paper f_h (N)              SOCP f_h (N)")
    for i in range(len(p_OCs_O)):
        paper = best.forces[i] if best is not None else np.full(3, np.nan)
        print(f"{i + 1:>7}  {np.round(paper, 3)!s:<26} {np.round(exact.forces[i], 3)}")
    if published:
        print(f"published: {published}")
    if best is not None and exact.feasible:
        saved = max(0.0, 1.0 - exact.cost / best.cost)
        print(
            f"cost |f_h|^2: paper {best.cost:.4f}, SOCP {exact.cost:.4f}"
            f" ({100 * saved:.1f}% less squeeze energy);"
            f" SOCP {exact.solver} {exact.status} in {1e3 * elapsed:.1f} ms"
        )
    return best


def main() -> None:
    compare(
        "Object A, Sec. 5.1 (moving forces (0, 2/3, 0), (0, 1/3, 0) N)",
        P_OCS_O,
        NORMALS,
        ETA,
        np.array([[0.0, 2 / 3, 0.0], [0.0, 1 / 3, 0.0]]),
        "beta_1 >= 2.49, beta_2 >= 0.57, f_1 = (2.49, 0, 0), f_2 = (-2.49, 0, 0)",
    )
    print()
    # Sec. 5.2: the hold wrenches are orthogonal to F_t, so the shares are equal.
    shares_q = np.stack([np.eye(6)] * 2)
    hold = hold_force_along_direction(
        NORMALS, ETA, np.array([[0.0, 0.5, 0.0]] * 2), [[1, 0, 0], [-1, 0, 0]]
    )
    alpha = moving_force_shares(F_T, contact_wrenches(P_OCS_O, hold.forces), shares_q)
    print(
        f"== Object A, Sec. 5.2: moving-force shares alpha = {alpha.round(6)} (Q = I)"
    )
    compare(
        "Object A, Sec. 5.2 (moving forces alpha_i (0, 1, 0) N)",
        P_OCS_O,
        NORMALS,
        ETA,
        alpha[:, None] * F_T[:3],
        "beta_1 >= 1.86, beta_2 >= 0.62 (eq. 9 gives 0.866, errata item C3),"
        " f_h = +-(1.86, 0, 0)",
    )
    print()
    angles = np.deg2rad([90.0, 200.0, 340.0])
    p_OCs_O = np.column_stack((np.cos(angles), np.sin(angles), np.zeros(3)))
    compare(
        "3 contacts on a disc, eta = 0.6, resultant (0, 0, 1) N",
        p_OCs_O,
        -p_OCs_O,
        0.6,
        np.tile([0.0, 0.0, 1.0 / 3.0], (3, 1)),
    )


if __name__ == "__main__":
    main()
