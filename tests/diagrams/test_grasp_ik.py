"""The grasp IK searches: q_nominal first, then seeded starts within the
joint limits; a failure reports the best miss over all starts and, beyond
the arm's reach, both distances (cooperative_plant.solve_grasp_configuration)."""

import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform

from coopdrake.diagrams.cooperative_plant import (
    GRASP_TOLERANCE,
    IK_RESTARTS,
    ik_starts,
    make_controller_plant,
    reach_sphere,
    solve_grasp_configuration,
)
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import Scenario, with_overrides
from coopdrake.experiments.settings import load_case_scenario

ROOT = Path(__file__).resolve().parents[2]
PANDAS = ROOT / "examples/scenarios/beam_two_pandas.yaml"
#: The Pandas closer in, the beam lower (a user's set-up), and the posture
#: whose single SNOPT start stopped 3.5 mm short.
CLOSER = {
    "arms.0.X_WA.translation": [-0.02, -0.41, 0.0],
    "arms.1.X_WA.translation": [-0.02, 0.41, 0.0],
    "X_WO.translation": [0.45, 0.0, 0.38],
}
LOCAL_MINIMUM = [0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8]


def grasp_target(scenario, index: int) -> RigidTransform:
    """X_WT of arm ``index``'s grasp: X_WO X_OG (the beam's grasp frames
    are at -+0.4 m along y, aligned with O)."""
    X_WO = scenario.X_WO.GetDeterministicValue()
    y = -0.4 if index == 0 else 0.4
    return X_WO @ RigidTransform([0.0, y, 0.0])


def meets_grasp(controller, q, X_WT_target) -> bool:
    context = controller.plant.CreateDefaultContext()
    controller.plant.SetPositions(context, q)
    X_WT = controller.tool_frame.CalcPoseInWorld(context)
    return X_WT.IsNearlyEqualTo(X_WT_target, 10 * GRASP_TOLERANCE)


def test_the_local_minimum_of_one_start_is_searched_past():
    every = {**CLOSER, "arms.0.q_nominal": LOCAL_MINIMUM}
    scenario = resolve_scenario(with_overrides(load_case_scenario(PANDAS), every))
    controller = make_controller_plant(scenario, 0)
    target = grasp_target(scenario, 0)
    q, position_error, angle_error = solve_grasp_configuration(
        controller, target, LOCAL_MINIMUM, "arms[arm1]"
    )
    assert max(position_error, angle_error) <= GRASP_TOLERANCE
    assert meets_grasp(controller, q, target)


def test_twenty_perturbed_postures_all_solve_within_joint_limits():
    scenario = resolve_scenario(with_overrides(load_case_scenario(PANDAS), CLOSER))
    controller = make_controller_plant(scenario, 0)
    lower = controller.plant.GetPositionLowerLimits()
    upper = controller.plant.GetPositionUpperLimits()
    target = grasp_target(scenario, 0)
    shipped = np.array(scenario.arms[0].q_nominal)
    generator = np.random.default_rng(20261222)
    for _ in range(20):
        q_nominal = shipped + generator.uniform(-0.3, 0.3, shipped.size)
        q, _, _ = solve_grasp_configuration(controller, target, q_nominal, "arm1")
        assert np.all(q >= lower) and np.all(q <= upper)
        assert meets_grasp(controller, q, target)


def test_the_starts_are_q_nominal_then_seeded_samples_within_the_limits():
    controller = make_controller_plant(resolve_scenario(Scenario()), 0)
    plant = controller.plant
    q_nominal = np.linspace(-0.3, 0.3, plant.num_positions())
    starts = list(ik_starts(plant, q_nominal))
    assert len(starts) == IK_RESTARTS + 1
    np.testing.assert_array_equal(starts[0], q_nominal)
    again = list(ik_starts(plant, q_nominal))
    for start, same in zip(starts[1:], again[1:], strict=True):
        np.testing.assert_array_equal(start, same)  # seeded: the same each run
        assert np.all(start >= plant.GetPositionLowerLimits())
        assert np.all(start <= plant.GetPositionUpperLimits())
    assert len({tuple(start) for start in starts}) == len(starts)


def test_a_grasp_beyond_reach_says_so_with_both_distances():
    scenario = resolve_scenario(Scenario())
    controller = make_controller_plant(scenario, 0)
    center, radius = reach_sphere(controller.plant, controller.tool_frame)
    direction = np.array([2.0, -1.0, 0.5]) / np.linalg.norm([2.0, -1.0, 0.5])
    target = RigidTransform(center + (radius + 0.55) * direction)
    with pytest.raises(ValueError) as raised:
        solve_grasp_configuration(
            controller, target, scenario.arms[0].q_nominal, "arms[arm1]"
        )
    message = str(raised.value)
    assert f"from {IK_RESTARTS + 1} starts" in message
    distances = re.search(
        r"the grasp is ([0-9.]+) m from its first joint, beyond its reach of"
        r" ([0-9.]+) m",
        message,
    )
    assert distances, message
    assert float(distances.group(1)) == pytest.approx(radius + 0.55, rel=5e-3)
    assert float(distances.group(2)) == pytest.approx(radius, rel=5e-3)
    miss = float(re.search(r"misses it by ([0-9.]+) m", message).group(1))
    assert 0.55 - 1e-3 <= miss  # no configuration can come closer


def test_the_reach_radius_bounds_every_configuration():
    controller = make_controller_plant(resolve_scenario(Scenario()), 1)
    plant, tool = controller.plant, controller.tool_frame
    center, radius = reach_sphere(plant, tool)
    context = plant.CreateDefaultContext()
    generator = np.random.default_rng(7)
    farthest = 0.0
    for _ in range(200):
        plant.SetPositions(
            context,
            generator.uniform(
                plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
            ),
        )
        p_WT = tool.CalcPoseInWorld(context).translation()
        farthest = max(farthest, float(np.linalg.norm(p_WT - center)))
    assert farthest <= radius
    assert farthest >= 0.7 * radius  # and it is not loose by far
