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

from coopdrake.diagrams.cooperative_plant import ControllerArm, CooperativePlant
from coopdrake.diagrams.errors import has_sensor_noise
from coopdrake.diagrams.scenario import Scenario
from coopdrake.diagrams.visualization import add_recording_visualizer
from coopdrake.systems.impedance_controller import CartesianImpedanceController
from coopdrake.systems.object_inverse_dynamics import ObjectInverseDynamics
from coopdrake.systems.object_trajectory_source import ObjectTrajectorySource
from coopdrake.systems.wrench_convention import WRENCH_AXES


class Stack(Protocol):
    """A built stack, as the runner sees it.

    Attributes:
        diagram: the whole Diagram (plant, controllers, loggers).
        cooperative: the plant and its arms (``CooperativePlant``).
        scenario: the resolved scenario it was built from.
        logs: signal name -> its VectorLogSink (every ``log_period``).
        visualizer: the recording MeshcatVisualizer, or None.
    """

    diagram: object
    cooperative: CooperativePlant
    scenario: Scenario
    logs: dict
    visualizer: object | None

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
    log = {"time": next(iter(logs.values())).FindLog(context).sample_times()}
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


@dataclass(frozen=True)
class ObjectModel:
    """The object as a stack believes it: its pose X_WO at t = 0, the grasp
    (or fingertip) frames X_OGs, mass (kg), rotational inertia I_OO_O (kg
    m^2, about O, in O) and gravity g_W (m/s^2, in W); ``p_OGs_O`` (N, 3),
    m, in O: the object model's grasp points (None where unused)."""

    X_WO: object
    X_OGs: list
    mass: float
    I_OO_O: np.ndarray
    gravity_W: np.ndarray
    p_OGs_O: np.ndarray | None = None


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
    """What one arm's impedance controller believes and how stiff it is.

    ``controller``: the arm alone, welded at its believed base, with its
    tool frame; ``R_OT``: its tool's believed orientation in O; ``stiffness`` and
    ``damping``: (6,) diagonals or (6, 6), (translation; rotation) in W
    (N/m, N·m/rad; N·s/m, N·m·s/rad).
    """

    controller: ControllerArm
    R_OT: RotationMatrix
    stiffness: object
    damping: object


def add_arm_controller(
    builder,
    cooperative,
    index: int,
    control: ArmControl,
    *,
    scenario,
    trajectory,
    desired_wrench_port,
    actuation_port=None,
) -> dict:
    """Arm ``index``'s ``<arm>.impedance`` controller, wired from its state,
    its target on the trajectory and ``desired_wrench_port``, and to
    ``actuation_port`` when given (the control diagram exports its torques
    instead). ``cooperative`` gives the arms and their state ports.

    Returns:
        The ports to log: ``<arm>.state``, ``<arm>.desired_wrench``,
        ``<arm>.joint_torques`` and ``<arm>.torque_saturated``.
    """
    arm = cooperative.arms[index]
    impedance = scenario.impedance
    controller = builder.AddNamedSystem(
        f"{arm.name}.impedance",
        CartesianImpedanceController(
            control.controller.plant,
            control.controller.tool_frame,
            stiffness=control.stiffness,
            damping=control.damping,
            nullspace_stiffness=impedance.nullspace_stiffness,
            nullspace_damping=impedance.nullspace_damping,
            q_nominal=arm.q0,
            R_OT=control.R_OT,
        ),
    )
    state = cooperative.get_output_port_arm_state(index)
    torques = controller.get_output_port_joint_torques()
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
    ):
        builder.Connect(source, sink)
    if actuation_port is not None:
        builder.Connect(torques, actuation_port)
    return {
        f"{arm.name}.state": state,
        f"{arm.name}.desired_wrench": desired_wrench_port,
        f"{arm.name}.joint_torques": torques,
        f"{arm.name}.torque_saturated": controller.get_output_port_torque_saturated(),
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
        "time": ["t (s)"],
        "object.state": pose
        + [f"w_WO_{c} (rad/s, in W)" for c in XYZ]
        + [f"v_WO_{c} (m/s, in W)" for c in XYZ],
        "object.desired_pose": pose,
    }


def arm_columns(cooperative: CooperativePlant, wrench_where: str) -> dict:
    """Each arm's ``state``, ``desired_wrench`` (at ``wrench_where``),
    ``joint_torques`` and ``torque_saturated`` columns."""
    columns = {}
    for arm in cooperative.arms:
        joints = range(1, arm.num_joints + 1)
        columns[f"{arm.name}.state"] = [f"q{j} (rad)" for j in joints] + [
            f"v{j} (rad/s)" for j in joints
        ]
        columns[f"{arm.name}.desired_wrench"] = wrench_columns("", wrench_where)
        columns[f"{arm.name}.joint_torques"] = [f"tau{j} (N·m)" for j in joints]
        columns[f"{arm.name}.torque_saturated"] = [f"clipped{j} (0/1)" for j in joints]
    return columns
