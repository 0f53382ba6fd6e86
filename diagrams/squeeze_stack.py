"""The point-contact stack: two fingertips squeeze an object with friction.

desired object motion (ObjectTrajectorySource)
  -> ObjectInverseDynamics -> ContactForceAllocator (moving part W^+ F_O plus
     the hold force, SOCP or the paper's method, times the hold margin)
  -> GraspHandover (ramps the forces in while a support lets go)
  -> one CartesianImpedanceController per arm, with no stiffness along the
     contact normal -> the plant (no welds: point contact with friction,
     SAP) -> ContactForceSensor.

Notation: W world, O object frame at its center of mass, C_i contact frames
on the faces (z: inner normal N_i), F_i fingertip centers; forces in N,
expressed in O unless said otherwise.

Impedance at a contact: the scenario's translational stiffness acts only
tangentially, K_t = k (I - n n^T) with n the contact normal in W, so along
the normal the controller is a pure force source: the normal force is the
commanded one, whatever the fingertip's and the face's compliance, and no
spring fights the squeeze when the object is a little off its model. The
tangential springs keep each fingertip on its path, so that friction carries
the object; damping acts in every direction; the rotational stiffness only
holds the finger's orientation (a point contact carries no torque).
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from coopdrake.diagrams import signals
from coopdrake.diagrams.contact_planning import check_holdable, reorientations
from coopdrake.diagrams.cooperative_plant import (
    ControllerArm,
    CooperativePlant,
    build_cooperative_plant,
)
from coopdrake.diagrams.errors import believed_joint_damping
from coopdrake.diagrams.scenario import Scenario, require_resolved
from coopdrake.diagrams.signals import per_arm
from coopdrake.diagrams.stack import (
    XYZ,
    ArmControl,
    add_arm_controller,
    add_object_motion,
    arm_columns,
    connect_actuation,
    create_stack_context,
    finish_stack,
    object_columns,
    wrench_columns,
)
from coopdrake.systems.contact_force_allocator import ContactForceAllocator
from coopdrake.systems.contact_force_sensor import ContactForceSensor
from coopdrake.systems.contact_forces import eta_from_mu
from coopdrake.systems.grasp_handover import GraspHandover


@dataclass
class SqueezeStack:
    """The built point-contact stack.

    Named subsystems: ``trajectory``, ``object_inverse_dynamics``,
    ``contact_allocator``, ``handover``, ``<arm>.impedance``,
    ``contact_sensor``, the plant. Loggers (``logs``, every
    ``scenario.log_period``): ``desired_object_wrench``, ``allocated_forces``
    and ``hold_forces`` (3N, O), ``allocator.feasible``, ``object.state``,
    ``object.desired_pose``, ``contact.forces`` (3N, O),
    ``contact.normal_forces``, ``contact.tangential_forces`` (N),
    ``contact.fingertip_positions`` (3N, O) and per arm ``<arm>.state``,
    ``<arm>.desired_wrench``, ``<arm>.joint_torques``,
    ``<arm>.torque_saturated``.
    """

    diagram: object
    cooperative: CooperativePlant
    visualizer: object | None
    scenario: Scenario
    logs: dict = field(default_factory=dict)

    @property
    def arm_names(self) -> list[str]:
        return [arm.name for arm in self.cooperative.arms]

    def create_context(self):
        """A default context with the scenario's object mass."""
        return create_stack_context(self.diagram, self.scenario, self.cooperative)

    def graphs(self) -> dict:
        return {"diagram": (self.diagram, 1)}

    def control_graph(self):
        return self.diagram, []

    def signal_columns(self) -> dict[str, list[str]]:
        count = len(self.cooperative.arms)

        def per_contact(what: str, unit: str) -> list[str]:
            return [
                f"contact{i + 1}.{what}_{c} ({unit}, in O)"
                for i in range(count)
                for c in XYZ
            ]

        return {
            **object_columns(),
            signals.DESIRED_OBJECT_WRENCH: wrench_columns("", "at O, in O"),
            signals.ALLOCATED_FORCES: per_contact("f", "N"),
            signals.HOLD_FORCES: per_contact("f_hold", "N"),
            signals.ALLOCATOR_FEASIBLE: ["feasible (0/1)"],
            signals.CONTACT_FORCES: per_contact("f", "N"),
            signals.CONTACT_NORMAL_FORCES: [
                f"contact{i + 1}.f_n (N)" for i in range(count)
            ],
            signals.CONTACT_TANGENTIAL_FORCES: [
                f"contact{i + 1}.|f_t| (N)" for i in range(count)
            ],
            signals.FINGERTIP_POSITIONS: per_contact("p_OF", "m"),
            **arm_columns(self.cooperative.arms, "at the fingertip, in O"),
        }


def contact_stiffness(stiffness, normal_W) -> np.ndarray:
    """The 6x6 (translation; rotation) stiffness with no normal part."""
    stiffness = np.asarray(stiffness, dtype=float)
    n = np.asarray(normal_W, dtype=float)
    K = np.zeros((6, 6))
    K[:3, :3] = np.diag(stiffness[:3]) @ (np.eye(3) - np.outer(n, n))
    K[:3, :3] = 0.5 * (K[:3, :3] + K[:3, :3].T)
    K[3:, 3:] = np.diag(stiffness[3:])
    return K


def add_contact_sensor(builder, cooperative: CooperativePlant) -> ContactForceSensor:
    """The ``contact_sensor`` of the fingertips on the object, connected to
    the plant's contact results and body poses."""
    plant = cooperative.plant
    sensor = builder.AddNamedSystem(
        "contact_sensor",
        ContactForceSensor(
            plant,
            cooperative.object_body,
            [arm.tool_frame.body() for arm in cooperative.arms],
            [
                arm.tool_frame.GetFixedPoseInBodyFrame().translation()
                for arm in cooperative.arms
            ],
            cooperative.normals_O,
        ),
    )
    builder.Connect(
        plant.get_contact_results_output_port(),
        sensor.get_input_port_contact_results(),
    )
    builder.Connect(
        plant.get_body_poses_output_port(), sensor.get_input_port_body_poses()
    )
    return sensor


def build_squeeze_stack(scenario: Scenario, *, meshcat=None) -> SqueezeStack:
    """Builds the point-contact stack (``SqueezeStack`` lists its systems
    and loggers) of a resolved ``scenario`` with ``contact``.

    Raises:
        ValueError: for a scenario without ``contact``, when the moving
            forces miss a resultant of the carry or no squeeze can hold it
            (``check_holdable``), or when ``contact.reorient`` finds no turn
            that holds (``reorientations``) or that the arms reach.
    """
    if scenario.contact is None:
        raise ValueError("build_squeeze_stack needs a scenario with contact")
    require_resolved(scenario, "build_squeeze_stack")
    builder = DiagramBuilder()
    cooperative = build_cooperative_plant(builder, scenario)
    if scenario.contact.reorient:
        builder, cooperative, scenario = _reoriented_plant(scenario, cooperative)
    check_holdable(scenario, cooperative)
    trajectory, inverse_dynamics = add_object_motion(
        builder, scenario, cooperative.object_model()
    )
    handover, outputs = _add_contact_allocation(
        builder, scenario, cooperative, inverse_dynamics
    )
    plant = cooperative.plant
    outputs[signals.OBJECT_STATE] = plant.get_state_output_port(
        cooperative.object_body.model_instance()
    )
    outputs[signals.OBJECT_DESIRED_POSE] = (
        trajectory.get_output_port_object_pose_vector()
    )
    sensor = add_contact_sensor(builder, cooperative)
    outputs |= {
        signals.CONTACT_FORCES: sensor.get_output_port_contact_forces(),
        signals.CONTACT_NORMAL_FORCES: sensor.get_output_port_normal_forces(),
        signals.CONTACT_TANGENTIAL_FORCES: (sensor.get_output_port_tangential_forces()),
        signals.FINGERTIP_POSITIONS: sensor.get_output_port_fingertip_positions(),
    }
    outputs |= _add_fingertip_controllers(
        builder, scenario, cooperative, trajectory, handover
    )
    diagram, logs, visualizer = finish_stack(
        builder, outputs, scenario, cooperative, meshcat, "squeeze_stack"
    )
    return SqueezeStack(diagram, cooperative, visualizer, scenario, logs)


def _reoriented_plant(scenario: Scenario, cooperative: CooperativePlant):
    """(builder, cooperative plant, scenario) of the first of
    ``reorientations`` whose grasps the arms reach."""
    unreached = []
    for turned in reorientations(scenario, cooperative):
        builder = DiagramBuilder()
        try:
            return builder, build_cooperative_plant(builder, turned), turned
        except ValueError as error:
            unreached.append(str(error))
    raise ValueError(f"--reorient: no turned grasp is reached: {'; '.join(unreached)}")


def _add_fingertip_controllers(builder, scenario, cooperative, trajectory, handover):
    """Each arm's impedance controller, without stiffness along its contact
    normal (``contact_stiffness``), fed by the handover; the ports to log."""
    outputs = {}
    R_WO = cooperative.X_WO.rotation().matrix()
    for index, arm in enumerate(cooperative.arms):
        control = ArmControl(
            arm.name,
            ControllerArm(arm.controller_plant, arm.controller_tool_frame),
            RotationMatrix(cooperative.X_OGs[index].rotation()),
            contact_stiffness(
                scenario.impedance.stiffness, R_WO @ cooperative.normals_O[index]
            ),
            np.diag(scenario.impedance.damping),
            arm.q0,
            believed_joint_damping(scenario, index, arm.controller_plant),
        )
        _, ports = add_arm_controller(
            builder,
            control,
            cooperative.get_output_port_arm_state(index),
            impedance=scenario.impedance,
            targets=(
                trajectory.get_output_port_grasp_pose(index),
                trajectory.get_output_port_grasp_spatial_velocity(index),
            ),
            desired_wrench_port=handover.get_output_port_desired_wrench(index),
        )
        connect_actuation(
            builder,
            ports[per_arm(arm.name, signals.JOINT_TORQUES)],
            cooperative.get_input_port_arm_actuation(index),
            scenario,
            arm.name,
        )
        outputs |= ports
    return outputs


def _add_contact_allocation(builder, scenario, cooperative, inverse_dynamics):
    """The ``contact_allocator`` fed by the inverse dynamics and the
    ``handover`` it feeds (which also drives the support force on the
    object); (handover, ports to log)."""
    contact = scenario.contact
    allocator = builder.AddNamedSystem(
        "contact_allocator",
        ContactForceAllocator(
            cooperative.p_OCs_O,
            cooperative.normals_O,
            eta_from_mu(contact.believed_mu),
            method=contact.method,
            hold_margin=contact.hold_margin,
            moving_forces=contact.moving_forces,
        ),
    )
    wrench = inverse_dynamics.get_output_port_desired_object_wrench()
    builder.Connect(wrench, allocator.get_input_port_object_wrench())
    handover = builder.AddNamedSystem(
        "handover",
        GraspHandover(
            len(cooperative.arms),
            contact.fingertip_radius * cooperative.normals_O,
            cooperative.object_body.index(),
            -cooperative.object_mass * cooperative.gravity_W[2],
            contact.handover_s,
        ),
    )
    builder.Connect(
        allocator.get_output_port_contact_forces(),
        handover.get_input_port_contact_forces(),
    )
    builder.Connect(
        handover.get_output_port_support_force(),
        cooperative.plant.get_applied_spatial_force_input_port(),
    )
    return handover, {
        signals.DESIRED_OBJECT_WRENCH: wrench,
        signals.ALLOCATED_FORCES: allocator.get_output_port_contact_forces(),
        signals.HOLD_FORCES: allocator.get_output_port_hold_forces(),
        signals.ALLOCATOR_FEASIBLE: allocator.get_output_port_feasible(),
    }
