"""Independent oracles for the tests: terms computed by Drake's own
multibody algorithms, never by the code under test."""

from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces

import coopdrake.models

MODELS = Path(coopdrake.models.__file__).parent


def arm_alone(model: str, X_WA: RigidTransform | None = None):
    """(finalized plant, tool frame) of one of models/'s arms alone, its
    base frame link0 welded at X_WA (None: the identity)."""
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(MODELS / model))
    X_WA = RigidTransform() if X_WA is None else X_WA
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("link0"), X_WA)
    plant.Finalize()
    return plant, plant.GetFrameByName("tool")


def skew_rotation(angle: float, axis) -> RotationMatrix:
    """A rotation that is not its own inverse and aligns no axes."""
    axis = np.asarray(axis, dtype=float)
    return RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis)))


def inverse_dynamics_torques(plant, tool, q, R_OT: RotationMatrix, h_i) -> np.ndarray:
    """The joint torques (N·m) that hold an arm (``plant``, finalized, alone)
    at rest at ``q`` while its tool T applies h_i = (f; t) (N, N·m; in O, at
    T's origin) to the object, R_OT being T's orientation in O: Drake's
    inverse dynamics with gravity and the wrench pushing back on the tool."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    X_WT = tool.CalcPoseInWorld(context)
    R_WO = (X_WT @ RigidTransform(R_OT, np.zeros(3)).inverse()).rotation()
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(context, forces)  # gravity
    body = tool.body()
    p_BoTo_W = body.EvalPoseInWorld(context).rotation() @ (
        tool.GetFixedPoseInBodyFrame().translation()
    )
    h_i = np.asarray(h_i, dtype=float)
    reaction = SpatialForce(-(R_WO @ h_i[3:]), -(R_WO @ h_i[:3]))  # (t; f)
    body.AddInForce(context, p_BoTo_W, reaction, plant.world_frame(), forces)
    return plant.CalcInverseDynamics(context, np.zeros(plant.num_velocities()), forces)


def effort_by_inverse_dynamics(arms, qs, R_OTs, h) -> float:
    """sum_i |tau_i / tau_max,i|^2 with tau_i from ``inverse_dynamics_torques``
    (``arms``: each arm's (plant, tool frame))."""
    total = 0.0
    for (plant, tool), q, R_OT, h_i in zip(
        arms, qs, R_OTs, np.asarray(h).reshape(-1, 6), strict=True
    ):
        tau = inverse_dynamics_torques(plant, tool, q, R_OT, h_i)
        total += float(np.sum((tau / plant.GetEffortUpperLimits()) ** 2))
    return total


def capacity_by_inverse_dynamics(plant, tool, q, R_OT: RotationMatrix) -> np.ndarray:
    """Each wrench component's capacity (6,), N and N·m, in O, at q: the
    largest c with every joint torque of ``inverse_dynamics_torques`` for
    +-c along that axis alone within the plant's effort limits. The torques
    are affine in the wrench, tau = tau_0 + c b_k, so c is the smallest
    (tau_max_j - |tau_0_j|) / |b_kj| over the joints that b_k moves."""
    tau_max = plant.GetEffortUpperLimits()
    tau_0 = inverse_dynamics_torques(plant, tool, q, R_OT, np.zeros(6))
    capacity = np.full(6, np.inf)
    for axis in range(6):
        unit = np.zeros(6)
        unit[axis] = 1.0
        b = inverse_dynamics_torques(plant, tool, q, R_OT, unit) - tau_0
        for j in range(len(tau_max)):
            if abs(b[j]) > 1e-12:
                left = max(tau_max[j] - abs(tau_0[j]), 0.0)
                capacity[axis] = min(capacity[axis], left / abs(b[j]))
    return capacity
