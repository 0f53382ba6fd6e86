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

from coopdrake.diagrams.control_diagram import ControlDiagram, build_control_diagram
from coopdrake.diagrams.cooperative_plant import (
    CooperativePlant,
    build_cooperative_plant,
)
from coopdrake.diagrams.errors import BelievedModel, add_sensor_model, believed_model
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import Scenario
from coopdrake.diagrams.stack import (
    ObjectModel,
    arm_columns,
    create_stack_context,
    finish_stack,
    object_columns,
    wrench_columns,
)
from coopdrake.systems.internal_wrench_monitor import grasp_pairs
from coopdrake.systems.wrench_convention import wrench_rotation


@dataclass
class CooperativeStack:
    """The built welded-grasp stack: its diagram, plant, what the
    controllers believe, the allocator subsystem, and its loggers by name.

    Named subsystems: ``control`` (``ControlDiagram``: ``trajectory``,
    ``object_inverse_dynamics``, ``allocator`` (a diagram:
    ``static_allocator`` [, ``dynamic_allocator``]), ``arm_wrench_split``,
    ``<arm>.impedance``, ``<arm>.payload_limits`` (with configuration
    limits), ``wrench_limits``), the plant, the ``<arm>.wrist_sensor``
    systems and each arm's ``<arm>.wrist_frame`` (the reading, O to T).

    Exported outputs: ``desired_object_wrench``, ``arm_wrenches`` (sent to the
    controllers), ``static_arm_wrenches``, ``object.state``,
    ``object.desired_pose`` (quaternion w, x, y, z; position, m), and per arm
    ``<arm>.state``, ``<arm>.desired_wrench``, ``<arm>.measured_wrench``,
    ``<arm>.joint_torques``, ``<arm>.torque_saturated``; with dynamic
    allocation also ``allocator.state`` (w), ``allocator.lyapunov_value``,
    ``allocator.saturation`` and ``wrench_limits``. ``logs`` (loggers named
    ``log.<signal>``) record the same signals every ``scenario.log_period``
    seconds.
    """

    diagram: object
    cooperative: CooperativePlant
    believed: BelievedModel
    control: ControlDiagram
    visualizer: object | None
    scenario: Scenario
    logs: dict = field(default_factory=dict)

    @property
    def allocator(self):
        """The allocator subsystem (inside ``control``)."""
        return self.control.allocator

    def create_context(self):
        """A default context with the scenario's object mass and noise seed."""
        return create_stack_context(self.diagram, self.scenario, self.cooperative)

    def graphs(self) -> dict:
        return {
            "diagram": (self.diagram, 2),
            "allocator": (self.allocator, None),
        }

    def control_graph(self):
        torques = [f"{name}.joint_torques" for name in self.control.arm_names]
        return self.control.diagram, torques

    def signal_columns(self) -> dict[str, list[str]]:
        arms = self.cooperative.arms

        def stacked(what: str, unit: str | None = None) -> list[str]:
            columns = [
                f"{arm.name}.{column}"
                for arm in arms
                for column in wrench_columns(what)
            ]
            if unit is None:
                return columns
            return [f"{column.split(' (')[0]} ({unit})" for column in columns]

        columns = {
            **object_columns(),
            "desired_object_wrench": wrench_columns("", "at O, in O"),
            "arm_wrenches": stacked(""),
            "static_arm_wrenches": stacked(""),
            "internal.grasp_line_tensions": [
                f"{arms[i].name}-{arms[j].name} tension (N)"
                for i, j in grasp_pairs(len(arms))
            ],
            "internal.wrench": stacked(" internal"),
            "internal.wrench_pinv": stacked(" internal, Moore-Penrose"),
            "internal.norms": ["|f_int| (N)", "|t_int| (N·m)"],
            "wrench_limits": stacked(" limit"),
            "allocator.state": stacked(" w"),
            "allocator.lyapunov_value": ["phi (N or N·m)"],
            "allocator.saturation": stacked(" |h|/hbar", "1"),
            **arm_columns(self.cooperative, "on O at the grasp, in O"),
        }
        for arm in arms:
            columns[f"{arm.name}.measured_wrench"] = wrench_columns()
            columns[f"{arm.name}.true_wrench"] = wrench_columns(", ideal sensor")
        return {
            key: value
            for key, value in columns.items()
            if key in self.logs or key == "time"
        }


def build_cooperative_stack(scenario: Scenario, *, meshcat=None) -> CooperativeStack:
    """Builds the whole stack (``CooperativeStack`` lists its systems and
    ports) for ``resolve_scenario(scenario)``. Simulate from
    ``CooperativeStack.create_context()`` (it applies ``object_mass``)."""
    scenario = resolve_scenario(scenario)
    builder = DiagramBuilder()
    cooperative = build_cooperative_plant(builder, scenario)
    believed = believed_model(scenario, cooperative)
    control = build_control_diagram(
        scenario, cooperative.arms, believed, believed_object(cooperative, believed)
    )
    builder.AddSystem(control.diagram)
    outputs = {
        signal: control.diagram.GetOutputPort(signal) for signal in control.signals
    }
    outputs["object.state"] = cooperative.plant.get_state_output_port(
        cooperative.object_body.model_instance()
    )
    for index, arm in enumerate(cooperative.arms):
        builder.Connect(
            cooperative.get_output_port_arm_state(index),
            control.get_input_port_arm_state(index),
        )
        reading = add_wrist_wrench_reading(builder, scenario, cooperative, index)
        builder.Connect(reading.in_T, control.get_input_port_wrist_wrench(index))
        builder.Connect(
            control.get_output_port_joint_torques(index),
            cooperative.get_input_port_arm_actuation(index),
        )
        if reading.modelled:
            outputs[f"{arm.name}.true_wrench"] = reading.true_O
    diagram, logs, visualizer = finish_stack(
        builder, outputs, scenario, cooperative, meshcat, "cooperative_stack"
    )
    return CooperativeStack(
        diagram=diagram,
        cooperative=cooperative,
        believed=believed,
        control=control,
        visualizer=visualizer,
        scenario=scenario,
        logs=logs,
    )


def believed_object(cooperative: CooperativePlant, believed: BelievedModel):
    """The object as the controllers believe it (``stack.ObjectModel``)."""
    return ObjectModel(
        cooperative.X_WO,
        believed.X_OGs,
        believed.object_mass,
        believed.I_OO_O,
        cooperative.gravity_W,
        cooperative.p_OGs_O,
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
