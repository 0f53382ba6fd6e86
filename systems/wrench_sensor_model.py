"""WrenchSensorModel: what an imperfect wrist F/T sensor reports.

Notation:
    O    object frame (center of mass); T the tool (sensor) frame, whose
         orientation in O is R_OT (fixed: the grasp is rigid).
    Wrenches are (force; torque) in N and N·m.

The model of one sensor, sampled every ``period`` seconds:

    u_k = h_O(t_k) + R(bias_T + sigma_T * n_k),    n_k ~ N(0, I_6)
    y_k = y_{k-1} + alpha (u_k - y_{k-1}),  alpha = 1 - exp(-2 pi f_c period)

with R = blockdiag(R_OT, R_OT), so bias and noise are given in the tool
frame, as a sensor's data sheet gives them, and reported in O like the true
wrench h_O. With no cutoff (f_c = 0) the output is u itself, without delay.
The unit noise n comes from a Drake ``RandomSource`` (Gaussian, same period);
seeding the diagram's context with a ``RandomGenerator`` makes it repeatable.
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from coopdrake.systems.argument_checks import as_square_matrix, as_vector


def low_pass_gain(cutoff_hz: float, period: float) -> float:
    """alpha of the discrete first-order low-pass (1 for no filter)."""
    if cutoff_hz == 0.0:
        return 1.0
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period)


def corrupted_wrench(h_O, R_OT, bias_T, sigma_T, unit_noise) -> np.ndarray:
    """u = h_O + R (bias_T + sigma_T * unit_noise), (6,), N and N·m, in O."""
    error_T = bias_T + sigma_T * unit_noise
    return np.concatenate((h_O[:3] + R_OT @ error_T[:3], h_O[3:] + R_OT @ error_T[3:]))


class WrenchSensorModel(LeafSystem):
    """Bias, white noise and a first-order low-pass on a measured wrench.

    .. pydrake_system::

        name: WrenchSensorModel
        input_ports:
        - true_wrench
        - unit_noise
        output_ports:
        - measured_wrench

    - ``true_wrench`` (6): h_O, what the ideal sensor reads (in O).
    - ``unit_noise`` (6): n ~ N(0, I), from a RandomSource with the same
      period (connect it; zeros if ``sigma_T`` is zero is also fine).
    - ``measured_wrench`` (6): y, in O (see the module docstring).

    Args:
        R_OT: tool frame orientation in O, (3, 3).
        bias_T: constant bias (f; t) in T, N and N·m.
        sigma_T: noise standard deviation (f; t) in T, N and N·m, >= 0.
        cutoff_hz: low-pass cutoff (Hz); 0 means no filter.
        period: sampling period (s), > 0.
    """

    def __init__(self, R_OT, bias_T, sigma_T, cutoff_hz: float, period: float):
        super().__init__()
        self._R_OT = as_square_matrix(R_OT, 3, "R_OT")
        self._bias_T = as_vector(bias_T, 6, "bias_T")
        self._sigma_T = as_vector(sigma_T, 6, "sigma_T")
        if self._sigma_T.min() < 0.0:
            raise ValueError(f"sigma_T must be >= 0, got {self._sigma_T.tolist()}")
        if not (math.isfinite(cutoff_hz) and cutoff_hz >= 0.0):
            raise ValueError(f"cutoff_hz must be finite and >= 0, got {cutoff_hz}")
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be finite and > 0 s, got {period}")
        self._alpha = low_pass_gain(cutoff_hz, period)
        self._true_wrench = self.DeclareVectorInputPort("true_wrench", 6)
        self._unit_noise = self.DeclareVectorInputPort("unit_noise", 6)
        if cutoff_hz == 0.0:
            self._measured_wrench = self.DeclareVectorOutputPort(
                "measured_wrench",
                6,
                lambda context, output: output.set_value(self._corrupted(context)),
                prerequisites_of_calc={
                    self._true_wrench.ticket(),
                    self._unit_noise.ticket(),
                },
            )
        else:
            state = self.DeclareDiscreteState(6)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            self._measured_wrench = self.DeclareStateOutputPort(
                "measured_wrench", state
            )

    def get_input_port_true_wrench(self):
        return self._true_wrench

    def get_input_port_unit_noise(self):
        return self._unit_noise

    def get_output_port_measured_wrench(self):
        return self._measured_wrench

    def _corrupted(self, context) -> np.ndarray:
        return corrupted_wrench(
            self._true_wrench.Eval(context),
            self._R_OT,
            self._bias_T,
            self._sigma_T,
            self._unit_noise.Eval(context),
        )

    def _update(self, context, discrete_state):
        y = context.get_discrete_state_vector().get_value()
        u = self._corrupted(context)
        discrete_state.get_mutable_vector().SetFromVector(y + self._alpha * (u - y))
