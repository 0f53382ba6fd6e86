"""A two-link planar arm (joints about z) in a vertical plane: gravity
along -y, so its gravity torques are known by hand."""

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from tests.systems.test_payload_limits import L1, PLANAR_ARM_SDF

G = 9.81  # m/s^2


def planar_arm():
    """(plant, tool frame) of the arm, gravity (0, -G, 0) m/s^2 in W."""
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(PLANAR_ARM_SDF, "sdf")
    plant.mutable_gravity_field().set_gravity_vector([0.0, -G, 0.0])
    plant.Finalize()
    return plant, plant.GetFrameByName("tool")


def gravity_forces(q) -> np.ndarray:
    """tau_g = -dV/dq, V = G (1 kg (L1/2) sin q1 + 1 kg L1 sin q1): the upper
    link's mass at its middle, the lower link's at the elbow."""
    return np.array([-1.5 * G * L1 * np.cos(q[0]), 0.0])
