"""Stability report of the allocator subsystem at two operating points.

1. The Sec. V beam (IROS'15): 3.405 kg held at rest at (0, -+0.4, 0) m,
   beta = (0.5, 0.5), limits 50 N / 10 N·m per axis and arm 2's f_z limit at
   12 N (errata item 5b: settles at f_z = 26.01 / 7.40 N, t_x = 3.72 N·m).
2. A 3-arm triangular plate, 6 kg, grasped 0.3 m from its center at 120°
   spacing, zero-offset shares (Proposition 1), arm 3 limited to 15 N in f_z.

Run: python examples/allocator_stability.py
"""

import numpy as np

from coopdrake.analysis.stability import check_stability
from coopdrake.systems.static_allocation import zero_offset_weights

GRAVITY = 9.81  # m/s^2


def beam_case():
    p_OGs_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
    F_O = np.array([0.0, 0.0, 3.405 * GRAVITY, 0.0, 0.0, 0.0])
    limits = np.tile([50.0, 50.0, 50.0, 10.0, 10.0, 10.0], 2)
    limits[6 + 2] = 12.0
    return p_OGs_O, [0.5, 0.5], F_O, limits


def plate_case():
    angles = np.deg2rad([90.0, 210.0, 330.0])
    p_OGs_O = 0.3 * np.column_stack((np.cos(angles), np.sin(angles), np.zeros(3)))
    F_O = np.array([0.0, 0.0, 6.0 * GRAVITY, 0.5, 0.0, 0.0])
    limits = np.tile([60.0, 60.0, 60.0, 8.0, 8.0, 8.0], 3)
    limits[12 + 2] = 15.0
    return p_OGs_O, zero_offset_weights(p_OGs_O), F_O, limits


def main() -> None:
    for title, (p_OGs_O, beta, F_O, limits) in (
        ("Sec. V beam, arm 2 f_z limit 12 N", beam_case()),
        ("3-arm plate, arm 3 f_z limit 15 N", plate_case()),
    ):
        print(f"== {title}; beta = {np.round(beta, 4).tolist()}, K = 100, eps = 0.05")
        print(check_stability(p_OGs_O, beta, F_O, limits).format())
        print()


if __name__ == "__main__":
    main()
