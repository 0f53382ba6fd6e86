"""The welded-grasp control side as its own Diagram: the I/O boundary
between the controllers and whatever runs the arms.

desired object motion (ObjectTrajectorySource)
  -> ObjectInverseDynamics -> the ``allocator`` (the scenario's strategy,
     behind the seam of ``diagrams/allocation.py``, fed the wrench limits it
     takes) -> one CartesianImpedanceController per arm.

Per arm ``<arm>`` the diagram takes ``<arm>.arm_state`` (q; v, rad and
rad/s) and ``<arm>.wrist_wrench`` (the wrist F/T reading: (f; t) the tool
applies to the object at T, N and N·m, expressed in T) and gives
``<arm>.joint_torques`` (N·m, clipped to the effort limits). The simulated
stack (``cooperative_stack.py``) wires these to the plant; the LCM control
process wires them to the arm drivers' messages. Both build it with
``build_control_side``, from the arms' own models (``ControllerArm``) and
the object's: no simulation plant. Everything inside uses the controllers'
belief only (``errors.BelievedModel``): the grasp frames, the arm models,
the object's mass and inertia.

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

from coopdrake.diagrams import signals
from coopdrake.diagrams.allocation import (
    StrategyInputs,
    add_strategy,
    connect_feedforward,
    scripted_limit_profile_args,
)
from coopdrake.diagrams.cooperative_plant import ObjectModel
from coopdrake.diagrams.errors import (
    BelievedModel,
    believed_joint_damping,
    believed_model,
)
from coopdrake.diagrams.scenario import Scenario, ScriptedLimits
from coopdrake.diagrams.signals import per_arm
from coopdrake.diagrams.stack import ArmControl, add_arm_controller, add_object_motion
from coopdrake.systems.internal_wrench_monitor import InternalWrenchMonitor
from coopdrake.systems.object_state_estimator import ObjectStateEstimator
from coopdrake.systems.payload_limits import PayloadLimits, scripted_wrench_limits
from coopdrake.systems.wrench_convention import wrench_rotation


@dataclass
class ControlDiagram:
    """The built control diagram.

    ``diagram``: its inputs ``<arm>.arm_state`` and ``<arm>.wrist_wrench``,
    its outputs ``<arm>.joint_torques`` and every signal in ``signals``;
    ``allocator``: the strategy's system; ``believed``: the set-up as the
    controllers believe it; ``arms``: each arm as its controller sees it
    (``stack.ArmControl``: name, model, gains, posture); ``controllers``:
    each arm's impedance controller; ``signals``: the output names worth
    logging
    (``desired_object_wrench``, ``arm_wrenches``, ``object.desired_pose``,
    ``internal.*``, per arm ``<arm>.state``, ``<arm>.desired_wrench``,
    ``<arm>.measured_wrench`` (in O), ``<arm>.joint_torques``,
    ``<arm>.torque_saturated``, and the strategy's own:
    ``static_arm_wrenches``, ``allocator.*``, ``wrench_limits``).
    ``object.estimated_state`` (the object's state from the first arm's
    kinematics, ``ObjectStateEstimator``) is exported too, not in
    ``signals``: a process without the plant logs it as ``object.state``.
    """

    diagram: object
    allocator: object
    believed: BelievedModel
    arms: list[ArmControl]
    controllers: list = field(default_factory=list)
    signals: list[str] = field(default_factory=list)

    @property
    def arm_names(self) -> list[str]:
        return [arm.name for arm in self.arms]

    def get_input_port_arm_state(self, index: int):
        return self.diagram.GetInputPort(
            per_arm(self.arm_names[index], signals.ARM_STATE_INPUT)
        )

    def get_input_port_wrist_wrench(self, index: int):
        return self.diagram.GetInputPort(
            per_arm(self.arm_names[index], signals.WRIST_WRENCH_INPUT)
        )

    def get_output_port_joint_torques(self, index: int):
        return self.diagram.GetOutputPort(
            per_arm(self.arm_names[index], signals.JOINT_TORQUES)
        )

    def set_postures(self, root_context, postures) -> None:
        """Each arm's nominal posture q_n (rad) in ``root_context``, the
        context of the root diagram this one is part of."""
        for controller, q in zip(self.controllers, postures, strict=True):
            controller.set_posture(
                controller.GetMyMutableContextFromRoot(root_context), q
            )


def build_control_side(
    scenario: Scenario, true_arms, true_object: ObjectModel, postures, *,
    monitored_limits=None,
) -> ControlDiagram:  # fmt: skip
    """The control diagram of a resolved ``scenario`` from the arms' true
    models (``cooperative_plant.make_controller_arms``) and the object's
    (``CooperativePlant.object_model`` or ``parse_object_model``), under the
    scenario's errors (``errors.believed_model``).

    Args:
        postures: each arm's nominal posture q_n (rad): its grasp
            configuration (``ControlDiagram.set_postures`` changes it).
        monitored_limits: wrench limits (a LimitsConfig) logged as
            ``wrench_limits`` beside a strategy that takes none; None: none.
    """
    believed = believed_model(scenario, true_arms, true_object)
    return build_control_diagram(
        scenario,
        believed,
        believed_object(true_object, believed),
        postures,
        monitored_limits=monitored_limits,
    )


def believed_object(true_object: ObjectModel, believed: BelievedModel):
    """The object as the controllers believe it; its ``p_OGs_O`` stays the
    model's (the internal-wrench monitor reads the measured wrenches at
    them: an analysis of the model's geometry, not a belief)."""
    return ObjectModel(
        true_object.X_WO,
        believed.X_OGs,
        believed.object_mass,
        believed.I_OO_O,
        true_object.gravity_W,
        true_object.p_OGs_O,
    )


def build_control_diagram(
    scenario: Scenario, believed: BelievedModel, object_model: ObjectModel,
    postures, *, monitored_limits=None,
) -> ControlDiagram:  # fmt: skip
    """The control diagram (``ControlDiagram``) of a resolved scenario, for
    the ``believed`` set-up and object (``build_control_side``)."""
    builder = DiagramBuilder()
    names = [arm.name for arm in scenario.arms]
    states = []
    for name, arm in zip(names, believed.controller_arms, strict=True):
        port = per_arm(name, signals.ARM_STATE_INPUT)
        state = builder.AddNamedSystem(port, PassThrough(2 * arm.plant.num_positions()))
        builder.ExportInput(state.get_input_port(), port)
        states.append(state.get_output_port())
    trajectory, inverse_dynamics = add_object_motion(builder, scenario, object_model)
    wrench = inverse_dynamics.get_output_port_desired_object_wrench()
    allocator, split, outputs = _add_allocation(
        builder, scenario, believed, (wrench, states), monitored_limits
    )
    outputs[signals.OBJECT_DESIRED_POSE] = (
        trajectory.get_output_port_object_pose_vector()
    )
    measured = _add_internal_wrench_monitor(
        builder, object_model.p_OGs_O, len(names), outputs
    )
    arms, controllers = _add_arm_controllers(
        builder, scenario, believed, postures, (states, trajectory, split, measured),
        outputs,
    )  # fmt: skip
    connect_feedforward(
        builder,
        allocator,
        [
            controller.get_output_port_feedforward_torques()
            for controller in controllers
        ],
    )
    for signal, port in outputs.items():
        builder.ExportOutput(port, signal)
    _add_object_state_estimator(builder, believed, states[0])
    diagram = builder.Build()
    diagram.set_name("control")
    return ControlDiagram(
        diagram, allocator, believed, arms, controllers, list(outputs)
    )


def _add_arm_controllers(builder, scenario, believed, postures, wiring, outputs):
    """Each arm's impedance controller, fed by its state, the ``trajectory``
    and the ``split`` allocation, and its wrist reading in O, stacked into
    the ``measured`` mux (``wiring``: those four); their ports go into
    ``outputs``. Returns (the arms' ArmControl, their controllers)."""
    states, trajectory, split, measured = wiring
    arms, controllers = [], []
    for index, arm in enumerate(scenario.arms):
        control = ArmControl(
            arm.name,
            believed.controller_arms[index],
            RotationMatrix(believed.X_OGs[index].rotation()),
            scenario.impedance.stiffness,
            scenario.impedance.damping,
            postures[index],
            believed_joint_damping(
                scenario, index, believed.controller_arms[index].plant
            ),
        )
        controller, ports = add_arm_controller(
            builder,
            control,
            states[index],
            impedance=scenario.impedance,
            targets=(
                trajectory.get_output_port_grasp_pose(index),
                trajectory.get_output_port_grasp_spatial_velocity(index),
            ),
            desired_wrench_port=split.get_output_port(index),
        )
        outputs |= ports
        outputs[per_arm(arm.name, signals.MEASURED_WRENCH)] = _add_wrist_wrench_in_O(
            builder, arm.name, control.R_OT, measured.get_input_port(index)
        )
        arms.append(control)
        controllers.append(controller)
    return arms, controllers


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
        estimator.get_output_port_object_state(), signals.OBJECT_ESTIMATED_STATE
    )


def _add_wrist_wrench_in_O(builder, name: str, R_OT: RotationMatrix, sink):
    """The exported ``<name>.wrist_wrench`` input (in T), expressed in O with
    the believed R_OT and fed to ``sink``; returns that port (in O)."""
    port = per_arm(name, signals.WRIST_WRENCH_INPUT)
    in_O = builder.AddNamedSystem(
        f"{port}_in_O", MatrixGain(wrench_rotation(R_OT.matrix()))
    )
    builder.ExportInput(in_O.get_input_port(), port)
    builder.Connect(in_O.get_output_port(), sink)
    return in_O.get_output_port()


def _add_allocation(builder, scenario, believed, sources, monitored_limits):
    """The strategy's ``allocator`` fed by the inverse dynamics' wrench and
    the arms' states (``sources``), with the wrench limits it takes, and the
    ``arm_wrench_split`` of its output; (allocator, split, ports to log)."""
    wrench, states = sources
    arms = (scenario.arms, states)
    limits = getattr(scenario.allocation, "limits", None)
    allocator, logged = add_strategy(
        builder,
        scenario,
        believed,
        StrategyInputs(
            wrench, states, lambda: _add_wrench_limits(builder, limits, arms, believed)
        ),
    )
    grasp_wrenches = allocator.GetOutputPort("grasp_wrenches")
    split = builder.AddNamedSystem(
        "arm_wrench_split", Demultiplexer(grasp_wrenches.size(), 6)
    )
    builder.Connect(grasp_wrenches, split.get_input_port(0))
    outputs = {
        signals.DESIRED_OBJECT_WRENCH: wrench,
        signals.ARM_WRENCHES: grasp_wrenches,
    }
    # A strategy that ignores its own limits (a custom one without the
    # port) is still checked against them; otherwise the monitored ones.
    if signals.WRENCH_LIMITS not in logged:
        checked = limits if limits is not None else monitored_limits
        if checked is not None:
            logged[signals.WRENCH_LIMITS] = _add_wrench_limits(
                builder, checked, arms, believed
            )
    return allocator, split, outputs | logged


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
    outputs[signals.INTERNAL_TENSIONS] = monitor.get_output_port_grasp_line_tensions()
    outputs[signals.INTERNAL_WRENCH] = monitor.get_output_port_internal_wrench()
    outputs[signals.INTERNAL_WRENCH_PINV] = (
        monitor.get_output_port_internal_wrench_pinv()
    )
    outputs[signals.INTERNAL_NORMS] = monitor.get_output_port_internal_wrench_norms()
    return measured_wrenches


def rated_force(arm, controller_plant) -> float | None:
    """The arm's rated payload as a force, ``payload_kg`` |g| (N, g of
    ``controller_plant``), or None when it has no rating."""
    if arm.payload_kg is None:
        return None
    gravity = np.linalg.norm(controller_plant.gravity_field().gravity_vector())
    return arm.payload_kg * float(gravity)


def _add_wrench_limits(builder, limits, arms, believed):
    """The 6N wrench limits of ``limits`` (a LimitsConfig): scripted, or each
    arm's PayloadLimits (with ``JointTorqueLimits``, its box scaled to its
    joints' margin; from the believed controller plant and grasp
    orientation, at the arm's state, the force capped at each arm's
    ``payload_kg``; ``arms``: their ArmConfigs and state ports)."""
    configs, states = arms
    if isinstance(limits, ScriptedLimits):
        source = builder.AddNamedSystem(
            signals.WRENCH_LIMITS,
            scripted_wrench_limits(*scripted_limit_profile_args(limits)),
        )
        return source.get_output_port()
    mux = builder.AddNamedSystem(signals.WRENCH_LIMITS, Multiplexer([6] * len(states)))
    for index, (state, controller) in enumerate(
        zip(states, believed.controller_arms, strict=True)
    ):
        payload_limits = builder.AddNamedSystem(
            f"{configs[index].name}.payload_limits",
            PayloadLimits(
                controller.plant,
                controller.tool_frame,
                RotationMatrix(believed.X_OGs[index].rotation()),
                max_force=rated_force(configs[index], controller.plant),
                margin=getattr(limits, "margin", None),
            ),
        )
        builder.Connect(state, payload_limits.get_input_port_arm_state())
        builder.Connect(
            payload_limits.get_output_port_wrench_limits(), mux.get_input_port(index)
        )
    return mux.get_output_port(0)
