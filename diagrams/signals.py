"""The names of the logged signals: one place for the stacks that export
them and for the checks, metrics, plots and tables that read them.

A stack logs each of its exported outputs under the output's name (the NPZ
key is the name with ``.`` as ``__``). Per-arm signals are
``<arm>.<signal>`` (``per_arm``). Units and frames are in each stack's
``signal_columns``: wrenches (f; t) on the object at each grasp, in the
object frame O, N and N·m, unless named otherwise.
"""

import numpy as np

#: The sample times (T,), s, beside the signals (the loggers share one
#: period).
TIME = "time"

# The object.
OBJECT_STATE = "object.state"
OBJECT_DESIRED_POSE = "object.desired_pose"
#: The first arm's estimate of the object's state (the LCM control process
#: logs it as OBJECT_STATE).
OBJECT_ESTIMATED_STATE = "object.estimated_state"
DESIRED_OBJECT_WRENCH = "desired_object_wrench"

# The allocation (welded grasps).
ARM_WRENCHES = "arm_wrenches"
STATIC_ARM_WRENCHES = "static_arm_wrenches"
WRENCH_LIMITS = "wrench_limits"
ALLOCATOR_STATE = "allocator.state"
ALLOCATOR_LYAPUNOV_VALUE = "allocator.lyapunov_value"
ALLOCATOR_SATURATION = "allocator.saturation"
ALLOCATOR_INFEASIBLE = "allocator.infeasible"

# The internal-wrench monitor.
INTERNAL_TENSIONS = "internal.grasp_line_tensions"
INTERNAL_WRENCH = "internal.wrench"
INTERNAL_WRENCH_PINV = "internal.wrench_pinv"
INTERNAL_NORMS = "internal.norms"

# Per arm (``per_arm(name, ...)``).
ARM_STATE = "state"
DESIRED_WRENCH = "desired_wrench"
MEASURED_WRENCH = "measured_wrench"
TRUE_WRENCH = "true_wrench"
JOINT_TORQUES = "joint_torques"
TORQUE_SATURATED = "torque_saturated"
#: The wrist reading in the tool frame T (the robots process logs it).
WRIST_WRENCH = "wrist_wrench"

# Point contacts.
ALLOCATED_FORCES = "allocated_forces"
HOLD_FORCES = "hold_forces"
ALLOCATOR_FEASIBLE = "allocator.feasible"
CONTACT_FORCES = "contact.forces"
CONTACT_NORMAL_FORCES = "contact.normal_forces"
CONTACT_TANGENTIAL_FORCES = "contact.tangential_forces"
FINGERTIP_POSITIONS = "contact.fingertip_positions"

#: The control diagram's per-arm boundary ports (``<arm>.<port>``).
ARM_STATE_INPUT = "arm_state"
WRIST_WRENCH_INPUT = "wrist_wrench"


def per_arm(arm: str, signal: str) -> str:
    """``<arm>.<signal>``: the name of one arm's signal."""
    return f"{arm}.{signal}"


def per_arm_stack(log: dict, arm_names, signal: str):
    """The per-arm ``signal`` of every arm, side by side: (T, sum of n_i)."""
    return np.hstack([log[per_arm(name, signal)] for name in arm_names])
