"""Stability checks of the allocator subsystem at an operating point.

For a desired object wrench F_O and wrench limits hbar:
(a) the equilibrium w* of the flow (20a) reached from w = 0, by Newton's
    method on phi (errata item 5b), cross-checked by simulation;
(b) the analytic Jacobian of w_dot at w* (checked against central finite
    differences), restricted to range(K G_perp^T): the 6N - 6 directions
    that change h_tilde and that the flow from w = 0 never leaves
    (errata item 5); its eigenvalues and the solution P of A^T P + P A + I = 0
    (Drake's RealContinuousLyapunovEquation);
(c) a simulated trajectory from w = 0 with constant inputs: phi is
    non-increasing and G h_tilde = F_O at every logged sample;
(d) a slow ramp of the most loaded limit: after the transient, every
    component stays within (1 + epsilon) hbar.

Notation: wrenches (force; torque) in N and N·m at the grasp points,
expressed in O; w, h, h_tilde and hbar have shape (6N,); time in s.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RealContinuousLyapunovEquation
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource

from coopdrake.systems.dynamic_allocator import (
    DynamicAllocator,
    allocator_flow,
    check_limits,
    lyapunov_hessian,
    lyapunov_value,
)
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.payload_limits import wrench_limit_profile
from coopdrake.systems.static_allocation import allocate_wrench

#: Newton stops when the gradient of phi along the free directions is below
#: this (N-equivalent units).
EQUILIBRIUM_TOLERANCE = 1e-12
#: Rises of phi below this fraction of phi(0) are integration round-off.
PHI_ROUNDOFF = 1e-10


@dataclass
class StabilityReport:
    """What the checks found; wrenches in N and N·m, times in s."""

    static_arm_wrenches: np.ndarray
    equilibrium_state: np.ndarray
    equilibrium_arm_wrenches: np.ndarray
    equilibrium_flow_residual: float
    simulated_equilibrium_error: float
    jacobian_finite_difference_error: float
    eigenvalues: np.ndarray
    lyapunov_min_eigenvalue: float
    settling_time: float
    phi_max_increase: float
    phi_initial: float
    max_grasp_residual: float
    ramp_max_limit_ratio: float
    notes: list[str] = field(default_factory=list)

    @property
    def max_real_part(self) -> float:
        return float(self.eigenvalues.real.max())

    @property
    def is_stable(self) -> bool:
        """Hurwitz on the free directions, P > 0, phi monotone, limits kept."""
        return (
            self.max_real_part < 0.0
            and self.lyapunov_min_eigenvalue > 0.0
            and self.phi_max_increase <= PHI_ROUNDOFF * max(1.0, self.phi_initial)
            and self.ramp_max_limit_ratio <= 1.0
        )

    def format(self) -> str:
        count = self.static_arm_wrenches.size // 6
        lines = ["arm  component   static    equilibrium"]
        for arm in range(count):
            for axis, name in enumerate(("f_x", "f_y", "f_z", "t_x", "t_y", "t_z")):
                k = 6 * arm + axis
                lines.append(
                    f"{arm + 1:>3}  {name:<9} {self.static_arm_wrenches[k]:>8.3f}"
                    f"   {self.equilibrium_arm_wrenches[k]:>8.3f}"
                )
        lines += [
            f"|w_dot(w*)|                    {self.equilibrium_flow_residual:.2e}",
            f"|w*(Newton) - w(simulated)|    {self.simulated_equilibrium_error:.2e}",
            "Jacobian vs finite differences"
            f" {self.jacobian_finite_difference_error:.2e}",
            f"eigenvalues (free directions)  {len(self.eigenvalues)}, max real part"
            f" {self.max_real_part:.4g} 1/s",
            f"Lyapunov P min eigenvalue      {self.lyapunov_min_eigenvalue:.4g} s",
            f"settling time (1% of the move) {self.settling_time:.3f} s",
            f"phi largest rise along (20)    {self.phi_max_increase:.2e}",
            f"max |G h_tilde - F_O|          {self.max_grasp_residual:.2e}",
            f"ramp: max |h_tilde| / ((1+eps) hbar) after transient"
            f" {self.ramp_max_limit_ratio:.4f}",
            f"stable: {self.is_stable}",
        ]
        return "\n".join(lines + self.notes)


def free_directions(G_perp: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Orthonormal basis (6N, 6N - 6) of range(K G_perp^T), where w lives."""
    U, singular_values, _ = np.linalg.svd(K @ G_perp.T)
    rank = int((singular_values > 1e-10 * singular_values[0]).sum())
    return U[:, :rank]


def flow_jacobian(w, h, hbar, G_perp, K, epsilon) -> np.ndarray:
    """d w_dot / d w = -K G_perp^T diag(phi'') G_perp at w (analytic)."""
    hessian = lyapunov_hessian(h + G_perp @ w, hbar, epsilon)
    return -K @ G_perp.T @ (hessian[:, None] * G_perp)


def find_equilibrium(h, hbar, G_perp, K, epsilon, *, max_iterations: int = 200):
    """Returns w* in range(K G_perp^T) with w_dot(w*) = 0: the rest point from 0.

    Damped Newton on phi(h + G_perp Q y) over y, w = Q y; phi is strictly
    convex there, so the minimizer is unique.
    """
    Q = free_directions(G_perp, K)
    M = G_perp @ Q
    y = np.zeros(Q.shape[1])
    for _ in range(max_iterations):
        h_tilde = h + M @ y
        gradient = M.T @ (h_tilde / _denominator(h_tilde, hbar, epsilon))
        if np.abs(gradient).max() < EQUILIBRIUM_TOLERANCE:
            break
        hessian = M.T @ (lyapunov_hessian(h_tilde, hbar, epsilon)[:, None] * M)
        step = np.linalg.solve(hessian, gradient)
        scale, value = 1.0, lyapunov_value(h_tilde, hbar, epsilon)
        while (
            lyapunov_value(h + M @ (y - scale * step), hbar, epsilon)
            > value - 1e-4 * scale * gradient @ step
            and scale > 1e-10
        ):
            scale *= 0.5
        y = y - scale * step
    return Q @ y


def _denominator(h_tilde, hbar, epsilon):
    return (1.0 + epsilon) * hbar - np.minimum(np.abs(h_tilde), hbar)


@dataclass(frozen=True)
class RampCheck:
    """Check (d): the most loaded limit ramps to ``factor`` times its value
    over ``duration`` s, starting at ``transient`` s (when it is checked)."""

    transient: float = 0.5
    duration: float = 2.0
    factor: float = 0.8


def check_stability(
    p_OGs_O, beta, F_O, wrench_limits, *, lam=None, K=100.0, epsilon=0.05,
    duration: float = 2.0, ramp: RampCheck = RampCheck(),
) -> StabilityReport:  # fmt: skip
    """Runs checks (a)-(d) on the allocator subsystem; returns a report.

    p_OGs_O, beta, lam: the static allocation (see StaticAllocator); F_O:
    the desired object wrench (6,), N and N·m; wrench_limits: hbar (6N,);
    K, epsilon: the dynamic allocator's gain and margin; duration: simulated
    time of (a) and (c), s; ramp: check (d).
    """

    def make_allocator():
        return DynamicAllocator(p_OGs_O, beta, K, epsilon, lam)

    allocator = make_allocator()
    h = allocate_wrench(F_O, p_OGs_O, beta, lam)
    flow = _Flow(
        h,
        check_limits(wrench_limits, h.size),
        allocator.G_perp,
        allocator.K,
        allocator.epsilon,
    )
    w_star = find_equilibrium(flow.h, flow.hbar, flow.G_perp, flow.K, flow.epsilon)
    h_star = flow.h + flow.G_perp @ w_star
    eigenvalues, lyapunov_min, fd_error = _linearization(flow, w_star)
    trajectory = _trajectory_check(
        make_allocator(), F_O, grasp_matrix(p_OGs_O), flow.hbar, h_star, duration
    )
    ramp_ratio, ramp_note = _ramp_check(make_allocator(), F_O, flow, h_star, ramp)
    return StabilityReport(
        static_arm_wrenches=flow.h,
        equilibrium_state=w_star,
        equilibrium_arm_wrenches=h_star,
        equilibrium_flow_residual=float(
            np.abs(allocator_flow(w_star, *flow.arguments)).max()
        ),
        simulated_equilibrium_error=float(np.abs(trajectory.w_final - w_star).max()),
        jacobian_finite_difference_error=float(fd_error),
        eigenvalues=eigenvalues,
        lyapunov_min_eigenvalue=lyapunov_min,
        settling_time=trajectory.settling_time,
        phi_max_increase=float(np.max(np.diff(trajectory.phi), initial=0.0)),
        phi_initial=float(trajectory.phi[0]),
        max_grasp_residual=trajectory.grasp_residual,
        ramp_max_limit_ratio=ramp_ratio,
        notes=[ramp_note],
    )


@dataclass(frozen=True)
class _Flow:
    """The flow (20a) at one operating point: h (6N, the static allocation),
    hbar (6N), G_perp (6N, 6N), K (6N, 6N) and epsilon."""

    h: np.ndarray
    hbar: np.ndarray
    G_perp: np.ndarray
    K: np.ndarray
    epsilon: float

    @property
    def arguments(self) -> tuple:
        """(h, hbar, G_perp, K, epsilon), as ``allocator_flow`` takes them."""
        return self.h, self.hbar, self.G_perp, self.K, self.epsilon


@dataclass(frozen=True)
class _Trajectory:
    """Check (c): w at the end (6N), phi at every sample, when h_tilde came
    within 1 % of its move from h_star (s) and the largest |G h_tilde - F_O|
    (N and N·m)."""

    w_final: np.ndarray
    phi: np.ndarray
    settling_time: float
    grasp_residual: float


def _trajectory_check(allocator, F_O, G, hbar, h_star, duration) -> _Trajectory:
    times, w_final, phis, arm_wrenches = simulate_allocator(
        allocator, F_O, wrench_limit_profile(hbar), duration
    )
    grasp_residual = np.abs(G @ arm_wrenches - np.asarray(F_O)[:, None]).max()
    distance = np.abs(arm_wrenches - h_star[:, None]).max(axis=0)
    settled = distance <= 0.01 * max(distance[0], 1e-12)
    settling_time = float(times[np.argmax(settled)]) if settled.any() else np.inf
    return _Trajectory(w_final, phis, settling_time, float(grasp_residual))


def _linearization(flow: _Flow, w_star):
    """Check (b): eigenvalues of the Jacobian on the free directions, the
    smallest eigenvalue of its Lyapunov matrix P (s), and the Jacobian's
    relative difference from central finite differences."""
    jacobian = flow_jacobian(w_star, *flow.arguments)
    fd_error = np.abs(
        jacobian - _finite_difference_jacobian(w_star, *flow.arguments)
    ).max() / max(1.0, np.abs(jacobian).max())
    Q = free_directions(flow.G_perp, flow.K)
    A = Q.T @ jacobian @ Q
    P = RealContinuousLyapunovEquation(A, np.eye(A.shape[0]))
    lyapunov_min = float(np.linalg.eigvalsh((P + P.T) / 2)[0])
    return np.linalg.eigvals(A), lyapunov_min, fd_error


def _ramp_check(allocator, F_O, flow: _Flow, h_star, check: RampCheck):
    """Check (d): the largest |h_tilde| / ((1 + eps) hbar) after the
    transient while the most loaded limit ramps; (ratio, a note saying which
    limit ramped)."""
    hbar = flow.hbar
    transient, ramp_duration, factor = check.transient, check.duration, check.factor
    most_loaded = int(np.argmax(np.abs(h_star) / hbar))
    ramp = wrench_limit_profile(
        hbar, [(transient, ramp_duration, most_loaded, factor * hbar[most_loaded])]
    )
    ramp_times, _, _, ramp_wrenches = simulate_allocator(
        allocator, F_O, ramp, transient + ramp_duration + 1.0
    )
    ramp_limits = ramp.vector_values(ramp_times)
    after = ramp_times >= transient
    ratio = np.abs(ramp_wrenches[:, after]) / (
        (1.0 + flow.epsilon) * ramp_limits[:, after]
    )
    note = (
        f"ramp: limit {most_loaded} ({hbar[most_loaded]:.3g}) to"
        f" {factor:g}x over {ramp_duration:g} s from t = {transient:g} s"
    )
    return float(ratio.max()), note


def _finite_difference_jacobian(w, h, hbar, G_perp, K, epsilon, step=1e-6):
    columns = []
    for k in range(w.size):
        dw = np.zeros(w.size)
        dw[k] = step
        forward = allocator_flow(w + dw, h, hbar, G_perp, K, epsilon)
        backward = allocator_flow(w - dw, h, hbar, G_perp, K, epsilon)
        columns.append((forward - backward) / (2.0 * step))
    return np.column_stack(columns)


def simulate_allocator(
    allocator: DynamicAllocator, F_O, limit_profile, duration: float, *,
    period: float = 1e-3, w0=None, max_step: float = 0.01,
):  # fmt: skip
    """Simulates the allocator with constant F_O and a limit profile, from
    w = ``w0`` (None: 0), steps of at most ``max_step`` s.

    Returns (times, final w, phi, h_tilde), sampled every ``period`` s.
    """
    builder = DiagramBuilder()
    builder.AddSystem(allocator)
    # F_O as a fixed input value, not a ConstantVectorSource: a source's
    # output counts as time- and state-dependent, so every integrator stage
    # would recompute the static allocation.
    builder.ExportInput(allocator.get_input_port_object_wrench(), "object_wrench")
    limits = builder.AddSystem(TrajectorySource(limit_profile))
    builder.Connect(limits.get_output_port(), allocator.get_input_port_wrench_limits())
    phi_log = LogVectorOutput(
        allocator.get_output_port_lyapunov_value(), builder, period
    )
    wrench_log = LogVectorOutput(
        allocator.get_output_port_grasp_wrenches(), builder, period
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    diagram.get_input_port().FixValue(
        simulator.get_mutable_context(), np.asarray(F_O, dtype=float)
    )
    if w0 is not None:
        allocator.GetMyContextFromRoot(
            simulator.get_mutable_context()
        ).SetContinuousState(w0)
    # Implicit and error-controlled: small limits make the flow stiff.
    ResetIntegratorFromFlags(simulator, "radau3", max_step)
    simulator.get_mutable_integrator().set_target_accuracy(1e-6)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    w_final = allocator.GetMyContextFromRoot(context).get_continuous_state_vector()
    wrenches = wrench_log.FindLog(context)
    return (
        wrenches.sample_times(),
        w_final.CopyToVector(),
        phi_log.FindLog(context).data()[0],
        wrenches.data(),
    )
