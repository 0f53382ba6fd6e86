"""The cooperative plant held by Drake's C++ PidController with feedforward.

Each arm gets tau = PD(q0 - q, -v) + tau_ff with tau_ff = -tau_g(q0) +
J_T(q0)^T h_i: gravity compensation plus the static torque of its allocated
share h_i of the object's weight (``holding_torques``). The PD only damps:
at q0 the feedforward alone is an equilibrium. This is the plant check of
``examples/show_plant.py`` and the C++ baseline of the benchmarks.

Units: N·m/rad (kp), N·m·s/rad (kd), N, N·m, m, s.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource

from coopdrake.diagrams.cooperative_plant import (
    CooperativePlant,
    build_cooperative_plant,
    holding_torques,
)
from coopdrake.diagrams.scenario import Scenario, require_resolved
from coopdrake.diagrams.visualization import add_recording_visualizer
from coopdrake.systems.static_allocation import allocate_wrench, zero_offset_weights

#: Default joint PD gains of the hold: N·m/rad and N·m·s/rad.
HOLD_KP = 100.0
HOLD_KD = 10.0


def hold_at_rest_wrench(object_mass: float, gravity_W) -> np.ndarray:
    """h_o = (-m g_W; 0): the wrench that holds the object of ``object_mass``
    (kg) at rest against gravity ``gravity_W`` (m/s^2, in W) when O is
    aligned with W."""
    return np.concatenate((-object_mass * np.asarray(gravity_W), np.zeros(3)))


def holding_feedforward(cooperative: CooperativePlant, scenario: Scenario) -> list:
    """tau_ff (N·m, one array per arm): each arm's gravity compensation plus
    the static torque of its share of h_o at q0, as ``holding_torques``:
    the weighted inverse with the resolved strategy's beta and lam, or the
    zero-offset weights of a strategy without them."""
    allocation = scenario.allocation
    beta = getattr(allocation, "beta", None) or zero_offset_weights(cooperative.p_OGs_O)
    h = allocate_wrench(
        hold_at_rest_wrench(cooperative.object_mass, cooperative.gravity_W),
        cooperative.p_OGs_O,
        beta,
        getattr(allocation, "lam", None) or None,
    ).reshape(-1, 6)
    R_WO = cooperative.X_WO.rotation().matrix()
    return [
        holding_torques(arm, arm.q0, h[index], R_WO)
        for index, arm in enumerate(cooperative.arms)
    ]


@dataclass
class JointHoldDiagram:
    diagram: object
    cooperative: CooperativePlant
    visualizer: object | None


def build_joint_hold_diagram(
    scenario: Scenario, *, kp: float = HOLD_KP, kd: float = HOLD_KD, meshcat=None
) -> JointHoldDiagram:
    """Builds the plant with every arm held at its grasp configuration.

    Exported ports (arm names from the scenario): ``<arm>.state`` and
    ``<arm>.measured_wrench`` outputs, and the plant's
    ``applied_spatial_force`` input (for external wrenches on the object).

    Args:
        scenario: the resolved set-up; its strategy's beta and lam give the
            feedforward shares (``holding_feedforward``).
        kp, kd: joint PD gains about q0.
        meshcat: when given, a recording MeshcatVisualizer is added.
    """
    require_resolved(scenario, "build_joint_hold_diagram")
    builder = DiagramBuilder()
    cooperative = build_cooperative_plant(builder, scenario)
    feedforward_torques = holding_feedforward(cooperative, scenario)
    for index, arm in enumerate(cooperative.arms):
        _add_joint_hold(builder, cooperative, index, kp, kd, feedforward_torques[index])
        builder.ExportOutput(
            cooperative.get_output_port_arm_state(index), f"{arm.name}.state"
        )
        builder.ExportOutput(
            cooperative.get_output_port_measured_wrench(index),
            f"{arm.name}.measured_wrench",
        )
    builder.ExportInput(
        cooperative.plant.get_applied_spatial_force_input_port(),
        "applied_spatial_force",
    )
    visualizer = None
    if meshcat is not None:
        visualizer = add_recording_visualizer(builder, cooperative.scene_graph, meshcat)
    diagram = builder.Build()
    diagram.set_name("cooperative_plant_hold")
    return JointHoldDiagram(diagram, cooperative, visualizer)


def _add_joint_hold(builder, cooperative, index: int, kp, kd, tau_ff) -> None:
    """Arm ``index`` driven by ``<arm>.pid`` about its q0 plus the constant
    ``<arm>.feedforward`` tau_ff (N·m), summed in ``<arm>.torque``."""
    arm = cooperative.arms[index]
    joints = arm.num_joints
    pid = builder.AddNamedSystem(
        f"{arm.name}.pid",
        PidController(np.full(joints, kp), np.zeros(joints), np.full(joints, kd)),
    )
    desired = builder.AddNamedSystem(
        f"{arm.name}.desired_state",
        ConstantVectorSource(np.concatenate((arm.q0, np.zeros(joints)))),
    )
    feedforward = builder.AddNamedSystem(
        f"{arm.name}.feedforward", ConstantVectorSource(tau_ff)
    )
    total = builder.AddNamedSystem(f"{arm.name}.torque", Adder(2, joints))
    builder.Connect(
        cooperative.get_output_port_arm_state(index),
        pid.get_input_port_estimated_state(),
    )
    builder.Connect(desired.get_output_port(), pid.get_input_port_desired_state())
    builder.Connect(pid.get_output_port_control(), total.get_input_port(0))
    builder.Connect(feedforward.get_output_port(), total.get_input_port(1))
    builder.Connect(
        total.get_output_port(), cooperative.get_input_port_arm_actuation(index)
    )
