import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from coopdrake.diagrams.allocator import build_allocator_diagram
from coopdrake.diagrams.graphviz import export_graph
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.payload_limits import scripted_wrench_limits

BEAM_P_OGS_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
BEAM_H_O = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])
EPSILON = 0.05


def test_ports_are_exported_by_name():
    diagram = build_allocator_diagram(BEAM_P_OGS_O, [0.5, 0.5])
    assert diagram.get_name() == "allocator"
    inputs = {
        diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())
    }
    outputs = {
        diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())
    }
    assert inputs == {"desired_object_wrench", "wrench_limits"}
    assert outputs == {
        "static_arm_wrenches",
        "arm_wrenches",
        "allocation_cost",
        "lyapunov_value",
        "saturation",
        "allocator_state",
    }
    static_only = build_allocator_diagram(BEAM_P_OGS_O, [0.5, 0.5], dynamic=False)
    assert static_only.num_input_ports() == 1
    context = static_only.CreateDefaultContext()
    static_only.GetInputPort("desired_object_wrench").FixValue(context, BEAM_H_O)
    np.testing.assert_array_equal(
        static_only.GetOutputPort("arm_wrenches").Eval(context),
        static_only.GetOutputPort("static_arm_wrenches").Eval(context),
    )


def test_graph_export_writes_dot_and_svg(tmp_path, monkeypatch):
    diagram = build_allocator_diagram(BEAM_P_OGS_O, [0.5, 0.5])
    written = export_graph(diagram, tmp_path / "allocator")
    assert "dynamic_allocator" in written["dot"].read_text()
    assert written["svg"].read_text().lstrip().startswith(("<?xml", "<svg"))
    # Without Graphviz the .dot is still written, with a note.
    monkeypatch.setenv("PATH", str(tmp_path))
    fallback = export_graph(diagram, tmp_path / "no_graphviz")
    assert fallback["svg"] is None and fallback["dot"].exists()
    assert "dot -Tsvg" in fallback["note"]


def test_capacity_drop_moves_load_to_arm_1():
    """Sec. V beam, arm 2's f_z limit 40 -> 12 N at t = 1 s (errata item 5b)."""
    initial = np.tile([50.0, 50.0, 50.0, 10.0, 10.0, 10.0], 2)
    initial[8] = 40.0
    builder = DiagramBuilder()
    allocator = builder.AddSystem(
        build_allocator_diagram(BEAM_P_OGS_O, [0.5, 0.5], K=100.0, epsilon=EPSILON)
    )
    wrench = builder.AddSystem(ConstantVectorSource(BEAM_H_O))
    limits = builder.AddSystem(scripted_wrench_limits(initial, [(1.0, 0.0, 8, 12.0)]))
    builder.Connect(
        wrench.get_output_port(), allocator.GetInputPort("desired_object_wrench")
    )
    builder.Connect(limits.get_output_port(), allocator.GetInputPort("wrench_limits"))
    arm_log = LogVectorOutput(allocator.GetOutputPort("arm_wrenches"), builder, 1e-3)
    limit_log = LogVectorOutput(limits.get_output_port(), builder, 1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(3.0)
    context = simulator.get_context()
    times = arm_log.FindLog(context).sample_times()
    h_tilde = arm_log.FindLog(context).data()
    hbar = limit_log.FindLog(context).data()

    final = h_tilde[:, -1].reshape(2, 6)
    assert final[1, 2] == pytest.approx(7.40, abs=0.005)
    assert final[0, 2] == pytest.approx(26.01, abs=0.005)
    np.testing.assert_allclose(final[:, 3], 3.72, atol=0.005)
    settled = times >= 1.5
    assert np.all(np.abs(h_tilde[:, settled]) <= (1 + EPSILON) * hbar[:, settled])
    residual = grasp_matrix(BEAM_P_OGS_O) @ h_tilde - BEAM_H_O[:, None]
    assert np.abs(residual).max() < 1e-9
