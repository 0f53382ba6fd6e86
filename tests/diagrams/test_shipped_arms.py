"""Arms whose descriptions no one here wrote, read unmodified from the
installed example-robot-data: two UFactory xArm7 (a ``world`` link, STL
meshes, joint damping) and two 6-DoF UR5 (a ``world`` link, STL collision
and DAE visual meshes) hold and carry the Sec. V beam
(examples/scenarios/beam_two_xarm7.yaml, beam_two_ur5.yaml)."""

import base64
import re
from pathlib import Path

import msgpack
import numpy as np
import pytest

from coopdrake.diagrams.cooperative_plant import make_controller_plant
from coopdrake.diagrams.errors import believed_joint_damping
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import with_overrides
from coopdrake.diagrams.visualization import start_meshcat, write_replay
from coopdrake.experiments.runner import simulate_case
from coopdrake.experiments.settings import load_case_scenario
from coopdrake.models import robot_data_folder
from coopdrake.systems.controller_plant import joint_damping
from tests.cases import planned, planned_cases

ROOT = Path(__file__).resolve().parents[2]
XARM7 = ROOT / "examples/scenarios/beam_two_xarm7.yaml"
UR5 = ROOT / "examples/scenarios/beam_two_ur5.yaml"
#: The Sec. V cases' desired f_z (N) per arm, from the paper's table.
SEC_V_F_Z = [(16.702, 16.702), (22.591, 10.812), (23.382, 10.021)]
JOINTS = {
    XARM7: [f"joint{i}" for i in range(1, 8)],
    UR5: [
        "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
        "wrist_1_joint", "wrist_2_joint", "wrist_3_joint",
    ],
}  # fmt: skip


@pytest.fixture(scope="module", params=[XARM7, UR5], ids=["xarm7", "ur5"])
def hold_beam(request):
    cases = planned_cases(
        load_case_scenario(request.param), "hold-beam", {"duration": 1.0}
    )
    return request.param, [
        simulate_case(scenario, name=name) for name, scenario in cases
    ]


def test_each_pair_holds_the_beam_in_the_three_sec_v_cases(hold_beam):
    _, runs = hold_beam
    assert len(runs) == 3
    for (_, result), expected in zip(runs, SEC_V_F_Z, strict=True):
        summary = result.summary
        assert summary["passed"], summary["checks"]
        for arm, f_z in zip(summary["arms"], expected, strict=True):
            assert arm["desired"][2] == pytest.approx(f_z, abs=5e-4)
            assert arm["measured"][2] == pytest.approx(f_z, abs=0.5)


def test_q0_and_the_log_columns_carry_the_model_s_joint_names(hold_beam):
    path, runs = hold_beam
    stack, result = runs[0]
    for index, arm in enumerate(stack.cooperative.arms):
        q0 = result.summary["q0"][arm.name]
        assert list(q0) == JOINTS[path]
        np.testing.assert_array_equal(list(q0.values()), arm.q0)
        plant = arm.controller_plant
        assert np.all(arm.q0 >= plant.GetPositionLowerLimits())
        assert np.all(arm.q0 <= plant.GetPositionUpperLimits())
        columns = stack.signal_columns()[f"{arm.name}.joint_torques"]
        assert columns == [f"tau {joint} (N·m)" for joint in JOINTS[path]]
        assert index == 0 or q0 != result.summary["q0"]["arm1"]  # mirrored


def test_the_xarm7_s_damping_is_the_file_s_and_compensated():
    scenario = resolve_scenario(load_case_scenario(XARM7))
    plant = make_controller_plant(scenario, 0).plant
    np.testing.assert_array_equal(joint_damping(plant), [10, 10, 5, 5, 5, 2, 2])


def undamped_copy(tmp_path) -> str:
    """xarm7.urdf with every joint's damping zeroed, in tmp_path."""
    shipped = robot_data_folder() / "robots/xarm_description/urdf/xarm7.urdf"
    text = re.sub(r'damping="[0-9.]+"', 'damping="0"', shipped.read_text())
    path = tmp_path / "xarm7_undamped.urdf"
    path.write_text(text)
    return f"file://{path}"


def carry_error(overrides: dict) -> float:
    """The xArm7 carry's tracking error (m): the beam lifted and moved
    0.2 m each way in 1.5 s, with ``overrides``."""
    every = {"duration": 2.3, "carry.duration": 1.5, **overrides}
    _, result = simulate_case(
        planned(load_case_scenario(XARM7), "carry-beam", every), name="carry"
    )
    return result.summary["object_position_error_m"]


def test_the_xarm7_carries_as_well_as_without_damping(tmp_path):
    model = undamped_copy(tmp_path)
    undamped = carry_error({"arms.0.model": model, "arms.1.model": model})
    # Uncompensated, the damping lags the carry by 20x (8.3 mm against 0.40
    # mm on the 3 s carry-beam).
    assert carry_error({}) <= 2.0 * undamped


def test_a_believed_damping_error_scales_each_arm_s_compensation():
    every = {
        "errors.arms": [
            {"joint_damping": 0.2},
            {"joint_damping": -1.0},  # at the edge: none believed
        ]
    }
    scenario = resolve_scenario(with_overrides(load_case_scenario(XARM7), every))
    shipped = np.array([10.0, 10.0, 5.0, 5.0, 5.0, 2.0, 2.0])
    plants = [make_controller_plant(scenario, index).plant for index in (0, 1)]
    np.testing.assert_allclose(
        believed_joint_damping(scenario, 0, plants[0]), 1.2 * shipped, rtol=1e-15
    )
    assert believed_joint_damping(scenario, 1, plants[1]) is None
    scenario.impedance.compensate_joint_damping = False
    assert believed_joint_damping(scenario, 0, plants[0]) is None
    every["errors.arms"][1] = {"joint_damping": -1.0 - 1e-9}
    message = "errors.arms[arm2].joint_damping must be finite and >= -1"
    with pytest.raises(ValueError, match=re.escape(message)):
        resolve_scenario(with_overrides(load_case_scenario(XARM7), every))


def test_an_arm_of_fewer_than_six_joints_exits_2_at_planning():
    welded = {"arms.1.weld_joints": ["joint6", "joint7"]}
    scenario = with_overrides(load_case_scenario(XARM7), welded)
    message = "arms[arm2].model: package://example-robot-data/robots/xarm_description"
    with pytest.raises(ValueError, match=re.escape(message)) as raised:
        resolve_scenario(scenario)
    assert "has 5 moving joints once welded (weld_joints); an arm needs at" in str(
        raised.value
    )
    one_welded = with_overrides(
        load_case_scenario(XARM7),
        {"arms.1.weld_joints": ["joint7"], "arms.1.q_nominal": [0.0] * 6},
    )
    resolve_scenario(one_welded)  # six: an arm


def replay_objects(html: str) -> list[str]:
    """The path of every object a Meshcat replay (StaticHtml) sets: its
    commands are msgpack messages in base64 data URLs."""
    paths = []
    for encoded in re.findall(r"data:application/octet-binary;base64,([^\"]+)", html):
        command = msgpack.unpackb(base64.b64decode(encoded), strict_map_key=False)
        if command.get("type") == "set_object":
            paths.append(command["path"])
    return paths


def test_the_xarm7_replay_shows_every_mesh_of_both_arms(tmp_path):
    every = {"duration": 0.05, "log_period": 0.005}
    scenario = planned(load_case_scenario(XARM7), "hold", every)
    meshcat = start_meshcat()
    stack, _ = simulate_case(scenario, name="replay", meshcat=meshcat)
    html = write_replay(stack.visualizer, meshcat, tmp_path / "r.html").read_text()
    objects = replay_objects(html)
    inspector = stack.cooperative.scene_graph.model_inspector()
    for arm in stack.cooperative.arms:
        plant = stack.cooperative.plant
        meshes = [
            geometry
            for body in plant.GetBodyIndices(arm.model_instance)
            for geometry in plant.GetVisualGeometriesForBody(plant.get_body(body))
            if inspector.GetIllustrationProperties(geometry) is not None
        ]
        shown = [
            path
            for path in objects
            if path.startswith(f"/drake/visualizer/{arm.name}/")
        ]
        assert len(meshes) == 8 and len(shown) == len(meshes), (arm.name, shown)


def test_the_ur5_pair_carries_the_beam():
    every = {"duration": 2.3, "carry.duration": 1.5}
    _, result = simulate_case(
        planned(load_case_scenario(UR5), "carry-beam", every), name="carry"
    )
    summary = result.summary
    assert summary["passed"], summary["checks"]
    assert summary["object_position_error_m"] <= 0.005


def test_an_ideal_dynamic_hold_on_configuration_limits_passes_its_checks():
    # The xArm7s' configuration limits drift while the arms settle, and phi
    # with them: its raw rise failed lyapunov_rise (2.2e-7 against 1e-9).
    text = XARM7.read_text() + "allocation: !DynamicNullSpace {}\n"
    scenario = planned(load_case_scenario(data=text), "hold", {"duration": 1.0})
    _, result = simulate_case(scenario, name="hold")
    summary = result.summary
    assert summary["passed"], summary["checks"]
    limits = result.log["wrench_limits"]
    assert np.abs(np.diff(limits, axis=0)).max() > 0.0  # they do drift
    assert summary["checks"]["lyapunov_rise"]["value"] <= 1e-9
