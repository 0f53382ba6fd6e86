"""What every control stack shares: the protocol the runner uses, and the
pieces both stacks are built from.

A stack is a diagram of the cooperative plant and its controllers, with a
logger per exported signal. The welded stack (``cooperative_stack.py``) and
the point-contact stack (``squeeze_stack.py``) both satisfy ``Stack``; the
application picks the builder in one place and never asks which one it got.

Notation: W world, O object frame at its center of mass, T_i tool frames;
wrenches (force; torque) in N and N·m; stacks (f_1, t_1, ..., f_N, t_N).
"""

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.primitives import LogVectorOutput

from coopdrake.diagrams import signals
from coopdrake.diagrams.cooperative_plant import (
    ControllerArm,
    CooperativePlant,
    ObjectModel,
)
from coopdrake.diagrams.errors import has_sensor_noise
from coopdrake.diagrams.scenario import Scenario
from coopdrake.diagrams.signals import per_arm
from coopdrake.diagrams.visualization import add_recording_visualizer
from coopdrake.systems.control_sample_hold import ControlSampleHold
from coopdrake.systems.controller_plant import joint_names
from coopdrake.systems.impedance_controller import (
    CartesianGains,
    CartesianImpedanceController,
)
from coopdrake.systems.object_inverse_dynamics import ObjectInverseDynamics
from coopdrake.systems.object_trajectory_source import ObjectTrajectorySource
from coopdrake.systems.wrench_convention import WRENCH_AXES


class Stack(Protocol):
    """A built stack, as the runner sees it.

    Attributes:
        diagram: the whole Diagram (plant, controllers, loggers).
        cooperative: the plant and its arms (``CooperativePlant``; None for
            the control side alone, which runs against drivers).
        scenario: the resolved scenario it was built from.
        logs: signal name -> its VectorLogSink (every ``log_period``).
        visualizer: the recording MeshcatVisualizer, or None.
        arm_names: the arms' names, in the scenario's order.
    """

    diagram: object
    cooperative: CooperativePlant | None
    scenario: Scenario
    logs: dict
    visualizer: object | None
    arm_names: list[str]

    def create_context(self):
        """A default context with the scenario's object mass and noise seed."""

    def signal_columns(self) -> dict[str, list[str]]:
        """Column names, with units and frames, of each logged signal."""

    def graphs(self) -> dict[str, tuple[object, int | None]]:
        """Systems worth a graph export: name -> (system, max depth)."""

    def control_graph(self) -> tuple[object, list[str]]:
        """(diagram, boundary outputs) drawn as ``control_diagram.svg``
        (``graphviz.control_graph_dot``)."""


def make_simulator(stack: Stack) -> Simulator:
    """An initialized Simulator of a built stack, from its own context, set
    up by the scenario's ``simulator_config`` (Drake's ApplySimulatorConfig)."""
    simulator = Simulator(stack.diagram, stack.create_context())
    ApplySimulatorConfig(stack.scenario.simulator_config, simulator)
    simulator.Initialize()
    return simulator


def logged_signals(logs: dict, context) -> dict:
    """Every logger's samples in ``context`` (a root context): signal name ->
    (T, n) array, and ``time`` -> (T,), s (the loggers share one period)."""
    log = {signals.TIME: next(iter(logs.values())).FindLog(context).sample_times()}
    for key, sink in logs.items():
        log[key] = sink.FindLog(context).data().T
    return log


def create_stack_context(diagram, scenario: Scenario, cooperative: CooperativePlant):
    """A default context of a stack's diagram with the scenario's object mass
    and, when the sensors are noisy, seeded with ``errors.seed``."""
    context = diagram.CreateDefaultContext()
    if has_sensor_noise(scenario):
        diagram.SetRandomContext(context, RandomGenerator(scenario.errors.seed))
    if scenario.object_mass is not None:
        plant = cooperative.plant
        cooperative.set_object_inertia(plant.GetMyMutableContextFromRoot(context))
    return context


def add_object_motion(builder, scenario: Scenario, model: ObjectModel):
    """The ``trajectory`` source (the scenario's carry, or a hold) and the
    ``object_inverse_dynamics`` it feeds, for the believed object ``model``."""
    carry = scenario.carry
    trajectory = builder.AddNamedSystem(
        "trajectory",
        ObjectTrajectorySource(
            model.X_WO,
            model.X_OGs,
            carry.displacement if carry else np.zeros(3),
            start=carry.start if carry else 0.0,
            duration=carry.duration if carry else 1.0,
        ),
    )
    inverse_dynamics = builder.AddNamedSystem(
        "object_inverse_dynamics",
        ObjectInverseDynamics(model.mass, model.I_OO_O, gravity_W=model.gravity_W),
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


@dataclass(frozen=True)
class ArmControl:
    """One arm as its impedance controller sees it.

    ``name``: the arm's; ``controller``: the arm alone, welded at its
    believed base, with its tool frame; ``R_OT``: its tool's believed
    orientation in O; ``stiffness`` and ``damping``: (6,) diagonals or
    (6, 6), (translation; rotation) in W (N/m, N·m/rad; N·s/m, N·m·s/rad);
    ``posture``: its nominal posture q_n (rad), the grasp configuration;
    ``joint_damping``: the joint damping D_j (n,) its law compensates
    (N·m·s/rad; ``errors.believed_joint_damping``), or None.
    """

    name: str
    controller: ControllerArm
    R_OT: RotationMatrix
    stiffness: object
    damping: object
    posture: np.ndarray
    joint_damping: np.ndarray | None = None

    @property
    def num_joints(self) -> int:
        return self.controller.plant.num_positions()

    @property
    def joint_names(self) -> list[str]:
        """The model's joint names, in the arm's state order."""
        return joint_names(self.controller.plant)


def connect_actuation(builder, torques, actuation_port, scenario, name: str) -> None:
    """``torques`` to ``actuation_port``: directly when the scenario's
    control_period is its plant step (or 0), else through a
    ``<name>.sample_hold`` (``ControlSampleHold``) at control_period."""
    period = scenario.control_period or scenario.time_step
    if period <= scenario.time_step * (1.0 + 1e-9):
        builder.Connect(torques, actuation_port)
        return
    hold = builder.AddNamedSystem(
        f"{name}.sample_hold", ControlSampleHold(torques.size(), period)
    )
    builder.Connect(torques, hold.get_input_port())
    builder.Connect(hold.get_output_port(), actuation_port)


def add_arm_controller(
    builder,
    control: ArmControl,
    state_port,
    *,
    impedance,
    targets,
    desired_wrench_port,
):
    """The ``<arm>.impedance`` controller of ``control``, wired from the
    arm's ``state_port``, its ``targets`` (desired tool pose and spatial
    velocity ports) and ``desired_wrench_port`` (its torques go to the
    plant by ``connect_actuation``, or out of the control diagram);
    ``impedance`` gives the null-space gains.

    Returns:
        (the controller, the ports to log: ``<arm>.state``,
        ``<arm>.desired_wrench``, ``<arm>.joint_torques`` and
        ``<arm>.torque_saturated``).
    """
    gains = CartesianGains(
        control.stiffness,
        control.damping,
        impedance.nullspace_stiffness,
        impedance.nullspace_damping,
    )
    controller = builder.AddNamedSystem(
        f"{control.name}.impedance",
        CartesianImpedanceController(
            control.controller.plant,
            control.controller.tool_frame,
            gains,
            q_nominal=control.posture,
            R_OT=control.R_OT,
            joint_damping=control.joint_damping,
        ),
    )
    torques = controller.get_output_port_joint_torques()
    pose, velocity = targets
    for source, sink in (
        (state_port, controller.get_input_port_arm_state()),
        (pose, controller.get_input_port_desired_tool_pose()),
        (velocity, controller.get_input_port_desired_tool_spatial_velocity()),
        (desired_wrench_port, controller.get_input_port_desired_wrench()),
    ):
        builder.Connect(source, sink)
    name = control.name
    return controller, {
        per_arm(name, signals.ARM_STATE): state_port,
        per_arm(name, signals.DESIRED_WRENCH): desired_wrench_port,
        per_arm(name, signals.JOINT_TORQUES): torques,
        per_arm(name, signals.TORQUE_SATURATED): (
            controller.get_output_port_torque_saturated()
        ),
    }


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


# Column names of the signals both stacks log.

XYZ = "xyz"


def wrench_columns(what: str = "", where: str = "on O at the grasp, in O") -> list:
    """``f_x<what> (N, <where>)`` ... ``t_z<what> (N·m, <where>)``."""
    units = ["N"] * 3 + ["N·m"] * 3
    return [
        f"{axis}{what} ({unit}, {where})"
        for axis, unit in zip(WRENCH_AXES, units, strict=True)
    ]


def object_columns() -> dict[str, list[str]]:
    """The columns of ``time``, ``object.state`` and ``object.desired_pose``."""
    pose = [f"q_WO_{c} (quaternion)" for c in "wxyz"] + [
        f"p_WO_{c} (m, in W)" for c in XYZ
    ]
    return {
        signals.TIME: ["t (s)"],
        signals.OBJECT_STATE: pose
        + [f"w_WO_{c} (rad/s, in W)" for c in XYZ]
        + [f"v_WO_{c} (m/s, in W)" for c in XYZ],
        signals.OBJECT_DESIRED_POSE: pose,
    }


def arm_columns(arms, wrench_where: str) -> dict:
    """Each arm's ``state``, ``desired_wrench`` (at ``wrench_where``),
    ``joint_torques`` and ``torque_saturated`` columns, named by the model's
    joints (``arms``: each with a ``name`` and ``joint_names``)."""
    columns = {}
    for arm in arms:
        joints = arm.joint_names
        columns[per_arm(arm.name, signals.ARM_STATE)] = [
            f"q {j} (rad)" for j in joints
        ] + [f"v {j} (rad/s)" for j in joints]
        columns[per_arm(arm.name, signals.DESIRED_WRENCH)] = wrench_columns(
            "", wrench_where
        )
        columns[per_arm(arm.name, signals.JOINT_TORQUES)] = [
            f"tau {j} (N·m)" for j in joints
        ]
        columns[per_arm(arm.name, signals.TORQUE_SATURATED)] = [
            f"clipped {j} (0/1)" for j in joints
        ]
    return columns
