import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from coopdrake.systems.object_state_estimator import (
    ObjectStateEstimator,
    object_state_from_tool,
)
from tests.systems.planar_arm import planar_arm
from tests.systems.test_payload_limits import L1, L2

X_TO = RigidTransform(RollPitchYaw(0.3, -0.2, 0.9), [0.1, -0.25, 0.05])


def test_the_object_moves_with_the_tool_shifted_from_T_to_O():
    X_WT = RigidTransform(RollPitchYaw(0.1, 0.7, -0.4), [0.3, 0.2, 0.5])
    w, v = np.array([0.2, -0.5, 0.3]), np.array([0.05, 0.0, -0.1])
    state = object_state_from_tool(X_WT, np.concatenate((w, v)), X_TO)
    X_WO = X_WT @ X_TO
    np.testing.assert_allclose(state[:4], X_WO.rotation().ToQuaternion().wxyz())
    np.testing.assert_allclose(state[4:7], X_WO.translation())
    p_TO_W = X_WT.rotation().matrix() @ X_TO.translation()
    np.testing.assert_allclose(state[7:10], w)
    np.testing.assert_allclose(state[10:], v + np.cross(w, p_TO_W))


def test_the_estimate_of_an_arm_matches_finite_differences():
    plant, tool = planar_arm()
    estimator = ObjectStateEstimator(plant, tool, X_TO)
    context = estimator.CreateDefaultContext()

    def state(q, v):
        estimator.get_input_port_arm_state().FixValue(context, np.concatenate((q, v)))
        return estimator.get_output_port_object_state().Eval(context).copy()

    q, v, dt = np.array([0.4, 0.8]), np.array([0.7, -1.1]), 1e-7
    now, later = state(q, v), state(q + dt * v, v)
    tip = [
        L1 * np.cos(q[0]) + L2 * np.cos(q.sum()),
        L1 * np.sin(q[0]) + L2 * np.sin(q.sum()),
    ]
    X_WT = RigidTransform(RollPitchYaw(0, 0, q.sum()), [*tip, 0.0])
    np.testing.assert_allclose(now[4:7], (X_WT @ X_TO).translation(), atol=1e-12)
    np.testing.assert_allclose(now[10:], (later[4:7] - now[4:7]) / dt, atol=1e-5)
    np.testing.assert_allclose(now[7:10], [0.0, 0.0, v.sum()], atol=1e-12)
