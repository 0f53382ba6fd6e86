"""The full control stack of N arms holding one object, wired to the plant.

desired object motion (ObjectTrajectorySource)
  -> ObjectInverseDynamics -> allocator (StaticAllocator [-> DynamicAllocator
     with PayloadLimits or scripted limits]) -> one CartesianImpedanceController
     per arm -> the cooperative plant -> wrist GraspWrenchSensors.

Notation: W world, O object frame at its center of mass, T_i tool frames;
wrenches (force; torque) in N and N·m at the grasp points, expressed in O;
stacks (f_1, t_1, ..., f_N, t_N).
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, Multiplexer

from coopdrake.diagrams.allocation import add_strategy
from coopdrake.diagrams.allocator import build_allocator_diagram
from coopdrake.diagrams.cooperative_plant import (
    CooperativePlant,
    build_cooperative_plant,
)
from coopdrake.diagrams.errors import BelievedModel, add_sensor_model, believed_model
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import Scenario, ScriptedLimits
from coopdrake.diagrams.stack import (
    ArmControl,
    ObjectModel,
    add_arm_controller,
    add_object_motion,
    arm_columns,
    create_stack_context,
    finish_stack,
    object_columns,
    wrench_columns,
)
from coopdrake.systems.dynamic_allocator import (
    max_stable_euler_step,
    null_space_projector,
)
from coopdrake.systems.internal_wrench_monitor import InternalWrenchMonitor, grasp_pairs
from coopdrake.systems.payload_limits import (
    PayloadLimits,
    scripted_wrench_limits,
    wrench_limit_profile,
)
from coopdrake.systems.wrench_convention import WRENCH_AXES


@dataclass
class CooperativeStack:
    """The built welded-grasp stack: its diagram, plant, what the
    controllers believe, the allocator subsystem, and its loggers by name.

    Named subsystems: ``trajectory``, ``object_inverse_dynamics``,
    ``allocator`` (a diagram: ``static_allocator`` [, ``dynamic_allocator``]),
    ``arm_wrench_split``, ``<arm>.impedance``, ``<arm>.payload_limits`` (with
    configuration limits), ``wrench_limits``, the plant and the
    ``<arm>.wrist_sensor`` systems.

    Exported outputs: ``desired_object_wrench``, ``arm_wrenches`` (sent to the
    controllers), ``static_arm_wrenches``, ``object.state``,
    ``object.desired_pose`` (quaternion w, x, y, z; position, m), and per arm
    ``<arm>.state``, ``<arm>.desired_wrench``, ``<arm>.measured_wrench``,
    ``<arm>.joint_torques``, ``<arm>.torque_saturated``; with dynamic
    allocation also ``allocator.state`` (w), ``allocator.lyapunov_value``,
    ``allocator.saturation`` and ``wrench_limits``. ``logs`` (loggers named
    ``log.<signal>``) record the same signals every ``scenario.log_period``
    seconds.
    """

    diagram: object
    cooperative: CooperativePlant
    believed: BelievedModel
    allocator: object
    visualizer: object | None
    scenario: Scenario
    logs: dict = field(default_factory=dict)

    def create_context(self):
        """A default context with the scenario's object mass and noise seed."""
        return create_stack_context(self.diagram, self.scenario, self.cooperative)

    def graphs(self) -> dict:
        return {"diagram": (self.diagram, 1), "allocator": (self.allocator, None)}

    def signal_columns(self) -> dict[str, list[str]]:
        arms = self.cooperative.arms

        def stacked(what: str, unit: str | None = None) -> list[str]:
            columns = [
                f"{arm.name}.{column}"
                for arm in arms
                for column in wrench_columns(what)
            ]
            if unit is None:
                return columns
            return [f"{column.split(' (')[0]} ({unit})" for column in columns]

        columns = {
            **object_columns(),
            "desired_object_wrench": wrench_columns("", "at O, in O"),
            "arm_wrenches": stacked(""),
            "static_arm_wrenches": stacked(""),
            "internal.grasp_line_tensions": [
                f"{arms[i].name}-{arms[j].name} tension (N)"
                for i, j in grasp_pairs(len(arms))
            ],
            "internal.wrench": stacked(" internal"),
            "internal.wrench_pinv": stacked(" internal, Moore-Penrose"),
            "internal.norms": ["|f_int| (N)", "|t_int| (N·m)"],
            "wrench_limits": stacked(" limit"),
            "allocator.state": stacked(" w"),
            "allocator.lyapunov_value": ["phi (N or N·m)"],
            "allocator.saturation": stacked(" |h|/hbar", "1"),
            **arm_columns(self.cooperative, "on O at the grasp, in O"),
        }
        for arm in arms:
            columns[f"{arm.name}.measured_wrench"] = wrench_columns()
            columns[f"{arm.name}.true_wrench"] = wrench_columns(", ideal sensor")
        return {
            key: value
            for key, value in columns.items()
            if key in self.logs or key == "time"
        }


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
    return np.asarray(limits.initial_limits, dtype=float), changes


def _check_euler_step(scenario: Scenario, p_OGs_O) -> None:
    """Explicit Euler must be stable for the smallest scripted limits."""
    config = scenario.dynamic_allocation
    simulator_config = scenario.simulator_config
    if simulator_config.integration_scheme != "explicit_euler" or not isinstance(
        config.limits, ScriptedLimits
    ):
        return
    limits, changes = scripted_limit_profile_args(config.limits)
    profile = wrench_limit_profile(limits, changes)
    smallest = profile.vector_values(profile.get_segment_times()).min(axis=1)
    G_perp = null_space_projector(p_OGs_O, scenario.beta, scenario.compensation_weights)
    bound = max_stable_euler_step(config.K, smallest, config.epsilon, G_perp)
    if simulator_config.max_step_size > bound:
        raise ValueError(
            f"simulator_config: explicit_euler at {simulator_config.max_step_size:g}"
            f" s is unstable for these limits (stable below {bound:.3g} s); lower K,"
            " raise the limits, or use integration_scheme: implicit_euler"
        )


def build_cooperative_stack(scenario: Scenario, *, meshcat=None) -> CooperativeStack:
    """Builds the whole stack (``CooperativeStack`` lists its systems and
    ports) for ``resolve_scenario(scenario)``. Simulate from
    ``CooperativeStack.create_context()`` (it applies ``object_mass``)."""
    scenario = resolve_scenario(scenario)
    builder = DiagramBuilder()
    cooperative = build_cooperative_plant(builder, scenario)
    believed = believed_model(scenario, cooperative)
    if scenario.dynamic_allocation is not None:
        _check_euler_step(scenario, believed.p_OGs_O)
    trajectory, inverse_dynamics = add_object_motion(
        builder,
        scenario,
        ObjectModel(
            cooperative.X_WO,
            believed.X_OGs,
            believed.object_mass,
            believed.I_OO_O,
            cooperative.gravity_W,
        ),
    )
    allocator, split, outputs = _add_allocation(
        builder, scenario, cooperative, believed, inverse_dynamics
    )
    outputs["object.state"] = cooperative.plant.get_state_output_port(
        cooperative.object_body.model_instance()
    )
    outputs["object.desired_pose"] = trajectory.get_output_port_object_pose_vector()
    measured_wrenches = _add_internal_wrench_monitor(builder, cooperative, outputs)
    for index in range(len(cooperative.arms)):
        outputs |= _add_arm(
            builder,
            scenario,
            cooperative,
            believed,
            index,
            trajectory=trajectory,
            desired_wrench_port=split.get_output_port(index),
            measured_wrenches=measured_wrenches,
        )
    diagram, logs, visualizer = finish_stack(
        builder, outputs, scenario, cooperative, meshcat, "cooperative_stack"
    )
    return CooperativeStack(
        diagram=diagram,
        cooperative=cooperative,
        believed=believed,
        allocator=allocator,
        visualizer=visualizer,
        scenario=scenario,
        logs=logs,
    )


def _add_allocation(builder, scenario, cooperative, believed, inverse_dynamics):
    """The ``allocator`` subsystem fed by the inverse dynamics (and, with
    dynamic allocation, by the wrench limits) and the ``arm_wrench_split``
    of its output; (allocator, split, ports to log)."""
    wrench = inverse_dynamics.get_output_port_desired_object_wrench()
    if scenario.allocation is not None:
        limits = getattr(scenario.allocation, "limits", None)
        allocator, arm_wrenches, logged = add_strategy(
            builder,
            scenario,
            cooperative,
            believed,
            wrench,
            lambda: _add_wrench_limits(builder, limits, cooperative, believed),
        )
        split = builder.AddNamedSystem(
            "arm_wrench_split", Demultiplexer(6 * len(cooperative.arms), 6)
        )
        builder.Connect(arm_wrenches, split.get_input_port(0))
        outputs = {"desired_object_wrench": wrench, "arm_wrenches": arm_wrenches}
        if "wrench_limits" not in logged and scenario.monitored_limits is not None:
            logged["wrench_limits"] = _add_wrench_limits(
                builder, scenario.monitored_limits, cooperative, believed
            )
        return allocator, split, outputs | logged
    config = scenario.dynamic_allocation
    dynamic = config is not None
    allocator = builder.AddNamedSystem(
        "allocator",
        build_allocator_diagram(
            believed.p_OGs_O,
            scenario.beta,
            lam=scenario.compensation_weights,
            K=config.K if dynamic else 100.0,
            epsilon=config.epsilon if dynamic else 0.05,
            dynamic=dynamic,
        ),
    )
    builder.Connect(wrench, allocator.GetInputPort("desired_object_wrench"))
    split = builder.AddNamedSystem(
        "arm_wrench_split", Demultiplexer(6 * len(cooperative.arms), 6)
    )
    builder.Connect(allocator.GetOutputPort("arm_wrenches"), split.get_input_port(0))
    outputs = {
        "desired_object_wrench": wrench,
        "arm_wrenches": allocator.GetOutputPort("arm_wrenches"),
        "static_arm_wrenches": allocator.GetOutputPort("static_arm_wrenches"),
    }
    if dynamic:
        limits = _add_wrench_limits(builder, config.limits, cooperative, believed)
        builder.Connect(limits, allocator.GetInputPort("wrench_limits"))
        outputs["wrench_limits"] = limits
        outputs["allocator.state"] = allocator.GetOutputPort("allocator_state")
        for name in ("lyapunov_value", "saturation"):
            outputs[f"allocator.{name}"] = allocator.GetOutputPort(name)
    elif scenario.monitored_limits is not None:
        outputs["wrench_limits"] = _add_wrench_limits(
            builder, scenario.monitored_limits, cooperative, believed
        )
    return allocator, split, outputs


def _add_internal_wrench_monitor(builder, cooperative, outputs: dict):
    """The ``internal_wrench_monitor`` of the stacked measured wrenches (its
    outputs go into ``outputs``); returns the ``measured_wrenches`` mux."""
    measured_wrenches = builder.AddNamedSystem(
        "measured_wrenches", Multiplexer([6] * len(cooperative.arms))
    )
    monitor = builder.AddNamedSystem(
        "internal_wrench_monitor", InternalWrenchMonitor(cooperative.p_OGs_O)
    )
    builder.Connect(
        measured_wrenches.get_output_port(0), monitor.get_input_port_arm_wrenches()
    )
    outputs["internal.grasp_line_tensions"] = (
        monitor.get_output_port_grasp_line_tensions()
    )
    outputs["internal.wrench"] = monitor.get_output_port_internal_wrench()
    outputs["internal.wrench_pinv"] = monitor.get_output_port_internal_wrench_pinv()
    outputs["internal.norms"] = monitor.get_output_port_internal_wrench_norms()
    return measured_wrenches


def _add_arm(
    builder,
    scenario,
    cooperative,
    believed,
    index,
    *,
    trajectory,
    desired_wrench_port,
    measured_wrenches,
) -> dict:
    """Arm ``index``'s controller and its (modelled) wrist sensor reading,
    stacked into ``measured_wrenches``; returns the ports to log."""
    impedance = scenario.impedance
    control = ArmControl(
        believed.controller_arms[index],
        RotationMatrix(believed.X_OGs[index].rotation()),
        impedance.stiffness,
        impedance.damping,
    )
    outputs = add_arm_controller(
        builder,
        cooperative,
        index,
        control,
        scenario=scenario,
        trajectory=trajectory,
        desired_wrench_port=desired_wrench_port,
    )
    name = cooperative.arms[index].name
    true_wrench = cooperative.get_output_port_measured_wrench(index)
    measured = add_sensor_model(builder, scenario, cooperative, index, true_wrench)
    builder.Connect(measured, measured_wrenches.get_input_port(index))
    outputs[f"{name}.measured_wrench"] = measured
    if measured is not true_wrench:
        outputs[f"{name}.true_wrench"] = true_wrench
    return outputs


def _add_wrench_limits(builder, limits, cooperative, believed):
    """The 6N wrench limits of ``limits`` (a LimitsConfig): scripted, or each
    arm's PayloadLimits (from the believed controller plant and grasp
    orientation)."""
    if isinstance(limits, ScriptedLimits):
        initial, changes = scripted_limit_profile_args(limits)
        source = builder.AddNamedSystem(
            "wrench_limits", scripted_wrench_limits(initial, changes)
        )
        return source.get_output_port()
    count = len(cooperative.arms)
    mux = builder.AddNamedSystem("wrench_limits", Multiplexer([6] * count))
    for index, arm in enumerate(cooperative.arms):
        controller = believed.controller_arms[index]
        payload_limits = builder.AddNamedSystem(
            f"{arm.name}.payload_limits",
            PayloadLimits(
                controller.plant,
                controller.tool_frame,
                RotationMatrix(believed.X_OGs[index].rotation()),
            ),
        )
        builder.Connect(
            cooperative.get_output_port_arm_state(index),
            payload_limits.get_input_port_arm_state(),
        )
        builder.Connect(
            payload_limits.get_output_port_wrench_limits(), mux.get_input_port(index)
        )
    return mux.get_output_port(0)
