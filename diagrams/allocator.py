"""The load-allocation subsystem: object wrench -> static -> dynamic allocation.

Notation: O object frame at its center of mass; wrenches are (force; torque)
in N and N·m, expressed in O; arm stacks are (f_1, t_1, ..., f_N, t_N) at the
grasp points.
"""

from pydrake.systems.framework import DiagramBuilder

from coopdrake.systems.dynamic_allocator import DynamicAllocator
from coopdrake.systems.static_allocator import StaticAllocator


def build_allocator_diagram(
    p_OGs_O, beta, *, lam=None, K=100.0, epsilon=0.05, dynamic: bool = True
):
    """Builds the allocator subsystem (Fig. 3 of the IROS'15 paper).

    Exported ports:

    - input ``desired_object_wrench`` (6): F_O at O.
    - input ``wrench_limits`` (6N): hbar, only when ``dynamic``.
    - output ``static_arm_wrenches`` (6N): h of eq. (12).
    - output ``arm_wrenches`` (6N): h_tilde of eq. (16) when ``dynamic``,
      else h.
    - outputs ``allocation_cost`` (1), ``lyapunov_value`` (1),
      ``saturation`` (6N) and ``allocator_state`` (w, 6N), only when
      ``dynamic``.

    Args:
        p_OGs_O: grasp points from O, expressed in O, shape (N, 3), m.
        beta, lam: static allocation weights (see StaticAllocator).
        K, epsilon: dynamic allocator gain and margin (see DynamicAllocator).
        dynamic: False leaves out the DynamicAllocator (static allocation only,
            as in the Sec. V experiment).
    """
    builder = DiagramBuilder()
    static = builder.AddNamedSystem(
        "static_allocator", StaticAllocator(p_OGs_O, beta, lam)
    )
    builder.ExportInput(
        static.get_input_port_desired_object_wrench(), "desired_object_wrench"
    )
    builder.ExportOutput(
        static.get_output_port_desired_arm_wrenches(), "static_arm_wrenches"
    )
    if not dynamic:
        builder.ExportOutput(
            static.get_output_port_desired_arm_wrenches(), "arm_wrenches"
        )
    else:
        allocator = builder.AddNamedSystem(
            "dynamic_allocator", DynamicAllocator(p_OGs_O, beta, K, epsilon, lam)
        )
        builder.Connect(
            static.get_output_port_desired_arm_wrenches(),
            allocator.get_input_port_static_arm_wrenches(),
        )
        builder.ExportInput(allocator.get_input_port_wrench_limits(), "wrench_limits")
        builder.ExportOutput(allocator.get_output_port_arm_wrenches(), "arm_wrenches")
        builder.ExportOutput(
            allocator.get_output_port_allocation_cost(), "allocation_cost"
        )
        builder.ExportOutput(
            allocator.get_output_port_lyapunov_value(), "lyapunov_value"
        )
        builder.ExportOutput(allocator.get_output_port_saturation(), "saturation")
        builder.ExportOutput(allocator.get_output_port_state(), "allocator_state")
    diagram = builder.Build()
    diagram.set_name("allocator")
    return diagram
