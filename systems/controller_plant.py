"""Shared plumbing of the systems that compute an arm's kinematics.

Such systems take a finalized *controller plant* of that arm alone (never the
simulation plant) and keep its Context in a cache entry that depends on the
arm-state input, so that two Contexts of one diagram evaluate independently.
"""

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import ValueProducer


def check_controller_plant(plant, name: str = "controller_plant") -> np.ndarray:
    """Raises unless ``plant`` is finalized with finite effort limits;
    returns those limits (N·m, one per joint)."""
    if not plant.is_finalized():
        raise ValueError(f"{name} must be finalized")
    effort_limits = plant.GetEffortUpperLimits()
    if not np.isfinite(effort_limits).all():
        raise ValueError(f"{name}: every joint needs a finite effort limit")
    return effort_limits


def joint_names(plant) -> list[str]:
    """The name of the joint of each generalized velocity, in the plant's
    velocity order (a joint with several is named once per velocity)."""
    names = [""] * plant.num_velocities()
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        start = joint.velocity_start()
        for offset in range(joint.num_velocities()):
            names[start + offset] = joint.name()
    return names


def joint_damping(plant) -> np.ndarray:
    """Each generalized velocity's viscous joint damping (N·m·s/rad, or
    N·s/m for a prismatic joint) from the model's joints, as the plant
    applies it: the passive torque is -D v."""
    damping = np.zeros(plant.num_velocities())
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        start, count = joint.velocity_start(), joint.num_velocities()
        damping[start : start + count] = joint.default_damping_vector()
    return damping


def declare_plant_context_cache(system, plant, arm_state_port, rows=None, name=""):
    """A cache entry holding a Context of ``plant`` at the arm state (q; v):
    all of ``arm_state_port``, or its ``rows`` (a slice) when it stacks
    several arms."""
    rows = slice(None) if rows is None else rows

    def set_state(context, plant_context_value):
        plant.SetPositionsAndVelocities(
            plant_context_value.get_mutable_value(), arm_state_port.Eval(context)[rows]
        )

    return system.DeclareCacheEntry(
        name or "plant_context",
        ValueProducer(
            allocate=Value(plant.CreateDefaultContext()).Clone, calc=set_state
        ),
        {arm_state_port.ticket()},
    )
