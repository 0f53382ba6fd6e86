"""squeeze-box's resultants checked before simulating, and the paper's
shares with the object turned (Sec. 4 steps 2-4, errata item C6)."""

import dataclasses
import json

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix

from coopdrake.diagrams.contact_planning import CARRY_SAMPLES
from coopdrake.diagrams.scenario import CarryConfig, scenario_to_yaml
from coopdrake.experiments.commands import ContactOptions, squeeze_box_scenario
from coopdrake.experiments.settings import CaseScenario, load_case_scenario
from tests.commands import coopdrake

#: object_a.sdf: 0.3 kg, share point 0.05 m from O with equal shares.
OBJECT_A = ("--object", "object_a", "--mu", "1.8", "--moving-forces", "paper_shares")


def squeeze(tmp_path, *arguments):
    result = coopdrake(
        "squeeze-box", *arguments, "--out", tmp_path, "--no-html", "--no-plots"
    )
    summary_path = tmp_path / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    return result, summary


def test_paper_shares_on_object_a_exit_2_naming_the_time_and_the_turns(tmp_path):
    result, summary = squeeze(tmp_path, *OBJECT_A)
    assert result.returncode == 2 and summary is None
    line = result.stderr.strip()
    assert line.count("\n") == 0
    unbalanced = 0.3 * 9.81 * 0.05  # m g |p|, N·m
    assert "at t = 0 s the paper's moving forces (shares 0.5, 0.5) leave" in line
    assert f"leave {unbalanced:.3g} N·m of the object wrench unbalanced" in line
    assert (
        "turning it by 90 degrees about (1, 0, 0) in W or by 90 degrees about"
        " (-1, 0, 0) in W balances them (--reorient)"
    ) in line


def test_a_lift_out_of_the_contacts_plane_exits_2_when_the_carry_starts(tmp_path):
    # The box's contacts lie on a line along y, 0.03 m above O: at rest the
    # weight is in their plane with O, but a carry along x is not, and two
    # point contacts apply no moment about the line through them.
    base = squeeze_box_scenario(CaseScenario(), ContactOptions())
    sideways = dataclasses.replace(
        base, carry=CarryConfig([0.1, 0.0, 0.1], start=1.0, duration=2.0)
    )
    path = tmp_path / "sideways.yaml"
    path.write_text(scenario_to_yaml(sideways))
    assert load_case_scenario(path).carry.displacement == [0.1, 0.0, 0.1]
    result, summary = squeeze(tmp_path / "out", "--scenario", path)
    assert result.returncode == 2 and summary is None
    line = result.stderr.strip()
    # s'' = 0 at the carry's start: the first sample that moves sideways.
    first = 1.0 + 2.0 / (CARRY_SAMPLES - 1)
    assert line.count("\n") == 0
    assert f"at t = {first:.4g} s no contact forces on box can apply" in line
    assert "are the contacts, the center of mass and the lift in one plane?" in line


def test_reorient_carries_object_a_turned(tmp_path):
    result, summary = squeeze(tmp_path, *OBJECT_A, "--reorient")
    assert result.returncode in (0, 1), result.stderr
    (case,) = summary["cases"]
    turned = load_case_scenario(data=case["scenario"])
    R_WO = turned.X_WO.GetDeterministicValue().rotation().matrix()
    # The tie of +-90 degrees about x: +90 puts arm 2's contact 0.2 m above
    # O, out of its reach; -90 is reached.
    np.testing.assert_allclose(
        R_WO, RotationMatrix.MakeXRotation(-np.pi / 2).matrix(), atol=1e-12
    )
    assert RollPitchYaw(RotationMatrix(R_WO)).vector()[0] == pytest.approx(-np.pi / 2)
    assert case["max_slip_m"] <= turned.contact.slip_limit_m
    assert case["object_position_error_m"] <= 0.01


@pytest.mark.parametrize(
    "arguments, message",
    [
        (
            # Turned, the contact line is vertical: contact 2's normal is 30
            # degrees off it, so mu < tan 30 = 0.577 admits no squeeze.
            ["--object", "object_a", "--mu", "0.5", "--moving-forces", "paper_shares"],
            "--reorient: turned by 90 degrees about (1, 0, 0) in W, object_a cannot be"
            " held at t = 0 s with allocator mu 0.5",
        ),
        (["--object", "object_a"], "contact.reorient needs contact.moving_forces"),
    ],
)
def test_reorient_says_why_it_cannot(tmp_path, arguments, message):
    result, summary = squeeze(tmp_path, *arguments, "--reorient")
    assert result.returncode == 2 and summary is None
    assert message in result.stderr and result.stderr.strip().count("\n") == 0


def test_an_object_held_off_its_plane_exits_2_at_rest(tmp_path):
    # The box's contact line moved 0.03 m along x: it, the center of mass
    # and the vertical lift are not in one plane, so the weight has a moment
    # about the line that no two point contacts apply.
    from coopdrake.models import PACKAGE_XML

    box = (PACKAGE_XML.parent / "box.sdf").read_text()
    moved = box.replace('"box">0 -0.15 0.03', '"box">0.03 -0.15 0.03')
    moved = moved.replace('"box">0 0.15 0.03', '"box">0.03 0.15 0.03')
    assert moved.count("0.03 -0.15 0.03") == 1 and moved.count("0.03 0.15 0.03") == 1
    (tmp_path / "box_off_plane.sdf").write_text(moved)
    base = squeeze_box_scenario(CaseScenario(), ContactOptions())
    off = dataclasses.replace(base, object_model="box_off_plane.sdf")
    (tmp_path / "off.yaml").write_text(scenario_to_yaml(off))
    result, summary = squeeze(tmp_path / "out", "--scenario", tmp_path / "off.yaml")
    assert result.returncode == 2 and summary is None
    line = result.stderr.strip()
    assert line.count("\n") == 0
    assert "at t = 0 s no contact forces on box_off_plane can apply" in line
