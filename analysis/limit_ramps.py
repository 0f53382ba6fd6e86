"""The extended stability study of the dynamic allocator (eq. 20):

- ``ramp_peak``: the allocator subsystem under one limit falling linearly,
  the largest ratio |h_tilde_k| / hbar_k during and after the ramp and the
  time spent above 1 + eps;
- ``measured_boundary``: the smallest fall rate whose peak ratio exceeds
  1 + eps, by bisection (to 5 %), beside the derived bound of
  ``systems/limit_rate_bound.py`` (``predicted_boundary``);
- ``hessian_certificate``: the premise of global convergence, that w ->
  phi(h + G_perp w) is convex (its Hessian G_perp^T diag(phi'') G_perp is
  PSD), checked at sampled states and limits from finite differences of
  the flow itself, so that a U that is not monotone in |h| fails it.

Wrenches (force; torque) in N and N·m at the grasp points in O; rates N/s.
"""

import math
from dataclasses import dataclass

import numpy as np

from coopdrake.analysis.stability import (
    find_equilibrium,
    free_directions,
    simulate_allocator,
)
from coopdrake.systems.dynamic_allocator import (
    DynamicAllocator,
    allocation_weights,
    check_limits,
    null_space_projector,
)
from coopdrake.systems.limit_rate_bound import limit_fall_rate_bound
from coopdrake.systems.payload_limits import wrench_limit_profile
from coopdrake.systems.static_allocation import allocate_wrench

#: The bisection stops when the bracket is this narrow (high / low).
BRACKET_RATIO = 1.05
#: Samples of the logged ratio per ramp (its peak is at the ramp's end).
SAMPLES_PER_RAMP = 200
#: Simulated time after the ramp, in ramp durations.
TAIL = 1.0


@dataclass(frozen=True)
class RampCase:
    """One limit falling: the grasp, the load and the limits.

    ``index``: the entry of the wrench stack whose limit falls (6 * arm +
    axis), from ``initial_limits[index]`` to ``final_limit`` (N), starting
    from the flow's equilibrium at the initial limits.
    """

    p_OGs_O: np.ndarray
    beta: tuple
    F_O: np.ndarray
    initial_limits: np.ndarray
    index: int
    final_limit: float
    epsilon: float = 0.05

    @property
    def static_wrenches(self) -> np.ndarray:
        return allocate_wrench(self.F_O, self.p_OGs_O, list(self.beta), None)

    def ramp_seconds(self, rate: float) -> float:
        return (self.initial_limits[self.index] - self.final_limit) / rate


def ramp_start_state(case: RampCase, K: float) -> np.ndarray:
    """w when the ramp starts: the flow's equilibrium at the initial limits."""
    G_perp = null_space_projector(case.p_OGs_O, list(case.beta))
    h = case.static_wrenches
    hbar = check_limits(case.initial_limits, h.size)
    return find_equilibrium(h, hbar, G_perp, K * np.eye(h.size), case.epsilon)


def predicted_boundary(case: RampCase, K: float) -> float:
    """The derived bound (N/s) for this case and gain."""
    G_perp = null_space_projector(case.p_OGs_O, list(case.beta))
    h_tilde = case.static_wrenches + G_perp @ ramp_start_state(case, K)
    return limit_fall_rate_bound(
        h_tilde, case.initial_limits, case.index, G_perp, K, case.epsilon,
        case.final_limit,
    )  # fmt: skip


def ramp_peak(case: RampCase, K: float, rate: float) -> dict:
    """Simulates the allocator subsystem through the ramp at ``rate`` N/s,
    from the equilibrium at the initial limits, and for ``TAIL`` ramp
    durations after it (the ratio falls once the limit stops); the peak
    ratio |h_tilde_k| / hbar_k and the time it spends above 1 + eps (s)."""
    allocator = DynamicAllocator(case.p_OGs_O, list(case.beta), K, case.epsilon)
    seconds = case.ramp_seconds(rate)
    profile = wrench_limit_profile(
        case.initial_limits, [(0.0, seconds, case.index, case.final_limit)]
    )
    period = seconds / SAMPLES_PER_RAMP
    times, _, _, wrenches = simulate_allocator(
        allocator, case.F_O, profile, (1.0 + TAIL) * seconds, period=period,
        w0=ramp_start_state(case, K), max_step=period,
    )  # fmt: skip
    ratio = np.abs(wrenches[case.index]) / profile.vector_values(times)[case.index]
    over = ratio > 1.0 + case.epsilon
    return {
        "rate": rate,
        "peak_ratio": float(ratio.max()),
        "time_over_s": float(over.sum() * period),
    }


def measured_boundary(case: RampCase, K: float, guess: float) -> dict:
    """The smallest rate (N/s) whose peak ratio exceeds 1 + eps, bracketed
    by bisection (geometric) to BRACKET_RATIO from ``guess``; the runs made
    on the way are returned with it."""
    runs = []

    def lags(rate):
        runs.append(ramp_peak(case, K, rate))
        return runs[-1]["peak_ratio"] > 1.0 + case.epsilon

    low, high = guess / 2.0, guess * 2.0
    while lags(low):
        low, high = low / 2.0, low
    while not lags(high):
        low, high = high, high * 2.0
    while high / low > BRACKET_RATIO:
        middle = math.sqrt(low * high)
        if lags(middle):
            high = middle
        else:
            low = middle
    return {"boundary": math.sqrt(low * high), "low": low, "high": high, "runs": runs}


def random_grasp(rng, count: int) -> np.ndarray:
    """``count`` grasp points (count, 3) in O, m: around a circle of 0.2 to
    0.6 m with a random height."""
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, count))
    radii = rng.uniform(0.2, 0.6, count)
    return np.column_stack(
        (radii * np.cos(angles), radii * np.sin(angles), rng.uniform(-0.1, 0.1, count))
    )


def flow_gradient(w, h, hbar, G_perp, epsilon) -> np.ndarray:
    """grad_w phi(h + G_perp w) = G_perp^T U(h_tilde) h_tilde (the flow
    (20a) is -K times it)."""
    h_tilde = h + G_perp @ w
    return G_perp.T @ (allocation_weights(h_tilde, hbar, epsilon) * h_tilde)


def hessian_min_eigenvalue(w, h, hbar, G_perp, epsilon, step: float = 1e-6):
    """The smallest eigenvalue of the Hessian of w -> phi(h + G_perp w) on
    range(G_perp^T) (phi does not change along ker G_perp: there the Hessian
    is exactly 0), by central differences of ``flow_gradient``, relative to
    the largest |eigenvalue|."""
    Q = free_directions(G_perp, np.eye(w.size))
    columns = []
    for direction in Q.T:
        forward = flow_gradient(w + step * direction, h, hbar, G_perp, epsilon)
        backward = flow_gradient(w - step * direction, h, hbar, G_perp, epsilon)
        columns.append(Q.T @ (forward - backward) / (2.0 * step))
    hessian = np.column_stack(columns)
    eigenvalues = np.linalg.eigvalsh((hessian + hessian.T) / 2.0)
    return float(eigenvalues[0] / max(np.abs(eigenvalues).max(), 1e-300))


def hessian_certificate(arm_count: int, samples: int, seed: int = 0) -> dict:
    """Convexity of w -> phi(h + G_perp w) at ``samples`` random (w, hbar)
    pairs: random grasps, loads and shares, limits from 1 to 60, and states
    w putting each entry inside, near or beyond its limit (|h_tilde| / hbar
    up to 2). Returns the smallest relative eigenvalue and the sample count.
    """
    rng = np.random.default_rng(seed)
    smallest = math.inf
    size = 6 * arm_count
    for _ in range(samples):
        p_OGs_O = random_grasp(rng, arm_count)
        beta = rng.dirichlet(np.ones(arm_count))
        G_perp = null_space_projector(p_OGs_O, beta)
        F_O = rng.normal(0.0, 20.0, 6)
        h = allocate_wrench(F_O, p_OGs_O, beta, None)
        hbar = rng.uniform(1.0, 60.0, size)
        target = rng.uniform(-2.0, 2.0, size) * hbar  # inside, near, beyond
        w = np.linalg.lstsq(G_perp, target - h, rcond=None)[0]
        epsilon = float(rng.uniform(0.01, 0.5))
        smallest = min(smallest, hessian_min_eigenvalue(w, h, hbar, G_perp, epsilon))
    return {"arms": arm_count, "samples": samples, "min_relative_eigenvalue": smallest}
