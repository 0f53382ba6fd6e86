"""WrenchSensorModel: bias in the tool frame, noise, the low-pass."""

import math

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from coopdrake.systems.wrench_sensor_model import (
    WrenchSensorModel,
    corrupted_wrench,
    low_pass_gain,
)

R_OT = RotationMatrix.MakeZRotation(np.pi / 2).matrix()  # x_T = y_O


def test_bias_and_noise_are_given_in_the_tool_frame():
    h_O = np.arange(6.0)
    bias_T = [1.0, 0.0, 0.0, 0.0, 0.5, 0.0]
    u = corrupted_wrench(h_O, R_OT, np.asarray(bias_T), np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(u - h_O, [0.0, 1.0, 0.0, -0.5, 0.0, 0.0], atol=1e-15)
    sigma = np.full(6, 2.0)
    noisy = corrupted_wrench(h_O, np.eye(3), np.zeros(6), sigma, np.ones(6))
    np.testing.assert_allclose(noisy - h_O, 2.0)


def test_low_pass_gain():
    assert low_pass_gain(0.0, 1e-3) == 1.0
    assert low_pass_gain(50.0, 1e-3) == pytest.approx(1 - math.exp(-0.1 * math.pi))


def run(model, true_wrench, noise, seconds=0.1):
    builder = DiagramBuilder()
    dut = builder.AddSystem(model)
    builder.Connect(
        builder.AddSystem(ConstantVectorSource(true_wrench)).get_output_port(),
        dut.get_input_port_true_wrench(),
    )
    builder.Connect(
        builder.AddSystem(ConstantVectorSource(noise)).get_output_port(),
        dut.get_input_port_unit_noise(),
    )
    logger = LogVectorOutput(dut.get_output_port_measured_wrench(), builder, 1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(seconds)
    return logger.FindLog(simulator.get_context())


def test_the_filter_is_a_first_order_step_response():
    model = WrenchSensorModel(np.eye(3), np.zeros(6), np.zeros(6), 50.0, 1e-3)
    log = run(model, np.r_[10.0, np.zeros(5)], np.zeros(6))
    alpha = low_pass_gain(50.0, 1e-3)
    steps = np.round(log.sample_times() / 1e-3).astype(int)
    expected = 10.0 * (1.0 - (1.0 - alpha) ** steps)
    np.testing.assert_allclose(log.data()[0], expected, atol=1e-9)
    assert log.data()[0, -1] == pytest.approx(10.0, abs=1e-3)


def test_without_a_cutoff_the_output_has_no_delay():
    model = WrenchSensorModel(np.eye(3), np.ones(6), np.zeros(6), 0.0, 1e-3)
    log = run(model, np.zeros(6), np.zeros(6), seconds=0.002)
    np.testing.assert_allclose(log.data(), 1.0)


@pytest.mark.parametrize(
    "arguments, message",
    [
        ((np.eye(3), np.zeros(6), -np.ones(6), 0.0, 1e-3), "sigma_T must be >= 0"),
        ((np.eye(3), np.zeros(6), np.zeros(6), -1.0, 1e-3), "cutoff_hz must be"),
        ((np.eye(3), np.zeros(6), np.zeros(6), 0.0, 0.0), "period must be finite"),
        ((np.eye(2), np.zeros(6), np.zeros(6), 0.0, 1e-3), "R_OT must have shape"),
    ],
)
def test_bad_parameters_are_named(arguments, message):
    with pytest.raises(ValueError, match=message):
        WrenchSensorModel(*arguments)
