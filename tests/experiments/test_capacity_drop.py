"""capacity-drop's own drop: --arm, --component, --from, --to, --at
(experiments/commands.py), defaults the paper's (arm 2's f_z, 40 -> 12 N
at 1 s)."""

import argparse
import json
import re

import numpy as np
import pytest

from coopdrake.experiments.commands import (
    UNTOUCHED_LIMITS,
    CapacityDrop,
    capacity_drop_limits,
    capacity_drop_of,
)
from coopdrake.experiments.settings import CaseScenario
from tests.commands import coopdrake


def flags(**given) -> argparse.Namespace:
    names = ("arm", "component", "start_value", "value", "at")
    return argparse.Namespace(**{name: given.get(name) for name in names})


def test_without_flags_the_drop_is_the_paper_s():
    assert capacity_drop_of(flags(), CaseScenario()) is None
    limits = capacity_drop_limits(2)
    assert limits.initial_limits[8] == 40.0 and limits.initial_limits[2] == 50.0
    (change,) = limits.limit_changes
    assert (change.arm, change.axis, change.value, change.start) == (
        2,
        "f_z",
        12.0,
        1.0,
    )


def test_each_flag_sets_its_part_and_leaves_the_rest_the_paper_s():
    base = CaseScenario()
    drop = capacity_drop_of(flags(arm="arm1", component="t_x", value=2.0), base)
    assert drop == CapacityDrop(arm=1, axis="t_x", start_value=None, value=2.0, at=1.0)
    limits = capacity_drop_limits(2, drop)
    np.testing.assert_array_equal(limits.initial_limits, UNTOUCHED_LIMITS * 2)
    (change,) = limits.limit_changes
    assert (change.arm, change.axis, change.value) == (1, "t_x", 2.0)
    # The second arm's f_z keeps the paper's 40 N start unless --from says.
    drop = capacity_drop_of(flags(value=8.0, at=0.0), base)
    assert (drop.arm, drop.start_value, drop.value, drop.at) == (2, 40.0, 8.0, 0.0)
    drop = capacity_drop_of(flags(start_value=30.0), base)
    assert capacity_drop_limits(2, drop).initial_limits[8] == 30.0


@pytest.mark.parametrize(
    "given, message",
    [
        ({"arm": "arm3"}, "--arm must name an arm of the scenario (arm1, arm2)"),
        ({"value": -1e-9}, "--to must be finite and >= 0, got -1e-09"),
        ({"start_value": float("inf")}, "--from must be finite and >= 0, got inf"),
        ({"at": float("nan")}, "--at must be finite and >= 0, got nan"),
    ],
)
def test_a_bad_flag_is_named(given, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        capacity_drop_of(flags(**given), CaseScenario())
    assert capacity_drop_of(flags(value=0.0, at=0.0), CaseScenario()).value == 0.0


def test_arm_1_s_own_drop_moves_the_load_to_arm_2(tmp_path):
    result = coopdrake(
        "capacity-drop", "--arm", "arm1", "--component", "f_z", "--to", "8",
        "--duration", "2", "--no-html", "--no-plots", "--out", tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((tmp_path / "summary.json").read_text())["cases"]
    f_z = [arm["desired"][2] for arm in case["arms"]]
    assert f_z[0] <= 1.05 * 8.0  # within (1 + eps) of the dropped limit
    assert f_z[1] >= 3.405 * 9.81 - 1.05 * 8.0 - 1e-6  # arm 2 takes the rest
    assert f_z[0] < 16.0 < f_z[1]  # not the even split
    assert "arm: 1" in case["scenario"] and "value: 8.0" in case["scenario"]
    bad = coopdrake("capacity-drop", "--arm", "left", "--out", tmp_path / "bad")
    assert bad.returncode == 2
    assert "--arm must name an arm of the scenario" in bad.stderr
