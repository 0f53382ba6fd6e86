"""Reproduces Table I and Sec. III-C of the IROS'15 load-distribution paper.

Two grasps at r_1 = -r_2 = (-1, 0, 0) m, f_o = (0, 10, 0) N, t_o = 0,
beta = (0.7, 0.3), and three compensation strategies (eq. 12, corrected as in
errata item 2): A lambda = beta, B lambda = (0.5, 0.5), C lambda = (1, 0).
Also prints the Sec. V desired wrenches of the beam experiment.

Run: python examples/table1.py
"""

import numpy as np

from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.static_allocation import (
    allocate_wrench,
    compensation_wrench,
    virtual_center_of_mass,
)

P_OGS_O = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
F_O = np.array([0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
BETA = np.array([0.7, 0.3])
#: Table I as printed: row -> (h_1, h_2), components (f_x..t_z), N and N·m.
PUBLISHED_TABLE_I = {
    "A": ([0, 6.1, 0, 0, 0, 1.52], [0, 3.9, 0, 0, 0, 0.65]),
    "B": ([0, 6, 0, 0, 0, 1], [0, 4, 0, 0, 0, 1]),
    "C": ([0, 7, 0, 0, 0, 4], [0, 3, 0, 0, 0, 0]),
}
COMPENSATION_WEIGHTS = {"A": None, "B": [0.5, 0.5], "C": [1.0, 0.0]}
COMPONENTS = ("f_x", "f_y", "f_z", "t_x", "t_y", "t_z")


def format_row(label: str, values) -> str:
    return f"{label:<22}" + "".join(f"{value:>9.3f}" for value in values)


def print_table_i() -> None:
    print("Table I: beta = (0.7, 0.3), f_o = (0, 10, 0) N, t_o = 0")
    print(f"{'':<22}" + "".join(f"{name:>9}" for name in COMPONENTS))
    print(format_row("h_o", F_O))
    for row, lam in COMPENSATION_WEIGHTS.items():
        h = allocate_wrench(F_O, P_OGS_O, BETA, lam).reshape(2, 6)
        lam_text = "beta" if lam is None else f"({lam[0]:g}, {lam[1]:g})"
        for arm in range(2):
            print(format_row(f"{row} h_{arm + 1} computed", h[arm]))
            print(
                format_row(f"{row} h_{arm + 1} published", PUBLISHED_TABLE_I[row][arm])
            )
        residual = np.abs(grasp_matrix(P_OGS_O) @ h.ravel() - F_O).max()
        print(f"   lambda = {lam_text}; |G h - h_o| = {residual:.1e}")


def print_section_iii_c() -> None:
    Delta = virtual_center_of_mass(P_OGS_O, BETA)
    t_Delta = compensation_wrench(F_O, P_OGS_O, BETA)[3:]
    h = allocate_wrench(F_O, P_OGS_O, BETA).reshape(2, 6)
    print("\nSec. III-C (eq. 6)            computed     published")
    print(f"Delta (m)                {Delta[0]:>13.3f}     |Delta| = 0.4")
    print(f"f_1y, f_2y (N)           {h[0, 1]:>6.3f} {h[1, 1]:>6.3f}     6.1, 3.9")
    print(f"t_1z, t_2z (N·m)         {h[0, 5]:>6.3f} {h[1, 5]:>6.3f}     1.52, 0.65")
    print(
        f"t_Delta_z = (Delta x f_o)_z (N·m) {t_Delta[2]:>6.3f}     -2.2 in the text;"
        " eq. (8) gives -4 (errata item 3)"
    )


def print_section_v() -> None:
    p_OGs_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
    h_o = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])
    print("\nSec. V beam at rest, h_o = (0, 0, m_o g, 0, 0, 0)")
    print("case  beta        lambda      f_z arm 1/2 (N)    t_x arm 1/2 (N·m)")
    cases = (([0.5, 0.5], None), ([0.7, 0.3], None), ([0.7, 0.3], [1.0, 0.0]))
    for number, (beta, lam) in enumerate(cases, start=1):
        h = allocate_wrench(h_o, p_OGs_O, beta, lam).reshape(2, 6)
        lam_text = beta if lam is None else lam
        print(
            f"{number:>4}  {str(beta):<11} {str(lam_text):<11}"
            f" {h[0, 2]:>7.3f} {h[1, 2]:>7.3f}    {h[0, 3]:>7.3f} {h[1, 3]:>7.3f}"
        )


def main() -> None:
    print_table_i()
    print_section_iii_c()
    print_section_v()


if __name__ == "__main__":
    main()
