"""What the controllers believe, and what the sensors report, under errors.

The plant is the truth. The scenario's ``errors`` block (``ErrorsConfig``)
changes the models that the trajectory source, the impedance controllers,
the payload limits, the object inverse dynamics and the allocator use, and
inserts a ``WrenchSensorModel`` after each wrist sensor whose bias, noise or
filter is set. With no errors every believed model is the true one (the
same objects), so an ideal run is unchanged to the bit.

Notation: W world, O object frame (center of mass), G_i grasp frames, A_i
arm bases; rotation errors are rotation vectors (rad), R_believed =
exp(r) R_true, expressed in O for grasps and in W for bases.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.primitives import RandomSource

from coopdrake.diagrams.cooperative_plant import (
    ControllerArm,
    ObjectModel,
    make_controller_plant,
)
from coopdrake.diagrams.scenario import ArmErrorsConfig, Scenario
from coopdrake.systems.controller_plant import joint_damping
from coopdrake.systems.wrench_sensor_model import WrenchSensorModel


def rotation_from_vector(r) -> RotationMatrix:
    """exp(r) for a rotation vector r (rad)."""
    r = np.asarray(r, dtype=float)
    angle = float(np.linalg.norm(r))
    if angle == 0.0:
        return RotationMatrix()
    return RotationMatrix(AngleAxis(angle, r / angle))


def perturbed(X: RigidTransform, dp, dr) -> RigidTransform:
    """X moved by dp (m) and turned by exp(dr), both in X's parent frame."""
    return RigidTransform(
        rotation_from_vector(dr) @ X.rotation(), X.translation() + np.asarray(dp)
    )


@dataclass
class BelievedModel:
    """The set-up as the controllers believe it.

    ``p_OGs_O``: grasp points from the believed center of mass, (N, 3), m, in
    O (what the allocator and its G h = h_o check use); ``X_OGs``: believed
    grasp frames (the trajectory source's targets, the controllers' R_OT);
    ``controller_arms``: each arm's ``ControllerArm`` (its plant welded at
    its believed base, and its tool frame);
    ``object_mass`` (kg) and ``I_OO_O`` (kg m^2) of the inverse dynamics.
    """

    p_OGs_O: np.ndarray
    X_OGs: list
    controller_arms: list
    object_mass: float
    I_OO_O: np.ndarray


def arm_errors(scenario: Scenario) -> list[ArmErrorsConfig]:
    """One ArmErrorsConfig per arm (zeros where the scenario gives none)."""
    return scenario.errors.arms or [ArmErrorsConfig() for _ in scenario.arms]


def believed_model(
    scenario: Scenario, true_arms: list[ControllerArm], true_object: ObjectModel
) -> BelievedModel:
    """The believed models of ``scenario.errors``: the true arms
    (``cooperative_plant.make_controller_arms``) and object where the errors
    are zero, the same objects."""
    errors = scenario.errors
    X_OGs, controllers = [], []
    for index, (controller, error) in enumerate(
        zip(true_arms, arm_errors(scenario), strict=True)
    ):
        X_OG = true_object.X_OGs[index]
        if np.any(error.grasp_position) or np.any(error.grasp_rotation):
            X_OG = perturbed(X_OG, error.grasp_position, error.grasp_rotation)
        X_OGs.append(X_OG)
        if np.any(error.base_position) or np.any(error.base_rotation):
            X_WA = perturbed(
                scenario.arms[index].X_WA.GetDeterministicValue(),
                error.base_position,
                error.base_rotation,
            )
            controller = make_controller_plant(scenario, index, X_WA=X_WA)
        controllers.append(controller)
    scale = 1.0 + errors.object_mass
    p_OGs_O = np.array([X_OG.translation() for X_OG in X_OGs]) - np.asarray(
        errors.object_com, dtype=float
    )
    return BelievedModel(
        p_OGs_O=p_OGs_O,
        X_OGs=X_OGs,
        controller_arms=controllers,
        object_mass=true_object.mass * scale,
        I_OO_O=true_object.I_OO_O * scale,
    )


def believed_joint_damping(scenario: Scenario, index: int, controller_plant):
    """D_j (n,), N·m·s/rad, that arm ``index``'s controller compensates: its
    believed model's joint damping scaled by 1 + ``joint_damping`` error;
    None when ``impedance.compensate_joint_damping`` is off or it is zero."""
    if not scenario.impedance.compensate_joint_damping:
        return None
    damping = joint_damping(controller_plant)
    damping *= 1.0 + arm_errors(scenario)[index].joint_damping
    return damping if damping.any() else None


def has_sensor_errors(error: ArmErrorsConfig) -> bool:
    return bool(
        np.any(error.sensor_bias)
        or np.any(error.sensor_noise)
        or error.sensor_cutoff_hz
    )


def has_sensor_noise(scenario: Scenario) -> bool:
    return any(np.any(error.sensor_noise) for error in arm_errors(scenario))


def add_sensor_model(builder, scenario: Scenario, cooperative, index: int, true_port):
    """The port the arm's sensor reports on: ``true_port`` itself, or a
    WrenchSensorModel (with its RandomSource) after it."""
    error = arm_errors(scenario)[index]
    if not has_sensor_errors(error):
        return true_port
    name = cooperative.arms[index].name
    model = builder.AddNamedSystem(
        f"{name}.sensor_model",
        WrenchSensorModel(
            cooperative.X_OGs[index].rotation().matrix(),
            error.sensor_bias,
            error.sensor_noise,
            error.sensor_cutoff_hz,
            scenario.time_step,
        ),
    )
    noise = builder.AddNamedSystem(
        f"{name}.sensor_noise",
        RandomSource(RandomDistribution.kGaussian, 6, scenario.time_step),
    )
    builder.Connect(true_port, model.get_input_port_true_wrench())
    builder.Connect(noise.get_output_port(0), model.get_input_port_unit_noise())
    return model.get_output_port_measured_wrench()
