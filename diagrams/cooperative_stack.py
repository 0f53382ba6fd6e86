"""The full control stack of N arms holding one object, wired to the plant.

desired object motion (ObjectTrajectorySource)
  -> ObjectInverseDynamics -> allocator (StaticAllocator [-> DynamicAllocator
     with PayloadLimits or scripted limits]) -> one CartesianImpedanceController
     per arm -> the cooperative plant -> wrist GraspWrenchSensors.

Notation: W world, O object frame at its center of mass, T_i tool frames;
wrenches (force; torque) in N and N·m at the grasp points, expressed in O;
stacks (f_1, t_1, ..., f_N, t_N).
"""

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.math import RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput, Multiplexer

from coopdrake.diagrams.allocator import build_allocator_diagram
from coopdrake.diagrams.cooperative_plant import (
    TOOL_FRAME,
    CooperativePlant,
    build_cooperative_plant,
    object_grasp_points,
)
from coopdrake.diagrams.errors import (
    BelievedModel,
    add_sensor_model,
    believed_model,
    has_sensor_noise,
)
from coopdrake.diagrams.scenario import Scenario, validate_scenario
from coopdrake.diagrams.visualization import add_recording_visualizer
from coopdrake.systems.dynamic_allocator import (
    max_stable_euler_step,
    null_space_projector,
)
from coopdrake.systems.impedance_controller import CartesianImpedanceController
from coopdrake.systems.internal_wrench_monitor import InternalWrenchMonitor
from coopdrake.systems.object_inverse_dynamics import ObjectInverseDynamics
from coopdrake.systems.object_trajectory_source import ObjectTrajectorySource
from coopdrake.systems.payload_limits import (
    PayloadLimits,
    scripted_wrench_limits,
    wrench_limit_profile,
)
from coopdrake.systems.static_allocation import zero_offset_weights
from coopdrake.systems.validation import as_compensation_weights, as_load_shares
from coopdrake.systems.wrench_convention import WRENCH_AXES


@dataclass
class CooperativeStack:
    """The built stack: the diagram, its plant, and its loggers by name."""

    diagram: object
    cooperative: CooperativePlant
    believed: BelievedModel
    allocator: object
    visualizer: object | None
    scenario: Scenario
    logs: dict = field(default_factory=dict)

    @property
    def dynamic(self) -> bool:
        return "allocator.lyapunov_value" in self.logs

    def create_context(self):
        """A default context with the scenario's object mass and noise seed."""
        return create_stack_context(self.diagram, self.scenario, self.cooperative)


def resolve_scenario(
    scenario: Scenario, *, beta_name: str = "beta", lam_name: str = "lam"
) -> Scenario:
    """The scenario validated against its object model, with beta filled in.

    An empty beta becomes the zero-offset weights of Proposition 1 for the
    object's grasp points (``zero_offset_weights``; welded grasps only:
    point contacts share no load by beta); beta and lam are checked as load
    shares and compensation weights, named beta_name and lam_name in the
    messages.

    Raises:
        ValueError: naming the problem (a model that does not resolve, a
            missing or too close grasp frame, bad weights, no zero-offset
            weights for these grasps).
    """
    count = len(scenario.arms)
    if scenario.beta:
        as_load_shares(scenario.beta, count, beta_name)
    if scenario.lam:
        as_compensation_weights(scenario.lam, count, lam_name)
    validate_scenario(scenario)
    p_OGs_O = object_grasp_points(scenario)
    if scenario.contact is not None:  # point contacts share no wrench by beta
        return scenario
    beta = scenario.beta or zero_offset_weights(p_OGs_O).tolist()
    return dataclasses.replace(scenario, beta=list(beta))


def scripted_limit_profile_args(scenario: Scenario):
    """(initial_limits (6N,), [(start, duration, index, value)]) of a scenario."""
    config = scenario.dynamic_allocation
    count = len(scenario.arms)
    limits = np.asarray(config.initial_limits, dtype=float)
    if limits.shape != (6 * count,):
        raise ValueError(
            f"dynamic_allocation.initial_limits must have {6 * count} entries"
            f" (6 per arm), got {limits.size}"
        )
    changes = []
    for change in config.limit_changes:
        if not 1 <= change.arm <= count or change.axis not in WRENCH_AXES:
            raise ValueError(
                f"limit change: arm must be 1..{count} and axis one of"
                f" {', '.join(WRENCH_AXES)}, got arm {change.arm}, axis {change.axis}"
            )
        index = 6 * (change.arm - 1) + WRENCH_AXES.index(change.axis)
        changes.append((change.start, change.duration, index, change.value))
    return limits, changes


def _check_euler_step(scenario: Scenario, p_OGs_O) -> None:
    """Explicit Euler must be stable for the smallest scripted limits."""
    config = scenario.dynamic_allocation
    if scenario.integrator != "explicit_euler" or config.limits != "scripted":
        return
    limits, changes = scripted_limit_profile_args(scenario)
    profile = wrench_limit_profile(limits, changes)
    smallest = profile.vector_values(profile.get_segment_times()).min(axis=1)
    G_perp = null_space_projector(p_OGs_O, scenario.beta, scenario.compensation_weights)
    bound = max_stable_euler_step(config.K, smallest, config.epsilon, G_perp)
    if scenario.integrator_step > bound:
        raise ValueError(
            f"integrator: explicit_euler at {scenario.integrator_step:g} s is"
            f" unstable for these limits (stable below {bound:.3g} s); lower K,"
            " raise the limits, or use integrator: implicit_euler"
        )


def add_object_motion(builder, scenario: Scenario, X_WO, X_OGs, mass, I_OO_O):
    """The ``trajectory`` source (the scenario's carry, or a hold) and the
    ``object_inverse_dynamics`` it feeds, for an object of ``mass`` (kg) and
    inertia ``I_OO_O`` (kg m^2) with grasp (or fingertip) targets X_OGs."""
    carry = scenario.carry
    trajectory = builder.AddNamedSystem(
        "trajectory",
        ObjectTrajectorySource(
            X_WO,
            X_OGs,
            carry.displacement if carry else np.zeros(3),
            start=carry.start if carry else 0.0,
            duration=carry.duration if carry else 1.0,
        ),
    )
    inverse_dynamics = builder.AddNamedSystem(
        "object_inverse_dynamics", ObjectInverseDynamics(mass, I_OO_O)
    )
    for source, sink in (
        (
            trajectory.get_output_port_object_pose(),
            inverse_dynamics.get_input_port_desired_pose(),
        ),
        (
            trajectory.get_output_port_object_spatial_velocity(),
            inverse_dynamics.get_input_port_desired_spatial_velocity(),
        ),
        (
            trajectory.get_output_port_object_spatial_acceleration(),
            inverse_dynamics.get_input_port_desired_spatial_acceleration(),
        ),
    ):
        builder.Connect(source, sink)
    return trajectory, inverse_dynamics


def add_arm_controller(
    builder,
    cooperative,
    index: int,
    controller_plant,
    R_OT,
    stiffness,
    damping,
    scenario: Scenario,
    trajectory,
    desired_wrench_port,
    outputs: dict,
):
    """Arm ``index``'s ``<arm>.impedance`` controller, wired from its state,
    its target on the trajectory and ``desired_wrench_port`` to its actuation;
    adds ``<arm>.state``, ``<arm>.desired_wrench``, ``<arm>.joint_torques`` and
    ``<arm>.torque_saturated`` to ``outputs``."""
    arm = cooperative.arms[index]
    impedance = scenario.impedance
    controller = builder.AddNamedSystem(
        f"{arm.name}.impedance",
        CartesianImpedanceController(
            controller_plant,
            controller_plant.GetFrameByName(TOOL_FRAME),
            stiffness=stiffness,
            damping=damping,
            nullspace_stiffness=impedance.nullspace_stiffness,
            nullspace_damping=impedance.nullspace_damping,
            q_nominal=arm.q0,
            R_OT=R_OT,
        ),
    )
    state = cooperative.get_output_port_arm_state(index)
    for source, sink in (
        (state, controller.get_input_port_arm_state()),
        (
            trajectory.get_output_port_grasp_pose(index),
            controller.get_input_port_desired_tool_pose(),
        ),
        (
            trajectory.get_output_port_grasp_spatial_velocity(index),
            controller.get_input_port_desired_tool_spatial_velocity(),
        ),
        (desired_wrench_port, controller.get_input_port_desired_wrench()),
        (
            controller.get_output_port_joint_torques(),
            cooperative.get_input_port_arm_actuation(index),
        ),
    ):
        builder.Connect(source, sink)
    outputs[f"{arm.name}.state"] = state
    outputs[f"{arm.name}.desired_wrench"] = desired_wrench_port
    outputs[f"{arm.name}.joint_torques"] = controller.get_output_port_joint_torques()
    outputs[f"{arm.name}.torque_saturated"] = (
        controller.get_output_port_torque_saturated()
    )
    return controller


def finish_stack(builder, outputs: dict, scenario, cooperative, meshcat, name: str):
    """Exports and logs ``outputs`` (name -> port; loggers ``log.<name>``
    every ``scenario.log_period``), adds the recording visualizer when
    ``meshcat`` is given, builds the diagram named ``name``.

    Returns:
        (diagram, logs by name, visualizer or None).
    """
    logs = {}
    for signal, port in outputs.items():
        builder.ExportOutput(port, signal)
        logs[signal] = LogVectorOutput(port, builder, scenario.log_period)
        logs[signal].set_name(f"log.{signal}")
    visualizer = None
    if meshcat is not None:
        visualizer = add_recording_visualizer(builder, cooperative.scene_graph, meshcat)
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram, logs, visualizer


def create_stack_context(diagram, scenario: Scenario, cooperative):
    """A default context of a stack's diagram with the scenario's object mass
    and, when the sensors are noisy, seeded with ``errors.seed``."""
    context = diagram.CreateDefaultContext()
    if has_sensor_noise(scenario):
        diagram.SetRandomContext(context, RandomGenerator(scenario.errors.seed))
    if scenario.object_mass is not None:
        plant = cooperative.plant
        cooperative.set_object_inertia(plant.GetMyMutableContextFromRoot(context))
    return context


def build_cooperative_stack(scenario: Scenario, *, meshcat=None) -> CooperativeStack:
    """Builds the whole stack for ``resolve_scenario(scenario)``.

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
    ``allocator.saturation`` and ``wrench_limits``.

    Loggers (``CooperativeStack.logs``, named ``log.<signal>``) record the
    same signals every ``scenario.log_period`` seconds. Simulate from
    ``CooperativeStack.create_context()`` (it applies ``object_mass``).
    """
    scenario = resolve_scenario(scenario)
    builder = DiagramBuilder()
    cooperative = build_cooperative_plant(builder, scenario)
    believed = believed_model(scenario, cooperative)
    plant = cooperative.plant
    count = len(cooperative.arms)
    dynamic = scenario.dynamic_allocation is not None
    if dynamic:
        _check_euler_step(scenario, believed.p_OGs_O)

    trajectory, inverse_dynamics = add_object_motion(
        builder,
        scenario,
        cooperative.X_WO,
        believed.X_OGs,
        believed.object_mass,
        believed.I_OO_O,
    )

    config = scenario.dynamic_allocation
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
    builder.Connect(
        inverse_dynamics.get_output_port_desired_object_wrench(),
        allocator.GetInputPort("desired_object_wrench"),
    )
    split = builder.AddNamedSystem("arm_wrench_split", Demultiplexer(6 * count, 6))
    builder.Connect(allocator.GetOutputPort("arm_wrenches"), split.get_input_port(0))

    wrench = inverse_dynamics.get_output_port_desired_object_wrench()
    outputs = {
        "desired_object_wrench": wrench,
        "arm_wrenches": allocator.GetOutputPort("arm_wrenches"),
        "static_arm_wrenches": allocator.GetOutputPort("static_arm_wrenches"),
        "object.state": plant.get_state_output_port(
            cooperative.object_body.model_instance()
        ),
        "object.desired_pose": trajectory.get_output_port_object_pose_vector(),
    }
    if dynamic:
        limits = _add_wrench_limits(builder, scenario, cooperative, believed)
        builder.Connect(limits, allocator.GetInputPort("wrench_limits"))
        outputs["wrench_limits"] = limits
        for name in ("state", "lyapunov_value", "saturation"):
            source = "allocator_state" if name == "state" else name
            outputs[f"allocator.{name}"] = allocator.GetOutputPort(source)

    # The measured wrenches, stacked, feed the internal-wrench monitor.
    measured_wrenches = builder.AddNamedSystem(
        "measured_wrenches", Multiplexer([6] * count)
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

    impedance = scenario.impedance
    for index, arm in enumerate(cooperative.arms):
        add_arm_controller(
            builder,
            cooperative,
            index,
            believed.controller_plants[index],
            RotationMatrix(believed.X_OGs[index].rotation()),
            impedance.stiffness,
            impedance.damping,
            scenario,
            trajectory,
            split.get_output_port(index),
            outputs,
        )
        true_wrench = cooperative.get_output_port_measured_wrench(index)
        measured = add_sensor_model(builder, scenario, cooperative, index, true_wrench)
        builder.Connect(measured, measured_wrenches.get_input_port(index))
        outputs[f"{arm.name}.measured_wrench"] = measured
        if measured is not true_wrench:
            outputs[f"{arm.name}.true_wrench"] = true_wrench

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


def _add_wrench_limits(builder, scenario: Scenario, cooperative, believed):
    """The 6N wrench limits: scripted, or each arm's PayloadLimits (from the
    believed controller plant and grasp orientation)."""
    if scenario.dynamic_allocation.limits == "scripted":
        initial, changes = scripted_limit_profile_args(scenario)
        source = builder.AddNamedSystem(
            "wrench_limits", scripted_wrench_limits(initial, changes)
        )
        return source.get_output_port()
    if scenario.dynamic_allocation.limits != "configuration":
        raise ValueError(
            "dynamic_allocation.limits must be 'configuration' or 'scripted', got"
            f" {scenario.dynamic_allocation.limits!r}"
        )
    count = len(cooperative.arms)
    mux = builder.AddNamedSystem("wrench_limits", Multiplexer([6] * count))
    for index, arm in enumerate(cooperative.arms):
        limits = builder.AddNamedSystem(
            f"{arm.name}.payload_limits",
            PayloadLimits(
                believed.controller_plants[index],
                believed.controller_plants[index].GetFrameByName(TOOL_FRAME),
                RotationMatrix(believed.X_OGs[index].rotation()),
            ),
        )
        builder.Connect(
            cooperative.get_output_port_arm_state(index),
            limits.get_input_port_arm_state(),
        )
        builder.Connect(
            limits.get_output_port_wrench_limits(), mux.get_input_port(index)
        )
    return mux.get_output_port(0)
