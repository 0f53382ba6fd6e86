"""Benchmarks: allocation against solvers, scaling in N, the full stack's speed.

    python -m benchmarks.run [--quick] [--json FILE] [--update-docs] [--profile]

Every number comes from this one run, side by side, because these machines
are noisy; times are medians of repeated batches, in µs per call unless
named otherwise. Timings are never asserted in tests; this command checks
the targets of issue 7 and prints which hold.
"""

import argparse
import contextlib
import cProfile
import dataclasses
import importlib
import json
import math
import os
import pkgutil
import platform
import pstats
import re
import sys
import time
import timeit
from pathlib import Path

import numpy as np
from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions
from pydrake.systems.analysis import Simulator

from coopdrake.diagrams.cooperative_stack import build_cooperative_stack
from coopdrake.diagrams.joint_hold import (
    HOLD_KD,
    HOLD_KP,
    build_joint_hold_diagram,
    holding_feedforward,
)
from coopdrake.diagrams.scenario import DynamicNullSpace, WeightedInverse
from coopdrake.experiments.case_kinds import build_welded_case
from coopdrake.experiments.pipeline import plan
from coopdrake.experiments.settings import CaseScenario
from coopdrake.systems.contact_forces import (
    hold_force_along_direction,
    hold_force_directions,
    optimal_hold_force,
)
from coopdrake.systems.dynamic_allocator import DynamicAllocator
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.impedance_controller import CartesianImpedanceController
from coopdrake.systems.static_allocation import (
    StaticAllocator,
    allocate_wrench,
    allocation_matrix,
)

SIZES = (2, 4, 8, 16, 32, 64)
ROOT = Path(__file__).resolve().parents[1]
TABLE_BEGIN = "<!-- benchmarks:begin -->"
TABLE_END = "<!-- benchmarks:end -->"


def sec_v_case(
    command="hold", strategy=WeightedInverse, *, beta=(0.7, 0.3), lam=(0.7, 0.3),
    **every,
):  # fmt: skip
    """The resolved Sec. V case of ``command`` (through the one pipeline)
    with ``strategy``'s beta and lam (None: the zero-offset weights and
    lambda = beta), ``every`` set on it (``duration=2.0``)."""
    shares = strategy(beta=None if beta is None else list(beta), lam=list(lam or []))
    ((_, scenario),) = plan(CaseScenario(allocation=shares), command, every=every)
    return scenario


def squeeze_case_scenario(seconds: float):
    """squeeze-box's default case (box, SOCP, margin 1.5), ``seconds`` long."""
    ((_, scenario),) = plan(CaseScenario(), "squeeze-box", every={"duration": seconds})
    return scenario


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import pydrake

    version = getattr(pydrake, "__version__", None) or _drake_version()
    return (
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()},"
        f" drake {version}, numpy {np.__version__}"
    )


def _drake_version() -> str:
    from importlib.metadata import version

    return version("drake")


def median_us(function, *, calls: int, repeats: int) -> float:
    """Median over ``repeats`` batches of the time per call, µs."""
    times = timeit.repeat(function, number=calls, repeat=repeats)
    return float(np.median(times) / calls * 1e6)


def random_grasp(count: int, seed: int):
    rng = np.random.default_rng(seed)
    p_OGs_O = rng.uniform(-1.0, 1.0, (count, 3))
    beta = rng.uniform(0.1, 1.0, count)
    return p_OGs_O, beta / beta.sum(), rng.normal(scale=10.0, size=6)


def lstsq_allocation(F_O, p_OGs_O, beta):
    """Weighted least norm of problem (5), G built per call (numpy)."""
    scale = np.repeat(np.sqrt(beta), 6)
    return scale * np.linalg.lstsq(grasp_matrix(p_OGs_O) * scale, F_O, rcond=None)[0]


_OSQP = OsqpSolver()
_OSQP_OPTIONS = SolverOptions()
for _name, _value in (
    ("eps_abs", 1e-10),
    ("eps_rel", 1e-10),
    ("polishing", 1),
    ("max_iter", 20000),
):
    _OSQP_OPTIONS.SetOption(OsqpSolver.id(), _name, _value)


def qp_allocation(F_O, p_OGs_O, beta):
    """Problem (5) through MathematicalProgram, OSQP named explicitly."""
    count = len(beta)
    prog = MathematicalProgram()
    h = prog.NewContinuousVariables(6 * count, "h")
    prog.AddQuadraticCost(
        np.diag(np.repeat(2.0 / beta, 6)), np.zeros(6 * count), h, True
    )
    prog.AddLinearEqualityConstraint(grasp_matrix(p_OGs_O), F_O, h)
    result = _OSQP.Solve(prog, None, _OSQP_OPTIONS)
    if not result.is_success():
        raise RuntimeError(f"OSQP failed: {result.get_solution_result()}")
    return result.GetSolution(h)


def allocation_row(count: int, scale: int) -> dict:
    """One N: every method on the same random grasp and wrench."""
    p_OGs_O, beta, F_O = random_grasp(count, seed=count)
    closed = allocate_wrench(F_O, p_OGs_O, beta)
    A = allocation_matrix(p_OGs_O, beta)
    difference = max(
        np.abs(lstsq_allocation(F_O, p_OGs_O, beta) - closed).max(),
        np.abs(qp_allocation(F_O, p_OGs_O, beta) - closed).max(),
    )
    return {
        "N": count,
        # allocate_wrench in a loop over wrenches with fixed grasps: its
        # parameter cache is warm, as in a control loop.
        "closed_form_us": median_us(
            lambda: allocate_wrench(F_O, p_OGs_O, beta), calls=400 * scale, repeats=5
        ),
        # The closed-form map built anew for every call (new grasps each time).
        "closed_form_cold_us": median_us(
            lambda: allocation_matrix(p_OGs_O, beta) @ F_O, calls=100 * scale, repeats=5
        ),
        "precomputed_us": median_us(lambda: A @ F_O, calls=2000 * scale, repeats=5),
        "lstsq_us": median_us(
            lambda: lstsq_allocation(F_O, p_OGs_O, beta), calls=100 * scale, repeats=5
        ),
        "qp_us": median_us(
            lambda: qp_allocation(F_O, p_OGs_O, beta),
            calls=max(2, 20 * scale // max(1, count // 16)),
            repeats=3,
        ),
        "max_abs_diff": float(difference),
    }


def static_allocation(quick: bool) -> list[dict]:
    scale = 1 if quick else 5
    return [allocation_row(count, scale) for count in SIZES]


def growth_exponents(rows: list[dict]) -> dict:
    """Slope of log(time) against log(N), per method."""
    sizes = np.log([row["N"] for row in rows])
    return {
        key: float(np.polyfit(sizes, np.log([row[key] for row in rows]), 1)[0])
        for key in ("closed_form_us", "closed_form_cold_us", "lstsq_us", "qp_us")
    }


def batched(quick: bool) -> dict:
    p_OGs_O, beta, _ = random_grasp(2, seed=7)
    wrenches = np.random.default_rng(8).normal(size=(10_000, 6))
    batch = allocate_wrench(wrenches, p_OGs_O, beta)
    one_by_one = np.array([allocate_wrench(F, p_OGs_O, beta) for F in wrenches[:50]])
    seconds = (
        median_us(lambda: allocate_wrench(wrenches, p_OGs_O, beta), calls=5, repeats=5)
        / 1e6
    )
    return {
        "wrenches": len(wrenches),
        "N": 2,
        "us_per_wrench": seconds / len(wrenches) * 1e6,
        "max_abs_diff": float(np.abs(batch[:50] - one_by_one).max()),
    }


def dynamic_allocator_context():
    """The Sec. V beam's DynamicAllocator with arm 2's f_z limit at 12 N."""
    p_OGs_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
    allocator = DynamicAllocator(p_OGs_O, [0.5, 0.5], 100.0, 0.05)
    context = allocator.CreateDefaultContext()
    limits = np.tile([50.0, 50.0, 50.0, 10.0, 10.0, 10.0], 2)
    limits[8] = 12.0
    allocator.get_input_port_object_wrench().FixValue(
        context, [0.0, 0.0, 33.4, 0.0, 0.0, 0.0]
    )
    allocator.get_input_port_wrench_limits().FixValue(context, limits)
    return allocator, context


def system_step(quick: bool) -> dict:
    """µs per evaluation after a change of input or state (the per-step case)."""
    calls = 500 if quick else 3000
    p_OGs_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
    allocator = StaticAllocator(p_OGs_O, [0.7, 0.3])
    context = allocator.CreateDefaultContext()
    port = allocator.get_input_port_object_wrench()
    output = allocator.get_output_port_grasp_wrenches()
    wrench = np.array([0.0, 0.0, 33.4, 0.0, 0.0, 0.0])

    def fix_only():
        wrench[0] += 1e-9
        port.FixValue(context, wrench)

    def static_step():
        fix_only()
        output.Eval(context)

    dynamic, dynamic_context = dynamic_allocator_context()
    derivatives = dynamic.AllocateTimeDerivatives()
    state = np.zeros(12)

    def set_only():
        state[0] += 1e-9
        dynamic_context.SetContinuousState(state)

    def dynamic_step():
        set_only()
        dynamic.CalcTimeDerivatives(dynamic_context, derivatives)

    fix = median_us(fix_only, calls=calls, repeats=5)
    set_state = median_us(set_only, calls=calls, repeats=5)
    return {
        "static_allocator_us": median_us(static_step, calls=calls, repeats=5) - fix,
        "dynamic_allocator_derivative_us": median_us(
            dynamic_step, calls=calls, repeats=5
        )
        - set_state,
        "input_change_overhead_us": fix,
        "state_change_overhead_us": set_state,
    }


def full_stack(quick: bool, *, profile: bool = False, runs: int = 3) -> dict:
    """Case 2 of hold-beam against the C++ PidController hold, same plant.

    Each of ``runs`` rounds times one whole run of the stack, then one of the
    baseline; the report is the round of median ``wall_ratio`` (one round
    alone swings by ~5 % with the machine's drift), with every round's ratio
    beside it. ``profile`` profiles the first round's stack run.
    """
    seconds = simulated_seconds(2.0 if quick else 5.0)
    scenario = sec_v_case(duration=seconds)
    rounds = []
    for round_index in range(runs):
        simulator = Simulator(build_cooperative_stack(scenario).diagram)
        simulator.Initialize()
        profiler = cProfile.Profile() if profile and round_index == 0 else None
        start = time.perf_counter()
        if profiler:
            profiler.enable()
        simulator.AdvanceTo(seconds)
        if profiler:
            profiler.disable()
        wall = time.perf_counter() - start
        baseline = pid_hold_simulator(scenario)
        start = time.perf_counter()
        baseline.AdvanceTo(seconds)
        rounds.append((wall, time.perf_counter() - start))
        if profiler:
            stats = pstats.Stats(profiler, stream=sys.stdout)
            stats.sort_stats("tottime").print_stats(12)
    wall, baseline_wall = median_round(rounds)
    return {
        "sim_seconds": seconds,
        "wall_seconds": wall,
        "real_time_factor": seconds / wall,
        "baseline_wall_seconds": baseline_wall,
        "baseline_real_time_factor": seconds / baseline_wall,
        "wall_ratio": wall / baseline_wall,
        "wall_ratio_rounds": [wall / baseline for wall, baseline in rounds],
    }


def median_round(rounds):
    """The (wall, baseline_wall) round of median wall ratio (an odd count)."""
    return sorted(rounds, key=lambda walls: walls[0] / walls[1])[len(rounds) // 2]


def step_walls(simulator, seconds: float, step: float = 1e-3) -> np.ndarray:
    """Wall time (s) of each plant step, advancing ``step`` at a time."""
    count = round(seconds / step)
    walls = np.empty(count)
    now = simulator.get_context().get_time()
    for k in range(count):
        start = time.perf_counter()
        simulator.AdvanceTo(now + (k + 1) * step)
        walls[k] = time.perf_counter() - start
    return walls


def python_system_times(make_simulator, seconds: float) -> dict:
    """Mean µs per plant step spent in each coopdrake system's own Calc
    methods (exclusive: less the Calc methods of other systems they evaluate).

    A separate, instrumented run (the wrappers cost time themselves): the
    methods are wrapped first, then ``make_simulator()`` builds the diagram,
    since a system binds its Calc callbacks when it is constructed.
    """
    import coopdrake.systems as package

    totals = {}
    nested = []  # time spent in the Calc methods a Calc evaluated
    originals = []
    for module_info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f"coopdrake.systems.{module_info.name}")
        for cls in vars(module).values():
            if not (isinstance(cls, type) and cls.__module__ == module.__name__):
                continue
            for name, method in list(vars(cls).items()):
                if not (name.startswith("_calc") or name == "DoCalcTimeDerivatives"):
                    continue

                def timed(*args, _method=method, _key=cls.__name__, **kwargs):
                    start = time.perf_counter()
                    nested.append(0.0)
                    try:
                        return _method(*args, **kwargs)
                    finally:
                        elapsed = time.perf_counter() - start
                        own = elapsed - nested.pop()  # less what it evaluated
                        totals[_key] = totals.get(_key, 0.0) + own
                        if nested:
                            nested[-1] += elapsed

                originals.append((cls, name, method))
                setattr(cls, name, timed)
    try:
        step_walls(make_simulator(), seconds)
    finally:
        for cls, name, method in originals:
            setattr(cls, name, method)
    steps = round(seconds / 1e-3)
    return {key: 1e6 * value / steps for key, value in sorted(totals.items())}


def pid_hold_simulator(scenario) -> Simulator:
    """An initialized Simulator of the C++ PidController hold of ``scenario``."""
    simulator = Simulator(build_joint_hold_diagram(scenario).diagram)
    simulator.Initialize()
    return simulator


def paired_step_walls(
    simulator, baseline_simulator, seconds: float, step=1e-3, block: int = 100
):
    """Wall time (s) of each plant step of ``simulator`` and of
    ``baseline_simulator``, in alternating blocks of ``block`` steps: the
    machine's load drifts into both alike, while each block runs with its
    own simulator's data in the CPU caches (step by step, the baseline
    would run about 1.5x slower than it does alone)."""
    count = round(seconds / step)
    walls = np.empty((count, 2))
    pair = (simulator, baseline_simulator)
    starts = [each.get_context().get_time() for each in pair]
    for first in range(0, count, block):
        for column, (each, now) in enumerate(zip(pair, starts, strict=True)):
            for k in range(first, min(first + block, count)):
                start = time.perf_counter()
                each.AdvanceTo(now + (k + 1) * step)
                walls[k, column] = time.perf_counter() - start
    return walls[:, 0], walls[:, 1]


def control_compute(quick: bool) -> dict:
    """Control compute per 1 ms plant step: the wall of each stack step less
    the wall of the C++ PidController baseline's step on the same plant,
    in alternating blocks (``paired_step_walls``; mean, P99, max, µs), and
    per-system Calc times.

    The squeeze case runs on another plant (point contacts, no welds), which
    no C++ controller holds: its control compute is the sum of its systems'
    Calc times, and its per-step wall is reported beside.
    """
    from coopdrake.diagrams.squeeze_stack import build_squeeze_stack
    from coopdrake.diagrams.stack import make_simulator

    seconds = simulated_seconds(2.0 if quick else 5.0)
    hold = sec_v_case(duration=seconds)
    drop = sec_v_case("capacity-drop", DynamicNullSpace, duration=seconds)
    squeeze = squeeze_case_scenario(seconds)

    builders = {
        "static": lambda: build_cooperative_stack(hold),
        "dynamic": lambda: build_welded_case(drop),
        "squeeze": lambda: build_squeeze_stack(squeeze),
    }
    results = {}
    for name, build in builders.items():
        walls, baseline_walls = paired_step_walls(
            make_simulator(build()), pid_hold_simulator(hold), seconds
        )
        systems = python_system_times(
            lambda build=build: make_simulator(build()), min(seconds, 1.0)
        )
        if name == "squeeze":  # no baseline: the sum of its systems' times
            compute = np.array([1e-6 * sum(systems.values())])
        else:
            compute = walls - baseline_walls
            results.setdefault("baseline_step_us", 1e6 * float(baseline_walls.mean()))
        results[name] = {
            "mean_us": float(1e6 * compute.mean()),
            "p99_us": float(1e6 * np.percentile(compute, 99)),
            "max_us": float(1e6 * compute.max()),
            "step_mean_us": float(1e6 * walls.mean()),
            "wall_ratio": float(walls.sum() / baseline_walls.sum()),
            "systems_us": systems,
        }
    return results


def mean_paired_difference(make_a, make_b, seconds: float) -> float:
    """Mean per-step wall of simulator A less B (µs), paired in four segments
    of alternating order (``paired_step_walls``)."""
    a, b = make_a(), make_b()
    differences = []
    for segment in range(4):
        first, second = (a, b) if segment % 2 == 0 else (b, a)
        walls = paired_step_walls(first, second, seconds / 4)
        a_walls, b_walls = walls if segment % 2 == 0 else walls[::-1]
        differences.append(a_walls - b_walls)
    return float(1e6 * np.concatenate(differences).mean())


class _BaselineLawHold(CartesianImpedanceController):
    """The impedance controller's ports with the C++ baseline's law in place
    of its own: the joint PD about q0 plus the holding feedforward
    (``build_joint_hold_diagram``). The plant then moves as in the baseline,
    so the stack's extra time is that of its Python systems and ports alone."""

    feedforward = None  # tau_ff of this arm, N·m: set by baseline_law_simulator

    def calc_joint_torques(self, context, output):
        x = self._arm_state.Eval(context)
        n = self._joints
        q_0 = context.get_numeric_parameter(self._posture).value()
        output.set_value(self.feedforward + HOLD_KP * (q_0 - x[:n]) - HOLD_KD * x[n:])


@contextlib.contextmanager
def controllers_replaced_by(controller_class):
    """Stacks built inside use ``controller_class`` for every arm's
    ``CartesianImpedanceController`` (a subclass with the same ports)."""
    from coopdrake.diagrams import stack

    stack.CartesianImpedanceController = controller_class
    try:
        yield
    finally:
        stack.CartesianImpedanceController = CartesianImpedanceController


def baseline_law_simulator(scenario) -> Simulator:
    """An initialized Simulator of the stack of ``scenario`` whose controllers
    run the baseline's law (``_BaselineLawHold``)."""
    from coopdrake.diagrams.stack import make_simulator

    with controllers_replaced_by(_BaselineLawHold):
        stack = build_cooperative_stack(scenario)
    feedforward = holding_feedforward(stack.cooperative, stack.scenario)
    for arm, torques in zip(stack.cooperative.arms, feedforward, strict=True):
        stack.control.diagram.GetSubsystemByName(
            f"{arm.name}.impedance"
        ).feedforward = torques
    return make_simulator(stack)


def controller_warm_us(stack, quick: bool) -> float:
    """One arm1 controller Calc after a state change, back to back (µs)."""
    from pydrake.math import RigidTransform

    controller = stack.control.diagram.GetSubsystemByName("arm1.impedance")
    context = controller.CreateDefaultContext()
    controller.get_input_port_desired_tool_pose().FixValue(
        context, RigidTransform([0.4, -0.3, 0.7])
    )
    controller.get_input_port_desired_tool_spatial_velocity().FixValue(
        context, np.zeros(6)
    )
    controller.get_input_port_desired_wrench().FixValue(
        context, np.r_[0, 0, 10.0, 0, 0, 0]
    )
    q = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 1.2, 0.0])
    state = controller.get_input_port_arm_state().FixValue(context, np.r_[q, q * 0])
    torques = controller.get_output_port_joint_torques()
    changes = iter(range(10**9))

    def change_state():
        state.GetMutableData().set_value(np.r_[q + 1e-9 * (next(changes) % 7), q * 0])

    def change_and_calc():
        change_state()
        torques.Eval(context)

    calls = 500 if quick else 3000
    return median_us(change_and_calc, calls=calls, repeats=5) - median_us(
        change_state, calls=calls, repeats=5
    )


def controller_in_loop_seconds(scenario, seconds: float) -> dict:
    """Each arm's controller Calc in the simulation loop: name -> the wall
    time of every call (s), over ``seconds`` of simulated time."""
    from coopdrake.diagrams.stack import make_simulator

    in_loop = {}
    calc = CartesianImpedanceController.calc_joint_torques

    def timed(self, context, output):
        start = time.perf_counter()
        calc(self, context, output)
        in_loop.setdefault(self.get_name(), []).append(time.perf_counter() - start)

    CartesianImpedanceController.calc_joint_torques = timed
    try:
        make_simulator(build_cooperative_stack(scenario)).AdvanceTo(seconds)
    finally:
        CartesianImpedanceController.calc_joint_torques = calc
    return in_loop


def control_budget(quick: bool) -> dict:
    """Where the static stack's control compute goes (µs per 1 ms step).

    - ``controller_warm_us``: one controller Calc after a state change, called
      back to back (nothing else between calls);
    - ``controller_in_loop_us``: the same Calc of each arm in the simulation
      loop, where the plant's step runs between calls;
    - ``ports_only_us``: the stack with the baseline's law in its
      controllers (``baseline_law_simulator``), less the C++ baseline
      (paired): the cost of the Python systems, ports and logging alone;
    - ``logging_us``: the stack logging every 10 ms less the same stack
      logging nothing (paired): loggers, wrist sensors and monitor.

    ``run`` adds ``wall_ratio_floor``, 1 + ports_only_us over the baseline's
    step: the static wall ratio with no control law beyond the baseline's.
    """
    from coopdrake.diagrams.stack import make_simulator

    seconds = simulated_seconds(2.0 if quick else 4.0)
    hold = sec_v_case(duration=seconds)
    warm = controller_warm_us(build_cooperative_stack(hold), quick)
    in_loop = controller_in_loop_seconds(hold, seconds / 2)
    # Logging (nearly) nothing: no check of its sampling, only its cost.
    silent = dataclasses.replace(hold, log_period=10.0)
    return {
        "controller_warm_us": warm,
        "controller_in_loop_us": {
            name.split(".")[0]: float(1e6 * np.mean(times[10:]))
            for name, times in sorted(in_loop.items())
        },
        "ports_only_us": mean_paired_difference(
            lambda: baseline_law_simulator(hold),
            lambda: pid_hold_simulator(hold),
            seconds,
        ),
        "logging_us": mean_paired_difference(
            lambda: make_simulator(build_cooperative_stack(hold)),
            lambda: make_simulator(build_cooperative_stack(silent)),
            seconds,
        ),
    }


class _NudgedTorques(CartesianImpedanceController):
    """The impedance controller with every torque times 1 + 2^-52 (one or
    two units in the last place): a change of round-off size only."""

    def calc_joint_torques(self, context, output):
        super().calc_joint_torques(context, output)
        output.set_value(output.get_value() * (1.0 + np.finfo(float).eps))


def largest_change(first, second, path: str = "") -> tuple[float, str]:
    """(largest |difference|, its path) over the numbers of two summaries
    of the same shape, timings left out."""
    if isinstance(first, dict):
        changes = [
            largest_change(first[key], second[key], f"{path}/{key}")
            for key in first
            if not key.startswith(("wall", "real_time"))
        ]
    elif isinstance(first, list):
        changes = [
            largest_change(a, b, f"{path}[{index}]")
            for index, (a, b) in enumerate(zip(first, second, strict=True))
        ]
    elif isinstance(first, float):
        return abs(first - second), path
    else:
        return 0.0, path
    return max(changes, default=(0.0, path))


def roundoff_sensitivity(quick: bool) -> dict:
    """How far round-off alone moves the results: the hold of case 2,
    simulated as it is and with every joint torque times 1 + 2^-52
    (``_NudgedTorques``). The plant's contact solver iterates to
    a tolerance, so a change this small still shows in the summary; it is the
    floor below which "results unchanged" cannot be asked of a law whose
    arithmetic is reordered."""
    from coopdrake.experiments.runner import simulate_case

    seconds = simulated_seconds(1.0 if quick else 2.0)
    hold = sec_v_case(duration=seconds)
    reference = simulate_case(hold, name="reference")[1].summary
    with controllers_replaced_by(_NudgedTorques):
        nudged = simulate_case(hold, name="nudged")[1].summary
    change, where = largest_change(reference, nudged)
    return {"sim_seconds": seconds, "max_summary_change": change, "where": where}


def squeeze_case(quick: bool) -> dict:
    """The default squeeze-box case (box, SOCP, margin 1.5): its speed."""
    from coopdrake.diagrams.squeeze_stack import build_squeeze_stack

    seconds = simulated_seconds(2.0 if quick else 4.0)
    stack = build_squeeze_stack(squeeze_case_scenario(seconds))
    simulator = Simulator(stack.diagram, stack.create_context())
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(seconds)
    wall = time.perf_counter() - start
    return {
        "sim_seconds": seconds,
        "wall_seconds": wall,
        "real_time_factor": seconds / wall,
    }


def sweep_throughput(quick: bool) -> dict:
    """Simulated seconds per wall second of a sweep: in-process vs 2 workers.

    Both with warm processes (pydrake imported, one case run first); the
    local cluster's start-up is reported apart. The machine's load average
    is recorded beside, since other work skews the speed-up.
    """
    import tempfile

    from dask.distributed import Client, LocalCluster

    from coopdrake.experiments.sweep import load_sweep, run_case_task

    count, seconds = (4, 1.0) if quick else (8, 2.0)
    seconds = simulated_seconds(seconds)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "sweep.yaml"
        path.write_text(
            f"command: hold\noverrides: {{duration: {seconds}}}\n"
            f"grid: {{impedance.nullspace_stiffness: {list(range(5, 5 + count))}}}\n"
        )
        tasks = [(case.scenario_yaml, case.case_id) for case in load_sweep(path).cases]
    run_case_task(*tasks[0])  # warm
    start = time.perf_counter()
    serial = [run_case_task(*task) for task in tasks]
    serial_wall = time.perf_counter() - start
    start = time.perf_counter()
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = Client(cluster)
    startup = time.perf_counter() - start
    try:
        workers = list(client.scheduler_info()["workers"])
        client.gather(
            [
                client.submit(run_case_task, *tasks[0], workers=[w], pure=False)
                for w in workers
            ]
        )
        start = time.perf_counter()
        parallel = client.gather(
            [client.submit(run_case_task, *task, pure=False) for task in tasks]
        )
        parallel_wall = time.perf_counter() - start
    finally:
        client.close()
        cluster.close()
    simulated = count * seconds
    return {
        "cases": count,
        "sim_seconds_per_case": seconds,
        "one_worker_sim_per_wall": simulated / serial_wall,
        "two_workers_sim_per_wall": simulated / parallel_wall,
        "speedup": serial_wall / parallel_wall,
        "cluster_startup_seconds": startup,
        "load_average_1min": os.getloadavg()[0],
        "same_results": [r["summary"]["checks"] for r in serial]
        == [r["summary"]["checks"] for r in parallel],
    }


def case_build(quick: bool) -> dict:
    """Wall time to build one case's stack: cold (every model file parsed
    from disk, as without the cache) and warm (the text of the model files
    cached in the process, as in a sweep worker after its first case);
    medians."""
    from coopdrake.diagrams.model_files import caching
    from coopdrake.experiments.case_kinds import case_kind

    scenario = sec_v_case(beta=None, lam=None)
    kind = case_kind(scenario)
    builds = 3 if quick else 10

    def build_seconds(cached: bool) -> float:
        walls = []
        with caching(cached):
            kind.build(scenario, meshcat=None)
            for _ in range(builds):
                start = time.perf_counter()
                kind.build(scenario, meshcat=None)
                walls.append(time.perf_counter() - start)
        return float(np.median(walls))

    return {"cold_ms": 1e3 * build_seconds(False), "warm_ms": 1e3 * build_seconds(True)}


def grasp_ik(quick: bool) -> dict:
    """Wall time (s) of one arm's grasp IK (``solve_grasp_configuration``):
    a Panda grasp its q_nominal alone does not reach (the seeded starts
    find it), the slowest of 20 postures perturbed by up to 0.3 rad, and a
    grasp 0.55 m beyond reach (every start tried)."""
    from pydrake.math import RigidTransform

    from coopdrake.diagrams.cooperative_plant import (
        make_controller_plant,
        reach_sphere,
        solve_grasp_configuration,
    )
    from coopdrake.diagrams.resolve import resolve_scenario
    from coopdrake.diagrams.scenario import with_overrides
    from coopdrake.experiments.settings import load_case_scenario

    closer = {
        "arms.0.X_WA.translation": [-0.02, -0.41, 0.0],
        "X_WO.translation": [0.45, 0.0, 0.38],
    }
    pandas = load_case_scenario(ROOT / "examples/scenarios/beam_two_pandas.yaml")
    scenario = resolve_scenario(with_overrides(pandas, closer))
    controller = make_controller_plant(scenario, 0)
    target = scenario.X_WO.GetDeterministicValue() @ RigidTransform([0, -0.4, 0])

    def seconds(q_nominal, X_WT=target) -> float:
        start = time.perf_counter()
        try:
            solve_grasp_configuration(controller, X_WT, q_nominal, "arm1")
        except ValueError:
            pass  # the unreachable grasp: its time is what counts
        return time.perf_counter() - start

    shipped = np.array(scenario.arms[0].q_nominal)
    generator = np.random.default_rng(20261222)
    perturbed = [
        seconds(shipped + generator.uniform(-0.3, 0.3, shipped.size))
        for _ in range(5 if quick else 20)
    ]
    center, radius = reach_sphere(controller.plant, controller.tool_frame)
    beyond = RigidTransform(center + (radius + 0.55) * np.array([0.8, -0.6, 0.0]))
    return {
        "restarted_s": seconds([0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8]),
        "perturbed_max_s": max(perturbed),
        "unreachable_s": seconds(shipped, beyond),
    }


def lcm_cycle(quick: bool) -> dict:
    """The control process's cycle (status received -> commands sent) with
    the simulated robots in the same process on ``memq://``, stepped in
    turn (``run_lockstep``): the Python cost of one cycle with no bus or
    other process in the way; and the robots' wall per plant step."""
    from coopdrake.experiments.lcm_commands import run_lockstep

    seconds = simulated_seconds(1.0 if quick else 3.0)
    start = time.perf_counter()
    control, robots = run_lockstep(sec_v_case(beta=None, lam=None, duration=seconds))
    wall = time.perf_counter() - start
    cycle_ms = sum(control.cycle_times.seconds) * 1e3
    return {
        "sim_seconds": seconds,
        **control.cycle_times.stats(),
        "robots_step_ms": (wall * 1e3 - cycle_ms) / max(robots.steps, 1),
    }


def study_throughput(quick: bool) -> dict:
    """Simulated seconds per wall second of a comparison study (two
    strategies through the capacity drop, ideal and, unless quick, one error
    draw) on 1
    and 2 workers, each from a cold start (the local cluster's start-up
    included: what a user waits for)."""
    import tempfile

    from coopdrake.experiments.compare import finish_study, load_study
    from coopdrake.experiments.sweep import run_sweep

    seconds = simulated_seconds(1.5 if quick else 2.0)
    rates = {}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "study.yaml"
        path.write_text(
            "strategies: {zero_offset: !WeightedInverse {}, qp: !LimitQP {}}\n"
            "scenarios: {drop: {command: capacity-drop, overrides:"
            f" {{duration: {seconds}}}}}}}\ntrials: {0 if quick else 1}\n"
        )
        study = load_study(path)
        for workers in (1, 2):
            start = time.perf_counter()
            run_sweep(
                study.sweep,
                Path(folder) / f"out{workers}",
                workers=workers,
                finish=lambda sweep, out, interrupted: finish_study(
                    study, out, interrupted=interrupted
                ),
            )
            wall = time.perf_counter() - start
            rates[workers] = len(study.sweep.cases) * seconds / wall
    return {
        "cases": len(study.sweep.cases),
        "sim_seconds_per_case": seconds,
        "one_worker_sim_per_wall": rates[1],
        "two_workers_sim_per_wall": rates[2],
    }


def hold_force(quick: bool) -> dict:
    """The exact SOCP against the paper's closed-form direction method."""
    calls = 20 if quick else 100
    p_OCs_O = np.array([[-1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    normals = np.array(
        [[np.sqrt(2) / 2, -np.sqrt(2) / 2, 0.0], [-np.sqrt(3) / 2, -0.5, 0.0]]
    )
    f_moving = np.array([[0.0, 2 / 3, 0.0], [0.0, 1 / 3, 0.0]])
    angles = np.deg2rad([90.0, 200.0, 340.0])
    disc = np.column_stack((np.cos(angles), np.sin(angles), np.zeros(3)))
    cases = {
        "object_a": (p_OCs_O, normals, 0.5, f_moving),
        "disc_3": (disc, -disc, 0.6, np.tile([0.0, 0.0, 1 / 3], (3, 1))),
    }
    results = {}
    for name, (points, cone_normals, eta, moving) in cases.items():

        def paper(points=points, cone_normals=cone_normals, eta=eta, moving=moving):
            return [
                hold_force_along_direction(cone_normals, eta, moving, direction)
                for direction in hold_force_directions(points, cone_normals)
            ]

        def socp(points=points, cone_normals=cone_normals, eta=eta, moving=moving):
            return optimal_hold_force(points, cone_normals, eta, moving)

        best = min(result.cost for result in paper() if result.feasible)
        results[name] = {
            "paper_method_us": median_us(paper, calls=calls, repeats=3),
            "socp_us": median_us(socp, calls=calls, repeats=3),
            "paper_cost": best,
            "socp_cost": socp().cost,
        }
    return results


TARGETS = (
    ("closed form >= 10x faster than the QP at N = 2", "qp_speedup_2", 10.0),
    ("closed form >= 30x faster than the QP at N = 32", "qp_speedup_32", 30.0),
    ("closed form >= 5x faster than lstsq at N = 32", "lstsq_speedup_32", 5.0),
    ("closed form growth in N at most linear (exponent <= 1)", "growth", None),
    ("batched <= 2 µs per wrench", "batched", 2.0),
    ("full stack wall_ratio <= 3", "wall_ratio", 3.0),
    ("full stack real-time factor >= 1", "real_time_factor", 1.0),
    ("sweep: 2 workers >= 1.6x one worker", "sweep_speedup", 1.6),
    ("squeeze case real-time factor >= 0.5", "squeeze_real_time_factor", 0.5),
    ("static control compute <= 150 µs mean per step", "control_static", 150.0),
    ("full stack wall ratio <= 1.6 (static)", "wall_ratio_lean", 1.6),
    ("full stack wall ratio <= 1.9 (dynamic)", "wall_ratio_dynamic", 1.9),
    ("warm per-case build <= 60 ms", "warm_build_ms", 60.0),
    ("LCM control cycle P99 <= 1 ms (in-process)", "lcm_cycle_p99", 1.0),
    ("grasp IK <= 1 s per arm (unreachable: every start)", "grasp_ik", 1.0),
)


def check_targets(results: dict) -> list[dict]:
    rows = {row["N"]: row for row in results["static_allocation"]}
    values = {
        "qp_speedup_2": rows[2]["qp_us"] / rows[2]["closed_form_us"],
        "qp_speedup_32": rows[32]["qp_us"] / rows[32]["closed_form_us"],
        "lstsq_speedup_32": rows[32]["lstsq_us"] / rows[32]["closed_form_us"],
        "growth": results["growth_exponents"]["closed_form_us"],
        "batched": results["batched"]["us_per_wrench"],
        "wall_ratio": results["full_stack"]["wall_ratio"],
        "real_time_factor": results["full_stack"]["real_time_factor"],
        "sweep_speedup": results["sweep"]["speedup"],
        "squeeze_real_time_factor": results["squeeze"]["real_time_factor"],
        "control_static": results["control_compute"]["static"]["mean_us"],
        "wall_ratio_lean": results["full_stack"]["wall_ratio_paired"],
        "wall_ratio_dynamic": results["full_stack"]["wall_ratio_dynamic"],
        "warm_build_ms": results["case_build"]["warm_ms"],
        "lcm_cycle_p99": results["lcm_cycle"]["p99_ms"],
        "grasp_ik": max(results["grasp_ik"].values()),
    }
    checks = []
    for text, key, bound in TARGETS:
        value = values[key]
        if key == "growth":
            met = value <= 1.0
        elif key in (
            "batched",
            "wall_ratio",
            "control_static",
            "wall_ratio_lean",
            "wall_ratio_dynamic",
            "warm_build_ms",
            "lcm_cycle_p99",
            "grasp_ik",
        ):
            met = value <= bound
        else:
            met = value >= bound
        checks.append({"target": text, "value": value, "met": bool(met)})
    return checks


def _allocation_and_stack_lines(results: dict) -> list[str]:
    lines = [
        f"Machine: {results['machine']}; {results['mode']} run.",
        "",
        "| N | closed form (µs) | closed form, cold (µs) | precomputed A F (µs) |"
        " lstsq, G per call (µs) | QP, OSQP (µs) | max diff |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in results["static_allocation"]:
        lines.append(
            f"| {row['N']} | {row['closed_form_us']:.1f}"
            f" | {row['closed_form_cold_us']:.1f}"
            f" | {row['precomputed_us']:.2f} | {row['lstsq_us']:.1f} |"
            f" {row['qp_us']:.0f} | {row['max_abs_diff']:.1e} |"
        )
    growth = results["growth_exponents"]
    stack = results["full_stack"]
    step = results["system_step"]
    lines += [
        "",
        "Growth exponents in N: closed form {closed_form_us:.2f}, cold"
        " {closed_form_cold_us:.2f}, lstsq {lstsq_us:.2f}, QP {qp_us:.2f}.".format(
            **growth
        ),
        f"Batched: {results['batched']['us_per_wrench']:.3f} µs per wrench"
        f" (10^4 wrenches, N = 2).",
        f"System steps: StaticAllocator {step['static_allocator_us']:.1f} µs,"
        f" DynamicAllocator derivative {step['dynamic_allocator_derivative_us']:.1f}"
        " µs (N = 2, net of the input/state change).",
        f"Full stack, hold-beam case 2, {stack['sim_seconds']:g} s: wall"
        f" {stack['wall_seconds']:.2f} s (real-time factor"
        f" {stack['real_time_factor']:.2f}); C++ PidController baseline"
        f" {stack['baseline_wall_seconds']:.2f} s (factor"
        f" {stack['baseline_real_time_factor']:.2f}); wall ratio"
        f" {stack['wall_ratio']:.2f} (median of"
        f" {len(stack['wall_ratio_rounds'])} rounds: "
        + ", ".join(f"{ratio:.2f}" for ratio in stack["wall_ratio_rounds"])
        + ").",
    ]
    return lines


def _speed_lines(results: dict) -> list[str]:
    lines = []
    for name, row in results["hold_force"].items():
        lines.append(
            f"Hold force, {name}: paper method {row['paper_method_us']:.0f} µs (cost"
            f" {row['paper_cost']:.4f} N^2), SOCP {row['socp_us']:.0f} µs (cost"
            f" {row['socp_cost']:.4f} N^2)."
        )
    build, study = results["case_build"], results["study"]
    lines.append(
        f"Per-case build (the Sec. V beam): cold {build['cold_ms']:.0f} ms (every"
        f" model file parsed from disk), warm {build['warm_ms']:.0f} ms (model"
        f" text cached in the worker). Comparison study, {study['cases']} cases of"
        f" {study['sim_seconds_per_case']:g} s from a cold start: 1 worker"
        f" {study['one_worker_sim_per_wall']:.2f}, 2 workers"
        f" {study['two_workers_sim_per_wall']:.2f} simulated s per wall s."
    )
    ik = results["grasp_ik"]
    lines.append(
        f"Grasp IK, one Panda: {ik['restarted_s']:.2f} s where q_nominal alone"
        f" stops short, at most {ik['perturbed_max_s']:.2f} s over perturbed"
        f" postures, {ik['unreachable_s']:.2f} s for a grasp beyond reach (every"
        " start tried)."
    )
    sweep = results["sweep"]
    lines.append(
        f"Sweep, {sweep['cases']} holds of {sweep['sim_seconds_per_case']:g} s, warm"
        f" workers: 1 worker {sweep['one_worker_sim_per_wall']:.2f}, 2 workers"
        f" {sweep['two_workers_sim_per_wall']:.2f} simulated s per wall s"
        f" (speed-up {sweep['speedup']:.2f}; cluster start-up"
        f" {sweep['cluster_startup_seconds']:.1f} s apart; load average"
        f" {sweep['load_average_1min']:.2f})."
    )
    squeeze = results["squeeze"]
    lines.append(
        f"Squeeze case (box, SOCP, margin 1.5), {squeeze['sim_seconds']:g} s: wall"
        f" {squeeze['wall_seconds']:.2f} s (real-time factor"
        f" {squeeze['real_time_factor']:.2f})."
    )
    return lines


def _compute_lines(results: dict) -> list[str]:
    lines = []
    compute = results["control_compute"]
    lines += [
        "",
        "| control compute per 1 ms step (µs) | mean | P99 | max | step wall |"
        " wall ratio |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("static", "dynamic", "squeeze"):
        row = compute[name]
        lines.append(
            f"| {name} | {row['mean_us']:.0f} | {row['p99_us']:.0f} |"
            f" {row['max_us']:.0f} | {row['step_mean_us']:.0f} |"
            f" {row['wall_ratio']:.2f} |"
        )
    lines.append(
        f"C++ PidController baseline step: {compute['baseline_step_us']:.0f} µs."
        " Per system (µs per step, instrumented run): "
        + "; ".join(
            f"{name}: "
            + ", ".join(f"{k} {v:.0f}" for k, v in compute[name]["systems_us"].items())
            for name in ("static", "dynamic", "squeeze")
        )
        + "."
    )
    return lines


def _budget_and_target_lines(results: dict) -> list[str]:
    lines = []
    budget = results["control_budget"]
    in_loop = budget["controller_in_loop_us"]
    lines.append(
        f"Where the static stack's compute goes (µs per step): one impedance"
        f" controller Calc {budget['controller_warm_us']:.0f} warm (back to"
        " back), in the loop "
        + " / ".join(f"{name} {value:.0f}" for name, value in in_loop.items())
        + " (the plant's step runs between); the stack with the baseline's law"
        f" in its controllers {budget['ports_only_us']:.0f} over the baseline"
        f" (Python systems, ports and logging alone); logging every 10 ms"
        f" {budget['logging_us']:.0f}. With no control law beyond the"
        " baseline's, the static wall ratio would already be"
        f" {budget['wall_ratio_floor']:.2f}."
    )
    cycle = results["lcm_cycle"]
    lines.append(
        f"LCM control cycle in-process on memq:// ({cycle['sim_seconds']:g} s,"
        f" {cycle['cycles']} cycles): mean {cycle['mean_ms']:.2f} ms, P99"
        f" {cycle['p99_ms']:.2f} ms, max {cycle['max_ms']:.2f} ms,"
        f" {100 * cycle['late_fraction']:.1f} % over 1 ms; the simulated robots"
        f" {cycle['robots_step_ms']:.2f} ms per 1 ms step."
    )
    roundoff = results["roundoff_sensitivity"]
    lines.append(
        f"Round-off alone: every torque times 1 + 2^-52 moves"
        f" the {roundoff['sim_seconds']:g} s hold's summary numbers by up to"
        f" {roundoff['max_summary_change']:.1e} ({roundoff['where']})."
    )
    lines += ["", "| target | value | met |", "|---|---|---|"]
    for check in results["targets"]:
        lines.append(
            f"| {check['target']} | {check['value']:.3g} |"
            f" {'yes' if check['met'] else 'no'} |"
        )
    return lines


def format_table(results: dict) -> str:
    """The benchmark report (docs/performance.md's table)."""
    return "\n".join(
        _allocation_and_stack_lines(results)
        + _speed_lines(results)
        + _compute_lines(results)
        + _budget_and_target_lines(results)
    )


def update_docs(table: str) -> None:
    """Rewrites the table of docs/performance.md."""
    path = ROOT / "docs" / "performance.md"
    text = path.read_text()
    block = f"{TABLE_BEGIN}\n{table}\n{TABLE_END}"
    pattern = re.compile(re.escape(TABLE_BEGIN) + ".*?" + re.escape(TABLE_END), re.S)
    if pattern.search(text) is None:
        raise ValueError(
            f"docs/performance.md has no {TABLE_BEGIN} ... {TABLE_END} section"
        )
    path.write_text(pattern.sub(lambda _: block, text))


#: The longest simulation of any row, s; ``run(smoke=True)`` lowers it so
#: that the tests check the report's structure in seconds, not minutes.
SIMULATED_SECONDS_CAP = [math.inf]


def simulated_seconds(seconds: float) -> float:
    """``seconds`` of simulated time, within the smoke mode's cap."""
    return min(seconds, SIMULATED_SECONDS_CAP[0])


def run(quick: bool, *, profile: bool = False, smoke: bool = False) -> dict:
    """Every benchmark row. ``smoke``: quick, with 0.2 s simulations (the
    numbers mean little; the tests check the report's shape and agreement)."""
    SIMULATED_SECONDS_CAP[0] = 0.2 if smoke else math.inf
    try:
        return _run(quick or smoke, profile=profile, mode="smoke" if smoke else None)
    finally:
        SIMULATED_SECONDS_CAP[0] = math.inf


def _run(quick: bool, *, profile: bool, mode: str | None) -> dict:
    results = {"machine": machine(), "mode": mode or ("quick" if quick else "full")}
    results["static_allocation"] = static_allocation(quick)
    results["growth_exponents"] = growth_exponents(results["static_allocation"])
    results["batched"] = batched(quick)
    results["system_step"] = system_step(quick)
    results["full_stack"] = full_stack(quick, profile=profile)
    results["hold_force"] = hold_force(quick)
    results["sweep"] = sweep_throughput(quick)
    results["squeeze"] = squeeze_case(quick)
    results["case_build"] = case_build(quick)
    results["grasp_ik"] = grasp_ik(quick)
    results["study"] = study_throughput(quick)
    results["lcm_cycle"] = lcm_cycle(quick)
    results["roundoff_sensitivity"] = roundoff_sensitivity(quick)
    results["control_compute"] = control_compute(quick)
    results["control_budget"] = control_budget(quick)
    # Paired with the baseline step by step (control_compute), less noisy
    # than the two whole runs of ``wall_ratio``.
    compute = results["control_compute"]
    results["full_stack"]["wall_ratio_paired"] = compute["static"]["wall_ratio"]
    results["full_stack"]["wall_ratio_dynamic"] = compute["dynamic"]["wall_ratio"]
    # The static ratio with the baseline's own law in the controllers: what
    # the stack's Python systems and ports cost before any control law.
    budget = results["control_budget"]
    budget["wall_ratio_floor"] = 1.0 + (
        budget["ports_only_us"] / compute["baseline_step_us"]
    )
    results["targets"] = check_targets(results)
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument(
        "--update-docs",
        action="store_true",
        help="rewrite the table of docs/performance.md",
    )
    parser.add_argument(
        "--profile", action="store_true", help="cProfile the full-stack run"
    )
    arguments = parser.parse_args(argv)
    results = run(arguments.quick, profile=arguments.profile)
    table = format_table(results)
    print(table)
    if arguments.json:
        arguments.json.write_text(json.dumps(results, indent=2) + "\n")
    if arguments.update_docs:
        update_docs(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
