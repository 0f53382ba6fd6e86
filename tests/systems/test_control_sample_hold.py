import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from coopdrake.systems.control_sample_hold import ControlSampleHold, is_sampling_instant


def held_at_plant_steps(hold_system, step: float, end: float) -> tuple:
    """(times, values): u(t) = (t, -2 t) through ``hold_system`` as a plant
    stepping at ``step`` reads it (a logger with a periodic publish event
    at each step, reading its input before the step's updates)."""
    builder = DiagramBuilder()
    u = builder.AddSystem(
        TrajectorySource(
            PiecewisePolynomial.FirstOrderHold([0.0, 1.0], [[0.0, 1.0], [0.0, -2.0]])
        )
    )
    hold = builder.AddSystem(hold_system)
    builder.Connect(u.get_output_port(), hold.get_input_port())
    logger = LogVectorOutput(hold.get_output_port(), builder, step)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(end)
    log = logger.FindLog(simulator.get_context())
    return log.sample_times(), log.data()


def test_each_step_reads_the_value_of_the_last_sampling_instant_with_no_delay():
    step, period = 0.001, 0.003
    times, values = held_at_plant_steps(ControlSampleHold(2, period), step, 0.02)
    sampled = np.floor(times / period + 1e-6) * period
    np.testing.assert_allclose(values[0], sampled, atol=1e-12)
    np.testing.assert_allclose(values[1], -2 * sampled, atol=1e-12)
    # A ZeroOrderHold is one step late at each instant (and zero at t = 0).
    times, late = held_at_plant_steps(ZeroOrderHold(period, 2), step, 0.02)
    assert np.abs(late[0] - sampled).max() > step


def test_the_sampling_instants_and_a_bad_period():
    assert is_sampling_instant(0.006, 0.002) and is_sampling_instant(0.0, 0.002)
    assert not is_sampling_instant(0.005, 0.002)
    assert is_sampling_instant(3 * 0.1 + 1e-12, 0.1)
    for bad in (0.0, -0.002):
        with pytest.raises(ValueError, match="period must be > 0 s"):
            ControlSampleHold(2, bad)
