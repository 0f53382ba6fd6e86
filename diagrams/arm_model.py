"""An arm from any URDF/SDF description, named by its frames and joints.

The scenario's ``ArmConfig`` names the arm's base frame (welded to the world
at X_WA), its tool frame F with the fixed pose X_FT of the tool frame T in
it, the weld joint whose reaction is the wrist F/T reading, the joints that
are not part of the arm (a gripper's fingers: welded at their default
positions), and whether the description lacks actuators. ``add_arm`` turns
the names into Drake frames, joints and bodies once, in the simulation plant
and in every controller plant alike; nothing downstream looks a name up.

Notation: W world, A the arm's base frame, F its named tool frame, T the tool
frame (F moved by X_FT), welded to the grasp frame G of the object.
"""

import math
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PrismaticJoint,
    RevoluteJoint,
)

from coopdrake.diagrams.ros_description import add_description

#: How many names an error message lists as examples.
NAMES_SHOWN = 6


@dataclass(frozen=True)
class ArmModel:
    """One arm's resolved parts in a plant (before or after Finalize).

    ``instance``: its model instance; ``tool_frame``: T; ``sensor_joint``:
    the wrist sensor's weld joint; ``bodies``: every body of the arm;
    ``contact_bodies``: those that may touch the object.
    """

    instance: object
    tool_frame: object
    sensor_joint: object
    bodies: list
    contact_bodies: list


def _names(plant, indices, get, instance) -> list[str]:
    return [get(index).name() for index in indices(instance)]


def shown_names(names: list[str]) -> str:
    """All of ``names`` when there are at most NAMES_SHOWN, else the first
    three and the last two around an ellipsis (for one-line errors)."""
    if len(names) <= NAMES_SHOWN:
        return ", ".join(names)
    return f"{', '.join(names[:3])} ... {', '.join(names[-2:])}"


class _Namer:
    """Looks names up in one arm's model, failing with one line that names
    the arm's field, the model and a few names the model does have."""

    def __init__(self, plant, instance, where: str, model_name: str):
        self._plant, self._instance = plant, instance
        self._where, self._model = where, model_name

    def _fail(self, field: str, kind: str, name: str, existing: list[str]):
        raise ValueError(
            f"{self._where}.{field}: model {self._model} has no {kind} {name!r}"
            f" ({kind}s: {shown_names(existing)})"
        )

    def _find(self, field: str, kind: str, name: str, has, get, indices, at):
        plant, instance = self._plant, self._instance
        if not has(name, instance):
            self._fail(field, kind, name, _names(plant, indices, at, instance))
        return get(name, instance)

    def frame(self, field: str, name: str):
        plant = self._plant
        return self._find(
            field, "frame", name, plant.HasFrameNamed, plant.GetFrameByName,
            plant.GetFrameIndices, plant.get_frame,
        )  # fmt: skip

    def joint(self, field: str, name: str):
        plant = self._plant
        return self._find(
            field, "joint", name, plant.HasJointNamed, plant.GetJointByName,
            plant.GetJointIndices, plant.get_joint,
        )  # fmt: skip

    def body(self, field: str, name: str):
        plant = self._plant
        return self._find(
            field, "body", name, plant.HasBodyNamed, plant.GetBodyByName,
            plant.GetBodyIndices, plant.get_body,
        )  # fmt: skip


def add_arm(plant, parser, arm, X_WA: RigidTransform, *, where: str, rename: bool):
    """Adds ``arm`` (an ``ArmConfig``) to the unfinalized ``plant``.

    Its base frame is welded to the world at X_WA; the joints of
    ``weld_joints`` become welds at their default positions (after the
    coupler constraints a ``<mimic>`` made are removed); with
    ``add_actuators`` each remaining revolute joint gets an actuator whose
    effort limit comes from the model file or ``effort_limits``.

    Args:
        where: the arm's place in the scenario (``arms[0]``), for messages.
        rename: name the model instance after the arm (the simulation plant).

    Raises:
        ValueError: one line naming the arm's field, the model and a few of
            the names it has, or the missing actuators.
    """
    instance, world_joint = _add_description(parser, arm, where)
    model_name = plant.GetModelInstanceName(instance)
    if rename:
        plant.RenameModelInstance(instance, arm.name)
    namer = _Namer(plant, instance, where, model_name)
    for joint_name in arm.weld_joints:
        weld_at_default(plant, namer.joint("weld_joints", joint_name))
    base = namer.frame("base_frame", arm.base_frame)
    plant.WeldFrames(
        plant.world_frame(), base, _base_pose(X_WA, world_joint, arm, where)
    )
    _check_or_add_actuators(
        plant, parser.package_map(), instance, arm, where, model_name
    )
    tool = namer.frame("tool_frame", arm.tool_frame)
    X_FT = arm.X_FT.GetDeterministicValue()
    if not X_FT.IsExactlyIdentity():
        tool = plant.AddFrame(FixedOffsetFrame(f"{arm.tool_frame}_T", tool, X_FT))
    sensor = namer.joint("wrench_sensor_joint", arm.wrench_sensor_joint)
    bodies = [plant.get_body(index) for index in plant.GetBodyIndices(instance)]
    if arm.object_contact_bodies is None:
        contact = []  # welded grasps; the stack adds the fingertip's body
    else:
        contact = [
            namer.body("object_contact_bodies", b) for b in arm.object_contact_bodies
        ]
    return ArmModel(instance, tool, sensor, bodies, contact)


def _add_description(parser, arm, where: str):
    """The arm's model added as it ships (``ros_description``); (its
    instance, the world joint left out or None). A point-contact arm keeps
    the collision geometry of the bodies that may touch the object."""
    keep = None
    if arm.object_contact_bodies is not None:
        keep = [*arm.object_contact_bodies, arm.tool_frame]
    try:
        return add_description(parser, arm.model, keep_collision_of=keep)
    except ValueError as error:
        raise ValueError(f"{where}.model: {arm.model}: {error}") from error


def _base_pose(X_WA: RigidTransform, world_joint, arm, where: str) -> RigidTransform:
    """X_WB of the base frame: X_WA, or X_WA X_JB when the description's
    ``world`` link and joint were left out (X_WA places that world)."""
    if world_joint is None:
        return X_WA
    if arm.base_frame != world_joint.base_link:
        raise ValueError(
            f"{where}.base_frame must be {world_joint.base_link!r}, the"
            f" link that {arm.model}'s {world_joint.name!r} fixes to its world"
            f" (X_WA places that world), got {arm.base_frame!r}"
        )
    return X_WA @ world_joint.X_JB


def weld_at_default(plant, joint) -> None:
    """Replaces ``joint`` by a weld at its default position (first removing
    the constraints that couple joints and the joint's actuators, which
    RemoveJoint refuses)."""
    for constraint in plant.GetConstraintIds():
        plant.RemoveConstraint(constraint)
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        if actuator.joint().index() == joint.index():
            plant.RemoveJointActuator(actuator)
    parent, child = joint.frame_on_parent(), joint.frame_on_child()
    X_PC = _default_pose(joint)
    plant.RemoveJoint(joint)
    plant.WeldFrames(parent, child, X_PC)


def _default_pose(joint) -> RigidTransform:
    """X_FM of a one-degree-of-freedom joint at its default position."""
    (q,) = joint.default_positions()
    if isinstance(joint, PrismaticJoint):
        return RigidTransform(q * joint.translation_axis())
    if isinstance(joint, RevoluteJoint):
        return RigidTransform(RotationMatrix(AngleAxis(q, joint.revolute_axis())))
    return joint.GetDefaultPose()


def _revolute_joints(plant, instance) -> list:
    return [
        plant.get_joint(index)
        for index in plant.GetJointIndices(instance)
        if isinstance(plant.get_joint(index), RevoluteJoint)
    ]


def _check_or_add_actuators(plant, package_map, instance, arm, where, model_name):
    # (GetJointActuatorIndices(instance) answers only after Finalize.)
    actuated = [
        index
        for index in plant.GetJointActuatorIndices()
        if plant.get_joint_actuator(index).joint().model_instance() == instance
    ]
    if not arm.add_actuators:
        if not actuated:
            raise ValueError(
                f"{where}: model {model_name} has no actuators (its description"
                " has no <transmission>); set add_actuators: true"
            )
        for index in actuated:
            actuator = plant.get_joint_actuator(index)
            if not math.isfinite(actuator.effort_limit()):
                raise ValueError(
                    f"{where}: joint {actuator.joint().name()} of model {model_name}"
                    " has no effort limit; give it one in the model, or set"
                    " add_actuators: true with effort_limits"
                )
        return
    joints = _revolute_joints(plant, instance)
    limits = list(arm.effort_limits) or model_effort_limits(
        package_map, arm.model, [joint.name() for joint in joints]
    )
    if len(limits) != len(joints):
        raise ValueError(
            f"{where}.effort_limits must have one entry per revolute joint"
            f" ({len(joints)}), got {len(limits)}"
        )
    for joint, limit in zip(joints, limits, strict=True):
        if not (math.isfinite(limit) and limit > 0.0):
            raise ValueError(
                f"{where}: joint {joint.name()} needs an effort limit > 0 N·m (set"
                f" effort_limits), got {limit}"
            )
        plant.AddJointActuator(f"{joint.name()}_actuator", joint, limit)


def model_effort_limits(package_map, url: str, joint_names) -> list[float]:
    """Each joint's effort limit (N·m) read from the model file: URDF
    ``<limit effort=...>``, SDF ``<axis><limit><effort>`` (pydrake's joints
    do not expose it); 0 where the file gives none."""
    path = Path(
        url.removeprefix("file://")
        if url.startswith("file://")
        else package_map.ResolveUrl(url)
    )
    root = ElementTree.parse(path).getroot()
    efforts = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            efforts[joint.get("name")] = float(limit.get("effort"))
        effort = joint.find("axis/limit/effort")
        if effort is not None:
            efforts[joint.get("name")] = float(effort.text)
    return [efforts.get(name, 0.0) for name in joint_names]
