"""One seam for every allocation strategy: the scenario's ``allocation``
block to a LeafSystem on one port contract, wired the same way.

The port contract of every strategy, the paper's two included:

- input ``object_wrench`` (6): h_o = F_O at O, in O, N and N·m;
- optional inputs, fed when the system has them: ``wrench_limits`` (6N, N
  and N·m: the strategy's ``limits``), ``arm_states`` (each arm's (q; v),
  stacked, sum of 2 n_i) and ``feedforward_torques`` (sum of n_i, N·m: each
  arm controller's torque at zero grasp wrench, stacked);
- output ``grasp_wrenches`` (6N): (f_i; t_i) each arm applies at its grasp
  G_i, in O;
- optional outputs, logged beside it: ``reference_wrenches`` (the weighted
  inverse's h, logged as ``static_arm_wrenches``), and ``infeasible``,
  ``lyapunov_value``, ``saturation`` and ``state`` (logged as
  ``allocator.<name>``).

The strategies: ``!WeightedInverse`` (StaticAllocator, eq. 12),
``!DynamicNullSpace`` (DynamicAllocator, eq. 20), ``!MoorePenrose``,
``!LimitQP``, ``!MinimumEffort`` and ``!Custom`` (the user's factory).

Notation: O object frame; wrenches (force; torque), stacked (f_1, t_1, ...,
f_N, t_N).
"""

import hashlib
import importlib
import importlib.util
import inspect
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pydrake.math import RotationMatrix
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import Multiplexer

from coopdrake.diagrams import signals
from coopdrake.diagrams.scenario import (
    Custom,
    DynamicNullSpace,
    LimitQP,
    MinimumEffort,
    MoorePenrose,
    ScriptedLimits,
    WeightedInverse,
)
from coopdrake.systems.dynamic_allocator import (
    DynamicAllocator,
    max_stable_euler_step,
    null_space_projector,
)
from coopdrake.systems.limit_qp_allocator import LimitQPAllocator, check_max_rate
from coopdrake.systems.minimum_effort_allocator import MinimumEffortAllocator
from coopdrake.systems.moore_penrose_allocator import MoorePenroseAllocator
from coopdrake.systems.payload_limits import wrench_limit_profile
from coopdrake.systems.static_allocation import StaticAllocator
from coopdrake.systems.wrench_convention import WRENCH_AXES

#: A strategy's optional outputs and the log signals they become.
LOGGED_OUTPUTS = {
    "reference_wrenches": signals.STATIC_ARM_WRENCHES,
    "infeasible": signals.ALLOCATOR_INFEASIBLE,
    "lyapunov_value": signals.ALLOCATOR_LYAPUNOV_VALUE,
    "saturation": signals.ALLOCATOR_SATURATION,
    "state": signals.ALLOCATOR_STATE,
}


@dataclass(frozen=True)
class StrategyInputs:
    """What a strategy may read: the ``object_wrench`` port (6, in O), each
    arm's state port ((q; v), in arm order) and ``limits()``, which adds the
    strategy's wrench limits (6N) and returns their port (called only for a
    strategy that takes them)."""

    object_wrench: object
    arm_states: list
    limits: Callable


def custom_allocator(config: Custom, p_OGs_O) -> LeafSystem:
    """The user's system from ``config.factory``, its ports checked.

    Raises:
        ValueError: one line, when the factory does not import, fails, or
            returns something other than a LeafSystem with the contract's
            ports of the right sizes.
    """
    module_name, _, function_name = config.factory.rpartition(":")
    where = f"allocation.factory {config.factory}"
    try:
        module = _factory_module(module_name)
    except (Exception, SystemExit) as error:  # noqa: BLE001 - the user's code
        raise ValueError(f"{where} does not import: {_named(error)}") from error
    factory = getattr(module, function_name, None)
    if not callable(factory):
        raise ValueError(f"{where}: module {module_name} has no {function_name}()")
    _check_parameters(factory, function_name, p_OGs_O, config.parameters)
    try:
        system = factory(p_OGs_O, **config.parameters)
    except (Exception, SystemExit) as error:  # noqa: BLE001 - the user's code
        raise ValueError(f"{where} failed: {_named(error)}") from error
    if not isinstance(system, LeafSystem):
        raise ValueError(f"{where} returned {type(system).__name__}, not a LeafSystem")
    count = len(p_OGs_O)
    for kind, name, size in (
        ("input", "object_wrench", 6),
        ("output", "grasp_wrenches", 6 * count),
    ):
        has = system.HasInputPort if kind == "input" else system.HasOutputPort
        port = system.GetInputPort if kind == "input" else system.GetOutputPort
        if not has(name) or port(name).size() != size:
            raise ValueError(
                f"{where}: the system needs an {kind} port {name!r} of size {size}"
            )
    return system


def _check_parameters(factory, function_name: str, p_OGs_O, parameters) -> None:
    """Raises ValueError when the factory's signature does not take
    ``parameters`` as keyword arguments after the grasp points."""
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        return  # a builtin without a signature: its call will tell
    try:
        signature.bind(p_OGs_O, **parameters)
    except TypeError as error:
        raise ValueError(
            f"allocation.parameters do not fit {function_name}{signature}: {error}"
        ) from error


def _factory_module(name: str):
    """The module ``name`` (importable), or the file ``name`` (``.py``,
    loaded once per process under a name of its own path)."""
    if not name.endswith(".py"):
        return importlib.import_module(name)
    path = Path(name).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"no file {path}")
    module_name = (
        "coopdrake_custom_" + hashlib.sha256(str(path).encode()).hexdigest()[:16]
    )
    if module_name not in sys.modules:
        spec = importlib.util.spec_from_file_location(module_name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[module_name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[module_name]
            raise
    return sys.modules[module_name]


def _named(error: BaseException) -> str:
    """A failure of the user's code in one line: its type and message."""
    if isinstance(error, SystemExit):
        return f"it called sys.exit({error.code!r})"
    return f"{type(error).__name__}: {' '.join(str(error).split())}"


def strategy_system(allocation, believed, period: float) -> LeafSystem:
    """The LeafSystem of a resolved ``allocation`` block (beta filled in),
    for the set-up as the controllers believe it (``period``: the step of
    the discrete strategies, s)."""
    p_OGs_O = believed.p_OGs_O
    if isinstance(allocation, WeightedInverse):
        return StaticAllocator(p_OGs_O, allocation.beta, allocation.lam or None)
    if isinstance(allocation, DynamicNullSpace):
        return DynamicAllocator(
            p_OGs_O,
            allocation.beta,
            allocation.K,
            allocation.epsilon,
            allocation.lam or None,
        )
    if isinstance(allocation, LimitQP):
        return LimitQPAllocator(
            p_OGs_O,
            allocation.beta,
            allocation.lam or None,
            check_max_rate(allocation.max_rate, len(p_OGs_O)),
            period,
        )
    if isinstance(allocation, MoorePenrose):
        return MoorePenroseAllocator(p_OGs_O, allocation.length_m)
    if isinstance(allocation, MinimumEffort):
        return MinimumEffortAllocator(
            p_OGs_O,
            [(arm.plant, arm.tool_frame) for arm in believed.controller_arms],
            [RotationMatrix(X_OG.rotation()).matrix() for X_OG in believed.X_OGs],
        )
    return custom_allocator(allocation, p_OGs_O)


def scripted_limit_profile_args(limits: ScriptedLimits):
    """(initial_limits (6N,), [(start, duration, index, value)]) of scripted
    limits (validated with the scenario)."""
    changes = [
        (
            change.start,
            change.duration,
            6 * (change.arm - 1) + WRENCH_AXES.index(change.axis),
            change.value,
        )
        for change in limits.limit_changes
    ]
    return list(limits.initial_limits), changes


def check_euler_step(scenario, p_OGs_O) -> None:
    """Explicit Euler must be stable for a DynamicNullSpace's smallest
    scripted limits.

    Raises:
        ValueError: naming the stable step, and what to change.
    """
    allocation = scenario.allocation
    config = scenario.simulator_config
    if not (
        isinstance(allocation, DynamicNullSpace)
        and isinstance(allocation.limits, ScriptedLimits)
        and config.integration_scheme == "explicit_euler"
    ):
        return
    profile = wrench_limit_profile(*scripted_limit_profile_args(allocation.limits))
    smallest = profile.vector_values(profile.get_segment_times()).min(axis=1)
    G_perp = null_space_projector(p_OGs_O, allocation.beta, allocation.lam or None)
    bound = max_stable_euler_step(allocation.K, smallest, allocation.epsilon, G_perp)
    if config.max_step_size > bound:
        raise ValueError(
            f"simulator_config: explicit_euler at {config.max_step_size:g}"
            f" s is unstable for these limits (stable below {bound:.3g} s); lower K,"
            " raise the limits, or use integration_scheme: implicit_euler"
        )


def add_strategy(builder, scenario, believed, inputs) -> tuple:
    """Adds the ``allocator`` of ``scenario.allocation``, wired to
    ``inputs`` (a ``StrategyInputs``: ``object_wrench`` port, the arms'
    state ports, and ``limits()`` adding the strategy's wrench limits);
    returns (the system, the ports to log by signal name). Its
    ``feedforward_torques``, when it has one, is wired by
    ``connect_feedforward`` once the controllers exist."""
    check_euler_step(scenario, believed.p_OGs_O)
    system = builder.AddNamedSystem(
        "allocator",
        strategy_system(scenario.allocation, believed, scenario.time_step),
    )
    logged = {}
    builder.Connect(inputs.object_wrench, system.GetInputPort("object_wrench"))
    if system.HasInputPort("wrench_limits"):
        logged[signals.WRENCH_LIMITS] = inputs.limits()
        builder.Connect(
            logged[signals.WRENCH_LIMITS], system.GetInputPort("wrench_limits")
        )
    if system.HasInputPort("arm_states"):
        _connect_stacked(builder, "arm_states", inputs.arm_states, system)
    for output, name in LOGGED_OUTPUTS.items():
        if system.HasOutputPort(output):
            logged[name] = system.GetOutputPort(output)
    return system, logged


def connect_feedforward(builder, system, feedforward_ports) -> None:
    """Feeds ``system``'s ``feedforward_torques`` input, when it has one,
    with the controllers' ``feedforward_ports``, stacked in arm order."""
    if system.HasInputPort("feedforward_torques"):
        _connect_stacked(builder, "feedforward_torques", feedforward_ports, system)


def _connect_stacked(builder, name: str, ports, system) -> None:
    """``ports`` stacked by a Multiplexer named ``name`` into ``system``'s
    input of that name."""
    mux = builder.AddNamedSystem(name, Multiplexer([port.size() for port in ports]))
    for index, port in enumerate(ports):
        builder.Connect(port, mux.get_input_port(index))
    builder.Connect(mux.get_output_port(0), system.GetInputPort(name))
