"""One seam for every allocation strategy: the scenario's ``allocation``
block to a system with the documented ports, wired the same way.

The port contract (every strategy): input ``object_wrench`` (6: h_o at O,
in O, N and N·m); optional inputs ``wrench_limits`` (6N, N and N·m) and
``arm_states`` (each arm's (q, v), stacked); output ``grasp_wrenches`` (6N:
(f_i; t_i) each arm applies at its grasp, in O). The paper's two strategies
(WeightedInverse, DynamicNullSpace) are the allocator diagram of
``diagrams/allocator.py``; the others are one LeafSystem each, built here.

Notation: O object frame; wrenches (force; torque).
"""

import importlib

from pydrake.math import RotationMatrix
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import Multiplexer

from coopdrake.diagrams.scenario import Custom, LimitQP, MinimumEffort, MoorePenrose
from coopdrake.systems.limit_qp_allocator import LimitQPAllocator, check_max_rate
from coopdrake.systems.minimum_effort_allocator import MinimumEffortAllocator
from coopdrake.systems.moore_penrose_allocator import MoorePenroseAllocator


def custom_allocator(config: Custom, p_OGs_O) -> LeafSystem:
    """The user's system from ``config.factory``, its ports checked.

    Raises:
        ValueError: one line, when the factory does not import, fails, or
            returns something other than a LeafSystem with the contract's
            ports of the right sizes.
    """
    module_name, _, function_name = config.factory.partition(":")
    where = f"allocation.factory {config.factory}"
    try:
        factory = getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"{where} does not import: {error}") from error
    try:
        system = factory(p_OGs_O, **config.parameters)
    except Exception as error:  # noqa: BLE001 - the user's code, named
        raise ValueError(f"{where} failed: {type(error).__name__}: {error}") from error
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


def strategy_system(allocation, cooperative, believed, period: float) -> LeafSystem:
    """The LeafSystem of a strategy other than the paper's two (``period``:
    the step of the discrete ones, s)."""
    if isinstance(allocation, LimitQP):
        return LimitQPAllocator(
            believed.p_OGs_O,
            allocation.beta,
            allocation.lam or None,
            check_max_rate(allocation.max_rate, len(cooperative.arms)),
            period,
        )
    if isinstance(allocation, MoorePenrose):
        return MoorePenroseAllocator(believed.p_OGs_O, allocation.length_m)
    if isinstance(allocation, MinimumEffort):
        return MinimumEffortAllocator(
            believed.p_OGs_O,
            [(arm.plant, arm.tool_frame) for arm in believed.controller_arms],
            [RotationMatrix(X_OG.rotation()).matrix() for X_OG in believed.X_OGs],
        )
    return custom_allocator(allocation, believed.p_OGs_O)


def add_strategy(
    builder, scenario, cooperative, believed, object_wrench_port, limits_port=None
):
    """Adds the ``allocator`` of ``scenario.allocation``, fed by
    ``object_wrench_port`` (the arms' states when it takes them, and the
    wrench limits from ``limits_port()`` when it takes limits); returns it,
    its ``grasp_wrenches`` port and the ports to log beside."""
    system = builder.AddNamedSystem(
        "allocator",
        strategy_system(scenario.allocation, cooperative, believed, scenario.time_step),
    )
    logged = {}
    if system.HasInputPort("wrench_limits"):
        logged["wrench_limits"] = limits_port()
        builder.Connect(logged["wrench_limits"], system.GetInputPort("wrench_limits"))
    for output, name in (
        ("reference_wrenches", "static_arm_wrenches"),
        ("infeasible", "allocator.infeasible"),
    ):
        if system.HasOutputPort(output):
            logged[name] = system.GetOutputPort(output)
    builder.Connect(object_wrench_port, system.GetInputPort("object_wrench"))
    if system.HasInputPort("arm_states"):
        sizes = [2 * arm.num_joints for arm in cooperative.arms]
        states = builder.AddNamedSystem("arm_states", Multiplexer(sizes))
        for index in range(len(cooperative.arms)):
            builder.Connect(
                cooperative.get_output_port_arm_state(index),
                states.get_input_port(index),
            )
        builder.Connect(states.get_output_port(0), system.GetInputPort("arm_states"))
    return system, system.GetOutputPort("grasp_wrenches"), logged
