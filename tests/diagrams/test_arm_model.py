"""An arm as ``add_arm`` adds it: the tool frame at X_FT in F, and a joint
welded at its default position, both away from every symmetry (a skew axis,
an irrational angle, a default far from zero)."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from coopdrake.diagrams.arm_model import (
    NAMES_SHOWN,
    add_arm,
    shown_names,
    weld_at_default,
)
from coopdrake.diagrams.scenario import ArmConfig
from coopdrake.models import configure_parser, model_url


def skew_pose(angle: float, axis, p) -> RigidTransform:
    """A pose whose rotation is not its own inverse and aligns no axes."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return RigidTransform(RotationMatrix(AngleAxis(angle, axis)), p)


def test_the_tool_frame_is_x_ft_in_the_model_s_frame():
    X_FT = skew_pose(0.7, [1, 2, 3], [0.012, -0.031, 0.045])
    plant = MultibodyPlant(0.0)
    arm = ArmConfig(model=model_url("arm7_light.sdf"), X_FT=Transform(X_FT))
    X_WA = skew_pose(-0.4, [0.2, -0.1, 1], [0.1, -0.5, 0.03])
    model = add_arm(
        plant, configure_parser(Parser(plant)), arm, X_WA, where="arms[0]",
        rename=True,
    )  # fmt: skip
    with pytest.raises(dataclasses.FrozenInstanceError):  # its parts stay found
        model.tool_frame = plant.world_frame()
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, [0.3, -0.5, 0.9, -1.2, 0.4, 0.8, -0.6])
    F = plant.GetFrameByName(arm.tool_frame)
    X_FT_built = model.tool_frame.CalcPose(context, F)
    assert X_FT_built.IsNearlyEqualTo(X_FT, 1e-14)
    # T in the world: the arm's base, the joints, F, then X_FT, in that order.
    X_WT = model.tool_frame.CalcPoseInWorld(context)
    assert X_WT.IsNearlyEqualTo(F.CalcPoseInWorld(context) @ X_FT, 1e-12)
    assert not X_WT.IsNearlyEqualTo(F.CalcPoseInWorld(context) @ X_FT.inverse(), 1e-3)


PANDA = (
    "package://example-robot-data/robots/panda_description/urdf/panda_collision.urdf"
)
ARM7 = model_url("arm7.sdf")


@pytest.mark.parametrize(
    "url, base, joint_name, default, body",
    [
        (ARM7, "link0", "joint4", 0.9, "link7"),  # axis (0, -1, 0)
        (ARM7, "link0", "joint6", -1.3, "link7"),
        (PANDA, "panda_link0", "panda_finger_joint1", 0.031, "panda_leftfinger"),
    ],
)
def test_a_joint_is_welded_at_its_default_position_with_its_sign(
    url, base, joint_name, default, body
):
    def in_world(weld: bool, default) -> RigidTransform:
        plant = MultibodyPlant(0.0)
        configure_parser(Parser(plant)).AddModels(url=url)
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base))
        joint = plant.GetJointByName(joint_name)
        joint.set_default_positions([default])
        if weld:  # a moving joint: its actuator goes first
            if plant.HasJointActuatorNamed(joint_name):
                plant.RemoveJointActuator(plant.GetJointActuatorByName(joint_name))
            weld_at_default(plant, joint)
        plant.Finalize()
        context = plant.CreateDefaultContext()
        return plant.GetBodyByName(body).EvalPoseInWorld(context)

    # Oracle: the same model with the joint free, set to its default.
    welded = in_world(True, default)
    assert welded.IsNearlyEqualTo(in_world(False, default), 1e-12)
    assert not welded.IsNearlyEqualTo(in_world(False, 0.0), 1e-3)


def test_an_error_shows_every_name_up_to_the_limit_then_the_ends():
    names = [f"link{k}" for k in range(NAMES_SHOWN + 1)]
    assert NAMES_SHOWN == 6
    assert shown_names(names[:-1]) == "link0, link1, link2, link3, link4, link5"
    assert shown_names(names[:3]) == "link0, link1, link2"  # fewer: all too
    assert shown_names(names) == "link0, link1, link2 ... link5, link6"


def test_an_arm_s_actuators_are_its_own_not_another_arm_s(tmp_path):
    # A plant with an actuated arm7, then a bare copy of it: the second arm
    # has no actuators of its own, whatever the first one has.
    from tests.diagrams.test_own_arm import arm7_without_actuators

    plant = MultibodyPlant(0.0)
    parser = configure_parser(Parser(plant))
    first = ArmConfig(name="left")
    add_arm(plant, parser, first, RigidTransform(), where="arms[left]", rename=True)
    bare = ArmConfig(name="right", model=arm7_without_actuators(tmp_path).as_uri())
    X_WA = RigidTransform([0.0, 1.0, 0.0])
    with pytest.raises(
        ValueError, match=r"^arms\[right\]: model arm7 has no actuators"
    ):
        add_arm(plant, parser, bare, X_WA, where="arms[right]", rename=True)
