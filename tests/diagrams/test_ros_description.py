"""Robot descriptions as they ship: the ``world`` link and its joint, collision
meshes Drake cannot use, relative mesh paths and the parser's warnings
(diagrams/ros_description.py), on small URDFs written here."""

import logging
import re

import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from coopdrake.diagrams import ros_description
from coopdrake.diagrams.arm_model import add_arm
from coopdrake.diagrams.ros_description import (
    add_description,
    prepare_urdf,
    visible_mesh,
    warning_subject,
)
from coopdrake.diagrams.scenario import ArmConfig
from coopdrake.models import configure_parser
from tests.oracles import skew_rotation

#: The removed joint's origin: a turn that is not its own inverse.
ORIGIN_XYZ, ORIGIN_RPY = (0.1, -0.2, 0.05), (0.3, -0.7, 1.1)


def link(name: str, collision: str = "") -> str:
    return (
        f'<link name="{name}"><inertial><mass value="1"/><inertia ixx="0.01"'
        ' iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
        f"{collision}</link>"
    )


def mesh(filename: str, tag: str = "collision") -> str:
    return f'<{tag}><geometry><mesh filename="{filename}"/></geometry></{tag}>'


def joint(name, kind, parent, child, origin="", extra="") -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
        f'<child link="{child}"/>{origin}{extra}</joint>'
    )


def two_link_arm(tmp_path, *, world_joint: str | None = "fixed") -> str:
    """A URDF of base -> link1 (revolute, damping 3) -> tool (fixed), as ROS
    packages ship them: a ``world`` link fixed to the base at a skew origin,
    STL collision meshes on the base and link1, a relative OBJ visual, and
    a safety_controller tag Drake ignores."""
    (tmp_path / "meshes").mkdir(exist_ok=True)
    (tmp_path / "meshes/part.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    origin = (
        f'<origin xyz="{" ".join(map(str, ORIGIN_XYZ))}"'
        f' rpy="{" ".join(map(str, ORIGIN_RPY))}"/>'
    )
    parts = [
        link("base", mesh("package://nowhere/base.STL")),
        link(
            "link1",
            mesh("package://nowhere/link1.stl") + mesh("meshes/part.obj", "visual"),
        ),
        link("tool", mesh("meshes/part.obj")),
        joint(
            "joint1", "revolute", "base", "link1",
            extra='<axis xyz="0 0 1"/><limit effort="30" lower="-2" upper="2"'
            ' velocity="1"/><dynamics damping="3"/><safety_controller/>',
        ),
        joint("tool_joint", "fixed", "link1", "tool"),
    ]  # fmt: skip
    if world_joint is not None:
        parts += [
            '<link name="world"/>',
            joint("world_joint", world_joint, "world", "base", origin),
        ]
    path = tmp_path / "arm.urdf"
    path.write_text(f'<robot name="two_link">{"".join(parts)}</robot>')
    return str(path)


def test_the_world_link_and_joint_are_left_out_and_the_joint_s_origin_kept(tmp_path):
    prepared = prepare_urdf(two_link_arm(tmp_path))
    assert "world" not in re.findall(r'link="(\w+)"', prepared.text)
    assert 'name="world_joint"' not in prepared.text
    joint = prepared.world_joint
    assert (joint.name, joint.base_link) == ("world_joint", "base")
    expected = RigidTransform(RollPitchYaw(ORIGIN_RPY), ORIGIN_XYZ)
    assert joint.X_JB.IsNearlyEqualTo(expected, 1e-15)
    assert not joint.X_JB.IsNearlyEqualTo(expected.inverse(), 1e-3)


def test_unusable_collision_meshes_are_left_out_in_one_note(tmp_path):
    prepared = prepare_urdf(two_link_arm(tmp_path))
    assert ".stl" not in prepared.text.lower()  # .STL and .stl alike
    assert prepared.text.count("<collision>") == 1  # the tool's OBJ stays
    (note,) = prepared.notes
    assert "left out 2 collision meshes Drake cannot use (.stl)" in note
    # Relative mesh paths resolve as they would from the file.
    assert f'filename="file://{tmp_path}/meshes/part.obj"' in prepared.text


def test_a_point_contact_arm_keeps_the_collision_of_its_contact_links(tmp_path):
    prepared = prepare_urdf(two_link_arm(tmp_path), keep_collision_of=["link1"])
    assert "link1.stl" in prepared.text and "base.STL" not in prepared.text


def test_a_description_that_needs_no_edit_is_parsed_from_its_file(tmp_path):
    path = tmp_path / "plain.urdf"
    path.write_text(f'<robot name="plain">{link("base")}</robot>')
    assert prepare_urdf(str(path)).text is None


@pytest.mark.parametrize(
    "kind, message",
    [
        ("revolute", r"exactly one fixed joint .* 1 joint\(s\) \(revolute\)"),
        ("prismatic", r"exactly one fixed joint"),
    ],
)
def test_a_world_link_with_a_moving_joint_is_refused(tmp_path, kind, message):
    with pytest.raises(ValueError, match=message):
        prepare_urdf(two_link_arm(tmp_path, world_joint=kind))


def arm_config(path: str, **fields) -> ArmConfig:
    return ArmConfig(
        name="left", model=f"file://{path}", base_frame="base", tool_frame="tool",
        wrench_sensor_joint="tool_joint", add_actuators=True, q_nominal=[0.0],
        **fields,
    )  # fmt: skip


def test_the_base_is_welded_at_X_WA_times_the_removed_joint_s_origin(tmp_path):
    plant = MultibodyPlant(0.0)
    parser = configure_parser(Parser(plant))
    X_WA = RigidTransform(skew_rotation(0.9, [1.0, -2.0, 0.5]), [0.3, 0.4, -0.1])
    arm = arm_config(two_link_arm(tmp_path))
    add_arm(plant, parser, arm, X_WA, where="arms[left]", rename=True)
    plant.Finalize()
    X_WB = plant.GetFrameByName("base").CalcPoseInWorld(plant.CreateDefaultContext())
    X_JB = RigidTransform(RollPitchYaw(ORIGIN_RPY), ORIGIN_XYZ)
    assert X_WB.IsNearlyEqualTo(X_WA @ X_JB, 1e-14)
    assert not X_WB.IsNearlyEqualTo(X_JB @ X_WA, 1e-3)
    assert plant.num_positions() == 1  # the world joint is not a second weld


def test_a_base_frame_other_than_the_world_joint_s_child_is_refused(tmp_path):
    plant = MultibodyPlant(0.0)
    parser = configure_parser(Parser(plant))
    arm = arm_config(two_link_arm(tmp_path))
    arm.base_frame = "link1"
    message = (
        "arms[left].base_frame must be 'base', the link that "
        f"file://{tmp_path}/arm.urdf's 'world_joint' fixes to its world"
    )
    with pytest.raises(ValueError, match=re.escape(message)):
        add_arm(plant, parser, arm, RigidTransform(), where="arms[left]", rename=True)


def test_the_parser_s_warnings_are_one_line_per_file_kept_in_full(
    tmp_path, monkeypatch, caplog
):
    monkeypatch.setattr(ros_description, "PARSER_WARNINGS", {})
    path = two_link_arm(tmp_path)
    with caplog.at_level(logging.WARNING):
        for _ in range(3):  # a run parses each arm's file several times
            plant = MultibodyPlant(0.0)
            add_description(Parser(plant), f"file://{path}")
    (record,) = [r for r in caplog.records if r.name == "coopdrake.parsing"]
    assert not [r for r in caplog.records if r.name == "drake"]
    assert record.getMessage() == (
        "arm.urdf: left out 2 collision meshes Drake cannot use (.stl); a welded"
        " grasp needs none; Drake's parser ignored 1 x safety_controller"
    )
    (warning,) = ros_description.PARSER_WARNINGS[path]
    assert "safety_controller" in warning and "warning" in warning


@pytest.mark.parametrize(
    "warning, subject",
    [
        (
            "x.urdf:73: warning: The tag 'safety_controller' found as a child of"
            " 'joint' is currently unsupported and will be ignored.",
            "safety_controller",
        ),
        (
            "A joint has specified a non-zero value for the 'friction' attribute"
            " of a joint/dynamics tag.",
            "friction",
        ),
        (
            "A 'actuator' element contains a mechanicalReduction element with a"
            " value '100' other than the default of 1.",
            "mechanicalReduction",
        ),
        ("Something else entirely.", "other"),
    ],
)
def test_each_warning_is_named_by_what_drake_ignored(warning, subject):
    assert warning_subject(warning) == subject


def test_joint_damping_reaches_the_plant_as_the_file_gives_it(tmp_path):
    plant = MultibodyPlant(0.0)
    instance, _ = add_description(
        configure_parser(Parser(plant)), f"file://{two_link_arm(tmp_path)}"
    )
    plant.Finalize()
    (damping,) = plant.GetJointByName("joint1", instance).default_damping_vector()
    assert damping == 3.0


STL = """solid t
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 1 0 0
vertex 0 1 0
endloop
endfacet
endsolid t
"""


def test_a_visual_stl_becomes_an_obj_kept_by_its_content(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    first, second = tmp_path / "a.stl", tmp_path / "b.STL"
    first.write_text(STL)
    second.write_text(STL)
    converted = visible_mesh(str(first))
    assert converted.startswith(str(tmp_path / "cache/coopdrake/meshes/"))
    assert converted.endswith(".obj") and visible_mesh(str(second)) == converted
    text = open(converted).read()
    assert text.count("\nv ") == 3 and text.count("\nf ") == 1
    first.write_text(STL.replace("vertex 0 1 0", "vertex 0 2 0"))  # edited
    assert visible_mesh(str(first)) != converted


def test_visual_meshes_meshcat_cannot_show_point_at_their_obj(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    (tmp_path / "part.stl").write_text(STL)
    visual = mesh(f"file://{tmp_path}/part.stl", "visual")
    unresolved = mesh("package://nowhere/other.stl", "visual")
    shown = mesh("package://nowhere/shown.dae", "visual")
    path = tmp_path / "visual.urdf"
    path.write_text(
        f'<robot name="v">{link("base", visual + unresolved + shown)}</robot>'
    )
    prepared = prepare_urdf(str(path), resolve=lambda url: (_ for _ in ()).throw(
        RuntimeError(url)
    ))  # fmt: skip
    obj = re.search(r'filename="file://([^"]+\.obj)"', prepared.text).group(1)
    assert obj == visible_mesh(str(tmp_path / "part.stl"))
    assert "package://nowhere/other.stl" in prepared.text  # no package: kept
    assert "package://nowhere/shown.dae" in prepared.text  # Meshcat shows DAE
    assert prepared.notes == [
        "1 visual meshes Meshcat cannot show stay out of the replay (their"
        " package is unknown, or trimesh is not installed: coopdrake[robots])"
    ]
