"""ControlSampleHold: a controller's output sampled at its own period and
held, with no delay at the sampling instants.

A ZeroOrderHold in front of a discrete plant delays by one plant step: at
t_k both update, and the plant reads the hold's state from before t_k. Here
the output at a sampling instant t_k = k T is the input itself (the value
the controller computes at t_k), and between instants the value latched at
the last one. So a discrete plant stepping at h (T a multiple of h) applies
the command computed at t_k over [t_k, t_k + T): the control law runs at
1 / T, the plant at 1 / h.
"""

from pydrake.systems.framework import BasicVector, LeafSystem

#: A context time within this fraction of the period of k T is the instant.
INSTANT_TOLERANCE = 1e-6


def is_sampling_instant(t: float, period: float) -> bool:
    """Whether t (s) is a multiple k of ``period`` (s), to INSTANT_TOLERANCE
    of the period."""
    ratio = t / period
    return abs(ratio - round(ratio)) <= INSTANT_TOLERANCE


class ControlSampleHold(LeafSystem):
    """The input at each sampling instant k T, held until the next.

    .. pydrake_system::

        name: ControlSampleHold
        input_ports:
        - u
        output_ports:
        - y

    - ``u`` (size): the controller's output (any units, e.g. N·m).
    - ``y`` (size): u at t = k T; the u latched at the last k T otherwise.

    Args:
        size: the signal's size.
        period: T, s, > 0.
    """

    def __init__(self, size: int, period: float):
        super().__init__()
        if not period > 0.0:
            raise ValueError(f"period must be > 0 s, got {period}")
        self._period = float(period)
        self._u = self.DeclareVectorInputPort("u", size)
        self._held = self.DeclareDiscreteState(size)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._latch)
        self.DeclareVectorOutputPort(
            "y",
            size,
            self._calc_y,
            prerequisites_of_calc={
                self.time_ticket(),
                self._u.ticket(),
                self.discrete_state_ticket(self._held),
            },
        )

    def _latch(self, context, discrete_state):
        discrete_state.set_value(self._u.Eval(context))

    def _calc_y(self, context, output: BasicVector):
        if is_sampling_instant(context.get_time(), self._period):
            output.set_value(self._u.Eval(context))
        else:
            output.set_value(context.get_discrete_state(self._held).value())
