"""Any arm, named by its frames: a renamed arm7, two Franka Pandas from
example-robot-data, and the names a scenario can get wrong."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import with_overrides
from coopdrake.experiments.runner import simulate_case
from coopdrake.experiments.settings import load_case_scenario
from coopdrake.models import PACKAGE_XML
from coopdrake.systems.static_allocation import allocate_wrench
from coopdrake.systems.wrench_convention import rotated_to_drake_order
from tests.cases import planned
from tests.commands import coopdrake

ROOT = Path(__file__).resolve().parents[2]
BEAM = ROOT / "examples/scenarios/sec_v_beam.yaml"
PANDAS = ROOT / "examples/scenarios/beam_two_pandas.yaml"
NOT_COMPARED = {"scenario", "wall_seconds", "real_time_factor", "q0"}


def renamed_arm7(folder: Path) -> Path:
    """arm7.sdf with every link, joint, frame and the model renamed."""
    text = (PACKAGE_XML.parent / "arm7.sdf").read_text()
    names = set(re.findall(r'name="([^"]+)"', text))
    for name in sorted(names, key=len, reverse=True):
        text = re.sub(rf"(?<![\w]){re.escape(name)}(?![\w])", f"my_{name}", text)
    path = folder / "renamed_arm7.sdf"
    path.write_text(text)
    return path


def numbers(summary: dict, path: str = "") -> dict:
    """Every number of a summary by its path."""
    if isinstance(summary, dict):
        return {
            key: value
            for name, child in summary.items()
            if name not in NOT_COMPARED
            for key, value in numbers(child, f"{path}/{name}").items()
        }
    if isinstance(summary, list):
        return {
            key: value
            for index, child in enumerate(summary)
            for key, value in numbers(child, f"{path}[{index}]").items()
        }
    is_number = isinstance(summary, int | float) and not isinstance(summary, bool)
    return {path: summary} if is_number else {}


def test_an_arm_with_every_name_changed_gives_the_same_numbers(tmp_path):
    model = renamed_arm7(tmp_path).as_uri()
    assert "link0" not in Path(model.removeprefix("file://")).read_text().replace(
        "my_link0", ""
    )
    base = load_case_scenario(BEAM)
    overrides = {"duration": 0.5, "beta": [0.7, 0.3], "lam": [1.0, 0.0]}
    for field, name in (
        ("model", model),
        ("base_frame", "my_link0"),
        ("tool_frame", "my_tool"),
        ("wrench_sensor_joint", "my_ft_sensor"),
    ):
        overrides[f"arms.0.{field}"] = name
    renamed = with_overrides(base, overrides)
    original = with_overrides(
        base, {k: overrides[k] for k in ("duration", "beta", "lam")}
    )
    _, first = simulate_case(planned(original), name="case")
    _, second = simulate_case(planned(renamed), name="case")
    a, b = numbers(first.summary), numbers(second.summary)
    assert a.keys() == b.keys()
    for key in a:
        assert b[key] == pytest.approx(a[key], rel=1e-12, abs=1e-15), key
    # q0 is recorded by the model's own joint names.
    (renamed_q0, same_q0) = (second.summary["q0"]["arm1"], first.summary["q0"]["arm1"])
    assert all(name.startswith("my_") for name in renamed_q0)
    np.testing.assert_allclose(list(renamed_q0.values()), list(same_q0.values()))


@pytest.fixture(scope="module")
def pandas_hold_beam(tmp_path_factory):
    out = tmp_path_factory.mktemp("pandas")
    result = coopdrake(
        "hold-beam", "--scenario", PANDAS, "--no-html", "--no-plots", "--out", out
    )
    return result, json.loads((out / "summary.json").read_text())


def test_two_pandas_hold_the_beam_in_the_three_sec_v_cases(pandas_hold_beam):
    result, summary = pandas_hold_beam
    assert result.returncode == 0, result.stderr
    assert len(summary["cases"]) == 3 and summary["passed"]
    p_OGs_O = [[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]]
    F_O = [0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0]
    for case in summary["cases"]:
        # The allocation depends on the object and the grasps alone.
        h = allocate_wrench(F_O, p_OGs_O, case["beta"], case["lam"]).reshape(2, 6)
        for arm, expected in zip(case["arms"], h, strict=True):
            np.testing.assert_allclose(arm["desired"], expected, atol=1e-9)
            error = np.abs(np.subtract(arm["measured"], arm["desired"]))
            assert error[:3].max() <= 0.5 and error[3:].max() <= 0.05
        assert case["object_position_error_m"] <= 0.002


def test_two_pandas_carry_the_beam(tmp_path):
    result = coopdrake(
        "carry-beam", "--scenario", PANDAS, "--duration", "4", "--no-html",
        "--no-plots", "--out", tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((tmp_path / "summary.json").read_text())["cases"]
    assert case["object_position_error_m"] <= 0.002


def test_a_panda_s_limits_follow_the_per_axis_rule_on_its_own_jacobian():
    scenario = with_overrides(
        load_case_scenario(PANDAS),
        {
            "duration": 0.05,
            "log_period": 0.005,
            "dynamic_allocation": {"limits": "configuration"},
        },
    )
    stack, result = simulate_case(planned(scenario), name="limits")
    arm = stack.cooperative.arms[1]
    plant, tool = arm.controller_plant, arm.controller_tool_frame
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, arm.q0)
    world = plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, tool, np.zeros(3), world, world
    )
    tau_max = np.array([87.0] * 4 + [12.0] * 3)  # panda_collision.urdf
    R_WO = stack.cooperative.X_WO.rotation().matrix()
    # Errata item 4: hbar_k = min_j (tau_max_j - |tau_g_j|) / |J_kj| for the
    # unit wrench of axis k (at T, in O), the effort the arm's weight leaves.
    left = tau_max - np.abs(plant.CalcGravityGeneralizedForces(context))
    assert left.min() > 0.0 and left[1] < tau_max[1] - 1.0  # the shoulder lifts
    expected = []
    for axis in range(6):
        unit = np.zeros(6)
        unit[axis] = 1.0
        torques = np.abs(J.T @ rotated_to_drake_order(R_WO, unit))
        expected.append(np.min(left[torques > 0] / torques[torques > 0]))
    # Franka's rated 3 kg caps each force component (payload_kg).
    rated = 3.0 * np.linalg.norm(plant.gravity_field().gravity_vector())
    expected[:3] = np.minimum(expected[:3], rated)
    assert expected[2] == rated
    logged = result.log["wrench_limits"][0, 6:12]
    np.testing.assert_allclose(logged, expected, rtol=1e-9)


def test_the_capacity_drop_runs_on_the_pandas(tmp_path):
    scenario = planned(load_case_scenario(PANDAS), "capacity-drop", {"duration": 2.0})
    _, result = simulate_case(scenario, name="drop")
    assert result.summary["passed"], result.summary["checks"]
    # The arm7 stack's 2 s capacity drop (tests/data): the same allocation.
    pinned = json.loads((ROOT / "tests/data/pinned_summaries.json").read_text())
    (arm7,) = pinned["capacity-drop"]
    for panda, arm in zip(result.summary["arms"], arm7["arms"], strict=True):
        np.testing.assert_allclose(panda["desired"], arm["desired"], rtol=1e-9)
        np.testing.assert_allclose(panda["measured"], panda["desired"], atol=0.05)


@pytest.mark.parametrize(
    "change, message",
    [
        (
            {"arms.0.tool_frame": "flange"},
            "arms[arm1].tool_frame: model panda has no frame 'flange' (frames:"
            " panda_link0, panda_link1, panda_link2 ...",
        ),
        (
            {"arms.1.base_frame": "base"},
            "arms[arm2].base_frame: model panda has no frame",
        ),
        ({"arms.0.add_actuators": False}, "arms[arm1]: model panda has no actuators"),
        (
            {"arms.0.weld_joints": ["panda_finger_joint3"]},
            "arms[arm1].weld_joints: model panda has no joint 'panda_finger_joint3'",
        ),
        (
            {"arms.1.wrench_sensor_joint": "wrist"},
            "arms[arm2].wrench_sensor_joint: model panda has no joint 'wrist'",
        ),
    ],
)
def test_a_name_the_model_lacks_exits_2_in_one_line(tmp_path, change, message):
    scenario = with_overrides(load_case_scenario(PANDAS), change)
    with pytest.raises(ValueError, match=re.escape(message)) as raised:
        resolve_scenario(scenario)
    assert "\n" not in str(raised.value)
    path = tmp_path / "bad.yaml"
    from coopdrake.diagrams.scenario import scenario_to_yaml

    path.write_text(scenario_to_yaml(scenario))
    result = coopdrake("hold", "--scenario", path, "--out", tmp_path / "out")
    assert result.returncode == 2
    (line,) = [line for line in result.stderr.splitlines() if "error" in line]
    assert message in line


def arm7_without_actuators(folder: Path, effort: str = "0") -> Path:
    """arm7.sdf with every effort limit set to ``effort`` (0: Drake adds no
    actuator; none: actuators without a limit)."""
    text = (PACKAGE_XML.parent / "arm7.sdf").read_text()
    text = re.sub(r"<effort>[^<]*</effort>", f"<effort>{effort}</effort>", text)
    if effort == "none":
        text = re.sub(r"<effort>[^<]*</effort>", "", text)
    path = folder / f"arm7_effort_{effort}.sdf"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "changes, message",
    [
        ({}, "arms[arm1]: model arm7 has no actuators"),
        # The second arm bare: the first arm's actuators are not its own.
        ({"second_arm": True}, "arms[arm2]: model arm7 has no actuators"),
        ({"arms.0.add_actuators": True}, "needs an effort limit > 0 N·m"),
        (
            {"arms.0.add_actuators": True, "arms.0.effort_limits": [1.0] * 6},
            "effort_limits must have one entry per revolute joint (7), got 6",
        ),
        (
            {"arms.0.add_actuators": True, "arms.0.effort_limits": [1.0] * 8},
            "effort_limits must have one entry per revolute joint (7), got 8",
        ),
        (
            {"arms.0.add_actuators": True, "file_effort": "-3"},
            "joint joint1 needs an effort limit > 0 N·m (set effort_limits), got -3.0",
        ),
        ({"arms.0.object_contact_bodies": ["palm"]}, "has no body 'palm'"),
        (
            {"unlimited": True},
            "arms[arm1]: joint joint1 of model arm7 has no effort limit",
        ),
    ],
)
def test_actuators_and_contact_bodies_are_checked(tmp_path, changes, message):
    changes = dict(changes)
    effort = "none" if changes.pop("unlimited", False) else "0"
    effort = changes.pop("file_effort", effort)  # a model file's own limits
    bare = "arms.1.model" if changes.pop("second_arm", False) else "arms.0.model"
    overrides = {bare: arm7_without_actuators(tmp_path, effort).as_uri()}
    overrides |= changes
    if "arms.0.object_contact_bodies" in changes:
        overrides.pop(bare)
    scenario = with_overrides(load_case_scenario(BEAM), overrides)
    with pytest.raises(ValueError, match=re.escape(message)):
        resolve_scenario(scenario)


def test_a_model_file_s_small_positive_effort_is_taken(tmp_path):
    # > 0 N·m is the rule: 0.5 N·m (below 1) actuates the arm.
    scenario = with_overrides(
        load_case_scenario(BEAM),
        {
            "arms.0.model": arm7_without_actuators(tmp_path, "0.5").as_uri(),
            "arms.0.add_actuators": True,
        },
    )
    resolved = resolve_scenario(scenario)
    assert resolved.arms[0].add_actuators


def test_effort_limits_given_in_the_scenario_actuate_a_bare_model(tmp_path):
    limits = [320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0]
    scenario = with_overrides(
        load_case_scenario(BEAM),
        {
            "arms.0.model": arm7_without_actuators(tmp_path).as_uri(),
            "arms.0.add_actuators": True,
            "arms.0.effort_limits": limits,
            "arms.0.object_contact_bodies": ["ft_tool"],
            "duration": 0.3,
        },
    )
    stack, result = simulate_case(planned(scenario), name="bare")
    plant = stack.cooperative.arms[0].controller_plant
    np.testing.assert_array_equal(plant.GetEffortUpperLimits(), limits)
    assert result.summary["passed"], result.summary["checks"]


def test_an_sdf_s_effort_limits_are_read_from_the_file():
    from pydrake.multibody.parsing import PackageMap

    from coopdrake.diagrams.arm_model import model_effort_limits
    from coopdrake.models import configure_package_map, model_url

    limits = model_effort_limits(
        configure_package_map(PackageMap()),
        model_url("arm7.sdf"),
        [f"joint{j}" for j in range(1, 8)] + ["no_such_joint"],
    )
    assert limits == [320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0, 0.0]
