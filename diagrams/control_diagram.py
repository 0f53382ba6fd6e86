"""The welded-grasp control stack as its own Diagram: the I/O boundary
between the controllers and whatever runs the arms.

desired object motion (ObjectTrajectorySource)
  -> ObjectInverseDynamics -> allocator (the scenario's strategy, or
     StaticAllocator [-> DynamicAllocator with PayloadLimits or scripted
     limits]) -> one CartesianImpedanceController per arm.

Per arm ``<arm>`` the diagram takes ``<arm>.arm_state`` (q; v, rad and
rad/s) and ``<arm>.wrist_wrench`` (the wrist F/T reading: (f; t) the tool
applies to the object at T, N and N·m, expressed in T) and gives
``<arm>.joint_torques`` (N·m, clipped to the effort limits). The simulated
stack (``cooperative_stack.py``) wires these to the plant; the LCM control
process wires them to the arm drivers' messages. Everything inside uses the
controllers' belief only (``errors.BelievedModel``): the grasp frames, the
arm models, the object's mass and inertia.

Notation: W world, O object frame at its center of mass, T_i tool frames;
wrenches (force; torque), stacks (f_1, t_1, ..., f_N, t_N).
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Demultiplexer,
    MatrixGain,
    Multiplexer,
    PassThrough,
)

from coopdrake.diagrams.allocation import add_strategy
from coopdrake.diagrams.allocator import build_allocator_diagram
from coopdrake.diagrams.cooperative_plant import ArmHandles
from coopdrake.diagrams.errors import BelievedModel
from coopdrake.diagrams.scenario import Scenario, ScriptedLimits
from coopdrake.diagrams.stack import (
    ArmControl,
    ObjectModel,
    add_arm_controller,
    add_object_motion,
)
from coopdrake.systems.dynamic_allocator import (
    max_stable_euler_step,
    null_space_projector,
)
from coopdrake.systems.internal_wrench_monitor import InternalWrenchMonitor
from coopdrake.systems.object_state_estimator import ObjectStateEstimator
from coopdrake.systems.payload_limits import (
    PayloadLimits,
    scripted_wrench_limits,
    wrench_limit_profile,
)
from coopdrake.systems.wrench_convention import WRENCH_AXES, wrench_rotation


@dataclass
class ControlDiagram:
    """The built control diagram.

    ``diagram``: its inputs ``<arm>.arm_state`` and ``<arm>.wrist_wrench``,
    its outputs ``<arm>.joint_torques`` and every signal in ``signals``;
    ``allocator``: the allocator subsystem; ``signals``: the output names
    worth logging (``desired_object_wrench``, ``arm_wrenches``,
    ``object.desired_pose``, ``internal.*``, per arm ``<arm>.state``,
    ``<arm>.desired_wrench``, ``<arm>.measured_wrench`` (in O),
    ``<arm>.joint_torques``, ``<arm>.torque_saturated``, and with dynamic
    allocation ``allocator.*`` and ``wrench_limits``).
    ``object.estimated_state`` (the object's state from the first arm's
    kinematics, ``ObjectStateEstimator``) is exported too, not in
    ``signals``: a process without the plant logs it as ``object.state``.
    """

    diagram: object
    allocator: object
    arm_names: list[str]
    signals: list[str] = field(default_factory=list)

    def get_input_port_arm_state(self, index: int):
        return self.diagram.GetInputPort(f"{self.arm_names[index]}.arm_state")

    def get_input_port_wrist_wrench(self, index: int):
        return self.diagram.GetInputPort(f"{self.arm_names[index]}.wrist_wrench")

    def get_output_port_joint_torques(self, index: int):
        return self.diagram.GetOutputPort(f"{self.arm_names[index]}.joint_torques")


@dataclass(frozen=True)
class _ArmStates:
    """The arms as the control builders see them: their handles and, for
    each, the port carrying its state inside the control diagram."""

    arms: list[ArmHandles]
    state_ports: list

    def get_output_port_arm_state(self, index: int):
        return self.state_ports[index]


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


def check_euler_step(scenario: Scenario, p_OGs_O) -> None:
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


def build_control_diagram(
    scenario: Scenario,
    arms: list[ArmHandles],
    believed: BelievedModel,
    object_model: ObjectModel,
) -> ControlDiagram:
    """The control diagram (``ControlDiagram``) of a resolved scenario.

    Args:
        arms: the arms' handles (names, joint counts, nominal postures q0).
        believed: the set-up as the controllers believe it.
        object_model: the believed object and its initial pose X_WO, and
            the object model's grasp points (the internal-wrench monitor
            reads the measured wrenches with them: an analysis of the
            model's geometry, not a belief that errors perturb).
    """
    if scenario.dynamic_allocation is not None:
        check_euler_step(scenario, believed.p_OGs_O)
    builder = DiagramBuilder()
    states = []
    for arm in arms:
        state = builder.AddNamedSystem(
            f"{arm.name}.arm_state", PassThrough(2 * arm.num_joints)
        )
        builder.ExportInput(state.get_input_port(), f"{arm.name}.arm_state")
        states.append(state.get_output_port())
    view = _ArmStates(arms, states)
    trajectory, inverse_dynamics = add_object_motion(builder, scenario, object_model)
    allocator, split, outputs = _add_allocation(
        builder, scenario, view, believed, inverse_dynamics
    )
    outputs["object.desired_pose"] = trajectory.get_output_port_object_pose_vector()
    measured_wrenches = _add_internal_wrench_monitor(
        builder, object_model.p_OGs_O, len(arms), outputs
    )
    arms_to = (trajectory, split, measured_wrenches)
    _add_arm_controllers(builder, scenario, view, believed, arms_to, outputs)
    for signal, port in outputs.items():
        builder.ExportOutput(port, signal)
    _add_object_state_estimator(builder, believed, states[0])
    diagram = builder.Build()
    diagram.set_name("control")
    return ControlDiagram(diagram, allocator, [arm.name for arm in arms], list(outputs))


def _add_arm_controllers(builder, scenario, view, believed, arms_to, outputs):
    """Each arm's impedance controller, fed by the ``trajectory`` and the
    ``split`` allocation, and its wrist reading in O, stacked into the
    ``measured_wrenches`` mux (``arms_to``: those three); their ports go
    into ``outputs``."""
    trajectory, split, measured_wrenches = arms_to
    for index, arm in enumerate(view.arms):
        control = ArmControl(
            believed.controller_arms[index],
            RotationMatrix(believed.X_OGs[index].rotation()),
            scenario.impedance.stiffness,
            scenario.impedance.damping,
        )
        outputs |= add_arm_controller(
            builder,
            view,
            index,
            control,
            scenario=scenario,
            trajectory=trajectory,
            desired_wrench_port=split.get_output_port(index),
        )
        outputs[f"{arm.name}.measured_wrench"] = _add_wrist_wrench_in_O(
            builder, arm.name, control.R_OT, measured_wrenches.get_input_port(index)
        )


def _add_object_state_estimator(builder, believed, first_arm_state) -> None:
    """``object.estimated_state``, from the first arm's kinematics."""
    estimator = builder.AddNamedSystem(
        "object_state_estimator",
        ObjectStateEstimator(
            believed.controller_arms[0].plant,
            believed.controller_arms[0].tool_frame,
            believed.X_OGs[0].inverse(),
        ),
    )
    builder.Connect(first_arm_state, estimator.get_input_port_arm_state())
    builder.ExportOutput(
        estimator.get_output_port_object_state(), "object.estimated_state"
    )


def _add_wrist_wrench_in_O(builder, name: str, R_OT: RotationMatrix, sink):
    """The exported ``<name>.wrist_wrench`` input (in T), expressed in O with
    the believed R_OT and fed to ``sink``; returns that port (in O)."""
    in_O = builder.AddNamedSystem(
        f"{name}.wrist_wrench_in_O", MatrixGain(wrench_rotation(R_OT.matrix()))
    )
    builder.ExportInput(in_O.get_input_port(), f"{name}.wrist_wrench")
    builder.Connect(in_O.get_output_port(), sink)
    return in_O.get_output_port()


def _add_allocation(builder, scenario, view, believed, inverse_dynamics):
    """The ``allocator`` subsystem fed by the inverse dynamics (and, with
    dynamic allocation, by the wrench limits) and the ``arm_wrench_split``
    of its output; (allocator, split, ports to log)."""
    count = len(view.arms)
    wrench = inverse_dynamics.get_output_port_desired_object_wrench()
    if scenario.allocation is not None:
        limits = getattr(scenario.allocation, "limits", None)
        allocator, arm_wrenches, logged = add_strategy(
            builder,
            scenario,
            view,
            believed,
            wrench,
            lambda: _add_wrench_limits(builder, limits, view, believed),
        )
        split = builder.AddNamedSystem("arm_wrench_split", Demultiplexer(6 * count, 6))
        builder.Connect(arm_wrenches, split.get_input_port(0))
        outputs = {"desired_object_wrench": wrench, "arm_wrenches": arm_wrenches}
        if "wrench_limits" not in logged and scenario.monitored_limits is not None:
            logged["wrench_limits"] = _add_wrench_limits(
                builder, scenario.monitored_limits, view, believed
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
    split = builder.AddNamedSystem("arm_wrench_split", Demultiplexer(6 * count, 6))
    builder.Connect(allocator.GetOutputPort("arm_wrenches"), split.get_input_port(0))
    outputs = {
        "desired_object_wrench": wrench,
        "arm_wrenches": allocator.GetOutputPort("arm_wrenches"),
        "static_arm_wrenches": allocator.GetOutputPort("static_arm_wrenches"),
    }
    if dynamic:
        limits = _add_wrench_limits(builder, config.limits, view, believed)
        builder.Connect(limits, allocator.GetInputPort("wrench_limits"))
        outputs["wrench_limits"] = limits
        outputs["allocator.state"] = allocator.GetOutputPort("allocator_state")
        for name in ("lyapunov_value", "saturation"):
            outputs[f"allocator.{name}"] = allocator.GetOutputPort(name)
    elif scenario.monitored_limits is not None:
        outputs["wrench_limits"] = _add_wrench_limits(
            builder, scenario.monitored_limits, view, believed
        )
    return allocator, split, outputs


def _add_internal_wrench_monitor(builder, p_OGs_O, count: int, outputs: dict):
    """The ``internal_wrench_monitor`` of the stacked measured wrenches, at
    the grasp points ``p_OGs_O`` (its outputs go into ``outputs``); returns
    the ``measured_wrenches`` mux."""
    measured_wrenches = builder.AddNamedSystem(
        "measured_wrenches", Multiplexer([6] * count)
    )
    monitor = builder.AddNamedSystem(
        "internal_wrench_monitor", InternalWrenchMonitor(p_OGs_O)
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


def _add_wrench_limits(builder, limits, view, believed):
    """The 6N wrench limits of ``limits`` (a LimitsConfig): scripted, or each
    arm's PayloadLimits (from the believed controller plant and grasp
    orientation)."""
    if isinstance(limits, ScriptedLimits):
        initial, changes = scripted_limit_profile_args(limits)
        source = builder.AddNamedSystem(
            "wrench_limits", scripted_wrench_limits(initial, changes)
        )
        return source.get_output_port()
    count = len(view.arms)
    mux = builder.AddNamedSystem("wrench_limits", Multiplexer([6] * count))
    for index, arm in enumerate(view.arms):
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
            view.get_output_port_arm_state(index),
            payload_limits.get_input_port_arm_state(),
        )
        builder.Connect(
            payload_limits.get_output_port_wrench_limits(), mux.get_input_port(index)
        )
    return mux.get_output_port(0)
