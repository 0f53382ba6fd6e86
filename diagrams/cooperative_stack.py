"""The full control stack of N arms holding one object, wired to the plant.

The control diagram (``control_diagram.py``: trajectory, inverse dynamics,
allocation, one impedance controller per arm) is one subsystem, ``control``;
the cooperative plant and its wrist sensors are the rest. Each arm's joint
state goes to the control diagram, its wrist F/T reading (in the tool frame
T, after the scenario's sensor model) too, and its joint torques come back
to the plant's actuation: the same boundary the LCM processes use.

Notation: W world, O object frame at its center of mass, T_i tool frames;
wrenches (force; torque) in N and N·m at the grasp points, expressed in O
unless named otherwise; stacks (f_1, t_1, ..., f_N, t_N).
"""

from dataclasses import dataclass, field

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain

from coopdrake.diagrams import signals
from coopdrake.diagrams.control_diagram import ControlDiagram, build_control_side
from coopdrake.diagrams.cooperative_plant import (
    CooperativePlant,
    build_cooperative_plant,
    make_controller_arms,
)
from coopdrake.diagrams.errors import add_sensor_model
from coopdrake.diagrams.scenario import Scenario, require_resolved
from coopdrake.diagrams.signals import per_arm
from coopdrake.diagrams.stack import (
    arm_columns,
    connect_actuation,
    create_stack_context,
    finish_stack,
    object_columns,
    wrench_columns,
)
from coopdrake.systems.internal_wrench_monitor import grasp_pairs
from coopdrake.systems.wrench_convention import wrench_rotation


class ControlSideViews:
    """What a welded-grasp stack shows of its control side, for any class
    with a ``diagram``, a ``control`` (``ControlDiagram``) and ``logs``."""

    @property
    def believed(self):
        """The set-up as the controllers believe it (``BelievedModel``)."""
        return self.control.believed

    @property
    def allocator(self):
        """The strategy's system (inside ``control``)."""
        return self.control.allocator

    @property
    def arm_names(self) -> list[str]:
        return self.control.arm_names

    def graphs(self) -> dict:
        return {"diagram": (self.diagram, 2), "allocator": (self.allocator, None)}

    def control_graph(self):
        return control_graph(self.control)

    def signal_columns(self) -> dict[str, list[str]]:
        return welded_signal_columns(self.control.arms, self.logs)


@dataclass
class CooperativeStack(ControlSideViews):
    """The built welded-grasp stack: its diagram, plant, the control side
    (what the controllers believe, the allocator), and its loggers by name.

    Named subsystems: ``control`` (``ControlDiagram``: ``trajectory``,
    ``object_inverse_dynamics``, ``allocator`` (the strategy's system),
    ``arm_wrench_split``, ``<arm>.impedance``, ``<arm>.payload_limits``
    (with configuration limits), ``wrench_limits``), the plant, the
    ``<arm>.wrist_sensor`` systems and each arm's ``<arm>.wrist_frame`` (the
    reading, O to T).

    Exported outputs: ``desired_object_wrench``, ``arm_wrenches`` (sent to the
    controllers), ``object.state``, ``object.desired_pose`` (quaternion w, x,
    y, z; position, m), and per arm ``<arm>.state``, ``<arm>.desired_wrench``,
    ``<arm>.measured_wrench``, ``<arm>.joint_torques``,
    ``<arm>.torque_saturated``; with the strategy's own outputs
    (``static_arm_wrenches``, ``allocator.state`` (w),
    ``allocator.lyapunov_value``, ``allocator.saturation``,
    ``allocator.infeasible``) and its ``wrench_limits``. ``logs`` (loggers
    named ``log.<signal>``) record the same signals every
    ``scenario.log_period`` seconds.
    """

    diagram: object
    cooperative: CooperativePlant
    control: ControlDiagram
    visualizer: object | None
    scenario: Scenario
    logs: dict = field(default_factory=dict)

    def create_context(self):
        """A default context with the scenario's object mass and noise seed."""
        return create_stack_context(self.diagram, self.scenario, self.cooperative)


def control_graph(control: ControlDiagram):
    """(the control diagram, its boundary outputs: each arm's joint torques)."""
    torques = [per_arm(name, signals.JOINT_TORQUES) for name in control.arm_names]
    return control.diagram, torques


def welded_signal_columns(arms, logs) -> dict[str, list[str]]:
    """Column names, with units and frames, of the welded-grasp signals in
    ``logs`` (``arms``: each with a ``name`` and ``joint_names``)."""
    names = [arm.name for arm in arms]

    def stacked(what: str, unit: str | None = None) -> list[str]:
        columns = [
            f"{name}.{column}" for name in names for column in wrench_columns(what)
        ]
        if unit is None:
            return columns
        return [f"{column.split(' (')[0]} ({unit})" for column in columns]

    columns = {
        **object_columns(),
        signals.DESIRED_OBJECT_WRENCH: wrench_columns("", "at O, in O"),
        signals.ARM_WRENCHES: stacked(""),
        signals.STATIC_ARM_WRENCHES: stacked(""),
        signals.INTERNAL_TENSIONS: [
            f"{names[i]}-{names[j]} tension (N)" for i, j in grasp_pairs(len(names))
        ],
        signals.INTERNAL_WRENCH: stacked(" internal"),
        signals.INTERNAL_WRENCH_PINV: stacked(" internal, Moore-Penrose"),
        signals.INTERNAL_NORMS: ["|f_int| (N)", "|t_int| (N·m)"],
        signals.WRENCH_LIMITS: stacked(" limit"),
        signals.ALLOCATOR_STATE: stacked(" w"),
        signals.ALLOCATOR_LYAPUNOV_VALUE: ["phi (N or N·m)"],
        signals.ALLOCATOR_SATURATION: stacked(" |h|/hbar", "1"),
        signals.ALLOCATOR_INFEASIBLE: ["infeasible (0/1)"],
        **arm_columns(arms, "on O at the grasp, in O"),
    }
    for name in names:
        columns[per_arm(name, signals.MEASURED_WRENCH)] = wrench_columns()
        columns[per_arm(name, signals.TRUE_WRENCH)] = wrench_columns(", ideal sensor")
    return {
        key: value
        for key, value in columns.items()
        if key in logs or key == signals.TIME
    }


def build_cooperative_stack(
    scenario: Scenario, *, monitored_limits=None, meshcat=None
) -> CooperativeStack:
    """Builds the whole stack (``CooperativeStack`` lists its systems and
    ports) of a resolved ``scenario`` (``resolve.resolve_scenario``).
    Simulate from ``CooperativeStack.create_context()`` (it applies
    ``object_mass``).

    Args:
        monitored_limits: wrench limits (a LimitsConfig) logged beside a
            strategy that takes none; None: none.
        meshcat: when given, a recording MeshcatVisualizer is added.
    """
    require_resolved(scenario, "build_cooperative_stack")
    builder = DiagramBuilder()
    true_arms = make_controller_arms(scenario)
    cooperative = build_cooperative_plant(builder, scenario, true_arms)
    control = build_control_side(
        scenario,
        true_arms,
        cooperative.object_model(),
        [arm.q0 for arm in cooperative.arms],
        monitored_limits=monitored_limits,
    )
    builder.AddSystem(control.diagram)
    outputs = {
        signal: control.diagram.GetOutputPort(signal) for signal in control.signals
    }
    outputs[signals.OBJECT_STATE] = cooperative.plant.get_state_output_port(
        cooperative.object_body.model_instance()
    )
    for index, arm in enumerate(cooperative.arms):
        builder.Connect(
            cooperative.get_output_port_arm_state(index),
            control.get_input_port_arm_state(index),
        )
        reading = add_wrist_wrench_reading(builder, scenario, cooperative, index)
        builder.Connect(reading.in_T, control.get_input_port_wrist_wrench(index))
        connect_actuation(
            builder,
            control.get_output_port_joint_torques(index),
            cooperative.get_input_port_arm_actuation(index),
            scenario,
            arm.name,
        )
        if reading.modelled:
            outputs[per_arm(arm.name, signals.TRUE_WRENCH)] = reading.true_O
    diagram, logs, visualizer = finish_stack(
        builder, outputs, scenario, cooperative, meshcat, "cooperative_stack"
    )
    return CooperativeStack(
        diagram=diagram,
        cooperative=cooperative,
        control=control,
        visualizer=visualizer,
        scenario=scenario,
        logs=logs,
    )


@dataclass(frozen=True)
class WristReading:
    """One arm's wrist F/T reading: ``in_T`` (the sensor's output, (f; t)
    the tool applies to the object at T, expressed in T, N and N·m),
    ``true_O`` (the ideal sensor's, in O) and whether a sensor model sits
    between them (``modelled``)."""

    in_T: object
    true_O: object
    modelled: bool


def add_wrist_wrench_reading(builder, scenario, cooperative, index: int):
    """Arm ``index``'s ``WristReading``: the ideal wrist sensor, the
    scenario's sensor model, and ``<arm>.wrist_frame`` (O to T, true R_TO)."""
    true_O = cooperative.get_output_port_measured_wrench(index)
    measured_O = add_sensor_model(builder, scenario, cooperative, index, true_O)
    R_TO = cooperative.X_OGs[index].rotation().inverse().matrix()
    in_T = builder.AddNamedSystem(
        f"{cooperative.arms[index].name}.wrist_frame",
        MatrixGain(wrench_rotation(R_TO)),
    )
    builder.Connect(measured_O, in_T.get_input_port())
    return WristReading(in_T.get_output_port(), true_O, measured_O is not true_O)
