"""How fast a wrench limit may fall before the dynamic allocation lags it.

The flow (20a) moves the allocated wrench h_tilde = h + G_perp w (eq. 16) as

    d h_tilde / dt = -M g,   M = G_perp K G_perp^T,   g = U(h_tilde) h_tilde,

with U of eq. (18) (the static h held constant). Let limit k fall linearly,
hbar_k(t) = L0 - r t, from L0 to L1, and follow the ratio rho = |h_tilde_k|
/ hbar_k. Its weight term depends on rho alone:

    g_k = sign(h_tilde_k) gamma(rho),  gamma(rho) = rho / (1 + eps - min(rho, 1)),

and, *assuming the other entries g_j (j != k) stay where they are when the
ramp starts* (their limits do not move and they change by a fraction of
theirs), d|h_tilde_k|/dt = -(M_kk gamma(rho) + c), c = s_k sum_{j != k}
M_kj g_j. In the log-fall s = ln(L0 / hbar_k) (ds/dt = r / hbar_k),

    d rho / ds = rho - (M_kk gamma(rho) + c) / r,

an autonomous one-dimensional equation (``ratio_along_ramp``) that no
longer involves time: the ramp tracks within (1 + eps) hbar when rho stays
below 1 + eps until s_end = ln(L0 / L1). The largest such r
(``limit_fall_rate_bound``) is the bound; K enters through M (linearly),
eps through gamma, the wrench sizes through rho0 and c, the ramp through
s_end. For an endless ramp (s_end -> inf) it tends to the rate at which
the boundary itself can be held, r_inf = (M_kk (1 + eps) / eps + c) /
(1 + eps) (``endless_ramp_rate``): a finite ramp can be faster, because
rho needs log-fall to climb to 1 + eps.

Units: wrenches N (N·m for torque entries), rates N/s (N·m/s), K as in the
allocator (N/s per unit of U h: w_dot = -K G_perp^T U h_tilde).
"""

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from coopdrake.systems.dynamic_allocator import allocation_weights

#: Relative tolerance of the bound's root (a 1e-6 fraction of the rate).
RATE_TOLERANCE = 1e-6


def ratio_weight(rho, epsilon: float):
    """gamma(rho) = rho / (1 + eps - min(rho, 1)): |U_k h_k| as a function of
    the ratio rho = |h_k| / hbar_k alone (eq. (18) with sat of eq. (19))."""
    rho = np.asarray(rho, dtype=float)
    return rho / (1.0 + epsilon - np.minimum(rho, 1.0))


def ramp_coefficients(h_tilde, hbar, k: int, G_perp, K, epsilon: float):
    """(M_kk, c, rho0) of the one-dimensional model at the ramp's start:
    M = G_perp K G_perp^T (K a scalar or a matrix), c = s_k sum_{j != k}
    M_kj g_j with g = U(h_tilde) h_tilde, and rho0 = |h_tilde_k| / hbar_k."""
    h_tilde = np.asarray(h_tilde, dtype=float)
    hbar = np.asarray(hbar, dtype=float)
    K = K * np.eye(len(h_tilde)) if np.ndim(K) == 0 else np.asarray(K)
    M = G_perp @ K @ G_perp.T
    g = allocation_weights(h_tilde, hbar, epsilon) * h_tilde
    sign = 1.0 if h_tilde[k] >= 0.0 else -1.0
    c = sign * (M[k] @ g - M[k, k] * g[k])
    return float(M[k, k]), float(c), float(abs(h_tilde[k]) / hbar[k])


def ratio_along_ramp(rate, M_kk, c, rho0, epsilon, log_fall: float) -> float:
    """The largest rho over a ramp of rate ``rate`` (N/s) that falls by
    ``log_fall`` = ln(L0 / L1), integrating d rho / ds of the module
    docstring from rho0."""

    def slope(_, y):
        return [y[0] - (M_kk * ratio_weight(y[0], epsilon) + c) / rate]

    solution = solve_ivp(
        slope, (0.0, log_fall), [rho0], rtol=1e-10, atol=1e-12,
        max_step=log_fall / 200.0,
    )  # fmt: skip
    return float(solution.y[0].max())


def endless_ramp_rate(M_kk, c, epsilon) -> float:
    """r_inf: the fastest fall the allocation follows on an endless ramp,
    holding |h_k| = (1 + eps) hbar_k, N/s."""
    return (M_kk * (1.0 + epsilon) / epsilon + c) / (1.0 + epsilon)


def limit_fall_rate_bound(h_tilde, hbar, k, G_perp, K, epsilon, final_limit):
    """The largest fall rate of limit k (N/s), from hbar_k to ``final_limit``,
    for which the allocation stays within (1 + eps) hbar_k (module
    docstring); ``h_tilde`` is the allocation when the ramp starts (the
    flow's equilibrium at the initial limits). inf when even a step is
    tracked (rho0 (L0 / L1) <= 1 + eps: the old wrench fits the new limit).
    """
    M_kk, c, rho0 = ramp_coefficients(h_tilde, hbar, k, G_perp, K, epsilon)
    log_fall = math.log(hbar[k] / final_limit)
    if rho0 * hbar[k] / final_limit <= 1.0 + epsilon:
        return math.inf
    r_inf = endless_ramp_rate(M_kk, c, epsilon)
    low, high = 0.5 * r_inf, 2.0 * r_inf

    def excess(rate):
        return ratio_along_ramp(rate, M_kk, c, rho0, epsilon, log_fall) - (
            1.0 + epsilon
        )

    while excess(high) <= 0.0:
        high *= 2.0
    while excess(low) > 0.0:
        low *= 0.5
    return brentq(excess, low, high, xtol=RATE_TOLERANCE * r_inf)


def ratio_along_profile(times, limits, M_kk, c, rho0, epsilon, *, stretch=1.0):
    """The largest rho while limit k follows a sampled profile (``times`` s,
    ``limits`` N, e.g. logged from a carry), played ``stretch`` times slower:
    the same model in time, d rho/dt = (rho r - (M_kk gamma(rho) + c)) /
    hbar_k, with r = -d hbar_k/dt."""
    times = (np.asarray(times, dtype=float) - times[0]) * stretch
    limits = np.asarray(limits, dtype=float)
    fall_rates = -np.gradient(limits, times)

    def slope(time, y):
        limit = np.interp(time, times, limits)
        rate = np.interp(time, times, fall_rates)
        return [(y[0] * rate - (M_kk * ratio_weight(y[0], epsilon) + c)) / limit]

    solution = solve_ivp(
        slope, (0.0, times[-1]), [rho0], method="Radau", rtol=1e-8, atol=1e-10,
        max_step=times[-1] / 400.0,
    )  # fmt: skip
    return float(solution.y[0].max())


def slowest_overload_stretch(times, limits, M_kk, c, rho0, epsilon) -> float:
    """The stretch of the profile (``ratio_along_profile``) at which rho just
    reaches 1 + eps: played slower than that, the allocation tracks it (0
    when no speed overloads the arm)."""

    def excess(stretch):
        return ratio_along_profile(
            times, limits, M_kk, c, rho0, epsilon, stretch=stretch
        ) - (1.0 + epsilon)

    limits = np.asarray(limits, dtype=float)
    if rho0 * limits[0] / limits.min() <= 1.0 + epsilon:
        return 0.0  # even an instant fall leaves the old wrench within bounds
    low, high = 1.0, 1.0
    while excess(low) <= 0.0:
        low /= 2.0
    while excess(high) > 0.0:
        high *= 2.0
    return brentq(excess, low, high, xtol=1e-4 * low)
