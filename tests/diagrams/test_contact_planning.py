"""Planning a point-contact carry: the resultants, and the turns for the
paper's shares, on object A (object_a.sdf) in a pose that is not its own
inverse."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from coopdrake.diagrams.contact_planning import (
    carry_resultants,
    check_holdable,
    reorientations,
)
from coopdrake.experiments.commands import ContactOptions, squeeze_box_scenario
from coopdrake.experiments.settings import CaseScenario

MASS, G = 0.3, 9.81
#: object_a.sdf's contacts and inner normals, in O.
OBJECT_A = SimpleNamespace(
    p_OCs_O=np.array([[0.0, -0.1, 0.0], [0.0, 0.2, 0.0]]),
    normals_O=np.array(
        [[0.0, np.sqrt(2) / 2, -np.sqrt(2) / 2], [0.0, -np.sqrt(3) / 2, -0.5]]
    ),
    object_mass=MASS,
    gravity_W=np.array([0.0, 0.0, -G]),
)
TILT = RollPitchYaw(0.1, 0.35, -0.2)


def object_a_scenario(rpy: RollPitchYaw, moving_forces="paper_shares"):
    options = ContactOptions(object="object_a", mu=1.8, moving_forces=moving_forces)
    scenario = squeeze_box_scenario(CaseScenario(), options)
    X_WO = RigidTransform(RotationMatrix(rpy), [0.45, 0.0, 0.4])
    return dataclasses.replace(scenario, X_WO=Transform(X_WO))


def test_the_resultant_is_expressed_in_the_turned_object_frame():
    # R_WO = R_x(-90 deg) takes O's -y to W's z: the lift is -y in O.
    scenario = object_a_scenario(RollPitchYaw(-np.pi / 2, 0.0, 0.0))
    (t, F_O), *carry = carry_resultants(scenario, MASS, [0.0, 0.0, -G])
    assert t == 0.0
    np.testing.assert_allclose(F_O, [0, -MASS * G, 0, 0, 0, 0], atol=1e-12)
    # At the carry's peak acceleration (t = 1.5 s) the lift is larger.
    t_peak, F_peak = min(carry, key=lambda sample: sample[1][1])
    assert t_peak == pytest.approx(1.0 + 2.0 * (0.5 - np.sqrt(3) / 6), abs=0.03)
    assert -F_peak[1] > MASS * G


def test_the_turns_of_a_tilted_object_balance_it_and_hold():
    scenario = object_a_scenario(TILT)
    with pytest.raises(ValueError, match="at t = 0 s the paper's moving forces"):
        check_holdable(scenario, OBJECT_A)
    turned = reorientations(scenario, OBJECT_A)
    assert turned
    p_OP_O = OBJECT_A.p_OCs_O.mean(axis=0)  # equal shares
    q_W = RotationMatrix(TILT).multiply(p_OP_O)
    for candidate in turned:
        R_WO = candidate.X_WO.GetDeterministicValue().rotation()
        p_W = R_WO.multiply(p_OP_O)
        np.testing.assert_allclose(p_W[:2], 0.0, atol=1e-12)  # over or under O
        # The smallest turn: the angle between q_W and the vertical it goes to.
        angle = R_WO.multiply(RotationMatrix(TILT).inverse()).ToAngleAxis().angle()
        expected = np.arccos(np.sign(p_W[2]) * q_W[2] / np.linalg.norm(q_W))
        assert angle == pytest.approx(expected, abs=1e-12)
        check_holdable(candidate, OBJECT_A)  # every resultant of the carry


def test_the_minimum_norm_forces_apply_object_a_unturned():
    squeeze = check_holdable(object_a_scenario(TILT, "minimum_norm"), OBJECT_A)
    assert squeeze["socp"] > 0.0
